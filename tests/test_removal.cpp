// SPDX-License-Identifier: BSD-3-Clause
// Removal and merging through the layers: the graph (tombstones, no dangling link, exact undo),
// against a flat reference model under random interleavings.
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <map>
#include <set>
#include <utility>
#include <vector>

#include "regionmem/graph/map_graph.hpp"

using namespace regionmem;
using Graph = MapGraph<PoseNode2d>;

namespace {
PoseNode2d node(std::int64_t id, double x, double y) {
  PoseNode2d n;
  n.id = id;
  n.position = {x, y};
  n.stamp = static_cast<double>(id);
  return n;
}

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
