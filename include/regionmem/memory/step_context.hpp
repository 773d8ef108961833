// SPDX-License-Identifier: BSD-3-Clause
// regionmem: what a policy part sees during a step — StepContext<Graph> (the memory, the step's
// input, its scores) and RankedScores (the scores ranked on demand).
//
// A StepContext is a read-only view valid for the duration of one policy.plan() call; it owns
// nothing. Complexity: score_of O(log S), ranked_top(m) O(S) when it extends the sorted prefix.
// Failure modes: none (no call throws). Thread-safety: the lazily sorted ranking is mutable, so
// one context must not be read from two threads at once.
#pragma once

#include <algorithm>
#include <cstddef>
#include <optional>
#include <span>
#include <vector>

#include "regionmem/core/types.hpp"
#include "regionmem/memory/concepts.hpp"
#include "regionmem/memory/params.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace memory {

/// A step's region scores ranked on demand: the first m by more_likely() are sorted when asked
/// for (selection O(S) + sort O(m log m) per extension), the rest stay unsorted. Region-ranked
/// retrieval usually needs a handful of regions, so a step costs O(S), not O(S log S).
class RankedScores {
 public:
  /// Takes the scores (any order). May allocate; nothing else changes on throw.
  void reset(std::span<const ScoredRegion> scores) {
    v_.assign(scores.begin(), scores.end());
    sorted_ = 0;
  }
  /// The min(m, S) most likely regions, sorted. Never throws.
  [[nodiscard]] std::span<const ScoredRegion> top(std::size_t m) const noexcept {
    m = std::min(m, v_.size());
    if (m > sorted_) {
      const auto first = v_.begin() + static_cast<std::ptrdiff_t>(sorted_);
      const auto mid = v_.begin() + static_cast<std::ptrdiff_t>(m);
      if (mid != v_.end()) std::nth_element(first, mid, v_.end(), Cmp{});
      std::sort(first, mid, Cmp{});
      sorted_ = m;
    }
    return {v_.data(), m};
  }
  [[nodiscard]] std::span<const ScoredRegion> all() const noexcept { return top(v_.size()); }
  [[nodiscard]] std::size_t size() const noexcept { return v_.size(); }
  [[nodiscard]] std::size_t capacity_bytes() const noexcept { return v_.capacity() * sizeof(ScoredRegion); }

 private:
  struct Cmp {  // a function object, so that the selection inlines the comparison
    bool operator()(const ScoredRegion& a, const ScoredRegion& b) const noexcept { return more_likely(a, b); }
  };
  mutable std::vector<ScoredRegion> v_;
  mutable std::size_t sorted_ = 0;
};

/// The read-only view a policy part gets during a step: the memory (after the STM push and the
/// region changes of this step), the step input, and the scores prepared for lookup.
template <MemoryGraph Graph>
class StepContext {
 public:
  using graph_type = Graph;
  using id_type = typename Graph::id_type;
  using index_type = typename Graph::index_type;
  using memory_type = MemoryState<Graph>;
  using plan_type = Plan<Graph>;

  StepContext(const MemoryState<Graph>& m, const StepInput<id_type>& in, std::optional<id_type> entered,
              const RankedScores& ranked, std::span<const ScoredRegion> by_id)
      : memory(m), input(in), entered_wm(entered), ranked_(&ranked), by_id_(by_id) {}

  const MemoryState<Graph>& memory;   ///< the memory as it stands before the plan is applied
  const StepInput<id_type>& input;    ///< this step's input
  std::optional<id_type> entered_wm;  ///< the node pushed STM -> WM this step, if any

  [[nodiscard]] const Graph& graph() const noexcept { return memory.graph(); }
  [[nodiscard]] const MemoryParams& params() const noexcept { return memory.params(); }
  /// The step's scores by decreasing likelihood (more_likely(): score, then smaller id). The
  /// first call of a step sorts them all, O(S log S); prefer ranked_top() when a prefix will do.
  [[nodiscard]] std::span<const ScoredRegion> ranked() const noexcept { return ranked_->all(); }
  /// The min(m, S) most likely regions, in the order of ranked(). O(S) when it extends the
  /// sorted prefix, O(1) otherwise.
  [[nodiscard]] std::span<const ScoredRegion> ranked_top(std::size_t m) const noexcept { return ranked_->top(m); }
  /// S, the number of scored regions this step.
  [[nodiscard]] std::size_t scored_regions() const noexcept { return ranked_->size(); }
  /// Score of a region this step; 0 when absent (and for no_region). O(log S).
  [[nodiscard]] float score_of(RegionId r) const noexcept {
    auto it = std::lower_bound(by_id_.begin(), by_id_.end(), r,
                               [](const ScoredRegion& s, RegionId v) { return s.region < v; });
    return (it != by_id_.end() && it->region == r) ? it->score : 0.0f;
  }
  /// True when region a is less likely than region b (reverse of more_likely over score_of).
  [[nodiscard]] bool less_likely(RegionId a, RegionId b) const noexcept {
    const float sa = score_of(a), sb = score_of(b);
    if (sa != sb) return sa < sb;
    return a > b;
  }

 private:
  const RankedScores* ranked_;
  std::span<const ScoredRegion> by_id_;
};

}  // namespace memory
REGIONMEM_END_NAMESPACE
