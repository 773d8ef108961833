// SPDX-License-Identifier: BSD-3-Clause
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "regionmem/eval/gardens_point_replay.hpp"
#include "regionmem/eval/loop_search.hpp"
#include "regionmem/eval/synthetic_town.hpp"

using namespace regionmem;
using namespace regionmem::eval;

TEST_CASE("replay core: exploration with unbounded memory on the synthetic town") {
  const auto t = subsample(synthetic_town(1), 1.0);
  const auto nodes = ground_truth_nodes(t);
  const auto gt = ground_truth_events(nodes);
  REQUIRE(gt.events.size() >= 2);
  const AppearanceModel model(1);
  const auto d1 = eval::describe(model, nodes, 1, 1);
  const auto d2 = eval::describe(model, nodes, 1, 2);
  CHECK(d1.at(3)[0] != d2.at(3)[0]);  // fresh observation noise in another pass
  std::size_t calls = 0;
  const AcceptanceRule accept;
  const auto obs = eval::observe(model, nodes, 1, 1, accept.observation);
  const auto ex = eval::explore(nodes, nodes.size(), d1, obs, gt, 10, accept, clustering::ScatteringParams{},
                                        [&](std::size_t done, std::size_t total) {
                                          CHECK(done == ++calls);
                                          CHECK(total == nodes.size());
                                        });
  CHECK(calls == nodes.size());
  CHECK(ex.graph->size() == nodes.size());
  CHECK(ex.clusterer->node_count() == nodes.size());
  CHECK(ex.clusterer->region_count() > 1);
  // The full search finds every event of the town; every accepted closure passed verification
  // (from the two observations alone).
  CHECK(ex.tally.events_detected() == gt.events.size());
  CHECK(ex.tally.closures_accepted >= gt.events.size());
  CHECK(ex.tally.false_accepts <= ex.tally.closures_accepted);
  std::size_t loops = 0;
  for (const auto& l : ex.graph->links())
    if (l.kind == LinkKind::loop_closure) {
      ++loops;
      CHECK(eval::verify(obs.at(static_cast<std::size_t>(l.b)), obs.at(static_cast<std::size_t>(l.a)), accept));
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
  t.accepted(gt, 21, 15, 14.0);  // not a match (14 m away)
  CHECK(t.false_accepts == 1);
  CHECK(t.false_accept_m == std::vector<double>{14.0});
  CHECK(t.events_detected() == 0);
  t.accepted(gt, 22, 2, 0.0);
  CHECK(t.events_detected() == 1);
  CHECK(t.detected_at[0] == 22);
  CHECK(t.closures_accepted == 2);
  t.step_us = {5, 1, 3, 2, 4};
  CHECK(t.step_percentile(0.5) == 3);
  CHECK(t.step_percentile(0.99) == 5);
}

TEST_CASE("replay core: the per-step summary (loads_per_step) is mean, nearest-rank p95, max and sum") {
  const StepSummary none = summarize_steps({});
  CHECK((none.mean == 0 && none.p95 == 0 && none.max == 0 && none.total == 0));
  std::vector<double> loads(19, 1.0);
  loads.push_back(9.0);  // 20 steps: the 19th smallest is the p95 (ceil(0.95 * 20) = 19)
  const StepSummary s = summarize_steps(loads);
  CHECK(s.total == 28.0);
  CHECK(s.mean == 1.4);
  CHECK(s.p95 == 1.0);
  CHECK(s.max == 9.0);
  loads.push_back(9.0);  // 21 steps: ceil(19.95) = 20, a 9
  CHECK(summarize_steps(loads).p95 == 9.0);
}

#include "regionmem/eval/replay.hpp"

namespace {
eval::ReplayParams fast_params() {
  eval::ReplayParams p;
  p.training_views = 1;
  p.mlp.hidden = {64};
  p.mlp.max_epochs = 8;
  return p;
}
}  // namespace

TEST_CASE("replay: paper protocol on the synthetic town") {
  const auto t = subsample(synthetic_town(1), 1.0);
  const auto p = fast_params();
  const auto r = eval::replay(t, {}, {"rtabmap", "region", "unbounded"}, p);
  REQUIRE(r.policies.size() == 3);
  CHECK(r.nodes.size() == t.sessions[0].poses.size());
  CHECK(r.explored == r.nodes.size());
  CHECK(r.region_of.size() == r.nodes.size());
  CHECK(r.training_samples == r.nodes.size());
  // The default predictor: the shipped default model within its budget of samples.
  CHECK(r.predictor == "default");
  REQUIRE(r.training_samples <= p.adaptive.budget);  // the town is within the budget: every sample kept
  CHECK(r.model_samples == r.training_samples);
  const std::size_t events = r.ground_truth.events.size();
  REQUIRE(events >= 2);
  for (const auto& run : r.policies) {
    INFO(run.name);
    CHECK(run.event_detected.size() == events);
    CHECK(run.events_detected <= events);
    CHECK(run.false_accepts <= run.closures_accepted);
    CHECK(run.closures.size() == run.closures_accepted);
    for (auto [v, h] : run.closures) CHECK(v - h > static_cast<eval::ReplayId>(p.stm_size));
    // Memory's share bounds search's share; every field is in range.
    CHECK(run.events_detected <= run.wm_hit_events);
    CHECK(run.wm_hit_events <= events);
    CHECK(run.correct_closures + run.false_accepts == run.closures_accepted);
    CHECK(run.false_accepts_beyond_15m <= run.false_accepts);
    CHECK(run.false_accept_max_m >= run.false_accept_median_m);
    CHECK(run.predictor_top1 >= 0.0);
    CHECK(run.predictor_top1 <= 1.0);
    CHECK(run.closure_share_of_unbounded >= 0.0);
    if (run.name != "unbounded") {
      CHECK(run.max_wm_size <= p.wm_size);
      CHECK(run.wm_at_snapshot.size() <= p.wm_size);
    }
  }
  const auto& unb = r.policies[2];
  CHECK(unb.closure_share_of_unbounded == 1.0);
  CHECK(unb.retrieved_per_step == 0.0);
  CHECK(r.policies[1].retrieved_per_step > 0.0);
  CHECK(unb.wm_hit_events == events);  // every earlier node is a candidate
  std::size_t expected = 0;
  for (std::size_t v = 0; v < r.nodes.size(); ++v) expected += v > p.stm_size ? v - p.stm_size : 0;
  CHECK(unb.candidates_compared == expected);
  // The region policy keeps the events the full search finds.
  CHECK(r.policies[1].events_detected >= unb.events_detected - 1);
  // Deterministic for a seed (timings aside).
  const auto again = eval::replay(t, {}, {"region"}, p);
  CHECK(again.policies[0].closures == r.policies[1].closures);
  CHECK(again.policies[0].wm_at_snapshot == r.policies[1].wm_at_snapshot);
  CHECK(again.region_of == r.region_of);
}

TEST_CASE("replay: RTAB-Map's rehearsal in the rtabmap and region+rehearsal rows on the synthetic town") {
  const auto t = subsample(synthetic_town(1), 1.0);
  const auto p = fast_params();
  const auto r = eval::replay(t, {}, {"rtabmap", "rtabmap-no-rehearsal", "region", "region+rehearsal"}, p);
  REQUIRE(r.policies.size() == 4);
  const auto& with = r.policies[0];
  const auto& without = r.policies[1];
  const auto& region = r.policies[2];
  const auto& region_r = r.policies[3];
  CHECK(with.rehearsal);
  CHECK(region_r.rehearsal);
  CHECK_FALSE(without.rehearsal);
  CHECK_FALSE(region.rehearsal);
  CHECK(without.rehearsals.compared == 0);
  CHECK(region.rehearsals.compared == 0);
  for (const auto* run : {&with, &region_r}) {
    INFO(run->name);
    CHECK(run->rehearsals.compared <= r.nodes.size() - 1);
    CHECK(run->rehearsals.weight_updates + run->rehearsals.merges <= run->rehearsals.compared);
    CHECK(run->rehearsals.weight_updates > 0);
    // A weight leaves the STM: some WM node has a weight > 0 at some step.
    CHECK(run->rehearsals.max_weighted_wm > 0);
  }
  // The town's keyframes are 1 m apart: never a merge; the region policy does not read weights, so
  // region+rehearsal decides as region does. RTAB-Map's transfers read them: its decisions change.
  CHECK(region_r.rehearsals.merges == 0);
  CHECK(region_r.closures == region.closures);
  CHECK(region_r.wm_at_snapshot == region.wm_at_snapshot);
  CHECK(with.closures != without.closures);
  CHECK(with.rehearsals.weight_to_previous);  // the default: Memory::rehearsalMerge at fa31aff
  // The older Memory::rehearsal's rule: the weight goes to the new keyframe; the same pairs, other decisions.
  auto to_new = p;
  to_new.budget.rehearsal_weight_to_previous = false;
  const auto rn = eval::replay(t, {}, {"rtabmap"}, to_new);
  CHECK_FALSE(rn.policies[0].rehearsals.weight_to_previous);
  CHECK(rn.policies[0].rehearsals.weight_updates == with.rehearsals.weight_updates);
  CHECK(rn.policies[0].rehearsals.max_weighted_wm > 0);
  CHECK(rn.policies[0].closures != with.closures);
}

TEST_CASE("replay: load budget, controls and the raised RTAB-Map row on the synthetic town", "[budget]") {
  const auto t = subsample(synthetic_town(1), 1.0);
  auto p = fast_params();
  p.budget.max_loads = 4;
  p.budget.region_order = memory::RegionOrder::spread;
  p.budget.raised_retrieved = 5;
  p.budget.raised_local_retrieved = 3;
  const std::vector<std::string> rows{"region", "region-oldest-first", "random", "random-uncapped", "oracle-region",
                                      "rtabmap", "rtabmap-raised", "unbounded"};
  const auto names = replay_policy_names();
  for (const auto& n : rows) CHECK(std::find(names.begin(), names.end(), n) != names.end());
  const auto r = eval::replay(t, {}, rows, p);
  REQUIRE(r.policies.size() == rows.size());
  const std::size_t steps = r.nodes.size();
  for (const auto& run : r.policies) {
    INFO(run.name);
    CHECK(run.loads_total == static_cast<std::size_t>(std::llround(run.retrieved_per_step * static_cast<double>(steps))));
    CHECK(static_cast<double>(run.loads_max) >= run.loads_p95);
    CHECK(run.loads_p95 >= 0.0);
    const bool own_budget = run.name == "random-uncapped" || run.name == "rtabmap-raised" || run.name == "unbounded";
    if (!own_budget) {
      CHECK(run.max_loads == 4u);
      CHECK(run.loads_max <= 4u);
    }
  }
  auto row = [&](const std::string& n) -> const PolicyRun& {
    return *std::find_if(r.policies.begin(), r.policies.end(), [&](const PolicyRun& x) { return x.name == n; });
  };
  CHECK(row("region").loads_max == 4u);  // the budget binds on the town
  CHECK(row("random-uncapped").max_loads == 0u);
  CHECK(row("random-uncapped").loads_max > 4u);
  CHECK(row("rtabmap-raised").loads_max <= 8u);  // 5 + 3
  CHECK(row("rtabmap-raised").loads_max > row("rtabmap").loads_max);
  CHECK(row("rtabmap").loads_max <= 4u);  // RTAB-Map's own 2 + 2
  CHECK(row("unbounded").loads_total == 0u);
  // The oracle ranks the true region first at every node; the random scores rarely do.
  CHECK(row("oracle-region").predictor_top1 == 1.0);
  CHECK(row("random").predictor_top1 < 0.2);
  CHECK(row("region").predictor_top1 > 0.8);
  // Deterministic for the control seed; a budget no step reaches decides as the uncapped setting.
  const auto again = eval::replay(t, {}, {"random"}, p);
  CHECK(again.policies[0].closures == row("random").closures);
  auto free = fast_params();
  auto high = free;
  high.budget.max_loads = 100000;
  const auto rf = eval::replay(t, {}, {"region"}, free);
  const auto rh = eval::replay(t, {}, {"region"}, high);
  CHECK(rf.policies[0].closures == rh.policies[0].closures);
  CHECK(rf.policies[0].loads_total == rh.policies[0].loads_total);
  CHECK(rf.policies[0].loads_max > 4u);  // uncapped, the region policy loads more than 4 in some step
  CHECK_THROWS_WITH(eval::replay(t, {}, {"randm"}, p), Catch::Contains("random-uncapped"));
}

TEST_CASE("replay: sessions protocol and bad input") {
  // Two drives of the same town: the second relocalises against the first.
  auto t = subsample(synthetic_town(1), 1.0);
  auto second = t.sessions[0];
  second.id = 2;
  for (auto& pose : second.poses) pose.stamp += 1e5;
  second.poses.resize(second.poses.size() / 3);
  t.sessions.push_back(second);
  auto p = fast_params();
  p.protocol = eval::ReplayProtocol::sessions;
  const auto r = eval::replay(t, {1, 2}, {"region", "unbounded"}, p);
  CHECK(r.explored == t.sessions[0].poses.size());
  CHECK(r.evaluated_from == r.explored);
  REQUIRE(!r.ground_truth.events.empty());
  for (const auto& e : r.ground_truth.events) CHECK(e.session == 1);
  CHECK(r.policies[1].events_detected >= 1);
  // A binding budget: at most max(k, budget / R) samples per region, and the replay still runs.
  auto tight = p;
  tight.adaptive.budget = 2 * r.regions;
  const auto b = eval::replay(t, {1, 2}, {"region"}, tight);
  CHECK(b.model_samples <= r.regions * tight.adaptive.k);
  CHECK(b.model_samples < r.model_samples);
  CHECK(b.policies[0].predictor_top1 >= 0.0);
  CHECK(r.policies[0].nodes_added == r.nodes.size() - r.explored);
  // Localization mode: the second drive adds no node and relocalises against the first alone.
  auto loc = p;
  loc.localization = true;
  const auto l = eval::replay(t, {1, 2}, {"region", "unbounded"}, loc);
  REQUIRE(l.policies.size() == 2);
  for (const auto& run : l.policies) {
    CHECK(run.nodes_added == 0);
    CHECK(run.candidates_compared > 0);
    for (const auto& [query, match] : run.closures) {
      CHECK(static_cast<std::size_t>(query) >= l.explored);
      CHECK(static_cast<std::size_t>(match) < l.explored);
    }
  }
  CHECK(l.policies[0].events_detected >= 1);
  loc.protocol = eval::ReplayProtocol::paper;
  CHECK_THROWS_WITH(eval::replay(t, {}, {"region"}, loc),
                    Catch::Contains("localization mode needs the sessions protocol"));
  CHECK_THROWS_AS(eval::replay(t, {1, 2}, {"lru"}, p), invalid_argument);
  CHECK_THROWS_AS(eval::replay(t, {1}, {"region"}, p), invalid_argument);
  p.wm_size = 0;
  CHECK_THROWS_AS(eval::replay(t, {1, 2}, {"region"}, p), invalid_argument);
}

#include "regionmem/memory/policies.hpp"
#include "regionmem/predict/baselines.hpp"
#include "regionmem/region_memory.hpp"

TEST_CASE("replay: a wrong loop closure does not corrupt the memory manager's invariants", "[hostile]") {
  // A drive along a line; at node 60 the host accepts a closure to node 5, 55 m away (what an
  // aliased facade does). It becomes a loop link: the clusterer may merge regions through it, the
  // memory sees the moves; the memory's invariants hold afterwards and the drive goes on.
  using RM = RegionMemory<PoseNode2d, predict::CentroidRegionPredictor, memory::RegionPolicy>;
  RegionMemoryParams prm;
  prm.memory.capacity = 12;
  prm.memory.stm_size = 3;
  prm.clustering.desired_cardinality = 6;
  prm.clustering.radius_upper_bound = 20;
  prm.clustering.mode = clustering::ClusteringMode::dynamic_regions;
  RM rm(prm);
  const std::vector<float> d{1, 0};
  for (std::int64_t i = 0; i < 120; ++i) {
    PoseNode2d n;
    n.id = i;
    n.position = Eigen::Vector2d(static_cast<double>(i), 0);
    (void)rm.add_keyframe(n, d);
    const auto c = rm.candidates();
    const bool wrong = i == 60 || i == 90;
    std::optional<std::int64_t> h;
    if (!c.empty()) h = wrong ? c.front() : c.back();
    if (wrong) REQUIRE((rm.graph().position(i) - rm.graph().position(*h)).norm() > 15.0);
    if (wrong) CHECK(rm.add_loop_closure(*h, i));
    (void)rm.decide(h, wrong);
    const auto& m = rm.memory();
    CHECK(m.wm_size() <= prm.memory.capacity);
    // Every node in exactly one place, in the region the clusterer has it.
    std::size_t placed = 0;
    for (std::int64_t k = 0; k <= i; ++k) {
      CHECK(m.region_of(k) == rm.clusterer().region_of(k));
      ++placed;
    }
    CHECK(placed == m.size());
  }
}

namespace {
/// A GardensPoint-like data set: `n` places around a closed route; a map walk and a second walk
/// that see each place as its own random unit vector plus independent noise (and, for the second
/// walk, a shift of condition).
struct WalkSet {
  std::vector<std::vector<float>> map, walk;
  std::vector<Eigen::Vector2d> route;
};
WalkSet walk_set(std::size_t n, std::size_t dim, float noise, float shift) {
  WalkSet w;
  HashStream rng{77};
  std::vector<std::vector<float>> place(n, std::vector<float>(dim)), cond(n, std::vector<float>(dim));
  for (std::size_t i = 0; i < n; ++i) {
    // Consecutive places share part of their look (as consecutive images do).
    for (std::size_t d = 0; d < dim; ++d) {
      place[i][d] = static_cast<float>(rng.normal()) + (i > 0 ? 0.5f * place[i - 1][d] : 0.0f);
      cond[i][d] = static_cast<float>(rng.normal());
    }
    const double a = 2 * std::numbers::pi * static_cast<double>(i) / static_cast<double>(n);
    w.route.emplace_back(0.5 + 0.5 * std::cos(a), 0.5 + 0.5 * std::sin(a));
  }
  for (std::size_t i = 0; i < n; ++i) {
    std::vector<float> a(dim), b(dim);
    for (std::size_t d = 0; d < dim; ++d) {
      a[d] = std::abs(place[i][d] + noise * static_cast<float>(rng.normal()));  // non-negative, like pooled CNN features
      b[d] = std::abs(place[i][d] + shift * cond[i][d] + noise * static_cast<float>(rng.normal()));
    }
    w.map.push_back(a);
    w.walk.push_back(b);
  }
  return w;
}
GardensPointParams small_gp_params() {
  GardensPointParams p;
  p.wm_size = 8;
  p.stm_size = 3;
  p.mlp.hidden = {32};
  p.mlp.max_epochs = 80;
  p.similarity_threshold = 0.9;
  p.scattering.desired_cardinality = 8;
  return p;
}
}  // namespace

TEST_CASE("replay: GardensPoint-style relocalisation against a map walk") {
  const auto w = walk_set(60, 32, 0.2f, 0.2f);
  const auto prm = small_gp_params();
  std::size_t progress_calls = 0;
  const auto r = replay_gardens_point(w.map, w.walk, w.route, "walk", {"rtabmap", "region", "unbounded"}, prm,
                                      [&](std::string_view, std::size_t done, std::size_t total) {
                                        CHECK(done <= total);
                                        ++progress_calls;
                                      });
  CHECK(progress_calls > 0);
  REQUIRE(r.policies.size() == 3u);
  INFO("predictor top-1 " << r.predictor_top1 << ", regions " << r.regions << ", rtabmap " << r.policies[0].wm_top1_true
                          << ", region " << r.policies[1].wm_top1_true << ", unbounded " << r.policies[2].wm_top1_true);
  CHECK(r.map_images == 60u);
  CHECK(r.walk_images == 60u);
  CHECK(r.regions > 1u);
  CHECK(r.region_of.size() == 60u);
  const auto& unbounded = r.policies[2];
  CHECK(unbounded.run.name == "unbounded");
  // Unbounded compares every map node at every image: its best candidate is the ceiling.
  CHECK(unbounded.run.candidates_compared == 60u * 60u);
  CHECK(unbounded.wm_top1_true >= 50u);
  for (const auto& p : r.policies) {
    REQUIRE(p.images.size() == 60u);
    std::size_t true_best = 0, accepted = 0;
    for (std::size_t i = 0; i < p.images.size(); ++i) {
      const auto& im = p.images[i];
      CHECK(im.best < 60);  // only the map's nodes are compared
      const bool truly = im.best >= 0 && std::abs(im.best - static_cast<std::int64_t>(i)) <= 2;
      CHECK(im.best_true == truly);
      CHECK(im.accepted == (im.best >= 0 && im.best_similarity >= prm.similarity_threshold));
      if (im.best_true) CHECK(im.match_in_wm);
      true_best += im.best_true;
      accepted += im.accepted;
    }
    CHECK(p.wm_top1_true == true_best);
    CHECK(p.run.closures_accepted == accepted);
    CHECK(p.run.correct_closures + p.run.false_accepts == accepted);
    if (p.run.name == "region") CHECK(p.run.max_wm_size <= prm.wm_size + 1);
    CHECK(p.wm_top1_true <= unbounded.wm_top1_true + 2);
  }
  // The region policy keeps the predicted region's map nodes in a WM of 8: far above RTAB-Map's,
  // whose local retrieval has no link from the walk to the map before a first closure.
  CHECK(r.policies[1].wm_top1_true >= unbounded.wm_top1_true * 7 / 10);
  CHECK(r.policies[1].wm_top1_true > r.policies[0].wm_top1_true);
  // Deterministic for a seed.
  const auto again = replay_gardens_point(w.map, w.walk, w.route, "walk", {"region"}, prm);
  CHECK(again.policies[0].wm_top1_true == r.policies[1].wm_top1_true);
  CHECK(again.policies[0].run.closures == r.policies[1].run.closures);
}

TEST_CASE("replay: GardensPoint replay refuses bad input", "[hostile]") {
  const auto w = walk_set(20, 8, 0.3f, 0.4f);
  const auto prm = small_gp_params();
  const std::vector<std::string> pol{"region"};
  auto route = w.route;
  route.pop_back();
  CHECK_THROWS_WITH(replay_gardens_point(w.map, w.walk, route, "x", pol, prm), Catch::Contains("19 route positions for 20"));
  route = w.route;
  route[3].x() = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(replay_gardens_point(w.map, w.walk, route, "x", pol, prm), non_finite_value);
  auto walk = w.walk;
  walk[5].pop_back();
  CHECK_THROWS_WITH(replay_gardens_point(w.map, walk, w.route, "x", pol, prm), Catch::Contains("expected 8"));
  walk = w.walk;
  walk[2][1] = std::numeric_limits<float>::infinity();
  CHECK_THROWS_AS(replay_gardens_point(w.map, walk, w.route, "x", pol, prm), non_finite_value);
  walk = w.walk;
  walk.push_back(walk.back());
  CHECK_THROWS_WITH(replay_gardens_point(w.map, walk, w.route, "x", pol, prm), Catch::Contains("more than the map"));
  CHECK_THROWS_AS(replay_gardens_point(w.map, w.walk, w.route, "x", {"lru"}, prm), invalid_argument);
  CHECK_THROWS_AS(replay_gardens_point({}, w.walk, w.route, "x", pol, prm), invalid_argument);
  auto bad = prm;
  bad.similarity_threshold = 1.5;
  CHECK_THROWS_AS(replay_gardens_point(w.map, w.walk, w.route, "x", pol, bad), invalid_argument);
  bad = prm;
  bad.metres_per_unit = 0;
  CHECK_THROWS_AS(replay_gardens_point(w.map, w.walk, w.route, "x", pol, bad), invalid_argument);
}
