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
// Complexity (n = nodes known to the memory, W = |WM|, S = |region_scores|, d = local density,
// |r| = nodes of region r, any place): no call costs more than O(W), O(|r|) or the walks below;
// none depends on n except import / snapshot / flush_stm / set_working_memory (O(n)).
//   place_of / region_of O(1) + the graph's id lookup; region counts O(1) average; a region's WM
//   nodes oldest first: O(log W) + O(1) per node; its LTM nodes oldest first: O(1) per node plus
//   its WM and STM nodes skipped on the way (<= W + stm_size); moving a node between STM, WM and
//   LTM O(log W); moving a node to region r: O(1) + O(nodes of r newer than it) <= O(|r|) (a
//   new node, the newest, O(1)).
//   step(): O(S log S + plan + region changes), where the shipped parts cost O(W log W + retrieved
//   · log W + nodes within their walk depth + d); never a scan of LTM.
// Memory (MapGraph, 32-bit indexes): 13 bytes per tracked node (region, place, list links; 4 more
// once a weight is non-zero; 1 more for the plan's marks), 20 bytes per region slot (table load
// 7/16 .. 7/8), and O(W + stm_size) tree / list nodes; per-node arrays grow by 1/4.
// Failure modes: step(), apply_region_changes(), set_weight(), import_state() throw unknown_id /
// duplicate_id / invalid_argument / non_finite_value on bad input and leave the memory unchanged
// (strong guarantee); an exception thrown by a policy part also leaves it unchanged. (If memory
// allocation fails while undoing a failed step the program terminates.)
// Thread-safety: const member functions may run concurrently; mutation needs external locking.
// The graph must outlive the memory and may grow (the host adds nodes) but never lose nodes.
#pragma once

#include <algorithm>
#include <bit>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <iterator>
#include <limits>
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
  friend bool operator==(const Decision&, const Decision&) = default;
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

