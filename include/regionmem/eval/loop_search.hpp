// SPDX-License-Identifier: BSD-3-Clause
// regionmem::eval: the loop search and its acceptance, the pieces every replay protocol and
// benchmark shares (docs/evaluation.md, "Protocol"). They need neither a predictor nor a memory
// manager, so a host measuring its own integration can use them as they are:
// - DescriptorTable / describe(): the descriptors of a replayed node sequence for one pass, from
//   the synthetic appearance model (eval/appearance.hpp) with the noise of observation_seed();
// - SearchResult::consider() + dot(): the best candidate of one loop search (ties: smaller id);
// - ObservationTable / observe(): what verification sees of each node (the landmarks of its view);
// - AcceptanceRule, verify(), accepts(): the acceptance test (similarity + registration of the
//   two observations; never a pose);
// - Odometry: dead-reckoned map poses with drift, re-anchored by accepted closures;
// - explore(): the exploration pass (unbounded candidates, on-line clustering, loop links).
// detail:: holds the replay's own bookkeeping (Tally, add_replay_node).
// Determinism: every result is a function of the inputs and seeds. Thread-safety: no shared state.
#pragma once

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <numbers>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/core/random.hpp"
#include "regionmem/core/statistics.hpp"
#include "regionmem/eval/appearance.hpp"
#include "regionmem/eval/ground_truth.hpp"
#include "regionmem/eval/registration.hpp"
#include "regionmem/eval/rehearsal.hpp"
#include "regionmem/eval/synthetic_observation.hpp"
#include "regionmem/graph/map_graph.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

/// Acceptance of a loop closure: cosine similarity to the best candidate at least
/// `min_similarity`, then geometric verification from the observations only: the landmarks the two
/// views see (eval/synthetic_observation.hpp) registered by eval/registration.hpp, accepted at
/// `registration.min_inliers` inliers and `registration.min_inlier_ratio` of the smaller view.
/// Ground truth never enters: a closure that passes but is not a ground-truth match is a false
/// accept, and it becomes a loop link with all its consequences. Defaults chosen on KITTI 00, 02
/// and 05 with unbounded memory (docs/evaluation.md, "Verification").
struct AcceptanceRule {
  double min_similarity = 0.45;
  RegistrationParams registration = default_registration();
  ObservationParams observation{};
  [[nodiscard]] static RegistrationParams default_registration() {
    RegistrationParams r;
    r.inlier_threshold = 1.0;
    r.min_inliers = 5;
    r.min_inlier_ratio = 0.5;
    return r;
  }
  void validate() const {
    if (!(min_similarity >= -1) || !(min_similarity <= 1))
      throw invalid_argument("AcceptanceRule: min_similarity must be in [-1, 1], got " +
                             std::to_string(min_similarity));
    registration.validate();
    observation.validate();
  }
};

/// The replay graph: node id = index of the node in the replayed sequence.
using ReplayGraph = MapGraph<PoseNode2d>;
using ReplayId = std::int64_t;

/// Result of one loop search: the highest hypothesis (best candidate, even below threshold).
struct SearchResult {
  ReplayId best = -1;
  double similarity = -2.0;
  std::size_t compared = 0;
  /// Counts candidate c of similarity s; keeps the most similar (ties: the smaller id).
  void consider(ReplayId c, double s) noexcept {
    ++compared;
    if (s > similarity || (s == similarity && c < best)) {
      similarity = s;
      best = c;
    }
  }
};

/// Descriptors of the replayed nodes for one pass, D floats per node, contiguous.
struct DescriptorTable {
  std::size_t dim = 0;
  std::vector<float> data;
  [[nodiscard]] std::span<const float> at(std::size_t i) const { return {data.data() + i * dim, dim}; }
  [[nodiscard]] std::span<float> at(std::size_t i) { return {data.data() + i * dim, dim}; }
};

/// Dot product of two unit descriptors (= cosine similarity).
[[nodiscard]] inline double dot(std::span<const float> a, std::span<const float> b) noexcept {
  float s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return static_cast<double>(s);
}

/// The noise seed of node `node`'s `view`-th observation in pass `pass` of a run seeded `seed`
/// (pass 1: exploration, 2: evaluation, 3: training views).
[[nodiscard]] inline std::uint64_t observation_seed(std::uint64_t seed, std::uint64_t pass, std::uint64_t node,
                                                    std::uint64_t view = 0) noexcept {
  return hash_combine(hash_combine(hash_combine(seed, pass), node), view);
}

