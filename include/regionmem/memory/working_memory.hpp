// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the working-memory manager — STM / WM / LTM places of every node the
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
//      evict() (see the WMPart concept in memory/concepts.hpp);
//   3. the plan is applied: retrieved nodes LTM -> WM, transferred nodes WM -> LTM.
// The host runs its loop-closure search over candidates() BEFORE calling step() with the result
// (the highest hypothesis); nodes retrieved by step() therefore become candidates from the next
// step on, which is when RTAB-Map and the paper use them.
// Asynchronous loads (MemoryParams::load_timeout = k >= 1; docs/integration.md): the retrieved
// nodes are pending loads — in WM, never candidates — until confirm_loaded() or load_failed()
// (back to LTM); every step first moves the loads retrieved more than k steps ago and still
// pending back to LTM (Decision::expired). Synchronous loads (k = 0, the default) skip all of it.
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
// Failure modes: step(), apply_region_changes(), set_weight(), set_capacity(), import_state(),
// set_working_memory() throw unknown_id / duplicate_id / invalid_argument / non_finite_value /
// format_error on bad input and leave the memory unchanged (strong guarantee: input is checked
// before anything changes, and the changes of a step are journaled and undone if a policy part or
// an allocation throws half-way). (If memory allocation fails while undoing a failed step the
// program terminates.)
// Thread-safety: const member functions may run concurrently; mutation needs external locking.
// The graph must outlive the memory. It may grow; a node the host removes leaves the memory first
// (remove_node, before MapGraph::remove_node; or remove_node_at after).
//
// This is the header to include: it includes the memory's other headers (concepts.hpp,
// params.hpp, plan.hpp, step_context.hpp, state.hpp); policies live in memory/policies.hpp.
#pragma once

#include <algorithm>
#include <cmath>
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
#include <utility>
#include <vector>

#include "regionmem/clustering/changes.hpp"
#include "regionmem/core/error.hpp"
#include "regionmem/core/types.hpp"
#include "regionmem/memory/concepts.hpp"
#include "regionmem/memory/params.hpp"
#include "regionmem/memory/plan.hpp"
#include "regionmem/memory/state.hpp"
#include "regionmem/memory/step_context.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace memory {

/// The working-memory manager. See the file comment for the step order, regions and guarantees.
/// It holds its MemoryState (state(); policy parts see it as ctx.memory) and forwards the state's
/// queries, so a host can ask the memory directly (m.candidates(), m.place_of(id), ...).
template <MemoryGraph Graph, class Policy>
class WorkingMemory {
  static_assert(MemoryPolicy<Policy, Graph>,
                "WorkingMemory<Graph, Policy>: Policy must model MemoryPolicy (use memory::WMPolicy<Parts...>)");
  using State = MemoryState<Graph>;

  State state_;  // declared first: plan_ refers to it

 public:
  using graph_type = Graph;
  using id_type = typename Graph::id_type;
  using index_type = typename Graph::index_type;
  using policy_type = Policy;
  using decision_type = Decision<id_type>;

  /// Throws invalid_argument when params are invalid.
  explicit WorkingMemory(const Graph& graph, MemoryParams params = {}, Policy p = {})
      : state_(graph, params, Policy::needs_spatial_index), policy(std::move(p)), plan_(state_) {}

  WorkingMemory(const WorkingMemory& o) : state_(o.state_), policy(o.policy), plan_(state_) {}
  WorkingMemory& operator=(const WorkingMemory& o) {
    if (this != &o) {
      WorkingMemory t(o);
      state_.swap_state(t.state_);
      policy = t.policy;
    }
    return *this;
  }

  Policy policy;  ///< public, tunable parts (memory.policy.template part<RecentImmunity>().ratio = ...)

  /// The policy-independent state (what policy parts see as ctx.memory, what io saves).
  [[nodiscard]] const State& state() const noexcept { return state_; }

