// SPDX-License-Identifier: BSD-3-Clause
// Conformance suite of the WMPart concept: the same laws, run over every part shipped in
// memory/policies.hpp and over a deliberately minimal host-written part. For each part P the
// policy WMPolicy<P, RegionEviction> (the part alone plus the shipped region-ranked eviction) is
// stepped over random small maps and random step sequences (RapidCheck); after every step:
//   - P models WMPart (compile time);
//   - |WM| <= capacity, unless every WM node left is protected this step (immune or retrieved);
//   - STM is never touched: no STM node (nor the new node) is retrieved, transferred or immune,
//     and STM afterwards is STM before, minus the node that entered WM, plus the new node;
//   - only LTM nodes are retrieved, only WM nodes (or the node entering WM) are transferred;
//   - no immune or just-retrieved node is transferred;
//   - determinism: a twin memory fed the same input decides the same and ends in the same state.
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <algorithm>
#include <map>
#include <optional>
#include <string>
#include <type_traits>
#include <variant>
#include <vector>

#include "regionmem/memory/policies.hpp"
#include "regionmem/memory/registry.hpp"

using namespace regionmem;
using namespace regionmem::memory;
using Graph = MapGraph<PoseNode2d>;
using Id = std::int64_t;
using Ids = std::vector<Id>;

namespace {

/// The smallest useful host part: one hook, protecting the oldest WM node.
struct OldestImmunity {
  template <class Ctx, class Pl>
  void immunize(const Ctx& ctx, Pl& plan) const {
    ctx.memory.for_each_candidate([&](Id id) {
      plan.immunize(id);
      return false;
    });
  }
};

// Non-models are rejected (tests/compile_fail/wm_part.cpp shows the error a policy gives).
struct NoHooks {
  int x = 0;
};
struct WrongSignature {
  void evict(int) const {}
};
struct NotCopyable {
  NotCopyable() = default;
  NotCopyable(const NotCopyable&) = delete;
  template <class Ctx, class Pl>
  void evict(const Ctx&, Pl&) const {}
};
static_assert(!WMPart<NoHooks, Graph>);
static_assert(!WMPart<WrongSignature, Graph>);
static_assert(!WMPart<NotCopyable, Graph>);

template <class Part>
using PartPolicy = WMPolicy<Part, RegionEviction>;

bool contains(const Ids& v, Id x) { return std::find(v.begin(), v.end(), x) != v.end(); }

/// Runs one random session with WMPolicy<Part, RegionEviction>, checking the laws after each step.
template <class Part>
void check_laws() {
  static_assert(WMPart<Part, Graph>);
  const MemoryParams params{*rc::gen::inRange<std::size_t>(1, 7), *rc::gen::inRange<std::size_t>(0, 4), 5.0};
  Graph g;
  WorkingMemory<Graph, PartPolicy<Part>> m(g, params), twin(g, params);
  const int steps = *rc::gen::inRange(1, 40);
  std::size_t retrieved = 0, transferred = 0;
  Eigen::Vector2d pos(0, 0);
  for (int k = 0; k < steps; ++k) {
    const Id id = 100 + 3 * k;
    pos += Eigen::Vector2d(*rc::gen::inRange(-4, 5), *rc::gen::inRange(-4, 5));
    PoseNode2d node;
    node.id = id;
    node.position = pos;
    node.stamp = k;
    g.add_node(node);
    if (k > 0) {
      if (*rc::gen::inRange(0, 10) < 9) g.add_link(id - 3, id, LinkKind::odometry);
      if (*rc::gen::inRange(0, 4) == 0) {
        const Id other = 100 + 3 * *rc::gen::inRange(0, k);
        if (other != id - 3) g.add_link(other, id, *rc::gen::element(LinkKind::proximity, LinkKind::loop_closure));
      }
    }
    RegionChanges<Id> ch;
    if (*rc::gen::inRange(0, 10) < 8) ch.assigned.push_back({id, *rc::gen::inRange<RegionId>(0, 4)});
    if (k > 0 && *rc::gen::inRange(0, 4) == 0) {
      const Id moved = 100 + 3 * *rc::gen::inRange(0, k);
      const RegionId from = m.region_of(moved);
      const RegionId to = *rc::gen::inRange<RegionId>(0, 4);
      if (from != no_region && from != to) ch.moved.push_back({moved, from, to});
    }
    std::vector<ScoredRegion> scores;
    for (RegionId r = 0; r < 4; ++r)
      if (*rc::gen::inRange(0, 2) == 0) scores.push_back({r, 0.25f * static_cast<float>(*rc::gen::inRange(0, 5))});
    std::optional<Id> h;
    const Ids wm_before = m.candidates();
    if (!wm_before.empty() && *rc::gen::inRange(0, 10) < 7) h = *rc::gen::elementOf(wm_before);
    const bool lc = h && *rc::gen::inRange(0, 5) == 0;

    std::map<Id, Place> before;
    const auto snap = m.snapshot();
    for (const auto& n : snap.nodes) before[n.id] = n.place;
    const Ids stm_before = m.stm_nodes();

    const auto in = StepInput<Id>(id, ch).with_hypothesis(h).with_scores(scores).with_loop_closure(lc);
    const auto d = m.step(in);
    const auto d2 = twin.step(in);

    // Determinism.
    RC_ASSERT(d.retrieved == d2.retrieved);
    RC_ASSERT(d.transferred == d2.transferred);
    RC_ASSERT(d.immune == d2.immune);
    RC_ASSERT(d.entered_wm == d2.entered_wm);
    RC_ASSERT(m.snapshot() == twin.snapshot());
    // STM untouched: STM before plus the new node, minus its oldest node if that entered WM
    // (with stm_size 0 the new node itself enters WM). RC_ASSERT does not short-circuit &&.
    Ids stm_want = stm_before;
    stm_want.push_back(id);
    if (d.entered_wm) {
      RC_ASSERT(stm_want.front() == *d.entered_wm);
      stm_want.erase(stm_want.begin());
    }
    RC_ASSERT(m.stm_nodes() == stm_want);
    for (const Ids* list : {&d.retrieved, &d.transferred, &d.immune})
      for (Id x : *list) RC_ASSERT(!contains(stm_want, x));
    // Retrievals only from LTM; transfers only from WM (or the node entering WM now), never of a
    // protected node.
    for (Id x : d.retrieved) {
      RC_ASSERT(before.count(x) == 1u);
      RC_ASSERT(before[x] == Place::ltm);
      RC_ASSERT(m.place_of(x) == Place::wm);
    }
    for (Id x : d.transferred) {
      const bool was_wm = before.count(x) == 1 && before[x] == Place::wm;
      RC_ASSERT(was_wm || d.entered_wm == std::optional<Id>(x));
      RC_ASSERT(!contains(d.immune, x));
      RC_ASSERT(!contains(d.retrieved, x));
      RC_ASSERT(m.place_of(x) == Place::ltm);
    }
    // Capacity: over N only when every WM node left is protected this step.
    if (m.wm_size() > params.capacity)
      for (Id x : m.candidates()) {
        const bool protected_now = contains(d.immune, x) || contains(d.retrieved, x);
        RC_ASSERT(protected_now);
      }
    RC_ASSERT(m.size() == static_cast<std::size_t>(k) + 1);  // every node in exactly one place
    retrieved += d.retrieved.size();
    transferred += d.transferred.size();
  }
  RC_CLASSIFY(retrieved > 0, "retrieves");
  RC_CLASSIFY(transferred > 0, "transfers");
}

}  // namespace

