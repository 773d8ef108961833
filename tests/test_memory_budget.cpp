// SPDX-License-Identifier: BSD-3-Clause
// The per-step LTM load budget (MemoryParams::max_loads, RegionRetrieval::max_loads) and the
// order of region retrieval under it:
//   - every shipped policy (RegionPolicy in every order, RtabmapPolicy, ProximityPolicy,
//     UnboundedPolicy), stepped over random small maps (RapidCheck), never loads more than the
//     budget in a step, RegionRetrieval never more than its own cap, and the memory's invariants
//     hold after every step (one place per node, STM untouched, legal and unprotected moves);
//   - a budget no step can reach decides exactly as the uncapped setting;
//   - every order visits the predicted region only: the graph lookups of a step are the same
//     whether LTM holds 2 000 or 40 000 other nodes (no LTM scan), and a region that stays
//     predicted fills in over steps;
//   - the spread order covers a region evenly: its first loads are spread over the region's age;
//     the linked order grows along the region's links from what WM holds, the hypothesis first;
//   - the budget's JSON key: written only when set, absent = uncapped, a bad value refused.
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <algorithm>
#include <map>
#include <optional>
#include <vector>

#include "regionmem/io/memory_json.hpp"
#include "regionmem/memory/policies.hpp"

using namespace regionmem;
using namespace regionmem::memory;
using Graph = MapGraph<PoseNode2d>;
using Id = std::int64_t;
using Ids = std::vector<Id>;

