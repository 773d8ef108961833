// SPDX-License-Identifier: BSD-3-Clause
// Removal and merging through the layers: the graph (tombstones, no dangling link, exact undo),
// against a flat reference model under random interleavings.
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <numbers>
#include <optional>
#include <set>
#include <utility>
#include <vector>

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/eval/rehearsal.hpp"
#include "regionmem/graph/map_graph.hpp"
#include "support/pose_node.hpp"
#include "regionmem/io/region_memory_json.hpp"
#include "regionmem/predict/baselines.hpp"

using namespace regionmem;
using Graph = MapGraph<PoseNode2d>;
using Clusterer = clustering::ScatteringClusterer<Graph>;

namespace {
using regionmem_test::node;

/// The flat reference: live ids and the set of links as ordered pairs.
struct FlatGraph {
  std::set<std::int64_t> live;
  std::set<std::int64_t> retired;
  std::set<std::pair<std::int64_t, std::int64_t>> links;
  static std::pair<std::int64_t, std::int64_t> key(std::int64_t a, std::int64_t b) {
    return a < b ? std::pair{a, b} : std::pair{b, a};
  }
};

/// Every invariant of the graph against the reference: same live nodes, same links, no link to a
/// removed node, symmetric adjacency, counts.
void check_graph(const Graph& g, const FlatGraph& ref) {
  RC_ASSERT(g.live_count() == ref.live.size());
  RC_ASSERT(g.removed_count() == ref.retired.size());
  RC_ASSERT(g.link_count() == ref.links.size());
  std::size_t ends = 0;
  for (Graph::index_type i = 0; i < g.size(); ++i) {
    const auto id = g.id_at(i);
    RC_ASSERT(g.alive_at(i) == (ref.live.count(id) == 1));
    RC_ASSERT(g.contains(id) == g.alive_at(i));
    g.for_each_neighbor_at(i, [&](Graph::index_type to, LinkKind) {
      RC_ASSERT(g.alive_at(to));
      RC_ASSERT(ref.links.count(FlatGraph::key(id, g.id_at(to))) == 1);
      ++ends;
    });
  }
  RC_ASSERT(ends == 2 * ref.links.size());
  std::set<std::pair<std::int64_t, std::int64_t>> listed;
  for (const auto& l : g.links()) listed.insert(FlatGraph::key(l.a, l.b));
  RC_ASSERT(listed == ref.links);
}

/// No dangling link: every link of a live node ends at a live node, and the adjacency is symmetric.
void check_graph_links(const Graph& g) {
  std::size_t ends = 0;
  for (Graph::index_type i = 0; i < g.size(); ++i)
    g.for_each_neighbor_at(i, [&](Graph::index_type to, LinkKind) {
      RC_ASSERT(g.alive_at(i) && g.alive_at(to));
      RC_ASSERT(g.linked(g.id_at(to), g.id_at(i)));
      ++ends;
    });
  RC_ASSERT(ends == 2 * g.link_count());
}
}  // namespace

TEST_CASE("removal: graph tombstones keep indices, retire ids, drop links", "[removal][graph]") {
  Graph g;
  for (int i = 0; i < 5; ++i) g.add_node(node(10 + i, i, 0));
  for (int i = 0; i < 4; ++i) g.add_link(10 + i, 11 + i, LinkKind::odometry);
  g.add_link(10, 14, LinkKind::loop_closure);
  CHECK_THROWS_AS(g.remove_link(10, 12), invalid_argument);  // no such link
  CHECK_THROWS_AS(g.remove_link(10, 99), unknown_id);
  CHECK_THROWS_AS(g.remove_link(10, 10), invalid_argument);
  const auto rl = g.remove_link(14, 10);
  CHECK(rl.kind == LinkKind::loop_closure);
  CHECK_FALSE(g.linked(10, 14));
  CHECK(g.link_count() == 4);
  const auto rn = g.remove_node(12);
  CHECK(rn.links(g).size() == 2);
  CHECK_FALSE(g.contains(12));
  CHECK(g.live_count() == 4);
  CHECK(g.size() == 5);
  CHECK(g.index_of(13) == 3);  // indices of the others never change
  CHECK(g.degree(11) == 1);
  CHECK(g.link_count() == 2);
  CHECK_THROWS_AS(g.remove_node(12), unknown_id);
  CHECK_THROWS_AS(g.index_of(12), unknown_id);
  CHECK_THROWS_AS(g.add_node(node(12, 0, 0)), duplicate_id);  // a removed id is retired
  CHECK_THROWS_AS(g.add_link(11, 12, LinkKind::odometry), unknown_id);
  g.add_node(node(15, 5, 0));  // the consecutive numbering goes on
  CHECK(g.consecutive_ids());
  CHECK(g.index_of(15) == 5);
}

