// SPDX-License-Identifier: BSD-3-Clause
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <random>
#include <regex>
#include <set>

#include <Eigen/Eigenvalues>

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/eval/trajectory_graph.hpp"
#include "regionmem/io/clustering_json.hpp"
#include "regionmem/io/clustering_svg.hpp"
#include "regionmem/io/trajectory.hpp"
#include "support/clustering_reference.hpp"

using namespace regionmem;
using namespace regionmem::clustering;
using Graph = eval::TrajectoryGraph;
using Clusterer = ScatteringClusterer<Graph>;

namespace {

/// A looping random drive clustered as it is built (odometry + proximity links).
Graph looping_graph(std::uint64_t seed, int n) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  io::TrajectorySession s;
  Eigen::Vector2d p(0, 0);
  double h = 0;
  for (int i = 0; i < n; ++i) {
    h += (u(rng) - 0.45) * 0.8;
    p += (1.0 + 3.0 * u(rng)) * Eigen::Vector2d(std::cos(h), std::sin(h));
    io::StampedPose q;
    q.stamp = 11.0 * i;
    q.position = p;
    q.heading = std::remainder(h, 2 * std::numbers::pi);
    s.poses.push_back(q);
  }
  eval::TrajectoryGraphOptions o;
  o.proximity.max_heading_deg = 180;
  return eval::build_trajectory_graph(s, o);
}

Clusterer cluster_all(const Graph& g, ScatteringParams p) {
  Clusterer c(g, p);
  for (const auto& n : g.nodes()) c.add_node(n.id);
  return c;
}

std::string data_dir() {
  const char* d = std::getenv("REGIONMEM_DATA_DIR");
  return d ? d : "";
}

}  // namespace

TEST_CASE("clustering json: round trip is the identity", "[clustering][io]") {
  rc::prop("state -> JSON -> text -> JSON -> state", [] {
    const auto seed = *rc::gen::inRange<std::uint64_t>(0, 1u << 30);
    const int n = *rc::gen::inRange(1, 150);
    ScatteringParams p;
    p.mode = *rc::gen::element(ClusteringMode::static_regions, ClusteringMode::dynamic_regions);
    p.desired_cardinality = *rc::gen::inRange(2, 40);
    p.radius_upper_bound = *rc::gen::element(3.0, 10.0, std::numeric_limits<double>::infinity());
    const Graph g = looping_graph(seed, n);
    const Clusterer c = cluster_all(g, p);
    const auto text = io::clustering_to_json(c).dump();
    const Clusterer back = io::clustering_from_json(io::parse_json(text), g);
    RC_ASSERT(back.state() == c.state());
    RC_ASSERT(back.params() == c.params());
    RC_ASSERT(io::clustering_to_json(back).dump() == text);
    RC_ASSERT(back.regions() == c.regions());
    for (RegionId r : c.regions()) {
      RC_ASSERT(std::abs(back.scattering(r) - c.scattering(r)) <= 1e-12 * (1 + c.scattering(r)));
      RC_ASSERT(back.mesh(r) == Approx(c.mesh(r)).epsilon(1e-12));
    }
  });
}

TEST_CASE("clustering json: a loaded clusterer goes on as the original", "[clustering][io]") {
  ScatteringParams p;
  p.mode = ClusteringMode::dynamic_regions;
  p.radius_upper_bound = 8;
  const Graph full = looping_graph(5, 200);
  // The host's graph grows; after 120 nodes the state is saved and reloaded.
  Graph g;
  Clusterer a(g, p);
  std::optional<Clusterer> b;
  for (const auto& n : full.nodes()) {
    g.add_node(n);
    for (const auto& nb : full.neighbors(n.id))
      if (g.contains(nb.id)) g.add_link(nb.id, n.id, nb.kind);
    const auto ca = a.add_node(n.id);
    if (n.id == 119) b.emplace(io::clustering_from_json(io::clustering_to_json(a), g));
    if (n.id > 119) CHECK(b->add_node(n.id) == ca);
  }
  CHECK(b->state() == a.state());
}

