// SPDX-License-Identifier: BSD-3-Clause
// Strong guarantee of fit() for every shipped trainable predictor (MLP, centroid, kNN, continual):
// a fit that throws — an invalid training set (empty, NaN, mixed dimensions, labels that do not
// match), a bad config or a diverging loss (MLP), a throwing progress callback, or an allocation
// failure injected at every allocation of the fit in turn — leaves the model exactly as it was
// (same JSON document where there is one, same predictions); the retried fit then gives the model
// a fit that never failed gives.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <new>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "regionmem/io/predict_json.hpp"
#include "regionmem/predict/baselines.hpp"
#include "regionmem/predict/continual.hpp"
#include "regionmem/predict/mlp.hpp"
#include "test_reliability_alloc.hpp"

using namespace regionmem;

namespace {

// fit() builds the new model aside and commits it with moves, which must not throw.
static_assert(std::is_nothrow_move_assignable_v<predict::MlpRegionPredictor>);
static_assert(std::is_nothrow_move_assignable_v<predict::CentroidRegionPredictor>);
static_assert(std::is_nothrow_move_assignable_v<predict::KnnRegionPredictor>);
static_assert(std::is_nothrow_move_assignable_v<predict::ContinualRegionPredictor<>>);

/// n samples of 4-d descriptors in `regions` regions; `shift` makes a different set.
predict::TrainingSet blobs(int n, int regions, float shift) {
  predict::TrainingSet t;
  for (int i = 0; i < n; ++i) {
    const int r = i % regions;
    const float a = 0.7f * static_cast<float>(r) + shift, jitter = 0.05f * static_cast<float>(i % 7);
    t.add(std::vector<float>{std::cos(a) + jitter, std::sin(a), 0.3f * static_cast<float>(r), 1.0f - jitter},
          static_cast<RegionId>(r + 1));
  }
  return t;
}

template <class P>
P make() {
  if constexpr (std::is_same_v<P, predict::MlpRegionPredictor>) {
    predict::MlpConfig c;
    c.hidden = {6};
    c.max_epochs = 3;
    c.batch_size = 8;
    c.seed = 7;
    return P(c);
  } else if constexpr (std::is_same_v<P, predict::KnnRegionPredictor>) {
    return P(3);
  } else if constexpr (std::is_same_v<P, predict::ContinualRegionPredictor<>>) {
    predict::ContinualConfig c;
    c.budget = 20;  // the second set overflows it: fit also evicts
    c.min_condition_samples = 5;
    return P(c);
  } else {
    return P();
  }
}

/// Everything observable about a model: its JSON document (continual: its counters and regions)
/// and its scores, bit for bit, on a fixed set of probes.
template <class P>
std::string state_of(const P& p) {
  std::ostringstream s;
  if constexpr (std::is_same_v<P, predict::ContinualRegionPredictor<>>)
    s << p.size() << ' ' << p.seen() << ' ' << p.dimension() << ' ' << p.memory_bytes();
  else
    s << nlohmann::json(p).dump();
  s << std::hexfloat;
  for (int i = 0; i < 6; ++i) {
    const float a = 0.45f * static_cast<float>(i);
    const std::vector<float> probe{std::cos(a), std::sin(a), 0.1f * static_cast<float>(i), 0.5f};
    for (const auto& r : p.predict(probe)) s << ' ' << r.region << ':' << r.score;
  }
  return s.str();
}

}  // namespace