TEST_CASE("removal: graph undo puts links back in their order", "[removal][graph]") {
  Graph g;
  for (int i = 0; i < 6; ++i) g.add_node(node(i, i, 0));
  for (int i = 1; i < 6; ++i) g.add_link(0, i, LinkKind::proximity);  // node 0 on the heap
  g.add_link(2, 3, LinkKind::odometry);
  const auto before = g.links();
  auto r = g.remove_node(2);
  CHECK(g.degree(0) == 4);
  g.undo_remove_node(std::move(r));
  CHECK(g.links() == before);
  CHECK(g.contains(2));
  const auto l = g.remove_link(0, 3);
  g.undo_remove_link(l);
  CHECK(g.links() == before);
}

TEST_CASE("removal: graph property, random add / link / remove against a flat model", "[removal][graph]") {
  rc::prop("no dangling link, same nodes and links as the reference", [] {
    Graph g;
    FlatGraph ref;
    std::int64_t next = 0;
    const int steps = *rc::gen::inRange(1, 120);
    for (int s = 0; s < steps; ++s) {
      const int op = *rc::gen::inRange(0, 10);
      if (op < 3 || ref.live.empty()) {
        // Ids are mostly consecutive, sometimes jump (the sparse index).
        next += *rc::gen::weightedElement<int>({{9, 1}, {1, 7}});
        g.add_node(node(next, static_cast<double>(next), 0.0));
        ref.live.insert(next);
        continue;
      }
      const std::vector<std::int64_t> ids(ref.live.begin(), ref.live.end());
      const auto a = *rc::gen::elementOf(ids);
      const auto b = *rc::gen::elementOf(ids);
      if (op < 6) {
        const bool added = a != b && g.add_link(a, b, LinkKind::loop_closure);
        RC_ASSERT(added == (a != b && ref.links.insert(FlatGraph::key(a, b)).second));
      } else if (op < 8) {
        if (a != b && ref.links.count(FlatGraph::key(a, b))) {
          g.remove_link(a, b);
          ref.links.erase(FlatGraph::key(a, b));
        } else {
          const auto links = g.links();
          RC_ASSERT_THROWS_AS(g.remove_link(a, b), invalid_argument);
          RC_ASSERT(g.links() == links);
        }
      } else {
        g.remove_node(a);
        ref.live.erase(a);
        ref.retired.insert(a);
        for (auto it = ref.links.begin(); it != ref.links.end();)
          it = (it->first == a || it->second == a) ? ref.links.erase(it) : std::next(it);
        RC_ASSERT_THROWS_AS(g.remove_node(a), unknown_id);
      }
      check_graph(g, ref);
    }
  });
}

