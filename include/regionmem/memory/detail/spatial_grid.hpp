// SPDX-License-Identifier: BSD-3-Clause
// regionmem: a uniform hash grid over the ground plane (x, y) of node indices, for "which nodes
// lie near this point" at a cost of O(nodes in the visited cells), independent of the map size.
//
// Internal to the memory manager. Cells are square, side `cell` metres; a point goes to the cell
// floor(x / cell), floor(y / cell). 3-D positions are bucketed by x and y only (the caller checks
// the true distance with its metric). Not thread-safe for mutation.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <unordered_map>
#include <vector>

#include "regionmem/core/grid.hpp"
#include "regionmem/version.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace memory::detail {

template <class Index>
class SpatialGrid {
 public:
  explicit SpatialGrid(double cell = 10.0) : cell_(cell) {}

  [[nodiscard]] double cell() const noexcept { return cell_; }
  [[nodiscard]] std::size_t size() const noexcept { return size_; }

  void insert(Index i, double x, double y) {
    cells_[key(cell_of(x), cell_of(y))].push_back(i);
    ++size_;
  }

  /// True when i is filed in the cell of (x, y). O(nodes in that cell).
  [[nodiscard]] bool contains(Index i, double x, double y) const noexcept {
    auto it = cells_.find(key(cell_of(x), cell_of(y)));
    return it != cells_.end() && std::find(it->second.begin(), it->second.end(), i) != it->second.end();
  }

  /// Removes one occurrence of i from its cell; no-op when absent. Never allocates.
  void erase(Index i, double x, double y) noexcept {
    auto it = cells_.find(key(cell_of(x), cell_of(y)));
    if (it == cells_.end()) return;
    auto& v = it->second;
    auto pos = std::find(v.begin(), v.end(), i);
    if (pos == v.end()) return;
    *pos = v.back();
    v.pop_back();
    --size_;
  }

  /// Calls f(index) for every stored index whose cell intersects the square of half-side `radius`
  /// around (x, y). Order: by cell, then insertion order inside a cell (deterministic).
  template <class F>
  void for_each_near(double x, double y, double radius, F&& f) const {
    const long long span = static_cast<long long>(std::ceil(radius / cell_));
    const long long cx = cell_of(x), cy = cell_of(y);
    for (long long dx = -span; dx <= span; ++dx)
      for (long long dy = -span; dy <= span; ++dy) {
        auto it = cells_.find(key(cx + dx, cy + dy));
        if (it == cells_.end()) continue;
        for (Index i : it->second) f(i);
      }
  }

  void clear() noexcept {
    cells_.clear();
    size_ = 0;
  }

  [[nodiscard]] std::size_t memory_bytes() const noexcept {
    std::size_t b = cells_.bucket_count() * sizeof(void*);
    for (const auto& [k, v] : cells_) b += sizeof(k) + sizeof(v) + 2 * sizeof(void*) + v.capacity() * sizeof(Index);
    return b;
  }

 private:
  [[nodiscard]] long long cell_of(double v) const noexcept { return regionmem::detail::grid_cell(v, cell_); }
  [[nodiscard]] static std::uint64_t key(long long x, long long y) noexcept {
    return regionmem::detail::grid_key(x, y);
  }
  double cell_;
  std::size_t size_ = 0;
  std::unordered_map<std::uint64_t, std::vector<Index>> cells_;
};

}  // namespace memory::detail
REGIONMEM_END_NAMESPACE