TEMPLATE_TEST_CASE("fit() that refuses its training set leaves the model unchanged", "[reliability][predict][fit]",
                   predict::MlpRegionPredictor, predict::CentroidRegionPredictor, predict::KnnRegionPredictor,
                   predict::ContinualRegionPredictor<>) {
  TestType p = make<TestType>();
  p.fit(blobs(30, 3, 0.0f));
  const std::string before = state_of(p);
  const auto good = blobs(40, 4, 0.2f);
  std::vector<std::pair<const char*, predict::TrainingSet>> bad;
  bad.emplace_back("empty", predict::TrainingSet{});
  {
    auto t = good;  // TrainingSet::add refuses NaN: a host that fills the members directly
    t.descriptors[17][2] = std::numeric_limits<float>::quiet_NaN();
    bad.emplace_back("NaN entry", t);
  }
  {
    auto t = good;
    t.descriptors[9][0] = std::numeric_limits<float>::infinity();
    bad.emplace_back("inf entry", t);
  }
  {
    auto t = good;
    t.descriptors[25].pop_back();
    bad.emplace_back("one descriptor of the wrong dimension", t);
  }
  {
    auto t = good;
    t.regions.pop_back();
    bad.emplace_back("fewer labels than descriptors", t);
  }
  {
    auto t = good;
    t.regions[3] = no_region;
    bad.emplace_back("label no_region", t);
  }
  {
    auto t = good;
    for (auto& d : t.descriptors) d.clear();
    bad.emplace_back("empty descriptors", t);
  }
  for (const auto& [what, t] : bad) {
    INFO(what);
    REQUIRE_THROWS_AS(p.fit(t), regionmem::error);
    REQUIRE(state_of(p) == before);
  }
  p.fit(good);  // and the model still trains normally afterwards
  TestType twin = make<TestType>();
  twin.fit(good);
  REQUIRE(state_of(p) == state_of(twin));
}

TEMPLATE_TEST_CASE("fit() whose progress callback throws leaves the model unchanged", "[reliability][predict][fit]",
                   predict::MlpRegionPredictor, predict::CentroidRegionPredictor, predict::KnnRegionPredictor) {
  TestType p = make<TestType>();
  p.fit(blobs(30, 3, 0.0f));
  const std::string before = state_of(p);
  int calls = 0;
  const predict::ProgressCallback stop = [&](const predict::TrainingProgress& pr) {
    ++calls;
    if (pr.epoch >= 1) throw std::runtime_error("cancelled by the host");
  };
  REQUIRE_THROWS_AS(p.fit(blobs(40, 4, 0.2f), stop), std::runtime_error);
  REQUIRE(calls == 1);
  REQUIRE(state_of(p) == before);
}

TEST_CASE("MLP fit() with a bad config or a diverging loss leaves the model unchanged", "[reliability][predict][fit]") {
  auto p = make<predict::MlpRegionPredictor>();
  p.fit(blobs(30, 3, 0.0f));
  const std::string before = state_of(p);
  const auto good = blobs(40, 4, 0.2f);
  const predict::MlpConfig saved = p.config;
  p.config.batch_size = 0;
  REQUIRE_THROWS_WITH(p.fit(good), Catch::Contains("batch_size 0"));
  p.config = saved;  // (the config is a public tunable, part of the document)
  REQUIRE(state_of(p) == before);
  p.config.learning_rate = 1e30f;  // the loss overflows in the first epoch
  p.config.min_learning_rate = 0;
  REQUIRE_THROWS_WITH(p.fit(good), Catch::Contains("diverged"));
  p.config = saved;
  REQUIRE(state_of(p) == before);
}

TEMPLATE_TEST_CASE("fit() that runs out of memory at any allocation leaves the model unchanged",
                   "[reliability][predict][fit]", predict::MlpRegionPredictor, predict::CentroidRegionPredictor,
                   predict::KnnRegionPredictor, predict::ContinualRegionPredictor<>) {
  // Every operator-new allocation of the fit fails in turn (k = 0, 1, 2, ...); Eigen's own
  // aligned_malloc is not intercepted, the std containers around it are.
  TestType p = make<TestType>();
  p.fit(blobs(30, 3, 0.0f));
  const std::string before = state_of(p);
  const auto next = blobs(40, 4, 0.2f);
  long failures = 0;
  for (long k = 0;; ++k) {
    bool threw = false;
    {
      ArmAllocFailure arm(k);
      try {
        p.fit(next);
      } catch (const std::bad_alloc&) {
        threw = true;
      }
    }
    if (!threw) break;
    ++failures;
    INFO("allocation " << k << " failed");
    REQUIRE(state_of(p) == before);
  }
  INFO(failures << " injected failures");
  REQUIRE(failures >= 1);  // the injection did reach the fit
  TestType twin = make<TestType>();
  twin.fit(next);
  REQUIRE(state_of(p) == state_of(twin));
}
