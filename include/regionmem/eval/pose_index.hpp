// SPDX-License-Identifier: BSD-3-Clause
// regionmem: a spatial hash of ground-plane poses for "which earlier nodes were here, facing this
// way, long enough ago?" — the rule behind proximity links and ground-truth loop matches.
//
// Complexity: insert O(1) amortised; a query visits the 3x3 grid cells around the point (cell
// size = the query radius given at construction), so it costs the number of poses stored near the
// point, independent of the map size. Memory: one entry (id, position, heading, stamp) per pose.
// Thread-safety: const queries may run concurrently; insert needs external locking.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "regionmem/core/error.hpp"
#include "regionmem/core/grid.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

/// Absolute difference of two angles (radians), wrapped into [0, pi].
[[nodiscard]] inline double angle_difference(double a, double b) noexcept {
  double d = std::fmod(std::abs(a - b), 2.0 * std::numbers::pi);
  return d > std::numbers::pi ? 2.0 * std::numbers::pi - d : d;
}

/// The match rule: within `radius` metres in the ground plane, within `max_heading_deg` degrees of
/// heading, and more than `min_age_s` seconds older than the query.
struct PoseMatchRule {
  double radius = 5.0;
  double max_heading_deg = 20.0;
  double min_age_s = 10.0;
  void validate() const {
    if (!(radius > 0) || !std::isfinite(radius))
      throw invalid_argument("PoseMatchRule: radius must be finite and > 0, got " + std::to_string(radius));
    if (!(max_heading_deg >= 0) || !(max_heading_deg <= 180))
      throw invalid_argument("PoseMatchRule: max_heading_deg must be in [0, 180], got " +
                             std::to_string(max_heading_deg));
    if (!(min_age_s >= 0) || !std::isfinite(min_age_s))
      throw invalid_argument("PoseMatchRule: min_age_s must be finite and >= 0, got " + std::to_string(min_age_s));
  }
};

template <class Id = std::int64_t>
class PoseIndex {
 public:
  struct Entry {
    Id id;
    Eigen::Vector2d position;
    double heading;
    double stamp;
  };

  explicit PoseIndex(double cell_size = 5.0) : cells_(cell_size) {
    if (!(cell_size > 0) || !std::isfinite(cell_size))
      throw invalid_argument("PoseIndex: cell size must be finite and > 0, got " + std::to_string(cell_size));
  }

  void insert(Id id, const Eigen::Vector2d& p, double heading, double stamp) {
    if (!p.allFinite() || !std::isfinite(heading) || !std::isfinite(stamp))
      throw non_finite_value("PoseIndex: pose of id " + std::to_string(static_cast<long long>(id)) + " is not finite");
    cells_.insert(p.x(), p.y(), Entry{id, p, heading, stamp});
    ++size_;
  }

  /// Entries matching `rule` for a query pose, nearest first (ties: older first). `accept(entry)`
  /// may filter further (e.g. other sessions only).
  template <class Accept>
  [[nodiscard]] std::vector<Entry> matches(const Eigen::Vector2d& p, double heading, double stamp,
                                           const PoseMatchRule& rule, Accept&& accept) const {
    std::vector<Entry> out;
    const double r2 = rule.radius * rule.radius;
    const double max_h = rule.max_heading_deg * std::numbers::pi / 180.0;
    const long long span = static_cast<long long>(std::ceil(rule.radius / cells_.cell_size()));
    cells_.for_each_near(p.x(), p.y(), span, [&](const Entry& e) {
      if ((e.position - p).squaredNorm() <= r2 && stamp - e.stamp > rule.min_age_s &&
          angle_difference(e.heading, heading) <= max_h && accept(e))
        out.push_back(e);
    });
    std::sort(out.begin(), out.end(), [&](const Entry& a, const Entry& b) {
      const double da = (a.position - p).squaredNorm(), db = (b.position - p).squaredNorm();
      if (da != db) return da < db;
      if (a.stamp != b.stamp) return a.stamp < b.stamp;
      return a.id < b.id;
    });
    return out;
  }
  [[nodiscard]] std::vector<Entry> matches(const Eigen::Vector2d& p, double heading, double stamp,
                                           const PoseMatchRule& rule) const {
    return matches(p, heading, stamp, rule, [](const Entry&) { return true; });
  }

  [[nodiscard]] std::size_t size() const noexcept { return size_; }
  [[nodiscard]] double cell_size() const noexcept { return cells_.cell_size(); }

 private:
  regionmem::detail::SpatialHash<Entry> cells_;
  std::size_t size_ = 0;
};

}  // namespace eval
REGIONMEM_END_NAMESPACE
