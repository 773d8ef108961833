// SPDX-License-Identifier: BSD-3-Clause
// regionmem-bench-cluster: insertion cost of the scattering clusterer against the map size.
//
//   regionmem-bench-cluster [--quick] [--seed N]
//
// Drives a long synthetic trajectory (eval::synthetic_town on a 400 x 400 grid of 100 m blocks,
// 10 m/s, one node per second, so the route keeps reaching new streets and revisits stay local),
// builds its graph (odometry + proximity links, at most 3 per new node), and clusters it node by
// node in both modes, timing every add_node call. For each checkpoint N it reports the time per
// insertion over the last 10% of nodes before N, from the same run (mean without the slowest 1%
// of calls, which on a shared machine are preemptions; also the plain mean and the median):
//   incremental (the library) at 10^4, 10^5, 10^6 nodes; reference (tests/support, from scratch)
//   at 10^3, 2·10^3, 4·10^3 nodes. --quick: 10^3 / 10^4 and 250 / 500 / 1000 (the ctest smoke run).
// Prints {"results": [{"impl", "mode", "nodes", "us_per_node"}], ...} on stdout; progress on stderr.
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <iostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "../../tests/support/clustering_reference.hpp"
#include "cli.hpp"
#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/eval/synthetic_town.hpp"
#include "regionmem/eval/trajectory_graph.hpp"

using namespace regionmem;
using Clock = std::chrono::steady_clock;

namespace {

io::TrajectorySession long_session(std::size_t nodes, std::uint64_t seed) {
  eval::SyntheticTownParams p;
  p.seed = seed;
  p.blocks_x = 400;
  p.blocks_y = 400;
  p.block_size = 100.0;
  p.speed = 10.0;
  p.rate_hz = 1.0;
  p.loops = 1;
  for (;;) {
    auto t = eval::synthetic_town(p);
    auto& s = t.sessions.front();
    if (s.poses.size() >= nodes) {
      s.poses.resize(nodes);
      return std::move(s);
    }
    p.loops = static_cast<int>(static_cast<double>(p.loops) * 1.5 * static_cast<double>(nodes) /
                               static_cast<double>(s.poses.size())) + 1;
  }
}

struct Window {
  double trimmed, mean, median;  // µs per insertion
};

/// µs per insertion over the last 10% of nodes before each checkpoint.
template <class Insert>
std::vector<Window> timed_run(std::size_t total, const std::vector<std::size_t>& checkpoints, Insert&& insert,
                              const std::string& label) {
  std::vector<double> ns(total);
  for (std::size_t i = 0; i < total; ++i) {
    const auto t0 = Clock::now();
    insert(i);
    const auto t1 = Clock::now();
    ns[i] = static_cast<double>(std::chrono::duration_cast<std::chrono::nanoseconds>(t1 - t0).count());
    if ((i + 1) % 100000 == 0) std::cerr << "  " << label << ": " << (i + 1) << " nodes\n";
  }
  std::vector<Window> out;
  for (std::size_t n : checkpoints) {
    std::vector<double> w(ns.begin() + static_cast<std::ptrdiff_t>(n - n / 10), ns.begin() + static_cast<std::ptrdiff_t>(n));
    std::sort(w.begin(), w.end());
    Window r;
    double sum = 0;
    for (double x : w) sum += x;
    r.mean = sum / static_cast<double>(w.size()) / 1000.0;
    const std::size_t keep = w.size() - w.size() / 100;  // drop the slowest 1%: preemption on a shared machine
    sum = 0;
    for (std::size_t i = 0; i < keep; ++i) sum += w[i];
    r.trimmed = sum / static_cast<double>(keep) / 1000.0;
    r.median = w[w.size() / 2] / 1000.0;
    out.push_back(r);
  }
  return out;
}

}  // namespace

static const char* const usage = "regionmem-bench-cluster [--quick] [--seed N]";