/// Descriptors of every node for one pass (`pass` selects the observation noise).
[[nodiscard]] inline DescriptorTable describe(const AppearanceModel& model, const std::vector<GroundTruthNode>& nodes,
                                              std::uint64_t seed, std::uint64_t pass) {
  DescriptorTable t;
  t.dim = model.dimension();
  t.data.resize(nodes.size() * t.dim);
  for (std::size_t i = 0; i < nodes.size(); ++i)
    model.descriptor(nodes[i].position, nodes[i].heading, static_cast<std::uint32_t>(nodes[i].session),
                     observation_seed(seed, pass, i), t.at(i));
  return t;
}

/// What verification sees of a node: the landmarks of its view, in its own frame (never a pose).
using Observation = std::vector<LabelledPoint>;

/// The observations of every node for one pass (`pass` selects the noise, as describe() does).
/// Made at the true poses: the world makes the sensor data; only observations reach verify().
struct ObservationTable {
  std::vector<Observation> views;
  [[nodiscard]] const Observation& at(std::size_t i) const { return views[i]; }
};
[[nodiscard]] inline ObservationTable observe(const AppearanceModel& model, const std::vector<GroundTruthNode>& nodes,
                                              std::uint64_t seed, std::uint64_t pass, const ObservationParams& p) {
  ObservationTable t;
  t.views.reserve(nodes.size());
  for (std::size_t i = 0; i < nodes.size(); ++i)
    t.views.push_back(
        observe_landmarks(model, nodes[i].position, nodes[i].heading, observation_seed(seed, pass, i, 9), p));
  return t;
}

/// Geometric verification of two views from their observations only.
[[nodiscard]] inline bool verify(const Observation& query, const Observation& candidate, const AcceptanceRule& r) {
  return register_points(query, candidate, r.registration).accepted;
}

/// The replay acceptance: a best candidate at or above the similarity threshold whose view
/// registers with the query's. `observation_of(i)` gives node i's Observation (computed on demand
/// by hosts that do not keep them; only called when the similarity passes).
template <class ObservationOf>
requires std::invocable<ObservationOf&, std::size_t>
[[nodiscard]] bool accepts(const SearchResult& best, ObservationOf&& observation_of, std::size_t v,
                           const AcceptanceRule& r) {
  return best.best >= 0 && best.similarity >= r.min_similarity &&
         verify(observation_of(v), observation_of(static_cast<std::size_t>(best.best)), r);
}
[[nodiscard]] inline bool accepts(const SearchResult& best, const ObservationTable& obs, std::size_t v,
                                  const AcceptanceRule& r) {
  return accepts(
      best, [&](std::size_t i) -> const Observation& { return obs.at(i); }, v, r);
}

/// What a replay sees of its nodes (the pluggable appearance of the replay protocols): the
/// descriptors the loop search compares and the observations verify() registers, for the
/// exploration pass and for the evaluated pass, and the training views of an explored node.
/// Built by eval::synthetic_appearance() (replay.hpp: the synthetic model, fresh noise per pass) or
/// eval::object_appearance() (object_appearance.hpp: KITTI's real LiDAR objects, one scan per
/// node, the same in both passes). Ground truth never enters a table.
struct ReplayAppearance {
  std::string name = "synthetic";  ///< the report's "appearance": "synthetic" | "kitti-objects"
  DescriptorTable explore_descriptors, evaluate_descriptors;
  ObservationTable explore_observations, evaluate_observations;
  /// Writes the descriptor of training view `view` (0, 1, ...) of explored node `node` into `out`
  /// (size dimension()).
  std::function<void(std::size_t node, std::size_t view, std::span<float> out)> training_view;
  [[nodiscard]] std::size_t dimension() const noexcept { return evaluate_descriptors.dim; }
  /// Throws invalid_argument unless every table covers `nodes` nodes.
  void check(std::size_t nodes) const {
    const auto rows = [](const DescriptorTable& t) { return t.dim ? t.data.size() / t.dim : 0; };
    if (rows(explore_descriptors) != nodes || rows(evaluate_descriptors) != nodes ||
        explore_observations.views.size() != nodes || evaluate_observations.views.size() != nodes ||
        explore_descriptors.dim != evaluate_descriptors.dim || !training_view)
      throw invalid_argument("ReplayAppearance '" + name + "': its tables do not cover the " + std::to_string(nodes) +
                             " replayed nodes");
  }
};

