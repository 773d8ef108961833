// SPDX-License-Identifier: BSD-3-Clause
// regionmem: WMPolicy<Parts...> — a working-memory policy composed at compile time from small
// parts — the parts regionmem ships, and the four compositions of them: RegionPolicy (the paper's
// Algorithm 1), RtabmapPolicy (the RTAB-Map baseline), ProximityPolicy (RTAB-Map's rules with
// retrieval by position, not RTAB-Map) and UnboundedPolicy (nothing leaves WM).
//
// Parts model the WMPart concept (memory/concepts.hpp: hooks, semantics, invariants).
//
// Immunity: a node in Decision::immune is never in Decision::transferred of the same step, and a
// node retrieved by a step is never transferred by that step.
#pragma once

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <tuple>
#include <type_traits>
#include <utility>
#include <vector>

#include "regionmem/memory/concepts.hpp"
#include "regionmem/memory/working_memory.hpp"
#include "regionmem/metric/distance.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace memory {

namespace detail {
/// floor(ratio * n), clamped to [0, n].
[[nodiscard]] inline std::size_t share(double ratio, std::size_t n) noexcept {
  if (!(ratio > 0)) return 0;
  const double v = std::floor(ratio * static_cast<double>(n));
  return v >= static_cast<double>(n) ? n : static_cast<std::size_t>(v);
}
template <class Ctx>
bool tracked(const Ctx& ctx, typename Ctx::id_type id) {
  return ctx.memory.knows(id);
}
}  // namespace detail

/// Policy composed of parts, run in the order of WMPart's semantics. Parts are public and tunable:
/// `memory.policy.part<RecentImmunity>().ratio = 0.3` (or `part<I>()` when a type repeats).
template <class... Parts>
class WMPolicy {
 public:
  std::tuple<Parts...> parts;

  WMPolicy() = default;
  explicit WMPolicy(Parts... p) requires(sizeof...(Parts) > 0) : parts(std::move(p)...) {}

  template <class P>
  [[nodiscard]] P& part() noexcept {
    return std::get<P>(parts);
  }
  template <class P>
  [[nodiscard]] const P& part() const noexcept {
    return std::get<P>(parts);
  }
  template <std::size_t I>
  [[nodiscard]] auto& part() noexcept {
    return std::get<I>(parts);
  }
  template <std::size_t I>
  [[nodiscard]] const auto& part() const noexcept {
    return std::get<I>(parts);
  }

  static constexpr bool needs_spatial_index = (detail::part_needs_grid<Parts>() || ... || false);

  template <class Ctx, class Pl>
  void plan(const Ctx& ctx, Pl& pl) const {
    using G = typename Ctx::graph_type;
    static_assert((WMPart<Parts, G> && ...),
                  "WMPolicy: every part must model WMPart (a copyable type with at least one const hook "
                  "reserved/retrieve/immunize/evict taking (const StepContext&, Plan&))");
    std::apply(
        [&](const auto&... p) {
          (reserve_one(p, ctx, pl), ...);
          (retrieve_one(p, ctx, pl), ...);
          (immunize_one(p, ctx, pl), ...);
          (evict_one(p, ctx, pl), ...);
        },
        parts);
  }

 private:
  template <class P, class Ctx, class Pl>
  static void reserve_one(const P& p, const Ctx& ctx, Pl& pl) {
    if constexpr (detail::part_has_reserved<P, typename Ctx::graph_type>) pl.reserve_slots(p.reserved(ctx));
  }
  template <class P, class Ctx, class Pl>
  static void retrieve_one(const P& p, const Ctx& ctx, Pl& pl) {
    if constexpr (detail::part_has_retrieve<P, typename Ctx::graph_type>) p.retrieve(ctx, pl);
  }
  template <class P, class Ctx, class Pl>
  static void immunize_one(const P& p, const Ctx& ctx, Pl& pl) {
    if constexpr (detail::part_has_immunize<P, typename Ctx::graph_type>) p.immunize(ctx, pl);
  }
  template <class P, class Ctx, class Pl>
  static void evict_one(const P& p, const Ctx& ctx, Pl& pl) {
    if constexpr (detail::part_has_evict<P, typename Ctx::graph_type>) p.evict(ctx, pl);
  }
};

// ---------------------------------------------------------------------------------------------
// Parts shared by both policies

