// SPDX-License-Identifier: BSD-3-Clause
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <string_view>
#include <vector>

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "support/clustering_reference.hpp"

using namespace regionmem;
using namespace regionmem::clustering;
using Graph = MapGraph<PointNode<Eigen::Vector2d>>;
using Clusterer = ScatteringClusterer<Graph>;

namespace {

void add_point(Graph& g, std::int64_t id, double x, double y) {
  PointNode<Eigen::Vector2d> n;
  n.id = id;
  n.position = {x, y};
  g.add_node(n);
}

ScatteringParams params(ClusteringMode m, double nbar = 30, double f = 1, double rub = 40) {
  ScatteringParams p;
  p.mode = m;
  p.desired_cardinality = nbar;
  p.mesh_shape_factor = f;
  p.radius_upper_bound = rub;
  return p;
}

/// Evenly spaced line, spacing d, odometry links only, clustered as it is built.
std::vector<std::size_t> line_region_sizes(ClusteringMode m, int n, double d, double rub = 1e9) {
  Graph g;
  Clusterer c(g, params(m, 30, 1, rub));
  for (int i = 0; i < n; ++i) {
    add_point(g, i, d * i, 0);
    if (i > 0) g.add_link(i - 1, i, LinkKind::odometry);
    c.add_node(i);
  }
  std::vector<std::size_t> sizes;
  for (RegionId r : c.regions()) sizes.push_back(c.region_size(r));
  return sizes;
}

// A metric that is not a DistanceMetric (no distance()).
struct NotAMetric {
  double length(const Eigen::Vector2d& a) const { return a.norm(); }
};
// A host metric: Manhattan distance (models DistanceMetric without squared_distance).
struct Manhattan {
  double distance(const Eigen::Vector2d& a, const Eigen::Vector2d& b) const { return (a - b).lpNorm<1>(); }
};
static_assert(DistanceMetric<Manhattan, Eigen::Vector2d>);
static_assert(!DistanceMetric<NotAMetric, Eigen::Vector2d>);
template <class M>
concept clusterer_accepts = requires { typename ScatteringClusterer<Graph, M>::id_type; };
static_assert(clusterer_accepts<Euclidean> && clusterer_accepts<Manhattan> && !clusterer_accepts<NotAMetric>);

}  // namespace

