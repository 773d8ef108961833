// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the one-pass online protocol (issue #9, docs/continual.md). No exploration pass and
// no offline training: every node is seen once, WM = wm_size from the first node, the clusterer
// runs on the evaluated map (odometry poses, accepted loop links) and a
// predict::ContinualRegionPredictor learns from the map as it grows.
//
// One step for node v (timed, microseconds), per policy, each policy on its own map and model:
//   1. add v and its odometry link; the clusterer places v (RegionChanges);
//   2. prediction of v's descriptor (+ EMA) once the model holds a sample;
//   3. loop search over the WM candidates, acceptance (replay.hpp's rule); an accepted closure
//      becomes a loop link the clusterer takes in (its moves join the step's RegionChanges);
//   4. the model applies the changes (moves relabel stored samples); the memory manager steps
//      with the same changes and the scores;
//   5. node v - learn_delay enters the model with its current region (a node is learnt only once
//      it is old enough not to be the robot's own recent past: with learn_delay >= stm_size the
//      model never points at the nodes the search cannot use anyway);
//   6. every refresh_every nodes the model's refresh() (timed separately: update_us_*).
// Multi-session: sessions are concatenated; the model's condition = the session index; ground
// truth counts matches against earlier sessions only (as the sessions protocol does).
// Result: eval::ReplayResult (the same JSON as the other protocols); region_of / regions: the
// final clustering of the first policy's map; exploration_top1: top-1 of the smoothed prediction
// on nodes with a ground-truth match (truth: the region of the nearest match at that time).
// Complexity per step: O(|WM|·D + B·D) (+ O(B·D) per refresh). Failure modes as replay().
#pragma once

#include <chrono>
#include <cstddef>
#include <string>
#include <vector>

#include "regionmem/eval/replay.hpp"
#include "regionmem/predict/continual.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

struct OnlineParams {
  ReplayParams replay{};                 ///< wm_size, stm_size, seed, appearance, acceptance, ...
  predict::ContinualConfig continual{};  ///< the model
  std::size_t learn_delay = 10;          ///< nodes between a node's creation and its learning
  std::size_t refresh_every = 10;        ///< nodes between refresh() calls (>= 1)
  void validate() const {
    replay.validate();
    continual.validate();
    if (refresh_every == 0) throw invalid_argument("OnlineParams: refresh_every must be >= 1");
  }
};

/// Cost of the model's updates in one policy's run.
struct OnlineCost {
  std::string policy;
  double add_us_mean = 0;        ///< add() of one sample
  double refresh_us_p50 = 0, refresh_us_p99 = 0;
  double predict_us_p50 = 0;
  std::size_t stored_samples = 0;
  std::size_t model_bytes = 0;
  std::size_t model_regions = 0;
  double top1 = 0;               ///< top-1 on matched nodes (see above)
  std::size_t top1_nodes = 0;
};

struct OnlineResult {
  ReplayResult replay;
  std::vector<OnlineCost> cost;  ///< per policy, in order
};

namespace detail {

[[nodiscard]] inline double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const auto k = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size())));
  const std::size_t idx = k == 0 ? 0 : k - 1;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(idx), v.end());
  return v[idx];
}

inline void append_changes(RegionChanges<ReplayId>& into, const RegionChanges<ReplayId>& c) {
  into.created.insert(into.created.end(), c.created.begin(), c.created.end());
  into.assigned.insert(into.assigned.end(), c.assigned.begin(), c.assigned.end());
  into.moved.insert(into.moved.end(), c.moved.begin(), c.moved.end());
  into.removed.insert(into.removed.end(), c.removed.begin(), c.removed.end());
}