int main(int argc, char** argv) {
  return cli::run("regionmem-bench-cluster", usage, [&] {
    cli::Args args(argc, argv, {"--seed"}, {"--quick"});
    if (args.help()) {
      std::cout << usage << "\n";
      return 0;
    }
    const bool quick = args.has("--quick");
    const long long seed_arg = args.integer("--seed", 1);
    if (seed_arg < 0) throw cli::Args::usage_error("--seed must be >= 0");
    const auto seed = static_cast<std::uint64_t>(seed_arg);
    const std::vector<std::size_t> inc_points = quick ? std::vector<std::size_t>{1000, 10000}
                                                      : std::vector<std::size_t>{10000, 100000, 1000000};
    const std::vector<std::size_t> ref_points = quick ? std::vector<std::size_t>{250, 500, 1000}
                                                      : std::vector<std::size_t>{1000, 2000, 4000};
    const std::size_t total = inc_points.back();
    std::cerr << "regionmem-bench-cluster: building a " << total << "-node synthetic trajectory graph\n";
    const auto session = long_session(total, seed);
    eval::TrajectoryGraphOptions go;
    go.max_proximity_links = 3;
    const auto graph = eval::build_trajectory_graph(session, go);
    std::cerr << "  " << graph.size() << " nodes, " << graph.link_count() << " links\n";

    nlohmann::json results = nlohmann::json::array();
    for (auto mode : {clustering::ClusteringMode::static_regions, clustering::ClusteringMode::dynamic_regions}) {
      clustering::ScatteringParams p;
      p.mode = mode;
      // The clusterer sees the whole graph but only counts links between clustered nodes, which
      // is what a host adding node by node gives it.
      clustering::ScatteringClusterer<eval::TrajectoryGraph> c(graph, p);
      const auto us = timed_run(total, inc_points, [&](std::size_t i) { (void)c.add_node(graph.id_at(static_cast<std::uint32_t>(i))); },
                                std::string("incremental ") + std::string(clustering::to_string(mode)));
      for (std::size_t k = 0; k < us.size(); ++k)
        results.push_back({{"impl", "incremental"}, {"mode", clustering::to_string(mode)}, {"nodes", inc_points[k]},
                           {"us_per_node", us[k].trimmed}, {"us_per_node_mean", us[k].mean},
                           {"us_per_node_median", us[k].median}});
      std::cerr << "  incremental " << clustering::to_string(mode) << ": " << c.region_count() << " regions, "
                << c.memory_bytes() / 1024 << " KiB\n";

      // The reference on a graph of the first nodes only (it scans all graph links per call).
      const std::size_t rn = ref_points.back();
      io::TrajectorySession head = session;
      head.poses.resize(rn);
      const auto small = eval::build_trajectory_graph(head, go);
      // The reference scans every graph link per call, so it gets a graph that grows with it (the
      // graph insertion is inside the timing; it costs microseconds against the reference's
      // milliseconds).
      eval::TrajectoryGraph growing;
      regionmem_test::ReferenceClusterer<eval::TrajectoryGraph> gref(growing, p);
      const auto rus = timed_run(rn, ref_points, [&](std::size_t i) {
        const auto& n = small.node_at(static_cast<std::uint32_t>(i));
        growing.add_node(n);
        for (const auto& nb : small.neighbors(n.id))
          if (growing.contains(nb.id)) growing.add_link(nb.id, n.id, nb.kind);
        (void)gref.add_node(n.id);
      }, std::string("reference ") + std::string(clustering::to_string(mode)));
      for (std::size_t k = 0; k < rus.size(); ++k)
        results.push_back({{"impl", "reference"}, {"mode", clustering::to_string(mode)}, {"nodes", ref_points[k]},
                           {"us_per_node", rus[k].trimmed}, {"us_per_node_mean", rus[k].mean},
                           {"us_per_node_median", rus[k].median}});
    }
    nlohmann::json out;
    out["results"] = std::move(results);
    out["trajectory"] = "synthetic_town seed " + std::to_string(seed) + ", 400x400 blocks of 100 m, 10 m/s, 1 Hz";
    out["window"] =
        "last 10% of nodes before each checkpoint; us_per_node: mean without the slowest 1% of calls "
        "(preemption), us_per_node_mean: plain mean, us_per_node_median: median";
    std::cout << out.dump(1) << "\n";
    return 0;
  });
}