  // ---- queries, forwarded to state() (see MemoryState for each one's cost and failure modes) ----
  [[nodiscard]] const Graph& graph() const noexcept { return state_.graph(); }
  [[nodiscard]] const MemoryParams& params() const noexcept { return state_.params(); }
  [[nodiscard]] std::size_t wm_size() const noexcept { return state_.wm_size(); }
  [[nodiscard]] std::size_t stm_size() const noexcept { return state_.stm_size(); }
  [[nodiscard]] std::size_t ltm_size() const noexcept { return state_.ltm_size(); }
  [[nodiscard]] std::size_t size() const noexcept { return state_.size(); }
  [[nodiscard]] bool knows(id_type id) const { return state_.knows(id); }
  [[nodiscard]] bool is_in(id_type id, Place p) const noexcept { return state_.is_in(id, p); }
  [[nodiscard]] Place place_of(id_type id) const { return state_.place_of(id); }
  [[nodiscard]] RegionId region_of(id_type id) const { return state_.region_of(id); }
  [[nodiscard]] int weight_of(id_type id) const { return state_.weight_of(id); }
  template <class F>
  void for_each_candidate(F&& f) const {
    state_.for_each_candidate(std::forward<F>(f));
  }
  [[nodiscard]] std::vector<id_type> candidates() const { return state_.candidates(); }
  [[nodiscard]] std::vector<id_type> stm_nodes() const { return state_.stm_nodes(); }
  template <class F>
  void for_each_stm(F&& f) const {
    state_.for_each_stm(std::forward<F>(f));
  }
  [[nodiscard]] std::size_t region_count(RegionId r, Place p) const noexcept { return state_.region_count(r, p); }
  template <class F>
  void for_each_in_region(RegionId r, Place p, F&& f) const {
    state_.for_each_in_region(r, p, std::forward<F>(f));
  }
  [[nodiscard]] std::optional<id_type> oldest_in_region(RegionId r, Place p) const {
    return state_.oldest_in_region(r, p);
  }
  template <class F>
  void for_each_wm_region(F&& f) const {
    state_.for_each_wm_region(std::forward<F>(f));
  }
  template <class F>
  void for_each_wm_by_weight(F&& f) const {
    state_.for_each_wm_by_weight(std::forward<F>(f));
  }
  template <class F>
  void for_each_wm_since(id_type id_from, F&& f) const {
    state_.for_each_wm_since(id_from, std::forward<F>(f));
  }
  [[nodiscard]] bool has_spatial_index() const noexcept { return state_.has_spatial_index(); }
  template <class P, class F>
  void for_each_near(const P& p, double radius, F&& f) const {
    state_.for_each_near(p, radius, std::forward<F>(f));
  }
  [[nodiscard]] std::optional<id_type> last_loop_closure() const { return state_.last_loop_closure(); }
  [[nodiscard]] MemorySnapshot<id_type> snapshot() const { return state_.snapshot(); }

  /// One step for a new node: STM push, region changes, plan, apply. Returns what moved; the host
  /// applies the same moves. Every check below runs before anything changes; on any throw the
  /// memory is unchanged:
  ///   unknown_id when in.node() is not in the graph, the hypothesis or a changed node is unknown;
  ///   duplicate_id when in.node() is already tracked;
  ///   invalid_argument when the hypothesis is the new node itself or is not in WM, a loop closure
  ///   is accepted without a hypothesis, a change set is inconsistent, a score names no_region,
  ///   scores repeat a region or a score lies outside [0, 1];
  ///   non_finite_value for a NaN / infinite score; anything a policy part throws.
  /// Scores may name regions that no node has (yet): they are kept and ranked like the others
  /// (such a region has nothing to retrieve). The paper's protocol does this: the exploration's
  /// regions are scored before the evaluated map has nodes in them.
  decision_type step(const StepInput<id_type>& in) {
    const Graph& g = state_.graph();
    if (!g.contains(in.node())) throw unknown_id("graph node", static_cast<std::int64_t>(in.node()));
    const index_type v = g.index_of(in.node());
    if (state_.knows(in.node())) throw duplicate_id("memory node", static_cast<std::int64_t>(in.node()));
    if (in.highest_hypothesis() && *in.highest_hypothesis() == in.node())
      throw invalid_argument("step: highest hypothesis " + std::to_string(static_cast<std::int64_t>(in.node())) +
                             " is the new node itself");
    if (in.loop_closure_accepted() && !in.highest_hypothesis())
      throw invalid_argument("step: loop closure accepted at node " +
                             std::to_string(static_cast<std::int64_t>(in.node())) + " without a highest hypothesis");
    if (in.highest_hypothesis()) {
      const index_type h = state_.checked_index(*in.highest_hypothesis());
      if (state_.place_at(h) != Place::wm)
        throw invalid_argument("step: highest hypothesis " +
                               std::to_string(static_cast<std::int64_t>(*in.highest_hypothesis())) + " is in " +
                               std::string(to_string(state_.place_at(h))) + ", not in WM");
      if (state_.pending_at(h))
        throw invalid_argument("step: highest hypothesis " +
                               std::to_string(static_cast<std::int64_t>(*in.highest_hypothesis())) +
                               " is a pending load, not a candidate");
    }
    prepare_scores(in.region_scores());
    if (in.region_changes()) state_.validate_changes(*in.region_changes(), v);

    // Forward phase: every change is recorded by the journal, which undoes them all if anything
    // below throws (and clears the plan in any case).
    const std::vector<index_type> timed_out = state_.timed_out_loads();  // empty with synchronous loads

    plan_.clear();
    Journal journal(state_, &plan_);
    expire_loads(timed_out, journal);
    if (in.region_changes()) journal.reserve(*in.region_changes());
    if (state_.ensure_bucket(no_region)) journal.new_bucket(no_region);
    state_.track_stm(v, no_region);
    journal.tracked();
    if (in.region_changes()) apply_changes_logged(*in.region_changes(), journal);
    std::optional<id_type> entered_id;
    if (state_.stm_.size() > state_.params().stm_size) {
      const index_type e = state_.stm_to_wm();
      journal.entered(e);
      entered_id = g.id_at(e);
    }

    const StepContext<Graph> ctx(state_, in, entered_id, ranked_, by_id_);
    policy.plan(ctx, plan_);

    decision_type d = planned_decision();
    d.entered_wm = entered_id;
    prepare_pending(timed_out, d);

    apply_plan_logged(journal);
    commit_pending(timed_out);  // nothing below throws
    if (in.loop_closure_accepted()) state_.last_lc_ = v;
    ++state_.clock_;
    // Commit (nothing below throws): drop the records of regions emptied by the changes.
    if (in.region_changes())
      for (RegionId r : in.region_changes()->removed) state_.drop_if_empty(r);
    for (const auto& [i, from] : journal.region_log()) state_.drop_if_empty(from);
    journal.commit();
    return d;
  }

