// SPDX-License-Identifier: BSD-3-Clause
// Asynchronous loads (MemoryParams::load_timeout >= 1): step() retrieves pending loads that the
// host confirms (confirm_loaded) or fails (load_failed); unsettled ones time out back to LTM.
// Property tests drive random steps with random confirm / fail / delay interleavings and check,
// after every call: every node in exactly one place and the region counts equal brute force; the
// pending loads are WM nodes, never candidates, and candidates + pending = WM; a failed or
// timed-out load is in LTM and not counted in WM; no pending load is older than the timeout;
// |WM| <= N; bad calls (not pending, listed twice, unknown, synchronous mode) throw and change
// nothing; a save / load round trip (snapshot and JSON) keeps the pending loads. With every load
// confirmed right after its step, decisions and candidates equal the synchronous memory's.
#include <rapidcheck/catch.h>
#include <catch2/catch.hpp>

#include <algorithm>
#include <set>
#include <vector>

#include "regionmem/io/memory_json.hpp"
#include "regionmem/memory/policies.hpp"

using namespace regionmem;
using namespace regionmem::memory;
using Graph = MapGraph<PoseNode2d>;
using Id = std::int64_t;
using Ids = std::vector<Id>;
using Memory = WorkingMemory<Graph, RegionPolicy>;

namespace {

/// A host's world: a random walk on a 6 x 6 grid of places (revisits), one region per place.
struct World {
  Graph g;
  std::vector<Id> ids;
  int x = 0, y = 0;
  RegionId region(int px, int py) const { return static_cast<RegionId>(px * 6 + py); }
  /// Adds the next node of the walk and returns its region.
  RegionId add(int move) {
    const int dx[] = {1, -1, 0, 0};
    const int dy[] = {0, 0, 1, -1};
    x = std::clamp(x + dx[move % 4], 0, 5);
    y = std::clamp(y + dy[move % 4], 0, 5);
    const Id id = static_cast<Id>(ids.size());
    PoseNode2d n;
    n.id = id;
    n.position = {x * 20.0, y * 20.0};
    g.add_node(n);
    if (id > 0) g.add_link(id - 1, id, LinkKind::odometry);
    ids.push_back(id);
    return region(x, y);
  }
};

/// Every invariant of the memory, by brute force over the graph's nodes.
void check_invariants(const Memory& m, const World& w) {
  std::size_t n_wm = 0, n_ltm = 0, n_stm = 0;
  std::map<std::pair<RegionId, int>, std::size_t> count;
  for (Id id : w.ids) {
    if (!m.knows(id)) continue;
    int places = 0;
    for (Place p : {Place::stm, Place::wm, Place::ltm}) places += m.is_in(id, p) ? 1 : 0;
    RC_ASSERT(places == 1);
    const Place p = m.place_of(id);
    ++count[{m.region_of(id), static_cast<int>(p)}];
    n_wm += p == Place::wm;
    n_ltm += p == Place::ltm;
    n_stm += p == Place::stm;
  }
  RC_ASSERT(n_wm == m.wm_size());
  RC_ASSERT(n_ltm == m.ltm_size());
  RC_ASSERT(n_stm == m.stm_size());
  for (const auto& [key, c] : count) RC_ASSERT(m.region_count(key.first, static_cast<Place>(key.second)) == c);
  const Ids cand = m.candidates();
  const Ids pend = m.pending_loads();
  RC_ASSERT(cand.size() + pend.size() == m.wm_size());
  RC_ASSERT(pend.size() == m.pending_count());
  for (Id id : pend) {
    RC_ASSERT(m.is_in(id, Place::wm));
    RC_ASSERT(m.is_pending(id));
    RC_ASSERT(std::find(cand.begin(), cand.end(), id) == cand.end());
    RC_ASSERT(m.state().clock() - 1 - m.state().load_issued_at(id) <= m.params().load_timeout);
  }
  for (Id id : cand) RC_ASSERT(m.is_in(id, Place::wm) && !m.is_pending(id));
  RC_ASSERT(m.wm_size() <= m.params().capacity);
}

/// One step of the world's newest node with scores that favour the current place's region.
Decision<Id> step(Memory& m, World& w, RegionId r, std::optional<Id> hypothesis) {
  RegionChanges<Id> ch;
  if (m.region_count(r, Place::stm) + m.region_count(r, Place::wm) + m.region_count(r, Place::ltm) == 0)
    ch.created.push_back(r);
  ch.assigned.push_back({w.ids.back(), r});
  std::vector<ScoredRegion> scores;
  for (RegionId k = 0; k < 36; ++k) scores.push_back({k, k == r ? 0.9f : 0.1f / static_cast<float>(1 + k % 7)});
  return m.step(StepInput<Id>(w.ids.back(), ch).with_scores(scores).with_hypothesis(hypothesis));
}

/// A bad call throws `E` and leaves the memory as it was.
template <class E, class F>
void refused(Memory& m, F&& f) {
  const auto before = m.snapshot();
  RC_ASSERT_THROWS_AS(f(), E);
  RC_ASSERT(m.snapshot() == before);
}

}  // namespace

