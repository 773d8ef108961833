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
#include <algorithm>
#include <iostream>
#include <string>

#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/eval/trajectory_graph.hpp"
#include "regionmem/io/clustering_json.hpp"
#include "regionmem/io/clustering_svg.hpp"
#include "regionmem/io/json.hpp"
#include "regionmem/io/trajectory.hpp"

using namespace regionmem;

static const char* const usage =
    "regionmem-cluster --trajectory PATH --format kitti|tum|openloris [--session N]\n"
    "                         [--mode static|dynamic] [--cardinality N] [--shape-factor F] [--radius R]\n"
    "                         --json OUT --svg OUT";

int main(int argc, char** argv) {
  return cli::run("regionmem-cluster", usage, [&] {
    cli::Args args(argc, argv,
                   {"--trajectory", "--format", "--session", "--mode", "--cardinality", "--shape-factor", "--radius",
                    "--json", "--svg"});
    if (args.help()) {
      std::cout << usage << "\n";
      return 0;
    }
    const std::string trajectory = args.required("--trajectory");
    const std::string format = args.required("--format");
    const std::string json_out = args.required("--json");
    const std::string svg_out = args.required("--svg");
    clustering::ScatteringParams params;
    try {
      if (args.has("--mode")) params.mode = clustering::clustering_mode_from_string(args.get("--mode"));
      params.desired_cardinality = args.number("--cardinality", params.desired_cardinality);
      params.mesh_shape_factor = args.number("--shape-factor", params.mesh_shape_factor);
      params.radius_upper_bound = args.number("--radius", params.radius_upper_bound);
      params.validate();
    } catch (const regionmem::invalid_argument& e) {
      throw cli::Args::usage_error(e.what());
    }
    const auto fmt = io::trajectory_format_from_string(format);
    const io::Trajectory t = io::read_trajectory_file(trajectory, fmt, io::one_node_per_second());
    if (t.sessions.empty()) throw regionmem::invalid_argument("trajectory '" + trajectory + "' has no session");
    const io::TrajectorySession& s =
        args.has("--session") ? t.session(static_cast<int>(args.integer("--session", 0))) : t.sessions.front();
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
  });
}
