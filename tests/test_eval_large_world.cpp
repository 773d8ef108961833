// SPDX-License-Identifier: BSD-3-Clause
// eval/large_world.hpp: the streamed large-world drive and its on-line ground truth.
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <cmath>
#include <numbers>

#include "regionmem/eval/large_world.hpp"

using namespace regionmem;
using namespace regionmem::eval;

TEST_CASE("large world: deterministic from the seed, seeds differ") {
  const auto a = large_world_nodes(7, 500), b = large_world_nodes(7, 500), c = large_world_nodes(8, 500);
  REQUIRE(a.size() == 500);
  bool differs = false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    CHECK(a[i].position == b[i].position);
    CHECK(a[i].heading == b[i].heading);
    differs = differs || a[i].position != c[i].position;
  }
  CHECK(differs);
}

TEST_CASE("large world: the stream equals the materialised nodes") {
  LargeWorld w(3);
  const auto all = large_world_nodes(3, 300);
  for (std::size_t i = 0; i < all.size(); ++i) {
    const auto n = w.next();
    REQUIRE(n.position == all[i].position);
    CHECK(n.stamp == static_cast<double>(i));
  }
  CHECK(w.emitted() == 300);
}

TEST_CASE("large world: nodes step along roads inside the network, heading along the motion") {
  rc::prop("consecutive nodes are about `step` apart and stay in the lattice", [](std::uint16_t seed8) {
    LargeWorldParams p;
    p.grid = 6;
    const auto nodes = large_world_nodes(seed8, 400, p);
    const double lo = -p.jitter - p.lane_offset - 1e-9, hi = static_cast<double>(p.grid - 1) * p.block + p.jitter + p.lane_offset + 1e-9;
    for (std::size_t i = 0; i < nodes.size(); ++i) {
      RC_ASSERT(nodes[i].position.x() >= lo);
      RC_ASSERT(nodes[i].position.x() <= hi);
      RC_ASSERT(nodes[i].position.y() >= lo);
      RC_ASSERT(nodes[i].position.y() <= hi);
      if (i == 0) continue;
      const double d = (nodes[i].position - nodes[i - 1].position).norm();
      // Straight road: exactly `step`; across an intersection the corner cuts it short, a lane change adds at most 2 offsets.
      RC_ASSERT(d <= p.step + 2 * p.lane_offset + 1e-9);
      if (angle_difference(nodes[i].heading, nodes[i - 1].heading) < 1e-12) RC_ASSERT(std::abs(d - p.step) < 1e-6);
    }
  });
}

TEST_CASE("large world: revisits at short and long delays") {
  LargeWorldParams p;
  p.grid = 10;
  const auto nodes = large_world_nodes(1, 20000, p);
  StreamedLoopTruth truth;
  std::size_t short_gap = 0, long_gap = 0;
  GroundTruthParams gp;
  for (std::size_t i = 0; i < nodes.size(); ++i) truth.add(nodes[i]);
  // Delay since the previous visit of the same place, on matched nodes of a sample.
  for (std::size_t i = 0; i < nodes.size(); i += 37) {
    if (!truth.matched(i)) continue;
    std::size_t last = 0;
    for (std::size_t j = 0; j < i; ++j)
      if (truth.is_match(i, j)) last = j;
    const std::size_t delay = i - last;
    if (delay < 300) ++short_gap;
    if (delay > 3000) ++long_gap;
  }
  CHECK(short_gap > 0);
  CHECK(long_gap > 0);
  CHECK(truth.events().size() > 5);
}

TEST_CASE("streamed ground truth equals ground_truth_events") {
  LargeWorldParams p;
  p.grid = 5;
  const auto nodes = large_world_nodes(11, 3000, p);
  const auto gt = ground_truth_events(nodes);
  StreamedLoopTruth truth;
  for (const auto& n : nodes) (void)truth.add(n);
  REQUIRE(truth.size() == nodes.size());
  std::size_t matched = 0;
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    REQUIRE(truth.matched(i) == gt.has_match(i));
    matched += gt.has_match(i) ? 1 : 0;
    for (std::size_t j : gt.matches[i]) REQUIRE(truth.is_match(i, j));
    REQUIRE(truth.event_of(i) == gt.event_of[i]);
  }
  CHECK(truth.matched_count() == matched);
  REQUIRE(truth.events().size() == gt.events.size());
  for (std::size_t e = 0; e < gt.events.size(); ++e) {
    CHECK(truth.events()[e].first == gt.events[e].first);
    CHECK(truth.events()[e].last == gt.events[e].last);
    CHECK(truth.events()[e].matched == gt.events[e].matched);
  }
  CHECK(matched > 0);
}

TEST_CASE("large world: invalid parameters throw") {
  LargeWorldParams p;
  p.grid = 1;
  CHECK_THROWS_AS(LargeWorld(1, p), invalid_argument);
  p = {};
  p.jitter = p.block;
  CHECK_THROWS_AS(LargeWorld(1, p), invalid_argument);
  p = {};
  p.step = 0;
  CHECK_THROWS_AS(LargeWorld(1, p), invalid_argument);
  p = {};
  p.levy_exponent = std::nan("");
  CHECK_THROWS_AS(LargeWorld(1, p), invalid_argument);
}