namespace detail {

/// Counts of one policy's run.
struct Tally {
  std::vector<bool> event_detected;
  std::vector<std::size_t> detected_at;  ///< node index of the first correct closure per event
  std::size_t closures_accepted = 0;
  std::size_t false_accepts = 0;
  std::size_t candidates_compared = 0;
  double wm_sum = 0;
  std::size_t wm_max = 0;
  std::size_t steps = 0;
  std::vector<double> step_us;
  std::vector<bool> wm_hit;                   ///< per event: a true match was a WM candidate during it
  std::vector<double> false_accept_m;         ///< true distance of each false accept (scoring only)
  std::size_t retrieved = 0;                  ///< nodes retrieved from LTM over the run
  std::vector<double> loads;                  ///< LTM -> WM loads of each evaluated step
  std::size_t top1_hits = 0, top1_nodes = 0;  ///< predictor top-1 on nodes with a known region

  explicit Tally(std::size_t events = 0)
      : event_detected(events, false), detected_at(events, 0), wm_hit(events, false) {}
  /// Books an accepted closure v -> h; `true_distance` (from ground truth) only scores it.
  void accepted(const GroundTruth& gt, std::size_t v, std::size_t h, double true_distance) {
    ++closures_accepted;
    if (!gt.is_match(v, h)) {
      ++false_accepts;
      false_accept_m.push_back(true_distance);
      return;
    }
    const std::size_t e = gt.event_of[v];
    if (e != GroundTruth::no_event && !event_detected[e]) {
      event_detected[e] = true;
      detected_at[e] = v;
    }
  }
  /// Books the loads (LTM -> WM moves) of one evaluated step.
  void loaded(std::size_t n) {
    retrieved += n;
    loads.push_back(static_cast<double>(n));
  }
  void wm(std::size_t size) {
    wm_sum += static_cast<double>(size);
    wm_max = std::max(wm_max, size);
    ++steps;
  }
  /// Books that candidate c of node v's search is a ground-truth match of v (memory's share).
  void candidate(const GroundTruth& gt, std::size_t v, std::size_t c) {
    const std::size_t e = gt.event_of[v];
    if (e != GroundTruth::no_event && !wm_hit[e] && gt.is_match(v, c)) wm_hit[e] = true;
  }
  [[nodiscard]] std::size_t wm_hit_events() const {
    return static_cast<std::size_t>(std::count(wm_hit.begin(), wm_hit.end(), true));
  }
  [[nodiscard]] std::size_t events_detected() const {
    return static_cast<std::size_t>(std::count(event_detected.begin(), event_detected.end(), true));
  }
  [[nodiscard]] double mean_wm() const { return steps ? wm_sum / static_cast<double>(steps) : 0.0; }
  /// Percentile q in [0, 1] of the per-step times (nearest rank, core/statistics.hpp).
  [[nodiscard]] double step_percentile(double q) const { return percentile(step_us, q); }
};

/// Adds node i of the sequence to `g` with an odometry link to its predecessor in the same session;
/// its pose in the graph is `position` / `heading` (ground truth, or what odometry estimates).
inline void add_replay_node(ReplayGraph& g, const std::vector<GroundTruthNode>& nodes, std::size_t i,
                            const Eigen::Vector2d& position, double heading) {
  PoseNode2d n;
  n.id = static_cast<ReplayId>(i);
  n.position = position;
  n.heading = heading;
  n.stamp = nodes[i].stamp;
  g.add_node(n);
  if (i > 0 && nodes[i - 1].session == nodes[i].session && g.contains(n.id - 1))
    g.add_link(n.id - 1, n.id, LinkKind::odometry);
}
inline void add_replay_node(ReplayGraph& g, const std::vector<GroundTruthNode>& nodes, std::size_t i) {
  add_replay_node(g, nodes, i, nodes[i].position, nodes[i].heading);
}

}  // namespace detail

/// What the robot's map knows of its poses: dead reckoning from the ground-truth increments with
/// a heading random walk (`heading_noise` rad per sqrt(metre)) and a per-step scale error
/// (`scale_noise`, relative), each session starting at the origin of its own odometry frame. An
/// accepted loop closure v -> h re-anchors the estimate: the robot is placed at h's map position
/// (reanchor(); no ground truth: a wrong closure misplaces it) and dead reckoning continues from
/// there (a stand-in for graph optimisation; poses of earlier nodes are not revised).
class Odometry {
 public:
  Odometry(std::uint64_t seed, double heading_noise, double scale_noise)
      : seed_(seed), heading_noise_(heading_noise), scale_noise_(scale_noise) {}