namespace {
/// Every invariant of the clusterer, brute force: the regions partition the live clustered nodes,
/// each region is connected through intra-region links, and every statistic equals a
/// recomputation from the positions (m_tot from every link between clustered nodes: positions
/// never move in these tests, so a link's length now is its length when it was counted).
void check_clusterer(const Graph& g, const Clusterer& c) {
  std::set<std::int64_t> seen;
  for (const RegionId r : c.regions()) {
    const auto mem = c.members(r);
    RC_ASSERT(!mem.empty());
    Eigen::Vector2d sum = Eigen::Vector2d::Zero();
    double sq = 0.0, mesh = 0.0;
    for (const auto id : mem) {
      RC_ASSERT(g.contains(id));
      RC_ASSERT(seen.insert(id).second);
      RC_ASSERT(c.region_of(id) == r);
      sum += g.position(id);
    }
    const Eigen::Vector2d centroid = sum / static_cast<double>(mem.size());
    RC_ASSERT((c.centroid(r) - centroid).norm() <= 1e-9 * (1 + centroid.norm()));
    for (const auto id : mem) {
      double best = std::numeric_limits<double>::infinity();
      for (const auto o : mem) {
        const double d = (g.position(o) - g.position(id)).norm();
        if (o != id && d > 0) best = std::min(best, d);
      }
      const double gap = std::isinf(best) ? 0.0 : best;
      RC_ASSERT(std::abs(c.gap(id) - gap) <= 1e-12);
      mesh += gap;
      sq += (g.position(id) - centroid).squaredNorm();
    }
    if (mem.size() > 1) {
      const double n = static_cast<double>(mem.size());
      const double req = clustering::hexagonal_packing_constant * (mesh / n) * std::sqrt(n);
      const double s = sq / (req + c.params().epsilon);
      RC_ASSERT(std::abs(c.scattering(r) - s) <= 1e-7 * (1 + s));
    }
    // Connected through links inside the region.
    std::set<std::int64_t> reached{mem[0]};
    std::vector<std::int64_t> stack{mem[0]};
    while (!stack.empty()) {
      const auto u = stack.back();
      stack.pop_back();
      for (const auto& nb : g.neighbors(u))
        if (c.contains(nb.id) && c.region_of(nb.id) == r && reached.insert(nb.id).second) stack.push_back(nb.id);
    }
    RC_ASSERT(reached.size() == mem.size());
  }
  RC_ASSERT(seen.size() == c.node_count());
  RC_ASSERT(c.region_count() == c.regions().size());
  double len = 0.0;
  std::size_t links = 0;
  for (const auto& l : g.links())
    if (c.contains(l.a) && c.contains(l.b)) {
      len += (g.position(l.a) - g.position(l.b)).norm();
      ++links;
    }
  RC_ASSERT(c.link_count() == links);
  const double m_tot = links == 0 ? 0.0 : len / static_cast<double>(links);
  RC_ASSERT(std::abs(c.global_mesh() - m_tot) <= 1e-9 * (1 + m_tot));
  // The state rebuilds the same clusterer (member order may differ: sums agree to rounding).
  const auto back = Clusterer::from_state(g, c.state());
  RC_ASSERT(back.state() == c.state());
  for (const RegionId r : c.regions())
    RC_ASSERT(std::abs(back.scattering(r) - c.scattering(r)) <= 1e-9 * (1 + c.scattering(r)));
}

/// Graph and clusterer driven together, the way RegionMemory drives them.
struct Clustered {
  Graph g;
  Clusterer c;
  explicit Clustered(clustering::ScatteringParams p) : c(g, p) {}
  void add(std::int64_t id, Eigen::Vector2d p, std::optional<std::int64_t> link_to) {
    PoseNode2d n = node(id, p.x(), p.y());
    g.add_node(n);
    if (link_to) g.add_link(*link_to, id, LinkKind::odometry);
    (void)c.add_node(id);
  }
  bool link(std::int64_t a, std::int64_t b) {
    if (a == b || g.linked(a, b)) return false;
    g.add_link(a, b, LinkKind::loop_closure);
    (void)c.add_link(a, b);
    return true;
  }
  RegionChanges<std::int64_t> unlink(std::int64_t a, std::int64_t b) {
    g.remove_link(a, b);
    return c.remove_link(a, b);
  }
  RegionChanges<std::int64_t> remove(std::int64_t v) {
    const auto r = g.remove_node(v);
    std::vector<std::int64_t> former;
    for (const auto& nb : r.links(g)) former.push_back(nb.id);
    return c.remove_node(v, former);
  }
  /// RTAB-Map's rehearsal on the graph: `into` inherits the links of `from`, which goes.
  RegionChanges<std::int64_t> merge(std::int64_t from, std::int64_t into) {
    std::vector<std::int64_t> gained;
    for (const auto& nb : g.neighbors(from))
      if (nb.id != into && !g.linked(into, nb.id)) gained.push_back(nb.id);
    for (const auto u : gained) g.add_link(into, u, LinkKind::loop_closure);
    const auto r = g.remove_node(from);
    std::vector<std::int64_t> former;
    for (const auto& nb : r.links(g)) former.push_back(nb.id);
    return c.merge_nodes(from, into, former, gained);
  }
};

clustering::ScatteringParams removal_params(bool dynamic) {
  clustering::ScatteringParams p;
  p.desired_cardinality = 6;
  p.radius_upper_bound = 8;
  p.mode = dynamic ? clustering::ClusteringMode::dynamic_regions : clustering::ClusteringMode::static_regions;
  return p;
}
}  // namespace