  /// Applies a change set outside a step (e.g. after a clusterer add_link). Throws unknown_id /
  /// invalid_argument (memory unchanged) when it names untracked nodes or does not match the
  /// current regions.
  void apply_region_changes(const RegionChanges<id_type>& ch) {
    state_.validate_changes(ch, std::nullopt);
    Journal journal(state_, nullptr);
    journal.reserve(ch);
    apply_changes_logged(ch, journal);
    for (RegionId r : ch.removed) state_.drop_if_empty(r);
    for (const auto& [i, from] : journal.region_log()) state_.drop_if_empty(from);
    journal.commit();
  }

  /// Bytes held by the memory (MemoryState::memory_bytes()) and by its step buffers: the plan's
  /// per-node marks and lists, the score buffers. The sum of memory_parts().
  [[nodiscard]] std::size_t memory_bytes() const noexcept {
    std::size_t b = 0;
    memory_parts([&](std::string_view, std::size_t n) { b += n; });
    return b;
  }

  /// Calls visit(part name, bytes) for each container counted by memory_bytes(): the state's
  /// (MemoryState::memory_parts), then the step buffers.
  template <class Visit>
  void memory_parts(Visit&& visit) const {
    state_.memory_parts(visit);
    visit("object", sizeof(*this) - sizeof(State));
    visit("plan_marks", plan_.marks_.capacity() * sizeof(std::uint8_t));
    visit("plan_lists", (plan_.retrieved_.capacity() + plan_.immune_.capacity() + plan_.transferred_.capacity() +
                         plan_.refreshed_.capacity()) *
                            sizeof(index_type));
    visit("scores", by_id_.capacity() * sizeof(ScoredRegion) + ranked_.capacity_bytes());
  }

  /// Position type of the graph's nodes.
  using position_type = std::remove_cvref_t<decltype(std::declval<const Graph&>().position(std::declval<id_type>()))>;

  /// Tells the memory that nodes moved (MapGraph::set_pose, e.g. after pose-graph optimisation):
  /// each (id, old graph position) is re-filed in the spatial grid at the node's current graph
  /// position, so ProximityRetrieval finds it where it is now. A no-op (after the checks) when the
  /// policy keeps no grid. Throws unknown_id for a node the memory does not track,
  /// non_finite_value for a non-finite old position, invalid_argument for a node listed twice or
  /// an old position other than the one the memory filed; nothing changes on throw.
  /// O(k log k + k · nodes per cell) for k moved nodes (no cell term without a grid).
  void refresh_positions(std::span<const std::pair<id_type, position_type>> old_positions) {
    state_.refresh_positions(old_positions);
  }