TEMPLATE_TEST_CASE("WMPart laws hold for every shipped part and a host part", "[memory][parts]", HypothesisRetrieval,
                   RecentImmunity, RegionRetrieval, RegionEviction, WeightAgeEviction, HypothesisTimeImmunity,
                   LocalImmunity<>, RecentWmImmunity, ProximityRetrieval<>, LocalRetrieval<>, StmNeighbourImmunity, RecentWmProtection,
                   OldestImmunity) {
  rc::prop("capacity, STM untouched, legal moves, protection, determinism", [] { check_laws<TestType>(); });
}

namespace {

/// RtabmapPolicy's local retrieval as it was before it followed RTAB-Map (copied verbatim, the
/// old composition spelled out): LTM nodes within `radius` of the new node through the spatial
/// grid, nearest first (ties: newest first), retrieved and immune.
struct OldLocalRetrieval {
  std::size_t max_retrieved = 2;
  double radius = 10.0;
  Euclidean metric{};
  static constexpr bool needs_spatial_index = true;

  template <class Ctx, class Pl>
  void retrieve(const Ctx& ctx, Pl& plan) const {
    if (max_retrieved == 0) return;
    const auto& p = ctx.graph().position(ctx.input.node());
    const double r2 = radius * radius;
    std::vector<std::pair<double, Id>> near;
    ctx.memory.for_each_near(p, radius, [&](Id id) {
      if (ctx.memory.place_of(id) != Place::ltm || plan.is_retrieved(id)) return;
      const double d2 = squared_distance(metric, p, ctx.graph().position(id));
      if (d2 <= r2) near.emplace_back(d2, id);
    });
    std::sort(near.begin(), near.end(), [&](const auto& a, const auto& b) {
      if (a.first != b.first) return a.first < b.first;
      return ctx.graph().index_of(a.second) > ctx.graph().index_of(b.second);
    });
    for (std::size_t i = 0; i < near.size() && i < max_retrieved; ++i) {
      plan.retrieve(near[i].second);
      plan.immunize(near[i].second);
    }
  }
};
using OldRtabmapPolicy = WMPolicy<HypothesisRetrieval, OldLocalRetrieval, HypothesisTimeImmunity, LocalImmunity<>,
                                  RecentWmImmunity, WeightAgeEviction>;

/// A random small map grown node by node (odometry + random loop / proximity links), stepped
/// through two memories with policies A and B; `check(d_a, d_b, m_a, m_b)` after each step.
template <class A, class B, class Check>
void twin_session(Check&& check) {
  const MemoryParams params{*rc::gen::inRange<std::size_t>(1, 9), *rc::gen::inRange<std::size_t>(0, 4), 5.0};
  Graph g;
  WorkingMemory<Graph, A> a(g, params);
  WorkingMemory<Graph, B> b(g, params);
  const int steps = *rc::gen::inRange(1, 50);
  Eigen::Vector2d pos(0, 0);
  for (int k = 0; k < steps; ++k) {
    const Id id = 100 + 3 * k;
    pos += Eigen::Vector2d(*rc::gen::inRange(-6, 7), *rc::gen::inRange(-6, 7));
    PoseNode2d node;
    node.id = id;
    node.position = pos;
    node.stamp = k;
    g.add_node(node);
    if (k > 0) {
      if (*rc::gen::inRange(0, 10) < 9) g.add_link(id - 3, id, LinkKind::odometry);
      if (*rc::gen::inRange(0, 3) == 0) {
        const Id other = 100 + 3 * *rc::gen::inRange(0, k);
        if (other != id - 3) g.add_link(other, id, *rc::gen::element(LinkKind::proximity, LinkKind::loop_closure));
      }
    }
    std::optional<Id> h;
    const Ids wm = a.candidates();
    if (!wm.empty() && *rc::gen::inRange(0, 10) < 7) h = *rc::gen::elementOf(wm);
    const bool lc = h && *rc::gen::inRange(0, 4) == 0;
    if (!wm.empty() && *rc::gen::inRange(0, 5) == 0) {
      const Id w = *rc::gen::elementOf(wm);
      const int weight = *rc::gen::inRange(0, 4);
      a.set_weight(w, weight);
      b.set_weight(w, weight);
    }
    const auto in = StepInput<Id>(id).with_hypothesis(h).with_loop_closure(lc);
    const auto da = a.step(in);
    const auto db = b.step(in);
    check(da, db, a, b);
  }
}

}  // namespace

