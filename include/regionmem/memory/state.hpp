// SPDX-License-Identifier: BSD-3-Clause
// regionmem: MemoryState<Graph> — the policy-independent state of a working memory (the place,
// region and weight of every tracked node, the per-region indexes) and its queries — and
// MemorySnapshot<Id>, its saved form (io/memory_json.hpp).
//
// Invariants: every tracked node is in exactly one place (STM, WM or LTM); |STM| <= stm_size after
// every step; per-region counts equal the nodes of that region in each place; a region's member
// list is sorted by age; every pending load (asynchronous loads) is a WM node, listed once, and
// never a candidate. Complexity: see each member; none depends on the number of nodes n
// except snapshot() and memory_bytes() of the per-node arrays (O(n)).
// Failure modes: queries on an untracked node throw unknown_id ("memory node"); is_in and knows
// never throw. Mutation goes through WorkingMemory (strong guarantee there).
// Thread-safety: const members may run concurrently; mutation needs external locking.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <list>
#include <map>
#include <optional>
#include <set>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <unordered_map>
#include <utility>
#include <vector>

#include "regionmem/clustering/changes.hpp"
#include "regionmem/core/assert.hpp"
#include "regionmem/core/error.hpp"
#include "regionmem/core/types.hpp"
#include "regionmem/memory/concepts.hpp"
#include "regionmem/memory/detail/footprint.hpp"
#include "regionmem/memory/detail/region_lists.hpp"
#include "regionmem/memory/detail/region_table.hpp"
#include "regionmem/memory/detail/spatial_grid.hpp"
#include "regionmem/memory/params.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace memory {

/// Saved memory state (what io/memory_json.hpp writes): one entry per known node, the STM order
/// and the last loop closure. Nodes are listed oldest first.
template <class Id>
struct MemorySnapshot {
  struct Node {
    Id id;
    Place place;
    RegionId region = no_region;
    int weight = 0;
    std::uint64_t entered = 0;  ///< WM node: the step it entered WM (its RTAB-Map age); else 0
    friend bool operator==(const Node&, const Node&) = default;
  };
  MemoryParams params;
  std::uint64_t clock = 0;  ///< steps taken (the stamp the next node entering WM gets)
  std::vector<Node> nodes;
  std::vector<Id> stm;                  ///< STM order, oldest first (exactly the nodes with place stm)
  std::optional<Id> last_loop_closure;  ///< node of the step that last accepted a loop closure
  /// Asynchronous loads: (WM node, the step that retrieved it) of every pending load, oldest first.
  std::vector<std::pair<Id, std::uint64_t>> pending;
  friend bool operator==(const MemorySnapshot&, const MemorySnapshot&) = default;
};

/// Policy-independent state and queries of a working memory. WorkingMemory holds one (state());
/// policy parts see it as `ctx.memory`. Only WorkingMemory mutates it.
///
/// Layout (what makes a node cheap; docs/performance.md): per graph index a region id, a place
/// byte and the two links of its region's member list (13 B; 4 B more once a host sets a non-zero
/// weight); per region one 20-byte slot of an open-addressing table (head of its member list,
/// its WM / LTM / STM counts); per WM node three tree nodes (age → WM-entry step, (weight, entry step, age), (region, age)),
/// per STM node one list node. A region's member list is circular, doubly linked and sorted by
/// age, and holds its nodes of every place, so moving a node between WM and LTM never touches it.
template <MemoryGraph Graph>
class MemoryState {
 public:
  using graph_type = Graph;
  using id_type = typename Graph::id_type;
  using index_type = typename Graph::index_type;

  MemoryState(const Graph& graph, MemoryParams params, bool spatial_index)
      : graph_(&graph), params_(params), use_grid_(spatial_index), grid_(params.grid_cell) {
    params_.validate();
  }

  [[nodiscard]] const Graph& graph() const noexcept { return *graph_; }
  [[nodiscard]] const MemoryParams& params() const noexcept { return params_; }

  [[nodiscard]] std::size_t wm_size() const noexcept { return wm_.size(); }
  [[nodiscard]] std::size_t stm_size() const noexcept { return stm_.size(); }
  [[nodiscard]] std::size_t ltm_size() const noexcept { return ltm_count_; }
  [[nodiscard]] std::size_t size() const noexcept { return wm_.size() + stm_.size() + ltm_count_; }

  /// True when the memory tracks this node (it was stepped or imported).
  [[nodiscard]] bool knows(id_type id) const {
    if (!graph_->contains(id)) return false;
    const auto i = static_cast<std::size_t>(graph_->index_of(id));
    return i < place_.size() && place_[i] != unknown_place;
  }
  /// True when the node is tracked and in place p (false for an unknown node: never throws). O(1).
  [[nodiscard]] bool is_in(id_type id, Place p) const noexcept {
    if (!graph_->contains(id)) return false;
    const auto i = static_cast<std::size_t>(graph_->index_of(id));
    return i < place_.size() && place_[i] == static_cast<std::uint8_t>(p);
  }
  /// Place of a node; throws unknown_id ("memory node") for a node the memory does not track.
  [[nodiscard]] Place place_of(id_type id) const { return place_at(checked_index(id)); }
  /// Region of a node (no_region if unplaced); throws unknown_id.
  [[nodiscard]] RegionId region_of(id_type id) const { return region_[checked_index(id)]; }
  /// Rehearsal weight of a node; throws unknown_id.
  [[nodiscard]] int weight_of(id_type id) const { return weight_at(checked_index(id)); }