  /// Sets a node's rehearsal weight (RTAB-Map). Throws unknown_id, invalid_argument for w < 0, and
  /// std::bad_alloc when the first non-zero weight cannot get its per-node array (memory unchanged).
  void set_weight(id_type id, int w) {
    const index_type i = state_.checked_index(id);
    if (w < 0)
      throw invalid_argument("set_weight: weight of node " + std::to_string(static_cast<std::int64_t>(id)) +
                             " must be >= 0, got " + std::to_string(w));
    state_.set_weight_at(i, w);
  }

  /// Adds dw to a node's rehearsal weight (RTAB-Map's rehearsal: the kept node gains the merged
  /// node's weight + 1). Throws unknown_id, invalid_argument when the weight would leave
  /// [0, INT_MAX], std::bad_alloc as set_weight (memory unchanged). O(log W) for a WM node.
  void add_weight(id_type id, int dw) {
    const index_type i = state_.checked_index(id);
    const long long w = static_cast<long long>(state_.weight_at(i)) + dw;
    if (w < 0 || w > std::numeric_limits<int>::max())
      throw invalid_argument("add_weight: weight of node " + std::to_string(static_cast<std::int64_t>(id)) + " + " +
                             std::to_string(dw) + " leaves [0, INT_MAX]");
    state_.set_weight_at(i, static_cast<int>(w));
  }

  /// Forgets node `id`, which the host is removing from its map; call it while the graph still
  /// holds the node (before MapGraph::remove_node), or remove_node_at after. The node leaves its
  /// place — a WM node frees its slot, which the next step's policy may fill — and its region (the
  /// region's record goes with its last node). A removed last loop closure is forgotten (no node is
  /// immune for it any more). Throws unknown_id (not tracked); otherwise never throws.
  /// O(|STM|) for an STM node, O(log W) for a WM node, O(1) for LTM, plus a grid cell.
  void remove_node(id_type id) {
    const index_type i = state_.checked_index(id);
    const auto& p = state_.graph().position(id);
    state_.untrack(i, static_cast<double>(p[0]), static_cast<double>(p[1]));
  }
  /// remove_node for a node the graph removed already: its former graph index and position (e.g.
  /// MapGraph::RemovedNode::index() and node_at(index)). Throws unknown_id when the index is not
  /// tracked; otherwise never throws.
  void remove_node_at(index_type i, const position_type& position) {
    if (!state_.tracks_index(i)) throw unknown_id("memory node index", static_cast<std::int64_t>(i));
    state_.untrack(i, static_cast<double>(position[0]), static_cast<double>(position[1]));
  }

  /// Sets the WM capacity N (MemoryParams::capacity) to n. Nothing moves now: the next step's
  /// policy evicts down to n, as it does after any growth (and RegionRetrieval / RecentImmunity
  /// size their shares from n). Throws invalid_argument for n = 0 (memory unchanged). O(1).
  void set_capacity(std::size_t n) {
    if (n < 1) throw invalid_argument("set_capacity: capacity must be >= 1, got 0");
    state_.params_.capacity = n;
  }

  /// Moves every STM node into WM (oldest first), e.g. at the end of a session, as RTAB-Map does
  /// when it closes its database. Returns them. O(n) (works on a copy: strong guarantee).
  std::vector<id_type> flush_stm() {
    std::vector<id_type> out = state_.stm_nodes();
    State t(state_);
    while (!t.stm_.empty()) (void)t.stm_to_wm();
    state_.swap_state(t);
    return out;
  }

  /// Makes WM exactly `wm` (every other WM node goes to LTM; listed LTM nodes come to WM), for a
  /// session that starts with a chosen set. STM is left as it is. Throws unknown_id, or
  /// invalid_argument for an STM node in the list. Strong guarantee; O(n) (works on a copy).
  void set_working_memory(std::span<const id_type> wm) {
    std::vector<index_type> want;
    want.reserve(wm.size());
    for (id_type id : wm) {
      const index_type i = state_.checked_index(id);
      if (state_.place_at(i) == Place::stm)
        throw invalid_argument("set_working_memory: node " + std::to_string(static_cast<std::int64_t>(id)) +
                               " is in STM");
      want.push_back(i);
    }
    std::sort(want.begin(), want.end());
    want.erase(std::unique(want.begin(), want.end()), want.end());
    State t(state_);
    std::vector<index_type> out;
    for (const auto& e : t.wm_)
      if (!std::binary_search(want.begin(), want.end(), e.first)) out.push_back(e.first);
    for (index_type i : out) t.wm_to_ltm(i);
    for (index_type i : want)
      if (t.place_at(i) == Place::ltm) t.ltm_to_wm(i);
    t.forget_pending({});  // a pending load moved to LTM is no longer pending
    state_.swap_state(t);
  }

