// SPDX-License-Identifier: BSD-3-Clause
// The registries every program and binding iterates: the predictors (predict/registry.hpp), the
// policies (memory/registry.hpp) and the replay protocols (eval/protocols.hpp). A new predictor or
// policy is one line in its registry plus its own type: here a test extends each registry with
// such a line and sees the new entry in the lists the replay builds from it, and in the
// dispatchers, while the shipped lists stay as they are.
#include <catch2/catch.hpp>

#include <string>
#include <tuple>
#include <type_traits>
#include <vector>

#include "regionmem/eval/protocols.hpp"
#include "regionmem/io/predict_json.hpp"
#include "regionmem/memory/registry.hpp"
#include "regionmem/predict/registry.hpp"

using namespace regionmem;
using Names = std::vector<std::string>;

namespace {

/// A host's own predictor and policy: only their types matter to the registries.
struct ToyPredictor {};
struct ToyPolicy {};

// The one line each: the shipped list plus the new entry.
constexpr auto predictors_plus_toy = std::tuple_cat(
    predict::predictors,
    std::tuple{predict::NamedPredictor<ToyPredictor, predict::in_replay>{"toy", "", "test.toy/1", "a host's model"}});
constexpr auto policies_plus_toy =
    std::tuple_cat(memory::policies, std::tuple{memory::NamedPolicy<ToyPolicy>{"toy-policy", "a host's policy"}});

/// The schema the predictor's own serialiser writes (io/predict_json.hpp), from an unfitted model.
template <class P>
std::string written_schema() {
  return nlohmann::json(P{})["schema"].get<std::string>();
}

}  // namespace

TEST_CASE("The predictor registry lists the shipped predictors once, with the schema each one writes",
          "[registry][predict]") {
  CHECK(predict::predictor_names() == Names{"default", "mlp", "centroid", "knn"});
  CHECK(predict::predictor_names(predict::in_replay) == Names{"default", "mlp"});
  CHECK(predict::predictor_names(predict::in_bench_scale) == Names{"default", "centroid"});
  CHECK(predict::predictor_name<predict::MlpRegionPredictor>() == "mlp");
  CHECK(predict::predictor_name<ToyPredictor>("host") == "host");
  predict::for_each_predictor([](const auto& e) {
    using P = typename std::remove_cvref_t<decltype(e)>::type;
    INFO(e.name);
    CHECK(written_schema<P>() == e.schema);
  });
  // By name or alias ("adaptive", the default model's kind); an unknown or not offered name is
  // refused before f runs, and the message names the offered ones.
  std::string got;
  predict::with_predictor("adaptive", [&](const auto& e) { got = std::string(e.name); });
  CHECK(got == "default");
  int calls = 0;
  CHECK_THROWS_WITH(predict::with_predictor<predict::in_replay>("knn", [&](const auto&) { ++calls; }),
                    "unknown predictor 'knn' (expected default or mlp)");
  CHECK_THROWS_AS(predict::with_predictor("svm", [&](const auto&) { ++calls; }), invalid_argument);
  CHECK(calls == 0);
}

TEST_CASE("A new predictor is one registry line: the replay's list and dispatch see it", "[registry][predict]") {
  CHECK(predict::predictor_names(predict::in_any, predictors_plus_toy) == Names{"default", "mlp", "centroid", "knn", "toy"});
  // The replay's --predictor list (regionmem-replay, the Python replays: in_replay entries).
  CHECK(predict::predictor_names(predict::in_replay, predictors_plus_toy) == Names{"default", "mlp", "toy"});
  CHECK(predict::predictor_names_text(predict::in_replay, predictors_plus_toy) == "default, mlp or toy");
  CHECK(predict::predictor_name<ToyPredictor>("host", predictors_plus_toy) == "toy");
  bool toy = false;
  predict::with_predictor<predict::in_replay>(
      "toy", [&](const auto& e) { toy = std::is_same_v<typename std::remove_cvref_t<decltype(e)>::type, ToyPredictor>; },
      predictors_plus_toy);
  CHECK(toy);
  // Not offered where its line does not say so (bench-scale), and absent from the shipped list.
  CHECK_THROWS_AS(predict::with_predictor<predict::in_bench_scale>("toy", [](const auto&) {}, predictors_plus_toy),
                  invalid_argument);
  CHECK(predict::predictor_names() == Names{"default", "mlp", "centroid", "knn"});
}

TEST_CASE("A new policy is one registry line: the replay's rows and dispatch see it", "[registry][memory]") {
  const Names controls{"region-oldest-first", "random", "random-uncapped", "oracle-region",
                       "rtabmap-raised", "rtabmap-no-rehearsal", "region+rehearsal"};
  Names shipped{"region", "rtabmap", "proximity", "unbounded"};
  CHECK(memory::policy_names() == shipped);
  Names rows = shipped;
  rows.insert(rows.end(), controls.begin(), controls.end());
  CHECK(eval::replay_policy_names() == rows);
  // The extended registry: the new name after the shipped ones, before the replay's control rows.
  Names plus = shipped;
  plus.push_back("toy-policy");
  CHECK(memory::policy_names(policies_plus_toy) == plus);
  Names plus_rows = plus;
  plus_rows.insert(plus_rows.end(), controls.begin(), controls.end());
  CHECK(eval::replay_policy_names(policies_plus_toy) == plus_rows);
  CHECK(memory::policy_index("toy-policy", policies_plus_toy) == 4);
  bool toy = false;
  memory::with_policy(
      "toy-policy", [&](auto t) { toy = std::is_same_v<typename decltype(t)::type, ToyPolicy>; }, policies_plus_toy);
  CHECK(toy);
  CHECK_THROWS_WITH(memory::with_policy("toy-policy", [](auto) {}),
                    "unknown policy 'toy-policy' (expected region, rtabmap, proximity or unbounded)");
}

TEST_CASE("The replay protocols are types with a name, a label and session defaults", "[registry][eval]") {
  CHECK(eval::protocol_names() == Names{"paper", "sessions", "prefix", "online", "gardens-point"});
  CHECK(eval::protocol_names(eval::trajectory_protocols) == Names{"paper", "sessions", "prefix", "online"});
  std::string label;
  eval::with_protocol("online", [&](const auto& p) {
    label = std::string(p.label);
    CHECK_FALSE(p.fits_predictor);
    CHECK(p.sessions == eval::SessionDefault::first);
  });
  CHECK(label == "online");
  CHECK_THROWS_WITH(eval::with_protocol("gardens-point", [](const auto&) {}),
                    "unknown protocol 'gardens-point' (expected paper, sessions, prefix or online)");
  for (const auto p : {eval::ReplayProtocol::paper, eval::ReplayProtocol::sessions, eval::ReplayProtocol::prefix})
    CHECK(eval::replay_protocol_from_string(eval::to_string(p)) == p);
  CHECK_THROWS_WITH(eval::replay_protocol_from_string("online"),
                    "unknown protocol 'online' (expected paper, sessions or prefix)");
  // Session defaults: paper and online replay the first of several sessions, sessions all of them.
  io::Trajectory t;
  t.sessions.resize(3);
  for (int i = 0; i < 3; ++i) t.sessions[static_cast<std::size_t>(i)].id = i + 1;
  CHECK(eval::protocol_sessions({}, t, eval::PaperProtocol::sessions) == std::vector<int>{1});
  CHECK(eval::protocol_sessions({}, t, eval::SessionsProtocol::sessions) == std::vector<int>{1, 2, 3});
  CHECK(eval::protocol_sessions({3}, t, eval::OnlineProtocol::sessions) == std::vector<int>{3});
}