  /// Calls f(id) for every WM node but the pending loads (the loop-closure candidates), oldest
  /// first. O(|WM| + pending loads).
  template <class F>
  void for_each_candidate(F&& f) const {
    if (pending_.empty()) {
      for (const auto& e : wm_) f(graph_->id_at(e.first));
      return;
    }
    auto p = pending_.begin();
    for (const auto& e : wm_) {
      while (p != pending_.end() && p->first < e.first) ++p;
      if (p == pending_.end() || p->first != e.first) f(graph_->id_at(e.first));
    }
  }
  [[nodiscard]] std::vector<id_type> candidates() const {
    std::vector<id_type> out;
    out.reserve(wm_.size() - pending_.size());
    for_each_candidate([&](id_type id) { out.push_back(id); });
    return out;
  }
  /// Calls f(id) for every STM node, oldest first. O(|STM|).
  template <class F>
  void for_each_stm(F&& f) const {
    for (index_type i : stm_) f(graph_->id_at(i));
  }
  /// STM nodes, oldest first.
  [[nodiscard]] std::vector<id_type> stm_nodes() const {
    std::vector<id_type> out;
    out.reserve(stm_.size());
    for (index_type i : stm_) out.push_back(graph_->id_at(i));
    return out;
  }

  /// Number of nodes of region r in a place. O(1) average.
  [[nodiscard]] std::size_t region_count(RegionId r, Place p) const noexcept {
    const Members* b = members(r);
    if (b == nullptr) return 0;
    switch (p) {
      case Place::stm:
        return b->stm;
      case Place::wm:
        return b->wm;
      case Place::ltm:
        return b->ltm;
    }
    return 0;
  }
  /// Calls f(id) for the WM or LTM nodes of region r, oldest first, while f returns true (a void f
  /// visits all). p must be wm or ltm (stm visits nothing). Cost: WM O(log |WM|) + O(1) per
  /// visited node; LTM O(1) per visited node plus the region's WM and STM nodes older than the
  /// last one visited, which are skipped (at most |WM| + stm_size).
  template <class F>
  void for_each_in_region(RegionId r, Place p, F&& f) const {
    if (p == Place::wm) {
      for (auto it = wm_by_region_.lower_bound({r, index_type{0}}); it != wm_by_region_.end() && it->first == r; ++it)
        if (!call_continue(f, graph_->id_at(it->second))) return;
      return;
    }
    if (p != Place::ltm) return;
    const Members* b = members(r);
    if (b == nullptr || b->ltm == 0) return;
    std::size_t left = b->ltm;
    index_type i = b->head;
    while (true) {
      if (place_[i] == static_cast<std::uint8_t>(Place::ltm)) {
        if (!call_continue(f, graph_->id_at(i)) || --left == 0) return;
      }
      i = lists_.next(i);
    }
  }
  /// Calls f(id, place) for every node of region r in any place (STM, WM, LTM), oldest first,
  /// while f returns true. O(1) per visited node: the cost is that of the region, never of the map.
  template <class F>
  void for_each_member(RegionId r, F&& f) const {
    const Members* b = members(r);
    if (b == nullptr) return;
    std::size_t left = b->stm + b->wm + b->ltm;
    if (left == 0) return;
    index_type i = b->head;
    while (true) {
      if (!f(graph_->id_at(i), static_cast<Place>(place_[i])) || --left == 0) return;
      i = lists_.next(i);
    }
  }
  /// Oldest WM/LTM node of region r. WM O(log |WM|); LTM O(1) plus the skipped nodes of
  /// for_each_in_region.
  [[nodiscard]] std::optional<id_type> oldest_in_region(RegionId r, Place p) const {
    std::optional<id_type> out;
    for_each_in_region(r, p, [&](id_type id) {
      out = id;
      return false;
    });
    return out;
  }
  /// Calls f(region) for every region (no_region included) with at least one WM node, in no
  /// particular but deterministic order. O(R log |WM|), R = regions with WM nodes <= |WM|.
  template <class F>
  void for_each_wm_region(F&& f) const {
    for (auto it = wm_by_region_.begin(); it != wm_by_region_.end();) {
      const RegionId r = it->first;
      f(r);
      it = wm_by_region_.upper_bound({r, std::numeric_limits<index_type>::max()});
    }
  }
  /// Calls f(id) for WM nodes by ascending (weight, WM-entry step, age) — RTAB-Map's transfer
  /// order (Memory.cpp, WeightAgeIdKey: weight, then the time the node entered WM in whole
  /// seconds, then id; one step is one second at 1 Hz keyframes) — while f returns true.
  template <class F>
  void for_each_wm_by_weight(F&& f) const {
    for (const TransferKey& k : wm_by_weight_)
      if (!call_continue(f, graph_->id_at(k.index))) return;
  }
  /// The same order as it will be once `plan` is applied: the WM nodes the plan refreshes
  /// (Plan::refresh, RTAB-Map's Memory::updateAge) take this step's stamp. O(W + r log r) for r
  /// refreshed nodes; allocates (r keys).
  template <class P, class F>
  void for_each_wm_by_weight(const P& plan, F&& f) const {
    if (plan.refreshed_count() == 0) return for_each_wm_by_weight(std::forward<F>(f));
    std::vector<TransferKey> fresh;
    fresh.reserve(plan.refreshed_count());
    for (index_type i : plan.refreshed_) fresh.push_back({weight_at(i), clock_, i});
    std::sort(fresh.begin(), fresh.end());
    std::size_t next = 0;
    for (const TransferKey& k : wm_by_weight_) {
      if (plan.is_refreshed_at(k.index)) continue;
      for (; next < fresh.size() && fresh[next] < k; ++next)
        if (!call_continue(f, graph_->id_at(fresh[next].index))) return;
      if (!call_continue(f, graph_->id_at(k.index))) return;
    }
    for (; next < fresh.size(); ++next)
      if (!call_continue(f, graph_->id_at(fresh[next].index))) return;
  }
  /// The step a WM node entered WM (or was last refreshed); throws unknown_id for an untracked
  /// node, invalid_argument for a node not in WM.
  [[nodiscard]] std::uint64_t entered_wm_at(id_type id) const {
    const index_type i = checked_index(id);
    const auto it = wm_.find(i);
    if (it == wm_.end())
      throw invalid_argument("entered_wm_at: node " + std::to_string(static_cast<std::int64_t>(id)) + " is in " +
                             std::string(to_string(place_at(i))) + ", not in WM");
    return it->second;
  }
  /// Steps taken: the stamp a node entering WM in the current step gets.
  [[nodiscard]] std::uint64_t clock() const noexcept { return clock_; }
  /// Calls f(id) for WM nodes not older than `id_from` (age >= its age), oldest first, while f
  /// returns true.
  template <class F>
  void for_each_wm_since(id_type id_from, F&& f) const {
    for (auto it = wm_.lower_bound(graph_->index_of(id_from)); it != wm_.end(); ++it)
      if (!call_continue(f, graph_->id_at(it->first))) return;
  }
  /// True when a spatial index of the nodes is kept (the policy asked for one).
  [[nodiscard]] bool has_spatial_index() const noexcept { return use_grid_; }
  /// Calls f(id) for every tracked node (any place) whose grid cell lies within `radius` of p in
  /// x and y (a superset of the disc: the caller checks its metric). Cost O(nodes in those cells).
  /// Throws invalid_argument when the memory keeps no spatial index.
  template <class P, class F>
  void for_each_near(const P& p, double radius, F&& f) const {
    if (!use_grid_) throw invalid_argument("MemoryState::for_each_near: no spatial index (policy does not need one)");
    grid_.for_each_near(static_cast<double>(p[0]), static_cast<double>(p[1]), radius,
                        [&](index_type i) { f(graph_->id_at(i)); });
  }
  /// Node of the last step that accepted a loop closure.
  [[nodiscard]] std::optional<id_type> last_loop_closure() const {
    if (!last_lc_) return std::nullopt;
    return graph_->id_at(*last_lc_);
  }