  /// Replaces the whole state by a snapshot, cross-checked against the graph: every node must be
  /// in the graph (unknown_id), listed once (duplicate_id), `stm` must list exactly the STM nodes
  /// and at most params.stm_size of them, weights >= 0 (format_error otherwise). The snapshot's
  /// params replace the memory's (io::load_memory refuses a document whose params differ unless
  /// asked to adopt them). Strong guarantee.
  void import_state(const MemorySnapshot<id_type>& s) {
    s.params.validate();
    const Graph& g = state_.graph();
    State t(g, s.params, Policy::needs_spatial_index);
    t.clock_ = s.clock;
    std::size_t n_stm = 0;
    for (const auto& n : s.nodes) {
      if (!g.contains(n.id)) throw unknown_id("graph node", static_cast<std::int64_t>(n.id));
      if (t.knows(n.id)) throw duplicate_id("memory node", static_cast<std::int64_t>(n.id));
      if (n.weight < 0)
        throw format_error("memory state: node " + std::to_string(static_cast<std::int64_t>(n.id)) + " has weight " +
                           std::to_string(n.weight));
      if (n.place != Place::wm && n.entered != 0)
        throw format_error("memory state: node " + std::to_string(static_cast<std::int64_t>(n.id)) + " is in " +
                           std::string(to_string(n.place)) + " but has a WM-entry step (only WM nodes have one)");
      if (n.entered > s.clock)
        throw format_error("memory state: node " + std::to_string(static_cast<std::int64_t>(n.id)) +
                           " entered WM at step " + std::to_string(n.entered) + ", after the clock " +
                           std::to_string(s.clock));
      const index_type i = g.index_of(n.id);
      t.track_unlinked(i, n.region, n.weight, n.place, n.entered);  // STM order and region lists set below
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
      if (std::adjacent_find(a.begin(), a.end()) != a.end())
        throw format_error("memory state: STM list repeats a node");
    }
    t.stm_.swap(order);
    if (s.last_loop_closure) t.last_lc_ = t.checked_index(*s.last_loop_closure);
    import_pending(t, s);
    t.link_all();
    state_.swap_state(t);
  }

  /// Localization (a fixed map): one memory step that adds no node. `in.node()` is the anchor, a
  /// tracked node standing for where the robot is (the host's last localized node, or the map node
  /// nearest its pose estimate): the parts use it as the step's node (its neighbourhood, its
  /// position). Nothing enters STM, nothing leaves it; the plan is applied as in step() (loads,
  /// transfers, refreshes; asynchronous loads time out as in step()) and the clock advances. An
  /// accepted loop closure records the hypothesis as the last loop closure. Throws, changing
  /// nothing: unknown_id for an anchor or hypothesis the memory does not track; invalid_argument
  /// for region changes, a hypothesis that is not a candidate, a closure accepted without a
  /// hypothesis, bad scores (as step()); anything a policy part throws.
  decision_type localize_step(const StepInput<id_type>& in) {
    (void)state_.checked_index(in.node());
    if (in.region_changes() && !in.region_changes()->empty())
      throw invalid_argument("localize_step: a localization step changes no region");
    if (in.loop_closure_accepted() && !in.highest_hypothesis())
      throw invalid_argument("localize_step: loop closure accepted without a highest hypothesis");
    std::optional<index_type> h;
    if (in.highest_hypothesis()) {
      h = state_.checked_index(*in.highest_hypothesis());
      if (state_.place_at(*h) != Place::wm || state_.pending_at(*h))
        throw invalid_argument("localize_step: highest hypothesis " +
                               std::to_string(static_cast<std::int64_t>(*in.highest_hypothesis())) +
                               " is not a candidate");
    }
    prepare_scores(in.region_scores());
    const std::vector<index_type> timed_out = state_.timed_out_loads();
    plan_.clear();
    Journal journal(state_, &plan_);
    expire_loads(timed_out, journal);
    const StepContext<Graph> ctx(state_, in, std::nullopt, ranked_, by_id_);
    policy.plan(ctx, plan_);
    decision_type d = planned_decision();
    prepare_pending(timed_out, d);
    apply_plan_logged(journal);
    commit_pending(timed_out);
    if (in.loop_closure_accepted()) state_.last_lc_ = h;
    ++state_.clock_;
    journal.commit();
    return d;
  }