TEST_CASE("removal: a region held together by one link splits in two", "[removal][clustering]") {
  auto p = removal_params(false);
  p.desired_cardinality = 30;
  Clustered m(p);
  for (int i = 0; i < 6; ++i) m.add(i, {0.5 * i, 0.0}, i > 0 ? std::optional<std::int64_t>(i - 1) : std::nullopt);
  REQUIRE(m.c.region_count() == 1);
  const auto ch = m.unlink(1, 2);
  REQUIRE(m.c.region_count() == 2);
  REQUIRE(ch.created.size() == 1);
  CHECK(ch.moved.size() == 2);  // the smaller part {0, 1} leaves; {2..5} keeps the id
  CHECK(m.c.region_of(0) == ch.created[0]);
  CHECK(m.c.region_of(5) == 0);
  const auto ch2 = m.remove(0);
  CHECK(ch2.created.empty());
  const auto ch3 = m.remove(1);
  REQUIRE(ch3.removed.size() == 1);
  CHECK(ch3.removed[0] == ch.created[0]);
  CHECK(m.c.node_count() == 4);
  CHECK(m.c.state().retired_regions == std::vector<RegionId>{ch.created[0]});
  CHECK(Clusterer::from_state(m.g, m.c.state()).state() == m.c.state());
}

TEST_CASE("removal: clusterer refuses inconsistent removals and stays unchanged", "[removal][clustering]") {
  Clustered m(removal_params(true));
  for (int i = 0; i < 4; ++i) m.add(i, {1.0 * i, 0.0}, i > 0 ? std::optional<std::int64_t>(i - 1) : std::nullopt);
  const auto before = m.c.state();
  CHECK_THROWS_AS(m.c.remove_link(0, 1), invalid_argument);  // the graph still links them
  CHECK_THROWS_AS(m.c.remove_link(0, 9), unknown_id);
  CHECK_THROWS_AS(m.c.remove_node(2, std::vector<std::int64_t>{1, 3}), invalid_argument);  // still in the graph
  CHECK_THROWS_AS(m.c.remove_node(9, std::vector<std::int64_t>{}), unknown_id);
  const auto r = m.g.remove_node(2);
  CHECK_THROWS_AS(m.c.remove_node(2, std::vector<std::int64_t>{1}), invalid_argument);  // one former neighbour missing
  CHECK_THROWS_AS(m.c.remove_node(2, std::vector<std::int64_t>{1, 1}), invalid_argument);
  CHECK(m.c.state() == before);
  CHECK_NOTHROW(m.c.remove_node(2, std::vector<std::int64_t>{1, 3}));
  CHECK(m.c.node_count() == 3);
  CHECK(m.c.region_count() >= 2);  // 0-1 and 3 are no longer connected
}

TEST_CASE("removal: clusterer property, random add / closure / remove / merge", "[removal][clustering]") {
  rc::prop("regions partition and stay connected; statistics equal a recomputation; failures change nothing", [] {
    const bool dynamic = *rc::gen::arbitrary<bool>();
    Clustered m(removal_params(dynamic));
    // A decoy: a graph node never clustered, added first, so that no clustering slot equals its
    // node's graph index (the clusterer then keeps its slot <-> index arrays).
    const bool decoy = *rc::gen::arbitrary<bool>();
    RC_TAG(decoy ? "decoy" : "no decoy");
    if (decoy) m.g.add_node(node(-1, 1e6, 1e6));
    std::vector<std::int64_t> live;
    std::int64_t next = 0;
    const int steps = *rc::gen::inRange(1, 70);
    for (int s = 0; s < steps; ++s) {
      const int op = *rc::gen::inRange(0, 10);
      if (op < 4 || live.size() < 2) {
        const Eigen::Vector2d p(*rc::gen::inRange(0, 40) * 0.25, *rc::gen::inRange(0, 40) * 0.25);
        std::optional<std::int64_t> to;
        if (!live.empty() && *rc::gen::inRange(0, 8) > 0) to = live.back();
        m.add(next, p, to);
        live.push_back(next++);
      } else {
        const auto a = *rc::gen::elementOf(live);
        const auto b = *rc::gen::elementOf(live);
        if (op < 6) {
          (void)m.link(a, b);
        } else if (op < 8) {
          if (a != b && m.g.linked(a, b)) {
            (void)m.unlink(a, b);
          } else {
            // No such link: the graph refuses (the clusterer trusts the graph's removal).
            const auto before = m.c.state();
            const auto links = m.g.links();
            RC_ASSERT_THROWS_AS(m.g.remove_link(a, b), invalid_argument);
            if (a == b) RC_ASSERT_THROWS_AS(m.c.remove_link(a, b), invalid_argument);
            RC_ASSERT(m.c.state() == before);
            RC_ASSERT(m.g.links() == links);
            continue;
          }
        } else if (op < 9) {
          (void)m.remove(a);
          live.erase(std::find(live.begin(), live.end(), a));
        } else if (a != b) {
          m.merge(a, b);
          live.erase(std::find(live.begin(), live.end(), a));
        }
      }
      check_clusterer(m.g, m.c);
    }
  });
}