  /// True when graph index i is tracked (also for an index the graph has since removed).
  [[nodiscard]] bool tracks_index(index_type i) const noexcept {
    return static_cast<std::size_t>(i) < place_.size() && place_[i] != unknown_place;
  }
  // ---- asynchronous loads (MemoryParams::load_timeout >= 1) ----
  // A pending load is a WM node (every WM index holds it) listed in pending_; it is no candidate.

  /// True when retrieved nodes wait for the host's confirm_loaded / load_failed.
  [[nodiscard]] bool async_loads() const noexcept { return params_.load_timeout != MemoryParams::synchronous; }
  /// Number of pending loads (WM nodes that are not candidates yet). O(1).
  [[nodiscard]] std::size_t pending_count() const noexcept { return pending_.size(); }
  /// True when the node is a pending load (false for an unknown node: never throws). O(log P).
  [[nodiscard]] bool is_pending(id_type id) const noexcept {
    if (pending_.empty() || !graph_->contains(id)) return false;
    return pending_at(graph_->index_of(id));
  }
  /// The pending loads, oldest first. O(P).
  [[nodiscard]] std::vector<id_type> pending_loads() const {
    std::vector<id_type> out;
    out.reserve(pending_.size());
    for (const auto& e : pending_) out.push_back(graph_->id_at(e.first));
    return out;
  }
  /// The step that retrieved a pending load; throws unknown_id for an untracked node,
  /// invalid_argument for a node that is not a pending load.
  [[nodiscard]] std::uint64_t load_issued_at(id_type id) const {
    const index_type i = checked_index(id);
    const auto it = find_pending(i);
    if (it == pending_.end() || it->first != i)
      throw invalid_argument("load_issued_at: node " + std::to_string(static_cast<std::int64_t>(id)) +
                             " is not a pending load");
    return it->second;
  }

