// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the one-pass online protocol (docs/continual.md, "The online protocol"). No exploration pass and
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
//   6. every refresh_every nodes the model's refresh() (timed separately: update_us_*);
//   7. rows with rehearsal (the rtabmap row, region+rehearsal): RTAB-Map's rehearsal of v after its
//      memory step (eval/rehearsal.hpp; a node it merges away is never learnt).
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
    if (replay.localization) throw invalid_argument("OnlineParams: the online protocol has no localization mode");
    continual.validate();
    if (refresh_every == 0) throw invalid_argument("OnlineParams: refresh_every must be >= 1");
  }
};

/// Cost of the model's updates in one policy's run.
struct OnlineCost {
  std::string policy;
  double add_us_mean = 0;  ///< add() of one sample
  double refresh_us_p50 = 0, refresh_us_p99 = 0;
  double add_keyframe_us_p50 = 0;  ///< add_keyframe (graph, clustering, prediction + EMA) once the model predicts
  std::size_t stored_samples = 0;
  std::size_t model_bytes = 0;
  std::size_t model_regions = 0;
  double top1 = 0;  ///< top-1 on matched nodes (see above)
  std::size_t top1_nodes = 0;
};

struct OnlineResult {
  ReplayResult replay;
  std::vector<OnlineCost> cost;  ///< per policy, in order
};

namespace detail {

/// Node u enters the model with its current region, under its session's condition (then v's
/// condition again); returns the add()'s microseconds.
template <class RM, class Model>
double learn_node(RM& rm, Model& model, const std::vector<GroundTruthNode>& nodes, const DescriptorTable& desc,
                  std::size_t u, std::size_t v) {
  const auto ta = std::chrono::steady_clock::now();
  model.set_condition(static_cast<std::uint32_t>(nodes[u].session));
  model.add(static_cast<ReplayId>(u), desc.at(u), rm.clusterer().region_of(static_cast<ReplayId>(u)));
  model.set_condition(static_cast<std::uint32_t>(nodes[v].session));
  return std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - ta).count();
}

/// The region of every node 0..n-1 in rm's final clustering (no_region: merged away by the rehearsal).
template <class RM>
void final_regions(const RM& rm, std::size_t n, std::vector<RegionId>& out) {
  out.clear();
  for (std::size_t i = 0; i < n; ++i)
    out.push_back(rm.graph().contains(static_cast<ReplayId>(i)) ? rm.clusterer().region_of(static_cast<ReplayId>(i))
                                                                : no_region);
}

template <class Policy>
PolicyRun run_online(const std::string& name, Policy policy, const ReplayRow& row,
                     const std::vector<GroundTruthNode>& nodes, const GroundTruth& gt, const OnlineParams& op,
                     const DescriptorTable& desc, const ObservationTable& obs, std::size_t snapshot,
                     const ReplayProgress& progress, OnlineCost& cost, std::vector<RegionId>* regions_out) {
  const ReplayParams& prm = op.replay;
  RegionMemoryParams rp;
  rp.clustering = prm.scattering;
  rp.memory = row_memory(prm.wm_size, prm.stm_size, row);
  rp.ema_alpha = static_cast<float>(prm.ema_alpha);
  using Model = predict::ContinualRegionPredictor<ReplayId>;
  RegionMemory<PoseNode2d, RowPredictor<Model>, Policy> rm(
      rp, RowPredictor<Model>(Model(op.continual), row.scores, row.control_seed), std::move(policy));
  Model& model = rm.predictor().model;
  Odometry odo(prm.seed, prm.odometry_heading_noise, prm.odometry_scale_noise);
  std::vector<OdometryPose> odo_pose(nodes.size());  // dead-reckoned, for the rehearsal's movement test
  Tally tally(gt.events.size());
  PolicyRun run;
  run.name = name;
  run.max_loads = row.max_loads;
  std::vector<double> refresh_us, keyframe_us;
  double add_us = 0;
  std::size_t adds = 0, hit = 0, known = 0;
  using clock = std::chrono::steady_clock;
  for (std::size_t v = 0; v < nodes.size(); ++v) {
    const auto t0 = clock::now();
    const PoseNode2d n = odometry_keyframe(rm, odo, nodes, v);
    odo_pose[v] = odo.dead_reckoned();
    model.set_condition(static_cast<std::uint32_t>(nodes[v].session));
    // The oracle's truth: the region of v's nearest ground-truth match now (scoring only).
    rm.predictor().set_step(
        v, gt.matches[v].empty() ? no_region : rm.clusterer().region_of(static_cast<ReplayId>(gt.matches[v].front())));
    const auto kf = rm.add_keyframe(n, desc.at(v));
    if (!kf.scores.empty()) {
      keyframe_us.push_back(std::chrono::duration<double, std::micro>(clock::now() - t0).count());
      if (!gt.matches[v].empty()) {
        ++known;
        const RegionId truth = rm.clusterer().region_of(static_cast<ReplayId>(gt.matches[v].front()));
        hit += std::min_element(kf.scores.begin(), kf.scores.end(), more_likely)->region == truth;
        book_top1(tally, kf.scores, truth);
      }
    }
    // Loop search, acceptance, the memory step; the model takes in the keyframe's region changes
    // (moves relabel samples).
    const SearchResult best = search_and_decide(rm, desc, obs, nodes, v, gt, prm.accept, odo, tally, run);
    rehearsal_step(
        rm, row, v, [&](ReplayId id) { return desc.at(static_cast<std::size_t>(id)); }, odo_pose, run);
    // A node the rehearsal merged away is not learnt.
    if (v >= op.learn_delay && rm.graph().contains(static_cast<ReplayId>(v - op.learn_delay))) {
      add_us += learn_node(rm, model, nodes, desc, v - op.learn_delay, v);
      ++adds;
    }
    if ((v + 1) % op.refresh_every == 0) {
      const auto tr = clock::now();
      model.refresh();
      refresh_us.push_back(std::chrono::duration<double, std::micro>(clock::now() - tr).count());
    }
    tally.step_us.push_back(std::chrono::duration<double, std::micro>(clock::now() - t0).count());
    tally.wm(best.compared);
    if (v == snapshot) rm.for_each_candidate([&](ReplayId c) { run.wm_at_snapshot.push_back(c); });
    if (progress) progress(name, v + 1, nodes.size());
  }
  finish_run(run, tally);
  cost.policy = name;
  cost.add_us_mean = adds ? add_us / static_cast<double>(adds) : 0.0;
  cost.refresh_us_p50 = percentile(refresh_us, 0.5);
  cost.refresh_us_p99 = percentile(refresh_us, 0.99);
  cost.add_keyframe_us_p50 = percentile(keyframe_us, 0.5);
  cost.stored_samples = model.size();
  cost.model_bytes = model.memory_bytes();
  cost.model_regions = model.regions().size();
  cost.top1 = known ? static_cast<double>(hit) / static_cast<double>(known) : 0.0;
  cost.top1_nodes = known;
  if (regions_out) final_regions(rm, nodes.size(), *regions_out);
  return run;
}

}  // namespace detail