namespace detail {

/// Reserves room for n elements in a vector that holds one entry per map node, growing its
/// capacity by at least a quarter (amortised O(1) per element, as doubling is, but at most 25 %
/// of the capacity unused after a growth instead of 50 %). On throw v is unchanged.
template <class T>
void reserve_per_node(std::vector<T>& v, std::size_t n) {
  if (n > v.capacity()) v.reserve(std::max(n, v.capacity() + v.capacity() / 4 + 16));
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

/// RegionId -> V in one array: open addressing with linear probing, a power-of-two capacity, load
/// at most 7/8, Fibonacci hashing (no per-process seed: deterministic) and backward-shift erase.
/// No heap node per region (a std::unordered_map pays a node and a bucket pointer per entry). The
/// key no_region cannot be stored (it marks free slots). Complexity O(1) expected per call.
/// try_emplace may allocate: a rehash fills a new array before it replaces the old one, so on
/// throw nothing changed; it invalidates pointers into the table, as erase does. find and erase
/// never allocate or throw.
template <class V>
class RegionTable {
 public:
  [[nodiscard]] std::size_t size() const noexcept { return size_; }
  [[nodiscard]] V* find(RegionId r) noexcept { return const_cast<V*>(std::as_const(*this).find(r)); }
  [[nodiscard]] const V* find(RegionId r) const noexcept {
    if (slots_.empty() || r == no_region) return nullptr;
    for (std::size_t i = home(r, shift_);; i = (i + 1) & mask()) {
      if (slots_[i].key == r) return &slots_[i].value;
      if (slots_[i].key == no_region) return nullptr;
    }
  }
  /// The entry of r, value-initialised when absent (second: it was created).
  std::pair<V*, bool> try_emplace(RegionId r) {
    REGIONMEM_ASSERT(r != no_region, "RegionTable: no_region is not a key");
    if (V* v = find(r)) return {v, false};
    if ((size_ + 1) * 8 > slots_.size() * 7) rehash(slots_.empty() ? 16 : 2 * slots_.size());
    std::size_t i = home(r, shift_);
    while (slots_[i].key != no_region) i = (i + 1) & mask();
    slots_[i].key = r;
    slots_[i].value = V{};
    ++size_;
    return {&slots_[i].value, true};
  }
  /// Removes r (no-op when absent).
  void erase(RegionId r) noexcept {
    if (slots_.empty() || r == no_region) return;
    std::size_t i = home(r, shift_);
    while (slots_[i].key != r) {
      if (slots_[i].key == no_region) return;
      i = (i + 1) & mask();
    }
    // Backward shift: pull later entries of the probe run into the hole unless their home lies
    // cyclically in (hole, position].
    for (std::size_t j = (i + 1) & mask(); slots_[j].key != no_region; j = (j + 1) & mask()) {
      const std::size_t k = home(slots_[j].key, shift_);
      const bool stays = i <= j ? (i < k && k <= j) : (i < k || k <= j);
      if (!stays) {
        slots_[i] = slots_[j];
        i = j;
      }
    }
    slots_[i] = Slot{};
    --size_;
  }
  void swap(RegionTable& o) noexcept {
    slots_.swap(o.slots_);
    std::swap(size_, o.size_);
    std::swap(shift_, o.shift_);
  }
  [[nodiscard]] std::size_t memory_bytes() const noexcept { return slots_.capacity() * sizeof(Slot); }

 private:
  struct Slot {
    RegionId key = no_region;
    V value{};
  };
  [[nodiscard]] std::size_t mask() const noexcept { return slots_.size() - 1; }
  [[nodiscard]] static std::size_t home(RegionId r, unsigned shift) noexcept {
    return static_cast<std::size_t>((std::uint64_t{r} * 0x9E3779B97F4A7C15ull) >> shift);
  }
  void rehash(std::size_t n) {
    std::vector<Slot> fresh(n);  // may throw: nothing changed yet
    const auto shift = static_cast<unsigned>(64 - std::countr_zero(n));
    for (const Slot& s : slots_) {
      if (s.key == no_region) continue;
      std::size_t i = home(s.key, shift);
      while (fresh[i].key != no_region) i = (i + 1) & (n - 1);
      fresh[i] = s;
    }
    slots_.swap(fresh);
    shift_ = shift;
  }

  std::vector<Slot> slots_;
  std::size_t size_ = 0;
  unsigned shift_ = 64;
};

}  // namespace detail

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
///
/// Layout (what makes a node cheap, DESIGN.md §5, issue #7): per graph index a region id, a place
/// byte and the two links of its region's member list (13 B; 4 B more once a host sets a non-zero
/// weight); per region one 20-byte slot of an open-addressing table (head of its member list,
/// its WM / LTM / STM counts); per WM node three tree nodes (age, (weight, age), (region, age)),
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
    const Members* b = members(r);
    if (b == nullptr) return 0;
    switch (p) {
      case Place::stm: return b->stm;
      case Place::wm: return b->wm;
      case Place::ltm: return b->ltm;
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
      i = next_[i];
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
    s.nodes.reserve(size());
    for (std::size_t k = 0; k < place_.size(); ++k) {
      if (place_[k] == unknown_place) continue;
      const auto i = static_cast<index_type>(k);
      s.nodes.push_back({graph_->id_at(i), static_cast<Place>(place_[k]), region_[k], weight_at(i)});
    }
    s.stm = stm_nodes();
    s.last_loop_closure = last_loop_closure();
    return s;
  }