  /// Index-level access for parts (no id lookup): place of a tracked node by graph index.
  [[nodiscard]] Place place_at(index_type i) const noexcept {
    REGIONMEM_ASSERT(i < place_.size() && place_[i] != unknown_place, "place_at on an untracked node");
    return static_cast<Place>(place_[i]);
  }
  /// Graph index of a tracked node; throws unknown_id otherwise.
  [[nodiscard]] index_type checked_index(id_type id) const {
    if (graph_->contains(id)) {
      const index_type i = graph_->index_of(id);
      if (static_cast<std::size_t>(i) < place_.size() && place_[i] != unknown_place) return i;
    }
    throw unknown_id("memory node", static_cast<std::int64_t>(id));
  }

  /// The whole state, for saving (io/memory_json.hpp). O(n).
  [[nodiscard]] MemorySnapshot<id_type> snapshot() const {
    MemorySnapshot<id_type> s;
    s.params = params_;
    s.clock = clock_;
    s.nodes.reserve(size());
    for (std::size_t k = 0; k < place_.size(); ++k) {
      if (place_[k] == unknown_place) continue;
      const auto i = static_cast<index_type>(k);
      const auto p = static_cast<Place>(place_[k]);
      s.nodes.push_back({graph_->id_at(i), p, region_[k], weight_at(i), p == Place::wm ? wm_.find(i)->second : 0});
    }
    s.stm = stm_nodes();
    s.last_loop_closure = last_loop_closure();
    s.pending.reserve(pending_.size());
    for (const auto& [i, at] : pending_) s.pending.emplace_back(graph_->id_at(i), at);
    return s;
  }

  /// Bytes held by the memory's own containers: vectors by capacity, the region table by its
  /// slots, std::set / std::list nodes estimated as their libstdc++ layout (colour + 3 pointers,
  /// resp. 2 pointers, then the value padded to a pointer; the allocator's own header not counted).
  /// The sum of memory_parts().
  [[nodiscard]] std::size_t memory_bytes() const noexcept {
    std::size_t b = 0;
    memory_parts([&](std::string_view, std::size_t n) { b += n; });
    return b;
  }

  /// Calls visit(part name, bytes) for each container counted by memory_bytes(). O(n) (the grid).
  template <class Visit>
  void memory_parts(Visit&& visit) const {
    visit("state_object", sizeof(*this));
    visit("node_region", region_.capacity() * sizeof(RegionId));
    visit("node_place", place_.capacity() * sizeof(std::uint8_t));
    visit("region_lists", lists_.memory_bytes());
    visit("node_weight", weights_.capacity() * sizeof(int));
    visit("wm_sets", wm_.size() * detail::tree_node_bytes<std::pair<const index_type, std::uint64_t>>() +
                         wm_by_weight_.size() * detail::tree_node_bytes<TransferKey>() +
                         wm_by_region_.size() * detail::tree_node_bytes<std::pair<RegionId, index_type>>());
    visit("stm_list", stm_.size() * detail::list_node_bytes<index_type>());
    visit("region_table", regions_.memory_bytes());
    visit("pending", pending_.capacity() * sizeof(PendingLoad));
    visit("grid", use_grid_ ? grid_.memory_bytes() : std::size_t{0});
  }

 private:
  template <MemoryGraph, class>
  friend class WorkingMemory;

  static constexpr std::uint8_t unknown_place = 0xff;
  /// A WM node's key in RTAB-Map's transfer order.
  struct TransferKey {
    int weight;
    std::uint64_t entered;
    index_type index;
    friend auto operator<=>(const TransferKey&, const TransferKey&) = default;
  };
  using Lists = detail::RegionLists<index_type>;
  using Members = typename Lists::Members;
  void link(Members& b, index_type i) noexcept { lists_.link(b, i); }
  void unlink(Members& b, index_type i) noexcept { lists_.unlink(b, i); }

  template <class F, class A>
  static bool call_continue(F& f, A&& a) {
    if constexpr (std::is_void_v<std::invoke_result_t<F&, A>>) {
      f(std::forward<A>(a));
      return true;
    } else {
      return static_cast<bool>(f(std::forward<A>(a)));
    }
  }

