// SPDX-License-Identifier: BSD-3-Clause
// The one-document session state (io/session_state.hpp): load(save(x)) behaves exactly like x on
// the next 100 steps (a RapidCheck property over the seed of the run and the save point, for the
// centroid and the MLP predictor with RegionPolicy and for RtabmapPolicy); inconsistent documents
// are refused with the part and the place named; the predictor files are saved atomically and
// refuse numbers beyond every type.
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <type_traits>
#include <vector>

#include "regionmem/core/random.hpp"
#include "support/ellipse_run.hpp"
#include "regionmem/io/predict_json.hpp"
#include "regionmem/io/session_state.hpp"
#include "regionmem/memory/policies.hpp"
#include "regionmem/predict/baselines.hpp"
#include "regionmem/predict/mlp.hpp"
#include "regionmem/region_memory.hpp"

using namespace regionmem;
namespace fs = std::filesystem;

namespace {

constexpr int lap = regionmem_test::ellipse_lap;
using regionmem_test::descriptor_of;
using regionmem_test::mix;
using regionmem_test::node_at;

template <class Predictor, class Policy>
using SessionOf = io::SessionState<PoseNode2d, Predictor, Policy>;
// One aggregate for a whole session: what the loaders build is what the facade is built from.
static_assert(std::is_same_v<RegionMemory<PoseNode2d, predict::CentroidRegionPredictor, memory::RtabmapPolicy>::Parts,
                             SessionOf<predict::CentroidRegionPredictor, memory::RtabmapPolicy>>);

template <class Predictor, class Policy>
SessionOf<Predictor, Policy> fresh(Predictor predictor = {}) {
  using S = SessionOf<Predictor, Policy>;
  S s;
  s.graph = std::make_unique<typename S::graph_type>();
  clustering::ScatteringParams cp;
  cp.desired_cardinality = 12;
  s.clusterer = std::make_unique<typename S::clusterer_type>(*s.graph, cp);
  s.predictor = std::move(predictor);
  s.ema = predict::EmaFilter(0.6f);
  memory::MemoryParams mp;
  mp.capacity = 15;
  mp.stm_size = 5;
  s.memory = std::make_unique<typename S::memory_type>(*s.graph, mp);
  return s;
}

/// What one host step produced, for comparing two sessions.
struct StepResult {
  RegionChanges<std::int64_t> changes;
  std::vector<ScoredRegion> predicted, smoothed;
  memory::Decision<std::int64_t> decision;
};

/// One host step on node i: add it to the map (odometry link; a loop closure to the node one lap
/// back with probability 1/4), cluster it, (re)fit the predictor at step 40 and every 25 steps
/// (on the clustered nodes' descriptors), predict + smooth, rehearse (RTAB-Map weights: the
/// previous node gains weight with probability 1/3), step the memory with a seeded hypothesis.
template <class S>
StepResult host_step(S& s, std::uint64_t seed, int i) {
  StepResult r;
  const auto k = static_cast<std::uint64_t>(i);
  s.graph->add_node(node_at(seed, i));
  const std::int64_t id = 10 + i;
  if (i > 0) s.graph->add_link(id - 1, id, LinkKind::odometry);
  const bool loop = i >= lap && mix(seed, 4 * k + 2) % 4 == 0;
  if (loop) s.graph->add_link(id - lap, id, LinkKind::loop_closure);
  r.changes = s.clusterer->add_node(id);
  if (i == 40 || (i > 40 && i % 25 == 15)) {
    predict::TrainingSet t;
    for (const auto& e : s.clusterer->state().nodes) t.add(descriptor_of(s.graph->node(e.id)), e.region);
    s.predictor.fit(t);
  }
  if (i >= 40) {
    r.predicted = s.predictor.predict(descriptor_of(s.graph->node(id)));
    r.smoothed = s.ema.update(r.predicted);
  }
  if (i > 0 && mix(seed, 4 * k + 3) % 3 == 0) s.memory->set_weight(id - 1, s.memory->weight_of(id - 1) + 1);
  memory::StepInput<std::int64_t> in(id, r.changes);
  in.with_scores(r.smoothed);
  const auto wm = s.memory->candidates();
  const std::uint64_t h = mix(seed ^ 0x5bd1e995u, k);
  if (h % 3 == 0 && !wm.empty()) in.with_hypothesis(wm[static_cast<std::size_t>((h >> 8) % wm.size())]);
  in.with_loop_closure(loop && in.highest_hypothesis());  // a loop closure needs a hypothesis
  r.decision = s.memory->step(in);
  return r;
}

bool same(const StepResult& a, const StepResult& b) {
  return a.changes == b.changes && a.predicted == b.predicted && a.smoothed == b.smoothed &&
         a.decision.retrieved == b.decision.retrieved && a.decision.transferred == b.decision.transferred &&
         a.decision.immune == b.decision.immune && a.decision.entered_wm == b.decision.entered_wm;
}

std::string temp_path(const std::string& name) {
  return (fs::temp_directory_path() / ("regionmem-session-" + std::to_string(::getpid()) + "-" + name)).string();
}

/// The property for one predictor / policy: a random run (seed) saved after a random step, then
/// reloaded from the file; original and copy go on for 100 steps and must agree on every output
/// of every step (clusterer changes, raw and smoothed scores, memory decisions) and end in equal
/// states. Returns the WM <-> LTM moves of the 100 steps (so the caller can check they happened).
template <class Predictor, class Policy>
std::size_t round_trip_case(std::uint64_t seed, int saved_at, const Predictor& untrained, const std::string& file) {
  using S = SessionOf<Predictor, Policy>;
  S a = fresh<Predictor, Policy>(untrained);
  for (int i = 0; i <= saved_at; ++i) (void)host_step(a, seed, i);
  const std::string path = temp_path(file);
  io::save_session(path, a);
  S b = io::load_session<PoseNode2d, Predictor, Policy>(path);
  // The streamed file is the document's dump(), and save -> load -> save gives the same bytes.
  const std::string again = path + ".again";
  io::save_session(again, b);
  const auto text = [](const std::string& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  };
  const std::string saved = text(path);
  RC_ASSERT(saved == io::session_to_json(a).dump() + "\n");
  RC_ASSERT(text(again) == saved);
  fs::remove(path);
  fs::remove(again);
  RC_ASSERT(io::session_to_json(b) == io::session_to_json(a));
  std::size_t moves = 0;
  for (int i = saved_at + 1; i <= saved_at + 100; ++i) {
    const StepResult ra = host_step(a, seed, i), rb = host_step(b, seed, i);
    if (!same(ra, rb)) RC_FAIL("outputs differ at step " + std::to_string(i));
    moves += ra.decision.transferred.size() + ra.decision.retrieved.size();
  }
  RC_ASSERT(a.memory->snapshot() == b.memory->snapshot());
  RC_ASSERT(a.clusterer->state() == b.clusterer->state());
  RC_ASSERT(nlohmann::json(a.predictor) == nlohmann::json(b.predictor));
  RC_ASSERT(a.ema.scores() == b.ema.scores());
  return moves;
}

predict::MlpRegionPredictor tiny_mlp(std::uint64_t seed) {
  predict::MlpConfig c;
  c.hidden = {8};
  c.max_epochs = 4;
  c.batch_size = 32;
  c.learning_rate = 1e-2f;
  c.seed = seed;
  return predict::MlpRegionPredictor(c);
}

using CentroidRegionSession = SessionOf<predict::CentroidRegionPredictor, memory::RegionPolicy>;

}  // namespace