TEST_CASE("clustering: parameters and modes", "[clustering]") {
  CHECK(clustering_mode_from_string("static") == ClusteringMode::static_regions);
  CHECK(clustering_mode_from_string("dynamic") == ClusteringMode::dynamic_regions);
  CHECK(to_string(ClusteringMode::dynamic_regions) == "dynamic");
  CHECK_THROWS_AS(clustering_mode_from_string("Static"), invalid_argument);
  ScatteringParams{}.validate();
  auto bad = [](auto mutate, const char* field) {
    ScatteringParams p;
    mutate(p);
    try {
      p.validate();
      FAIL("no throw for " << field);
    } catch (const invalid_argument& e) {
      CHECK_THAT(e.what(), Catch::Contains(field));
    }
    Graph g;
    CHECK_THROWS_AS(Clusterer(g, p), invalid_argument);
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  bad([](auto& p) { p.desired_cardinality = 0; }, "desired_cardinality");
  bad([&](auto& p) { p.desired_cardinality = nan; }, "desired_cardinality");
  bad([](auto& p) { p.mesh_shape_factor = -1; }, "mesh_shape_factor");
  bad([](auto& p) { p.radius_upper_bound = 0; }, "radius_upper_bound");
  bad([&](auto& p) { p.radius_upper_bound = nan; }, "radius_upper_bound");
  bad([](auto& p) { p.epsilon = 0; }, "epsilon");
  ScatteringParams unbounded;
  unbounded.radius_upper_bound = std::numeric_limits<double>::infinity();
  unbounded.validate();
}

TEST_CASE("clustering: one node, two nodes, the constants", "[clustering]") {
  Graph g;
  Clusterer c(g);
  add_point(g, 7, 1, 2);
  auto ch = c.add_node(7);
  CHECK(ch.created == std::vector<RegionId>{0});
  CHECK(ch.assigned.size() == 1);
  CHECK(ch.assigned[0] == RegionAssignment<std::int64_t>{7, 0});
  CHECK(c.region_of(7) == 0);
  CHECK(c.region_count() == 1);
  CHECK(c.global_mesh() == 0);
  CHECK(c.scattering(0) == 0);  // s_default with m_tot = 0
  CHECK(c.mesh(0) == 0);
  CHECK(c.centroid(0).isApprox(Eigen::Vector2d(1, 2)));

  add_point(g, 8, 3, 2);
  g.add_link(7, 8, LinkKind::odometry);
  ch = c.add_node(8);
  CHECK(ch.created.empty());
  CHECK(c.region_of(8) == 0);
  CHECK(c.global_mesh() == Approx(2.0));
  const double K = std::pow(3.0, 0.25) / std::sqrt(2 * std::numbers::pi);
  CHECK(K == Approx(0.5250).epsilon(1e-4));
  CHECK(c.default_scattering() == Approx(2.0 / (2 * std::numbers::pi * K)));
  CHECK(c.threshold() == Approx(c.default_scattering() * std::pow(30.0, 1.5) / 2));
  CHECK(c.mesh(0) == Approx(2.0));
  CHECK(c.equivalent_radius(0) == Approx(K * 2 * std::sqrt(2.0)));
  CHECK(c.scattering(0) == Approx(2.0 / (K * 2 * std::sqrt(2.0) + 1e-9)));  // 2·1² / req
  CHECK(c.centroid(0).isApprox(Eigen::Vector2d(2, 2)));
  CHECK(c.gap(7) == Approx(2.0));
}

TEST_CASE("clustering: a straight line saturates at 16 nodes per region (static, f = 1, n̄ = 30)", "[clustering]") {
  // docs/clustering.md derives: s(n) = d (n² − 1) sqrt(n) / (12 K); the 17th node's increase exceeds
  // T + s_default = d (n̄^1.5 / 2 + 1) / (2πK), the 16th does not. Independent of the spacing d.
  for (double d : {0.5, 1.0, 2.0}) {
    const auto sizes = line_region_sizes(ClusteringMode::static_regions, 100, d);
    REQUIRE(sizes.size() == 7);
    for (std::size_t i = 0; i + 1 < sizes.size(); ++i) CHECK(sizes[i] == 16);
    CHECK(sizes.back() == 100 - 6 * 16);
  }
  // R_ub binds when it is below the centroid distance of the 16th node (7.5 d).
  const auto bound = line_region_sizes(ClusteringMode::static_regions, 40, 1.0, 3.0);
  for (std::size_t i = 0; i + 1 < bound.size(); ++i) CHECK(bound[i] == 7);  // 6 / 2 = 3 <= R_ub, 7 / 2 > 3
  // Dynamic mode on the line: moves at region borders only lower the total; regions stay intervals.
  const auto dyn = line_region_sizes(ClusteringMode::dynamic_regions, 100, 1.0);
  for (auto s : dyn) CHECK(s <= 16);
}

TEST_CASE("clustering: coincident positions and an exact revisit", "[clustering]") {
  for (auto mode : {ClusteringMode::static_regions, ClusteringMode::dynamic_regions}) {
    Graph g;
    Clusterer c(g, params(mode));
    for (int i = 0; i < 5; ++i) {
      add_point(g, i, 3, 3);
      if (i > 0) g.add_link(i - 1, i, LinkKind::odometry);
      c.add_node(i);
    }
    // All at one point: m_tot = 0, every gap is 0 by our convention, s = 0: one region.
    CHECK(c.region_count() == 1);
    CHECK(c.mesh(0) == 0);
    CHECK(c.scattering(0) == 0);
    CHECK(c.gap(3) == 0);
    CHECK(std::isfinite(c.scattering(0)));
    // A node elsewhere: coincident members are skipped in its gap computations.
    add_point(g, 5, 4, 3);
    g.add_link(4, 5, LinkKind::odometry);
    c.add_node(5);
    REQUIRE(c.region_of(5) == 0);
    CHECK(c.gap(5) == Approx(1.0));
    CHECK(c.gap(0) == Approx(1.0));  // its nearest non-coincident member is node 5
    CHECK(c.mesh(0) == Approx(1.0));
  }
  // Exact revisit: a loop that returns to node 0's position, with a proximity link.
  Graph g;
  Clusterer c(g, params(ClusteringMode::dynamic_regions, 30, 1, 40));
  const int n = 60;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * std::numbers::pi * i / n;
    add_point(g, i, 10 * std::cos(a), 10 * std::sin(a));
    if (i > 0) g.add_link(i - 1, i, LinkKind::odometry);
    c.add_node(i);
  }
  add_point(g, n, 10, 0);  // exactly node 0's position
  g.add_link(n - 1, n, LinkKind::odometry);
  g.add_link(0, n, LinkKind::proximity);
  c.add_node(n);
  regionmem_test::ReferenceClusterer<Graph> ref(g, params(ClusteringMode::dynamic_regions, 30, 1, 40));
  for (int i = 0; i <= n; ++i) ref.add_node(i);
  for (RegionId r : c.regions()) {
    const auto st = ref.stats(ref.positions({c.members(r).begin(), c.members(r).end()}));
    CHECK(c.mesh(r) == Approx(st.mesh));
    CHECK(c.scattering(r) == Approx(st.scattering));
  }
  CHECK(c.gap(n) > 0);  // node 0 (if in its region) is skipped: coincident
}

