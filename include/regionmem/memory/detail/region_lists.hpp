// SPDX-License-Identifier: BSD-3-Clause
// regionmem: RegionLists<Index>, the per-region member lists of the memory manager (internal).
//
// Every tracked node is on exactly one list, its region's; a list is circular, doubly linked
// through two per-node arrays (next, prev) and sorted by age (graph index, oldest first), and
// holds the region's nodes of every place, so moving a node between WM and LTM never touches it.
// A list is named by its Members record (head = oldest member, and the region's counts by place),
// which the caller stores (memory/state.hpp keeps them in a RegionTable).
// Complexity: link O(1) for a node newer than every member (a new node), else O(members newer
// than it); unlink O(1). Failure modes: reserve / resize may throw std::bad_alloc (reserve first:
// then resize never throws); link / unlink never throw. Thread-safety: as for a std::vector.
#pragma once

#include <cstddef>
#include <limits>
#include <vector>

#include "regionmem/memory/detail/footprint.hpp"
#include "regionmem/version.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace memory::detail {

template <class Index>
class RegionLists {
 public:
  static constexpr Index nil = std::numeric_limits<Index>::max();

  /// One region: the head (oldest) of its member list and its node counts by place.
  struct Members {
    Index head = nil;
    Index wm = 0, ltm = 0, stm = 0;
    [[nodiscard]] bool empty() const noexcept { return wm == 0 && ltm == 0 && stm == 0; }
  };

  /// The member after i on its list (the list is circular: the newest member's next is the head).
  [[nodiscard]] Index next(Index i) const noexcept { return next_[i]; }
  [[nodiscard]] std::size_t size() const noexcept { return next_.size(); }

  /// Room for n nodes (growth by reserve_per_node). On throw nothing changed.
  void reserve(std::size_t n) {
    reserve_per_node(next_, n);
    reserve_per_node(prev_, n);
  }
  /// Covers n nodes (new ones unlinked). Never throws after reserve(n).
  void resize(std::size_t n) {
    next_.resize(n, nil);
    prev_.resize(n, nil);
  }

  /// Inserts i into b's list at its age rank, searching back from the newest member: O(1) for a
  /// node newer than every member (the usual case: a new node), else O(members newer than i).
  void link(Members& b, Index i) noexcept {
    if (b.head == nil) {
      next_[i] = prev_[i] = i;
      b.head = i;
      return;
    }
    Index p = prev_[b.head];  // newest member
    while (p > i) {
      if (p == b.head) {  // i is older than every member: it becomes the head
        p = prev_[b.head];
        b.head = i;
        break;
      }
      p = prev_[p];
    }
    const Index n = next_[p];
    next_[p] = i;
    prev_[i] = p;
    next_[i] = n;
    prev_[n] = i;
  }
  /// Removes i from b's list. O(1).
  void unlink(Members& b, Index i) noexcept {
    if (next_[i] == i) {
      b.head = nil;
    } else {
      next_[prev_[i]] = next_[i];
      prev_[next_[i]] = prev_[i];
      if (b.head == i) b.head = next_[i];
    }
    next_[i] = prev_[i] = nil;
  }

  void swap(RegionLists& o) noexcept {
    next_.swap(o.next_);
    prev_.swap(o.prev_);
  }
  /// Heap bytes of the two per-node arrays (by capacity).
  [[nodiscard]] std::size_t memory_bytes() const noexcept {
    return (next_.capacity() + prev_.capacity()) * sizeof(Index);
  }

 private:
  std::vector<Index> next_, prev_;
};

}  // namespace memory::detail
REGIONMEM_END_NAMESPACE