/// Retrieves up to k1 LTM nodes around the highest hypothesis h (paper Alg. 1 line 2-3, U1;
/// RTAB-Map Rtabmap/MaxRetrieved): first along time links, then along all links, each walk by
/// graph distance then newest first, up to `max_depth` links from h. Retrieved nodes are immune
/// (RTAB-Map: "just retrieved"; paper: U1). Reserves k1 WM slots. Under a step budget it loads
/// at most floor(budget_share · max_loads) (see budget_share) and stops when the budget is spent.
/// Cost: O(nodes and links within max_depth of h), stops at k1, and each walk stops after
/// `max_visits` nodes (a bound for dense maps with many loop-closure / proximity links). Throws
/// invalid_argument for a budget_share outside [0, 1] (plan unchanged).
struct HypothesisRetrieval {
  std::size_t k1 = 2;
  std::size_t max_depth = 17;
  bool immunize_retrieved = true;
  std::size_t max_visits = 4096;
  /// Under a step budget (MemoryParams::max_loads = B > 0) this part loads at most floor(share ·
  /// B) nodes, so that the parts after it keep the rest: 0.5 splits the budget as RTAB-Map's
  /// 2 + 2 does (B = 4: k1 = 2 unchanged; B = 2: one hypothesis neighbour, one node for the
  /// region or local part). 1 lets it take the whole budget. Uncapped steps: k1.
  double budget_share = 0.5;

  /// The most this part loads in a step of plan's budget.
  template <class Pl>
  [[nodiscard]] std::size_t cap(const Pl& plan) const noexcept {
    if (plan.max_loads() == 0) return k1;
    return std::min(k1, detail::share(budget_share, plan.max_loads()));
  }

  template <class Ctx>
  [[nodiscard]] std::size_t reserved(const Ctx&) const noexcept {
    return k1;
  }

  template <class Ctx, class Pl>
  void retrieve(const Ctx& ctx, Pl& plan) const {
    if (!(budget_share >= 0.0 && budget_share <= 1.0))
      throw invalid_argument("HypothesisRetrieval: budget_share must be in [0, 1], got " +
                             std::to_string(budget_share));
    const std::size_t k = cap(plan);
    if (!ctx.input.highest_hypothesis() || k == 0) return;
    std::size_t got = 0, visited = 0;
    auto visit = [&](typename Ctx::id_type id, std::size_t) {
      if (ctx.memory.is_in(id, Place::ltm) && plan.retrieve(id)) {
        ++got;
        if (immunize_retrieved) plan.immunize(id);
      }
      return got < k && ++visited < max_visits && plan.loads_left() > 0;
    };
    ctx.graph().walk_neighborhood(*ctx.input.highest_hypothesis(), max_depth, LinkMask::time_only, visit);
    visited = 0;
    if (got < k && plan.loads_left() > 0)
      ctx.graph().walk_neighborhood(*ctx.input.highest_hypothesis(), max_depth, LinkMask::all, visit);
  }
};

// ---------------------------------------------------------------------------------------------
// The paper's parts (Algorithm 1)

/// Immunity of the k2 = floor(ratio * N) WM nodes nearest the new node v (paper Alg. 1 line 4,
/// U2): a walk from v over `links` by graph distance then newest first, through STM, up to
/// `max_depth` links (0 = automatic: stm_size + k2 + 1, enough to reach past the STM chain) and
/// at most `max_visits` visited nodes (0 = automatic: 16 (stm_size + k2) + 256), which bounds the
/// walk in dense maps. Reserves k2 WM slots. Cost: O(visited nodes and their links).
struct RecentImmunity {
  double ratio = 0.25;
  std::size_t max_depth = 0;
  LinkMask links = LinkMask::all;
  std::size_t max_visits = 0;

  [[nodiscard]] std::size_t k2(std::size_t capacity) const noexcept { return detail::share(ratio, capacity); }

  template <class Ctx>
  [[nodiscard]] std::size_t reserved(const Ctx& ctx) const noexcept {
    return k2(ctx.params().capacity);
  }

  template <class Ctx, class Pl>
  void immunize(const Ctx& ctx, Pl& plan) const {
    const std::size_t k = k2(ctx.params().capacity);
    if (k == 0) return;
    const std::size_t depth = max_depth != 0 ? max_depth : ctx.params().stm_size + k + 1;
    const std::size_t cap = max_visits != 0 ? max_visits : 16 * (ctx.params().stm_size + k) + 256;
    std::size_t got = 0, visited = 0;
    ctx.graph().walk_neighborhood(ctx.input.node(), depth, links, [&](typename Ctx::id_type id, std::size_t) {
      if (ctx.memory.is_in(id, Place::wm)) {
        plan.immunize(id);
        ++got;
      }
      return got < k && ++visited < cap;
    });
  }
};