  /// Bytes held by the memory's own containers: vectors by capacity, the region table by its
  /// slots, std::set / std::list nodes estimated as their libstdc++ layout (colour + 3 pointers,
  /// resp. 2 pointers, then the value padded to a pointer; the allocator's own header not counted).
  [[nodiscard]] std::size_t memory_bytes() const noexcept {
    std::size_t b = sizeof(*this);
    b += region_.capacity() * sizeof(RegionId) + place_.capacity() * sizeof(std::uint8_t) +
         (next_.capacity() + prev_.capacity()) * sizeof(index_type) + weights_.capacity() * sizeof(int);
    b += wm_.size() * detail::tree_node_bytes<index_type>() +
         wm_by_weight_.size() * detail::tree_node_bytes<std::pair<int, index_type>>() +
         wm_by_region_.size() * detail::tree_node_bytes<std::pair<RegionId, index_type>>();
    b += stm_.size() * detail::list_node_bytes<index_type>();
    b += regions_.memory_bytes();
    if (use_grid_) b += grid_.memory_bytes();
    return b;
  }

 protected:
  static constexpr std::uint8_t unknown_place = 0xff;
  static constexpr index_type nil = std::numeric_limits<index_type>::max();
  /// One region: the head (oldest) of its member list and its node counts by place.
  struct Members {
    index_type head = nil;
    index_type wm = 0, ltm = 0, stm = 0;
    [[nodiscard]] bool empty() const noexcept { return wm == 0 && ltm == 0 && stm == 0; }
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

  [[nodiscard]] int weight_at(index_type i) const noexcept { return weights_.empty() ? 0 : weights_[i]; }
  [[nodiscard]] Members* members(RegionId r) noexcept { return r == no_region ? &unplaced_ : regions_.find(r); }
  [[nodiscard]] const Members* members(RegionId r) const noexcept {
    return r == no_region ? &unplaced_ : regions_.find(r);
  }

  // ---- region member lists (circular, doubly linked through next_ / prev_, oldest first) ----

  /// Inserts i into b's list at its age rank, searching back from the newest member: O(1) for a
  /// node newer than every member (the usual case: a new node), else O(members newer than i).
  void link(Members& b, index_type i) noexcept {
    if (b.head == nil) {
      next_[i] = prev_[i] = i;
      b.head = i;
      return;
    }
    index_type p = prev_[b.head];  // newest member
    while (p > i) {
      if (p == b.head) {  // i is older than every member: it becomes the head
        p = prev_[b.head];
        b.head = i;
        break;
      }
      p = prev_[p];
    }
    const index_type n = next_[p];
    next_[p] = i;
    prev_[i] = p;
    next_[i] = n;
    prev_[n] = i;
  }
  /// Removes i from b's list. O(1).
  void unlink(Members& b, index_type i) noexcept {
    if (next_[i] == i) {
      b.head = nil;
    } else {
      next_[prev_[i]] = next_[i];
      prev_[next_[i]] = prev_[i];
      if (b.head == i) b.head = next_[i];
    }
    next_[i] = prev_[i] = nil;
  }

  // ---- primitive mutations (used by WorkingMemory) ----

