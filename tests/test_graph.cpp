// SPDX-License-Identifier: BSD-3-Clause
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <limits>
#include <map>
#include <set>
#include <string_view>
#include <vector>

#include "regionmem/graph/map_graph.hpp"
#include "support/pose_node.hpp"

using namespace regionmem;
using Graph = MapGraph<PoseNode2d>;

namespace {
using regionmem_test::node;

// A host type with its own member names, adapted through node_traits.
struct HostKeyframe {
  long long key;
  Eigen::Vector3f xyz;
};
}  // namespace

template <>
struct regionmem::node_traits<HostKeyframe> {
  using id_type = long long;
  using position_type = Eigen::Vector3f;
  static id_type id(const HostKeyframe& k) noexcept { return k.key; }
  static const position_type& position(const HostKeyframe& k) noexcept { return k.xyz; }
};
static_assert(GraphNode<HostKeyframe>);

TEST_CASE("graph: insertion, lookup and typed links", "[graph]") {
  Graph g;
  g.add_node(node(100, 0, 0));
  g.add_node(node(-7, 1, 0));
  g.add_node(node(42, 2, 0));
  REQUIRE(g.size() == 3);
  CHECK(g.index_of(100) == 0);
  CHECK(g.index_of(-7) == 1);
  CHECK(g.id_at(2) == 42);
  CHECK(g.add_link(100, -7, LinkKind::odometry));
  CHECK(g.add_link(-7, 42, LinkKind::odometry));
  CHECK(g.add_link(42, 100, LinkKind::loop_closure));
  CHECK_FALSE(g.add_link(100, 42, LinkKind::proximity));  // one link per pair
  CHECK(g.link_count() == 3);
  CHECK(g.degree(100) == 2);
  std::map<std::int64_t, LinkKind> nb;
  for (auto n : g.neighbors(42)) nb[n.id] = n.kind;
  CHECK(nb == std::map<std::int64_t, LinkKind>{{-7, LinkKind::odometry}, {100, LinkKind::loop_closure}});
  const auto links = g.links();
  REQUIRE(links.size() == 3);
  CHECK(links[0] == Graph::Link{100, -7, LinkKind::odometry});
}

TEST_CASE("graph: memory_parts add up to memory_bytes and count every link", "[graph]") {
  Graph g;
  for (int i = 0; i < 40; ++i) g.add_node(node(i, i, 0));
  auto total = [&] {
    std::size_t sum = 0, parts = 0;
    g.memory_parts([&](std::string_view, std::size_t b) {
      sum += b;
      ++parts;
    });
    CHECK(parts >= 4);
    return sum;
  };
  CHECK(total() == g.memory_bytes());
  const std::size_t unlinked = g.memory_bytes();
  for (int i = 1; i < 40; ++i) g.add_link(0, i, LinkKind::loop_closure);  // a hub of degree 39
  CHECK(total() == g.memory_bytes());
  CHECK(g.memory_bytes() >= unlinked + 39 * sizeof(std::uint32_t));
}

TEST_CASE("graph: bad input throws and leaves the graph unchanged", "[graph]") {
  Graph g;
  g.add_node(node(1, 0, 0));
  g.add_node(node(2, 1, 0));
  g.add_link(1, 2, LinkKind::odometry);
  CHECK_THROWS_AS(g.add_node(node(1, 5, 5)), duplicate_id);
  CHECK_THROWS_WITH(g.add_node(node(1, 5, 5)), Catch::Contains("duplicate node id 1"));
  CHECK_THROWS_AS(g.add_node(node(3, std::nan(""), 0)), non_finite_value);
  auto inf_heading = node(4, 0, 0);
  inf_heading.heading = std::numeric_limits<double>::infinity();
  CHECK_THROWS_WITH(g.add_node(inf_heading), Catch::Contains("heading"));
  CHECK_THROWS_AS(g.add_link(1, 99, LinkKind::odometry), unknown_id);
  CHECK_THROWS_WITH(g.add_link(1, 99, LinkKind::odometry), Catch::Contains("99"));
  CHECK_THROWS_AS(g.add_link(2, 2, LinkKind::loop_closure), invalid_argument);
  CHECK_THROWS_AS(g.node(5), unknown_id);
  CHECK(g.size() == 2);
  CHECK(g.link_count() == 1);
  CHECK_FALSE(g.contains(3));
  CHECK(g.node(1).position == Eigen::Vector2d(0, 0));
}