// ----- the facade: removal, merge and weights with the memory in the loop -----
namespace {
using Memory = RegionMemory<PoseNode2d, predict::CentroidRegionPredictor, memory::RegionPolicy>;

RegionMemoryParams facade_params(bool dynamic) {
  RegionMemoryParams p;
  p.clustering = removal_params(dynamic);
  p.memory.capacity = 6;
  p.memory.stm_size = 2;
  return p;
}

/// Everything a failing call must leave as it was.
struct Fingerprint {
  std::vector<Graph::Link> links;
  std::size_t live;
  clustering::ScatteringState<std::int64_t> clusters;
  memory::MemorySnapshot<std::int64_t> memory;
  std::optional<std::int64_t> previous;
  friend bool operator==(const Fingerprint&, const Fingerprint&) = default;
};
Fingerprint fingerprint(const Memory& rm) {
  return {rm.graph().links(), rm.graph().live_count(), rm.clusterer().state(), rm.memory().state().snapshot(),
          rm.previous_keyframe()};
}

/// The memory's invariants: the places partition the live nodes (the pending one excepted), the
/// memory's regions are the clusterer's, the per-region counts add up.
void check_memory(const Memory& rm) {
  const auto& st = rm.memory().state();
  const auto& g = rm.graph();
  std::size_t tracked = 0;
  for (Graph::index_type i = 0; i < g.size(); ++i) {
    if (!g.alive_at(i)) continue;
    const auto id = g.id_at(i);
    if (rm.pending() && id == rm.previous_keyframe()) continue;
    RC_ASSERT(st.knows(id));
    ++tracked;
    int places = 0;
    for (const auto p : {memory::Place::stm, memory::Place::wm, memory::Place::ltm}) places += st.is_in(id, p) ? 1 : 0;
    RC_ASSERT(places == 1);
    RC_ASSERT(st.region_of(id) == rm.clusterer().region_of(id));
  }
  RC_ASSERT(st.size() == tracked);
  RC_ASSERT(st.stm_size() <= rm.params().memory.stm_size);
  std::size_t counted = 0;
  for (const RegionId r : rm.clusterer().regions())
    for (const auto p : {memory::Place::stm, memory::Place::wm, memory::Place::ltm}) counted += st.region_count(r, p);
  RC_ASSERT(counted == tracked);
}

std::vector<float> empty_descriptor() { return {}; }
}  // namespace

