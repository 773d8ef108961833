// SPDX-License-Identifier: BSD-3-Clause
// regionmem: what a clusterer call changed, so that a memory manager (or the host) can keep its
// per-region indexes exact without rescanning. Produced by every mutating clusterer call.
#pragma once

#include <vector>

#include "regionmem/core/types.hpp"
#include "regionmem/graph/node.hpp"

REGIONMEM_BEGIN_NAMESPACE

/// A node that received its first region.
template <NodeIdType Id>
struct RegionAssignment {
  Id node;
  RegionId region;
  friend bool operator==(const RegionAssignment&, const RegionAssignment&) = default;
};

/// A node that changed region.
template <NodeIdType Id>
struct RegionMove {
  Id node;
  RegionId from;
  RegionId to;
  friend bool operator==(const RegionMove&, const RegionMove&) = default;
};

/// The effect of one clusterer call. Apply in this order: created, assigned, moved, removed.
template <NodeIdType Id>
struct RegionChanges {
  std::vector<RegionId> created;               ///< regions that came into being
  std::vector<RegionAssignment<Id>> assigned;  ///< nodes placed for the first time
  std::vector<RegionMove<Id>> moved;           ///< existing nodes that changed region, in order
  std::vector<RegionId> removed;               ///< regions left empty (their ids are retired)
  [[nodiscard]] bool empty() const noexcept {
    return created.empty() && assigned.empty() && moved.empty() && removed.empty();
  }
  friend bool operator==(const RegionChanges&, const RegionChanges&) = default;
};

REGIONMEM_END_NAMESPACE