TEST_CASE("graph: neighbourhood walk is ordered by depth, then newest first", "[graph]") {
  // 0-1-2-3-4-5 odometry chain, loop 5-1, proximity 0-4
  Graph g;
  for (int i = 0; i < 6; ++i) g.add_node(node(i * 10, i, 0));
  for (int i = 0; i < 5; ++i) g.add_link(i * 10, (i + 1) * 10, LinkKind::odometry);
  g.add_link(50, 10, LinkKind::loop_closure);
  g.add_link(0, 40, LinkKind::proximity);
  auto ids = [](const std::vector<Graph::Reached>& r) {
    std::vector<std::pair<std::int64_t, std::size_t>> v;
    for (auto x : r) v.emplace_back(x.id, x.depth);
    return v;
  };
  using V = std::vector<std::pair<std::int64_t, std::size_t>>;
  CHECK(ids(g.neighborhood(20, 17, LinkMask::time_only)) == V{{30, 1}, {10, 1}, {40, 2}, {0, 2}, {50, 3}});
  CHECK(ids(g.neighborhood(20, 1, LinkMask::time_only)) == V{{30, 1}, {10, 1}});
  CHECK(ids(g.neighborhood(20, 17, LinkMask::all)) == V{{30, 1}, {10, 1}, {50, 2}, {40, 2}, {0, 2}});
  CHECK(ids(g.neighborhood(20, 17, LinkMask::all, 3)) == V{{30, 1}, {10, 1}, {50, 2}});
  CHECK(g.neighborhood(20, 0, LinkMask::all).empty());
  CHECK_THROWS_AS(g.neighborhood(21, 3, LinkMask::all), unknown_id);
}

TEST_CASE("graph: host types adapt through node_traits", "[graph]") {
  MapGraph<HostKeyframe> g;
  g.add_node(HostKeyframe{5, Eigen::Vector3f(1, 2, 3)});
  g.add_node(HostKeyframe{9, Eigen::Vector3f(1, 2, 4)});
  g.add_link(5, 9, LinkKind::odometry);
  CHECK(g.position(9).z() == 4.0f);
  CHECK(g.neighborhood(5, 2, LinkMask::time_only).size() == 1);
}

TEST_CASE("graph: walks agree with brute-force BFS on random graphs", "[graph][property]") {
  rc::prop("neighbourhood = brute force", [](std::uint8_t n_raw, std::vector<std::pair<std::uint8_t, std::uint8_t>> extra,
                                             std::uint8_t depth_raw) {
    const int n = 1 + n_raw % 40;
    Graph g;
    for (int i = 0; i < n; ++i) g.add_node(node(3 * i + 1, i, 0));
    std::vector<std::set<int>> adj(static_cast<std::size_t>(n)), adj_time(static_cast<std::size_t>(n));
    for (int i = 0; i + 1 < n; ++i) {
      g.add_link(3 * i + 1, 3 * i + 4, LinkKind::odometry);
      adj[static_cast<std::size_t>(i)].insert(i + 1);
      adj[static_cast<std::size_t>(i) + 1].insert(i);
      adj_time[static_cast<std::size_t>(i)].insert(i + 1);
      adj_time[static_cast<std::size_t>(i) + 1].insert(i);
    }
    for (auto [a8, b8] : extra) {
      const int a = a8 % n, b = b8 % n;
      if (a == b) continue;
      if (g.add_link(3 * a + 1, 3 * b + 1, LinkKind::loop_closure)) {
        adj[static_cast<std::size_t>(a)].insert(b);
        adj[static_cast<std::size_t>(b)].insert(a);
      }
    }
    const std::size_t depth = depth_raw % 6;
    for (bool time_only : {true, false}) {
      const auto& A = time_only ? adj_time : adj;
      // brute force: distances by BFS, then order by (depth, -index)
      std::vector<int> dist(static_cast<std::size_t>(n), -1);
      dist[0] = 0;
      std::vector<int> q{0};
      for (std::size_t h = 0; h < q.size(); ++h)
        for (int v : A[static_cast<std::size_t>(q[h])])
          if (dist[static_cast<std::size_t>(v)] < 0) {
            dist[static_cast<std::size_t>(v)] = dist[static_cast<std::size_t>(q[h])] + 1;
            q.push_back(v);
          }
      std::vector<std::pair<int, int>> expect;  // (depth, -index)
      for (int v = 1; v < n; ++v)
        if (dist[static_cast<std::size_t>(v)] > 0 && dist[static_cast<std::size_t>(v)] <= static_cast<int>(depth))
          expect.emplace_back(dist[static_cast<std::size_t>(v)], -v);
      std::sort(expect.begin(), expect.end());
      const auto got = g.neighborhood(1, depth, time_only ? LinkMask::time_only : LinkMask::all);
      RC_ASSERT(got.size() == expect.size());
      for (std::size_t i = 0; i < got.size(); ++i) {
        RC_ASSERT(static_cast<int>(got[i].depth) == expect[i].first);
        RC_ASSERT(got[i].id == 3 * (-expect[i].second) + 1);
      }
    }
  });
}