  // ---- asynchronous loads (MemoryParams::load_timeout >= 1) ----
  // step() retrieves nodes as pending loads (Decision::retrieved): in WM, counted against the
  // capacity, never candidates. The host reports each load's outcome with one of the calls below,
  // between steps or between its candidate search and step(); a load not reported within
  // load_timeout steps is dropped back to LTM (Decision::expired). A pending node the policy
  // transfers is no longer pending (the host cancels its load).

  [[nodiscard]] bool async_loads() const noexcept { return state_.async_loads(); }
  [[nodiscard]] std::size_t pending_count() const noexcept { return state_.pending_count(); }
  [[nodiscard]] bool is_pending(id_type id) const noexcept { return state_.is_pending(id); }
  [[nodiscard]] std::vector<id_type> pending_loads() const { return state_.pending_loads(); }

  /// The host has loaded these pending nodes: from now on they are candidates. Throws, changing
  /// nothing: invalid_argument with synchronous loads, for a node that is not a pending load (never
  /// retrieved, already confirmed or failed, timed out, transferred) or listed twice; unknown_id for
  /// a node the memory does not track. O(k log k + P) for k nodes, P pending loads.
  void confirm_loaded(std::span<const id_type> ids) {
    const std::vector<index_type> idx = pending_indexes("confirm_loaded", ids);
    state_.forget_pending(idx);
  }
  /// The host could not load these pending nodes: they go back to LTM (no longer in WM, not
  /// candidates; every region count follows). Throws as confirm_loaded, changing nothing.
  /// O(k log |WM| + P).
  void load_failed(std::span<const id_type> ids) {
    const std::vector<index_type> idx = pending_indexes("load_failed", ids);
    for (index_type i : idx) (void)state_.wm_to_ltm(i);
    state_.forget_pending(idx);
  }

 private:
  /// Graph indexes of `ids`, sorted, after checking that each is a pending load, listed once.
  [[nodiscard]] std::vector<index_type> pending_indexes(const char* call, std::span<const id_type> ids) const {
    auto name = [](id_type id) { return std::to_string(static_cast<std::int64_t>(id)); };
    if (!state_.async_loads())
      throw invalid_argument(std::string(call) +
                             ": the memory loads synchronously (MemoryParams::load_timeout = 0): no load is pending");
    std::vector<index_type> idx;
    idx.reserve(ids.size());
    for (id_type id : ids) {
      const index_type i = state_.checked_index(id);
      if (!state_.pending_at(i))
        throw invalid_argument(std::string(call) + ": node " + name(id) + " is not a pending load (it is in " +
                               std::string(to_string(state_.place_at(i))) + ")");
      idx.push_back(i);
    }
    std::sort(idx.begin(), idx.end());
    const auto twice = std::adjacent_find(idx.begin(), idx.end());
    if (twice != idx.end())
      throw invalid_argument(std::string(call) + ": node " + name(state_.graph().id_at(*twice)) + " listed twice");
    return idx;
  }
  /// Import: the snapshot's pending loads into t (whose nodes are tracked). Throws format_error.
  static void import_pending(State& t, const MemorySnapshot<id_type>& s) {
    if (s.pending.empty()) return;
    if (!t.async_loads())
      throw format_error("memory state: pending loads listed but the params load synchronously (load_timeout 0)");
    auto name = [](id_type id) { return std::to_string(static_cast<std::int64_t>(id)); };
    std::vector<typename State::PendingLoad> p;
    p.reserve(s.pending.size());
    for (const auto& [id, at] : s.pending) {
      if (!t.knows(id) || t.place_of(id) != Place::wm)
        throw format_error("memory state: pending load " + name(id) + " is not a WM node");
      if (at >= s.clock)
        throw format_error("memory state: pending load " + name(id) + " retrieved at step " + std::to_string(at) +
                           ", not before the clock " + std::to_string(s.clock));
      p.emplace_back(t.checked_index(id), at);
    }
    std::sort(p.begin(), p.end());
    const auto twice =
        std::adjacent_find(p.begin(), p.end(), [](const auto& a, const auto& b) { return a.first == b.first; });
    if (twice != p.end())
      throw format_error("memory state: pending load " + name(t.graph().id_at(twice->first)) + " listed twice");
    t.pending_.swap(p);
  }