  /// Makes the per-node arrays cover index i and the graph's current size. On throw nothing
  /// changed (every array is reserved before any grows).
  void cover(index_type i) {
    const std::size_t n = std::max<std::size_t>(graph_->size(), static_cast<std::size_t>(i) + 1);
    if (n <= place_.size()) return;
    detail::reserve_per_node(region_, n);
    detail::reserve_per_node(place_, n);
    detail::reserve_per_node(next_, n);
    detail::reserve_per_node(prev_, n);
    if (!weights_.empty()) detail::reserve_per_node(weights_, n);
    region_.resize(n, no_region);
    place_.resize(n, unknown_place);
    next_.resize(n, nil);
    prev_.resize(n, nil);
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
    std::list<index_type> tmp{i};     // may allocate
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
  /// Undoes track_stm of the newest STM node. Never throws.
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
  void track_unlinked(index_type i, RegionId r, int weight, Place p) {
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
      case Place::stm: ++b->stm; break;
      case Place::wm:
        wm_.insert(i);
        wm_by_weight_.insert({weight, i});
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

  /// Inserts WM node i into the three WM indexes. Allocates; on throw nothing changed.
  void insert_wm_indexes(index_type i) {
    auto a = wm_.insert(i).first;  // may throw: nothing changed yet
    try {
      auto c = wm_by_weight_.insert({weight_at(i), i}).first;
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
  void erase_wm_indexes(index_type i) noexcept {
    wm_by_region_.erase({region_[i], i});
    wm_by_weight_.erase({weight_at(i), i});
    wm_.erase(i);
  }

  /// Pops the oldest STM node into WM. Allocates (sets); on throw nothing changed.
  index_type stm_to_wm() {
    const index_type i = stm_.front();
    insert_wm_indexes(i);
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

  /// Moves a WM node to LTM or back. WM -> LTM never allocates; LTM -> WM allocates (on throw
  /// nothing changed). Neither touches the region's member list.
  void wm_to_ltm(index_type i) noexcept {
    erase_wm_indexes(i);
    Members& b = *members(region_[i]);
    --b.wm;
    ++b.ltm;
    ++ltm_count_;
    place_[i] = static_cast<std::uint8_t>(Place::ltm);
  }
  void ltm_to_wm(index_type i) {
    insert_wm_indexes(i);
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
      auto nh = wm_by_weight_.extract({weights_[i], i});
      nh.value().first = w;
      wm_by_weight_.insert(std::move(nh));
    }
    weights_[i] = w;
  }

  void swap_state(MemoryState& o) noexcept {
    std::swap(graph_, o.graph_);
    std::swap(params_, o.params_);
    std::swap(use_grid_, o.use_grid_);
    region_.swap(o.region_);
    place_.swap(o.place_);
    next_.swap(o.next_);
    prev_.swap(o.prev_);
    weights_.swap(o.weights_);
    stm_.swap(o.stm_);
    wm_.swap(o.wm_);
    wm_by_weight_.swap(o.wm_by_weight_);
    wm_by_region_.swap(o.wm_by_region_);
    std::swap(ltm_count_, o.ltm_count_);
    regions_.swap(o.regions_);
    std::swap(unplaced_, o.unplaced_);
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
      return (extra && *extra == i) ? no_region : region_[i];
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
  std::vector<index_type> next_, prev_;          // region member lists
  std::vector<int> weights_;                     // empty while every weight is 0
  std::list<index_type> stm_;                    // oldest first
  std::set<index_type> wm_;                      // by age
  std::set<std::pair<int, index_type>> wm_by_weight_;
  std::set<std::pair<RegionId, index_type>> wm_by_region_;
  std::size_t ltm_count_ = 0;
  detail::RegionTable<Members> regions_;         // every region but no_region
  Members unplaced_;                             // the pseudo-region no_region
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

  /// Bytes held by the memory (MemoryState::memory_bytes()) and by its step buffers: the plan's
  /// per-node marks and lists, the score buffers.
  [[nodiscard]] std::size_t memory_bytes() const noexcept {
    return Base::memory_bytes() + (sizeof(*this) - sizeof(Base)) + plan_.marks_.capacity() * sizeof(std::uint8_t) +
           (plan_.retrieved_.capacity() + plan_.immune_.capacity() + plan_.transferred_.capacity()) * sizeof(index_type) +
           by_id_.capacity() * sizeof(ScoredRegion) + ranked_.capacity_bytes();
  }

  /// Sets a node's rehearsal weight (RTAB-Map). Throws unknown_id, invalid_argument for w < 0, and
  /// std::bad_alloc when the first non-zero weight cannot get its per-node array (memory unchanged).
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
      t.track_unlinked(i, n.region, n.weight, n.place);  // STM order and region lists set below
      if (n.place == Place::stm) ++n_stm;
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
    t.link_all();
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
      const RegionId from = this->region_[i];
      this->set_region(i, a.region);
      undo.emplace_back(i, from);
    }
    for (const auto& m : ch.moved) {
      const index_type i = g.index_of(m.node);
      target(m.to);
      const RegionId from = this->region_[i];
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