/// Which LTM nodes of a ranked region RegionRetrieval loads first when the load budget is smaller
/// than the region (with enough budget both load the same nodes).
enum class RegionOrder : std::uint8_t {
  /// The paper's order: the region's LTM nodes oldest first. A small budget fills the region from
  /// its oldest end: a place entered from the other end is covered last.
  oldest_first,
  /// Even coverage: the region's WM and LTM nodes oldest first form a sequence of m positions,
  /// visited in van der Corput (bit-reversed) order 0, m/2, m/4, 3m/4, ...; each LTM node met is
  /// loaded. Any k loads of a region leave no gap longer than about m/k positions between loaded
  /// nodes, and the loads of later steps fill the gaps left (the order skips nodes already in WM).
  /// Needs no LTM scan, no descriptor and no position: only the region's member list.
  spread,
  /// Growth along the map from what WM already holds: a breadth-first walk over graph links (all
  /// kinds) restricted to the region, seeded with the highest hypothesis when it is a WM node of
  /// the region, then the region's other WM nodes oldest first, then its nodes loaded earlier in
  /// the step (the hypothesis' neighbours); each LTM node the walk reaches is loaded and extends
  /// the walk (links of a node by graph index, oldest first). So a small budget loads the region's
  /// places next to the ones already in WM — first those next to the matched place. The LTM nodes
  /// the walk does not reach follow in `spread` order (a region with nothing in WM starts there;
  /// the next step grows from what it loaded). Needs no LTM scan, no descriptor and no position:
  /// the region's member list and its members' links.
  linked,
};

[[nodiscard]] constexpr std::string_view to_string(RegionOrder o) noexcept {
  switch (o) {
    case RegionOrder::spread:
      return "spread";
    case RegionOrder::linked:
      return "linked";
    default:
      return "oldest-first";
  }
}
/// Every RegionOrder's name, in the enum's order.
[[nodiscard]] inline std::vector<std::string> region_order_names() {
  return {std::string(to_string(RegionOrder::oldest_first)), std::string(to_string(RegionOrder::spread)),
          std::string(to_string(RegionOrder::linked))};
}
/// Parses "oldest-first", "spread" or "linked"; throws invalid_argument otherwise.
[[nodiscard]] inline RegionOrder region_order_from_string(std::string_view s) {
  if (s == "oldest-first") return RegionOrder::oldest_first;
  if (s == "spread") return RegionOrder::spread;
  if (s == "linked") return RegionOrder::linked;
  throw invalid_argument("unknown region order '" + std::string(s) + "' (expected oldest-first, spread or linked)");
}

/// Region-ranked retrieval (paper Alg. 1 lines 5-9, U3): walks the step's regions by decreasing
/// smoothed score (ties: smaller id), counts each region's WM nodes, then its LTM nodes in
/// `order`, retrieving the LTM ones, until k3 nodes are counted or the loads reach
/// min(max_loads, the plan's loads_left()). k3 defaults to N − reserved() (= N − k1 − k2 in
/// RegionPolicy). STM nodes are not counted; unplaced nodes never retrieved. Loads carry over
/// across steps: a region that stays ranked keeps its loaded nodes in WM (RegionEviction takes the
/// least likely regions first), and the next step counts them and loads the next ones in order.
/// Cost: O(S + regions walked · log(regions walked) + retrieved · log W + WM nodes of the walked
/// regions) for oldest_first; spread adds O(|r|) per walked region r (its member list, bounded
/// by the clusterer's region size, not by the map), linked O(|r| + the links of r's members ·
/// log(degree)). Never a scan of LTM. Throws
/// invalid_argument for an order outside RegionOrder (plan unchanged).
struct RegionRetrieval {
  std::optional<std::size_t> k3;  ///< unset: N - plan.reserved()
  /// Most loads of this part in one step; 0 = uncapped (the paper's setting). The step's budget
  /// (MemoryParams::max_loads) applies as well.
  std::size_t max_loads = 0;
  RegionOrder order = RegionOrder::oldest_first;