template <class Policy>
PolicyRun run_online(const std::string& name, Policy policy, const std::vector<GroundTruthNode>& nodes,
                     const GroundTruth& gt, const OnlineParams& op, const DescriptorTable& desc, std::size_t snapshot,
                     const ReplayProgress& progress, OnlineCost& cost, std::vector<RegionId>* regions_out) {
  const ReplayParams& prm = op.replay;
  ReplayGraph graph;
  graph.reserve(nodes.size());
  clustering::ScatteringClusterer<ReplayGraph, Euclidean> clusterer(graph, prm.scattering);
  memory::MemoryParams mp;
  mp.capacity = prm.wm_size;
  mp.stm_size = prm.stm_size;
  memory::WorkingMemory<ReplayGraph, Policy> wm(graph, mp, std::move(policy));
  predict::ContinualRegionPredictor<ReplayId> model(op.continual);
  predict::EmaFilter ema(static_cast<float>(prm.ema_alpha));
  Odometry odo(prm.seed, prm.odometry_heading_noise, prm.odometry_scale_noise);
  Tally tally(gt.events.size());
  PolicyRun run;
  run.name = name;
  std::vector<double> refresh_us, predict_us;
  double add_us = 0;
  std::size_t adds = 0, hit = 0, known = 0;
  using clock = std::chrono::steady_clock;
  for (std::size_t v = 0; v < nodes.size(); ++v) {
    const auto t0 = clock::now();
    const auto [p, h] = odo.advance(nodes, v);
    add_replay_node(graph, nodes, v, p, h);
    RegionChanges<ReplayId> ch = clusterer.add_node(static_cast<ReplayId>(v));
    model.set_condition(static_cast<std::uint32_t>(nodes[v].session));
    std::vector<ScoredRegion> scores;
    if (model.size() > 0) {
      const auto tp = clock::now();
      scores = ema.update(model.predict(desc.at(v)));
      predict_us.push_back(std::chrono::duration<double, std::micro>(clock::now() - tp).count());
      if (!gt.matches[v].empty() && !scores.empty()) {
        ++known;
        hit += std::min_element(scores.begin(), scores.end(), more_likely)->region ==
               clusterer.region_of(static_cast<ReplayId>(gt.matches[v].front()));
      }
    }
    SearchResult best;
    wm.for_each_candidate([&](ReplayId c) { best.consider(c, dot(desc.at(v), desc.at(static_cast<std::size_t>(c)))); });
    tally.candidates_compared += best.compared;
    bool accepted = false;
    if (accepts(best, nodes, v, prm.accept)) {
      accepted = true;
      if (graph.add_link(best.best, static_cast<ReplayId>(v), LinkKind::loop_closure))
        append_changes(ch, clusterer.add_link(best.best, static_cast<ReplayId>(v)));
      const auto& hn = graph.node(best.best);
      odo.relocalise(nodes, v, static_cast<std::size_t>(best.best), hn.position, hn.heading);
      tally.accepted(gt, v, static_cast<std::size_t>(best.best));
      run.closures.emplace_back(static_cast<ReplayId>(v), best.best);
    }
    model.apply(ch);
    memory::StepInput<ReplayId> in(static_cast<ReplayId>(v), ch);
    if (best.best >= 0) in.with_hypothesis(best.best);
    in.with_scores(scores);
    in.with_loop_closure(accepted);
    (void)wm.step(in);
    if (v >= op.learn_delay) {
      const std::size_t u = v - op.learn_delay;
      const auto ta = clock::now();
      model.set_condition(static_cast<std::uint32_t>(nodes[u].session));
      model.add(static_cast<ReplayId>(u), desc.at(u), clusterer.region_of(static_cast<ReplayId>(u)));
      model.set_condition(static_cast<std::uint32_t>(nodes[v].session));
      add_us += std::chrono::duration<double, std::micro>(clock::now() - ta).count();
      ++adds;
    }
    if ((v + 1) % op.refresh_every == 0) {
      const auto tr = clock::now();
      model.refresh();
      refresh_us.push_back(std::chrono::duration<double, std::micro>(clock::now() - tr).count());
    }
    tally.step_us.push_back(std::chrono::duration<double, std::micro>(clock::now() - t0).count());
    tally.wm(best.compared);
    if (v == snapshot) wm.for_each_candidate([&](ReplayId c) { run.wm_at_snapshot.push_back(c); });
    if (progress) progress(name, v + 1, nodes.size());
  }
  run.events_detected = tally.events_detected();
  run.closures_accepted = tally.closures_accepted;
  run.false_accepts = tally.false_accepts;
  run.mean_wm_size = tally.mean_wm();
  run.max_wm_size = tally.wm_max;
  run.candidates_compared = tally.candidates_compared;
  run.us_per_step_p50 = tally.step_percentile(0.5);
  run.us_per_step_p99 = tally.step_percentile(0.99);
  run.event_detected = tally.event_detected;
  std::sort(run.wm_at_snapshot.begin(), run.wm_at_snapshot.end());
  cost.policy = name;
  cost.add_us_mean = adds ? add_us / static_cast<double>(adds) : 0.0;
  cost.refresh_us_p50 = percentile(refresh_us, 0.5);
  cost.refresh_us_p99 = percentile(refresh_us, 0.99);
  cost.predict_us_p50 = percentile(predict_us, 0.5);
  cost.stored_samples = model.size();
  cost.model_bytes = model.memory_bytes();
  cost.model_regions = model.regions().size();
  cost.top1 = known ? static_cast<double>(hit) / static_cast<double>(known) : 0.0;
  cost.top1_nodes = known;
  if (regions_out) {
    regions_out->clear();
    for (std::size_t i = 0; i < nodes.size(); ++i) regions_out->push_back(clusterer.region_of(static_cast<ReplayId>(i)));
  }
  return run;
}

}  // namespace detail

