// SPDX-License-Identifier: BSD-3-Clause
// regionmem: ground-truth loop events from poses alone (docs/evaluation.md, "Protocol").
//
// A node (1 Hz) has a ground-truth match when an earlier node lies within `match.radius` metres in
// the ground plane, within `match.max_heading_deg` of heading and more than `match.min_age_s`
// seconds older (single session), or belongs to an earlier session (multi-session: the age test is
// dropped, matches inside the same session are ignored). Matched nodes form events; more than
// `max_gap` consecutive unmatched nodes between two matched ones start a new event. Events never
// span two sessions.
//
// With the defaults (5 m, 20 degrees, > 10 s, gap > 5) KITTI's ground-truth poses read at 1 Hz give
// the paper's Table II counts: 00 -> 4, 02 -> 2, 05 -> 3, 06 -> 1, 07 -> 1, 09 -> 1, 08 -> 0
// (tests/test_eval_ground_truth.cpp). The rule reads "more than 10 s" on node stamps (pose index / 10
// Hz for KITTI: equivalently more than 100 frames) and "within 5 m" inclusively (distance <= 5).
//
// Complexity: O(n · local density) via PoseIndex; memory O(n + matches).
// Failure modes: invalid parameters -> invalid_argument; non-finite poses -> non_finite_value.
// Thread-safety: pure functions.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "regionmem/eval/pose_index.hpp"
#include "regionmem/io/trajectory.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

struct GroundTruthParams {
  PoseMatchRule match{};    ///< 5 m, 20 degrees, more than 10 s older
  std::size_t max_gap = 5;  ///< more than this many unmatched nodes between matches -> new event
  /// Multi-session: match only against nodes of earlier sessions (relocalisation events). When
  /// false, every earlier node of any session that passes the age test counts.
  bool earlier_sessions_only = false;

  void validate() const { match.validate(); }
};

/// One node of the evaluated sequence: sessions concatenated in order, node index = position in
/// the concatenation.
struct GroundTruthNode {
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
  double heading = 0.0;
  double stamp = 0.0;
  int session = 0;  ///< index of the session in the sequence (0, 1, ...)
};

/// A run of matched nodes: node indices [first, last], `matched` of them have a match.
struct LoopEvent {
  std::size_t first = 0;
  std::size_t last = 0;
  std::size_t matched = 0;
  int session = 0;
};

struct GroundTruth {
  static constexpr std::size_t no_event = std::numeric_limits<std::size_t>::max();
  /// matches[i]: indices of the earlier nodes that match node i, nearest first.
  std::vector<std::vector<std::size_t>> matches;
  std::vector<LoopEvent> events;
  /// event_of[i]: the event whose [first, last] span contains node i, or no_event.
  std::vector<std::size_t> event_of;

  [[nodiscard]] std::size_t size() const noexcept { return matches.size(); }
  [[nodiscard]] bool has_match(std::size_t i) const { return !matches.at(i).empty(); }
  /// True when node `j` is a ground-truth match of node `i`.
  [[nodiscard]] bool is_match(std::size_t i, std::size_t j) const {
    for (std::size_t m : matches.at(i))
      if (m == j) return true;
    return false;
  }
};

/// Nodes of a trajectory, sessions in the given order (all sessions when `session_ids` is empty).
[[nodiscard]] inline std::vector<GroundTruthNode> ground_truth_nodes(const io::Trajectory& t,
                                                                     const std::vector<int>& session_ids = {}) {
  std::vector<GroundTruthNode> out;
  auto add = [&](const io::TrajectorySession& s, int k) {
    for (const auto& p : s.poses) out.push_back(GroundTruthNode{p.position, p.heading, p.stamp, k});
  };
  if (session_ids.empty()) {
    for (std::size_t k = 0; k < t.sessions.size(); ++k) add(t.sessions[k], static_cast<int>(k));
  } else {
    for (std::size_t k = 0; k < session_ids.size(); ++k) add(t.session(session_ids[k]), static_cast<int>(k));
  }
  return out;
}

/// Ground-truth matches and events of a node sequence (see the file comment for the rule).
[[nodiscard]] inline GroundTruth ground_truth_events(const std::vector<GroundTruthNode>& nodes,
                                                     const GroundTruthParams& params = {}) {
  params.validate();
  GroundTruth gt;
  gt.matches.resize(nodes.size());
  gt.event_of.assign(nodes.size(), GroundTruth::no_event);
  PoseIndex<std::size_t> index(params.match.radius);
  PoseMatchRule rule = params.match;
  std::vector<int> session_of;
  session_of.reserve(nodes.size());
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    const auto& n = nodes[i];
    const int session = n.session;
    if (params.earlier_sessions_only) {
      rule.min_age_s = -std::numeric_limits<double>::infinity();
      for (const auto& e : index.matches(n.position, n.heading, n.stamp, rule,
                                         [&](const auto& e) { return session_of[e.id] < session; }))
        gt.matches[i].push_back(e.id);
    } else {
      for (const auto& e : index.matches(n.position, n.heading, n.stamp, rule)) gt.matches[i].push_back(e.id);
    }
    index.insert(i, n.position, n.heading, n.stamp);
    session_of.push_back(session);
  }
  // Group matched nodes into events.
  bool open = false;
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    if (gt.matches[i].empty()) continue;
    if (open) {
      LoopEvent& ev = gt.events.back();
      if (i - ev.last - 1 <= params.max_gap && nodes[i].session == ev.session) {
        ev.last = i;
        ++ev.matched;
        continue;
      }
    }
    gt.events.push_back(LoopEvent{i, i, 1, nodes[i].session});
    open = true;
  }
  for (std::size_t e = 0; e < gt.events.size(); ++e)
    for (std::size_t i = gt.events[e].first; i <= gt.events[e].last; ++i) gt.event_of[i] = e;
  return gt;
}

}  // namespace eval
REGIONMEM_END_NAMESPACE
