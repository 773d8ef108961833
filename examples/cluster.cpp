// SPDX-License-Identifier: BSD-3-Clause
// regionmem-cluster: clusters one session of a trajectory into scattering regions and writes a
// JSON report and an SVG picture.
//
//   regionmem-cluster --trajectory PATH --format kitti|tum|openloris [--session N]
//                     [--mode static|dynamic] [--cardinality N] [--shape-factor F] [--radius R]
//                     --json OUT --svg OUT
//
// Nodes at 1 Hz, odometry links, proximity links to earlier nodes within 5 m and 20° that are
// more than 10 s older (standing in for loop closures), built by eval::build_trajectory_graph.
// Each node is clustered right after it enters the graph with its links, as a SLAM host would.
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <optional>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/eval/trajectory_graph.hpp"
#include "regionmem/io/clustering_json.hpp"
#include "regionmem/io/clustering_svg.hpp"
#include "regionmem/io/json.hpp"
#include "regionmem/io/trajectory.hpp"

using namespace regionmem;

namespace {

constexpr const char* usage_text =
    "usage: regionmem-cluster --trajectory PATH --format kitti|tum|openloris [--session N]\n"
    "                         [--mode static|dynamic] [--cardinality N] [--shape-factor F] [--radius R]\n"
    "                         --json OUT --svg OUT\n";

[[noreturn]] void usage(const std::string& why) {
  std::cerr << "regionmem-cluster: " << why << "\n" << usage_text;
  std::exit(2);
}

double parse_number(const std::string& flag, const std::string& v) {
  try {
    std::size_t used = 0;
    const double x = std::stod(v, &used);
    if (used != v.size()) throw std::invalid_argument(v);
    return x;
  } catch (const std::exception&) {
    usage(flag + " expects a number, got '" + v + "'");
  }
}

int parse_int(const std::string& flag, const std::string& v) {
  try {
    std::size_t used = 0;
    const long x = std::stol(v, &used);
    if (used != v.size() || x < -1000000 || x > 1000000) throw std::invalid_argument(v);
    return static_cast<int>(x);
  } catch (const std::exception&) {
    usage(flag + " expects an integer, got '" + v + "'");
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string trajectory, format, json_out, svg_out;
  std::optional<int> session;
  clustering::ScatteringParams params;
  try {
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "--help" || a == "-h") {
        std::cout << usage_text;
        return 0;
      }
      if (i + 1 >= argc) usage("missing value after " + a);
      const std::string v = argv[++i];
      if (a == "--trajectory") trajectory = v;
      else if (a == "--format") format = v;
      else if (a == "--session") session = parse_int(a, v);
      else if (a == "--mode") params.mode = clustering::clustering_mode_from_string(v);
      else if (a == "--cardinality") params.desired_cardinality = parse_number(a, v);
      else if (a == "--shape-factor") params.mesh_shape_factor = parse_number(a, v);
      else if (a == "--radius") params.radius_upper_bound = parse_number(a, v);
      else if (a == "--json") json_out = v;
      else if (a == "--svg") svg_out = v;
      else usage("unknown flag " + a);
    }
  } catch (const regionmem::invalid_argument& e) {
    usage(e.what());
  }
  if (trajectory.empty()) usage("--trajectory is required");
  if (format.empty()) usage("--format is required");
  if (json_out.empty()) usage("--json is required");
  if (svg_out.empty()) usage("--svg is required");

  try {
    params.validate();
    const auto fmt = trajectory_format_from_string(format);
    const Trajectory t = read_trajectory_file(trajectory, fmt, one_node_per_second());
    if (t.sessions.empty()) throw regionmem::invalid_argument("trajectory '" + trajectory + "' has no session");
    const TrajectorySession& s = session ? t.session(*session) : t.sessions.front();
    std::cerr << "regionmem-cluster: " << t.name << " session " << s.id << ": " << s.poses.size()
              << " nodes at 1 Hz, mode " << clustering::to_string(params.mode) << "\n";

    // The full graph of the session; the host's graph grows node by node from it, and the
    // clusterer hears of each node after its links are in.
    const auto full = eval::build_trajectory_graph(s);
    eval::TrajectoryGraph g;
    g.reserve(full.size());
    clustering::ScatteringClusterer<eval::TrajectoryGraph> c(g, params);
    for (const auto& n : full.nodes()) {
      g.add_node(n);
      for (const auto& nb : full.neighbors(n.id))
        if (g.contains(nb.id)) g.add_link(nb.id, n.id, nb.kind);
      c.add_node(n.id);
    }

    nlohmann::json report;
    report["schema"] = "regionmem.cluster-report/1";
    report["trajectory"] = t.name;
    report["session"] = s.id;
    report["parameters"] = io::scattering_params_to_json(params);
    nlohmann::json nodes = nlohmann::json::array();
    for (const auto& n : g.nodes())
      nodes.push_back({{"id", n.id}, {"x", n.position.x()}, {"y", n.position.y()}, {"region", c.region_of(n.id)}});
    report["nodes"] = std::move(nodes);
    nlohmann::json links = nlohmann::json::array();
    for (const auto& l : g.links()) links.push_back(nlohmann::json::array({l.a, l.b}));
    report["links"] = std::move(links);
    nlohmann::json regions = nlohmann::json::array();
    std::size_t smallest = c.node_count(), largest = 0;
    for (RegionId r : c.regions()) {
      const auto cen = c.centroid(r);
      regions.push_back({{"id", r},
                         {"size", c.region_size(r)},
                         {"centroid", {cen.x(), cen.y()}},
                         {"scattering", c.scattering(r)},
                         {"equivalent_radius", c.equivalent_radius(r)}});
      smallest = std::min(smallest, c.region_size(r));
      largest = std::max(largest, c.region_size(r));
    }
    report["regions"] = std::move(regions);
    report["global_mesh"] = c.global_mesh();
    report["threshold"] = c.threshold();
    io::write_json_file(json_out, report);

    io::ClusteringSvgOptions so;
    so.title = t.name + " session " + std::to_string(s.id);
    io::write_clustering_svg(svg_out, c, so);
    std::cerr << "regionmem-cluster: " << c.region_count() << " regions, sizes " << smallest << ".." << largest
              << ", m_tot " << c.global_mesh() << " m; wrote " << json_out << " and " << svg_out << "\n";
    return 0;
  } catch (const regionmem::error& e) {
    std::cerr << "regionmem-cluster: " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "regionmem-cluster: " << e.what() << "\n";
    return 1;
  }
}
