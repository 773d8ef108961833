// SPDX-License-Identifier: BSD-3-Clause
// regionmem: RTAB-Map's rehearsal, as a host applies it after each keyframe's memory step (small
// host-side code a SLAM host can copy; it uses only the host's descriptors and odometry poses and
// the facade's set_weight / merge_nodes).
//
// The rule (RTAB-Map corelib/src/Memory.cpp at fa31affea0f0bd54edf1097b8289209c7ac0548e,
// Memory::update, Memory::rehearsal, Memory::rehearsalMerge and Memory::addSignatureToStm, with the
// defaults of Parameters.h; the same rule at 0059a4bc):
//   - the new keyframe v is rehearsed only when it has an odometry link. Memory::rehearsal itself
//     checks no link count: Memory::update calls it right after addSignatureToStm, so v's only link
//     is its neighbour link to the newest STM node (RTAB-Map adds loop links later; a loop link v
//     gained this step is not counted here), and a keyframe without one starts a new map, for which
//     Memory::incrementMapId emptied the STM (nothing to compare with);
//   - it is compared with the newest STM node of weight >= 0 other than itself (RTAB-Map's
//     reverse scan of _stMem; every weight here is >= 0: there are no intermediate nodes);
//   - when their similarity is >= Mem/RehearsalSimilarity (0.6), rehearsalMerge(prev, v):
//       * moved: v's neighbour link (prev's pose in v's frame, the inverse of the odometry
//         increment) exceeds RGBD/LinearUpdate (0.1 m) on an axis or RGBD/AngularUpdate (0.1 rad)
//         in an angle (RTAB-Map tests |x|, |y|, |z|, |roll|, |pitch|, |yaw| one by one; here x, y
//         and heading), or v and prev are not linked: with Mem/RehearsalIdUpdatedToNewOne = false
//         (the default) "update only weights", weight(prev) = max(weight(v), 0) + weight(prev) + 1
//         and weight(v) = 0 (Mem/RehearsalWeightIgnoredWhileMoving = false, the default; true
//         would skip it). Not modelled: RTAB-Map makes v an intermediate node (weight -1) when it
//         did not move and has no link to prev; here v gets 0 (weights here are never < 0);
//       * not moved and linked (RTAB-Map's full merge): prev keeps its id, weight(prev) =
//         weight(v) + 1 + weight(prev), v leaves the map (RegionMemory::merge_nodes(v, prev): prev
//         inherits v's links; RTAB-Map's v has no other link at that point).
// RTAB-Map's similarity is a visual-word overlap ratio in [0, 1]; the caller passes its own (the
// replays: the loop search's cosine of unit descriptors). The movement is read from the odometry
// poses of prev and v (a host's raw odometry, never corrected by loop closures).
// An older Memory.cpp does the weight transfer in Memory::rehearsal instead ("if the robot has
// moved, increase only weight of the new one"): weight(v) = weight(prev) + weight(v) + 1,
// weight(prev) = 0. RehearsalParams::weight_to_previous = false selects that older rule.
//
// Cost: O(|STM| + deg(v)) plus the similarity, plus set_weight's O(log W) or merge_nodes' cost.
// Failure modes: invalid_argument for impossible parameters (RehearsalParams::validate) or a
// non-finite similarity; the facade's errors (unknown_id, a keyframe pending) pass through, the
// memory unchanged. Thread-safety: none (it changes rm).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <numbers>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "regionmem/core/error.hpp"
#include "regionmem/graph/map_graph.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

/// RTAB-Map's rehearsal parameters (their defaults).
struct RehearsalParams {
  double similarity = 0.6;          ///< Mem/RehearsalSimilarity
  double linear_update_m = 0.1;     ///< RGBD/LinearUpdate (Memory's _rehearsalMaxDistance)
  double angular_update_rad = 0.1;  ///< RGBD/AngularUpdate (Memory's _rehearsalMaxAngle)
  /// Moving (or not neighbours): true (Memory::rehearsalMerge at fa31aff, "update only weights"),
  /// weight(prev) = weight(v) + 1 + weight(prev) and weight(v) = 0; false (the older
  /// Memory::rehearsal), weight(v) = weight(prev) + weight(v) + 1 and weight(prev) = 0.
  bool weight_to_previous = true;
  void validate() const {
    if (!std::isfinite(similarity))
      throw invalid_argument("RehearsalParams: similarity must be finite, got " + std::to_string(similarity));
    if (!(linear_update_m >= 0) || !std::isfinite(linear_update_m) || !(angular_update_rad >= 0) ||
        !std::isfinite(angular_update_rad))
      throw invalid_argument("RehearsalParams: linear and angular updates must be finite and >= 0");
  }
};

/// A 2-D odometry pose (position, heading in radians).
struct OdometryPose {
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
  double heading = 0;
};