namespace {

bool contains(const Ids& v, Id x) { return std::find(v.begin(), v.end(), x) != v.end(); }

/// Sets RegionRetrieval's order and cap when the policy has that part.
template <class Policy>
void configure(Policy& p, RegionOrder order, std::size_t part_cap) {
  if constexpr (std::is_same_v<Policy, RegionPolicy>) {
    p.template part<RegionRetrieval>().order = order;
    p.template part<RegionRetrieval>().max_loads = part_cap;
  }
}

/// One random session of Policy under a random budget; checks the laws after every step. A twin
/// memory with the budget above anything a step can load must decide the same as the uncapped.
template <class Policy>
void check_budget(RegionOrder order) {
  MemoryParams params{*rc::gen::inRange<std::size_t>(1, 9), *rc::gen::inRange<std::size_t>(0, 4), 5.0};
  MemoryParams uncapped = params;
  MemoryParams high = params;
  params.max_loads = *rc::gen::inRange<std::size_t>(1, 5);
  high.max_loads = 1000;  // more nodes than a session has: never binding
  const std::size_t part_cap = *rc::gen::inRange<std::size_t>(0, 4);
  Policy policy;
  configure(policy, order, part_cap);
  Graph g;
  WorkingMemory<Graph, Policy> m(g, params, policy), free(g, uncapped, policy), twin(g, high, policy);
  const int steps = *rc::gen::inRange(1, 45);
  std::size_t capped_steps = 0;
  Eigen::Vector2d pos(0, 0);
  for (int k = 0; k < steps; ++k) {
    const Id id = 100 + 3 * k;
    pos += Eigen::Vector2d(*rc::gen::inRange(-5, 6), *rc::gen::inRange(-5, 6));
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
    // The same regions for the three memories: assign the new node; no moves (the memories'
    // regions would then differ only through moves, which the parts' laws cover elsewhere).
    RegionChanges<Id> ch;
    if (*rc::gen::inRange(0, 10) < 9) ch.assigned.push_back({id, *rc::gen::inRange<RegionId>(0, 3)});
    std::vector<ScoredRegion> scores;
    for (RegionId r = 0; r < 3; ++r)
      if (*rc::gen::inRange(0, 3) != 0) scores.push_back({r, 0.25f * static_cast<float>(*rc::gen::inRange(0, 5))});
    std::optional<Id> h, h_free;
    const Ids wm_before = m.candidates();
    if (!wm_before.empty() && *rc::gen::inRange(0, 10) < 7) h = *rc::gen::elementOf(wm_before);
    const Ids wm_free = free.candidates();
    if (!wm_free.empty()) h_free = wm_free[static_cast<std::size_t>(k) % wm_free.size()];
    const bool lc = h && *rc::gen::inRange(0, 5) == 0;

    std::map<Id, Place> before;
    for (const auto& n : m.snapshot().nodes) before[n.id] = n.place;
    const Ids stm_before = m.stm_nodes();
    const auto d = m.step(StepInput<Id>(id, ch).with_hypothesis(h).with_scores(scores).with_loop_closure(lc));

    // The budget: at most max_loads loads in the step.
    RC_ASSERT(d.retrieved.size() <= params.max_loads);
    capped_steps += d.retrieved.size() == params.max_loads;
    // Invariants: STM untouched, loads only from LTM, transfers only from WM and never protected.
    Ids stm_want = stm_before;
    stm_want.push_back(id);
    if (d.entered_wm) stm_want.erase(stm_want.begin());
    RC_ASSERT(m.stm_nodes() == stm_want);
    for (Id x : d.retrieved) {
      RC_ASSERT(before.count(x) == 1u);
      RC_ASSERT(before[x] == Place::ltm);
      RC_ASSERT(m.place_of(x) == Place::wm);
      RC_ASSERT(!contains(stm_want, x));
    }
    for (Id x : d.transferred) {
      const bool was_wm = before.count(x) == 1 && before[x] == Place::wm;
      RC_ASSERT(was_wm || d.entered_wm == std::optional<Id>(x));
      RC_ASSERT(!contains(d.immune, x));
      RC_ASSERT(!contains(d.retrieved, x));
      RC_ASSERT(m.place_of(x) == Place::ltm);
    }
    // Region-ranked eviction meets the capacity unless every WM node left is protected (RTAB-Map's
    // transfer moves a fixed count per step; unbounded memory moves nothing).
    if constexpr (std::is_same_v<Policy, RegionPolicy>) {
      if (m.wm_size() > params.capacity)
        for (Id x : m.candidates()) RC_ASSERT(contains(d.immune, x) || contains(d.retrieved, x));
    }
    if constexpr (std::is_same_v<Policy, UnboundedPolicy>) RC_ASSERT(d.retrieved.empty() && d.transferred.empty());
    RC_ASSERT(m.size() == static_cast<std::size_t>(k) + 1);
    RC_ASSERT(m.wm_size() + m.stm_size() + m.ltm_size() == m.size());

    // A budget no step reaches decides as the uncapped setting (same input for both).
    const auto in_free = StepInput<Id>(id, ch).with_hypothesis(h_free).with_scores(scores);
    const auto df = free.step(in_free);
    const auto dt = twin.step(in_free);
    RC_ASSERT(df == dt);
    RC_ASSERT(free.snapshot().nodes == twin.snapshot().nodes);
  }
  RC_CLASSIFY(capped_steps > 0, "budget reached");
}

}  // namespace

TEMPLATE_TEST_CASE("load budget: no shipped policy loads more than max_loads in a step", "[memory][budget]",
                   RegionPolicy, RtabmapPolicy, ProximityPolicy, UnboundedPolicy) {
  rc::prop("cap, invariants, uncapped = unreachable cap", [] { check_budget<TestType>(RegionOrder::oldest_first); });
}

TEST_CASE("load budget: RegionPolicy in the spread and linked orders keeps the budget and the invariants",
          "[memory][budget]") {
  rc::prop("spread", [] { check_budget<RegionPolicy>(RegionOrder::spread); });
  rc::prop("linked", [] { check_budget<RegionPolicy>(RegionOrder::linked); });
}

