// SPDX-License-Identifier: BSD-3-Clause
// Unit tests of the working-memory manager: Algorithm 1 and the RTAB-Map rules replayed by hand on
// a small corridor map, the part concept (a host-written part, rejected non-parts), the strong
// guarantee, session hand-over and the "regionmem.memory/1" JSON state.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "regionmem/io/memory_json.hpp"
#include "regionmem/memory/policies.hpp"

using namespace regionmem;
using namespace regionmem::memory;
using Graph = MapGraph<PoseNode2d>;
using Id = std::int64_t;
using Ids = std::vector<Id>;

namespace {

PoseNode2d node_at(Id id, double x) {
  PoseNode2d n;
  n.id = id;
  n.position = {x, 0.0};
  n.stamp = static_cast<double>(id);
  return n;
}

/// A corridor 0 - 1 - ... - (count-1), 5 m apart along x, odometry links.
Graph corridor(Id count) {
  Graph g;
  for (Id i = 0; i < count; ++i) {
    g.add_node(node_at(i, 5.0 * static_cast<double>(i)));
    if (i > 0) g.add_link(i - 1, i, LinkKind::odometry);
  }
  return g;
}

/// Nodes 0..19 in regions of five (r0 = 0..4, r1 = 5..9, r2 = 10..14, r3 = 15..19);
/// WM = {3, 4, 12, ..., 17}, STM = {18, 19}, LTM = the rest. N = 8, stm_size = 2.
MemorySnapshot<Id> corridor_state() {
  MemorySnapshot<Id> s;
  s.params = MemoryParams{8, 2};
  const Ids wm{3, 4, 12, 13, 14, 15, 16, 17};
  for (Id i = 0; i < 20; ++i) {
    Place p = Place::ltm;
    if (std::find(wm.begin(), wm.end(), i) != wm.end()) p = Place::wm;
    if (i >= 18) p = Place::stm;
    s.nodes.push_back({i, p, static_cast<RegionId>(i / 5), 0});
  }
  s.stm = {18, 19};
  return s;
}

template <class WM>
Ids sorted_candidates(const WM& m) {
  Ids c = m.candidates();
  std::sort(c.begin(), c.end());
  return c;
}

/// A host-written part: nodes the host pins (e.g. a charging dock) are never transferred.
struct PinnedNodes {
  Ids pinned;
  template <class Ctx, class Pl>
  void immunize(const Ctx& ctx, Pl& plan) const {
    for (Id id : pinned)
      if (ctx.memory.knows(id)) plan.immunize(id);
  }
};
static_assert(WMPart<PinnedNodes, Graph>);

struct NoHooks {
  int x = 0;
};
struct WrongHook {
  void retrieve(int) const {}
};
static_assert(!WMPart<NoHooks, Graph>, "a type without hooks is not a part");
static_assert(!WMPart<WrongHook, Graph>, "a hook with the wrong parameters is not a part");

// StepInput: region changes by reference only (a temporary would dangle), the node is explicit.
static_assert(std::is_constructible_v<StepInput<Id>, Id, const RegionChanges<Id>&>);
static_assert(!std::is_constructible_v<StepInput<Id>, Id, RegionChanges<Id>>, "no dangling temporary");
static_assert(!std::is_convertible_v<Id, StepInput<Id>>, "the node-only constructor is explicit");
static_assert(std::is_trivially_copyable_v<StepInput<Id>>);

/// A part that always throws, to check the strong guarantee of step().
struct Throwing {
  template <class Ctx, class Pl>
  void evict(const Ctx& ctx, Pl& plan) const {
    ctx.memory.for_each_candidate([&](Id id) { plan.transfer(id); });
    throw std::runtime_error("host part failed");
  }
};

/// A part that asks for something illegal (retrieve a WM node).
struct Illegal {
  template <class Ctx, class Pl>
  void retrieve(const Ctx& ctx, Pl& plan) const {
    if (ctx.memory.wm_size() > 0) plan.retrieve(ctx.memory.candidates().front());
  }
};

}  // namespace

TEST_CASE("memory: STM pushes into WM and UnboundedPolicy keeps everything", "[memory]") {
  Graph g;
  WorkingMemory<Graph, UnboundedPolicy> m(g, MemoryParams{5, 3});
  for (Id i = 0; i < 20; ++i) {
    g.add_node(node_at(i, static_cast<double>(i)));
    if (i > 0) g.add_link(i - 1, i, LinkKind::odometry);
    const auto d = m.step(StepInput<Id>(i));
    CHECK(d.retrieved.empty());
    CHECK(d.transferred.empty());
    CHECK(d.entered_wm.has_value() == (i >= 3));
    if (i >= 3) CHECK(*d.entered_wm == i - 3);
  }
  CHECK(m.stm_size() == 3);
  CHECK(m.wm_size() == 17);
  CHECK(m.ltm_size() == 0);
  CHECK(m.place_of(19) == Place::stm);
  CHECK(m.place_of(16) == Place::wm);
  CHECK(m.region_of(16) == no_region);
  CHECK_THROWS_AS(m.place_of(100), unknown_id);
  CHECK(m.is_in(19, Place::stm));
  CHECK(m.is_in(16, Place::wm));
  CHECK_FALSE(m.is_in(16, Place::stm));
  CHECK_FALSE(m.is_in(16, Place::ltm));
  CHECK_FALSE(m.is_in(100, Place::wm));  // unknown: false, no throw
  CHECK_FALSE(m.is_in(-1, Place::stm));
  CHECK_THROWS_AS((WorkingMemory<Graph, UnboundedPolicy>(g, MemoryParams{0, 3})), invalid_argument);
}