  template <class Ctx, class Pl>
  void retrieve(const Ctx& ctx, Pl& plan) const {
    if (order != RegionOrder::oldest_first && order != RegionOrder::spread && order != RegionOrder::linked)
      throw invalid_argument("RegionRetrieval: order " + std::to_string(static_cast<int>(order)) +
                             " is not a RegionOrder");
    const std::size_t n = ctx.params().capacity;
    const std::size_t k = k3 ? *k3 : (n > plan.reserved() ? n - plan.reserved() : 0);
    const std::size_t limit = std::min(max_loads == 0 ? static_cast<std::size_t>(-1) : max_loads, plan.loads_left());
    if (limit == 0) return;
    std::size_t counted = 0, loaded = 0;
    using Id = typename Ctx::id_type;
    auto take = [&](Id id) {  // counts an LTM node, loading it; false: stop this region
      if (!plan.is_retrieved(id) && plan.retrieve(id)) ++loaded;
      ++counted;
      return counted < k && loaded < limit;
    };
    std::vector<Id> members, queue, links;
    // Walk the ranking in growing sorted prefixes (16, 32, ...): usually a few regions suffice.
    for (std::size_t m = 16, i = 0; counted < k && i < ctx.scored_regions(); m *= 2) {
      const auto top = ctx.ranked_top(m);
      for (; i < top.size(); ++i) {
        const ScoredRegion& s = top[i];
        if (counted >= k || loaded >= limit) return;
        if (s.region == no_region) continue;
        counted += std::min(ctx.memory.region_count(s.region, Place::wm), k - counted);
        if (counted >= k) return;
        if (order == RegionOrder::oldest_first)
          ctx.memory.for_each_in_region(s.region, Place::ltm, take);
        else if (order == RegionOrder::spread)
          spread_region(ctx, s.region, members, take);
        else
          linked_region(ctx, plan, s.region, members, queue, links, take);
      }
    }
  }

 private:
  // The region's WM and LTM nodes oldest first, into members.
  template <class Ctx, class Id>
  static void collect_members(const Ctx& ctx, RegionId r, std::vector<Id>& members) {
    members.clear();
    ctx.memory.for_each_member(r, [&](Id id, Place p) {
      if (p != Place::stm) members.push_back(id);
      return true;
    });
  }
  // members visited in bit-reversed order; take() on each LTM node `skip` does not reject until
  // take() returns false.
  template <class Ctx, class Id, class Skip, class Take>
  static void spread_walk(const Ctx& ctx, const std::vector<Id>& members, Skip&& skip, Take& take) {
    std::size_t bits = 0;
    while ((std::size_t{1} << bits) < members.size()) ++bits;
    for (std::size_t j = 0; j < (std::size_t{1} << bits); ++j) {
      std::size_t pos = 0;
      for (std::size_t b = 0; b < bits; ++b)
        if (j & (std::size_t{1} << b)) pos |= std::size_t{1} << (bits - 1 - b);
      if (pos >= members.size() || !ctx.memory.is_in(members[pos], Place::ltm) || skip(members[pos])) continue;
      if (!take(members[pos])) return;
    }
  }
  // The region's WM and LTM nodes oldest first, visited in bit-reversed order; take() on each LTM
  // node until it returns false.
  template <class Ctx, class Id, class Take>
  static void spread_region(const Ctx& ctx, RegionId r, std::vector<Id>& members, Take& take) {
    if (ctx.memory.region_count(r, Place::ltm) == 0) return;
    collect_members(ctx, r, members);
    const auto none = [](Id) { return false; };
    spread_walk(ctx, members, none, take);
  }
  // RegionOrder::linked: a breadth-first walk over the region's links from its WM nodes (the
  // hypothesis first) and its nodes loaded earlier in the step; take() on each LTM node reached,
  // which then extends the walk; the unreached LTM nodes in spread order. take() sees each LTM node
  // at most once (a node the plan holds is never taken again).
  template <class Ctx, class Pl, class Id, class Take>
  static void linked_region(const Ctx& ctx, const Pl& plan, RegionId r, std::vector<Id>& members,
                            std::vector<Id>& queue, std::vector<Id>& links, Take& take) {
    if (ctx.memory.region_count(r, Place::ltm) == 0) return;
    collect_members(ctx, r, members);
    queue.clear();
    const auto h = ctx.input.highest_hypothesis();
    const bool h_seed = h && ctx.memory.knows(*h) && ctx.memory.is_in(*h, Place::wm) && ctx.memory.region_of(*h) == r;
    if (h_seed) queue.push_back(*h);
    for (const Id id : members)
      if (ctx.memory.is_in(id, Place::wm) && !(h_seed && id == *h)) queue.push_back(id);
    for (const Id id : members)
      if (ctx.memory.is_in(id, Place::ltm) && plan.is_retrieved(id)) {
        queue.push_back(id);
        if (!take(id)) return;  // counted, as every order counts the nodes earlier parts loaded
      }
    for (std::size_t q = 0; q < queue.size(); ++q) {
      links.clear();
      for (const auto& nb : ctx.graph().neighbors(queue[q]))
        if (ctx.memory.knows(nb.id) && ctx.memory.region_of(nb.id) == r && ctx.memory.is_in(nb.id, Place::ltm) &&
            !plan.is_retrieved(nb.id))
          links.push_back(nb.id);
      std::sort(links.begin(), links.end(),
                [&](Id a, Id b) { return ctx.graph().index_of(a) < ctx.graph().index_of(b); });
      links.erase(std::unique(links.begin(), links.end()), links.end());
      for (const Id id : links) {
        if (plan.is_retrieved(id)) continue;  // a parallel link reached it already
        const bool more = take(id);
        if (!plan.is_retrieved(id) || !more) return;  // the budget is spent or k3 nodes are counted
        queue.push_back(id);
      }
    }
    const auto held = [&](Id id) { return plan.is_retrieved(id); };
    spread_walk(ctx, members, held, take);
  }
};

