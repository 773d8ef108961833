// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the working-memory manager (DESIGN.md §5) — STM / WM / LTM places of every node the
// host created, per-region indexes, and one step() call per new node that asks a policy what to
// retrieve from LTM and what to transfer to it.
//
// Memories. A stepped node enters the short-term memory (STM, the last `stm_size` stepped nodes,
// never loop-closure candidates); when STM overflows its oldest node enters the working memory (WM,
// the candidates, capacity N); the policy moves nodes between WM and the long-term memory (LTM,
// parked: the host keeps their data in its own database).
//
// Order of one step (what step() does, in this order):
//   1. the new node enters STM; `region_changes` are applied (created, assigned, moved, removed);
//      if STM holds more than stm_size nodes, its oldest enters WM (Decision::entered_wm);
//   2. the policy plans: every part's retrieve(), then every part's immunize(), then every part's
//      evict() (see the WMPart concept in policies.hpp);
//   3. the plan is applied: retrieved nodes LTM -> WM, transferred nodes WM -> LTM.
// The host runs its loop-closure search over candidates() BEFORE calling step() with the result
// (the highest hypothesis); nodes retrieved by step() therefore become candidates from the next
// step on, which is when RTAB-Map and the paper use them.
//
// Regions. Every node has a region id or `no_region` (nodes the clusterer/labeller has not placed
// yet). Unplaced nodes live in the pseudo-region `no_region`, which ranks with score 0 and the
// largest id: it is the least likely region of all, so region-ranked eviction takes unplaced WM
// nodes first among score-0 regions, and region-ranked retrieval never retrieves them (they have
// no score). Regions absent from the step's scores have score 0.
//
// Age. A node's age rank is its MapGraph insertion index (larger = newer). "Oldest first" means
// ascending index.
//
// Complexity (n = nodes known to the memory, W = |WM|, S = |region_scores|, d = local density):
//   place_of / region_of O(1) + the graph's id lookup; region counts O(1) average; "oldest WM/LTM
//   node of region r" O(1); iteration of a region's WM/LTM nodes oldest first O(1) per node;
//   moving a node between places or regions O(log n).
//   step(): O(S log S + plan), where the shipped parts cost O(W log W + retrieved · log n +
//   nodes within their walk depth + d); never a scan of LTM.
// Failure modes: step(), apply_region_changes(), set_weight(), import_state() throw unknown_id /
// duplicate_id / invalid_argument / non_finite_value on bad input and leave the memory unchanged
// (strong guarantee); an exception thrown by a policy part also leaves it unchanged. (If memory
// allocation fails while undoing a failed step the program terminates.)
// Thread-safety: const member functions may run concurrently; mutation needs external locking.
// The graph must outlive the memory and may grow (the host adds nodes) but never lose nodes.
#pragma once

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <iterator>
#include <list>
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
#include "regionmem/graph/map_graph.hpp"
#include "regionmem/memory/detail/spatial_grid.hpp"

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

/// Concept `MemoryGraph` (what the memory reads from the host map; MapGraph models it)
///   Associated types: id_type (a NodeIdType), index_type (unsigned integer, insertion order).
///   Valid expressions: g.size(), g.contains(id), g.index_of(id) (throws unknown_id), g.id_at(i),
///     g.position(id) (a Position), g.walk_neighborhood(start, depth, LinkMask, visit(id, depth)).
///   Invariant: index_of is dense (0 .. size-1) and never changes for a node (the age rank).
///   Complexity: index_of O(1) average, id_at / position O(1).
template <class G>
concept MemoryGraph = requires(const G& g, typename G::id_type id, typename G::index_type i) {
  typename G::id_type;
  typename G::index_type;
  requires NodeIdType<typename G::id_type>;
  requires std::unsigned_integral<typename G::index_type>;
  { g.size() } -> std::convertible_to<std::size_t>;
  { g.contains(id) } -> std::convertible_to<bool>;
  { g.index_of(id) } -> std::convertible_to<typename G::index_type>;
  { g.id_at(i) } -> std::convertible_to<typename G::id_type>;
  requires Position<std::remove_cvref_t<decltype(g.position(id))>>;
};
static_assert(MemoryGraph<MapGraph<PoseNode2d>> && MemoryGraph<MapGraph<PointNode<Eigen::Vector3f, int>>>);