/// The online protocol over `sessions` of `trajectory` (empty = all) with the appearance `source`
/// makes of its nodes (its evaluation tables: the protocol has one pass); `op.replay.protocol` is
/// ignored. Policies as replay().
[[nodiscard]] inline OnlineResult replay_online(const io::Trajectory& trajectory, const std::vector<int>& sessions,
                                                const std::vector<std::string>& policies, const OnlineParams& op,
                                                const AppearanceSource& source, const ReplayProgress& progress = {}) {
  op.validate();
  detail::check_policy_names(policies);
  OnlineResult out;
  ReplayResult& res = out.replay;
  res.trajectory = trajectory.name;
  res.nodes = ground_truth_nodes(trajectory, sessions);
  if (res.nodes.empty()) throw invalid_argument("replay_online: trajectory '" + trajectory.name + "' has no node");
  GroundTruthParams gtp = op.replay.ground_truth;
  gtp.earlier_sessions_only = res.nodes.back().session != 0;
  res.ground_truth = ground_truth_events(res.nodes, gtp);
  const ReplayAppearance app = source(res.nodes, op.replay);
  app.check(res.nodes.size());
  res.appearance = app.name;
  const auto& desc = app.evaluate_descriptors;
  const auto& obs = app.evaluate_observations;
  const std::size_t snap = detail::snapshot_step(op.replay.snapshot_step, res.nodes.size(), res.ground_truth);
  res.snapshot_step = snap;
  res.explored = 0;
  res.evaluated_from = 0;
  for (const auto& name : policies) {
    OnlineCost c;
    std::vector<RegionId>* regions = res.policies.empty() ? &res.region_of : nullptr;
    detail::with_replay_policy(name, op.replay.budget, [&](auto policy, const detail::ReplayRow& row) {
      res.policies.push_back(detail::run_online(name, std::move(policy), row, res.nodes, res.ground_truth, op, desc,
                                                obs, snap, progress, c, regions));
    });
    out.cost.push_back(c);
  }
  detail::share_of_unbounded(res.policies);
  if (!res.policies.empty()) {
    res.explored = res.nodes.size();  // the SVG colours every node by the online clustering
    std::vector<RegionId> distinct(res.region_of);
    std::sort(distinct.begin(), distinct.end());
    res.regions = static_cast<std::size_t>(std::unique(distinct.begin(), distinct.end()) - distinct.begin());
    res.exploration_top1 = out.cost.front().top1;
  }
  return out;
}

/// The online protocol with the synthetic appearance model.
[[nodiscard]] inline OnlineResult replay_online(const io::Trajectory& trajectory, const std::vector<int>& sessions,
                                                const std::vector<std::string>& policies, const OnlineParams& op,
                                                const ReplayProgress& progress = {}) {
  return replay_online(trajectory, sessions, policies, op, AppearanceSource(synthetic_appearance), progress);
}

}  // namespace eval
REGIONMEM_END_NAMESPACE