TEST_CASE("memory: Algorithm 1 replayed by hand on a corridor", "[memory][algorithm1]") {
  Graph g = corridor(21);
  WorkingMemory<Graph, RegionPolicy> m(g);
  const std::size_t empty_bytes = m.memory_bytes();
  m.import_state(corridor_state());
  CHECK(m.memory_bytes() > empty_bytes);
  REQUIRE(m.wm_size() == 8);
  REQUIRE(m.ltm_size() == 10);
  CHECK(m.region_count(0, Place::ltm) == 3);
  CHECK(m.oldest_in_region(1, Place::ltm) == std::optional<Id>(5));
  CHECK(m.policy.part<RecentImmunity>().k2(8) == 2);

  // v = 20 (region 3); h = 4; P: r0 0.9, r1 0.5, r2 0.1, r3 unscored (0).
  RegionChanges<Id> ch;
  ch.assigned.push_back({20, 3});
  const std::vector<ScoredRegion> p{{2, 0.1f}, {0, 0.9f}, {1, 0.5f}};
  const auto d = m.step(StepInput<Id>(20, ch).with_hypothesis(Id{4}).with_scores(p));
  // STM {18, 19, 20} > 2: 18 enters WM (|WM| = 9).
  CHECK(d.entered_wm == std::optional<Id>(18));
  // U1: time walk from 4 — depth 1: 5 (LTM), 3 (WM); depth 2: 6 (LTM) -> {5, 6}, immune.
  // U2: k2 = 2 WM nodes around 20 — 19 is STM, then 18, 17.
  // U3: k3 = 8 - 2 - 2 = 4: r0 has 2 in WM (3, 4) + LTM 0, 1 (oldest first) -> 4 counted.
  CHECK(d.retrieved == Ids{5, 6, 0, 1});
  CHECK(d.immune == Ids{5, 6, 18, 17});
  // Evict 13 - 8 = 5: r3 (score 0) oldest first 15, 16 (17, 18 immune), then r2 (0.1): 12, 13, 14.
  CHECK(d.transferred == Ids{15, 16, 12, 13, 14});
  CHECK(sorted_candidates(m) == Ids{0, 1, 3, 4, 5, 6, 17, 18});
  CHECK(m.stm_nodes() == Ids{19, 20});
  CHECK(m.region_of(20) == 3);
  CHECK(m.region_count(0, Place::wm) == 4);
  CHECK(m.region_count(2, Place::ltm) == 5);

  // Next step: no hypothesis, r1 now the most likely region.
  g.add_node(node_at(21, 105.0));
  g.add_link(20, 21, LinkKind::odometry);
  RegionChanges<Id> ch2;
  ch2.assigned.push_back({21, 3});
  const std::vector<ScoredRegion> p2{{1, 0.8f}, {0, 0.3f}};
  const auto d2 = m.step(StepInput<Id>(21, ch2).with_scores(p2));
  // 19 enters WM (|WM| = 9). U2 from 21: 20 (STM), 19, 18 -> immune. U3 (k3 = 8 - 2 - 2 = 4,
  // reserved counts k1 even without h): r1 has 5, 6 in WM and 7, 8 from LTM.
  CHECK(d2.entered_wm == std::optional<Id>(19));
  CHECK(d2.immune == Ids{19, 18});
  CHECK(d2.retrieved == Ids{7, 8});
  // Evict 11 - 8 = 3: r3 (unscored) oldest first: 17 (18, 19 immune); then r0 (0.3): 0, 1.
  CHECK(d2.transferred == Ids{17, 0, 1});
  CHECK(sorted_candidates(m) == Ids{3, 4, 5, 6, 7, 8, 18, 19});
}

TEST_CASE("memory: unplaced nodes are the least likely region", "[memory]") {
  Graph g = corridor(6);
  WorkingMemory<Graph, RegionPolicy> m(g, MemoryParams{2, 0});
  m.policy.part<RecentImmunity>().ratio = 0.0;  // no U2, so eviction order is visible
  RegionChanges<Id> placed;
  placed.assigned.push_back({0, 4});
  (void)m.step(StepInput<Id>(0, placed));
  (void)m.step(StepInput<Id>(1));  // stays unplaced
  const auto d = m.step(StepInput<Id>(2));
  // WM {0 (r4), 1, 2 (unplaced)} > 2: the unplaced pseudo-region goes first, oldest first.
  CHECK(d.transferred == Ids{1});
  CHECK(m.place_of(0) == Place::wm);
  // Placing a node later moves it between the region indexes.
  RegionChanges<Id> later;
  later.assigned.push_back({1, 4});
  m.apply_region_changes(later);
  CHECK(m.region_count(4, Place::ltm) == 1);
  CHECK(m.region_count(no_region, Place::ltm) == 0);
}