template <MemoryGraph Graph>
class MemoryState;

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

  /// Plans to bring an LTM node into WM. Returns false if it is already planned. Throws
  /// invalid_argument when the node is not in LTM, unknown_id when the memory does not know it.
  bool retrieve(id_type id) {
    const index_type i = m_->checked_index(id);
    if (m_->place_at(i) != Place::ltm)
      throw invalid_argument("Plan::retrieve: node " + std::to_string(static_cast<std::int64_t>(id)) + " is in " +
                             std::string(to_string(m_->place_at(i))) + ", not in LTM");
    if (has(i, retrieved_bit)) return false;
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

  [[nodiscard]] bool is_retrieved(id_type id) const { return has(m_->checked_index(id), retrieved_bit); }
  [[nodiscard]] bool is_immune(id_type id) const { return has(m_->checked_index(id), immune_bit); }
  [[nodiscard]] bool is_transferred(id_type id) const { return has(m_->checked_index(id), transferred_bit); }
  [[nodiscard]] std::size_t retrieved_count() const noexcept { return retrieved_.size(); }
  [[nodiscard]] std::size_t immune_count() const noexcept { return immune_.size(); }
  [[nodiscard]] std::size_t transferred_count() const noexcept { return transferred_.size(); }

  // Index-level variants for parts that iterate the memory's indexes (no id lookup).
  [[nodiscard]] bool is_retrieved_at(index_type i) const noexcept { return has(i, retrieved_bit); }
  [[nodiscard]] bool is_immune_at(index_type i) const noexcept { return has(i, immune_bit); }

 private:
  template <MemoryGraph>
  friend class MemoryState;
  template <MemoryGraph, class>
  friend class WorkingMemory;

  static constexpr std::uint8_t retrieved_bit = 1, immune_bit = 2, transferred_bit = 4;
  [[nodiscard]] bool has(index_type i, std::uint8_t bit) const noexcept {
    return i < marks_.size() && (marks_[i] & bit) != 0;
  }
  // Lists i, then sets its bit: if the list cannot grow, no bit is left set that clear() would
  // not reset (a stale mark would change the next step's plan).
  void mark(index_type i, std::uint8_t bit, std::vector<index_type>& list) {
    if (i >= marks_.size()) marks_.resize(m_->graph().size(), 0);
    list.push_back(i);
    marks_[i] = static_cast<std::uint8_t>(marks_[i] | bit);
  }
  void clear() noexcept {
    for (index_type i : retrieved_) marks_[i] = 0;
    for (index_type i : immune_) marks_[i] = 0;
    for (index_type i : transferred_) marks_[i] = 0;
    retrieved_.clear();
    immune_.clear();
    transferred_.clear();
    reserved_ = 0;
  }

  const MemoryState<Graph>* m_;
  std::vector<std::uint8_t> marks_;  // by graph index
  std::vector<index_type> retrieved_, immune_, transferred_;
  std::size_t reserved_ = 0;
};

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
      if (mid != v_.end()) std::nth_element(first, mid, v_.end(), cmp);
      std::sort(first, mid, cmp);
      sorted_ = m;
    }
    return {v_.data(), m};
  }
  [[nodiscard]] std::span<const ScoredRegion> all() const noexcept { return top(v_.size()); }
  [[nodiscard]] std::size_t size() const noexcept { return v_.size(); }
  [[nodiscard]] std::size_t capacity_bytes() const noexcept { return v_.capacity() * sizeof(ScoredRegion); }

 private:
  static bool cmp(const ScoredRegion& a, const ScoredRegion& b) noexcept { return more_likely(a, b); }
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

  const MemoryState<Graph>& memory;  ///< the memory as it stands before the plan is applied
  const StepInput<id_type>& input;   ///< this step's input
  std::optional<id_type> entered_wm; ///< the node pushed STM -> WM this step, if any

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

/// Saved memory state (what io/memory_json.hpp writes): one entry per known node, the STM order
/// and the last loop closure. Nodes are listed oldest first.
template <class Id>
struct MemorySnapshot {
  struct Node {
    Id id;
    Place place;
    RegionId region = no_region;
    int weight = 0;
    friend bool operator==(const Node&, const Node&) = default;
  };
  MemoryParams params;
  std::vector<Node> nodes;
  std::vector<Id> stm;                   ///< STM order, oldest first (exactly the nodes with place stm)
  std::optional<Id> last_loop_closure;   ///< node of the step that last accepted a loop closure
  friend bool operator==(const MemorySnapshot&, const MemorySnapshot&) = default;
};