  [[nodiscard]] int weight_at(index_type i) const noexcept { return weights_.empty() ? 0 : weights_[i]; }
  [[nodiscard]] Members* members(RegionId r) noexcept { return r == no_region ? &unplaced_ : regions_.find(r); }
  [[nodiscard]] const Members* members(RegionId r) const noexcept {
    return r == no_region ? &unplaced_ : regions_.find(r);
  }

  // ---- primitive mutations (used by WorkingMemory) ----

  /// Makes the per-node arrays cover index i and the graph's current size. On throw nothing
  /// changed (every array is reserved before any grows).
  void cover(index_type i) {
    const std::size_t n = std::max<std::size_t>(graph_->size(), static_cast<std::size_t>(i) + 1);
    if (n <= place_.size()) return;
    detail::reserve_per_node(region_, n);
    detail::reserve_per_node(place_, n);
    lists_.reserve(n);
    if (!weights_.empty()) detail::reserve_per_node(weights_, n);
    region_.resize(n, no_region);
    place_.resize(n, unknown_place);
    lists_.resize(n);
    if (!weights_.empty()) weights_.resize(n, 0);
  }
  /// Allocates the weights (all 0 until now). On throw nothing changed.
  void ensure_weights() {
    if (!weights_.empty() || place_.empty()) return;
    std::vector<int> w;
    w.reserve(place_.capacity());
    w.resize(place_.size(), 0);
    weights_.swap(w);
  }
  /// The members record of region r, created if absent (may allocate). The pointer is valid until
  /// the next creation or drop of a region.
  Members* ensure_members(RegionId r) { return r == no_region ? &unplaced_ : regions_.try_emplace(r).first; }

  /// Starts tracking node i in STM (pushed at the back), region r. Allocates; on throw nothing
  /// changed (the record of region r may have been created, empty).
  void track_stm(index_type i, RegionId r) {
    cover(i);
    Members* b = ensure_members(r);  // may allocate
    std::list<index_type> tmp{i};    // may allocate
    if (use_grid_) {
      const auto& p = graph_->position(graph_->id_at(i));
      grid_.insert(i, static_cast<double>(p[0]), static_cast<double>(p[1]));
    }
    stm_.splice(stm_.end(), tmp);
    link(*b, i);
    ++b->stm;
    region_[i] = r;
    place_[i] = static_cast<std::uint8_t>(Place::stm);
    if (!weights_.empty()) weights_[i] = 0;
  }
  /// Undoes track_stm of the newest STM node (within the same step, so the graph position it was
  /// filed at is still its current one). Never throws.
  void untrack_newest_stm() noexcept {
    const index_type i = stm_.back();
    stm_.pop_back();
    Members& b = *members(region_[i]);
    --b.stm;
    unlink(b, i);
    if (use_grid_) {
      const auto& p = graph_->position(graph_->id_at(i));
      grid_.erase(i, static_cast<double>(p[0]), static_cast<double>(p[1]));
    }
    region_[i] = no_region;
    place_[i] = unknown_place;
    if (!weights_.empty()) weights_[i] = 0;
  }

  /// Import: adds node i in place p without linking it into its region's list (link_all() does,
  /// in age order) and, for STM, without queueing it in stm_ (the caller sets the order).
  /// Allocates; a throw leaves the object inconsistent (import works on a scratch copy).
  void track_unlinked(index_type i, RegionId r, int weight, Place p, std::uint64_t entered) {
    cover(i);
    if (weight != 0) ensure_weights();
    Members* b = ensure_members(r);
    if (use_grid_) {
      const auto& pos = graph_->position(graph_->id_at(i));
      grid_.insert(i, static_cast<double>(pos[0]), static_cast<double>(pos[1]));
    }
    region_[i] = r;
    place_[i] = static_cast<std::uint8_t>(p);
    if (!weights_.empty()) weights_[i] = weight;
    switch (p) {
      case Place::stm:
        ++b->stm;
        break;
      case Place::wm:
        wm_.emplace(i, entered);
        wm_by_weight_.insert({weight, entered, i});
        wm_by_region_.insert({r, i});
        ++b->wm;
        break;
      case Place::ltm:
        ++b->ltm;
        ++ltm_count_;
        break;
    }
  }
  /// Import: links every tracked node into its region's list, oldest first (each an O(1) append).
  void link_all() noexcept {
    for (std::size_t k = 0; k < place_.size(); ++k)
      if (place_[k] != unknown_place) link(*members(region_[k]), static_cast<index_type>(k));
  }

  /// Makes sure a record exists for region r (may allocate). Returns true when it was created.
  bool ensure_bucket(RegionId r) { return r != no_region && regions_.try_emplace(r).second; }
  /// Erases r's record if the region holds no node. Never throws.
  void drop_if_empty(RegionId r) noexcept {
    if (r == no_region) return;
    if (const Members* b = regions_.find(r); b != nullptr && b->empty()) regions_.erase(r);
  }