TEST_CASE("clustering json: inconsistent documents are refused with a clear message", "[clustering][io]") {
  ScatteringParams p;
  p.desired_cardinality = 6;
  const Graph g = looping_graph(9, 80);
  const Clusterer c = cluster_all(g, p);
  REQUIRE(c.region_count() >= 3);
  const auto good = io::clustering_to_json(c);
  auto expect = [&](auto mutate, const std::string& what) {
    auto j = good;
    mutate(j);
    try {
      (void)io::clustering_from_json(j, g);
      FAIL("accepted a document with " << what);
    } catch (const format_error& e) {
      CHECK_THAT(e.what(), Catch::Contains(what));
    }
  };
  expect([](auto& j) { j["schema"] = "regionmem.clustering/2"; }, "regionmem.clustering/1");
  expect([](auto& j) { j.erase("schema"); }, "schema");
  expect([](auto& j) { j["parameters"]["mode"] = "sideways"; }, "sideways");
  expect([](auto& j) { j["parameters"]["desired_cardinality"] = -3; }, "desired_cardinality");
  expect([](auto& j) { j["parameters"].erase("epsilon"); }, "epsilon");
  expect([](auto& j) { j["next_region"] = -1; }, "next_region");
  expect([](auto& j) { j["link_length_sum"] = "long"; }, "link_length_sum");
  expect([](auto& j) { j["nodes"] = 3; }, "nodes");
  expect([](auto& j) { j["nodes"][2] = nlohmann::json::array({2, 0}); }, "nodes[2]");
  expect([](auto& j) { j["nodes"][2][0] = 100000; }, "not in the graph");
  expect([](auto& j) { j["nodes"][2][0] = 1; }, "listed twice");
  expect([](auto& j) { j["nodes"][2][1] = j["next_region"]; }, "not below next_region");
  expect([](auto& j) { j["link_count"] = j["link_count"].template get<int>() + 1; }, "link_count");
  expect([](auto& j) { j["nodes"][40][1] = 0; }, "not connected");  // a node far from region 0 moved into it
  // A document saved over another graph.
  const Graph other = looping_graph(10, 40);
  CHECK_THROWS_AS(io::clustering_from_json(good, other), format_error);
  // Files: round trip, and the path in the message.
  const auto path = (std::filesystem::temp_directory_path() / "regionmem_clustering_test.json").string();
  io::save_clustering(path, c);
  CHECK(io::load_clustering(path, g).state() == c.state());
  std::ofstream(path) << "{\"schema\": \"regionmem.clustering/1\"}";
  try {
    (void)io::load_clustering(path, g);
    FAIL("accepted an incomplete file");
  } catch (const format_error& e) {
    CHECK_THAT(e.what(), Catch::Contains(path) && Catch::Contains("parameters"));
  }
  std::filesystem::remove(path);
  CHECK_THROWS_AS(io::load_clustering("/nonexistent/x.json", g), io_error);
}

TEST_CASE("clustering svg: one dot per node in its region's colour, centroids, legend", "[clustering][io]") {
  ScatteringParams p;
  p.desired_cardinality = 8;
  const Graph g = looping_graph(3, 60);
  const Clusterer c = cluster_all(g, p);
  io::ClusteringSvgOptions o;
  o.title = "unit <test>";
  const std::string svg = io::clustering_svg(c, o);
  CHECK(svg.rfind("<?xml", 0) == 0);
  CHECK(svg.find("</svg>") != std::string::npos);
  const auto count = [&](const std::string& needle) {
    std::size_t k = 0;
    for (auto pos = svg.find(needle); pos != std::string::npos; pos = svg.find(needle, pos + 1)) ++k;
    return k;
  };
  CHECK(count("<circle") == g.size());
  std::size_t coloured = 0;
  for (RegionId r : c.regions()) coloured += count("fill=\"" + io::region_color(r) + "\"/>") > 0;
  CHECK(coloured == c.region_count());
  CHECK(count("<path") == c.region_count());  // centroid crosses
  CHECK(count("<line") >= g.link_count());
  CHECK(svg.find("unit &lt;test&gt;") != std::string::npos);
  CHECK(svg.find("R_ub = 40 m") != std::string::npos);
  CHECK(svg.find(std::to_string(c.region_count()) + " regions") != std::string::npos);
  CHECK_THROWS_AS(io::write_clustering_svg("/nonexistent/dir/x.svg", c), io_error);
}

