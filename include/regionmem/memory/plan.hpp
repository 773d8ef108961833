// SPDX-License-Identifier: BSD-3-Clause
// regionmem: Plan<Graph>, the mutable half of a step's policy — what the parts decided so far.
//
// Invariants (enforced by every call, whatever a part asks): only LTM nodes are retrieved, only WM
// nodes are transferred, an immune or just-retrieved node is never transferred, STM is never
// touched; each node appears at most once in each list; at most MemoryParams::max_loads nodes are
// retrieved (when it is not 0, uncapped). Complexity: every call O(1) (amortised:
// the per-node marks grow with the map). Failure modes: invalid_argument for an illegal request,
// unknown_id for a node the memory does not track; the plan is unchanged on throw.
// Thread-safety: one plan per step; not shared.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "regionmem/core/error.hpp"
#include "regionmem/memory/concepts.hpp"
#include "regionmem/memory/detail/footprint.hpp"
#include "regionmem/memory/params.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace memory {

/// The mutable half of a step's policy: what the parts decided so far. Parts call retrieve(),
/// immunize() and transfer(); rules are enforced here, so a host part cannot break the memory's
/// invariants (a node in exactly one place, STM never touched, immune nodes never transferred).
/// Membership queries O(1).
template <MemoryGraph Graph>
class Plan {
 public:
  using id_type = typename Graph::id_type;
  using index_type = typename Graph::index_type;

  explicit Plan(const MemoryState<Graph>& m) : m_(&m) {}

  /// WM slots reserved by the parts (sum of their reserved() hooks): k1 + k2 for Algorithm 1.
  [[nodiscard]] std::size_t reserved() const noexcept { return reserved_; }
  /// Adds to reserved(); WMPolicy calls it with each part's reserved() before any hook runs.
  void reserve_slots(std::size_t n) noexcept { reserved_ += n; }
  [[nodiscard]] std::size_t capacity() const noexcept { return m_->params().capacity; }
  /// |WM| once this plan is applied.
  [[nodiscard]] std::size_t wm_after() const noexcept {
    return m_->wm_size() + retrieved_.size() - transferred_.size();
  }
  /// How many nodes must still leave WM to meet the capacity.
  [[nodiscard]] std::size_t excess() const noexcept {
    const std::size_t w = wm_after();
    return w > capacity() ? w - capacity() : 0;
  }

  /// The step's load budget (MemoryParams::max_loads; 0 = uncapped).
  [[nodiscard]] std::size_t max_loads() const noexcept { return m_->params().max_loads; }
  /// Loads the budget still allows this step (SIZE_MAX when uncapped). Parts stop their walks
  /// when it reaches 0.
  [[nodiscard]] std::size_t loads_left() const noexcept {
    const std::size_t cap = max_loads();
    if (cap == MemoryParams::uncapped) return static_cast<std::size_t>(-1);
    return cap > retrieved_.size() ? cap - retrieved_.size() : 0;
  }

  /// Plans to bring an LTM node into WM. Returns false (and plans nothing) if it is already
  /// planned or the step's load budget is spent (loads_left() == 0). Throws invalid_argument when
  /// the node is not in LTM, unknown_id when the memory does not know it.
  bool retrieve(id_type id) {
    const index_type i = m_->checked_index(id);
    if (m_->place_at(i) != Place::ltm)
      throw invalid_argument("Plan::retrieve: node " + std::to_string(static_cast<std::int64_t>(id)) + " is in " +
                             std::string(to_string(m_->place_at(i))) + ", not in LTM");
    if (has(i, retrieved_bit) || loads_left() == 0) return false;
    mark(i, retrieved_bit, retrieved_);
    return true;
  }
  /// Protects a WM node (or a node retrieved by this plan) from transfer in this step. Returns
  /// false when it was already immune or cannot be transferred anyway (STM, LTM not retrieved).
  bool immunize(id_type id) {
    const index_type i = m_->checked_index(id);
    const Place p = m_->place_at(i);
    if (!(p == Place::wm || has(i, retrieved_bit)) || has(i, immune_bit)) return false;
    if (has(i, transferred_bit))
      throw invalid_argument("Plan::immunize: node " + std::to_string(static_cast<std::int64_t>(id)) +
                             " is already planned for transfer");
    mark(i, immune_bit, immune_);
    return true;
  }
  /// Plans to move a WM node to LTM. Returns false (and plans nothing) when it is immune, was
  /// retrieved by this plan or is already planned. Throws invalid_argument for an STM or LTM node.
  bool transfer(id_type id) {
    const index_type i = m_->checked_index(id);
    if (has(i, immune_bit) || has(i, retrieved_bit) || has(i, transferred_bit)) return false;
    if (m_->place_at(i) != Place::wm)
      throw invalid_argument("Plan::transfer: node " + std::to_string(static_cast<std::int64_t>(id)) + " is in " +
                             std::string(to_string(m_->place_at(i))) + ", not in WM");
    mark(i, transferred_bit, transferred_);
    return true;
  }