TEST_CASE("removal: facade merge is RTAB-Map's rehearsal, removals refused while pending", "[removal][facade]") {
  auto prm = facade_params(false);
  prm.clustering.desired_cardinality = 30;
  Memory rm(prm);
  for (int i = 0; i < 5; ++i) {
    (void)rm.add_keyframe(node(i, i, 0), empty_descriptor());
    (void)rm.decide(std::nullopt, false);
  }
  rm.set_weight(3, 2);
  rm.add_weight(4, 1);
  CHECK(rm.memory().weight_of(4) == 1);
  CHECK_THROWS_AS(rm.add_weight(4, -2), invalid_argument);
  CHECK_THROWS_AS(rm.set_weight(99, 1), unknown_id);
  const auto m = rm.merge_nodes(4, 3);
  CHECK(rm.memory().weight_of(3) == 4);  // 2 + 1 + 1
  CHECK(m.removed_node == std::optional<std::int64_t>(4));
  CHECK_FALSE(rm.graph().contains(4));
  CHECK(rm.previous_keyframe() == std::optional<std::int64_t>(3));  // the chain goes on from the kept node
  (void)rm.add_keyframe(node(5, 5, 0), empty_descriptor());
  CHECK(rm.graph().linked(3, 5));
  const auto before = fingerprint(rm);
  CHECK_THROWS_AS(rm.remove_link(0, 1), invalid_argument);
  CHECK_THROWS_AS(rm.remove_node(0), invalid_argument);
  CHECK_THROWS_AS(rm.merge_nodes(0, 1), invalid_argument);
  CHECK(fingerprint(rm) == before);
  (void)rm.decide(std::nullopt, false);
  CHECK_THROWS_AS(rm.merge_nodes(2, 2), invalid_argument);
  CHECK_THROWS_AS(rm.merge_nodes(2, 4), unknown_id);  // 4 was merged away
  CHECK_THROWS_AS(rm.remove_link(0, 2), invalid_argument);
  REQUIRE(rm.clusterer().region_of(0) == rm.clusterer().region_of(5));
  const auto r = rm.remove_link(2, 3);
  CHECK(r.removed_links.size() == 1);
  CHECK(rm.clusterer().region_of(0) != rm.clusterer().region_of(5));  // the chain is cut in two
  CHECK(r.changes.created.size() == 1);
}

TEST_CASE("removal: facade property, random interleavings keep every invariant; save / load decides the same",
          "[removal][facade]") {
  rc::prop("graph, clusterer and memory invariants; failures change nothing; reload decides the same", [] {
    Memory rm(facade_params(*rc::gen::arbitrary<bool>()));
    std::int64_t next = 0;
    auto step = [&](Memory& m, std::int64_t id, Eigen::Vector2d p, std::optional<std::int64_t> closure) {
      (void)m.add_keyframe(node(id, p.x(), p.y()), empty_descriptor());
      const auto cands = m.candidates();
      const bool accept = closure && std::find(cands.begin(), cands.end(), *closure) != cands.end();
      if (accept) (void)m.add_loop_closure(*closure, id);
      const auto d = m.decide(accept ? closure : std::nullopt, accept);
      RC_ASSERT(m.memory().wm_size() <= m.params().memory.capacity);
      for (const auto t : d.transferred) RC_ASSERT(std::find(d.immune.begin(), d.immune.end(), t) == d.immune.end());
      return d;
    };
    const int steps = *rc::gen::inRange(1, 60);
    for (int s = 0; s < steps; ++s) {
      const int op = *rc::gen::inRange(0, 10);
      std::vector<std::int64_t> live;
      for (Graph::index_type i = 0; i < rm.graph().size(); ++i)
        if (rm.graph().alive_at(i)) live.push_back(rm.graph().id_at(i));
      if (op < 4 || live.size() < 3) {
        const Eigen::Vector2d p(*rc::gen::inRange(0, 40) * 0.25, *rc::gen::inRange(0, 40) * 0.25);
        std::optional<std::int64_t> closure;
        if (!live.empty() && *rc::gen::inRange(0, 3) == 0) closure = *rc::gen::elementOf(live);
        (void)step(rm, next++, p, closure);
      } else {
        const auto a = *rc::gen::elementOf(live);
        const auto b = *rc::gen::elementOf(live);
        const auto before = fingerprint(rm);
        if (op < 6) {
          if (a != b && rm.graph().linked(a, b)) {
            (void)rm.remove_link(a, b);
          } else {
            RC_ASSERT_THROWS_AS(rm.remove_link(a, b), invalid_argument);
            RC_ASSERT(fingerprint(rm) == before);
          }
        } else if (op < 7) {
          (void)rm.remove_node(a);
          RC_ASSERT_THROWS_AS(rm.remove_node(a), unknown_id);
        } else if (op < 9) {
          if (a == b) {
            RC_ASSERT_THROWS_AS(rm.merge_nodes(a, b), invalid_argument);
            RC_ASSERT(fingerprint(rm) == before);
          } else {
            const int w = rm.memory().weight_of(a) + rm.memory().weight_of(b) + 1;
            (void)rm.merge_nodes(a, b);
            RC_ASSERT(rm.memory().weight_of(b) == w);
          }
        } else {
          rm.set_weight(a, *rc::gen::inRange(0, 5));
          RC_ASSERT_THROWS_AS(rm.set_weight(a, -1), invalid_argument);
        }
      }
      check_graph_links(rm.graph());
      check_clusterer(rm.graph(), rm.clusterer());
      check_memory(rm);
    }
    // Save -> load -> the same decisions on the same keyframes.
    const auto path = std::filesystem::temp_directory_path() / ("regionmem_removal_" + std::to_string(next) + ".json");
    rm.save(path.string());
    Memory back = Memory::load(path.string());
    std::filesystem::remove(path);
    RC_ASSERT(back.memory().state().snapshot() == rm.memory().state().snapshot());
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector2d p(0.5 * k, 3.0);
      const auto d1 = step(rm, next, p, std::nullopt);
      const auto d2 = step(back, next, p, std::nullopt);
      ++next;
      RC_ASSERT(d1 == d2);
    }
  });
}

