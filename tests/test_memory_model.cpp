// SPDX-License-Identifier: BSD-3-Clause
// Model-based tests (rc::state) of WorkingMemory against the flat reference model of
// tests/support/memory_reference.hpp, for RegionPolicy, RtabmapPolicy and UnboundedPolicy.
// Checked after every command: decisions equal the reference's; every node in exactly one place;
// per-region indexes equal brute force; retrievals only from LTM, transfers only from WM; immune
// and retrieved nodes never transferred in their step; |WM| <= N whenever enough non-immune nodes
// exist; STM nodes never candidates; a twin memory fed the same input decides the same
// (determinism); rejected input leaves the memory unchanged.
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>
#include <rapidcheck/state.h>

#include <array>
#include <cmath>
#include <map>
#include <limits>
#include <ostream>

#include "regionmem/memory/policies.hpp"
#include "support/memory_reference.hpp"

using namespace regionmem;
using namespace regionmem::memory;
using regionmem_test::RefMemory;
using regionmem_test::RefPolicy;
using Graph = MapGraph<PoseNode2d>;
using Id = std::int64_t;

namespace {

template <class Policy>
struct Sut {
  Graph g;
  WorkingMemory<Graph, Policy> m;
  WorkingMemory<Graph, Policy> twin;
  explicit Sut(MemoryParams p) : m(g, p), twin(g, p) {}
};

template <class WM>
void compare_state(const RefMemory& r, const WM& m) {
  RC_ASSERT(m.wm_size() == r.count(Place::wm));
  RC_ASSERT(m.stm_size() == r.count(Place::stm));
  RC_ASSERT(m.ltm_size() == r.count(Place::ltm));
  RC_ASSERT(m.candidates() == r.in_place(Place::wm));
  RC_ASSERT(m.stm_nodes() == r.in_place(Place::stm));
  std::size_t tracked = 0;
  for (const auto& v : r.nodes) {
    if (!v.tracked) {
      RC_ASSERT(!m.knows(v.id));
      for (Place p : {Place::stm, Place::wm, Place::ltm}) RC_ASSERT(!m.is_in(v.id, p));
      continue;
    }
    ++tracked;
    RC_ASSERT(m.place_of(v.id) == v.place);
    for (Place p : {Place::stm, Place::wm, Place::ltm}) RC_ASSERT(m.is_in(v.id, p) == (v.place == p));
    RC_ASSERT(m.region_of(v.id) == v.region);
    RC_ASSERT(m.weight_of(v.id) == v.weight);
  }
  RC_ASSERT(m.size() == tracked);  // no node lost, none in two places
  // Brute-force region lists (one pass over the reference), oldest first.
  std::map<RegionId, std::array<std::vector<Id>, 3>> lists;
  for (const auto& v : r.nodes)
    if (v.tracked) lists[v.region][static_cast<std::size_t>(v.place)].push_back(v.id);
  std::size_t want_regions = 0;
  for (const auto& [reg, by_place] : lists) {
    for (Place p : {Place::wm, Place::ltm}) {
      std::vector<Id> got;
      m.for_each_in_region(reg, p, [&](Id id) { got.push_back(id); });
      const auto& want = by_place[static_cast<std::size_t>(p)];
      RC_ASSERT(got == want);
      RC_ASSERT(m.region_count(reg, p) == want.size());
      const auto oldest = m.oldest_in_region(reg, p);
      RC_ASSERT(oldest.has_value() == !want.empty());
      if (oldest) RC_ASSERT(*oldest == want.front());
    }
    RC_ASSERT(m.region_count(reg, Place::stm) == by_place[static_cast<std::size_t>(Place::stm)].size());
    want_regions += by_place[static_cast<std::size_t>(Place::wm)].empty() ? 0 : 1;
  }
  std::size_t wm_regions = 0;
  m.for_each_wm_region([&](RegionId reg) {
    ++wm_regions;
    RC_ASSERT(lists.count(reg) == 1 && !lists[reg][static_cast<std::size_t>(Place::wm)].empty());
  });
  RC_ASSERT(wm_regions == want_regions);
  if (r.last_lc) RC_ASSERT(m.last_loop_closure() == std::optional<Id>(r.nodes[*r.last_lc].id));
  else RC_ASSERT(!m.last_loop_closure().has_value());
}

RegionId fresh_region(const RefMemory& r) {
  RegionId mx = 0;
  for (RegionId reg : r.regions())
    if (reg != no_region) mx = std::max(mx, reg + 1);
  return mx;
}

std::vector<RegionId> placed_regions(const RefMemory& r) {
  std::vector<RegionId> out;
  for (RegionId reg : r.regions())
    if (reg != no_region) out.push_back(reg);
  return out;
}

/// Random region moves of tracked nodes (not `skip`), consistent with the model.
void gen_moves(const RefMemory& r, RegionChanges<Id>& ch, std::size_t max_moves, std::optional<Id> skip) {
  std::vector<Id> cands;
  for (const auto& v : r.nodes)
    if (v.tracked && (!skip || v.id != *skip)) cands.push_back(v.id);
  if (cands.empty()) return;
  const auto k = *rc::gen::inRange<std::size_t>(0, max_moves + 1);
  std::vector<Id> used;
  const RegionId fresh = fresh_region(r);
  for (std::size_t i = 0; i < k; ++i) {
    const Id id = *rc::gen::elementOf(cands);
    if (std::find(used.begin(), used.end(), id) != used.end()) continue;
    used.push_back(id);
    const RegionId from = r.nodes[r.age_of(id)].region;
    auto regs = placed_regions(r);
    regs.push_back(fresh);
    const RegionId to = *rc::gen::elementOf(regs);
    if (to == from) continue;
    if (from == no_region) ch.assigned.push_back({id, to});
    else ch.moved.push_back({id, from, to});
    if (to == fresh && std::find(ch.created.begin(), ch.created.end(), fresh) == ch.created.end())
      ch.created.push_back(fresh);
  }
}

/// Regions the changes leave empty (the clusterer reports them as removed).
void fill_removed(const RefMemory& before, const RefMemory& after, RegionChanges<Id>& ch) {
  const auto a = after.regions();
  for (RegionId reg : before.regions())
    if (reg != no_region && a.count(reg) == 0) ch.removed.push_back(reg);
}

/// True when the change set is consistent with the model (for replay after shrinking).
bool changes_valid(const RefMemory& r, const RegionChanges<Id>& ch, std::optional<Id> new_node) {
  auto region = [&](Id id) -> std::optional<RegionId> {
    if (new_node && id == *new_node) return no_region;
    for (const auto& v : r.nodes)
      if (v.id == id) return v.tracked ? std::optional<RegionId>(v.region) : std::nullopt;
    return std::nullopt;
  };
  RefMemory t = r;
  for (const auto& a : ch.assigned) {
    auto cur = region(a.node);
    if (!cur || *cur != no_region) return false;
  }
  for (const auto& mv : ch.moved) {
    auto cur = region(mv.node);
    if (!cur || *cur != mv.from) return false;
  }
  if (new_node) {
    if (std::find_if(t.nodes.begin(), t.nodes.end(), [&](const auto& v) { return v.id == *new_node; }) == t.nodes.end())
      return false;
    t.nodes[t.age_of(*new_node)].tracked = true;
    t.nodes[t.age_of(*new_node)].region = no_region;
  }
  t.apply_changes(ch);
  const auto after = t.regions();
  for (RegionId reg : ch.removed)
    if (after.count(reg) != 0) return false;
  return true;
}

template <class Policy>
using Cmd = rc::state::Command<RefMemory, Sut<Policy>>;

template <class Policy>
struct AddNode : Cmd<Policy> {
  Id id = 0;
  Eigen::Vector2d pos{0, 0};
  std::vector<std::pair<std::size_t, LinkKind>> links;
  bool with_changes = true;
  RegionChanges<Id> ch;
  std::optional<Id> h;
  std::vector<ScoredRegion> scores;
  bool lc = false;