  /// The undo log of one mutating call (strong guarantee), as the clusterer's: each change is
  /// recorded right after it is made, into buffers reserved before the first change (recording
  /// never throws), and the destructor undoes every recorded change in reverse order unless
  /// commit() was called; it then clears the step's plan (if any). Undoing allocates only to put a
  /// node back at the front of STM (one list node; if that fails the program terminates).
  class Journal {
   public:
    Journal(State& s, Plan<Graph>* plan) noexcept : s_(s), plan_(plan) {}
    Journal(const Journal&) = delete;
    Journal& operator=(const Journal&) = delete;
    ~Journal() {
      if (!committed_) undo();
      if (plan_ != nullptr) plan_->clear();
    }

    /// Room for the records of a change set (call before the first change).
    void reserve(const RegionChanges<id_type>& ch) {
      const std::size_t n = ch.assigned.size() + ch.moved.size();
      regions_.reserve(n);
      buckets_.reserve(n + 1);
    }
    void new_bucket(RegionId r) noexcept { buckets_.push_back(r); }  // within reserve()
    void region_set(index_type i, RegionId from) noexcept { regions_.emplace_back(i, from); }
    void tracked() noexcept { tracked_ = true; }
    void entered(index_type i) noexcept { entered_ = i; }
    void retrieved() noexcept { ++retrieved_; }
    /// Room for the stamps of the plan's transfers and refreshes (call before the first).
    void reserve_stamps(std::size_t n) {
      stamps_.reserve(n);
      restamped_.reserve(n);
    }
    void transferred(std::uint64_t entered) noexcept {
      stamps_.push_back(entered);
      ++transferred_;
    }
    void restamped(index_type i, std::uint64_t old) noexcept { restamped_.emplace_back(i, old); }
    /// Room for the pending loads that time out (call before the first).
    void reserve_expired(std::size_t n) { expired_.reserve(n); }
    void expired(index_type i, std::uint64_t entered) noexcept { expired_.emplace_back(i, entered); }
    void commit() noexcept { committed_ = true; }
    /// (node, previous region) of every region change, in order.
    [[nodiscard]] const std::vector<std::pair<index_type, RegionId>>& region_log() const noexcept { return regions_; }

   private:
    void undo() noexcept {
      for (auto it = restamped_.rbegin(); it != restamped_.rend(); ++it) s_.restamp(it->first, it->second);
      if (plan_ != nullptr) {
        for (std::size_t k = transferred_; k-- > 0;) s_.ltm_to_wm(plan_->transferred_[k], stamps_[k]);
        for (std::size_t k = retrieved_; k-- > 0;) s_.wm_to_ltm(plan_->retrieved_[k]);
      }
      if (entered_) s_.wm_to_stm_front(*entered_);
      for (auto it = regions_.rbegin(); it != regions_.rend(); ++it) s_.set_region(it->first, it->second);
      if (tracked_) s_.untrack_newest_stm();
      for (RegionId r : buckets_) s_.drop_if_empty(r);
      for (auto it = expired_.rbegin(); it != expired_.rend(); ++it) s_.ltm_to_wm(it->first, it->second);
    }

    State& s_;
    Plan<Graph>* plan_;
    std::vector<RegionId> buckets_;                                // region records created
    std::vector<std::pair<index_type, RegionId>> regions_;         // (node, previous region)
    std::vector<std::uint64_t> stamps_;                            // WM-entry step of each transferred node
    std::vector<std::pair<index_type, std::uint64_t>> restamped_;  // (node, previous WM-entry step)
    std::vector<std::pair<index_type, std::uint64_t>> expired_;    // (timed-out load, its WM-entry step)
    std::optional<index_type> entered_;                            // node moved STM -> WM
    std::size_t retrieved_ = 0, transferred_ = 0;                  // plan entries applied
    bool tracked_ = false;                                         // the new node was tracked
    bool committed_ = false;
  };

