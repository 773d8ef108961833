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
    case Place::stm:
      return "stm";
    case Place::wm:
      return "wm";
    case Place::ltm:
      return "ltm";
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

/// Sizes of the memories (RTAB-Map: Rtabmap/MemoryThr = capacity, Mem/STMSize = stm_size) and the
/// step's LTM load budget.
struct MemoryParams {
  std::size_t capacity = 50;  ///< N: WM size the policies keep to (>= 1)
  std::size_t stm_size = 10;  ///< STM length (0 = a new node enters WM at once)
  double grid_cell = 10.0;    ///< cell side (m) of the spatial index used by local-retrieval parts
  /// Most LTM -> WM loads of one step, all parts together (Plan::retrieve refuses the ones past
  /// it). 0 = uncapped: the paper's Algorithm 1 setting (RegionRetrieval may then load up to
  /// k1 + k3 nodes a step). RTAB-Map's defaults load at most Rtabmap/MaxRetrieved (2) +
  /// RGBD/MaxLocalRetrieved (2) = 4.
  std::size_t max_loads = 0;
  static constexpr std::size_t uncapped = 0;  ///< the value of max_loads that sets no budget
  /// How retrieved nodes are loaded (docs/integration.md "Asynchronous loads").
  /// 0 = synchronous (the default): a retrieved node is a loop-closure candidate from the next
  /// step on. k >= 1 = asynchronous: a retrieved node is a pending load until the host calls
  /// confirm_loaded (it becomes a candidate) or load_failed (it goes back to LTM). A pending node
  /// is in WM — it counts against |WM| <= capacity and, in the step that retrieved it, against
  /// max_loads — but is never a candidate nor a hypothesis. One still pending when the step k + 1
  /// steps after the one that retrieved it begins is dropped back to LTM by that step
  /// (Decision::expired): the host has k steps to finish a load.
  std::size_t load_timeout = 0;
  static constexpr std::size_t synchronous = 0;  ///< the value of load_timeout for synchronous loads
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
  std::vector<Id> retrieved;     ///< LTM -> WM (candidates from the next step, or pending loads), in plan order
  std::vector<Id> transferred;   ///< WM -> LTM, in plan order
  std::vector<Id> immune;        ///< WM (or just retrieved) nodes the policy protected this step
  std::optional<Id> entered_wm;  ///< the oldest STM node, pushed into WM by this step (if any)
  /// Asynchronous loads only: pending loads of earlier steps that timed out (MemoryParams::
  /// load_timeout) and went back to LTM at the start of this step; the host cancels them.
  std::vector<Id> expired;
  friend bool operator==(const Decision&, const Decision&) = default;
};

/// Input of one step: the new node and, optionally, the step's region changes (by reference: the
/// caller keeps them alive until step() returns; a temporary is refused at compile time), the
/// highest loop-closure hypothesis, the smoothed region scores and whether a loop closure was
/// accepted. Built in one expression:
///   StepInput<Id>(node, changes).with_hypothesis(h).with_scores(scores).with_loop_closure(ok)
/// Holds views (the scores span, the changes pointer), never copies; trivially copyable.
template <class Id>
class StepInput {
 public:
  /// A step without region changes.
  explicit StepInput(Id node) noexcept : node_(node) {}
  /// A step with the clusterer/labeller changes of this step (kept by reference).
  StepInput(Id node, const RegionChanges<Id>& changes) noexcept : node_(node), changes_(&changes) {}
  /// Refused: the changes would dangle once the full expression ends.
  StepInput(Id node, const RegionChanges<Id>&& changes) = delete;

  /// The WM node most similar to the new one (none: std::nullopt).
  StepInput& with_hypothesis(std::optional<Id> h) noexcept {
    hypothesis_ = h;
    return *this;
  }
  /// The step's smoothed region scores, each in [0, 1] (viewed, not copied; empty = none).
  StepInput& with_scores(std::span<const ScoredRegion> s) noexcept {
    scores_ = s;
    return *this;
  }
  /// Whether the host accepted a loop closure (with the highest hypothesis) this step.
  StepInput& with_loop_closure(bool accepted) noexcept {
    loop_closure_ = accepted;
    return *this;
  }

  /// The new node, already in the graph with its links.
  [[nodiscard]] Id node() const noexcept { return node_; }
  [[nodiscard]] std::optional<Id> highest_hypothesis() const noexcept { return hypothesis_; }
  [[nodiscard]] std::span<const ScoredRegion> region_scores() const noexcept { return scores_; }
  /// The step's region changes; nullptr when there are none.
  [[nodiscard]] const RegionChanges<Id>* region_changes() const noexcept { return changes_; }
  [[nodiscard]] bool loop_closure_accepted() const noexcept { return loop_closure_; }

 private:
  Id node_;
  const RegionChanges<Id>* changes_ = nullptr;
  std::optional<Id> hypothesis_;
  std::span<const ScoredRegion> scores_;
  bool loop_closure_ = false;
};

}  // namespace memory
REGIONMEM_END_NAMESPACE