  explicit AddNode(const RefMemory& r) {
    const std::size_t n = r.nodes.size();
    id = 1000 + 7 * static_cast<Id>(n);
    if (n > 0) {
      pos = r.nodes.back().pos + Eigen::Vector2d(*rc::gen::inRange(-4, 5), *rc::gen::inRange(-4, 5));
      if (*rc::gen::inRange(0, 10) < 9) links.emplace_back(n - 1, LinkKind::odometry);
      const int extra = *rc::gen::inRange(0, 3);
      for (int i = 0; i < extra; ++i) {
        const std::size_t a = *rc::gen::inRange<std::size_t>(0, n);
        if (std::find_if(links.begin(), links.end(), [&](const auto& l) { return l.first == a; }) != links.end()) continue;
        links.emplace_back(a, *rc::gen::element(LinkKind::proximity, LinkKind::loop_closure, LinkKind::odometry));
      }
    }
    with_changes = *rc::gen::inRange(0, 10) < 9;
    RefMemory after = r;
    after.nodes.push_back({id, pos, true, Place::stm, no_region, 0});
    if (with_changes) {
      auto regs = placed_regions(r);
      const RegionId fresh = fresh_region(r);
      regs.push_back(fresh);
      const RegionId mine = *rc::gen::elementOf(regs);
      if (mine == fresh) ch.created.push_back(fresh);
      ch.assigned.push_back({id, mine});
      gen_moves(r, ch, 2, id);
      after.apply_changes(ch);
      fill_removed(r, after, ch);
    }
    const auto wm = r.in_place(Place::wm);
    if (!wm.empty() && *rc::gen::inRange(0, 10) < 7) h = *rc::gen::elementOf(wm);
    for (RegionId reg : after.regions()) {
      if (reg == no_region || *rc::gen::inRange(0, 2) == 0) continue;
      scores.push_back({reg, static_cast<float>(*rc::gen::inRange(0, 5)) * 0.25f});
    }
    if (*rc::gen::inRange(0, 4) == 0) scores.push_back({999, 0.6f});  // a region the memory does not know
    lc = h && *rc::gen::inRange(0, 5) == 0;  // a loop closure needs a hypothesis
  }