TEST_CASE("memory: ProximityPolicy (RTAB-Map's rules with proximity retrieval) replayed by hand", "[memory][rtabmap]") {
  Graph g = corridor(21);  // 5 m spacing: node 20 is at x = 100
  WorkingMemory<Graph, ProximityPolicy> m(g);
  m.import_state(corridor_state());
  m.set_weight(12, 2);
  m.policy.part<HypothesisTimeImmunity>().max_depth = 2;  // depth 17 would cover the whole corridor
  const auto d = m.step(StepInput<Id>(20).with_hypothesis(Id{4}));
  CHECK(d.entered_wm == std::optional<Id>(18));
  // Retrieval: 5, 6 around h (immune); no LTM node within 10 m of x = 100.
  CHECK(d.retrieved == Ids{5, 6});
  // Immune: 5, 6 (retrieved); h = 4 and its time neighbours 3 (5, 6 already; 2 is LTM);
  // local: WM within 10 m of x = 100 -> 18 (x = 90), at most floor(0.25 * 9) = 2.
  CHECK(d.immune == Ids{5, 6, 4, 3, 18});
  // |WM| 9 + 2 > 8: transfer entered (1) + retrieved (2) + 1 = 4 by (weight, age); 12 has weight 2.
  CHECK(d.transferred == Ids{13, 14, 15, 16});
  CHECK(sorted_candidates(m) == Ids{3, 4, 5, 6, 12, 17, 18});

  // Proximity retrieval: a node near the robot parked in LTM comes back (RTAB-Map's local
  // retrieval would not reach it: no WM/STM node within 10 m links to it).
  g.add_node(node_at(21, 71.0));  // near 14 (x = 70)
  g.add_link(20, 21, LinkKind::odometry);
  const auto d2 = m.step(StepInput<Id>(21));
  CHECK(d2.retrieved == Ids{14, 15});  // LTM within 10 m of x = 71: 14 (1 m), 15 (4 m), 13, 16
  CHECK(m.place_of(14) == Place::wm);
}

TEST_CASE("memory: RTAB-Map local retrieval follows the links of the WM/STM nodes near the robot", "[memory][rtabmap]") {
  // corridor_state: WM = {3, 4, 12..17}, STM = {18, 19}, LTM = the rest. Node 20 is at x = 100;
  // within 10 m: 19 (STM, 5 m) and 18 (10 m, entering WM). Node 1 is moved next to the robot but
  // is linked only to LTM nodes: out of reach of the local retrieval.
  Graph g = corridor(21);
  g.set_pose(1, Eigen::Vector2d(98.0, 0.0));
  g.add_link(19, 8, LinkKind::loop_closure);
  g.add_link(19, 10, LinkKind::proximity);
  g.add_link(18, 2, LinkKind::proximity);
  auto run = [&](std::size_t max_retrieved) {
    WorkingMemory<Graph, RtabmapPolicy> m(g);
    m.import_state(corridor_state());
    m.policy.part<LocalRetrieval<>>().max_retrieved = max_retrieved;
    return m.step(StepInput<Id>(20));
  };
  // Seeds nearest first: 19 (links 18, 20 not LTM; 10 and 8 highest id first), then 18 (2).
  CHECK(run(2).retrieved == Ids{10, 8});
  CHECK(run(3).retrieved == Ids{10, 8, 2});
  // The database step: the queued nodes' LTM neighbours, in queue order, highest id first.
  CHECK(run(5).retrieved == Ids{10, 8, 2, 11, 9});
  CHECK(run(6).retrieved == Ids{10, 8, 2, 11, 9, 7});
  const auto d = run(2);
  for (Id x : d.retrieved) CHECK(std::find(d.immune.begin(), d.immune.end(), x) != d.immune.end());
  CHECK(run(0).retrieved.empty());
  // The proximity variant reaches node 1 (2 m away) through its grid.
  WorkingMemory<Graph, ProximityPolicy> p(g);
  p.import_state(corridor_state());
  CHECK(p.step(StepInput<Id>(20)).retrieved == Ids{1});
}