/// Policy-independent state and queries of a working memory. WorkingMemory derives from it; policy
/// parts see it as `ctx.memory`.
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
    return i < recs_.size() && recs_[i].place != unknown_place;
  }
  /// Place of a node; throws unknown_id ("memory node") for a node the memory does not track.
  [[nodiscard]] Place place_of(id_type id) const { return place_at(checked_index(id)); }
  /// Region of a node (no_region if unplaced); throws unknown_id.
  [[nodiscard]] RegionId region_of(id_type id) const { return recs_[checked_index(id)].region; }
  /// Rehearsal weight of a node; throws unknown_id.
  [[nodiscard]] int weight_of(id_type id) const { return recs_[checked_index(id)].weight; }

  /// Calls f(id) for every WM node (the loop-closure candidates), oldest first.
  template <class F>
  void for_each_candidate(F&& f) const {
    for (index_type i : wm_) f(graph_->id_at(i));
  }
  [[nodiscard]] std::vector<id_type> candidates() const {
    std::vector<id_type> out;
    out.reserve(wm_.size());
    for_each_candidate([&](id_type id) { out.push_back(id); });
    return out;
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
    auto it = buckets_.find(r);
    if (it == buckets_.end()) return 0;
    switch (p) {
      case Place::stm: return it->second.stm;
      case Place::wm: return it->second.wm.size();
      case Place::ltm: return it->second.ltm.size();
    }
    return 0;
  }
  /// Calls f(id) for the WM or LTM nodes of region r, oldest first, while f returns true (a void f
  /// visits all). O(1) per visited node. p must be wm or ltm (stm visits nothing).
  template <class F>
  void for_each_in_region(RegionId r, Place p, F&& f) const {
    auto it = buckets_.find(r);
    if (it == buckets_.end() || p == Place::stm) return;
    const auto& s = p == Place::wm ? it->second.wm : it->second.ltm;
    for (index_type i : s)
      if (!call_continue(f, graph_->id_at(i))) return;
  }
  /// Oldest WM/LTM node of region r. O(1).
  [[nodiscard]] std::optional<id_type> oldest_in_region(RegionId r, Place p) const {
    std::optional<id_type> out;
    for_each_in_region(r, p, [&](id_type id) {
      out = id;
      return false;
    });
    return out;
  }
  /// Calls f(region) for every region (no_region included) with at least one WM node, in no
  /// particular but deterministic order. O(regions with WM nodes) <= O(|WM|).
  template <class F>
  void for_each_wm_region(F&& f) const {
    for (RegionId r : wm_regions_) f(r);
  }
  /// Calls f(id) for WM nodes by ascending (weight, age) — RTAB-Map's transfer order — while f
  /// returns true.
  template <class F>
  void for_each_wm_by_weight(F&& f) const {
    for (const auto& [w, i] : wm_by_weight_)
      if (!call_continue(f, graph_->id_at(i))) return;
  }
  /// Calls f(id) for WM nodes not older than `id_from` (age >= its age), oldest first, while f
  /// returns true.
  template <class F>
  void for_each_wm_since(id_type id_from, F&& f) const {
    for (auto it = wm_.lower_bound(graph_->index_of(id_from)); it != wm_.end(); ++it)
      if (!call_continue(f, graph_->id_at(*it))) return;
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

  /// Index-level access for parts (no id lookup): place of a tracked node by graph index.
  [[nodiscard]] Place place_at(index_type i) const noexcept {
    REGIONMEM_ASSERT(i < recs_.size() && recs_[i].place != unknown_place, "place_at on an untracked node");
    return static_cast<Place>(recs_[i].place);
  }
  /// Graph index of a tracked node; throws unknown_id otherwise.
  [[nodiscard]] index_type checked_index(id_type id) const {
    if (graph_->contains(id)) {
      const index_type i = graph_->index_of(id);
      if (static_cast<std::size_t>(i) < recs_.size() && recs_[i].place != unknown_place) return i;
    }
    throw unknown_id("memory node", static_cast<std::int64_t>(id));
  }

  /// The whole state, for saving (io/memory_json.hpp). O(n).
  [[nodiscard]] MemorySnapshot<id_type> snapshot() const {
    MemorySnapshot<id_type> s;
    s.params = params_;
    s.nodes.reserve(size());
    for (std::size_t i = 0; i < recs_.size(); ++i) {
      const Rec& r = recs_[i];
      if (r.place == unknown_place) continue;
      s.nodes.push_back({graph_->id_at(static_cast<index_type>(i)), static_cast<Place>(r.place), r.region, r.weight});
    }
    s.stm = stm_nodes();
    s.last_loop_closure = last_loop_closure();
    return s;
  }

  /// Bytes held by the memory's own containers (estimate: std::set / unordered_map nodes counted
  /// as payload + 3 or 2 pointers).
  [[nodiscard]] std::size_t memory_bytes() const noexcept {
    constexpr std::size_t set_node = 3 * sizeof(void*) + sizeof(int) + sizeof(index_type) + sizeof(int);
    std::size_t b = sizeof(*this) + recs_.capacity() * sizeof(Rec);
    b += (wm_.size() + wm_by_weight_.size()) * (set_node + sizeof(index_type));
    b += stm_.size() * (2 * sizeof(void*) + sizeof(index_type));
    b += buckets_.bucket_count() * sizeof(void*) + buckets_.size() * (sizeof(Bucket) + 2 * sizeof(void*));
    for (const auto& [r, bk] : buckets_) b += (bk.wm.size() + bk.ltm.size()) * set_node;
    b += wm_regions_.size() * set_node;
    if (use_grid_) b += grid_.memory_bytes();
    return b;
  }

 protected:
  static constexpr std::uint8_t unknown_place = 0xff;
  struct Rec {
    RegionId region = no_region;
    int weight = 0;
    std::uint8_t place = unknown_place;
  };
  struct Bucket {
    std::set<index_type> wm, ltm;
    std::size_t stm = 0;
    [[nodiscard]] bool empty() const noexcept { return wm.empty() && ltm.empty() && stm == 0; }
  };

  template <class F, class A>
  static bool call_continue(F& f, A&& a) {
    if constexpr (std::is_void_v<std::invoke_result_t<F&, A>>) {
      f(std::forward<A>(a));
      return true;
    } else {
      return static_cast<bool>(f(std::forward<A>(a)));
    }
  }

  // ---- primitive mutations (used by WorkingMemory) ----

  /// Starts tracking node i in STM (pushed at the back), region r. Allocates; on throw nothing
  /// changed.
  void track_stm(index_type i, RegionId r) {
    if (recs_.size() <= i) recs_.resize(std::max<std::size_t>(graph_->size(), static_cast<std::size_t>(i) + 1));
    Bucket& b = buckets_[r];  // may allocate
    std::list<index_type> tmp{i};  // may allocate
    if (use_grid_) {
      const auto& p = graph_->position(graph_->id_at(i));
      grid_.insert(i, static_cast<double>(p[0]), static_cast<double>(p[1]));
    }
    stm_.splice(stm_.end(), tmp);
    ++b.stm;
    recs_[i] = Rec{r, 0, static_cast<std::uint8_t>(Place::stm)};
  }
  /// Undoes track_stm of the newest STM node. Never throws.
  void untrack_newest_stm() noexcept {
    const index_type i = stm_.back();
    stm_.pop_back();
    Bucket& b = buckets_.find(recs_[i].region)->second;
    --b.stm;
    if (use_grid_) {
      const auto& p = graph_->position(graph_->id_at(i));
      grid_.erase(i, static_cast<double>(p[0]), static_cast<double>(p[1]));
    }
    recs_[i] = Rec{};
  }

  /// Adds node i directly in WM or LTM (import). Allocates.
  void track_placed(index_type i, RegionId r, int weight, Place p) {
    if (recs_.size() <= i) recs_.resize(std::max<std::size_t>(graph_->size(), static_cast<std::size_t>(i) + 1));
    Bucket& b = buckets_[r];
    recs_[i] = Rec{r, weight, static_cast<std::uint8_t>(p)};
    if (use_grid_) {
      const auto& pos = graph_->position(graph_->id_at(i));
      grid_.insert(i, static_cast<double>(pos[0]), static_cast<double>(pos[1]));
    }
    if (p == Place::wm) {
      b.wm.insert(i);
      wm_.insert(i);
      wm_by_weight_.insert({weight, i});
      wm_regions_.insert(r);
    } else {
      b.ltm.insert(i);
      ++ltm_count_;
    }
  }

  /// Makes sure a bucket exists for region r (may allocate). Returns true when it was created.
  bool ensure_bucket(RegionId r) { return buckets_.try_emplace(r).second; }
  /// Erases r's bucket if it is empty. Never throws.
  void drop_if_empty(RegionId r) noexcept {
    auto it = buckets_.find(r);
    if (it != buckets_.end() && it->second.empty()) buckets_.erase(it);
  }

  /// Moves node i from its region to region `to` (whose bucket must exist). Never allocates except
  /// for wm_regions_ when a region gains its first WM node (hence not noexcept).
  void set_region(index_type i, RegionId to) {
    Rec& rec = recs_[i];
    const RegionId from = rec.region;
    if (from == to) return;
    Bucket& bf = buckets_.find(from)->second;
    Bucket& bt = buckets_.find(to)->second;
    switch (static_cast<Place>(rec.place)) {
      case Place::stm:
        --bf.stm;
        ++bt.stm;
        break;
      case Place::wm: {
        if (bt.wm.empty()) wm_regions_.insert(to);  // may allocate: before any change
        bt.wm.insert(bf.wm.extract(i));
        if (bf.wm.empty()) wm_regions_.erase(from);
        break;
      }
      case Place::ltm: bt.ltm.insert(bf.ltm.extract(i)); break;
    }
    rec.region = to;
  }

  /// Pops the oldest STM node into WM. Allocates (sets); on throw nothing changed.
  index_type stm_to_wm() {
    const index_type i = stm_.front();
    Rec& rec = recs_[i];
    Bucket& b = buckets_.find(rec.region)->second;
    auto a = wm_.insert(i).first;  // may throw: nothing changed yet
    try {
      auto c = wm_by_weight_.insert({rec.weight, i}).first;
      try {
        b.wm.insert(i);
        try {
          wm_regions_.insert(rec.region);
        } catch (...) {
          b.wm.erase(i);
          throw;
        }
      } catch (...) {
        wm_by_weight_.erase(c);
        throw;
      }
    } catch (...) {
      wm_.erase(a);
      throw;
    }
    --b.stm;
    stm_.pop_front();
    rec.place = static_cast<std::uint8_t>(Place::wm);
    return i;
  }
  /// Undoes stm_to_wm() of node i. Allocates one list node.
  void wm_to_stm_front(index_type i) {
    Rec& rec = recs_[i];
    Bucket& b = buckets_.find(rec.region)->second;
    stm_.push_front(i);
    b.wm.erase(i);
    if (b.wm.empty()) wm_regions_.erase(rec.region);
    wm_by_weight_.erase({rec.weight, i});
    wm_.erase(i);
    ++b.stm;
    rec.place = static_cast<std::uint8_t>(Place::stm);
  }

  /// Moves a WM node to LTM or back. WM -> LTM never allocates; LTM -> WM allocates.
  void wm_to_ltm(index_type i) noexcept {
    Rec& rec = recs_[i];
    Bucket& b = buckets_.find(rec.region)->second;
    b.ltm.insert(b.wm.extract(i));
    if (b.wm.empty()) wm_regions_.erase(rec.region);
    wm_by_weight_.erase({rec.weight, i});
    wm_.erase(i);
    ++ltm_count_;
    rec.place = static_cast<std::uint8_t>(Place::ltm);
  }
  void ltm_to_wm(index_type i) {
    Rec& rec = recs_[i];
    Bucket& b = buckets_.find(rec.region)->second;
    auto a = wm_.insert(i).first;
    try {
      auto c = wm_by_weight_.insert({rec.weight, i}).first;
      try {
        wm_regions_.insert(rec.region);
      } catch (...) {
        wm_by_weight_.erase(c);
        throw;
      }
    } catch (...) {
      wm_.erase(a);
      throw;
    }
    b.wm.insert(b.ltm.extract(i));
    --ltm_count_;
    rec.place = static_cast<std::uint8_t>(Place::wm);
  }

  void set_weight_at(index_type i, int w) noexcept {
    Rec& rec = recs_[i];
    if (rec.place == static_cast<std::uint8_t>(Place::wm)) {
      auto nh = wm_by_weight_.extract({rec.weight, i});
      nh.value().first = w;
      wm_by_weight_.insert(std::move(nh));
    }
    rec.weight = w;
  }

  void swap_state(MemoryState& o) noexcept {
    std::swap(graph_, o.graph_);
    std::swap(params_, o.params_);
    std::swap(use_grid_, o.use_grid_);
    recs_.swap(o.recs_);
    stm_.swap(o.stm_);
    wm_.swap(o.wm_);
    wm_by_weight_.swap(o.wm_by_weight_);
    std::swap(ltm_count_, o.ltm_count_);
    buckets_.swap(o.buckets_);
    wm_regions_.swap(o.wm_regions_);
    std::swap(last_lc_, o.last_lc_);
    std::swap(grid_, o.grid_);
  }

  /// Validates a change set against the current regions (plus `extra`, a node about to be tracked
  /// with no region). Throws; changes nothing.
  void validate_changes(const RegionChanges<id_type>& ch, std::optional<index_type> extra) const {
    std::unordered_map<index_type, std::pair<RegionId, RegionId>> touched;  // node -> (original, current)
    auto current = [&](index_type i) -> RegionId {
      auto it = touched.find(i);
      if (it != touched.end()) return it->second.second;
      return (extra && *extra == i) ? no_region : recs_[i].region;
    };
    auto index_for = [&](id_type id) -> index_type {
      if (extra && graph_->contains(id) && graph_->index_of(id) == *extra) return *extra;
      return checked_index(id);
    };
    auto set = [&](index_type i, RegionId to) {
      auto it = touched.find(i);
      if (it == touched.end()) touched.emplace(i, std::pair{current(i), to});
      else it->second.second = to;
    };
    auto name = [](id_type id) { return std::to_string(static_cast<std::int64_t>(id)); };
    for (RegionId r : ch.created)
      if (r == no_region) throw invalid_argument("RegionChanges: created region is no_region");
    for (const auto& a : ch.assigned) {
      const index_type i = index_for(a.node);
      if (a.region == no_region) throw invalid_argument("RegionChanges: node " + name(a.node) + " assigned to no_region");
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
      if (auto it = buckets_.find(r); it != buckets_.end()) n = it->second.wm.size() + it->second.ltm.size() + it->second.stm;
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
  std::vector<Rec> recs_;                       // by graph index
  std::list<index_type> stm_;                   // oldest first
  std::set<index_type> wm_;                     // by age
  std::set<std::pair<int, index_type>> wm_by_weight_;
  std::size_t ltm_count_ = 0;
  std::unordered_map<RegionId, Bucket> buckets_;
  std::set<RegionId> wm_regions_;               // regions with >= 1 WM node
  std::optional<index_type> last_lc_;
  detail::SpatialGrid<index_type> grid_;
};

/// Concept `MemoryPolicy` (what WorkingMemory needs from its Policy; WMPolicy<Parts...> models it)
///   Valid expressions: `p.plan(ctx, plan)` (const) fills a Plan for a StepContext;
///   `P::needs_spatial_index` (constexpr bool): the memory keeps a spatial index of its nodes.
template <class P, class Graph>
concept MemoryPolicy = std::copy_constructible<P> && requires(const P& p, const StepContext<Graph>& ctx, Plan<Graph>& plan) {
  p.plan(ctx, plan);
  { P::needs_spatial_index } -> std::convertible_to<bool>;
};

/// The working-memory manager. See the file comment for the step order, regions and guarantees.
template <MemoryGraph Graph, class Policy>
class WorkingMemory : public MemoryState<Graph> {
  static_assert(MemoryPolicy<Policy, Graph>,
                "WorkingMemory<Graph, Policy>: Policy must model MemoryPolicy (use memory::WMPolicy<Parts...>)");
  using Base = MemoryState<Graph>;
  using typename Base::Rec;

 public:
  using id_type = typename Graph::id_type;
  using index_type = typename Graph::index_type;
  using policy_type = Policy;
  using decision_type = Decision<id_type>;

  /// Throws invalid_argument when params are invalid.
  explicit WorkingMemory(const Graph& graph, MemoryParams params = {}, Policy p = {})
      : Base(graph, params, Policy::needs_spatial_index), policy(std::move(p)), plan_(*this) {}

  WorkingMemory(const WorkingMemory& o) : Base(o), policy(o.policy), plan_(*this) {}
  WorkingMemory& operator=(const WorkingMemory& o) {
    if (this != &o) {
      WorkingMemory t(o);
      this->swap_state(t);
      policy = t.policy;
    }
    return *this;
  }

  Policy policy;  ///< public, tunable parts (memory.policy.template part<RecentImmunity>().ratio = ...)

  /// One step for a new node: STM push, region changes, plan, apply. Returns what moved; the host
  /// applies the same moves. Throws (memory unchanged):
  ///   unknown_id when in.node is not in the graph, the hypothesis or a changed node is unknown;
  ///   duplicate_id when in.node is already tracked; invalid_argument when the hypothesis is not in
  ///   WM, a change set is inconsistent, or scores repeat a region; non_finite_value for a NaN /
  ///   infinite score; anything a policy part throws.
  decision_type step(const StepInput<id_type>& in) {
    const Graph& g = this->graph();
    if (!g.contains(in.node)) throw unknown_id("graph node", static_cast<std::int64_t>(in.node));
    const index_type v = g.index_of(in.node);
    if (this->knows(in.node)) throw duplicate_id("memory node", static_cast<std::int64_t>(in.node));
    if (in.highest_hypothesis) {
      const index_type h = this->checked_index(*in.highest_hypothesis);
      if (this->place_at(h) != Place::wm)
        throw invalid_argument("step: highest hypothesis " + std::to_string(static_cast<std::int64_t>(*in.highest_hypothesis)) +
                               " is in " + std::string(to_string(this->place_at(h))) + ", not in WM");
    }
    prepare_scores(in.region_scores);
    if (in.region_changes) this->validate_changes(*in.region_changes, v);

    // Forward phase with an undo log.
    bool tracked = false;
    std::vector<RegionId> new_buckets;
    std::vector<std::pair<index_type, RegionId>> region_undo;  // (node, previous region)
    std::optional<index_type> entered;
    std::size_t applied_retrieved = 0;
    std::size_t applied_transferred = 0;
    plan_.clear();
    try {
      if (this->ensure_bucket(no_region)) new_buckets.push_back(no_region);
      this->track_stm(v, no_region);
      tracked = true;
      if (in.region_changes) apply_changes_logged(*in.region_changes, new_buckets, region_undo);
      if (this->stm_.size() > this->params().stm_size) entered = this->stm_to_wm();

      std::optional<id_type> entered_id;
      if (entered) entered_id = g.id_at(*entered);
      const StepContext<Graph> ctx(*this, in, entered_id, ranked_, by_id_);
      policy.plan(ctx, plan_);

      decision_type d;
      d.entered_wm = entered_id;
      d.retrieved.reserve(plan_.retrieved_.size());
      d.transferred.reserve(plan_.transferred_.size());
      d.immune.reserve(plan_.immune_.size());
      for (index_type i : plan_.retrieved_) d.retrieved.push_back(g.id_at(i));
      for (index_type i : plan_.transferred_) d.transferred.push_back(g.id_at(i));
      for (index_type i : plan_.immune_) d.immune.push_back(g.id_at(i));

      for (index_type i : plan_.retrieved_) {
        this->ltm_to_wm(i);
        ++applied_retrieved;
      }
      for (index_type i : plan_.transferred_) {
        this->wm_to_ltm(i);
        ++applied_transferred;
      }
      if (in.loop_closure_accepted) this->last_lc_ = v;
      // Commit: drop buckets emptied by the changes.
      if (in.region_changes)
        for (RegionId r : in.region_changes->removed) this->drop_if_empty(r);
      for (const auto& [i, from] : region_undo) this->drop_if_empty(from);
      plan_.clear();
      return d;
    } catch (...) {
      rollback(tracked, entered, new_buckets, region_undo, applied_retrieved, applied_transferred);
      plan_.clear();
      throw;
    }
  }

  /// Applies a change set outside a step (e.g. after a clusterer add_link). Throws unknown_id /
  /// invalid_argument (memory unchanged) when it names untracked nodes or does not match the
  /// current regions.
  void apply_region_changes(const RegionChanges<id_type>& ch) {
    this->validate_changes(ch, std::nullopt);
    std::vector<RegionId> new_buckets;
    std::vector<std::pair<index_type, RegionId>> undo;
    try {
      apply_changes_logged(ch, new_buckets, undo);
    } catch (...) {
      undo_regions(undo);
      for (RegionId r : new_buckets) this->drop_if_empty(r);
      throw;
    }
    for (RegionId r : ch.removed) this->drop_if_empty(r);
    for (const auto& [i, from] : undo) this->drop_if_empty(from);
  }

  /// Sets a node's rehearsal weight (RTAB-Map). Throws unknown_id, invalid_argument for w < 0.
  void set_weight(id_type id, int w) {
    const index_type i = this->checked_index(id);
    if (w < 0) throw invalid_argument("set_weight: weight of node " + std::to_string(static_cast<std::int64_t>(id)) +
                                      " must be >= 0, got " + std::to_string(w));
    this->set_weight_at(i, w);
  }

  /// Moves every STM node into WM (oldest first), e.g. at the end of a session, as RTAB-Map does
  /// when it closes its database. Returns them. O(n) (works on a copy: strong guarantee).
  std::vector<id_type> flush_stm() {
    std::vector<id_type> out = this->stm_nodes();
    WorkingMemory t(*this);
    while (!t.stm_.empty()) (void)t.stm_to_wm();
    this->swap_state(t);
    return out;
  }

  /// Makes WM exactly `wm` (every other WM node goes to LTM; listed LTM nodes come to WM), for a
  /// session that starts with a chosen set. STM is left as it is. Throws unknown_id, or
  /// invalid_argument for an STM node in the list. Strong guarantee; O(n) (works on a copy).
  void set_working_memory(std::span<const id_type> wm) {
    std::vector<index_type> want;
    want.reserve(wm.size());
    for (id_type id : wm) {
      const index_type i = this->checked_index(id);
      if (this->place_at(i) == Place::stm)
        throw invalid_argument("set_working_memory: node " + std::to_string(static_cast<std::int64_t>(id)) + " is in STM");
      want.push_back(i);
    }
    std::sort(want.begin(), want.end());
    want.erase(std::unique(want.begin(), want.end()), want.end());
    WorkingMemory t(*this);
    std::vector<index_type> out;
    std::set_difference(t.wm_.begin(), t.wm_.end(), want.begin(), want.end(), std::back_inserter(out));
    for (index_type i : out) t.wm_to_ltm(i);
    for (index_type i : want)
      if (t.place_at(i) == Place::ltm) t.ltm_to_wm(i);
    this->swap_state(t);
  }

  /// Replaces the whole state by a snapshot, cross-checked against the graph: every node must be
  /// in the graph (unknown_id), listed once (duplicate_id), `stm` must list exactly the STM nodes
  /// and at most params.stm_size of them, weights >= 0 (format_error otherwise). The snapshot's
  /// params replace the memory's. Strong guarantee.
  void import_state(const MemorySnapshot<id_type>& s) {
    s.params.validate();
    const Graph& g = this->graph();
    WorkingMemory t(g, s.params, policy);
    std::size_t n_stm = 0;
    for (const auto& n : s.nodes) {
      if (!g.contains(n.id)) throw unknown_id("graph node", static_cast<std::int64_t>(n.id));
      if (t.knows(n.id)) throw duplicate_id("memory node", static_cast<std::int64_t>(n.id));
      if (n.weight < 0)
        throw format_error("memory state: node " + std::to_string(static_cast<std::int64_t>(n.id)) + " has weight " +
                           std::to_string(n.weight));
      const index_type i = g.index_of(n.id);
      if (n.place == Place::stm) {
        t.track_stm(i, n.region);  // STM order fixed below
        ++n_stm;
      } else {
        t.track_placed(i, n.region, n.weight, n.place);
      }
      t.recs_[i].weight = n.weight;
    }
    if (n_stm != s.stm.size())
      throw format_error("memory state: " + std::to_string(n_stm) + " STM node(s) but an STM list of " +
                         std::to_string(s.stm.size()));
    if (n_stm > s.params.stm_size)
      throw format_error("memory state: " + std::to_string(n_stm) + " STM nodes exceed stm_size " +
                         std::to_string(s.params.stm_size));
    std::list<index_type> order;
    for (id_type id : s.stm) {
      if (!t.knows(id) || t.place_of(id) != Place::stm)
        throw format_error("memory state: STM list names node " + std::to_string(static_cast<std::int64_t>(id)) +
                           " which is not an STM node");
      order.push_back(g.index_of(id));
    }
    {
      std::vector<index_type> a(order.begin(), order.end());
      std::sort(a.begin(), a.end());
      if (std::adjacent_find(a.begin(), a.end()) != a.end()) throw format_error("memory state: STM list repeats a node");
    }
    t.stm_.swap(order);
    if (s.last_loop_closure) t.last_lc_ = t.checked_index(*s.last_loop_closure);
    this->swap_state(t);
  }

 private:
  void prepare_scores(std::span<const ScoredRegion> scores) {
    by_id_.assign(scores.begin(), scores.end());
    for (const ScoredRegion& s : by_id_) {
      if (!std::isfinite(s.score))
        throw non_finite_value("step: score of region " + std::to_string(s.region) + " is not finite");
      if (s.region == no_region) throw invalid_argument("step: a score names no_region");
    }
    const auto by_region = [](const ScoredRegion& a, const ScoredRegion& b) { return a.region < b.region; };
    if (!std::is_sorted(by_id_.begin(), by_id_.end(), by_region))  // EmaFilter's output already is
      std::sort(by_id_.begin(), by_id_.end(), by_region);
    auto dup = std::adjacent_find(by_id_.begin(), by_id_.end(),
                                  [](const ScoredRegion& a, const ScoredRegion& b) { return a.region == b.region; });
    if (dup != by_id_.end()) throw invalid_argument("step: region " + std::to_string(dup->region) + " scored twice");
    ranked_.reset(by_id_);
  }

  void apply_changes_logged(const RegionChanges<id_type>& ch, std::vector<RegionId>& new_buckets,
                            std::vector<std::pair<index_type, RegionId>>& undo) {
    const Graph& g = this->graph();
    undo.reserve(ch.assigned.size() + ch.moved.size());
    auto target = [&](RegionId r) {
      if (this->ensure_bucket(r)) new_buckets.push_back(r);
    };
    for (const auto& a : ch.assigned) {
      const index_type i = g.index_of(a.node);
      target(a.region);
      const RegionId from = this->recs_[i].region;
      this->set_region(i, a.region);
      undo.emplace_back(i, from);
    }
    for (const auto& m : ch.moved) {
      const index_type i = g.index_of(m.node);
      target(m.to);
      const RegionId from = this->recs_[i].region;
      this->set_region(i, m.to);
      undo.emplace_back(i, from);
    }
  }

  void undo_regions(std::vector<std::pair<index_type, RegionId>>& undo) noexcept {
    for (auto it = undo.rbegin(); it != undo.rend(); ++it) this->set_region(it->first, it->second);
    undo.clear();
  }

  void rollback(bool tracked, std::optional<index_type> entered, std::vector<RegionId>& new_buckets,
                std::vector<std::pair<index_type, RegionId>>& region_undo, std::size_t applied_retrieved,
                std::size_t applied_transferred) noexcept {
    for (std::size_t k = applied_transferred; k-- > 0;) this->ltm_to_wm(plan_.transferred_[k]);
    for (std::size_t k = applied_retrieved; k-- > 0;) this->wm_to_ltm(plan_.retrieved_[k]);
    if (entered) this->wm_to_stm_front(*entered);
    undo_regions(region_undo);
    if (tracked) this->untrack_newest_stm();
    for (RegionId r : new_buckets) this->drop_if_empty(r);
  }

  Plan<Graph> plan_;
  std::vector<ScoredRegion> by_id_;
  RankedScores ranked_;
};

}  // namespace memory
REGIONMEM_END_NAMESPACE