/// What one rehearsal did.
enum class RehearsalOutcome : unsigned char {
  skipped,          ///< v has no odometry link, or no other STM node
  below_threshold,  ///< compared, similarity < Mem/RehearsalSimilarity
  weight_update,    ///< the two weights summed + 1 on one node (v, or prev: weight_to_previous), 0 on the other
  merged,           ///< v merged into prev (prev keeps its id)
};

/// The counts of a run's rehearsals (the replays' JSON "rehearsal" object).
struct RehearsalTally {
  std::size_t compared = 0;        ///< pairs compared (outcome below_threshold, weight_update or merged)
  std::size_t weight_updates = 0;  ///< outcome weight_update
  std::size_t merges = 0;          ///< outcome merged
  double lowest_similarity = 1;    ///< over the compared pairs (1 when none)
  /// Largest number of WM nodes with a weight > 0 after a step (the replays count it after
  /// each rehearsal; 0: the weights never left the STM).
  std::size_t max_weighted_wm = 0;
  bool weight_to_previous = true;  ///< RehearsalParams::weight_to_previous of the run
  void book(RehearsalOutcome o, double similarity) {
    if (o == RehearsalOutcome::skipped) return;
    ++compared;
    lowest_similarity = std::min(lowest_similarity, similarity);
    weight_updates += o == RehearsalOutcome::weight_update;
    merges += o == RehearsalOutcome::merged;
  }
};

/// True when RTAB-Map's rehearsal counts the robot as moving from `prev` to `cur`: prev's pose in
/// cur's frame (the transform of cur's neighbour link, Memory::addSignatureToStm) exceeds the linear
/// update on the x or y axis, or the heading change exceeds the angular update (RTAB-Map's per-axis
/// test in Memory::rehearsalMerge).
[[nodiscard]] inline bool rehearsal_moved(const OdometryPose& prev, const OdometryPose& cur, const RehearsalParams& p) {
  const Eigen::Vector2d d = prev.position - cur.position;
  const double c = std::cos(cur.heading), s = std::sin(cur.heading);
  const double x = c * d.x() + s * d.y(), y = -s * d.x() + c * d.y();
  const double yaw = std::remainder(prev.heading - cur.heading, 2 * std::numbers::pi);
  return std::abs(x) > p.linear_update_m || std::abs(y) > p.linear_update_m || std::abs(yaw) > p.angular_update_rad;
}

/// RTAB-Map's rehearsal of keyframe v (the newest keyframe, after its decide(); see the file
/// comment). `similarity(a, b)`: the host's descriptor similarity of two nodes; `odometry(id)`:
/// a node's odometry pose (OdometryPose). Returns the outcome and, through `sim_out`, the
/// similarity compared (unset when skipped).
template <class RM, class Similarity, class OdometryOf>
RehearsalOutcome rehearse(RM& rm, typename RM::id_type v, Similarity&& similarity, OdometryOf&& odometry,
                          const RehearsalParams& p, double* sim_out = nullptr) {
  using Id = typename RM::id_type;
  bool chained = false;
  for (const auto& nb : rm.graph().neighbors(v)) chained = chained || nb.kind == LinkKind::odometry;
  if (!chained) return RehearsalOutcome::skipped;  // the first keyframe of a chain
  std::optional<Id> prev;
  rm.memory().for_each_stm([&](Id id) {  // oldest first: the last one seen other than v is the newest
    if (id != v && rm.memory().weight_of(id) >= 0) prev = id;
  });
  if (!prev) return RehearsalOutcome::skipped;
  const double sim = static_cast<double>(similarity(v, *prev));
  if (!std::isfinite(sim))
    throw invalid_argument("rehearse: similarity of nodes " + std::to_string(static_cast<long long>(v)) + " and " +
                           std::to_string(static_cast<long long>(*prev)) + " is not finite");
  if (sim_out) *sim_out = sim;
  if (sim < p.similarity) return RehearsalOutcome::below_threshold;
  if (!rm.graph().linked(v, *prev) || rehearsal_moved(odometry(*prev), odometry(v), p)) {
    const int wv = rm.memory().weight_of(v), wp = rm.memory().weight_of(*prev);
    if (wp > std::numeric_limits<int>::max() - 1 - wv)
      throw invalid_argument("rehearse: the weight of node " + std::to_string(static_cast<long long>(v)) +
                             " would overflow");
    const auto gains = p.weight_to_previous ? *prev : v;  // both are tracked STM nodes: no call throws
    rm.set_weight(p.weight_to_previous ? v : *prev, 0);
    rm.set_weight(gains, wp + wv + 1);
    return RehearsalOutcome::weight_update;
  }
  (void)rm.merge_nodes(v, *prev);  // prev keeps its id; weight(prev) += weight(v) + 1
  return RehearsalOutcome::merged;
}

}  // namespace eval
REGIONMEM_END_NAMESPACE
