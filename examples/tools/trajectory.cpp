// SPDX-License-Identifier: BSD-3-Clause
// regionmem-trajectory: read a trajectory (or use the built-in synthetic town), build the 1 Hz node
// graph with odometry and proximity links, write a JSON summary and an SVG picture.
#include <fstream>
#include <iostream>

#include "cli.hpp"
#include "regionmem/eval/synthetic_town.hpp"
#include "regionmem/eval/trajectory_graph.hpp"
#include "regionmem/io/json.hpp"
#include "regionmem/io/svg.hpp"
#include "regionmem/io/trajectory.hpp"

using namespace regionmem;

static const char* const usage =
    "regionmem-trajectory [--trajectory PATH --format kitti|tum|openloris] [--session N] [--seed S]\n"
    "                     [--json OUT.json] [--svg OUT.svg] [--graph-json OUT.json]\n"
    "  Without --trajectory, the built-in synthetic town (seed S, default 1) is used.";

int main(int argc, char** argv) {
  return cli::run("regionmem-trajectory", usage, [&] {
    cli::Args args(argc, argv, {"--trajectory", "--format", "--session", "--seed", "--json", "--svg", "--graph-json"});
    if (args.help()) {
      std::cout << usage << "\n";
      return 0;
    }
    io::Trajectory traj;
    std::string format = "synthetic";
    if (args.has("--trajectory")) {
      format = args.required("--format");
      traj = io::read_trajectory_file(args.required("--trajectory"), io::trajectory_format_from_string(format),
                                  io::one_node_per_second());
    } else {
      if (args.has("--format")) throw cli::Args::usage_error("--format needs --trajectory");
      const auto seed = args.integer("--seed", 1);
      if (seed < 0) throw cli::Args::usage_error("--seed must be >= 0");
      traj = eval::subsample(eval::synthetic_town(static_cast<std::uint64_t>(seed)), 1.0);
    }
    const int session_id = static_cast<int>(args.integer("--session", traj.sessions.front().id));
    const io::TrajectorySession& session = traj.session(session_id);
    const auto graph = eval::build_trajectory_graph(session);

    std::size_t odometry = 0, proximity = 0;
    for (const auto& l : graph.links()) (l.kind == LinkKind::odometry ? odometry : proximity) += 1;
    Eigen::AlignedBox2d box;
    double length = 0;
    for (std::size_t i = 0; i < session.poses.size(); ++i) {
      box.extend(session.poses[i].position);
      if (i) length += (session.poses[i].position - session.poses[i - 1].position).norm();
    }

    nlohmann::json summary;
    summary["schema"] = "regionmem.trajectory/1";
    summary["trajectory"] = traj.name;
    summary["format"] = format;
    summary["node_rate_hz"] = 1.0;
    summary["session"] = session_id;
    nlohmann::json sessions = nlohmann::json::array();
    for (const auto& s : traj.sessions)
      sessions.push_back({{"id", s.id}, {"nodes", s.poses.size()}, {"duration_s", s.duration()}});
    summary["sessions"] = sessions;
    summary["nodes"] = graph.size();
    summary["length_m"] = length;
    summary["links"] = {{"odometry", odometry}, {"proximity", proximity}};
    summary["proximity_rule"] = {{"radius_m", 5.0}, {"max_heading_deg", 20.0}, {"min_age_s", 10.0}};
    summary["bounds"] = {{"min", {box.min().x(), box.min().y()}}, {"max", {box.max().x(), box.max().y()}}};
    summary["graph_bytes"] = graph.memory_bytes();

    if (args.has("--json")) io::write_json_file(args.get("--json"), summary);
    if (args.has("--graph-json")) io::write_json_file(args.get("--graph-json"), io::graph_to_json(graph));
    if (args.has("--svg")) {
      Eigen::AlignedBox2d view = box;
      const double pad = std::max(5.0, 0.03 * box.sizes().maxCoeff());
      view.extend(box.min() - Eigen::Vector2d(pad, pad));
      view.extend(box.max() + Eigen::Vector2d(pad, pad + 0.25 * box.sizes().y()));  // room for the legend
      io::SvgCanvas svg(900, 700, view);
      std::vector<Eigen::Vector2d> path;
      for (const auto& p : session.poses) path.push_back(p.position);
      for (const auto& l : graph.links())
        if (l.kind == LinkKind::proximity) svg.line(graph.position(l.a), graph.position(l.b), "#d62728", 1.0, 0.6);
      svg.polyline(path, "#1f77b4", 1.5);
      for (const auto& l : graph.links())
        if (l.kind == LinkKind::proximity) svg.circle(graph.position(l.b), 2.5, "#d62728");
      svg.circle(path.front(), 5, "#2ca02c");
      svg.circle(path.back(), 5, "#000000");
      svg.legend({{traj.name + " session " + std::to_string(session_id) + ": " + std::to_string(graph.size()) +
                       " nodes at 1 Hz, " + std::to_string(static_cast<long long>(length)) + " m",
                   ""},
                  {"path (odometry links)", "#1f77b4"},
                  {"nodes with a proximity link: < 5 m, < 20 deg, > 10 s older (" + std::to_string(proximity) + " links)", "#d62728"},
                  {"start", "#2ca02c"},
                  {"end", "#000000"}});
      svg.write_file(args.get("--svg"));
    }
    std::cout << traj.name << " session " << session_id << ": " << graph.size() << " nodes, " << odometry
              << " odometry links, " << proximity << " proximity links, " << static_cast<long long>(length)
              << " m\n";
    return 0;
  });
}