/// Region-ranked eviction (paper Alg. 1 lines 10-15): while |WM| > N, transfers a WM node of the
/// least likely region (lowest score, ties: larger id; unscored regions score 0; unplaced nodes
/// form the least likely region), oldest first, skipping immune and just-retrieved nodes.
/// Cost: O(R_wm log |WM| + transferred), R_wm = regions with WM nodes <= |WM|.
struct RegionEviction {
  template <class Ctx, class Pl>
  void evict(const Ctx& ctx, Pl& plan) const {
    if (plan.excess() == 0) return;
    std::vector<RegionId> regions;
    ctx.memory.for_each_wm_region([&](RegionId r) { regions.push_back(r); });
    std::sort(regions.begin(), regions.end(), [&](RegionId a, RegionId b) { return ctx.less_likely(a, b); });
    for (RegionId r : regions) {
      ctx.memory.for_each_in_region(r, Place::wm, [&](typename Ctx::id_type id) {
        plan.transfer(id);
        return plan.excess() > 0;
      });
      if (plan.excess() == 0) return;
    }
  }
};

// ---------------------------------------------------------------------------------------------
// RTAB-Map's parts (defaults of RTAB-Map's parameters)

/// RTAB-Map's transfer: when |WM| after retrieval exceeds N (Rtabmap/MemoryThr), transfers
/// (entered + retrieved) + `extra` (1) WM nodes by ascending (weight, WM-entry step, age) —
/// lowest weight, then the longest in WM (a node retrieved or refreshed this step counts as this
/// step's), then oldest — skipping immune and just-retrieved nodes (MemoryState::
/// for_each_wm_by_weight with the plan). Cost: O((transferred + skipped) · log W + refreshed).
struct WeightAgeEviction {
  std::size_t extra = 1;

  template <class Ctx, class Pl>
  void evict(const Ctx& ctx, Pl& plan) const {
    if (plan.wm_after() <= plan.capacity()) return;
    std::size_t count = (ctx.entered_wm ? 1u : 0u) + plan.retrieved_count() + extra;
    if (count == 0) return;
    ctx.memory.for_each_wm_by_weight(plan, [&](typename Ctx::id_type id) {
      if (plan.transfer(id)) --count;
      return count > 0;
    });
  }
};

/// Immunity of h and its time neighbours up to `max_depth` (17) links (RTAB-Map keeps the
/// hypothesis' neighbourhood in WM). Cost: O(max_depth) along time links.
struct HypothesisTimeImmunity {
  std::size_t max_depth = 17;

  template <class Ctx, class Pl>
  void immunize(const Ctx& ctx, Pl& plan) const {
    if (!ctx.input.highest_hypothesis()) return;
    plan.immunize(*ctx.input.highest_hypothesis());
    ctx.graph().walk_neighborhood(*ctx.input.highest_hypothesis(), max_depth, LinkMask::time_only,
                                  [&](typename Ctx::id_type id, std::size_t) {
                                    if (detail::tracked(ctx, id)) plan.immunize(id);
                                    return true;
                                  });
  }
};

/// Immunity of WM nodes within `radius` (RGBD/LocalRadius, 10 m) of the new node, nearest first
/// (ties: newest first), at most floor(ratio * |WM|) (RGBD/LocalImmunizationRatio, 0.25).
/// Cost: O(W log W) (WM is bounded by N; LTM is never scanned).
template <class Metric = Euclidean>
struct LocalImmunity {
  double radius = 10.0;
  double ratio = 0.25;
  Metric metric{};

