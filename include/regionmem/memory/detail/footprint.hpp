// SPDX-License-Identifier: BSD-3-Clause
// regionmem: growth and footprint helpers of the memory's containers (internal).
//
// reserve_per_node grows a per-node vector by at least a quarter (amortised O(1) per element, at
// most 25 % of the capacity unused after a growth). tree_node_bytes / list_node_bytes estimate the
// heap bytes of one libstdc++ std::set / std::map node and one std::list node (the allocator's own
// header not counted): an estimate for memory_bytes(), exact for libstdc++ on LP64 targets.
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

#include "regionmem/version.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace memory::detail {

/// Reserves room for n elements in a vector that holds one entry per map node, growing its
/// capacity by at least a quarter (amortised O(1) per element, as doubling is, but at most 25 %
/// of the capacity unused after a growth instead of 50 %). A jump (the first call after a load
/// sizes it for the whole map) also leaves a quarter of n as growth room, so that the next node
/// does not reallocate the array. On throw v is unchanged.
template <class T>
void reserve_per_node(std::vector<T>& v, std::size_t n) {
  if (n > v.capacity()) v.reserve(std::max(n + n / 4, v.capacity() + v.capacity() / 4 + 16));
}

/// Heap bytes of one std::set / std::map node of value V (libstdc++: colour and 3 pointers, then
/// the value padded to a pointer) and of one std::list node; the allocator's header not counted.
template <class V>
constexpr std::size_t tree_node_bytes() noexcept {
  return 4 * sizeof(void*) + (sizeof(V) + sizeof(void*) - 1) / sizeof(void*) * sizeof(void*);
}
template <class V>
constexpr std::size_t list_node_bytes() noexcept {
  return 2 * sizeof(void*) + (sizeof(V) + sizeof(void*) - 1) / sizeof(void*) * sizeof(void*);
}

}  // namespace memory::detail
REGIONMEM_END_NAMESPACE
