// SPDX-License-Identifier: BSD-3-Clause
// ContinualRegionPredictor (predict/continual.hpp) and the online protocol (eval/online.hpp).
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <algorithm>
#include <cstdint>
#include <limits>
#include <vector>

#include "regionmem/eval/online.hpp"
#include "regionmem/eval/synthetic_town.hpp"
#include "regionmem/predict/continual.hpp"

using namespace regionmem;
using Model = predict::ContinualRegionPredictor<std::int64_t>;

namespace {
std::vector<float> unit(std::size_t d, std::size_t axis, float other = 0.0f) {
  std::vector<float> v(d, other);
  v[axis] = 1.0f;
  return v;
}
predict::ContinualConfig plain(std::size_t budget = 100) {
  predict::ContinualConfig c;
  c.budget = budget;
  c.standardize = false;
  return c;
}
}  // namespace

TEST_CASE("continual: new regions become outputs without a refit", "[continual]") {
  Model m(plain());
  CHECK(m.dimension() == 0);
  CHECK_THROWS_AS(m.predict(std::vector<float>(4, 1.0f)), invalid_argument);
  m.add(0, unit(4, 0), 3);
  CHECK(m.dimension() == 4);
  CHECK(m.regions() == std::vector<RegionId>{3});
  m.add(1, unit(4, 1), 7);
  CHECK(m.regions() == std::vector<RegionId>{3, 7});
  const auto s = m.predict(unit(4, 1));
  REQUIRE(s.size() == 2);
  CHECK(s[0].region == 3);
  CHECK(s[1].region == 7);
  CHECK(s[1].score > s[0].score);
  for (const auto& x : s) CHECK((x.score >= 0 && x.score <= 1));
}

TEST_CASE("continual: bad input leaves the model unchanged", "[continual]") {
  Model m(plain());
  m.add(0, unit(3, 0), 1);
  CHECK_THROWS_AS(m.add(1, unit(4, 0), 1), dimension_mismatch);
  CHECK_THROWS_AS(m.add(1, unit(3, 0), no_region), invalid_argument);
  std::vector<float> bad = unit(3, 1);
  bad[2] = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(m.add(1, bad, 2), non_finite_value);
  CHECK_THROWS_AS(m.predict(bad), non_finite_value);
  CHECK(m.size() == 1);
  CHECK(m.regions() == std::vector<RegionId>{1});
  predict::ContinualConfig c;
  c.budget = 0;
  CHECK_THROWS_AS(Model(c), invalid_argument);
}

TEST_CASE("continual: moves relabel stored samples, removals drop outputs", "[continual]") {
  Model m(plain());
  m.add(10, unit(3, 0), 0);
  m.add(11, unit(3, 1), 0);
  m.add(12, unit(3, 2), 1);
  RegionChanges<std::int64_t> ch;
  ch.moved.push_back({11, 0, 1});
  m.apply(ch);
  CHECK(m.samples_of(0) == 1);
  CHECK(m.samples_of(1) == 2);
  const auto s = m.predict(unit(3, 1));
  CHECK(std::max_element(s.begin(), s.end(), [](auto a, auto b) { return a.score < b.score; })->region == 1);
  RegionChanges<std::int64_t> rm;
  rm.removed.push_back(0);
  m.apply(rm);
  CHECK(m.regions() == std::vector<RegionId>{1});
  CHECK(m.size() == 2);
}

TEST_CASE("continual: the replay memory keeps its budget, per region balanced", "[continual]") {
  rc::prop("size <= budget; a region with samples offered never drops below budget / regions", [] {
    const auto budget = *rc::gen::inRange<std::size_t>(4, 40);
    const auto regions = *rc::gen::inRange<std::size_t>(1, 5);
    const auto order = *rc::gen::container<std::vector<std::size_t>>(200, rc::gen::inRange<std::size_t>(0, regions));
    Model m(plain(budget));
    std::vector<std::size_t> offered(regions, 0);
    for (std::size_t i = 0; i < order.size(); ++i) {
      m.add(static_cast<std::int64_t>(i), unit(6, order[i] % 6, 0.1f), static_cast<RegionId>(order[i]));
      ++offered[order[i]];
      RC_ASSERT(m.size() <= budget);
    }
    for (std::size_t r = 0; r < regions; ++r)
      RC_ASSERT(m.samples_of(static_cast<RegionId>(r)) >= std::min(offered[r], budget / regions));
  });
}

TEST_CASE("continual: per-condition standardisation removes a condition shift", "[continual]") {
  // Region r: axis r; condition 1 adds a large constant offset to every entry.
  predict::ContinualConfig c;
  c.min_condition_samples = 4;
  c.temperature = 50;
  Model m(c);
  const std::size_t d = 8;
  std::uint64_t k = 0;
  for (int rep = 0; rep < 4; ++rep)
    for (std::size_t r = 0; r < d; ++r) m.add(static_cast<std::int64_t>(k++), unit(d, r), static_cast<RegionId>(r));
  m.refresh();
  m.set_condition(1);
  std::vector<std::vector<float>> night;
  for (std::size_t r = 0; r < d; ++r) {
    auto v = unit(d, r, 0.0f);
    for (float& x : v) x += 5.0f;
    night.push_back(v);
  }
  for (int rep = 0; rep < 4; ++rep)
    for (const auto& v : night) m.observe(v);  // unlabelled
  std::size_t hit = 0;
  for (std::size_t r = 0; r < d; ++r) {
    const auto s = m.predict(night[r]);
    hit += std::max_element(s.begin(), s.end(), [](auto a, auto b) { return a.score < b.score; })->region == r;
  }
  CHECK(hit == d);
}

TEST_CASE("online protocol: one pass on the synthetic town finds loops and learns regions", "[continual]") {
  const auto town = eval::subsample(eval::synthetic_town(1), 1.0);
  eval::OnlineParams op;
  op.replay.wm_size = 50;
  const auto r = eval::replay_online(town, {}, {"region", "unbounded"}, op);
  REQUIRE(r.replay.policies.size() == 2);
  REQUIRE(r.cost.size() == 2);
  const auto events = r.replay.ground_truth.events.size();
  REQUIRE(events > 0);
  CHECK(r.replay.policies[1].events_detected >= r.replay.policies[0].events_detected);
  CHECK(r.replay.policies[0].max_wm_size <= 50 + 5);
  CHECK(r.cost[0].stored_samples > 0);
  CHECK(r.cost[0].stored_samples <= op.continual.budget);
  CHECK(r.cost[0].model_regions > 1);
  CHECK(r.replay.policies[0].events_detected * 2 >= events);
  CHECK_THROWS_AS(eval::replay_online(town, {}, {"nope"}, op), invalid_argument);
}