TEST_CASE("memory: RTAB-Map transfers by weight, then the step a node entered WM, then age", "[memory][rtabmap]") {
  // corridor_state's WM {3, 4, 12..17}, all weight 0. Stamps as if 3 and 4 had been retrieved at
  // step 6 and 12..17 had entered WM at steps 0..5: the oldest by entry are 12, 13, not 3, 4.
  Graph g = corridor(21);
  auto s = corridor_state();
  s.clock = 7;
  for (auto& n : s.nodes)
    if (n.place == Place::wm) n.entered = n.id < 10 ? 6 : static_cast<std::uint64_t>(n.id - 12);
  WorkingMemory<Graph, WMPolicy<WeightAgeEviction>> m(g);
  m.import_state(s);
  CHECK(m.state().entered_wm_at(3) == 6);
  CHECK(m.state().clock() == 7);
  // |WM| 8 + 18 entering > 8: transfer entered (1) + 1 = 2, lowest (weight, entered, age).
  auto d = m.step(StepInput<Id>(20));
  CHECK(d.entered_wm == std::optional<Id>(18));
  CHECK(d.transferred == Ids{12, 13});
  CHECK(m.state().entered_wm_at(18) == 7);  // stamped with the step it entered
  CHECK(m.state().clock() == 8);
  // The weight still comes first: 14 (entered at 2, weight 1) stays; 15, 16 go.
  m.set_weight(14, 1);
  m.set_capacity(6);
  g.add_node(node_at(21, 105.0));
  g.add_link(20, 21, LinkKind::odometry);
  d = m.step(StepInput<Id>(21));
  CHECK(d.transferred == Ids{15, 16});
  // Loaded as it was saved: the stamps and the clock survive the JSON round trip.
  WorkingMemory<Graph, WMPolicy<WeightAgeEviction>> copy(g);
  io::load_memory(io::memory_to_json(m), copy, io::LoadParams::adopt);
  CHECK(copy.snapshot() == m.snapshot());
  CHECK(copy.state().entered_wm_at(18) == 7);
  CHECK_THROWS_AS(m.state().entered_wm_at(12), invalid_argument);  // in LTM
}

TEST_CASE("memory: RTAB-Map's local retrieval refreshes the age of the WM nodes near the robot", "[memory][rtabmap]") {
  // Node 20 at x = 100; the oldest WM nodes 3 and 4 are moved within 10 m of it (x = 97, 96).
  Graph g = corridor(21);
  g.set_pose(3, Eigen::Vector2d(97.0, 0.0));
  g.set_pose(4, Eigen::Vector2d(96.0, 0.0));
  auto s = corridor_state();
  s.clock = 10;
  WorkingMemory<Graph, RtabmapPolicy> m(g);
  m.import_state(s);  // every WM node entered at step 0
  m.policy.part<LocalImmunity<>>().ratio = 0.0;  // no local immunity: only the ages protect 3, 4
  const auto d = m.step(StepInput<Id>(20));
  // Seeds nearest first 3, 4, 19 (STM), 18 (entering WM, 10 m): LTM neighbours 2 and 5 come back.
  CHECK(d.retrieved == Ids{2, 5});
  // Transfer 18 entered + 2 retrieved + 1 = 4 by (weight, entered, age): 3, 4 (and 18) now carry
  // step 10, so 12..15 leave — by age alone 3, 4, 12, 13 would have.
  CHECK(d.transferred == Ids{12, 13, 14, 15});
  CHECK(m.state().entered_wm_at(3) == 10);
  CHECK(m.state().entered_wm_at(4) == 10);
  CHECK(m.state().entered_wm_at(16) == 0);
  CHECK(m.state().entered_wm_at(2) == 10);  // retrieved: stamped with the step it came back
}

TEST_CASE("memory: simplified recent-WM protection after a loop closure (ProximityPolicy)", "[memory][rtabmap]") {
  Graph g = corridor(40);
  WorkingMemory<Graph, ProximityPolicy> m(g, MemoryParams{20, 0});
  m.policy.part<LocalImmunity<>>().ratio = 0.0;
  m.policy.part<ProximityRetrieval<>>().max_retrieved = 0;
  for (Id i = 0; i < 20; ++i) {
    // The closure at 17 is accepted with h = 16 (a loop closure needs a hypothesis; WM holds
    // 0..16 and nothing is evicted yet, so h changes no decision).
    auto in = StepInput<Id>(i);
    if (i == 17) in.with_hypothesis(Id{16}).with_loop_closure(true);
    (void)m.step(in);
  }
  // WM = 0..19 (20 = N); 20 enters: |WM| = 21. The loop closure was at 17: 17..20 (4 nodes,
  // fewer than 0.2 * 21 = 4.2) are immune.
  const auto d = m.step(StepInput<Id>(20));
  CHECK(d.immune == Ids{17, 18, 19, 20});
  CHECK(d.transferred == Ids{0, 1});  // entered (20) + 0 retrieved + 1
  CHECK(m.last_loop_closure() == std::optional<Id>(17));
}