TEST_CASE("clustering: errors leave the clusterer unchanged; ids never reused", "[clustering]") {
  Graph g;
  Clusterer c(g, params(ClusteringMode::dynamic_regions, 5, 1, 40));
  for (int i = 0; i < 30; ++i) {
    add_point(g, i, i, (i % 7) * 0.3);
    if (i > 0) g.add_link(i - 1, i, LinkKind::odometry);
    c.add_node(i);
  }
  const auto before = c.state();
  CHECK_THROWS_AS(c.add_node(99), unknown_id);
  CHECK_THROWS_AS(c.add_node(3), duplicate_id);
  CHECK_THROWS_AS(c.add_link(3, 3), invalid_argument);
  CHECK_THROWS_AS(c.add_link(3, 10), invalid_argument);  // not linked in the graph
  CHECK_THROWS_AS(c.add_link(3, 4), invalid_argument);   // already counted at add_node
  add_point(g, 30, 0, 0);
  CHECK_THROWS_AS(c.add_link(0, 30), unknown_id);  // 30 is in the graph but not clustered
  CHECK_THROWS_AS(c.region_of(30), unknown_id);
  CHECK_THROWS_AS(c.region_of(1234), unknown_id);
  CHECK_THROWS_AS(c.members(12345), unknown_id);
  CHECK_FALSE(c.contains(30));
  CHECK(c.state() == before);
  // Region ids: a counter from 0, and each created exactly once.
  const auto rs = c.regions();
  for (std::size_t i = 0; i < rs.size(); ++i) CHECK(rs[i] == i);
  CHECK(c.next_region() == rs.size());
  // A node with no clustered neighbour starts a new region with the next id.
  auto ch = c.add_node(30);
  CHECK(ch.created == std::vector<RegionId>{static_cast<RegionId>(rs.size())});
  // A late loop link: counted once.
  g.add_link(0, 30, LinkKind::loop_closure);
  const auto links = c.link_count();
  c.add_link(0, 30);
  CHECK(c.link_count() == links + 1);
  CHECK_THROWS_AS(c.add_link(30, 0), invalid_argument);
}