TEST_CASE("clustering: KITTI 09 with the KITTI parameters gives connected regions of similar size", "[clustering][data]") {
  const std::string dir = data_dir();
  const std::string path = dir + "/kitti/poses/09.txt";
  REQUIRE(std::filesystem::exists(path));  // [data]: its ctest case is skipped when the folder is absent
  const auto t = io::read_trajectory_file(path, io::TrajectoryFormat::kitti, io::one_node_per_second());
  const Graph g = eval::build_trajectory_graph(t.sessions.front());
  for (auto mode : {ClusteringMode::static_regions, ClusteringMode::dynamic_regions}) {
    ScatteringParams p;  // n̄ 30, f 1, R_ub 40
    p.mode = mode;
    const Clusterer c = cluster_all(g, p);
    regionmem_test::ReferenceClusterer<Graph> ref(g, p);
    std::size_t lo = g.size(), hi = 0;
    for (RegionId r : c.regions()) {
      const auto m = c.members(r);
      CHECK(ref.connected({m.begin(), m.end()}));
      lo = std::min(lo, m.size());
      hi = std::max(hi, m.size());
    }
    INFO("mode " << to_string(mode) << ": " << c.region_count() << " regions, sizes " << lo << ".." << hi);
    CHECK(c.region_count() >= 10);
    CHECK(c.region_count() <= 40);
    if (mode == ClusteringMode::static_regions) CHECK(hi <= 3 * lo);
  }
}

TEST_CASE("clustering: dynamic mode gives rounder regions where the route loops", "[clustering]") {
  // A walk confined to a 20 m x 20 m room, 1 m steps, proximity links within 1.5 m (any heading):
  // the route loops over itself all the time. Roundness of a region: sqrt(λmin / λmax) of the
  // covariance of its positions (1 = round, 0 = a line), averaged over regions of 4+ nodes.
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(0, 1);
  io::TrajectorySession s;
  Eigen::Vector2d p(0, 0);
  double h = 0;
  for (int i = 0; i < 400; ++i) {
    h += (u(rng) - 0.5);
    Eigen::Vector2d q = p + Eigen::Vector2d(std::cos(h), std::sin(h));
    if (q.cwiseAbs().maxCoeff() > 10) {
      h += 0.6 * std::numbers::pi;
      q = p + Eigen::Vector2d(std::cos(h), std::sin(h));
    }
    if (q.cwiseAbs().maxCoeff() <= 10) p = q;
    io::StampedPose sp;
    sp.stamp = i;
    sp.position = p;
    sp.heading = std::remainder(h, 2 * std::numbers::pi);
    s.poses.push_back(sp);
  }
  eval::TrajectoryGraphOptions o;
  o.proximity.radius = 1.5;
  o.proximity.max_heading_deg = 180;
  const Graph g = eval::build_trajectory_graph(s, o);
  auto roundness = [&](ClusteringMode m) {
    ScatteringParams prm;
    prm.mode = m;
    prm.radius_upper_bound = 5;
    const Clusterer c = cluster_all(g, prm);
    double sum = 0;
    int k = 0;
    for (RegionId r : c.regions()) {
      const auto mem = c.members(r);
      if (mem.size() < 4) continue;
      Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
      for (auto id : mem) {
        const Eigen::Vector2d d = g.position(id) - c.centroid(r);
        cov += d * d.transpose();
      }
      const Eigen::Vector2d ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(cov).eigenvalues();
      sum += std::sqrt(ev[0] / ev[1]);
      ++k;
    }
    return sum / k;
  };
  const double st = roundness(ClusteringMode::static_regions), dy = roundness(ClusteringMode::dynamic_regions);
  INFO("roundness static " << st << ", dynamic " << dy);
  CHECK(dy > st + 0.2);  // measured: static 0.31, dynamic 0.71
}