namespace {
/// Steps 0..19 of a corridor into a memory of N = 20, STM 0, the closure accepted at `lc`; nodes
/// 0..16 get weight 1. Local parts off. Returns the decision of step 20 (|WM| = 21).
Decision<Id> recent_wm_session(Id lc, WorkingMemory<Graph, RtabmapPolicy>& m) {
  m.policy.part<LocalImmunity<>>().ratio = 0.0;
  m.policy.part<LocalRetrieval<>>().max_retrieved = 0;
  for (Id i = 0; i < 20; ++i) {
    auto in = StepInput<Id>(i);
    if (i == lc) in.with_hypothesis(Id{0}).with_loop_closure(true);
    (void)m.step(in);
    if (i <= 16) m.set_weight(i, 1);
  }
  return m.step(StepInput<Id>(20));
}
}  // namespace

TEST_CASE("memory: RTAB-Map recent-WM rule, fully on and trimmed (RtabmapPolicy)", "[memory][rtabmap]") {
  Graph g = corridor(40);
  SECTION("1 < count < floor(0.2 |WM|): every WM node after the closure is immune") {
    WorkingMemory<Graph, RtabmapPolicy> m(g, MemoryParams{20, 0});
    m.policy.part<HypothesisTimeImmunity>().max_depth = 0;
    // Closure at 18: 18, 19, 20 = 3 < floor(0.2 * 21) = 4. 17 (weight 0) goes first, then 0.
    const auto d = recent_wm_session(18, m);
    CHECK(d.immune == Ids{18, 19, 20});
    CHECK(d.transferred == Ids{17, 0});
  }
  SECTION("count >= floor(0.2 |WM|): the oldest-ranked recent nodes go, max - 1 stay") {
    WorkingMemory<Graph, RtabmapPolicy> m(g, MemoryParams{20, 0});
    m.policy.part<HypothesisTimeImmunity>().max_depth = 0;
    // Closure at 17: 17..20 = 4, not < 4. 17 itself is never transferred; of 18, 19, 20 (by
    // weight, age) the first 4 - 4 + 1 = 1 may go: 18, then the weight-1 node 0.
    const auto d = recent_wm_session(17, m);
    CHECK(d.immune == Ids{17, 19, 20});
    CHECK(d.transferred == Ids{18, 0});
  }
}

TEST_CASE("memory: RTAB-Map never transfers a WM node linked to STM", "[memory][rtabmap]") {
  // corridor_state: WM = {3, 4, 12..17}, STM = {18, 19}; 20 pushes 18 into WM (linked to 19).
  Graph g = corridor(21);
  g.add_link(19, 12, LinkKind::loop_closure);
  g.add_link(20, 13, LinkKind::proximity);
  WorkingMemory<Graph, RtabmapPolicy> m(g);
  m.import_state(corridor_state());
  m.policy.part<LocalImmunity<>>().ratio = 0.0;
  const auto d = m.step(StepInput<Id>(20));
  CHECK(d.immune == Ids{12, 13, 18});  // linked to 19 (18, 12) or to the new node 20 (13): oldest first
  // |WM| 9 > 8: transfer 1 (entered) + 1 by (weight, age), skipping 12, 13 and 18.
  CHECK(d.transferred == Ids{3, 4});
}

TEST_CASE("memory: refresh_positions re-files moved nodes for ProximityRetrieval", "[memory][rtabmap]") {
  Graph g = corridor(22);
  WorkingMemory<Graph, ProximityPolicy> m(g);
  m.import_state(corridor_state());
  m.policy.part<ProximityRetrieval<>>().max_retrieved = 3;
  using Moved = std::pair<Id, Eigen::Vector2d>;
  // Unknown ids, stale old positions and repeats change nothing.
  const Eigen::Vector2d old1 = g.position(1), old10 = g.position(10), old19 = g.position(19);
  g.set_pose(1, Eigen::Vector2d(103.0, 0.0));    // LTM, next to node 20 (x = 100)
  g.set_pose(10, Eigen::Vector2d(300.0, 0.0));   // LTM, away from node 21 (x = 51)
  g.set_pose(19, Eigen::Vector2d(400.0, 0.0));   // STM
  const std::vector<Moved> bad_id{{1, old1}, {999, old10}};
  CHECK_THROWS_AS(m.refresh_positions(bad_id), unknown_id);
  const std::vector<Moved> bad_old{{1, old1}, {10, Eigen::Vector2d(7.0, 7.0)}};
  CHECK_THROWS_AS(m.refresh_positions(bad_old), invalid_argument);
  const std::vector<Moved> twice{{1, old1}, {1, old1}};
  CHECK_THROWS_AS(m.refresh_positions(twice), invalid_argument);
  const std::vector<Moved> moved{{1, old1}, {10, old10}, {19, old19}};
  m.refresh_positions(moved);
  // A step that fails in its policy tracks node 20 (filed in the grid) and untracks it again:
  // its grid no longer holds it.
  {
    WorkingMemory<Graph, WMPolicy<ProximityRetrieval<>, Throwing>> t(g);
    t.import_state(corridor_state());  // imported after the moves: filed at the new positions
    CHECK_THROWS_AS(t.step(StepInput<Id>(20)), std::runtime_error);
    CHECK(t.snapshot() == corridor_state());
    Ids near;
    t.for_each_near(g.position(20), 1.0, [&](Id x) { near.push_back(x); });
    CHECK(std::find(near.begin(), near.end(), Id{20}) == near.end());
  }
  const auto d = m.step(StepInput<Id>(20));
  CHECK(d.retrieved == Ids{1});  // 3 m away now; nothing else in LTM within 10 m of x = 100
  g.set_pose(21, Eigen::Vector2d(51.0, 0.0));
  const auto d2 = m.step(StepInput<Id>(21));
  CHECK(std::find(d2.retrieved.begin(), d2.retrieved.end(), Id{10}) == d2.retrieved.end());  // not at x = 50
  CHECK(d2.retrieved.front() == 11);  // x = 55, 4 m
  // Without a grid the call only checks its input.
  WorkingMemory<Graph, RtabmapPolicy> r(g);
  r.import_state(corridor_state());
  CHECK_THROWS_AS(r.refresh_positions(bad_id), unknown_id);
  r.refresh_positions(bad_old);
}

