// SPDX-License-Identifier: BSD-3-Clause
// regionmem: a streamed, seeded large world for scale benchmarks (docs/performance.md) — a long drive through
// a procedurally generated road network, one node per second, revisits at all time scales.
//
// The network: a `grid` x `grid` lattice of intersections `block` metres apart, each moved by a
// uniform offset in [-jitter, jitter]^2 (from the seed and its lattice coordinates); straight roads
// join 4-neighbours. The drive: from the current intersection pick a destination at a lattice
// distance L ~ Pareto(1, `levy_exponent`) blocks (heavy-tailed: short loops around a block as well
// as trips across the town; targets are clamped to the lattice), in a uniform random direction, and
// drive there along a random monotone lattice path (each turn picks x or y at random); repeat. A
// node every `step` metres of road (`step` m/s at 1 Hz), in the right-hand lane (`lane_offset`
// metres right of the centre line), so the two directions of a road are different places. The
// first pass over the network is spread over time; later passes revisit places after any delay.
//
// Streaming: next() returns one node at a time in O(1) amortised (a path is planned per trip, at
// most 2 · grid intersections); the world itself is never stored. large_world_nodes() materialises
// the first n nodes when a caller asks for them.
//
// StreamedLoopTruth: the ground-truth rule of eval/ground_truth.hpp (PoseMatchRule: within radius,
// heading, strictly older than min_age_s; events split after more than max_gap unmatched nodes)
// computed on-line, storing only a spatial hash of node indices and the poses — no match lists,
// so memory stays O(n) however often a place is revisited. has_match stops at the first match.
//
// Determinism: nodes depend only on (seed, params), bit for bit on one platform.
// Failure modes: invalid parameters -> invalid_argument. Thread-safety: none (stateful streams).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <numbers>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "regionmem/core/error.hpp"
#include "regionmem/core/grid.hpp"
#include "regionmem/core/random.hpp"
#include "regionmem/eval/appearance.hpp"
#include "regionmem/eval/ground_truth.hpp"
#include "regionmem/eval/pose_index.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

struct LargeWorldParams {
  std::size_t grid = 16;       ///< intersections per side (>= 2)
  double block = 100.0;        ///< metres between neighbouring intersections
  double jitter = 15.0;        ///< max offset of an intersection from its lattice point (< block / 2)
  double step = 10.0;          ///< metres of road per node (1 Hz)
  double lane_offset = 1.5;    ///< metres right of the centre line
  double levy_exponent = 1.3;  ///< tail exponent of the trip length in blocks (> 0)

  void validate() const {
    auto bad = [](const std::string& w) { throw invalid_argument("LargeWorldParams: " + w); };
    if (grid < 2) bad("grid must be >= 2, got " + std::to_string(grid));
    if (!(block > 0) || !std::isfinite(block)) bad("block must be finite and > 0, got " + std::to_string(block));
    if (!(jitter >= 0) || !(jitter < block / 2)) bad("jitter must be in [0, block / 2), got " + std::to_string(jitter));
    if (!(step > 0) || !(step <= block / 2)) bad("step must be in (0, block / 2], got " + std::to_string(step));
    if (!(lane_offset >= 0) || !(lane_offset < block / 4))
      bad("lane_offset must be in [0, block / 4), got " + std::to_string(lane_offset));
    if (!(levy_exponent > 0) || !std::isfinite(levy_exponent))
      bad("levy_exponent must be finite and > 0, got " + std::to_string(levy_exponent));
  }
};

/// The drive, one node per next() call (stamp = node index in seconds, session 0).
class LargeWorld {
 public:
  explicit LargeWorld(std::uint64_t seed, LargeWorldParams params = {})
      : seed_(seed), p_(params), rng_{mix64(seed ^ 0x1A46EULL)} {
    p_.validate();
    const auto c = static_cast<int>(p_.grid / 2);
    at_ = {c, c};
    plan_trip();
    from_ = intersection(at_.first, at_.second);
    to_ = intersection(path_.front().first, path_.front().second);
  }

  [[nodiscard]] const LargeWorldParams& params() const noexcept { return p_; }
  [[nodiscard]] std::size_t emitted() const noexcept { return emitted_; }

  /// Position of intersection (i, j), 0 <= i, j < grid.
  [[nodiscard]] Eigen::Vector2d intersection(int i, int j) const {
    HashStream s{
        hash_combine(hash_combine(seed_ ^ 0x1457ULL, static_cast<std::uint64_t>(i)), static_cast<std::uint64_t>(j))};
    const double dx = (2 * s.uniform() - 1) * p_.jitter, dy = (2 * s.uniform() - 1) * p_.jitter;
    return {i * p_.block + dx, j * p_.block + dy};
  }

  /// The next node of the drive.
  [[nodiscard]] GroundTruthNode next() {
    // Advance along the road by one step, crossing as many intersections as needed.
    while (along_ >= length()) {
      along_ -= length();
      at_ = path_.front();
      path_.pop_front();
      if (path_.empty()) plan_trip();
      from_ = to_;
      to_ = intersection(path_.front().first, path_.front().second);
    }
    const Eigen::Vector2d d = (to_ - from_) / length();
    const Eigen::Vector2d right(d.y(), -d.x());
    GroundTruthNode n;
    n.position = from_ + along_ * d + p_.lane_offset * right;
    n.heading = std::atan2(d.y(), d.x());
    n.stamp = static_cast<double>(emitted_);
    n.session = 0;
    ++emitted_;
    along_ += p_.step;
    return n;
  }