  template <class Ctx, class Pl>
  void immunize(const Ctx& ctx, Pl& plan) const {
    const std::size_t cap = detail::share(ratio, ctx.memory.wm_size());
    if (cap == 0) return;
    using Id = typename Ctx::id_type;
    const auto& p = ctx.graph().position(ctx.input.node());
    const double r2 = radius * radius;
    std::vector<std::pair<double, Id>> near;
    ctx.memory.for_each_candidate([&](Id id) {
      const double d2 = squared_distance(metric, p, ctx.graph().position(id));
      if (d2 <= r2) near.emplace_back(d2, id);
    });
    sort_near(ctx, near);
    for (std::size_t i = 0; i < near.size() && i < cap; ++i) plan.immunize(near[i].second);
  }

  template <class Ctx, class V>
  static void sort_near(const Ctx& ctx, V& near) {
    std::sort(near.begin(), near.end(), [&](const auto& a, const auto& b) {
      if (a.first != b.first) return a.first < b.first;
      return ctx.graph().index_of(a.second) > ctx.graph().index_of(b.second);
    });
  }
};

/// A simplified recent-WM protection (ProximityPolicy; RtabmapPolicy uses RecentWmProtection):
/// after a loop closure, the WM nodes not older than the node that closed it are immune while
/// there are at least 1 and fewer than ratio * |WM| (not floored) of them, and none otherwise.
/// Cost: O(those nodes).
struct RecentWmImmunity {
  double ratio = 0.2;

  template <class Ctx, class Pl>
  void immunize(const Ctx& ctx, Pl& plan) const {
    const auto lc = ctx.memory.last_loop_closure();
    if (!lc) return;
    const double limit = ratio * static_cast<double>(ctx.memory.wm_size());
    std::size_t count = 0;
    ctx.memory.for_each_wm_since(*lc, [&](typename Ctx::id_type) {
      ++count;
      return static_cast<double>(count) < limit;
    });
    if (count == 0 || !(static_cast<double>(count) < limit)) return;
    ctx.memory.for_each_wm_since(*lc, [&](typename Ctx::id_type id) { plan.immunize(id); });
  }
};

/// Proximity retrieval (NOT RTAB-Map): up to `max_retrieved` LTM nodes within `radius` of the new
/// node's graph position, found through the memory's spatial grid over every tracked node, nearest
/// first (ties: newest first); they are immune. It retrieves LTM nodes near the robot's estimated
/// position, so it needs a global position estimate such as GNSS or a prior map: an LTM node
/// close in space is found even when no WM/STM node links to it, which RTAB-Map's local retrieval
/// (LocalRetrieval) cannot do. Cost O(nodes stored near the robot), never a scan of LTM. After
/// moving nodes (MapGraph::set_pose) call WorkingMemory::refresh_positions.
template <class Metric = Euclidean>
struct ProximityRetrieval {
  std::size_t max_retrieved = 2;
  double radius = 10.0;
  Metric metric{};
  static constexpr bool needs_spatial_index = true;

  template <class Ctx, class Pl>
  void retrieve(const Ctx& ctx, Pl& plan) const {
    if (max_retrieved == 0) return;
    using Id = typename Ctx::id_type;
    const auto& p = ctx.graph().position(ctx.input.node());
    const double r2 = radius * radius;
    std::vector<std::pair<double, Id>> near;
    ctx.memory.for_each_near(p, radius, [&](Id id) {
      if (ctx.memory.place_of(id) != Place::ltm || plan.is_retrieved(id)) return;
      const double d2 = squared_distance(metric, p, ctx.graph().position(id));
      if (d2 <= r2) near.emplace_back(d2, id);
    });
    LocalImmunity<Metric>::sort_near(ctx, near);
    for (std::size_t i = 0; i < near.size() && i < max_retrieved; ++i) {
      plan.retrieve(near[i].second);
      plan.immunize(near[i].second);
    }
  }
};

/// RTAB-Map's structural exclusions from transfer (Memory.cpp, Memory::getRemovableSignatures):
/// a WM node linked (any link kind) to any STM node is never transferred, nor the last
/// loop-closure node itself while it is in WM. Both are immune. Cost: O(links of the STM nodes).
struct StmNeighbourImmunity {
  template <class Ctx, class Pl>
  void immunize(const Ctx& ctx, Pl& plan) const {
    using Id = typename Ctx::id_type;
    if (const auto lc = ctx.memory.last_loop_closure(); lc && ctx.memory.is_in(*lc, Place::wm)) plan.immunize(*lc);
    // Oldest first, whatever order the graph stores its links in (a loaded graph may store them
    // in another order than the one that was saved): the decision must not depend on it.
    std::vector<Id> linked;
    ctx.memory.for_each_stm([&](Id s) {
      for (const auto& nb : ctx.graph().neighbors(s))
        if (ctx.memory.is_in(nb.id, Place::wm)) linked.push_back(nb.id);
    });
    std::sort(linked.begin(), linked.end(),
              [&](Id a, Id b) { return ctx.graph().index_of(a) < ctx.graph().index_of(b); });
    linked.erase(std::unique(linked.begin(), linked.end()), linked.end());
    for (const Id id : linked) plan.immunize(id);
  }
};