TEST_CASE("load(save(session)) behaves exactly like the session on the next 100 steps", "[reliability][session]") {
  // Save points from just after the first fit (step 40) to the middle of the second lap.
  std::size_t moves = 0;
  SECTION("centroid predictor, RegionPolicy") {
    rc::prop("round trip", [&] {
      const auto seed = *rc::gen::arbitrary<std::uint64_t>();
      const int saved_at = *rc::gen::inRange(40, 121);
      moves += round_trip_case<predict::CentroidRegionPredictor, memory::RegionPolicy>(seed, saved_at, {}, "centroid.json");
    });
  }
  SECTION("MLP predictor (hidden {8}), RegionPolicy") {
    rc::prop("round trip", [&] {
      const auto seed = *rc::gen::arbitrary<std::uint64_t>();
      const int saved_at = *rc::gen::inRange(40, 121);
      moves += round_trip_case<predict::MlpRegionPredictor, memory::RegionPolicy>(seed, saved_at, tiny_mlp(seed), "mlp.json");
    });
  }
  SECTION("centroid predictor, RtabmapPolicy") {
    rc::prop("round trip", [&] {
      const auto seed = *rc::gen::arbitrary<std::uint64_t>();
      const int saved_at = *rc::gen::inRange(40, 121);
      moves += round_trip_case<predict::CentroidRegionPredictor, memory::RtabmapPolicy>(seed, saved_at, {}, "rtabmap.json");
    });
  }
  REQUIRE(moves > 0);  // the steps after the save did move nodes between WM and LTM
}

