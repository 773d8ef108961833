// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the value types of a working-memory step — where a node lives (Place), the sizes of
// the memories (MemoryParams), the input of one step (StepInput) and what it decided (Decision).
//
// Plain values: no allocation except Decision's vectors, no global state; thread-safety as for
// any value type. Failure modes: place_from_string and MemoryParams::validate throw
// invalid_argument naming the offending value.
#pragma once

#include <cmath>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "regionmem/clustering/changes.hpp"
#include "regionmem/core/error.hpp"
#include "regionmem/core/types.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace memory {

/// Where a node lives.
enum class Place : std::uint8_t { stm, wm, ltm };

[[nodiscard]] constexpr std::string_view to_string(Place p) noexcept {
  switch (p) {
    case Place::stm: return "stm";
    case Place::wm: return "wm";
    case Place::ltm: return "ltm";
  }
  return "unknown";
}

/// Parses "stm", "wm", "ltm"; throws invalid_argument otherwise.
[[nodiscard]] inline Place place_from_string(std::string_view s) {
  if (s == "stm") return Place::stm;
  if (s == "wm") return Place::wm;
  if (s == "ltm") return Place::ltm;
  throw invalid_argument("unknown memory place '" + std::string(s) + "'");
}

/// Sizes of the memories (RTAB-Map: Rtabmap/MemoryThr = capacity, Mem/STMSize = stm_size).
struct MemoryParams {
  std::size_t capacity = 50;  ///< N: WM size the policies keep to (>= 1)
  std::size_t stm_size = 10;  ///< STM length (0 = a new node enters WM at once)
  double grid_cell = 10.0;    ///< cell side (m) of the spatial index used by local-retrieval parts
  void validate() const {
    if (capacity < 1) throw invalid_argument("MemoryParams: capacity must be >= 1, got 0");
    if (!std::isfinite(grid_cell) || !(grid_cell > 0))
      throw invalid_argument("MemoryParams: grid_cell must be finite and > 0, got " + std::to_string(grid_cell));
  }
  friend bool operator==(const MemoryParams&, const MemoryParams&) = default;
};

/// What one step decided. The host applies the same moves to its own storage.
template <class Id>
struct Decision {
  std::vector<Id> retrieved;      ///< LTM -> WM (candidates from the next step), in plan order
  std::vector<Id> transferred;    ///< WM -> LTM, in plan order
  std::vector<Id> immune;         ///< WM (or just retrieved) nodes the policy protected this step
  std::optional<Id> entered_wm;   ///< the oldest STM node, pushed into WM by this step (if any)
};

/// Input of one step.
template <class Id>
struct StepInput {
  Id node{};                                     ///< the new node, already in the graph with its links
  std::optional<Id> highest_hypothesis{};       ///< WM node most similar to `node` (may be none)
  std::span<const ScoredRegion> region_scores{};  ///< smoothed region scores (empty = none)
  const RegionChanges<Id>* region_changes = nullptr;  ///< clusterer/labeller changes of this step
  bool loop_closure_accepted = false;           ///< a loop closure was accepted this step
};

}  // namespace memory
REGIONMEM_END_NAMESPACE