TEST_CASE("clustering: host metric and 3-D float positions", "[clustering]") {
  Graph g;
  ScatteringClusterer<Graph, Manhattan> c(g);
  add_point(g, 0, 0, 0);
  add_point(g, 1, 1, 1);
  g.add_link(0, 1, LinkKind::odometry);
  c.add_node(0);
  c.add_node(1);
  CHECK(c.global_mesh() == Approx(2.0));  // |1| + |1|
  CHECK(c.gap(0) == Approx(2.0));

  using G3 = MapGraph<PointNode<Eigen::Vector3f, int>>;
  G3 g3;
  ScatteringClusterer<G3> c3(g3);
  for (int i = 0; i < 40; ++i) {
    PointNode<Eigen::Vector3f, int> n;
    n.id = i;
    n.position = {static_cast<float>(i), 0.f, 0.5f * static_cast<float>(i % 2)};
    g3.add_node(n);
    if (i > 0) g3.add_link(i - 1, i, LinkKind::odometry);
    c3.add_node(i);
  }
  CHECK(c3.region_count() >= 2);
  CHECK(c3.memory_bytes() > 0);
  std::size_t parts = 0;
  c3.memory_parts([&](std::string_view, std::size_t b) { parts += b; });
  CHECK(parts == c3.memory_bytes());
  // members(): the ids in join order, random access agreeing with iteration.
  for (RegionId r : c3.regions()) {
    const auto m = c3.members(r);
    const std::vector<int> ids(m.begin(), m.end());
    REQUIRE(ids.size() == m.size());
    for (std::size_t k = 0; k < ids.size(); ++k) {
      CHECK(m[k] == ids[k]);
      CHECK(*(m.begin() + static_cast<std::ptrdiff_t>(k)) == ids[k]);
      CHECK(c3.region_of(ids[k]) == r);
    }
    CHECK(m.end() - m.begin() == static_cast<std::ptrdiff_t>(ids.size()));
  }
}

namespace {

struct Scenario {
  Graph graph;
  // Events in order: node additions and late links (loop closures).
  struct Event {
    bool is_link;
    std::int64_t a, b;
  };
  std::vector<Event> events;
};

/// A random trajectory: a walk with random step lengths and turns, odometry links, proximity
/// links to earlier nodes within `near` metres known at insertion, and late loop links.
Scenario random_scenario(std::uint64_t seed, int n, double near) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  Scenario sc;
  Eigen::Vector2d p(0, 0);
  double heading = 0;
  std::vector<Eigen::Vector2d> pts;
  for (int i = 0; i < n; ++i) {
    if (i > 0) {
      heading += (u(rng) - 0.5) * 1.5;
      const double step = u(rng) < 0.05 ? 0.0 : 0.3 + 2.0 * u(rng);  // sometimes standing still
      p += step * Eigen::Vector2d(std::cos(heading), std::sin(heading));
    }
    add_point(sc.graph, i, p.x(), p.y());
    pts.push_back(p);
    if (i > 0) sc.graph.add_link(i - 1, i, LinkKind::odometry);
    for (int j = 0; j + 5 < i; ++j)
      if ((pts[j] - p).norm() < near && u(rng) < 0.5) sc.graph.add_link(j, i, LinkKind::proximity);
    sc.events.push_back({false, i, i});
    if (i > 10 && u(rng) < 0.15) {  // a late loop closure between two clustered nodes
      const auto a = static_cast<std::int64_t>(u(rng) * (i - 2));
      if (sc.graph.add_link(a, i, LinkKind::loop_closure)) sc.events.push_back({true, a, i});
    }
  }
  return sc;
}