  void checkPreconditions(const RefMemory& r) const override {
    RC_PRE(std::none_of(r.nodes.begin(), r.nodes.end(), [&](const auto& v) { return v.id == id; }));
    for (const auto& l : links) RC_PRE(l.first < r.nodes.size());
    if (h) {
      const auto wm = r.in_place(Place::wm);
      RC_PRE(std::find(wm.begin(), wm.end(), *h) != wm.end());
    }
    RefMemory t = r;
    push(t);
    if (with_changes) RC_PRE(changes_valid(t, ch, id));
    for (const auto& s : scores) RC_PRE(s.region != no_region);
  }

  void push(RefMemory& r) const {
    r.nodes.push_back({id, pos, false, Place::stm, no_region, 0});
    const std::size_t v = r.nodes.size() - 1;
    for (const auto& [a, kind] : links) r.links.push_back({a, v, kind});
  }

  void apply(RefMemory& r) const override {
    push(r);
    (void)r.step(id, h, scores, with_changes ? &ch : nullptr, lc);
  }

  void run(const RefMemory& r, Sut<Policy>& s) const override {
    RefMemory next = r;
    push(next);
    const auto want = next.step(id, h, scores, with_changes ? &ch : nullptr, lc);

    PoseNode2d node;
    node.id = id;
    node.position = pos;
    s.g.add_node(node);
    for (const auto& [a, kind] : links) s.g.add_link(r.nodes[a].id, id, kind);
    auto in = with_changes ? StepInput<Id>(id, ch) : StepInput<Id>(id);
    in.with_hypothesis(h).with_scores(scores).with_loop_closure(lc);
    const auto d = s.m.step(in);
    const auto d2 = s.twin.step(in);

    RC_ASSERT(d.retrieved == want.retrieved);
    RC_ASSERT(d.transferred == want.transferred);
    RC_ASSERT(d.immune == want.immune);
    RC_ASSERT(d.entered_wm == want.entered_wm);
    // Determinism.
    RC_ASSERT(d2.retrieved == d.retrieved);
    RC_ASSERT(d2.transferred == d.transferred);
    RC_ASSERT(d2.immune == d.immune);
    // Retrievals come only from LTM, transfers only from WM (or the node entering WM now).
    for (Id x : d.retrieved) RC_ASSERT(r.nodes[r.age_of(x)].place == Place::ltm);
    for (Id x : d.transferred) {
      const auto& v = next.nodes[next.age_of(x)];
      RC_ASSERT(v.place == Place::ltm);
      const bool was_wm = std::any_of(r.nodes.begin(), r.nodes.end(),
                                      [&](const auto& nd) { return nd.id == x && nd.tracked && nd.place == Place::wm; });
      RC_ASSERT(was_wm || (d.entered_wm && *d.entered_wm == x));
      // Immune and just-retrieved nodes are never transferred in their step.
      RC_ASSERT(std::find(d.immune.begin(), d.immune.end(), x) == d.immune.end());
      RC_ASSERT(std::find(d.retrieved.begin(), d.retrieved.end(), x) == d.retrieved.end());
    }
    // |WM| <= N whenever enough non-immune nodes exist (RTAB-Map: once WM was within N).
    const bool bounded = next.policy == RefPolicy::region ||
                         (next.policy == RefPolicy::rtabmap && r.count(Place::wm) <= r.capacity);
    if (bounded && s.m.wm_size() > s.m.params().capacity) {
      for (Id x : s.m.candidates()) {
        const bool protected_now = std::find(d.immune.begin(), d.immune.end(), x) != d.immune.end() ||
                                   std::find(d.retrieved.begin(), d.retrieved.end(), x) != d.retrieved.end();
        RC_ASSERT(protected_now);
      }
    }
    // STM nodes are never candidates.
    for (Id x : s.m.stm_nodes()) {
      const auto c = s.m.candidates();
      RC_ASSERT(std::find(c.begin(), c.end(), x) == c.end());
    }
    compare_state(next, s.m);
    compare_state(next, s.twin);
  }