TEST_CASE("ProximityPolicy decides exactly as the old RtabmapPolicy composition", "[memory][parts][rtabmap]") {
  rc::prop("same decisions, same state", [] {
    twin_session<OldRtabmapPolicy, ProximityPolicy>([](const auto& da, const auto& db, const auto& a, const auto& b) {
      RC_ASSERT(da.retrieved == db.retrieved);
      RC_ASSERT(da.transferred == db.transferred);
      RC_ASSERT(da.immune == db.immune);
      RC_ASSERT(da.entered_wm == db.entered_wm);
      RC_ASSERT(a.snapshot() == b.snapshot());
    });
  });
}

TEST_CASE("LocalRetrieval reaches only LTM nodes linked to the WM/STM nodes near the robot", "[memory][parts][rtabmap]") {
  rc::prop("linked to a seed (or through queued nodes), at most max_retrieved", [] {
    const std::size_t max_retrieved = *rc::gen::inRange<std::size_t>(0, 5);
    const double radius = *rc::gen::element(5.0, 10.0, 20.0);
    const MemoryParams params{*rc::gen::inRange<std::size_t>(1, 7), *rc::gen::inRange<std::size_t>(0, 4), 5.0};
    Graph g;
    WorkingMemory<Graph, WMPolicy<LocalRetrieval<>, WeightAgeEviction>> m(g, params);
    m.policy.part<LocalRetrieval<>>().max_retrieved = max_retrieved;
    m.policy.part<LocalRetrieval<>>().radius = radius;
    const int steps = *rc::gen::inRange(1, 50);
    std::size_t got = 0;
    for (int k = 0; k < steps; ++k) {
      const Id id = 100 + 3 * k;
      PoseNode2d node;
      node.id = id;
      // Random places: revisits happen, and LTM nodes lie near the robot unlinked.
      node.position = Eigen::Vector2d(*rc::gen::inRange(0, 40), *rc::gen::inRange(0, 40));
      node.stamp = k;
      g.add_node(node);
      if (k > 0) {
        g.add_link(id - 3, id, LinkKind::odometry);
        for (int e = *rc::gen::inRange(0, 3); e > 0; --e) {
          const Id a = 100 + 3 * *rc::gen::inRange(0, k + 1), b = 100 + 3 * *rc::gen::inRange(0, k + 1);
          if (a != b) g.add_link(a, b, *rc::gen::element(LinkKind::proximity, LinkKind::loop_closure));
        }
      }
      Ids seeds;  // WM and STM nodes (before the step) within the radius, the new node excluded
      const auto near = [&](Id x) { return (g.position(x) - g.position(id)).squaredNorm() <= radius * radius; };
      for (Id x : m.candidates())
        if (near(x)) seeds.push_back(x);
      for (Id x : m.stm_nodes())
        if (near(x)) seeds.push_back(x);
      const auto snap = m.snapshot();
      std::map<Id, Place> before;
      for (const auto& n : snap.nodes) before[n.id] = n.place;
      const std::uint64_t clock = m.state().clock();
      std::map<Id, std::uint64_t> stamp_before;
      for (Id x : m.candidates()) stamp_before[x] = m.state().entered_wm_at(x);
      const auto d = m.step(StepInput<Id>(id));
      RC_ASSERT(d.retrieved.size() <= max_retrieved);
      // Ages: a WM seed (Memory::updateAge), a node entering or coming back carries this step;
      // every other WM node keeps its stamp.
      for (Id x : m.candidates()) {
        const bool fresh = (max_retrieved > 0 && contains(seeds, x) && stamp_before.count(x) == 1u) ||
                           d.entered_wm == std::optional<Id>(x) || contains(d.retrieved, x);
        RC_ASSERT(m.state().entered_wm_at(x) == (fresh ? clock : stamp_before.at(x)));
      }
      std::map<Id, int> depth;  // 1: linked to a seed; 1 + j: through a queued node of depth j
      for (Id x : d.retrieved) {
        RC_ASSERT(before.count(x) == 1u);
        RC_ASSERT(before[x] == Place::ltm);
        RC_ASSERT(contains(d.immune, x));
        int dx = 0;
        for (Id s : seeds)
          if (g.linked(s, x)) dx = 1;
        if (dx == 0)
          for (const auto& [q, dq] : depth)
            if (g.linked(q, x) && (dx == 0 || dq + 1 < dx)) dx = dq + 1;
        RC_ASSERT(dx > 0);
        if (max_retrieved <= 2) RC_ASSERT(dx <= 2);  // directly, or through one queued LTM node
        depth[x] = dx;
      }
      got += d.retrieved.size();
    }
    RC_CLASSIFY(got > 0, "retrieves");
  });
}