TEST_CASE("memory: a host-written part composes with the shipped ones", "[memory][part]") {
  using Pinned = WMPolicy<PinnedNodes, HypothesisRetrieval, RecentImmunity, RegionRetrieval, RegionEviction>;
  Graph g = corridor(21);
  WorkingMemory<Graph, Pinned> m(g);
  m.policy.part<PinnedNodes>().pinned = {15};
  m.import_state(corridor_state());
  RegionChanges<Id> ch;
  ch.assigned.push_back({20, 3});
  const std::vector<ScoredRegion> p{{2, 0.1f}, {0, 0.9f}, {1, 0.5f}};
  const auto d = m.step(StepInput<Id>(20, ch).with_hypothesis(Id{4}).with_scores(p));
  // Hooks run phase by phase: U1 immunizes while retrieving (5, 6), then PinnedNodes, then U2.
  CHECK(d.immune == Ids{5, 6, 15, 18, 17});
  // Evict 5: r3 -> 16 (15 pinned, 17, 18 immune); r2 -> 12, 13, 14; r0 -> 3 (0, 1 just retrieved).
  CHECK(d.transferred == Ids{16, 12, 13, 14, 3});
  CHECK(m.place_of(15) == Place::wm);
  CHECK(m.wm_size() == 8);
}

TEST_CASE("memory: failed steps leave the memory unchanged", "[memory][errors]") {
  Graph g = corridor(22);
  WorkingMemory<Graph, WMPolicy<HypothesisRetrieval, RecentImmunity, RegionRetrieval, RegionEviction, Throwing>> m(g);
  m.import_state(corridor_state());
  const auto before = m.snapshot();
  RegionChanges<Id> ch;
  ch.assigned.push_back({20, 3});
  ch.moved.push_back({3, 0, 1});
  const std::vector<ScoredRegion> p{{0, 0.9f}};
  CHECK_THROWS_AS(m.step(StepInput<Id>(20, ch).with_hypothesis(Id{4}).with_scores(p)), std::runtime_error);
  CHECK(m.snapshot() == before);

  WorkingMemory<Graph, WMPolicy<Illegal>> bad(g);
  bad.import_state(corridor_state());
  CHECK_THROWS_AS(bad.step(StepInput<Id>(20)), invalid_argument);
  CHECK(bad.snapshot() == before);

  WorkingMemory<Graph, RegionPolicy> r(g);
  r.import_state(corridor_state());
  CHECK_THROWS_AS(r.step(StepInput<Id>(99)), unknown_id);
  CHECK_THROWS_AS(r.step(StepInput<Id>(19)), duplicate_id);
  CHECK_THROWS_AS(r.step(StepInput<Id>(20).with_hypothesis(Id{0})), invalid_argument);  // h in LTM
  CHECK_THROWS_AS(r.step(StepInput<Id>(20).with_hypothesis(Id{21})), unknown_id);       // h not tracked
  RegionChanges<Id> wrong_from;
  wrong_from.moved.push_back({3, 2, 1});
  CHECK_THROWS_AS(r.step(StepInput<Id>(20, wrong_from)), invalid_argument);
  RegionChanges<Id> not_empty;
  not_empty.removed.push_back(0);
  CHECK_THROWS_AS(r.apply_region_changes(not_empty), invalid_argument);
  RegionChanges<Id> emptied;  // moving all of r3's nodes out makes its removal legal
  for (Id i = 15; i < 20; ++i) emptied.moved.push_back({i, 3, 2});
  emptied.removed.push_back(3);
  const std::vector<ScoredRegion> twice{{1, 0.5f}, {1, 0.25f}};
  CHECK_THROWS_AS(r.step(StepInput<Id>(20).with_scores(twice)), invalid_argument);
  const std::vector<ScoredRegion> nan{{1, std::numeric_limits<float>::quiet_NaN()}};
  CHECK_THROWS_AS(r.step(StepInput<Id>(20).with_scores(nan)), non_finite_value);
  CHECK_THROWS_AS(r.set_weight(3, -2), invalid_argument);
  CHECK(r.snapshot() == before);
  r.apply_region_changes(emptied);
  CHECK(r.region_count(3, Place::wm) == 0);
  CHECK(r.region_count(2, Place::wm) == 6);
}