/// The online protocol over `sessions` of `trajectory` (empty = all); `op.replay.protocol` is
/// ignored. Policies as replay().
[[nodiscard]] inline OnlineResult replay_online(const Trajectory& trajectory, const std::vector<int>& sessions,
                                                const std::vector<std::string>& policies, const OnlineParams& op,
                                                const ReplayProgress& progress = {}) {
  op.validate();
  const auto known_names = replay_policy_names();
  for (const auto& p : policies)
    if (std::find(known_names.begin(), known_names.end(), p) == known_names.end())
      throw invalid_argument("unknown policy '" + p + "' (expected rtabmap, region or unbounded)");
  OnlineResult out;
  ReplayResult& res = out.replay;
  res.trajectory = trajectory.name;
  res.nodes = ground_truth_nodes(trajectory, sessions);
  if (res.nodes.empty()) throw invalid_argument("replay_online: trajectory '" + trajectory.name + "' has no node");
  GroundTruthParams gtp = op.replay.ground_truth;
  gtp.earlier_sessions_only = res.nodes.back().session != 0;
  res.ground_truth = ground_truth_events(res.nodes, gtp);
  const AppearanceModel model(op.replay.seed, op.replay.appearance);
  const auto desc = detail::describe(model, res.nodes, op.replay.seed, 2);
  std::size_t snap = op.replay.snapshot_step;
  if (snap >= res.nodes.size()) {
    snap = res.nodes.size() - 1;
    std::size_t longest = 0;
    for (const auto& e : res.ground_truth.events)
      if (e.last - e.first + 1 > longest) {
        longest = e.last - e.first + 1;
        snap = (e.first + e.last) / 2;
      }
  }
  res.snapshot_step = snap;
  res.explored = 0;
  res.evaluated_from = 0;
  for (const auto& name : policies) {
    OnlineCost c;
    std::vector<RegionId>* regions = res.policies.empty() ? &res.region_of : nullptr;
    if (name == "rtabmap")
      res.policies.push_back(detail::run_online(name, memory::RtabmapPolicy{}, res.nodes, res.ground_truth, op, desc, snap, progress, c, regions));
    else if (name == "region")
      res.policies.push_back(detail::run_online(name, memory::RegionPolicy{}, res.nodes, res.ground_truth, op, desc, snap, progress, c, regions));
    else
      res.policies.push_back(detail::run_online(name, memory::UnboundedPolicy{}, res.nodes, res.ground_truth, op, desc, snap, progress, c, regions));
    out.cost.push_back(c);
  }
  if (!res.policies.empty()) {
    res.explored = res.nodes.size();  // the SVG colours every node by the online clustering
    std::vector<RegionId> distinct(res.region_of);
    std::sort(distinct.begin(), distinct.end());
    res.regions = static_cast<std::size_t>(std::unique(distinct.begin(), distinct.end()) - distinct.begin());
    res.exploration_top1 = out.cost.front().top1;
  }
  return out;
}

}  // namespace eval
REGIONMEM_END_NAMESPACE