TEST_CASE("removal: RTAB-Map's rehearsal rule on a hand-made sequence", "[removal][rehearsal]") {
  auto prm = facade_params(false);
  prm.memory.stm_size = 3;
  Memory rm(prm);
  // Similarities of the pairs the rule compares (anything else: a wrong pair was compared).
  const std::map<std::pair<std::int64_t, std::int64_t>, double> sim{
      {{1, 0}, 0.9}, {{2, 1}, 0.8}, {{3, 1}, 0.3}, {{4, 3}, 0.6}, {{6, 5}, 0.95}};
  std::map<std::int64_t, eval::OdometryPose> odo;
  std::vector<std::pair<std::int64_t, std::int64_t>> asked;
  auto similarity = [&](std::int64_t a, std::int64_t b) {
    asked.emplace_back(a, b);
    return sim.at({a, b});
  };
  auto pose = [&](std::int64_t id) { return odo.at(id); };
  const eval::RehearsalParams rp;
  auto step = [&](std::int64_t id, double x, double y, double heading) {
    auto n = node(id, x, y);
    n.heading = heading;
    odo[id] = {{x, y}, heading};
    (void)rm.add_keyframe(n, empty_descriptor());
    (void)rm.decide(std::nullopt, false);
    return eval::rehearse(rm, id, similarity, pose, rp);
  };
  CHECK(step(0, 0, 0, 0) == eval::RehearsalOutcome::skipped);  // the first keyframe: no odometry link
  // Moved 1 m: "update only weights", the previous node gains them (rehearsalMerge at fa31aff).
  CHECK(step(1, 1, 0, 0) == eval::RehearsalOutcome::weight_update);
  CHECK(rm.memory().weight_of(0) == 1);
  CHECK(rm.memory().weight_of(1) == 0);
  // Not moved (0.05 m, 0.05 rad): merged into 1, which keeps its id and gains weight(2) + 1.
  CHECK(step(2, 1.05, 0, 0.05) == eval::RehearsalOutcome::merged);
  CHECK_FALSE(rm.graph().contains(2));
  CHECK(rm.memory().weight_of(1) == 1);
  CHECK(rm.previous_keyframe() == std::optional<std::int64_t>(1));
  // Below Mem/RehearsalSimilarity: nothing changes; the comparison is with 1 (2 is gone).
  CHECK(step(3, 3, 0, 0) == eval::RehearsalOutcome::below_threshold);
  CHECK(rm.memory().weight_of(1) == 1);
  CHECK(rm.memory().weight_of(3) == 0);
  // At the threshold, turned 0.2 rad on the spot: moved (RGBD/AngularUpdate), a weight transfer.
  CHECK(step(4, 3, 0, 0.2) == eval::RehearsalOutcome::weight_update);
  CHECK(rm.memory().weight_of(3) == 1);
  CHECK(rm.memory().weight_of(4) == 0);
  CHECK(rm.memory().weight_of(0) == 1);  // left alone: only the compared pair's weights change
  CHECK(rm.memory().weight_of(1) == 1);
  // A new chain: the first keyframe of a session is not rehearsed even with STM nodes left.
  rm.start_session();
  CHECK(step(5, 50, 0, 0) == eval::RehearsalOutcome::skipped);
  // 0.08 m on each axis (0.11 m in norm): RTAB-Map's per-axis test says not moved, a merge.
  CHECK(step(6, 50.08, 0.08, 0) == eval::RehearsalOutcome::merged);
  CHECK(rm.memory().weight_of(5) == 1);
  const std::vector<std::pair<std::int64_t, std::int64_t>> expected{{1, 0}, {2, 1}, {3, 1}, {4, 3}, {6, 5}};
  CHECK(asked == expected);

  // A non-finite similarity is refused, nothing changed; so are impossible parameters.
  odo[7] = {{60, 0}, 0};
  (void)rm.add_keyframe(node(7, 60, 0), empty_descriptor());
  (void)rm.decide(std::nullopt, false);
  const auto before = fingerprint(rm);
  CHECK_THROWS_AS(eval::rehearse(
                      rm, 7, [](std::int64_t, std::int64_t) { return std::nan(""); }, pose, rp),
                  invalid_argument);
  CHECK(fingerprint(rm) == before);
  eval::RehearsalParams bad;
  bad.linear_update_m = -1;
  CHECK_THROWS_AS(bad.validate(), invalid_argument);
  bad = {};
  bad.similarity = std::nan("");
  CHECK_THROWS_AS(bad.validate(), invalid_argument);
  eval::RehearsalTally t;
  t.book(eval::RehearsalOutcome::skipped, 0.1);
  t.book(eval::RehearsalOutcome::below_threshold, 0.2);
  t.book(eval::RehearsalOutcome::merged, 0.9);
  CHECK(t.compared == 2);
  CHECK(t.merges == 1);
  CHECK(t.weight_updates == 0);
  CHECK(t.lowest_similarity == 0.2);

  // The default and the older Memory::rehearsal's rule on a moving chain of similar keyframes.
  auto chain = [&](const eval::RehearsalParams& params) {
    Memory other(prm);
    for (std::int64_t id = 0; id < 3; ++id) {
      odo[id] = {{2.0 * static_cast<double>(id), 0}, 0};
      (void)other.add_keyframe(node(id, 2.0 * static_cast<double>(id), 0), empty_descriptor());
      (void)other.decide(std::nullopt, false);
      (void)eval::rehearse(other, id, [](std::int64_t, std::int64_t) { return 0.7; }, pose, params);
    }
    return std::vector<int>{other.memory().weight_of(0), other.memory().weight_of(1), other.memory().weight_of(2)};
  };
  CHECK(eval::RehearsalParams{}.weight_to_previous);
  CHECK(chain({}) == std::vector<int>{1, 1, 0});  // each previous node keeps 1 + its own, the new one 0
  eval::RehearsalParams to_new;
  to_new.weight_to_previous = false;
  CHECK(chain(to_new) == std::vector<int>{0, 0, 2});  // the run's weight rides on the newest one
}

