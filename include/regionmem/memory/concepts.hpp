// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the three concepts of the working-memory manager — MemoryGraph (what the memory reads
// from the host map), MemoryPolicy (what WorkingMemory asks of its policy) and WMPart (one rule of
// a WMPolicy). See docs/integration.md ("writing your own part") and docs/concepts.md.
//
// MemoryPolicy and WMPart name StepContext<Graph> and Plan<Graph>, declared here and defined in
// memory/step_context.hpp and memory/plan.hpp: check them (static_assert) after including
// regionmem/memory/working_memory.hpp, which defines both.
#pragma once

#include <concepts>
#include <cstddef>
#include <type_traits>

#include "regionmem/core/types.hpp"
#include "regionmem/graph/map_graph.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace memory {

/// Concept `MemoryGraph` (what the memory reads from the host map; MapGraph models it)
///   Associated types: id_type (a NodeIdType), index_type (unsigned integer, insertion order).
///   Valid expressions (checked): g.size(), g.contains(id), g.index_of(id) (throws unknown_id),
///     g.id_at(i), g.position(id) (a Position). Used by the shipped parts but not checked here:
///     g.walk_neighborhood(start, depth, LinkMask, visit(id, depth) -> bool).
///   Invariants: index_of is dense (0 .. size-1 over the nodes ever added) and never changes for a
///     node (the age rank); the graph outlives the memory; a removed node's index stays reserved
///     and the memory is told (WorkingMemory::remove_node) before or right after the removal.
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
template <MemoryGraph Graph>
class Plan;
template <MemoryGraph Graph>
class StepContext;

/// Concept `MemoryPolicy<P, Graph>` (what WorkingMemory needs from its Policy; WMPolicy<Parts...>
/// models it)
///   Associated types: none required.
///   Valid expressions: `p.plan(ctx, plan)` on a const P, with ctx a `const StepContext<Graph>&`
///     and plan a `Plan<Graph>&`: fills the plan of one step;
///     `P::needs_spatial_index` (constexpr, convertible to bool): the memory keeps a spatial index
///     of its nodes (MemoryState::for_each_near works).
///   Invariants: P is copy-constructible; plan() is a deterministic function of the context and of
///     the policy's members (same memory, same input: same plan). The Plan enforces the memory's
///     rules, so a policy cannot corrupt the memory; it may throw, and the step is then undone.
///   Complexity: the policy's own; WorkingMemory::step adds O(S log S + region changes).
template <class P, class Graph>
concept MemoryPolicy = std::copy_constructible<P> &&
    requires(const P& p, const StepContext<Graph>& ctx, Plan<Graph>& plan) {
  p.plan(ctx, plan);
  { P::needs_spatial_index } -> std::convertible_to<bool>;
};

namespace detail {
template <class P, class G>
concept part_has_reserved = requires(const P& p, const StepContext<G>& c) {
  { p.reserved(c) } -> std::convertible_to<std::size_t>;
};
template <class P, class G>
concept part_has_retrieve = requires(const P& p, const StepContext<G>& c, Plan<G>& pl) {
  p.retrieve(c, pl);
};
template <class P, class G>
concept part_has_immunize = requires(const P& p, const StepContext<G>& c, Plan<G>& pl) {
  p.immunize(c, pl);
};
template <class P, class G>
concept part_has_evict = requires(const P& p, const StepContext<G>& c, Plan<G>& pl) {
  p.evict(c, pl);
};
template <class P>
constexpr bool part_needs_grid() {
  if constexpr (requires { P::needs_spatial_index; })
    return bool(P::needs_spatial_index);
  else
    return false;
}
}  // namespace detail

/// Concept `WMPart<P, Graph>` (one rule of a WMPolicy; memory/policies.hpp ships twelve)
///   Associated types: none required.
///   Valid expressions (at least one; Ctx = StepContext<Graph>, Pl = Plan<Graph>, p a const P):
///     p.reserved(ctx) -> convertible to std::size_t: WM slots the part reserves (Plan::reserved()),
///                        summed before any other hook runs;
///     p.retrieve(ctx, plan): plan LTM nodes to bring into WM;
///     p.immunize(ctx, plan): protect WM (or just retrieved) nodes this step;
///     p.evict(ctx, plan):    plan WM nodes to move to LTM, usually while plan.excess() > 0.
///   Optional: `static constexpr bool needs_spatial_index = true` when the part calls
///     ctx.memory.for_each_near() (the memory then keeps a spatial grid of its nodes).
///   Semantics: WMPolicy runs, over its parts in order, every reserved(), then every retrieve(),
///     then every immunize(), then every evict().
///   Invariants: P is copy-constructible; hooks are deterministic functions of the context and of
///     the part's members. The Plan enforces the memory's rules (only LTM nodes are retrieved, only
///     WM nodes are transferred, immune or just-retrieved nodes never are, STM is never touched),
///     so a part cannot corrupt the memory; a part that asks for something illegal gets
///     invalid_argument and the step is undone.
///   Complexity: each shipped part states its own; none scans LTM.
template <class P, class Graph>
concept WMPart = std::copy_constructible<P> &&
    (detail::part_has_reserved<P, Graph> || detail::part_has_retrieve<P, Graph> ||
     detail::part_has_immunize<P, Graph> || detail::part_has_evict<P, Graph>);

}  // namespace memory
REGIONMEM_END_NAMESPACE