  /// The plan's moves as a Decision (no entered_wm). Allocates.
  [[nodiscard]] decision_type planned_decision() const {
    const Graph& g = state_.graph();
    decision_type d;
    d.retrieved.reserve(plan_.retrieved_.size());
    d.transferred.reserve(plan_.transferred_.size());
    d.immune.reserve(plan_.immune_.size());
    for (index_type i : plan_.retrieved_) d.retrieved.push_back(g.id_at(i));
    for (index_type i : plan_.transferred_) d.transferred.push_back(g.id_at(i));
    for (index_type i : plan_.immune_) d.immune.push_back(g.id_at(i));
    return d;
  }
  /// Applies the plan (loads, transfers, refreshes), each recorded in the journal.
  void apply_plan_logged(Journal& journal) {
    journal.reserve_stamps(plan_.transferred_.size() + plan_.refreshed_.size());
    for (index_type i : plan_.retrieved_) {
      state_.ltm_to_wm(i);
      journal.retrieved();
    }
    for (index_type i : plan_.transferred_) journal.transferred(state_.wm_to_ltm(i));
    for (index_type i : plan_.refreshed_)
      if (state_.place_at(i) == Place::wm) journal.restamped(i, state_.restamp(i, state_.clock_));
  }
  /// Asynchronous loads, before the plan is applied: lists the timed-out loads in d.expired and
  /// makes room for this step's loads in the pending list (allocates; the journal undoes the step
  /// if this throws). A no-op with synchronous loads.
  void prepare_pending(std::span<const index_type> timed_out, decision_type& d) {
    if (!state_.async_loads()) return;
    d.expired.reserve(timed_out.size());
    for (index_type i : timed_out) d.expired.push_back(state_.graph().id_at(i));
    state_.pending_.reserve(state_.pending_.size() + plan_.retrieved_.size());
  }
  /// Asynchronous loads, once the plan is applied: drops the records of the timed-out and the
  /// transferred loads, records this step's loads as pending. Never throws (prepare_pending made
  /// room). A no-op with synchronous loads.
  void commit_pending(std::span<const index_type> timed_out) noexcept {
    if (!state_.async_loads()) return;
    state_.forget_pending(timed_out);
    state_.add_pending(plan_.retrieved_);
  }
  /// Moves the timed-out pending loads (sorted indexes) to LTM, recorded in the journal. Their
  /// records stay until the step commits (MemoryState::forget_pending).
  void expire_loads(std::span<const index_type> timed_out, Journal& journal) {
    journal.reserve_expired(timed_out.size());
    for (index_type i : timed_out) journal.expired(i, state_.wm_to_ltm(i));
  }
  void prepare_scores(std::span<const ScoredRegion> scores) {
    by_id_.assign(scores.begin(), scores.end());
    for (const ScoredRegion& s : by_id_) {
      if (!std::isfinite(s.score))
        throw non_finite_value("step: score of region " + std::to_string(s.region) + " is not finite");
      if (s.region == no_region) throw invalid_argument("step: a score names no_region");
      if (!(s.score >= 0.0f && s.score <= 1.0f))
        throw invalid_argument("step: score of region " + std::to_string(s.region) + " is " + std::to_string(s.score) +
                               ", outside [0, 1]");
    }
    const auto by_region = [](const ScoredRegion& a, const ScoredRegion& b) { return a.region < b.region; };
    if (!std::is_sorted(by_id_.begin(), by_id_.end(), by_region))  // EmaFilter's output already is
      std::sort(by_id_.begin(), by_id_.end(), by_region);
    auto dup = std::adjacent_find(by_id_.begin(), by_id_.end(),
                                  [](const ScoredRegion& a, const ScoredRegion& b) { return a.region == b.region; });
    if (dup != by_id_.end()) throw invalid_argument("step: region " + std::to_string(dup->region) + " scored twice");
    ranked_.reset(by_id_);
  }

  /// Applies the assignments and moves of a validated change set, recording each in the journal
  /// (whose buffers reserve() sized). May throw std::bad_alloc creating a region record.
  void apply_changes_logged(const RegionChanges<id_type>& ch, Journal& journal) {
    const Graph& g = state_.graph();
    auto target = [&](RegionId r) {
      if (state_.ensure_bucket(r)) journal.new_bucket(r);
    };
    for (const auto& a : ch.assigned) {
      const index_type i = g.index_of(a.node);
      target(a.region);
      const RegionId from = state_.region_[i];
      state_.set_region(i, a.region);
      journal.region_set(i, from);
    }
    for (const auto& m : ch.moved) {
      const index_type i = g.index_of(m.node);
      target(m.to);
      const RegionId from = state_.region_[i];
      state_.set_region(i, m.to);
      journal.region_set(i, from);
    }
  }

  Plan<Graph> plan_;
  std::vector<ScoredRegion> by_id_;
  RankedScores ranked_;
};

}  // namespace memory
REGIONMEM_END_NAMESPACE