  /// The map pose of node i (call in node order).
  std::pair<Eigen::Vector2d, double> advance(const std::vector<GroundTruthNode>& nodes, std::size_t i) {
    if (i == 0 || nodes[i - 1].session != nodes[i].session) {
      pos_ = Eigen::Vector2d::Zero();
      raw_ = Eigen::Vector2d::Zero();
      heading_ = 0;
    } else {
      const auto& a = nodes[i - 1];
      const auto& b = nodes[i];
      const Eigen::Vector2d d = b.position - a.position;
      // Increment in a's body frame.
      const double c = std::cos(a.heading), s = std::sin(a.heading);
      const Eigen::Vector2d body(c * d.x() + s * d.y(), -s * d.x() + c * d.y());
      const double dist = d.norm();
      HashStream rng{hash_combine(seed_ ^ 0x0D0ull, i)};
      const double n1 = rng.normal(), n2 = rng.normal();
      const Eigen::Vector2d step = body * (1 + scale_noise_ * n1);
      const double cc = std::cos(heading_), ss = std::sin(heading_);
      const Eigen::Vector2d world(cc * step.x() - ss * step.y(), ss * step.x() + cc * step.y());
      pos_ += world;
      raw_ += world;
      heading_ += std::remainder(b.heading - a.heading, 2 * std::numbers::pi) + heading_noise_ * std::sqrt(dist) * n2;
    }
    return {pos_, heading_};
  }
  /// Re-anchors after an accepted closure: the robot is at the matched node's map position hp
  /// (nothing else is known without a pose estimate from the verifier; the heading keeps its
  /// dead-reckoned value). Ground truth never enters: a wrong closure moves the estimate to the
  /// wrong place, as it would on a robot.
  void reanchor(const Eigen::Vector2d& hp) noexcept { pos_ = hp; }
  /// The pose of the last advance() by dead reckoning alone (never re-anchored: a host's raw
  /// odometry, whose increments the rehearsal's movement test reads).
  [[nodiscard]] OdometryPose dead_reckoned() const noexcept { return {raw_, heading_}; }

 private:
  std::uint64_t seed_;
  double heading_noise_, scale_noise_;
  Eigen::Vector2d pos_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d raw_ = Eigen::Vector2d::Zero();
  double heading_ = 0;
};

/// The exploration pass: nodes [0, count) with unbounded memory (every node older than the STM is
/// a candidate), clustering on-line, accepted closures as loop links seen by the clusterer.
/// explore() builds it; `progress(done, count)` is called after every node.
struct Exploration {
  std::unique_ptr<ReplayGraph> graph = std::make_unique<ReplayGraph>();
  std::unique_ptr<clustering::ScatteringClusterer<ReplayGraph, Euclidean>> clusterer;
  detail::Tally tally;  ///< the exploration's own counts
  std::size_t count = 0;
};

template <class Progress>
[[nodiscard]] Exploration explore(const std::vector<GroundTruthNode>& nodes, std::size_t count,
                                  const DescriptorTable& desc, const ObservationTable& obs, const GroundTruth& gt,
                                  std::size_t stm_size, const AcceptanceRule& accept,
                                  const clustering::ScatteringParams& sp, Progress&& progress) {
  Exploration ex;
  ex.count = count;
  ex.tally = detail::Tally(gt.events.size());
  ex.clusterer = std::make_unique<clustering::ScatteringClusterer<ReplayGraph, Euclidean>>(*ex.graph, sp);
  ex.graph->reserve(count);
  for (std::size_t v = 0; v < count; ++v) {
    detail::add_replay_node(*ex.graph, nodes, v);
    (void)ex.clusterer->add_node(static_cast<ReplayId>(v));
    SearchResult best;
    for (std::size_t c = 0; c + stm_size < v; ++c) best.consider(static_cast<ReplayId>(c), dot(desc.at(v), desc.at(c)));
    ex.tally.candidates_compared += best.compared;
    ex.tally.wm(v > stm_size ? v - stm_size : 0);
    if (accepts(best, obs, v, accept)) {
      ex.tally.accepted(gt, v, static_cast<std::size_t>(best.best),
                        (nodes[v].position - nodes[static_cast<std::size_t>(best.best)].position).norm());
      if (ex.graph->add_link(best.best, static_cast<ReplayId>(v), LinkKind::loop_closure))
        (void)ex.clusterer->add_link(best.best, static_cast<ReplayId>(v));
    }
    progress(v + 1, count);
  }
  return ex;
}

}  // namespace eval
REGIONMEM_END_NAMESPACE