TEST_CASE("The policy registry names every shipped composition once and dispatches by name", "[memory][registry]") {
  using memory::policy_name;
  const auto names = memory::policy_names();
  REQUIRE(names == std::vector<std::string>{"region", "rtabmap", "proximity", "unbounded"});
  CHECK(policy_name<RegionPolicy>() == "region");
  CHECK(policy_name<RtabmapPolicy>() == "rtabmap");
  CHECK(policy_name<ProximityPolicy>() == "proximity");
  CHECK(policy_name<UnboundedPolicy>() == "unbounded");
  std::map<std::string, int> hits;
  for (const auto& n : names)
    memory::with_policy(n, [&](auto t) {
      using P = typename decltype(t)::type;
      ++hits[std::string(policy_name<P>())];
    });
  for (const auto& n : names) CHECK(hits[n] == 1);
  CHECK(memory::policy_index("unbounded") == 3);
  CHECK(memory::is_policy_name("rtabmap"));
  CHECK_FALSE(memory::is_policy_name("lru"));
  bool called = false;
  CHECK_THROWS_WITH(memory::with_policy("lru", [&](auto) { called = true; }),
                    "unknown policy 'lru' (expected region, rtabmap, proximity or unbounded)");
  CHECK_FALSE(called);
  using V = memory::variant_over_policies<std::type_identity_t>;
  STATIC_REQUIRE(std::is_same_v<V, std::variant<RegionPolicy, RtabmapPolicy, ProximityPolicy, UnboundedPolicy>>);
}
