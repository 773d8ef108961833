// SPDX-License-Identifier: BSD-3-Clause
// regionmem-bench-removal: cost of RegionMemory::remove_link / remove_node / merge_nodes against
// the map size.
//
//   regionmem-bench-removal [--quick] [--ops K]
//
// Builds a map through the facade (RegionPolicy, N = 50, stm 10; clustering in static mode): a
// boustrophedon drive over rows of 100 keyframes 2 m apart, rows 4 m apart, with a loop closure
// every 10th keyframe to the keyframe beside it in the row before (so removing a link or a node
// mostly leaves its region connected, and sometimes splits it). At each map size it then times K
// calls of each kind, on a fresh copy of the map each:
//   remove_link  a random loop closure (taken back);
//   remove_node  a random node (mostly LTM: a culled keyframe);
//   merge_nodes  a new keyframe (added and decided, not timed) into the previous one (rehearsal).
// Sizes 10^4 and 10^6 nodes (--quick: 10^3 and 10^4, the ctest smoke run). Reports µs per call
// (mean without the slowest 1%, preemptions on a shared machine; and the median) and the ratio
// largest / smallest size. JSON on stdout, progress on stderr.
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <iostream>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "regionmem/predict/baselines.hpp"
#include "regionmem/region_memory.hpp"

using namespace regionmem;
using Clock = std::chrono::steady_clock;
using Memory = RegionMemory<PoseNode2d, predict::CentroidRegionPredictor, memory::RegionPolicy>;

namespace {

constexpr std::int64_t row = 100;

PoseNode2d keyframe(std::int64_t k) {
  const std::int64_t r = k / row, c = k % row;
  PoseNode2d n;
  n.id = k;
  n.position = {2.0 * static_cast<double>(r % 2 == 0 ? c : row - 1 - c), 4.0 * static_cast<double>(r)};
  n.stamp = static_cast<double>(k);
  return n;
}

/// The keyframe beside k in the previous row (the drive turns at each row's end).
std::int64_t beside(std::int64_t k) { return (k / row) * row - 1 - k % row; }

Memory build(std::size_t nodes) {
  RegionMemoryParams p;
  p.memory.capacity = 50;
  p.memory.stm_size = 10;
  Memory rm(p);
  const std::vector<float> none;
  for (std::int64_t k = 0; k < static_cast<std::int64_t>(nodes); ++k) {
    (void)rm.add_keyframe(keyframe(k), none);
    if (k >= row && k % 10 == 0) (void)rm.add_loop_closure(beside(k), k);
    (void)rm.decide(std::nullopt, false);
  }
  return rm;
}

struct Timing {
  double trimmed_us, median_us;
};

Timing summarise(std::vector<double> ns) {
  std::sort(ns.begin(), ns.end());
  const std::size_t keep = ns.size() - ns.size() / 100;
  double sum = 0;
  for (std::size_t i = 0; i < keep; ++i) sum += ns[i];
  return {sum / static_cast<double>(keep) / 1000.0, ns[ns.size() / 2] / 1000.0};
}

template <class F>
double timed(F&& f) {
  const auto t0 = Clock::now();
  f();
  return static_cast<double>(std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - t0).count());
}