/// RTAB-Map's recent-WM rule as RTAB-Map applies it (Mem/RecentWmRatio, 0.2; Memory.cpp,
/// Memory::getRemovableSignatures). Let lc be the last loop-closure node, off while there is none
/// or it is in STM; count = the WM nodes from lc on (lc included, "recent" by age, i.e. creation
/// order); max = floor(ratio · (|WM| + retrieved this step)). When 1 < count < max, every WM node
/// newer than lc is immune. When count >= max the protection is trimmed, not dropped: in transfer
/// order (weight, age), the first count − max + 1 recent nodes not otherwise protected stay
/// transferable and the rest are immune, so that max − 1 recent nodes (lc included) stay. (lc
/// itself: StmNeighbourImmunity.) Cost: O(recent nodes) when fully on, else O(W).
struct RecentWmProtection {
  double ratio = 0.2;

  template <class Ctx, class Pl>
  void immunize(const Ctx& ctx, Pl& plan) const {
    using Id = typename Ctx::id_type;
    const auto lc = ctx.memory.last_loop_closure();
    if (!lc || ctx.memory.is_in(*lc, Place::stm)) return;
    const auto lci = ctx.graph().index_of(*lc);
    const std::size_t max = detail::share(ratio, ctx.memory.wm_size() + plan.retrieved_count());
    std::size_t count = 0;
    ctx.memory.for_each_wm_since(*lc, [&](Id) { ++count; });
    if (count <= 1) return;
    if (count < max) {
      ctx.memory.for_each_wm_since(*lc, [&](Id id) {
        if (ctx.graph().index_of(id) > lci) plan.immunize(id);
      });
      return;
    }
    std::size_t go = count - max + 1;
    ctx.memory.for_each_wm_by_weight(plan, [&](Id id) {
      if (ctx.graph().index_of(id) <= lci) return;
      if (go > 0) {
        if (!plan.is_immune(id) && !plan.is_retrieved(id)) --go;
        return;
      }
      plan.immunize(id);
    });
  }
};

/// RTAB-Map's local retrieval (RGBD/MaxLocalRetrieved, 2; RGBD/LocalRadius, 10 m; Rtabmap.cpp,
/// Rtabmap::process, block "RETRIEVAL 2/3"). Seeds: the WM and STM nodes (never LTM) within
/// `radius` of the new node's graph position, the new node excluded, nearest first (ties: newest
/// first). For each seed, its graph neighbours over every link kind, highest id first (RTAB-Map
/// scans the links in reverse key order): each LTM neighbour not yet queued nor retrieved is
/// queued, until `max_retrieved`. If fewer were queued, one database step: for each queued node in
/// order (the list grows as it goes), its LTM neighbours highest id first, until `max_retrieved`.
/// Queued nodes are retrieved and immune; every WM seed gets this step's age (Plan::refresh, as
/// RTAB-Map's Memory::updateAge at the end of the block). An LTM node close in space but not linked to a WM/STM
/// node within the radius is out of reach (ProximityRetrieval reaches it, with a global position
/// estimate). No spatial index. Cost: O((W + stm_size) + seeds · log seeds + the links of the
/// seeds and of the queued nodes).
template <class Metric = Euclidean>
struct LocalRetrieval {
  std::size_t max_retrieved = 2;
  double radius = 10.0;
  Metric metric{};