/// Builds the graph event by event while clustering: nodes appear in the graph with their
/// early links only, as a host would do.
template <class OnChange>
void replay(const Scenario& sc, Graph& g, Clusterer& c, regionmem_test::ReferenceClusterer<Graph>* ref,
            OnChange&& on_change) {
  for (const auto& e : sc.events) {
    if (!e.is_link) {
      g.add_node(sc.graph.node(e.a));
      for (const auto& nb : sc.graph.neighbors(e.a)) {
        if (!g.contains(nb.id)) continue;
        // A late loop link is added at its own event.
        bool late = false;
        for (const auto& f : sc.events)
          if (f.is_link && ((f.a == nb.id && f.b == e.a) || (f.b == nb.id && f.a == e.a))) late = true;
        if (!late) g.add_link(nb.id, e.a, nb.kind);
      }
      const auto ch = c.add_node(e.a);
      on_change(ch, ref ? ref->add_node(e.a) : ch);
    } else {
      g.add_link(e.a, e.b, LinkKind::loop_closure);
      const auto ch = c.add_link(e.a, e.b);
      on_change(ch, ref ? ref->add_link(e.a, e.b) : ch);
    }
  }
}

}  // namespace

TEST_CASE("clustering: properties on random trajectories", "[clustering][property]") {
  rc::prop("partition, connectivity, radius bound, incremental == reference, determinism", [] {
    const auto seed = *rc::gen::inRange<std::uint64_t>(0, 1u << 30);
    const int n = *rc::gen::inRange(1, 90);
    const bool dynamic = *rc::gen::arbitrary<bool>();
    const double nbar = *rc::gen::element(4.0, 10.0, 30.0);
    const double rub = *rc::gen::element(2.0, 6.0, 40.0);
    // A decoy: a graph node never clustered, added first, so that no clustering slot equals its
    // node's graph index (the clusterer then keeps its slot <-> index arrays).
    const bool decoy = *rc::gen::arbitrary<bool>();
    RC_TAG(dynamic ? "dynamic" : "static");
    RC_TAG(decoy ? "decoy" : "no decoy");
    const auto sc = random_scenario(seed, n, 3.0);
    const auto p = params(dynamic ? ClusteringMode::dynamic_regions : ClusteringMode::static_regions, nbar, 1, rub);
    auto add_decoy = [&](Graph& h) {
      if (decoy) h.add_node(PointNode<Eigen::Vector2d>{-1, Eigen::Vector2d(1e6, 1e6)});
    };

    Graph g;
    add_decoy(g);
    Clusterer c(g, p);
    regionmem_test::ReferenceClusterer<Graph> ref(g, p);
    std::map<std::int64_t, RegionId> tracked;  // region of each node rebuilt from the change lists
    std::size_t moves = 0;
    replay(sc, g, c, &ref, [&](const auto& ch, const auto& ref_ch) {
      RC_ASSERT(ch == ref_ch);  // same decisions as the from-scratch reference
      for (RegionId r : ch.created) RC_ASSERT(r + 1 == c.next_region());
      for (const auto& a : ch.assigned) {
        RC_ASSERT(tracked.count(a.node) == 0u);
        tracked[a.node] = a.region;
      }
      for (const auto& m : ch.moved) {
        RC_ASSERT(tracked.at(m.node) == m.from);
        tracked[m.node] = m.to;
      }
      // Joins and moves into existing regions respect R_ub against the updated centroid (checked
      // when no later move of the same call changed that centroid).
      if (ch.moved.empty())
        for (const auto& a : ch.assigned)
          if (std::find(ch.created.begin(), ch.created.end(), a.region) == ch.created.end())
            RC_ASSERT((g.position(a.node) - c.centroid(a.region)).norm() <= rub + 1e-9);
      if (ch.moved.size() == 1 && ch.assigned.empty())
        RC_ASSERT((g.position(ch.moved[0].node) - c.centroid(ch.moved[0].to)).norm() <= rub + 1e-9);
      if (!ch.moved.empty()) RC_ASSERT(dynamic);
      moves += ch.moved.size();
    });
    RC_CLASSIFY(moves > 0, "moves");
    RC_CLASSIFY(c.region_count() > 1, "several regions");

    // Partition: every node in exactly one region; region_of, members() and the change lists agree.
    std::set<std::int64_t> seen;
    std::size_t total = 0;
    for (RegionId r : c.regions()) {
      const auto mem = c.members(r);
      RC_ASSERT(!mem.empty());
      total += mem.size();
      for (auto id : mem) {
        RC_ASSERT(seen.insert(id).second);
        RC_ASSERT(c.region_of(id) == r);
        RC_ASSERT(tracked.at(id) == r);
      }
      // Connected through intra-region links.
      RC_ASSERT(ref.connected({mem.begin(), mem.end()}));
      // Incremental statistics equal a from-scratch recomputation.
      const auto st = ref.stats(ref.positions({mem.begin(), mem.end()}));
      RC_ASSERT(std::abs(c.mesh(r) - st.mesh) <= 1e-9 * (1 + st.mesh));
      RC_ASSERT(std::abs(c.equivalent_radius(r) - st.req) <= 1e-9 * (1 + st.req));
      RC_ASSERT(std::abs(c.scattering(r) - st.scattering) <= 1e-7 * (1 + st.scattering));
      RC_ASSERT((c.centroid(r) - st.centroid).norm() <= 1e-9 * (1 + st.centroid.norm()));
      for (auto id : mem) {  // per-node gaps too
        double best = std::numeric_limits<double>::infinity();
        for (auto o : mem) {
          const double d = (g.position(o) - g.position(id)).norm();
          if (o != id && d > 0) best = std::min(best, d);
        }
        RC_ASSERT(std::abs(c.gap(id) - (std::isinf(best) ? 0.0 : best)) <= 1e-12);
      }
    }
    RC_ASSERT(total == static_cast<std::size_t>(n));
    RC_ASSERT(c.region_count() == c.regions().size());
    RC_ASSERT(std::abs(c.global_mesh() - ref.global_mesh()) <= 1e-9 * (1 + ref.global_mesh()));
    RC_ASSERT(c.link_count() == g.link_count());
    if (decoy) RC_ASSERT(!c.contains(-1));

    // Deterministic for a seed: a second run gives the same state.
    Graph g2;
    add_decoy(g2);
    Clusterer c2(g2, p);
    replay(sc, g2, c2, nullptr, [](const auto&, const auto&) {});
    RC_ASSERT(c2.state() == c.state());

    // State round trip rebuilds the same clusterer.
    const auto back = Clusterer::from_state(g, c.state());
    RC_ASSERT(back.state() == c.state());
    for (RegionId r : c.regions())  // member order may differ: sums agree to rounding
      RC_ASSERT(std::abs(back.scattering(r) - c.scattering(r)) <= 1e-12 * (1 + c.scattering(r)));
  });
}