TEST_CASE("async loads: random confirm / fail / delay interleavings keep every invariant", "[async]") {
  static std::size_t loads = 0, expired = 0, failed = 0;  // over all cases: the interleavings happen
  rc::prop("invariants", [] {
    MemoryParams p;
    p.capacity = *rc::gen::inRange<std::size_t>(3, 12);
    p.stm_size = *rc::gen::inRange<std::size_t>(0, 4);
    p.max_loads = *rc::gen::inRange<std::size_t>(0, 5);
    p.load_timeout = *rc::gen::inRange<std::size_t>(1, 4);
    World w;
    Memory m(w.g, p);
    const int steps = *rc::gen::inRange(20, 80);
    for (int s = 0; s < steps; ++s) {
      const RegionId r = w.add(*rc::gen::inRange(0, 4));
      const Ids cand = m.candidates();
      std::optional<Id> h;
      if (!cand.empty() && *rc::gen::arbitrary<bool>()) h = cand[*rc::gen::inRange<std::size_t>(0, cand.size())];
      if (const Ids pend = m.pending_loads(); !pend.empty()) {  // a pending node is never a hypothesis
        const Id bad = pend[*rc::gen::inRange<std::size_t>(0, pend.size())];
        refused<invalid_argument>(m, [&] { (void)step(m, w, r, bad); });
      }
      const auto pending_before = m.pending_loads();
      const Decision<Id> d = step(m, w, r, h);
      for (Id id : d.expired) {
        RC_ASSERT(std::find(pending_before.begin(), pending_before.end(), id) != pending_before.end());
        const bool again = std::find(d.retrieved.begin(), d.retrieved.end(), id) != d.retrieved.end();
        RC_ASSERT((again ? m.is_pending(id) : m.is_in(id, Place::ltm)));
      }
      for (Id id : d.retrieved) RC_ASSERT(m.is_pending(id));
      loads += d.retrieved.size();
      expired += d.expired.size();
      RC_ASSERT(p.max_loads == 0 || d.retrieved.size() <= p.max_loads);
      check_invariants(m, w);
      // The host settles some loads (any subset, any order of calls); the others wait.
      Ids pend = m.pending_loads();
      for (Id id : pend) {
        const int what = *rc::gen::inRange(0, 3);  // 0 confirm, 1 fail, 2 wait
        if (what == 2) continue;
        const std::size_t wm = m.wm_size();
        const Ids one{id};
        if (what == 0) {
          m.confirm_loaded(one);
          RC_ASSERT(m.is_in(id, Place::wm) && !m.is_pending(id));
          RC_ASSERT(m.wm_size() == wm);
        } else {
          m.load_failed(one);
          ++failed;
          RC_ASSERT(m.is_in(id, Place::ltm) && !m.is_pending(id));
          RC_ASSERT(m.wm_size() == wm - 1);
        }
        refused<invalid_argument>(m, [&] { m.confirm_loaded(one); });  // no longer pending
        refused<invalid_argument>(m, [&] { m.load_failed(one); });
        check_invariants(m, w);
      }
      if (const Ids left = m.pending_loads(); !left.empty()) {
        const Ids twice{left[0], left[0]};
        refused<invalid_argument>(m, [&] { m.confirm_loaded(twice); });
        const Ids with_unknown{left[0], 100000};
        refused<unknown_id>(m, [&] { m.load_failed(with_unknown); });
        // Save / load keeps the pending loads.
        Memory copy(w.g, p);
        copy.import_state(m.snapshot());
        RC_ASSERT(copy.snapshot() == m.snapshot());
        RC_ASSERT(copy.candidates() == m.candidates());
      }
    }
  });
  CHECK(loads > 100);
  CHECK(expired > 10);
  CHECK(failed > 10);
}