TEST_CASE("memory: session hand-over (flush STM, chosen WM)", "[memory][session]") {
  Graph g = corridor(20);
  WorkingMemory<Graph, RegionPolicy> m(g);
  m.import_state(corridor_state());
  CHECK(m.flush_stm() == Ids{18, 19});
  CHECK(m.stm_size() == 0);
  CHECK(m.wm_size() == 10);
  const Ids chosen{0, 1, 2, 19};
  m.set_working_memory(chosen);
  CHECK(sorted_candidates(m) == chosen);
  CHECK(m.ltm_size() == 16);
  const Ids with_unknown{0, 77};
  CHECK_THROWS_AS(m.set_working_memory(with_unknown), unknown_id);
  CHECK(sorted_candidates(m) == chosen);
}

TEST_CASE("memory JSON: round trip and cross-checks against the graph", "[memory][json]") {
  Graph g = corridor(21);
  WorkingMemory<Graph, RegionPolicy> m(g);
  m.import_state(corridor_state());
  m.set_weight(3, 4);
  RegionChanges<Id> ch;
  ch.assigned.push_back({20, 3});
  (void)m.step(StepInput<Id>(20, ch).with_hypothesis(Id{4}).with_loop_closure(true));
  const auto j = io::memory_to_json(m);
  CHECK(j["schema"] == "regionmem.memory/1");

  // A memory built with other params keeps them: the document is refused, naming both sets...
  WorkingMemory<Graph, RegionPolicy> second(g, MemoryParams{3, 1});
  const auto empty = second.snapshot();
  try {
    io::load_memory(j, second);
    FAIL("a document with other params was loaded");
  } catch (const format_error& e) {
    CHECK_THAT(e.what(), Catch::Contains("capacity 8, stm_size 2") && Catch::Contains("capacity 3, stm_size 1"));
  }
  CHECK(second.snapshot() == empty);
  CHECK(second.params() == MemoryParams{3, 1});
  // ...unless the caller asks for the document's params.
  io::load_memory(j, second, io::LoadParams::adopt);
  CHECK(second.snapshot() == m.snapshot());
  CHECK(second.params() == m.params());
  CHECK(second.candidates() == m.candidates());
  CHECK(second.weight_of(3) == 4);
  CHECK(second.last_loop_closure() == std::optional<Id>(20));

  const std::string path = "test_memory_state.json";
  io::save_memory_file(path, m);
  WorkingMemory<Graph, RegionPolicy> third(g, m.params());
  io::load_memory_file(path, third);
  CHECK(third.snapshot() == m.snapshot());
  std::remove(path.c_str());

  auto expect_format_error = [&](nlohmann::json doc, const std::string& what) {
    WorkingMemory<Graph, RegionPolicy> t(g, m.params());
    const auto before = t.snapshot();
    try {
      io::load_memory(doc, t);
      FAIL("no error for " << what);
    } catch (const format_error& e) {
      CHECK_THAT(e.what(), Catch::Contains(what));
    }
    CHECK(t.snapshot() == before);
  };
  auto doc = j;
  doc["schema"] = "regionmem.memory/2";
  expect_format_error(doc, "regionmem.memory/2");
  doc = j;
  doc["nodes"][0][0] = 555;
  expect_format_error(doc, "555 is not in the graph");
  doc = j;
  doc["nodes"][1][0] = doc["nodes"][0][0];
  expect_format_error(doc, "listed twice");
  doc = j;
  doc["nodes"][0][1] = "attic";
  expect_format_error(doc, "attic");
  doc = j;
  doc["nodes"][0][3] = -1;
  expect_format_error(doc, "weight");
  doc = j;
  doc["stm"] = nlohmann::json::array({19});
  expect_format_error(doc, "STM");
  doc = j;
  doc["stm"] = nlohmann::json::array({19, 3});
  expect_format_error(doc, "not an STM node");
  doc = j;
  doc["capacity"] = 0;
  expect_format_error(doc, "capacity");
  doc = j;
  doc["last_loop_closure"] = 999;
  expect_format_error(doc, "last_loop_closure");
  // The WM-entry steps: only on WM nodes, never after the clock, unsigned.
  std::size_t wm_entry = 0, ltm_entry = 0;
  for (std::size_t k = 0; k < j["nodes"].size(); ++k) {
    if (j["nodes"][k][1] == "wm") wm_entry = k;
    if (j["nodes"][k][1] == "ltm") ltm_entry = k;
  }
  REQUIRE(j["nodes"][wm_entry].size() == 5u);
  REQUIRE(j["nodes"][ltm_entry].size() == 4u);
  doc = j;
  doc["nodes"][ltm_entry].push_back(0);
  expect_format_error(doc, "only a WM node has an entry step");
  doc = j;
  doc["nodes"][wm_entry][4] = j["clock"].get<std::uint64_t>() + 1;
  expect_format_error(doc, "<= clock");
  doc = j;
  doc["nodes"][wm_entry][4] = -1;
  expect_format_error(doc, "entered WM");
  doc = j;
  doc["clock"] = "soon";
  expect_format_error(doc, "clock");
  // A document written before the stamps existed (no clock, four fields per node) still loads:
  // clock 0, every WM node entered at step 0.
  doc = j;
  doc.erase("clock");
  for (auto& n : doc["nodes"])
    if (n.size() == 5) n.erase(4);
  WorkingMemory<Graph, RegionPolicy> old(g, m.params());
  io::load_memory(doc, old);
  CHECK(old.state().clock() == 0);
  CHECK(old.candidates() == m.candidates());
  CHECK(old.state().entered_wm_at(old.candidates().front()) == 0);
}