TEST_CASE("clustering: refresh_positions gives the statistics a recomputation from scratch gives", "[clustering][property]") {
  rc::prop("moved nodes: centroid, gaps, mesh, scattering as from scratch; members kept", [] {
    const auto seed = *rc::gen::inRange<std::uint64_t>(0, 1u << 30);
    const int n = *rc::gen::inRange(2, 90);
    const bool dynamic = *rc::gen::arbitrary<bool>();
    const auto sc = random_scenario(seed, n, 3.0);
    const auto p = params(dynamic ? ClusteringMode::dynamic_regions : ClusteringMode::static_regions, 10, 1, 6);
    Graph g;
    Clusterer c(g, p);
    replay(sc, g, c, nullptr, [](const auto&, const auto&) {});
    regionmem_test::ReferenceClusterer<Graph> ref(g, p);
    std::map<std::int64_t, RegionId> before;
    for (std::int64_t id = 0; id < n; ++id) before[id] = c.region_of(id);
    // Two rounds of moves: small shifts, large jumps, onto another node (coincident), listed twice.
    for (int round = 0; round < 2; ++round) {
      std::vector<std::int64_t> moved;
      for (std::int64_t id = 0; id < n; ++id) {
        const int kind = *rc::gen::inRange(0, 8);
        if (kind >= 4) continue;
        Eigen::Vector2d to = g.position(id);
        if (kind == 0) to += Eigen::Vector2d(0.01, -0.02);
        if (kind == 1) to += Eigen::Vector2d(*rc::gen::inRange(-40, 40) * 0.1, *rc::gen::inRange(-40, 40) * 0.1);
        if (kind == 2) to = g.position(*rc::gen::inRange<std::int64_t>(0, n));
        g.set_pose(id, to);
        moved.push_back(id);
        if (kind == 3) moved.push_back(id);
      }
      RC_CLASSIFY(moved.empty(), "nothing moved");
      c.refresh_positions(moved);
    }
    for (std::int64_t id = 0; id < n; ++id) RC_ASSERT(c.region_of(id) == before[id]);
    for (RegionId r : c.regions()) {
      const auto mem = c.members(r);
      const auto st = ref.stats(ref.positions({mem.begin(), mem.end()}));
      RC_ASSERT(std::abs(c.mesh(r) - st.mesh) <= 1e-9 * (1 + st.mesh));
      RC_ASSERT((c.centroid(r) - st.centroid).norm() <= 1e-9 * (1 + st.centroid.norm()));
      if (mem.size() > 1) RC_ASSERT(std::abs(c.scattering(r) - st.scattering) <= 1e-7 * (1 + st.scattering));
      for (auto id : mem) {
        double best = std::numeric_limits<double>::infinity();
        for (auto o : mem) {
          const double d = (g.position(o) - g.position(id)).norm();
          if (o != id && d > 0) best = std::min(best, d);
        }
        RC_ASSERT(std::abs(c.gap(id) - (std::isinf(best) ? 0.0 : best)) <= 1e-12);
      }
    }
  });
  Graph g;
  Clusterer c(g);
  add_point(g, 0, 0, 0);
  c.add_node(0);
  const std::vector<std::int64_t> unknown{0, 7};
  CHECK_THROWS_AS(c.refresh_positions(unknown), unknown_id);
}