TEST_CASE("async loads: confirmed within one step, decisions equal the synchronous memory's", "[async]") {
  rc::prop("same decisions", [] {
    MemoryParams p;
    p.capacity = *rc::gen::inRange<std::size_t>(3, 12);
    p.stm_size = *rc::gen::inRange<std::size_t>(0, 4);
    p.max_loads = *rc::gen::inRange<std::size_t>(0, 5);
    MemoryParams pa = p;
    pa.load_timeout = 1;
    World w;
    Memory sync(w.g, p), async(w.g, pa);
    const int steps = *rc::gen::inRange(20, 80);
    for (int s = 0; s < steps; ++s) {
      const RegionId r = w.add(*rc::gen::inRange(0, 4));
      RC_ASSERT(sync.candidates() == async.candidates());
      const Ids cand = sync.candidates();
      std::optional<Id> h;
      if (!cand.empty() && *rc::gen::arbitrary<bool>()) h = cand[*rc::gen::inRange<std::size_t>(0, cand.size())];
      const auto a = step(sync, w, r, h);
      const auto b = step(async, w, r, h);
      RC_ASSERT(a == b);
      async.confirm_loaded(b.retrieved);
      RC_ASSERT(async.pending_count() == 0u);
    }
  });
}

TEST_CASE("async loads: a load not settled within load_timeout steps goes back to LTM", "[async]") {
  for (std::size_t k : {1u, 2u, 5u}) {
    MemoryParams p;
    p.capacity = 10;
    p.stm_size = 0;
    p.load_timeout = k;
    World w;
    Memory m(w.g, p);
    // Fill one region, leave it (its nodes go to LTM), come back: the first revisit retrieves.
    std::optional<Id> issued;
    std::size_t issued_at = 0;
    for (int s = 0; s < 80 && !issued; ++s) {
      const RegionId r = w.add(s < 4 ? 2 : (s < 40 ? 0 : 1));
      const auto d = step(m, w, r, std::nullopt);
      if (!d.retrieved.empty()) {
        issued = d.retrieved.front();
        issued_at = static_cast<std::size_t>(s);
      }
    }
    REQUIRE(issued);
    REQUIRE(m.is_pending(*issued));
    for (std::size_t s = issued_at + 1;; ++s) {
      const RegionId r = w.add(3);
      const auto d = step(m, w, r, std::nullopt);
      const bool expired = std::find(d.expired.begin(), d.expired.end(), *issued) != d.expired.end();
      CHECK(expired == (s == issued_at + k + 1));
      if (expired) {  // back in LTM, or retrieved again by this step: then a new pending load
        const bool again = std::find(d.retrieved.begin(), d.retrieved.end(), *issued) != d.retrieved.end();
        CHECK(m.is_pending(*issued) == again);
        CHECK(m.is_in(*issued, again ? Place::wm : Place::ltm));
        if (again) CHECK(m.state().load_issued_at(*issued) == s);
        break;
      }
      REQUIRE(m.is_pending(*issued));
      const Ids c = m.candidates();
      CHECK(std::find(c.begin(), c.end(), *issued) == c.end());
    }
  }
}

TEST_CASE("async loads: a removed pending load leaves the pending list and WM", "[async][removal]") {
  MemoryParams p;
  p.capacity = 10;
  p.stm_size = 0;
  p.load_timeout = 3;
  World w;
  Memory m(w.g, p);
  std::optional<Id> issued;
  for (int s = 0; s < 80 && !issued; ++s) {
    const RegionId r = w.add(s < 4 ? 2 : (s < 40 ? 0 : 1));
    const auto d = step(m, w, r, std::nullopt);
    if (!d.retrieved.empty()) issued = d.retrieved.front();
  }
  REQUIRE(issued);
  REQUIRE(m.is_pending(*issued));
  const std::size_t pending = m.pending_count(), wm = m.wm_size();
  m.remove_node(*issued);
  CHECK_FALSE(m.knows(*issued));
  CHECK_FALSE(m.is_pending(*issued));
  CHECK(m.pending_count() == pending - 1);
  CHECK(m.wm_size() == wm - 1);
  const Ids gone{*issued};
  CHECK_THROWS_AS(m.confirm_loaded(gone), unknown_id);
  const RegionId r = w.add(3);
  const auto d = step(m, w, r, std::nullopt);  // the next step neither expires nor counts the removed load
  CHECK(std::find(d.expired.begin(), d.expired.end(), *issued) == d.expired.end());
  CHECK(m.wm_size() <= p.capacity);
}

