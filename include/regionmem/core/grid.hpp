// SPDX-License-Identifier: BSD-3-Clause
// regionmem: cell coordinates and keys of the 2-D spatial hashes, and the one SpatialHash the
// evaluation's grids use (eval/pose_index.hpp, eval/large_world.hpp; eval/appearance.hpp takes its
// landmark cells from grid_cell; memory/detail/spatial_grid.hpp uses grid_cell / grid_key).
// Internal.
#pragma once

#include <cmath>
#include <cstdint>
#include <type_traits>
#include <unordered_map>
#include <utility>
#include <vector>

#include "regionmem/version.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace detail {

/// The cell coordinate floor(v / cell), saturated to [-2^31, 2^31 - 1] before the conversion (a
/// coordinate of 1e300 m would overflow long long: undefined behaviour). Far-away positions then
/// share the edge cells, which keeps a query a superset of the true neighbourhood (callers check
/// the distance). Precondition: cell > 0.
[[nodiscard]] inline long long grid_cell(double v, double cell) noexcept {
  constexpr double edge = 2147483648.0;  // 2^31
  const double q = std::floor(v / cell);
  if (!(q > -edge)) return -static_cast<long long>(edge);  // also NaN (positions are finite)
  if (!(q < edge)) return static_cast<long long>(edge) - 1;
  return static_cast<long long>(q);
}

/// Packs two cell coordinates (32 bits each) into one key: distinct cells within +-2^31 cells never
/// share a key (a shared key would report a cell's entries twice).
[[nodiscard]] inline std::uint64_t grid_key(long long x, long long y) noexcept {
  return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(x)) << 32) |
         static_cast<std::uint64_t>(static_cast<std::uint32_t>(y));
}

/// A 2-D spatial hash: entries bucketed by the cell (grid_cell) of their position, so a query near
/// (x, y) visits only the (2 span + 1)^2 cells around it. Used by eval::PoseIndex and
/// eval::StreamedLoopTruth (memory/detail/spatial_grid.hpp keeps its own layout over grid_cell /
/// grid_key). Far-away or saturated positions share edge cells: a query returns a superset of the
/// true neighbourhood and callers check the distance. Insertion order is kept within a cell.
/// Precondition: cell > 0 and finite (callers validate). Complexity: insert O(1) amortised; a query
/// O(cells visited + entries in them). Thread-safety: const queries may run concurrently.
template <class Entry>
class SpatialHash {
 public:
  explicit SpatialHash(double cell) noexcept : cell_(cell) {}

  [[nodiscard]] double cell_size() const noexcept { return cell_; }
  /// The cell coordinate of v (saturated, see grid_cell).
  [[nodiscard]] long long cell(double v) const noexcept { return grid_cell(v, cell_); }

  void insert(double x, double y, Entry e) { cells_[grid_key(cell(x), cell(y))].push_back(std::move(e)); }

  /// visit(entry) for each entry of the cells within `span` cells of (x, y)'s cell, cell by cell
  /// (x outer, y inner), in insertion order within a cell. When visit returns bool, true stops the
  /// walk and for_each_near returns true; otherwise it returns false.
  template <class Visit>
  bool for_each_near(double x, double y, long long span, Visit&& visit) const {
    const long long cx = cell(x), cy = cell(y);
    for (long long dx = -span; dx <= span; ++dx)
      for (long long dy = -span; dy <= span; ++dy) {
        auto it = cells_.find(grid_key(cx + dx, cy + dy));
        if (it == cells_.end()) continue;
        for (const Entry& e : it->second) {
          if constexpr (std::is_same_v<std::invoke_result_t<Visit&, const Entry&>, bool>) {
            if (visit(e)) return true;
          } else {
            visit(e);
          }
        }
      }
    return false;
  }

 private:
  double cell_;
  std::unordered_map<std::uint64_t, std::vector<Entry>> cells_;
};

}  // namespace detail
REGIONMEM_END_NAMESPACE