TEST_CASE("clustering: from_state refuses inconsistent states", "[clustering]") {
  Graph g;
  Clusterer c(g, params(ClusteringMode::static_regions, 5));
  for (int i = 0; i < 20; ++i) {
    add_point(g, i, i, 0);
    if (i > 0) g.add_link(i - 1, i, LinkKind::odometry);
    c.add_node(i);
  }
  REQUIRE(c.region_count() >= 2);
  auto expect = [&](auto mutate, const char* what) {
    auto st = c.state();
    mutate(st);
    try {
      (void)Clusterer::from_state(g, st);
      FAIL("accepted a state with " << what);
    } catch (const format_error& e) {
      CHECK_THAT(e.what(), Catch::Contains(what));
    }
  };
  expect([](auto& st) { st.nodes[3].id = 77; }, "not in the graph");
  expect([](auto& st) { st.nodes[3].id = 2; }, "listed twice");
  expect([](auto& st) { st.nodes[3].region = st.next_region; }, "not below next_region");
  expect([](auto& st) { st.next_region = 4000000000u; }, "exceeds the number of nodes");
  expect([](auto& st) { st.link_count += 1; }, "link_count");
  expect([](auto& st) { st.nodes[0].known_links = 5; }, "known links");
  expect([](auto& st) { st.params.epsilon = -1; }, "epsilon");
  expect([](auto& st) { st.nodes[0].region = st.nodes.back().region; }, "not connected");
}

namespace {
// A type without the graph's queries is not a ClusterGraph (the clusterer's requirement).
struct NotAClusterGraph {
  using id_type = long;
  using index_type = unsigned;
  using position_type = Eigen::Vector2d;
  using node_type = regionmem::PoseNode2d;
  std::size_t size() const { return 0; }
};
static_assert(!regionmem::clustering::ClusterGraph<NotAClusterGraph>);
static_assert(regionmem::clustering::ClusterGraph<regionmem::MapGraph<regionmem::PoseNode2d>>);
}  // namespace