TEST_CASE("async loads: synchronous mode refuses the calls; JSON keeps the pending loads", "[async]") {
  World w;
  MemoryParams p;
  p.capacity = 10;
  p.stm_size = 0;
  Memory sync(w.g, p);
  const Ids none;
  CHECK_THROWS_AS(sync.confirm_loaded(none), invalid_argument);
  CHECK_THROWS_AS(sync.load_failed(none), invalid_argument);
  CHECK(io::memory_to_json(sync).contains("load_timeout") == false);

  p.load_timeout = 3;
  Memory m(w.g, p);
  for (int s = 0; s < 80 && m.pending_count() == 0; ++s) (void)step(m, w, w.add(s < 4 ? 2 : (s < 40 ? 0 : 1)), {});
  REQUIRE(m.pending_count() > 0);
  const auto j = io::memory_to_json(m);
  CHECK(j.at("load_timeout") == 3);
  CHECK(j.at("pending").size() == m.pending_count());
  Memory back(w.g, p);
  io::load_memory(j, back);
  CHECK(back.snapshot() == m.snapshot());
  CHECK(back.pending_loads() == m.pending_loads());

  auto bad = j;  // a pending load that is not a WM node
  bad["pending"][0][0] = m.ltm_size() > 0 ? [&] {
    for (Id id : w.ids)
      if (m.is_in(id, Place::ltm)) return id;
    return Id{0};
  }()
                                          : Id{100000};
  const auto before = back.snapshot();
  CHECK_THROWS_AS(io::load_memory(bad, back), format_error);
  CHECK(back.snapshot() == before);
  auto unsync = j;  // pending loads with synchronous params
  unsync.erase("load_timeout");
  CHECK_THROWS_AS(io::load_memory(unsync, back, io::LoadParams::adopt), format_error);
  CHECK(back.snapshot() == before);
}

TEST_CASE("localize_step: a memory step that adds no node keeps every invariant", "[localize]") {
  rc::prop("localization", [] {
    MemoryParams p;
    p.capacity = *rc::gen::inRange<std::size_t>(3, 12);
    p.stm_size = *rc::gen::inRange<std::size_t>(0, 4);
    p.max_loads = *rc::gen::inRange<std::size_t>(0, 5);
    p.load_timeout = *rc::gen::inRange<std::size_t>(0, 2);
    World w;
    Memory m(w.g, p);
    for (int s = 0; s < 40; ++s) (void)step(m, w, w.add(*rc::gen::inRange(0, 4)), std::nullopt);
    const std::size_t tracked = m.size();
    const Ids stm = m.stm_nodes();
    const int queries = *rc::gen::inRange(5, 40);
    for (int q = 0; q < queries; ++q) {
      const Id anchor = w.ids[*rc::gen::inRange<std::size_t>(0, w.ids.size())];
      const Ids cand = m.candidates();
      std::optional<Id> h;
      if (!cand.empty() && *rc::gen::arbitrary<bool>()) h = cand[*rc::gen::inRange<std::size_t>(0, cand.size())];
      const RegionId r = static_cast<RegionId>(*rc::gen::inRange(0, 36));
      std::vector<ScoredRegion> scores{{r, 0.9f}};
      if (const Ids pend = m.pending_loads(); !pend.empty())
        refused<invalid_argument>(
            m, [&] { (void)m.localize_step(StepInput<Id>(anchor).with_scores(scores).with_hypothesis(pend.front())); });
      refused<unknown_id>(m, [&] { (void)m.localize_step(StepInput<Id>(Id{100000}).with_scores(scores)); });
      const auto clock = m.state().clock();
      const auto d = m.localize_step(StepInput<Id>(anchor).with_scores(scores).with_hypothesis(h));
      RC_ASSERT(!d.entered_wm);
      RC_ASSERT(m.size() == tracked);   // no node added
      RC_ASSERT(m.stm_nodes() == stm);  // STM untouched
      RC_ASSERT(m.state().clock() == clock + 1);
      for (Id id : d.retrieved) RC_ASSERT(m.is_in(id, Place::wm));
      for (Id id : d.transferred) RC_ASSERT(m.is_in(id, Place::ltm));
      if (p.load_timeout == 0) {
        const Ids after = m.candidates();
        for (Id id : d.retrieved) RC_ASSERT(std::find(after.begin(), after.end(), id) != after.end());
      } else {
        m.confirm_loaded(d.retrieved);
      }
      check_invariants(m, w);
    }
  });
}