  /// Moves node i from its region to region `to` (whose record must exist). Never allocates:
  /// O(1) to leave the old list, O(members of `to` newer than i) to enter the new one, O(log |WM|)
  /// for a WM node.
  void set_region(index_type i, RegionId to) noexcept {
    const RegionId from = region_[i];
    if (from == to) return;
    Members* bf = members(from);
    Members* bt = members(to);
    REGIONMEM_ASSERT(bf != nullptr && bt != nullptr, "set_region: region record missing");
    unlink(*bf, i);
    link(*bt, i);
    switch (static_cast<Place>(place_[i])) {
      case Place::stm:
        --bf->stm;
        ++bt->stm;
        break;
      case Place::wm: {
        --bf->wm;
        ++bt->wm;
        auto nh = wm_by_region_.extract({from, i});
        nh.value().first = to;
        wm_by_region_.insert(std::move(nh));
        break;
      }
      case Place::ltm:
        --bf->ltm;
        ++bt->ltm;
        break;
    }
    region_[i] = to;
  }

  /// Inserts WM node i, entered at step `entered`, into the three WM indexes. Allocates; on throw
  /// nothing changed.
  void insert_wm_indexes(index_type i, std::uint64_t entered) {
    auto a = wm_.emplace(i, entered).first;  // may throw: nothing changed yet
    try {
      auto c = wm_by_weight_.insert({weight_at(i), entered, i}).first;
      try {
        wm_by_region_.insert({region_[i], i});
      } catch (...) {
        wm_by_weight_.erase(c);
        throw;
      }
    } catch (...) {
      wm_.erase(a);
      throw;
    }
  }
  /// Erases WM node i from the three WM indexes; returns the step it entered WM.
  std::uint64_t erase_wm_indexes(index_type i) noexcept {
    const auto it = wm_.find(i);
    const std::uint64_t entered = it->second;
    wm_by_region_.erase({region_[i], i});
    wm_by_weight_.erase({weight_at(i), entered, i});
    wm_.erase(it);
    return entered;
  }
  /// Re-stamps WM node i as entered at step s (RTAB-Map's Memory::updateAge); returns its old
  /// stamp. Never allocates (node handles).
  std::uint64_t restamp(index_type i, std::uint64_t s) noexcept {
    const auto it = wm_.find(i);
    const std::uint64_t old = it->second;
    auto nh = wm_by_weight_.extract({weight_at(i), old, i});
    nh.value().entered = s;
    wm_by_weight_.insert(std::move(nh));
    it->second = s;
    return old;
  }

  /// Pops the oldest STM node into WM, stamped with the current step. Allocates (sets); on throw
  /// nothing changed.
  index_type stm_to_wm() {
    const index_type i = stm_.front();
    insert_wm_indexes(i, clock_);
    Members& b = *members(region_[i]);
    --b.stm;
    ++b.wm;
    stm_.pop_front();
    place_[i] = static_cast<std::uint8_t>(Place::wm);
    return i;
  }
  /// Undoes stm_to_wm() of node i. Allocates one list node.
  void wm_to_stm_front(index_type i) {
    stm_.push_front(i);
    erase_wm_indexes(i);
    Members& b = *members(region_[i]);
    --b.wm;
    ++b.stm;
    place_[i] = static_cast<std::uint8_t>(Place::stm);
  }

  /// Moves a WM node to LTM (returns the step it had entered WM) or back (stamped `entered`, by
  /// default the current step). WM -> LTM never allocates; LTM -> WM allocates (on throw nothing
  /// changed). Neither touches the region's member list.
  std::uint64_t wm_to_ltm(index_type i) noexcept {
    const std::uint64_t entered = erase_wm_indexes(i);
    Members& b = *members(region_[i]);
    --b.wm;
    ++b.ltm;
    ++ltm_count_;
    place_[i] = static_cast<std::uint8_t>(Place::ltm);
    return entered;
  }
  void ltm_to_wm(index_type i) { ltm_to_wm(i, clock_); }
  void ltm_to_wm(index_type i, std::uint64_t entered) {
    insert_wm_indexes(i, entered);
    Members& b = *members(region_[i]);
    --b.ltm;
    ++b.wm;
    --ltm_count_;
    place_[i] = static_cast<std::uint8_t>(Place::wm);
  }

  /// Sets a weight. Allocates the weights the first time one is non-zero (on throw nothing
  /// changed).
  void set_weight_at(index_type i, int w) {
    if (weights_.empty()) {
      if (w == 0) return;
      ensure_weights();
    }
    if (place_[i] == static_cast<std::uint8_t>(Place::wm)) {
      auto nh = wm_by_weight_.extract({weights_[i], wm_.find(i)->second, i});
      nh.value().weight = w;
      wm_by_weight_.insert(std::move(nh));
    }
    weights_[i] = w;
  }