TEST_CASE("removal: the rehearsal's movement test is per axis in the new pose's frame", "[removal][rehearsal]") {
  const eval::RehearsalParams p;
  const eval::OdometryPose north{{0, 0}, std::numbers::pi / 2};
  CHECK(eval::rehearsal_moved(north, {{0, 0.5}, std::numbers::pi / 2}, p));         // 0.5 m forward
  CHECK_FALSE(eval::rehearsal_moved(north, {{0.09, 0.09}, std::numbers::pi / 2}, p));  // 0.09 m on each axis
  CHECK(eval::rehearsal_moved(north, {{0, 0}, -std::numbers::pi / 2 + 0.05}, p));   // turned about pi
  CHECK_FALSE(eval::rehearsal_moved({{0, 0}, std::numbers::pi - 0.02}, {{0, 0}, -std::numbers::pi + 0.02}, p));
  // 0.0995 m on each axis of the previous pose's frame, turned 0.09 rad: in the new pose's frame
  // (the frame of RTAB-Map's neighbour link from the new node) the previous pose is 0.108 m away on x.
  const eval::OdometryPose origin{{0, 0}, 0};
  CHECK(eval::rehearsal_moved(origin, {{0.0995, 0.0995}, 0.09}, p));
  CHECK_FALSE(eval::rehearsal_moved(origin, {{0.0995, 0.0995}, 0}, p));
}