  template <class Ctx, class Pl>
  void retrieve(const Ctx& ctx, Pl& plan) const {
    if (max_retrieved == 0) return;
    using Id = typename Ctx::id_type;
    const Id v = ctx.input.node();
    const auto& p = ctx.graph().position(v);
    const double r2 = radius * radius;
    std::vector<std::pair<double, Id>> seeds;
    auto consider = [&](Id id) {
      if (id == v) return;
      const double d2 = squared_distance(metric, p, ctx.graph().position(id));
      if (d2 <= r2) seeds.emplace_back(d2, id);
    };
    ctx.memory.for_each_candidate(consider);
    ctx.memory.for_each_stm(consider);
    LocalImmunity<Metric>::sort_near(ctx, seeds);

    std::vector<Id> queued;
    std::vector<Id> links;
    // Queues the LTM neighbours of `from`, highest id first, until the cap.
    auto queue_ltm_neighbours = [&](Id from) {
      links.clear();
      for (const auto& nb : ctx.graph().neighbors(from))
        if (ctx.memory.is_in(nb.id, Place::ltm)) links.push_back(nb.id);
      std::sort(links.begin(), links.end(), [](Id a, Id b) { return a > b; });
      for (Id id : links) {
        if (queued.size() >= max_retrieved) return;
        if (plan.is_retrieved(id) || std::find(queued.begin(), queued.end(), id) != queued.end()) continue;
        queued.push_back(id);
      }
    };
    for (const auto& s : seeds) {
      if (queued.size() >= max_retrieved) break;
      queue_ltm_neighbours(s.second);
    }
    for (std::size_t k = 0; k < queued.size() && queued.size() < max_retrieved; ++k) queue_ltm_neighbours(queued[k]);
    for (Id id : queued) {
      plan.retrieve(id);
      plan.immunize(id);
    }
    // Memory::updateAge on every seed: the local map's WM nodes become the youngest.
    for (const auto& s : seeds)
      if (ctx.memory.is_in(s.second, Place::wm)) plan.refresh(s.second);
  }
};

namespace detail {
using check_graph = MapGraph<PoseNode2d>;
}
static_assert(WMPart<HypothesisRetrieval, detail::check_graph>);
static_assert(WMPart<RecentImmunity, detail::check_graph>);
static_assert(WMPart<RegionRetrieval, detail::check_graph>);
static_assert(WMPart<RegionEviction, detail::check_graph>);
static_assert(WMPart<WeightAgeEviction, detail::check_graph>);
static_assert(WMPart<HypothesisTimeImmunity, detail::check_graph>);
static_assert(WMPart<LocalImmunity<>, detail::check_graph>);
static_assert(WMPart<RecentWmImmunity, detail::check_graph>);
static_assert(WMPart<ProximityRetrieval<>, detail::check_graph>);
static_assert(WMPart<LocalRetrieval<>, detail::check_graph>);
static_assert(WMPart<StmNeighbourImmunity, detail::check_graph>);
static_assert(WMPart<RecentWmProtection, detail::check_graph>);

/// The paper's Algorithm 1: U1 (k1 = 2 around h), U2 (k2 = 25 % of N around v), U3 (region-ranked
/// retrieval of k3 = N − k1 − k2), region-ranked eviction.
using RegionPolicy = WMPolicy<HypothesisRetrieval, RecentImmunity, RegionRetrieval, RegionEviction>;
/// The RTAB-Map baseline with its default parameters. Local ids are retrieved before the
/// hypothesis' neighbours, as RTAB-Map loads them (Rtabmap::process, "RETRIEVAL 3/3").
using RtabmapPolicy = WMPolicy<LocalRetrieval<>, HypothesisRetrieval, HypothesisTimeImmunity, LocalImmunity<>,
                               StmNeighbourImmunity, RecentWmProtection, WeightAgeEviction>;
/// RtabmapPolicy's rules with proximity retrieval (LTM nodes near the robot's estimated position,
/// found through a spatial grid: needs a global position estimate such as GNSS or a prior map;
/// not RTAB-Map). It is the composition RtabmapPolicy had before LocalRetrieval followed
/// RTAB-Map: its decisions equal that composition's, bit for bit (both rank transfers by the step
/// a node entered WM).
using ProximityPolicy = WMPolicy<HypothesisRetrieval, ProximityRetrieval<>, HypothesisTimeImmunity, LocalImmunity<>,
                                 RecentWmImmunity, WeightAgeEviction>;
/// Nothing ever leaves WM: the recall and cost ceiling.
using UnboundedPolicy = WMPolicy<>;

static_assert(MemoryPolicy<RegionPolicy, detail::check_graph> && MemoryPolicy<RtabmapPolicy, detail::check_graph> &&
              MemoryPolicy<ProximityPolicy, detail::check_graph> && MemoryPolicy<UnboundedPolicy, detail::check_graph>);
static_assert(!RegionPolicy::needs_spatial_index && !RtabmapPolicy::needs_spatial_index &&
              ProximityPolicy::needs_spatial_index);

}  // namespace memory
REGIONMEM_END_NAMESPACE