TEST_CASE("memory: walks are bounded by max_visits", "[memory]") {
  Graph g = corridor(21);
  WorkingMemory<Graph, RegionPolicy> m(g);
  m.import_state(corridor_state());
  m.policy.part<RecentImmunity>().max_visits = 2;  // 19 (STM), 18 (WM), then stop
  m.policy.part<HypothesisRetrieval>().max_visits = 1;  // each walk from h sees one node
  const auto d = m.step(StepInput<Id>(20).with_hypothesis(Id{4}));
  // Time walk from 4 visits 5 (LTM: retrieved); the all-links walk visits 5 again (already
  // planned) and stops.
  CHECK(d.immune == Ids{5, 18});
  CHECK(d.retrieved == Ids{5});
}

TEST_CASE("memory: silent step inputs are refused before anything changes", "[memory][errors]") {
  Graph g = corridor(21);
  WorkingMemory<Graph, RegionPolicy> m(g);
  m.import_state(corridor_state());
  const auto before = m.snapshot();
  auto refused = [&](const StepInput<Id>& in, const std::string& what) {
    try {
      (void)m.step(in);
      FAIL("no error for " << what);
    } catch (const invalid_argument& e) {
      CHECK_THAT(e.what(), Catch::Contains(what));
    }
    CHECK(m.snapshot() == before);
  };
  SECTION("a score outside [0, 1] names the region and the score") {
    const std::vector<ScoredRegion> high{{1, 0.5f}, {2, 1.5f}};
    refused(StepInput<Id>(20).with_scores(high), "score of region 2 is 1.5");
    const std::vector<ScoredRegion> low{{3, -0.25f}};
    refused(StepInput<Id>(20).with_scores(low), "score of region 3 is -0.25");
    const std::vector<ScoredRegion> nan{{1, std::nanf("")}};
    CHECK_THROWS_AS(m.step(StepInput<Id>(20).with_scores(nan)), non_finite_value);
    CHECK(m.snapshot() == before);
    const std::vector<ScoredRegion> edges{{0, 0.0f}, {1, 1.0f}};
    CHECK_NOTHROW(m.step(StepInput<Id>(20).with_scores(edges)));
  }
  SECTION("a loop closure without a hypothesis") {
    refused(StepInput<Id>(20).with_loop_closure(true), "loop closure accepted at node 20 without a highest hypothesis");
  }
  SECTION("the hypothesis is the new node itself") {
    refused(StepInput<Id>(20).with_hypothesis(Id{20}), "highest hypothesis 20 is the new node itself");
  }
  SECTION("scores of regions no node has are allowed (the exploration's regions, scored early)") {
    const std::vector<ScoredRegion> ahead{{2, 0.25f}, {999, 0.75f}};
    const auto d = m.step(StepInput<Id>(20).with_scores(ahead));
    CHECK(m.region_count(999, Place::wm) == 0);
    CHECK(m.wm_size() <= m.params().capacity);
    CHECK(d.entered_wm == std::optional<Id>(18));
  }
}

TEST_CASE("memory: set_capacity takes effect at the next step", "[memory]") {
  Graph g = corridor(21);
  WorkingMemory<Graph, RegionPolicy> m(g);
  m.import_state(corridor_state());  // N = 8, |WM| = 8, STM = {18, 19}
  CHECK_THROWS_AS(m.set_capacity(0), invalid_argument);
  CHECK(m.params().capacity == 8);
  m.set_capacity(4);
  CHECK(m.params().capacity == 4);
  CHECK(m.wm_size() == 8);  // nothing moves now
  const auto d = m.step(StepInput<Id>(20));
  // 18 enters WM (9 nodes); k2 = 1 immune (18, nearest 20 through STM); 5 go to LTM.
  CHECK(d.entered_wm == std::optional<Id>(18));
  CHECK(d.transferred.size() == 5);
  CHECK(m.wm_size() == 4);
  m.set_capacity(50);  // growing: nothing is retrieved by the change itself
  CHECK(m.wm_size() == 4);
  CHECK(m.params() == MemoryParams{50, 2});
}