TEST_CASE("graph: consecutive and arbitrary ids index the same way; links survive copies", "[graph][property]") {
  // Ids start as a consecutive run (no id index kept), then may jump (the hash index takes over);
  // every lookup must agree with a std::map reference, and copies/moves keep every link.
  rc::prop("lookups agree with a reference map", [](bool jump) {
    const auto start = *rc::gen::element<std::int64_t>(0, -5, std::numeric_limits<std::int64_t>::max() - 40,
                                                        std::numeric_limits<std::int64_t>::min());
    const auto run = *rc::gen::inRange<int>(1, 30);
    Graph g;
    std::map<std::int64_t, Graph::index_type> ref;
    std::int64_t id = start;
    for (int i = 0; i < run; ++i, ++id) {
      g.add_node(node(id, i, 0));
      ref[id] = static_cast<Graph::index_type>(i);
      if (i + 1 == run) break;
    }
    RC_ASSERT(g.consecutive_ids());
    if (jump) {
      const auto extra = *rc::gen::container<std::vector<std::int64_t>>(rc::gen::arbitrary<std::int64_t>());
      for (const auto e : extra) {
        if (ref.count(e) != 0) {
          RC_ASSERT_THROWS_AS(g.add_node(node(e, 0, 0)), duplicate_id);
          continue;
        }
        ref[e] = static_cast<Graph::index_type>(g.size());
        g.add_node(node(e, 0, 0));
      }
    }
    RC_ASSERT(g.size() == ref.size());
    for (const auto& [k, v] : ref) {
      RC_ASSERT(g.contains(k));
      RC_ASSERT(g.index_of(k) == v);
      RC_ASSERT(g.id_at(v) == k);
    }
    const std::int64_t below = start == std::numeric_limits<std::int64_t>::min() ? start : start - 1;
    for (const std::int64_t probe : {below, id + 1, std::int64_t{0}, std::numeric_limits<std::int64_t>::min()})
      if (ref.count(probe) == 0) {
        RC_ASSERT(!g.contains(probe));
        RC_ASSERT_THROWS_AS((void)g.index_of(probe), unknown_id);
      }
    RC_ASSERT_THROWS_AS(g.add_node(node(start, 0, 0)), duplicate_id);
    RC_ASSERT(g.size() == ref.size());
  });

  // A hub with many links spills its inline edge slots to the heap; copies and moves keep them.
  Graph g;
  for (std::int64_t i = 0; i < 40; ++i) g.add_node(node(100 + i, static_cast<double>(i), 0));
  for (std::int64_t i = 1; i < 40; ++i) REQUIRE(g.add_link(100, 100 + i, i % 2 ? LinkKind::loop_closure : LinkKind::proximity));
  REQUIRE(g.degree(100) == 39);
  REQUIRE_FALSE(g.add_link(139, 100, LinkKind::odometry));  // one link per pair, either direction
  auto neighbours = [](const Graph& h, std::int64_t id) {
    std::vector<std::pair<std::int64_t, LinkKind>> v;
    for (const auto& n : h.neighbors(id)) v.emplace_back(n.id, n.kind);
    return v;
  };
  const auto expected = neighbours(g, 100);
  REQUIRE(expected.size() == 39);
  for (std::size_t i = 0; i < expected.size(); ++i) {
    CHECK(expected[i].first == 101 + static_cast<std::int64_t>(i));
    CHECK(expected[i].second == (i % 2 == 0 ? LinkKind::loop_closure : LinkKind::proximity));
  }
  Graph copy = g;
  Graph moved = std::move(g);
  CHECK(neighbours(copy, 100) == expected);
  CHECK(neighbours(moved, 100) == expected);
  CHECK(neighbours(copy, 120) == std::vector<std::pair<std::int64_t, LinkKind>>{{100, LinkKind::proximity}});
  copy.add_link(120, 121, LinkKind::odometry);  // the copy is independent
  CHECK(copy.degree(120) == 2);
  CHECK(moved.degree(120) == 1);
  CHECK(copy.links().size() == moved.links().size() + 1);
}