 private:
  [[nodiscard]] double length() const { return (to_ - from_).norm(); }
  void plan_trip() {
    const int g = static_cast<int>(p_.grid);
    std::pair<int, int> target = at_;
    while (target == at_) {
      const double u = std::max(rng_.uniform(), 1e-12);
      const double len = std::min(std::pow(u, -1.0 / p_.levy_exponent), 2.0 * g);  // Pareto(1, a)
      const double a = 2 * std::numbers::pi * rng_.uniform();
      target = {std::clamp(at_.first + static_cast<int>(std::lround(len * std::cos(a))), 0, g - 1),
                std::clamp(at_.second + static_cast<int>(std::lround(len * std::sin(a))), 0, g - 1)};
    }
    std::pair<int, int> c = at_;
    while (c != target) {
      const bool can_x = c.first != target.first, can_y = c.second != target.second;
      const bool go_x = can_x && (!can_y || rng_.uniform() < 0.5);
      if (go_x)
        c.first += target.first > c.first ? 1 : -1;
      else
        c.second += target.second > c.second ? 1 : -1;
      path_.push_back(c);
    }
  }

  std::uint64_t seed_;
  LargeWorldParams p_;
  HashStream rng_;
  std::pair<int, int> at_{0, 0};          ///< intersection the current road starts at
  std::deque<std::pair<int, int>> path_;  ///< intersections still to reach; front = current road's end
  Eigen::Vector2d from_ = Eigen::Vector2d::Zero(), to_ = Eigen::Vector2d::Zero();
  double along_ = 0;
  std::size_t emitted_ = 0;
};

/// The first `n` nodes of the drive, materialised (for callers that want them all in memory).
[[nodiscard]] inline std::vector<GroundTruthNode> large_world_nodes(std::uint64_t seed, std::size_t n,
                                                                    const LargeWorldParams& params = {}) {
  LargeWorld w(seed, params);
  std::vector<GroundTruthNode> out;
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i) out.push_back(w.next());
  return out;
}

/// Ground truth of eval/ground_truth.hpp, on-line: add() nodes in order; events as they close.
class StreamedLoopTruth {
 public:
  explicit StreamedLoopTruth(GroundTruthParams params = {}) : p_(params), cells_((p_.validate(), p_.match.radius)) {}

  /// Adds node i = size() and returns whether it has a ground-truth match among earlier nodes.
  bool add(const GroundTruthNode& n) {
    const std::size_t i = nodes_.size();
    const bool m = has_match(n);
    nodes_.push_back(n);
    cells_.insert(n.position.x(), n.position.y(), static_cast<std::uint32_t>(i));
    matched_.push_back(m);
    if (m) {
      ++matched_count_;
      if (!events_.empty() && i - events_.back().last - 1 <= p_.max_gap) {
        events_.back().last = i;
        ++events_.back().matched;
      } else {
        events_.push_back(LoopEvent{i, i, 1, 0});
      }
    }
    return m;
  }
  /// True when j (earlier) is a ground-truth match of i under the rule.
  [[nodiscard]] bool is_match(std::size_t i, std::size_t j) const {
    return j < i && i < nodes_.size() && matches(nodes_[i], nodes_[j]);
  }
  [[nodiscard]] bool matched(std::size_t i) const { return matched_.at(i); }
  [[nodiscard]] std::size_t size() const noexcept { return nodes_.size(); }
  [[nodiscard]] std::size_t matched_count() const noexcept { return matched_count_; }
  [[nodiscard]] const std::vector<LoopEvent>& events() const noexcept { return events_; }
  [[nodiscard]] const GroundTruthNode& node(std::size_t i) const { return nodes_.at(i); }
  /// Index of the event containing node i (binary search), or GroundTruth::no_event.
  [[nodiscard]] std::size_t event_of(std::size_t i) const {
    auto it = std::upper_bound(events_.begin(), events_.end(), i,
                               [](std::size_t v, const LoopEvent& e) { return v < e.first; });
    if (it == events_.begin()) return GroundTruth::no_event;
    --it;
    return i <= it->last ? static_cast<std::size_t>(it - events_.begin()) : GroundTruth::no_event;
  }

 private:
  [[nodiscard]] bool matches(const GroundTruthNode& a, const GroundTruthNode& b) const {
    return (a.position - b.position).norm() <= p_.match.radius &&
           angle_difference(a.heading, b.heading) <= p_.match.max_heading_deg * std::numbers::pi / 180.0 &&
           a.stamp - b.stamp > p_.match.min_age_s;
  }
  [[nodiscard]] bool has_match(const GroundTruthNode& n) const {
    return cells_.for_each_near(n.position.x(), n.position.y(), 1,
                                [&](std::uint32_t j) { return matches(n, nodes_[j]); });
  }

  GroundTruthParams p_;
  std::vector<GroundTruthNode> nodes_;
  std::vector<bool> matched_;
  regionmem::detail::SpatialHash<std::uint32_t> cells_;  ///< node indices by cell (cell = match radius)
  std::vector<LoopEvent> events_;
  std::size_t matched_count_ = 0;
};

}  // namespace eval
REGIONMEM_END_NAMESPACE