TEST_CASE("inconsistent session documents are refused, naming the part and the place", "[reliability][session]") {
  CentroidRegionSession a = fresh<predict::CentroidRegionPredictor, memory::RegionPolicy>();
  for (int i = 0; i < 60; ++i) (void)host_step(a, 20261214, i);
  const nlohmann::json good = io::session_to_json(a);
  auto load = [](const nlohmann::json& j) {
    return io::session_from_json<PoseNode2d, predict::CentroidRegionPredictor, memory::RegionPolicy>(j);
  };
  REQUIRE_NOTHROW(load(good));
  auto refused = [&](nlohmann::json j, const std::string& says) {
    INFO(says);
    REQUIRE_THROWS_WITH(load(j), Catch::Contains(says));
  };
  {
    auto j = good;
    j["schema"] = "regionmem.session/3";
    refused(j, "regionmem.session/3");
  }
  {
    auto j = good;
    j.erase("memory");
    refused(j, "memory: missing");
  }
  {
    auto j = good;  // a memory node placed in a region the clustering does not give it
    for (auto& n : j["memory"]["nodes"])
      if (!n[2].is_null()) {
        n[2] = n[2].get<RegionId>() + 1;
        break;
      }
    refused(j, "but the clustering has it");
  }
  {
    auto j = good;  // an EMA region the predictor does not know
    j["ema"]["scores"].push_back(nlohmann::json::array({4000, 0.5}));
    refused(j, "ema: region 4000");
  }
  {
    auto j = good;
    j["ema"]["scores"][0][1] = 1.5;
    refused(j, "ema: ");
  }
  {
    auto j = good;  // a clustered node the graph does not have
    j["clustering"]["nodes"][0][0] = 999999;
    refused(j, "clustering: ");
  }
  {
    auto j = good;
    j["graph"]["links"].push_back(nlohmann::json::array({10, 10, "odometry"}));
    refused(j, "graph: links[");
  }
  {
    auto j = good;
    j["predictor"]["schema"] = "regionmem.knn/1";
    refused(j, "predictor: ");
  }
}

TEST_CASE("predictor files: atomic save, overflowing numbers are parse errors", "[reliability][predict]") {
  predict::TrainingSet t;
  for (int i = 0; i < 6; ++i) {
    const std::vector<float> d{static_cast<float>(i), 1.0f};
    t.add(d, static_cast<RegionId>(i % 2));
  }
  predict::CentroidRegionPredictor c;
  c.fit(t);
  const std::string path = temp_path("centroid.json");
  io::save_predictor(path, c);
  for (const auto& e : fs::directory_iterator(fs::path(path).parent_path()))
    REQUIRE(e.path().filename().string().rfind(fs::path(path).filename().string() + ".tmp", 0) != 0);
  REQUIRE(nlohmann::json(io::load_predictor<predict::CentroidRegionPredictor>(path)) == nlohmann::json(c));
  std::ofstream(path) << R"({"schema": "regionmem.centroid/1", "regions": [0],)" << "\n"
                      << R"("centroids": [[1e400, 0]]})";
  REQUIRE_THROWS_AS(io::load_predictor<predict::CentroidRegionPredictor>(path), parse_error);
  REQUIRE_THROWS_WITH(io::load_predictor<predict::CentroidRegionPredictor>(path), Catch::Contains(":2:"));
  fs::remove(path);
}
