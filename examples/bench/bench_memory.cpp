// SPDX-License-Identifier: BSD-3-Clause
// regionmem-bench-memory: per-step time of WorkingMemory::step() for RegionPolicy and RtabmapPolicy
// with WM capacity N = 50 and 5000 and an LTM of 10^4, 10^5 and 10^6 nodes.
//
// The map: a serpentine of streets 500 nodes long (1 m apart), streets 20 m apart, odometry links,
// regions of 30 consecutive nodes (the clusterer's typical size). The memory starts with the
// newest N map nodes in WM and the rest in LTM. The robot then revisits a street in the middle of
// the map: each new node lies 0.5 m beside an old node, linked to the previous new node
// (odometry) and to that old node (proximity); it is labelled with the old node's region (the
// argmax labeller); the highest hypothesis is that old node when it is in WM, else the first WM
// node (lowest weight, oldest); the region scores are 8 regions: the current one 0.9, the next two 0.6 / 0.4, the previous
// 0.3 and four far ones 0.05 (a predictor's top-8). Only step() is timed; each figure is the
// median of three runs (one with --quick).
//
// us_per_step is the thread's CPU time per step() (robust on a shared machine); wall_us_per_step
// is the wall-clock time of the same calls.
// Output (stdout): {"results": [{"policy", "wm", "ltm", "us_per_step", "wall_us_per_step", "steps"}...],
//                   "ratio_ltm_max_over_min": {"region/50": r, ...}, "machine": "..."}
// --max-loads K sets the step's LTM load budget (MemoryParams::max_loads; 0, the default, is
// uncapped, the paper's setting); --region-order oldest-first|spread|linked the region policy's order.
// Usage: regionmem-bench-memory [--quick] [--steps K] [--max-loads K] [--region-order O]
#include <algorithm>
#include <chrono>
#include <ctime>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <map>
#include <string>
#include <type_traits>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli.hpp"

#include "regionmem/memory/policies.hpp"
#include "regionmem/memory/registry.hpp"

using namespace regionmem;
using namespace regionmem::memory;
using Graph = MapGraph<PoseNode2d>;
using Id = std::int64_t;

namespace {

constexpr std::size_t street = 500;
constexpr double street_gap = 20.0;
constexpr std::size_t region_size = 30;

Eigen::Vector2d map_position(std::size_t i) {
  const std::size_t row = i / street, col = i % street;
  const double x = (row % 2 == 0) ? static_cast<double>(col) : static_cast<double>(street - 1 - col);
  return {x, street_gap * static_cast<double>(row)};
}

Graph build_map(std::size_t n) {
  Graph g;
  g.reserve(n + 100000);
  for (std::size_t i = 0; i < n; ++i) {
    PoseNode2d node;
    node.id = static_cast<Id>(i);
    node.position = map_position(i);
    node.stamp = static_cast<double>(i);
    g.add_node(node);
    if (i > 0) g.add_link(static_cast<Id>(i - 1), static_cast<Id>(i), LinkKind::odometry);
  }
  return g;
}

RegionId region_of_map_node(std::size_t i) { return static_cast<RegionId>(i / region_size); }

/// CPU time of this thread (microseconds): unlike wall time it does not count the time other
/// processes on a shared machine take from us.
double thread_cpu_us() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e6 + static_cast<double>(ts.tv_nsec) * 1e-3;
}

struct Timing {
  double cpu_us;
  double wall_us;
};

std::size_t g_max_loads = 0;  // the command line's budget and order
RegionOrder g_order = RegionOrder::oldest_first;

template <class Policy>
Timing run(const Graph& base, std::size_t map_nodes, std::size_t capacity, std::size_t steps, std::size_t warmup) {
  Graph g = base;
  MemoryParams params{capacity, 10};
  params.max_loads = g_max_loads;
  Policy policy;
  if constexpr (std::is_same_v<Policy, RegionPolicy>) policy.template part<RegionRetrieval>().order = g_order;
  WorkingMemory<Graph, Policy> m(g, params, policy);
  MemorySnapshot<Id> s;
  s.params = m.params();
  s.nodes.reserve(map_nodes);
  for (std::size_t i = 0; i < map_nodes; ++i)
    s.nodes.push_back({static_cast<Id>(i), i + capacity >= map_nodes ? Place::wm : Place::ltm, region_of_map_node(i), 0});
  m.import_state(s);

  // The revisited street: the middle of the map, walked in its own direction.
  const std::size_t start = (map_nodes / 2) / street * street;
  const std::size_t regions = (map_nodes + region_size - 1) / region_size;
  double total_us = 0, wall_us = 0;
  Id prev = -1;
  for (std::size_t k = 0; k < warmup + steps; ++k) {
    const std::size_t old = start + (k % street);
    const Id id = static_cast<Id>(map_nodes + k);
    PoseNode2d node;
    node.id = id;
    node.position = map_position(old) + Eigen::Vector2d(0.0, 0.5);
    node.stamp = static_cast<double>(map_nodes + k);
    g.add_node(node);
    if (prev >= 0) g.add_link(prev, id, LinkKind::odometry);
    g.add_link(static_cast<Id>(old), id, LinkKind::proximity);
    prev = id;

    const RegionId r = region_of_map_node(old);
    RegionChanges<Id> ch;
    ch.assigned.push_back({id, r});
    std::vector<ScoredRegion> scores{{r, 0.9f}};
    if (r + 1 < regions) scores.push_back({r + 1, 0.6f});
    if (r + 2 < regions) scores.push_back({r + 2, 0.4f});
    if (r > 0) scores.push_back({r - 1, 0.3f});
    for (RegionId f = 1; f <= 4; ++f) scores.push_back({static_cast<RegionId>((r + f * 997) % regions), 0.05f});
    std::sort(scores.begin(), scores.end(), [](const ScoredRegion& a, const ScoredRegion& b) { return a.region < b.region; });
    scores.erase(std::unique(scores.begin(), scores.end(),
                             [](const ScoredRegion& a, const ScoredRegion& b) { return a.region == b.region; }),
                 scores.end());
    std::optional<Id> h;
    if (m.place_of(static_cast<Id>(old)) == Place::wm) h = static_cast<Id>(old);
    else if (m.wm_size() > 0) {
      m.for_each_wm_by_weight([&](Id c) {  // any WM node; the host would pick its most similar one
        h = c;
        return false;
      });
    }
    const auto in = StepInput<Id>(id, ch).with_hypothesis(h).with_scores(scores);
    const double c0 = thread_cpu_us();
    const auto t0 = std::chrono::steady_clock::now();
    const auto d = m.step(in);
    const auto t1 = std::chrono::steady_clock::now();
    const double c1 = thread_cpu_us();
    if (k >= warmup) {
      total_us += c1 - c0;
      wall_us += std::chrono::duration<double, std::micro>(t1 - t0).count();
    }
    if (d.retrieved.size() > capacity + 100) std::abort();  // keep `d` observable
  }
  return {total_us / static_cast<double>(steps), wall_us / static_cast<double>(steps)};
}