  /// Stops tracking node i, which the graph removes (or removed): it leaves its place (a WM node
  /// frees its slot), its region's list and counts (the region's record goes when it empties) and
  /// the spatial grid (filed at `x`, `y`, its graph position); a removed last loop closure is
  /// forgotten. Precondition: i is tracked. Never throws. O(|STM|) for an STM node, O(log W) for a
  /// WM node, O(1) otherwise, plus the grid cell.
  void untrack(index_type i, double x, double y) noexcept {
    Members& b = *members(region_[i]);
    switch (static_cast<Place>(place_[i])) {
      case Place::stm:
        stm_.erase(std::find(stm_.begin(), stm_.end(), i));
        --b.stm;
        break;
      case Place::wm:
        (void)erase_wm_indexes(i);
        --b.wm;
        if (const auto it = find_pending(i); it != pending_.end() && it->first == i) pending_.erase(it);
        break;
      case Place::ltm:
        --b.ltm;
        --ltm_count_;
        break;
    }
    unlink(b, i);
    if (use_grid_) grid_.erase(i, x, y);
    const RegionId r = region_[i];
    region_[i] = no_region;
    place_[i] = unknown_place;
    if (!weights_.empty()) weights_[i] = 0;
    if (last_lc_ == i) last_lc_.reset();
    drop_if_empty(r);
  }

  /// Re-files moved nodes in the spatial grid, from their old graph position to their current one
  /// (no-op without a grid, after the checks). Throws unknown_id for an untracked node,
  /// non_finite_value for a non-finite old position, invalid_argument for a node listed twice or
  /// whose old position is not where the grid filed it; std::bad_alloc. Nothing changes on throw.
  /// O(k log k) for k nodes, plus O(k · nodes per grid cell) with a grid.
  template <class P>
  void refresh_positions(std::span<const std::pair<id_type, P>> old_positions) {
    std::vector<index_type> idx;
    idx.reserve(old_positions.size());
    for (const auto& [id, old] : old_positions) {
      const index_type i = checked_index(id);
      for (int c = 0; c < 2; ++c)
        if (!std::isfinite(static_cast<double>(old[c])))
          throw non_finite_value("refresh_positions: old position of node " +
                                 std::to_string(static_cast<std::int64_t>(id)) + " is not finite");
      if (use_grid_ && !grid_.contains(i, static_cast<double>(old[0]), static_cast<double>(old[1])))
        throw invalid_argument("refresh_positions: node " + std::to_string(static_cast<std::int64_t>(id)) +
                               " is not filed at the old position given");
      idx.push_back(i);
    }
    {  // O(k log k): a sorted copy, not a search per node
      std::vector<index_type> sorted = idx;
      std::sort(sorted.begin(), sorted.end());
      const auto twice = std::adjacent_find(sorted.begin(), sorted.end());
      if (twice != sorted.end())
        throw invalid_argument("refresh_positions: node " +
                               std::to_string(static_cast<std::int64_t>(graph_->id_at(*twice))) + " listed twice");
    }
    if (!use_grid_) return;
    // File every node at its new place first (may allocate: undone on throw), then drop the old
    // entries (never throws). When both are in one cell, either occurrence may go.
    std::size_t k = 0;
    try {
      for (; k < idx.size(); ++k) {
        const auto& p = graph_->position(graph_->id_at(idx[k]));
        grid_.insert(idx[k], static_cast<double>(p[0]), static_cast<double>(p[1]));
      }
    } catch (...) {
      while (k-- > 0) {
        const auto& p = graph_->position(graph_->id_at(idx[k]));
        grid_.erase(idx[k], static_cast<double>(p[0]), static_cast<double>(p[1]));
      }
      throw;
    }
    for (std::size_t j = 0; j < idx.size(); ++j) {
      const auto& old = old_positions[j].second;
      grid_.erase(idx[j], static_cast<double>(old[0]), static_cast<double>(old[1]));
    }
  }

  void swap_state(MemoryState& o) noexcept {
    std::swap(graph_, o.graph_);
    std::swap(params_, o.params_);
    std::swap(use_grid_, o.use_grid_);
    region_.swap(o.region_);
    place_.swap(o.place_);
    lists_.swap(o.lists_);
    weights_.swap(o.weights_);
    stm_.swap(o.stm_);
    wm_.swap(o.wm_);
    wm_by_weight_.swap(o.wm_by_weight_);
    wm_by_region_.swap(o.wm_by_region_);
    std::swap(ltm_count_, o.ltm_count_);
    regions_.swap(o.regions_);
    std::swap(unplaced_, o.unplaced_);
    std::swap(last_lc_, o.last_lc_);
    std::swap(clock_, o.clock_);
    std::swap(grid_, o.grid_);
    pending_.swap(o.pending_);
  }