namespace {

/// A MapGraph that counts the memory's node lookups (id_at, index_of, position): every node a
/// step visits costs at least one of them.
struct CountingGraph : Graph {
  mutable std::size_t lookups = 0;
  [[nodiscard]] Id id_at(index_type i) const {
    ++lookups;
    return Graph::id_at(i);
  }
  [[nodiscard]] index_type index_of(Id id) const {
    ++lookups;
    return Graph::index_of(id);
  }
  [[nodiscard]] const auto& position(Id id) const {
    ++lookups;
    return Graph::position(id);
  }
};
static_assert(MemoryGraph<CountingGraph>);

using RetrievalOnly = WMPolicy<RegionRetrieval>;

/// A memory over `other` LTM nodes in regions of 30 (ids 1000 ...), then region 7 of 40 nodes
/// (ids 0 .. 39), all in LTM; returns the lookups of `steps` steps that score region 7 only, and
/// the nodes they loaded. `chain`: odometry links 1000 - 1001 - ... and 0 - 1 - ... - 39, and a
/// link from node 0 to the last of the other nodes (a link out of the region); `hypothesis`: the
/// steps' highest hypothesis.
std::pair<std::size_t, Ids> lookups_of_steps(std::size_t other, RegionOrder order, std::size_t steps,
                                             bool chain = false, std::optional<Id> hypothesis = std::nullopt) {
  CountingGraph g;
  MemoryParams p{60, 0, 10.0};
  p.max_loads = 2;
  RetrievalOnly policy;
  policy.part<RegionRetrieval>().order = order;
  WorkingMemory<CountingGraph, RetrievalOnly> m(g, p, policy);
  auto add = [&](Id id, RegionId r) {
    PoseNode2d n;
    n.id = id;
    n.position = Eigen::Vector2d(static_cast<double>(id), 0.0);
    g.add_node(n);
    RegionChanges<Id> ch;
    ch.assigned.push_back({id, r});
    (void)m.step(StepInput<Id>(id, ch));
  };
  for (std::size_t i = 0; i < other; ++i) add(static_cast<Id>(1000 + i), static_cast<RegionId>(100 + i / 30));
  for (Id i = 0; i < 40; ++i) add(i, 7);
  if (chain) {
    for (std::size_t i = 1; i < other; ++i)
      g.add_link(static_cast<Id>(1000 + i - 1), static_cast<Id>(1000 + i), LinkKind::odometry);
    for (Id i = 1; i < 40; ++i) g.add_link(i - 1, i, LinkKind::odometry);
    if (other > 0) g.add_link(static_cast<Id>(1000 + other - 1), 0, LinkKind::odometry);
  }
  m.set_working_memory(hypothesis ? Ids{*hypothesis} : Ids{});
  REQUIRE(m.ltm_size() == other + 40 - (hypothesis ? 1u : 0u));
  const std::vector<ScoredRegion> scores{{7, 0.9f}, {100, 0.1f}};
  Ids loaded;
  const std::size_t before = g.lookups;
  for (std::size_t s = 0; s < steps; ++s) {
    const Id id = static_cast<Id>(1'000'000 + s);
    PoseNode2d n;
    n.id = id;
    g.add_node(n);
    const auto d = m.step(StepInput<Id>(id).with_scores(scores).with_hypothesis(hypothesis));
    CHECK(d.retrieved.size() <= 2u);
    loaded.insert(loaded.end(), d.retrieved.begin(), d.retrieved.end());
  }
  return {g.lookups - before, loaded};
}

}  // namespace