  /// Plans to re-stamp a WM node's age (the step it entered WM) with this step's, as RTAB-Map's
  /// Memory::updateAge does for the local map's nodes: among equal weights it then leaves WM
  /// last. Returns false when it is already planned. Throws invalid_argument for a node not in WM.
  /// A node this plan also transfers is not re-stamped.
  bool refresh(id_type id) {
    const index_type i = m_->checked_index(id);
    if (m_->place_at(i) != Place::wm)
      throw invalid_argument("Plan::refresh: node " + std::to_string(static_cast<std::int64_t>(id)) + " is in " +
                             std::string(to_string(m_->place_at(i))) + ", not in WM");
    if (has(i, refreshed_bit)) return false;
    mark(i, refreshed_bit, refreshed_);
    return true;
  }

  [[nodiscard]] bool is_retrieved(id_type id) const { return has(m_->checked_index(id), retrieved_bit); }
  [[nodiscard]] bool is_refreshed(id_type id) const { return has(m_->checked_index(id), refreshed_bit); }
  [[nodiscard]] std::size_t refreshed_count() const noexcept { return refreshed_.size(); }
  [[nodiscard]] bool is_immune(id_type id) const { return has(m_->checked_index(id), immune_bit); }
  [[nodiscard]] bool is_transferred(id_type id) const { return has(m_->checked_index(id), transferred_bit); }
  [[nodiscard]] std::size_t retrieved_count() const noexcept { return retrieved_.size(); }
  [[nodiscard]] std::size_t immune_count() const noexcept { return immune_.size(); }
  [[nodiscard]] std::size_t transferred_count() const noexcept { return transferred_.size(); }

  // Index-level variants for parts that iterate the memory's indexes (no id lookup).
  [[nodiscard]] bool is_retrieved_at(index_type i) const noexcept { return has(i, retrieved_bit); }
  [[nodiscard]] bool is_immune_at(index_type i) const noexcept { return has(i, immune_bit); }
  [[nodiscard]] bool is_refreshed_at(index_type i) const noexcept { return has(i, refreshed_bit); }

 private:
  template <MemoryGraph>
  friend class MemoryState;
  template <MemoryGraph, class>
  friend class WorkingMemory;

  static constexpr std::uint8_t retrieved_bit = 1, immune_bit = 2, transferred_bit = 4, refreshed_bit = 8;
  [[nodiscard]] bool has(index_type i, std::uint8_t bit) const noexcept {
    return i < marks_.size() && (marks_[i] & bit) != 0;
  }
  // Lists i, then sets its bit: if the list cannot grow, no bit is left set that clear() would
  // not reset (a stale mark would change the next step's plan).
  void mark(index_type i, std::uint8_t bit, std::vector<index_type>& list) {
    if (i >= marks_.size()) {
      const std::size_t n = std::max<std::size_t>(m_->graph().size(), static_cast<std::size_t>(i) + 1);
      detail::reserve_per_node(marks_, n);
      marks_.resize(n, 0);
    }
    list.push_back(i);
    marks_[i] = static_cast<std::uint8_t>(marks_[i] | bit);
  }
  void clear() noexcept {
    for (index_type i : retrieved_) marks_[i] = 0;
    for (index_type i : immune_) marks_[i] = 0;
    for (index_type i : transferred_) marks_[i] = 0;
    for (index_type i : refreshed_) marks_[i] = 0;
    retrieved_.clear();
    immune_.clear();
    transferred_.clear();
    refreshed_.clear();
    reserved_ = 0;
  }

  const MemoryState<Graph>* m_;
  std::vector<std::uint8_t> marks_;  // by graph index
  std::vector<index_type> retrieved_, immune_, transferred_, refreshed_;
  std::size_t reserved_ = 0;
};

}  // namespace memory
REGIONMEM_END_NAMESPACE