  // ---- pending loads (asynchronous mode): the memory's own bookkeeping ----
  using PendingLoad = std::pair<index_type, std::uint64_t>;  // (WM node, the step that retrieved it)
  [[nodiscard]] auto find_pending(index_type i) const noexcept {
    return std::lower_bound(pending_.begin(), pending_.end(), i,
                            [](const PendingLoad& e, index_type k) { return e.first < k; });
  }
  [[nodiscard]] bool pending_at(index_type i) const noexcept {
    const auto it = find_pending(i);
    return it != pending_.end() && it->first == i;
  }
  /// The pending loads that time out when the current step begins (retrieved more than
  /// load_timeout steps ago), by index.
  [[nodiscard]] std::vector<index_type> timed_out_loads() const {
    std::vector<index_type> out;
    for (const auto& [i, at] : pending_)
      if (clock_ - at > params_.load_timeout) out.push_back(i);
    return out;
  }
  /// Drops the records of the sorted nodes `gone` and of every node no longer in WM. Never throws.
  void forget_pending(std::span<const index_type> gone) noexcept {
    std::erase_if(pending_, [&](const PendingLoad& e) {
      return place_[e.first] != static_cast<std::uint8_t>(Place::wm) ||
             std::binary_search(gone.begin(), gone.end(), e.first);
    });
  }
  /// Records `fresh` (WM nodes retrieved in the current step) as pending, stamped with the current
  /// step. Never throws when pending_ has room for them (reserve first).
  void add_pending(std::span<const index_type> fresh) noexcept {
    for (index_type i : fresh) pending_.emplace_back(i, clock_);
    std::sort(pending_.begin(), pending_.end());
  }

  /// Validates a change set against the current regions (plus `extra`, a node about to be tracked
  /// with no region). Throws; changes nothing.
  void validate_changes(const RegionChanges<id_type>& ch, std::optional<index_type> extra) const {
    std::unordered_map<index_type, std::pair<RegionId, RegionId>> touched;  // node -> (original, current)
    auto current = [&](index_type i) -> RegionId {
      auto it = touched.find(i);
      if (it != touched.end()) return it->second.second;
      return (extra && *extra == i) ? no_region : region_[i];
    };
    auto index_for = [&](id_type id) -> index_type {
      if (extra && graph_->contains(id) && graph_->index_of(id) == *extra) return *extra;
      return checked_index(id);
    };
    auto set = [&](index_type i, RegionId to) {
      auto it = touched.find(i);
      if (it == touched.end())
        touched.emplace(i, std::pair{current(i), to});
      else
        it->second.second = to;
    };
    auto name = [](id_type id) { return std::to_string(static_cast<std::int64_t>(id)); };
    for (RegionId r : ch.created)
      if (r == no_region) throw invalid_argument("RegionChanges: created region is no_region");
    for (const auto& a : ch.assigned) {
      const index_type i = index_for(a.node);
      if (a.region == no_region)
        throw invalid_argument("RegionChanges: node " + name(a.node) + " assigned to no_region");
      if (current(i) != no_region)
        throw invalid_argument("RegionChanges: node " + name(a.node) + " assigned but already in region " +
                               std::to_string(current(i)));
      set(i, a.region);
    }
    for (const auto& m : ch.moved) {
      const index_type i = index_for(m.node);
      if (m.to == no_region) throw invalid_argument("RegionChanges: node " + name(m.node) + " moved to no_region");
      if (current(i) != m.from)
        throw invalid_argument("RegionChanges: node " + name(m.node) + " moved from region " + std::to_string(m.from) +
                               " but is in region " + std::to_string(current(i)));
      set(i, m.to);
    }
    for (RegionId r : ch.removed) {
      if (r == no_region) throw invalid_argument("RegionChanges: removed region is no_region");
      std::size_t n = 0;
      if (const Members* b = members(r)) n = std::size_t{b->wm} + b->ltm + b->stm;
      for (const auto& [i, oc] : touched) {
        if (oc.first == r && oc.second != r) --n;
        if (oc.first != r && oc.second == r) ++n;
      }
      if (n != 0)
        throw invalid_argument("RegionChanges: region " + std::to_string(r) + " removed but still holds " +
                               std::to_string(n) + " node(s)");
    }
  }

  const Graph* graph_;
  MemoryParams params_;
  bool use_grid_;
  // By graph index (untracked: unknown_place, no_region, nil links, weight 0).
  std::vector<RegionId> region_;
  std::vector<std::uint8_t> place_;
  Lists lists_;                             // region member lists
  std::vector<int> weights_;                // empty while every weight is 0
  std::list<index_type> stm_;               // oldest first
  std::map<index_type, std::uint64_t> wm_;  // by age: the step each node entered WM
  std::set<TransferKey> wm_by_weight_;      // RTAB-Map's transfer order
  std::uint64_t clock_ = 0;                 // steps taken
  std::set<std::pair<RegionId, index_type>> wm_by_region_;
  std::size_t ltm_count_ = 0;
  detail::RegionTable<Members> regions_;  // every region but no_region
  Members unplaced_;                      // the pseudo-region no_region
  std::optional<index_type> last_lc_;
  detail::SpatialGrid<index_type> grid_;
  std::vector<PendingLoad> pending_;  // pending loads, sorted by index (empty with synchronous loads)
};

}  // namespace memory
REGIONMEM_END_NAMESPACE