TEST_CASE("load budget: region retrieval never scans LTM, in any order", "[memory][budget][scan]") {
  for (RegionOrder order : {RegionOrder::oldest_first, RegionOrder::spread, RegionOrder::linked}) {
    INFO(to_string(order));
    const auto small = lookups_of_steps(2'000, order, 5, true);
    const auto large = lookups_of_steps(40'000, order, 5, true);
    CHECK(small.first == large.first);   // the same work whatever the size of LTM
    CHECK(small.first < 40u * 5u * 8u);  // a few lookups per node of the region, per step
    CHECK(small.second == large.second);
    // Loads carry over: 5 steps of 2 loads, 10 distinct nodes of region 7.
    Ids distinct = small.second;
    std::sort(distinct.begin(), distinct.end());
    distinct.erase(std::unique(distinct.begin(), distinct.end()), distinct.end());
    CHECK(distinct.size() == 10u);
    for (Id x : distinct) CHECK((x >= 0 && x < 40));
  }
}

TEST_CASE("load budget: oldest-first fills a region from its oldest end, spread covers it evenly", "[memory][budget]") {
  const Ids oldest = lookups_of_steps(100, RegionOrder::oldest_first, 2).second;
  CHECK(oldest == Ids{0, 1, 2, 3});
  const Ids spread = lookups_of_steps(100, RegionOrder::spread, 2).second;
  // 40 positions, bit-reversed over 64: 0, 32, 16, (48 > 39 skipped), 8.
  CHECK(spread == Ids{0, 32, 16, 8});
  // After 20 steps both orders loaded the whole region (40 nodes at 2 a step).
  for (RegionOrder order : {RegionOrder::oldest_first, RegionOrder::spread}) {
    Ids all = lookups_of_steps(100, order, 20).second;
    std::sort(all.begin(), all.end());
    Ids want(40);
    for (Id i = 0; i < 40; ++i) want[static_cast<std::size_t>(i)] = i;
    CHECK(all == want);
  }
}

TEST_CASE("load budget: linked grows along the region's links from WM, the hypothesis first", "[memory][budget]") {
  // No links: nothing to grow from, the spread order.
  CHECK(lookups_of_steps(100, RegionOrder::linked, 2).second == Ids{0, 32, 16, 8});
  // A chain: step 1 in spread order (0, 32), step 2 next to them along the chain (1 of 0, then
  // 31 of 32); the link from 0 out of the region is not followed.
  CHECK(lookups_of_steps(100, RegionOrder::linked, 2, true).second == Ids{0, 32, 1, 31});
  // The hypothesis 20 in WM: the walk starts at it, both ways along the chain, then outwards.
  CHECK(lookups_of_steps(100, RegionOrder::linked, 3, true, Id{20}).second == Ids{19, 21, 18, 22, 17, 23});
  // 20 steps of 2 load the whole region in every case.
  Ids all = lookups_of_steps(100, RegionOrder::linked, 20, true).second;
  std::sort(all.begin(), all.end());
  CHECK(all.size() == 40u);
  CHECK(std::unique(all.begin(), all.end()) == all.end());
}

TEST_CASE("load budget: bad values are refused", "[memory][budget][errors]") {
  CHECK(region_order_from_string("linked") == RegionOrder::linked);
  CHECK(to_string(RegionOrder::linked) == "linked");
  CHECK(region_order_names() == std::vector<std::string>{"oldest-first", "spread", "linked"});
  CHECK(region_order_from_string("spread") == RegionOrder::spread);
  CHECK(region_order_from_string("oldest-first") == RegionOrder::oldest_first);
  CHECK_THROWS_WITH(region_order_from_string("newest"), Catch::Contains("unknown region order 'newest'"));
  // An order outside the enumeration: the step throws and leaves the memory unchanged.
  Graph g;
  RetrievalOnly policy;
  policy.part<RegionRetrieval>().order = static_cast<RegionOrder>(9);
  WorkingMemory<Graph, RetrievalOnly> m(g, MemoryParams{4, 0, 10.0}, policy);
  PoseNode2d n;
  n.id = 1;
  g.add_node(n);
  CHECK_THROWS_WITH(m.step(StepInput<Id>(1)), Catch::Contains("order 9 is not a RegionOrder"));
  CHECK(m.size() == 0u);
}

TEST_CASE("load budget: memory JSON writes max_loads only when set; absent = uncapped", "[memory][budget][json]") {
  Graph g;
  for (Id i = 1; i <= 3; ++i) {
    PoseNode2d n;
    n.id = i;
    g.add_node(n);
  }
  MemoryParams p{2, 1, 10.0};
  WorkingMemory<Graph, RegionPolicy> uncapped(g, p);
  for (Id i = 1; i <= 3; ++i) (void)uncapped.step(StepInput<Id>(i));
  const auto j0 = io::memory_to_json(uncapped);
  CHECK_FALSE(j0.contains("max_loads"));  // the documents of the uncapped setting are unchanged
  p.max_loads = 4;
  WorkingMemory<Graph, RegionPolicy> capped(g, p);
  for (Id i = 1; i <= 3; ++i) (void)capped.step(StepInput<Id>(i));
  const auto j4 = io::memory_to_json(capped);
  REQUIRE(j4.contains("max_loads"));
  CHECK(j4.at("max_loads") == 4);
  WorkingMemory<Graph, RegionPolicy> back(g, MemoryParams{2, 1, 10.0});
  io::load_memory(j4, back, io::LoadParams::adopt);
  CHECK(back.params().max_loads == 4u);
  CHECK(back.snapshot() == capped.snapshot());
  // A document without the key (every document of the uncapped setting) loads as uncapped.
  io::load_memory(j0, back, io::LoadParams::adopt);
  CHECK(back.params().max_loads == 0u);
  // A memory with a budget refuses an uncapped document unless it adopts its params.
  WorkingMemory<Graph, RegionPolicy> keep(g, p);
  CHECK_THROWS_WITH(io::load_memory(j0, keep), Catch::Contains("max_loads 4"));
  CHECK(keep.size() == 0u);
  auto bad = j4;
  bad["max_loads"] = -1;
  CHECK_THROWS_WITH(io::load_memory(bad, back, io::LoadParams::adopt), Catch::Contains("max_loads"));
  bad["max_loads"] = 1.5;
  CHECK_THROWS_WITH(io::load_memory(bad, back, io::LoadParams::adopt), Catch::Contains("max_loads"));
  CHECK(back.params().max_loads == 0u);  // unchanged by the refused loads
}

TEST_CASE("load budget: RegionPolicy splits a budget of 2 between the hypothesis and the region", "[memory][budget]") {
  // A corridor 0 .. 39 (odometry links) in regions of 10; everything but the last 4 nodes in LTM.
  Graph g;
  MemoryParams p{8, 0, 10.0};
  p.max_loads = 2;
  WorkingMemory<Graph, RegionPolicy> m(g, p);
  for (Id i = 0; i < 40; ++i) {
    PoseNode2d n;
    n.id = i;
    n.position = Eigen::Vector2d(static_cast<double>(i), 0.0);
    g.add_node(n);
    if (i > 0) g.add_link(i - 1, i, LinkKind::odometry);
    RegionChanges<Id> ch;
    ch.assigned.push_back({i, static_cast<RegionId>(i / 10)});
    (void)m.step(StepInput<Id>(i, ch));
  }
  m.set_working_memory(std::vector<Id>{36, 37, 38, 39});
  PoseNode2d n;
  n.id = 40;
  n.position = Eigen::Vector2d(40.0, 0.0);
  g.add_node(n);
  g.add_link(39, 40, LinkKind::odometry);
  g.add_link(5, 38, LinkKind::loop_closure);  // the hypothesis 38 is linked to node 5
  const std::vector<ScoredRegion> scores{{1, 0.9f}};
  const auto d = m.step(StepInput<Id>(40).with_hypothesis(Id{38}).with_scores(scores));
  REQUIRE(d.retrieved.size() == 2u);
  CHECK(m.region_of(d.retrieved[0]) != 1);  // one neighbour of the hypothesis
  CHECK(m.region_of(d.retrieved[1]) == 1);  // one node of the predicted region
  auto bad = m.policy;
  bad.part<HypothesisRetrieval>().budget_share = 1.5;
  WorkingMemory<Graph, RegionPolicy> m2(g, p, bad);
  PoseNode2d n2;
  n2.id = 41;
  g.add_node(n2);
  CHECK_THROWS_WITH(m2.step(StepInput<Id>(41)), Catch::Contains("budget_share must be in [0, 1], got 1.5"));
  CHECK(m2.size() == 0u);
}