/// Times `ops` calls of one kind on a copy of the map (state saved and loaded would be O(map)
/// per copy; building again is simpler and exact).
nlohmann::json measure(std::size_t nodes, std::size_t ops, std::uint64_t seed) {
  nlohmann::json out;
  const auto n = static_cast<std::int64_t>(nodes);
  std::mt19937_64 rng(seed);
  std::size_t sink = 0;
  {  // remove_link: a loop closure at a random keyframe of the rows after the first
    Memory rm = build(nodes);
    std::vector<double> ns;
    std::uniform_int_distribution<std::int64_t> pick(row / 10 + 1, n / 10 - 1);
    for (std::size_t i = 0; i < ops; ++i) {
      const std::int64_t k = 10 * pick(rng);
      if (!rm.graph().contains(k) || !rm.graph().contains(beside(k)) || !rm.graph().linked(beside(k), k)) continue;
      ns.push_back(timed([&] { sink += rm.remove_link(beside(k), k).changes.moved.size(); }));
    }
    const Timing t = summarise(ns);
    out["remove_link"] = {{"us_per_call", t.trimmed_us}, {"median_us", t.median_us}, {"calls", ns.size()}};
  }
  {  // remove_node: a random node of the map but the newest row
    Memory rm = build(nodes);
    std::vector<double> ns;
    std::uniform_int_distribution<std::int64_t> pick(0, n - row - 1);
    for (std::size_t i = 0; i < ops; ++i) {
      const std::int64_t k = pick(rng);
      if (!rm.graph().contains(k)) continue;
      ns.push_back(timed([&] { sink += rm.remove_node(k).changes.moved.size(); }));
    }
    const Timing t = summarise(ns);
    out["remove_node"] = {{"us_per_call", t.trimmed_us}, {"median_us", t.median_us}, {"calls", ns.size()}};
  }
  {  // merge_nodes: each new keyframe into the previous one
    Memory rm = build(nodes);
    std::vector<double> ns;
    const std::vector<float> none;
    std::int64_t into = n - 1;
    for (std::size_t i = 0; i < ops; ++i) {
      PoseNode2d kf = keyframe(n - 1);
      kf.id = n + static_cast<std::int64_t>(i);
      kf.position.x() += 0.01;  // the robot stood still: a rehearsal merge
      (void)rm.add_keyframe(kf, none);
      (void)rm.decide(std::nullopt, false);
      ns.push_back(timed([&] { sink += rm.merge_nodes(kf.id, into).changes.moved.size(); }));
    }
    const Timing t = summarise(ns);
    out["merge_nodes"] = {{"us_per_call", t.trimmed_us}, {"median_us", t.median_us}, {"calls", ns.size()},
                          {"final_weight", rm.memory().weight_of(into)}};
  }
  if (sink == static_cast<std::size_t>(-1)) std::cerr << sink;  // keep the results observable
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  return cli::run("regionmem-bench-removal", "regionmem-bench-removal [--quick] [--ops K]", [&] {
    bool quick = false;
    std::size_t ops = 0;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "--quick") {
        quick = true;
      } else if (a == "--ops" && i + 1 < argc) {
        const std::string v = argv[++i];
        char* end = nullptr;
        const unsigned long long x = std::strtoull(v.c_str(), &end, 10);
        if (v.empty() || v[0] == '-' || *end != '\0' || x == 0 || x > 100000) {
          std::cerr << "regionmem-bench-removal: --ops must be an integer in [1, 1e5], got '" << v << "'\n";
          return 1;
        }
        ops = static_cast<std::size_t>(x);
      } else {
        std::cerr << "usage: regionmem-bench-removal [--quick] [--ops K]\n";
        return 2;
      }
    }
    const std::vector<std::size_t> sizes = quick ? std::vector<std::size_t>{1000, 10000}
                                                 : std::vector<std::size_t>{10000, 1000000};
    if (ops == 0) ops = quick ? 50 : 2000;
    nlohmann::json results = nlohmann::json::array();
    std::vector<nlohmann::json> per;
    for (const std::size_t nodes : sizes) {
      std::cerr << "map of " << nodes << " nodes...\n";
      per.push_back(measure(nodes, ops, 20261222));
      results.push_back({{"nodes", nodes}, {"calls", per.back()}});
      std::cerr << "  " << per.back().dump() << "\n";
    }
    nlohmann::json ratios;
    for (const char* k : {"remove_link", "remove_node", "merge_nodes"})
      ratios[k] = per.back()[k]["us_per_call"].get<double>() / per.front()[k]["us_per_call"].get<double>();
    std::cout << nlohmann::json{{"results", results}, {"ratio_largest_over_smallest", ratios}, {"ops", ops}}.dump(1)
              << "\n";
    return 0;
  });
}