int usage() {
  std::cerr << "usage: regionmem-bench-memory [--quick] [--steps K] [--max-loads K] [--region-order oldest-first|spread|linked]\n"
               "  per-step time of RegionPolicy and RtabmapPolicy, N = 50 / 5000, LTM 1e4 / 1e5 / 1e6\n"
               "  (--quick: LTM 1e3 / 1e4, few steps, for the smoke test); JSON on stdout\n";
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  return cli::run("regionmem-bench-memory", "regionmem-bench-memory [--quick] [--steps K]", [&] {
    bool quick = false;
    std::size_t steps = 0;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "--quick") quick = true;
      else if (a == "--steps" && i + 1 < argc) {
        const std::string v = argv[++i];
        char* end = nullptr;
        const unsigned long long x = std::strtoull(v.c_str(), &end, 10);
        if (v.empty() || *end != '\0' || x == 0 || x > 1000000) {
          std::cerr << "regionmem-bench-memory: --steps must be an integer in [1, 1e6], got '" << v << "'\n";
          return 1;
        }
        steps = static_cast<std::size_t>(x);
      } else if (a == "--max-loads" && i + 1 < argc) {
        const std::string v = argv[++i];
        char* end = nullptr;
        const unsigned long long x = std::strtoull(v.c_str(), &end, 10);
        if (v.empty() || v[0] == '-' || *end != '\0') {
          std::cerr << "regionmem-bench-memory: --max-loads must be a non-negative integer, got '" << v << "'\n";
          return 1;
        }
        g_max_loads = static_cast<std::size_t>(x);
      } else if (a == "--region-order" && i + 1 < argc) {
        g_order = region_order_from_string(argv[++i]);
      } else return usage();
    }
    const std::vector<std::size_t> ltms = quick ? std::vector<std::size_t>{1000, 10000}
                                                : std::vector<std::size_t>{10000, 100000, 1000000};
    const std::vector<std::size_t> caps{50, 5000};
    nlohmann::json results = nlohmann::json::array();
    std::map<std::string, std::pair<double, double>> first_last;
    for (std::size_t ltm : ltms) {
      for (std::size_t n : caps) {
        const std::size_t map_nodes = ltm + n;
        std::cerr << "map of " << map_nodes << " nodes, N = " << n << "...\n";
        const Graph base = build_map(map_nodes);
        const std::size_t k = steps != 0 ? steps : (quick ? 50 : (n <= 50 ? 10000 : 1500));
        const std::size_t warm = quick ? 20 : (n <= 50 ? 300 : 200);
        auto one = [&]<class Policy>(std::type_identity<Policy>) {
          const std::string policy(memory::policy_name<Policy>());
          // Median of three runs: the machine is shared, single runs are noisy.
          std::vector<Timing> reps;
          for (int rep = 0; rep < (quick ? 1 : 3); ++rep) reps.push_back(run<Policy>(base, map_nodes, n, k, warm));
          std::sort(reps.begin(), reps.end(), [](const Timing& a, const Timing& b) { return a.cpu_us < b.cpu_us; });
          const double us = reps[reps.size() / 2].cpu_us;
          const double wall = reps[reps.size() / 2].wall_us;
          std::cerr << "  " << policy << ": " << us << " us/step (cpu), " << wall << " (wall)\n";
          results.push_back({{"policy", policy}, {"wm", n}, {"ltm", ltm}, {"us_per_step", us},
                             {"wall_us_per_step", wall}, {"steps", k}});
          auto& fl = first_last[policy + "/" + std::to_string(n)];
          if (ltm == ltms.front()) fl.first = us;
          if (ltm == ltms.back()) fl.second = us;
        };
        one(std::type_identity<RegionPolicy>{});
        one(std::type_identity<RtabmapPolicy>{});
      }
    }
    nlohmann::json ratios;
    for (const auto& [key, fl] : first_last) ratios[key] = fl.second / fl.first;
    nlohmann::json out{{"results", results},
                       {"ratio_ltm_max_over_min", ratios},
                       {"ltm_min", ltms.front()},
                       {"ltm_max", ltms.back()},
                       {"nodes_per_region", region_size},
                       {"max_loads", g_max_loads},
                       {"region_order", std::string(to_string(g_order))}};
    std::cout << out.dump(1) << "\n";
    return 0;
  });
}
