// SPDX-License-Identifier: BSD-3-Clause
#include <catch2/catch.hpp>

#include "regionmem/eval/detail/replay_core.hpp"
#include "regionmem/eval/synthetic_town.hpp"

using namespace regionmem;
using namespace regionmem::eval;

TEST_CASE("replay core: exploration with unbounded memory on the synthetic town") {
  const auto t = subsample(synthetic_town(1), 1.0);
  const auto nodes = ground_truth_nodes(t);
  const auto gt = ground_truth_events(nodes);
  REQUIRE(gt.events.size() >= 2);
  const AppearanceModel model(1);
  const auto d1 = eval::detail::describe(model, nodes, 1, 1);
  const auto d2 = eval::detail::describe(model, nodes, 1, 2);
  CHECK(d1.at(3)[0] != d2.at(3)[0]);  // fresh observation noise in another pass
  std::size_t calls = 0;
  const AcceptanceRule accept;
  const auto ex = eval::detail::explore(nodes, nodes.size(), d1, gt, 10, accept, clustering::ScatteringParams{},
                                        [&](std::size_t done, std::size_t total) {
                                          CHECK(done == ++calls);
                                          CHECK(total == nodes.size());
                                        });
  CHECK(calls == nodes.size());
  CHECK(ex.graph->size() == nodes.size());
  CHECK(ex.clusterer->node_count() == nodes.size());
  CHECK(ex.clusterer->region_count() > 1);
  // The full search finds every event of the town; every accepted closure passed verification.
  CHECK(ex.tally.events_detected() == gt.events.size());
  CHECK(ex.tally.closures_accepted >= gt.events.size());
  CHECK(ex.tally.false_accepts <= ex.tally.closures_accepted);
  std::size_t loops = 0;
  for (const auto& l : ex.graph->links())
    if (l.kind == LinkKind::loop_closure) {
      ++loops;
      CHECK(eval::detail::verify(nodes[static_cast<std::size_t>(l.a)], nodes[static_cast<std::size_t>(l.b)], accept));
    }
  CHECK(loops == ex.tally.closures_accepted);
  // Candidates: every node older than the STM, at each step.
  std::size_t expected = 0;
  for (std::size_t v = 0; v < nodes.size(); ++v) expected += v > 10 ? v - 10 : 0;
  CHECK(ex.tally.candidates_compared == expected);
}

TEST_CASE("replay core: tally books detections, false accepts and percentiles") {
  std::vector<GroundTruthNode> n;
  for (int i = 0; i < 20; ++i) n.push_back({Eigen::Vector2d(i, 0), 0, double(i), 0});
  for (int i = 0; i < 5; ++i) n.push_back({Eigen::Vector2d(i, 0), 0, 20.0 + i, 0});
  const auto gt = ground_truth_events(n);
  REQUIRE(gt.events.size() == 1);
  eval::detail::Tally t(1);
  t.accepted(gt, 21, 15);  // not a match (15 m away)
  CHECK(t.false_accepts == 1);
  CHECK(t.events_detected() == 0);
  t.accepted(gt, 22, 2);
  CHECK(t.events_detected() == 1);
  CHECK(t.detected_at[0] == 22);
  CHECK(t.closures_accepted == 2);
  t.step_us = {5, 1, 3, 2, 4};
  CHECK(t.step_percentile(0.5) == 3);
  CHECK(t.step_percentile(0.99) == 5);
}