  void show(std::ostream& os) const override {
    os << "AddNode(" << id << " at " << pos.x() << "," << pos.y() << ", links " << links.size() << ", h "
       << (h ? std::to_string(*h) : "-") << ", assigned " << ch.assigned.size() << ", moved " << ch.moved.size()
       << ", scores " << scores.size() << (lc ? ", lc" : "") << ")";
  }
};

template <class Policy>
struct SetWeight : Cmd<Policy> {
  Id id = 0;
  int w = 0;
  explicit SetWeight(const RefMemory& r) {
    std::vector<Id> ids;
    for (const auto& v : r.nodes)
      if (v.tracked) ids.push_back(v.id);
    RC_PRE(!ids.empty());
    id = *rc::gen::elementOf(ids);
    w = *rc::gen::inRange(0, 4);
  }
  void checkPreconditions(const RefMemory& r) const override {
    RC_PRE(std::any_of(r.nodes.begin(), r.nodes.end(), [&](const auto& v) { return v.id == id && v.tracked; }));
  }
  void apply(RefMemory& r) const override { r.nodes[r.age_of(id)].weight = w; }
  void run(const RefMemory& r, Sut<Policy>& s) const override {
    s.m.set_weight(id, w);
    s.twin.set_weight(id, w);
    RC_ASSERT_THROWS_AS(s.m.set_weight(id, -1), invalid_argument);
    compare_state(this->nextState(r), s.m);
  }
  void show(std::ostream& os) const override { os << "SetWeight(" << id << ", " << w << ")"; }
};

template <class Policy>
struct MoveRegions : Cmd<Policy> {
  RegionChanges<Id> ch;
  explicit MoveRegions(const RefMemory& r) {
    gen_moves(r, ch, 3, std::nullopt);
    RefMemory after = r;
    after.apply_changes(ch);
    fill_removed(r, after, ch);
  }
  void checkPreconditions(const RefMemory& r) const override { RC_PRE(changes_valid(r, ch, std::nullopt)); }
  void apply(RefMemory& r) const override { r.apply_changes(ch); }
  void run(const RefMemory& r, Sut<Policy>& s) const override {
    s.m.apply_region_changes(ch);
    s.twin.apply_region_changes(ch);
    compare_state(this->nextState(r), s.m);
  }
  void show(std::ostream& os) const override {
    os << "MoveRegions(assigned " << ch.assigned.size() << ", moved " << ch.moved.size() << ")";
  }
};

/// A step with bad input: the node is added to the graph, the step throws, the memory is
/// unchanged (the node stays untracked).
template <class Policy>
struct BadStep : Cmd<Policy> {
  Id id = 0;
  int kind = 0;
  RegionChanges<Id> ch;
  std::optional<Id> h;
  std::vector<ScoredRegion> scores;
  explicit BadStep(const RefMemory& r) {
    id = 1000 + 7 * static_cast<Id>(r.nodes.size());
    kind = *rc::gen::inRange(0, 5);
    std::vector<Id> tracked, non_wm;
    for (const auto& v : r.nodes)
      if (v.tracked) {
        tracked.push_back(v.id);
        if (v.place != Place::wm) non_wm.push_back(v.id);
      }
    if (kind == 1 && tracked.empty()) kind = 0;
    if (kind == 2 && non_wm.empty()) kind = 0;
    switch (kind) {
      case 0: scores.push_back({1, std::numeric_limits<float>::quiet_NaN()}); break;
      case 1: {  // a move whose `from` is wrong
        const Id x = *rc::gen::elementOf(tracked);
        const RegionId cur = r.nodes[r.age_of(x)].region;
        ch.moved.push_back({x, cur == 5 ? 6u : 5u, 7});
        break;
      }
      case 2: h = *rc::gen::elementOf(non_wm); break;
      case 3: scores = {{2, 0.5f}, {2, 0.25f}}; break;
      case 4: ch.assigned.push_back({id, 3}); ch.removed.push_back(3); break;  // removed but not empty
    }
  }
  void checkPreconditions(const RefMemory& r) const override {
    RC_PRE(std::none_of(r.nodes.begin(), r.nodes.end(), [&](const auto& v) { return v.id == id; }));
    if (kind == 1) {
      RC_PRE(std::any_of(r.nodes.begin(), r.nodes.end(), [&](const auto& v) { return v.id == ch.moved[0].node && v.tracked; }));
      RC_PRE(r.nodes[r.age_of(ch.moved[0].node)].region != ch.moved[0].from);
    }
    if (kind == 2) {
      RC_PRE(std::any_of(r.nodes.begin(), r.nodes.end(),
                         [&](const auto& v) { return v.id == *h && v.tracked && v.place != Place::wm; }));
    }
  }
  void apply(RefMemory& r) const override { r.nodes.push_back({id, Eigen::Vector2d(0, 0), false, Place::stm, no_region, 0}); }
  void run(const RefMemory& r, Sut<Policy>& s) const override {
    PoseNode2d node;
    node.id = id;
    s.g.add_node(node);
    auto in = kind == 1 || kind == 4 ? StepInput<Id>(id, ch) : StepInput<Id>(id);
    in.with_hypothesis(h).with_scores(scores);
    bool threw = false;
    try {
      (void)s.m.step(in);
    } catch (const regionmem::error&) {
      threw = true;
    }
    RC_ASSERT(threw);
    compare_state(this->nextState(r), s.m);
    // A tracked node stepped again is a duplicate.
    if (!s.m.candidates().empty()) RC_ASSERT_THROWS_AS(s.m.step(StepInput<Id>(s.m.candidates().front())), duplicate_id);
  }
  void show(std::ostream& os) const override { os << "BadStep(kind " << kind << ")"; }
};

template <class Policy>
void run_model(RefPolicy which) {
  const auto capacity = *rc::gen::inRange<std::size_t>(1, 13);
  const auto stm = *rc::gen::inRange<std::size_t>(0, 5);
  RefMemory model;
  model.policy = which;
  model.capacity = capacity;
  model.stm_size = stm;
  Sut<Policy> sut(MemoryParams{capacity, stm});
  rc::state::check(model, sut,
                   rc::state::gen::execOneOfWithArgs<AddNode<Policy>, AddNode<Policy>, AddNode<Policy>, AddNode<Policy>,
                                                     SetWeight<Policy>, MoveRegions<Policy>, BadStep<Policy>>());
}

}  // namespace

TEST_CASE("memory model: RegionPolicy matches the reference", "[memory][model]") {
  rc::prop("region", [] { run_model<RegionPolicy>(RefPolicy::region); });
}

TEST_CASE("memory model: ProximityPolicy (RtabmapPolicy before the faithful local retrieval) matches the reference", "[memory][model]") {
  rc::prop("rtabmap", [] { run_model<ProximityPolicy>(RefPolicy::rtabmap); });
}

TEST_CASE("memory model: UnboundedPolicy matches the reference", "[memory][model]") {
  rc::prop("unbounded", [] { run_model<UnboundedPolicy>(RefPolicy::unbounded); });
}
