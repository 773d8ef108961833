// SPDX-License-Identifier: BSD-3-Clause
// regionmem-toy-host: a toy SLAM host wired to regionmem the way docs/integration.md describes:
// create node -> cluster -> predict -> loop search over WM -> step -> apply the decision to the
// host's own storage (a RAM table for STM + WM descriptors, a "disk" table for LTM).
//
// Session 1 explores the built-in synthetic town (eval::synthetic_town, 1 node per second) with
// UnboundedPolicy, clusters on line (ScatteringClusterer) and records (descriptor, region) pairs;
// a CentroidRegionPredictor is trained on them. The memory state is saved as JSON
// ("regionmem.memory/1") and loaded for session 2, which starts with a chosen WM (the newest N
// nodes of session 1) and replays the drive with new observation noise under RegionPolicy,
// RtabmapPolicy and UnboundedPolicy. In session 2 a node's region is the argmax of the smoothed
// prediction (DESIGN.md §6). A loop closure is accepted when the most similar WM node has cosine
// similarity >= --threshold and lies within 8 m and 30° (the stand-in for geometric
// verification); the report counts session-2 nodes with a true match in session 1 (within 5 m
// and 20°) and how many of them got a correct closure.
//
// Descriptors are a TOY appearance model (not images, not DESIGN.md §7's model): 32 random
// plane-wave features of the position plus heading, with Gaussian noise; nearby poses look alike.
//
// Usage: regionmem-toy-host [--seed S] [--capacity N] [--threshold T] [--state FILE]
// Output: JSON report on stdout; progress on stderr.
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <numbers>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include <nlohmann/json.hpp>

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/eval/pose_index.hpp"
#include "regionmem/eval/synthetic_town.hpp"
#include "regionmem/io/memory_json.hpp"
#include "regionmem/memory/policies.hpp"
#include "regionmem/predict/baselines.hpp"
#include "regionmem/predict/ema.hpp"

using namespace regionmem;
using Graph = MapGraph<PoseNode2d>;
using Id = std::int64_t;
using Descriptor = std::vector<float>;

namespace {

constexpr std::size_t dim = 32;

/// Toy appearance: plane waves of the position (wavelengths 40-120 m) and the heading, plus noise.
struct ToyAppearance {
  std::vector<Eigen::Vector2d> dirs;
  std::vector<double> phases;
  explicit ToyAppearance(std::uint64_t seed) {
    eval::detail::SplitMix64 rng{seed};
    for (std::size_t j = 0; j < dim - 2; ++j) {
      const double a = 2.0 * std::numbers::pi * static_cast<double>(rng.next() % 100000) / 100000.0;
      const double wavelength = 40.0 + static_cast<double>(rng.next() % 80);
      dirs.emplace_back(std::cos(a) * 2.0 * std::numbers::pi / wavelength, std::sin(a) * 2.0 * std::numbers::pi / wavelength);
      phases.push_back(2.0 * std::numbers::pi * static_cast<double>(rng.next() % 100000) / 100000.0);
    }
  }
  Descriptor operator()(const Eigen::Vector2d& p, double heading, double noise, eval::detail::SplitMix64& rng) const {
    Descriptor d(dim);
    for (std::size_t j = 0; j + 2 < dim; ++j) d[j] = static_cast<float>(std::cos(dirs[j].dot(p) + phases[j]));
    d[dim - 2] = static_cast<float>(2.0 * std::cos(heading));
    d[dim - 1] = static_cast<float>(2.0 * std::sin(heading));
    double n2 = 0;
    for (auto& x : d) {
      // Box-Muller from two uniforms in (0, 1].
      const double u1 = (static_cast<double>(rng.next() >> 11) + 1.0) / 9007199254740993.0;
      const double u2 = static_cast<double>(rng.next() >> 11) / 9007199254740992.0;
      x += static_cast<float>(noise * std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2));
      n2 += static_cast<double>(x) * static_cast<double>(x);
    }
    const float inv = static_cast<float>(1.0 / std::sqrt(n2));
    for (auto& x : d) x *= inv;
    return d;
  }
};

float cosine(const Descriptor& a, const Descriptor& b) {
  float s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}

/// The host's own storage: descriptors of STM + WM nodes in RAM, LTM nodes on "disk".
struct HostDatabase {
  std::unordered_map<Id, Descriptor> ram, disk;
  void apply(const memory::Decision<Id>& d) {
    for (Id id : d.retrieved) {
      auto it = disk.find(id);
      if (it == disk.end()) throw std::logic_error("retrieved node " + std::to_string(id) + " is not on disk");
      ram.emplace(id, std::move(it->second));
      disk.erase(it);
    }
    for (Id id : d.transferred) {
      auto it = ram.find(id);
      if (it == ram.end()) throw std::logic_error("transferred node " + std::to_string(id) + " is not in RAM");
      disk.emplace(id, std::move(it->second));
      ram.erase(it);
    }
  }
};

struct Options {
  std::uint64_t seed = 1;
  std::size_t capacity = 50;
  float threshold = 0.85f;
  std::string state_file;
};

struct SessionReport {
  std::string policy;
  std::size_t accepted = 0, correct = 0, revisit_nodes = 0, revisit_detected = 0, max_wm = 0, retrieved = 0,
              transferred = 0;
  double us_per_step = 0;
};

bool true_match(const PoseNode2d& a, const PoseNode2d& b, double radius, double max_deg) {
  return (a.position - b.position).norm() <= radius &&
         eval::angle_difference(a.heading, b.heading) <= max_deg * std::numbers::pi / 180.0;
}

template <class Policy>
SessionReport session2(const std::string& name, const Graph& map, const nlohmann::json& saved_state,
                       const std::vector<Descriptor>& map_descriptors, const predict::CentroidRegionPredictor& predictor,
                       const TrajectorySession& drive, const ToyAppearance& look, const Options& o) {
  Graph g = map;  // session 2 extends session 1's map
  memory::WorkingMemory<Graph, Policy> m(g);
  io::load_memory(saved_state, m);  // the WM session 1 ended with...
  m.flush_stm();
  std::vector<Id> chosen;  // ...replaced by a chosen set: the newest N nodes of session 1
  for (std::size_t i = map.size() - std::min(map.size(), o.capacity); i < map.size(); ++i) chosen.push_back(map.id_at(static_cast<Graph::index_type>(i)));
  m.set_working_memory(chosen);

  HostDatabase db;
  for (std::size_t i = 0; i < map.size(); ++i) {
    const Id id = map.id_at(static_cast<Graph::index_type>(i));
    (m.place_of(id) == memory::Place::ltm ? db.disk : db.ram).emplace(id, map_descriptors[i]);
  }
  eval::PoseIndex<Id> truth(5.0);
  for (const auto& n : map.nodes()) truth.insert(n.id, n.position, n.heading, 0.0);
  const eval::PoseMatchRule rule{5.0, 20.0, 0.0};

  predict::EmaFilter ema(0.9f);
  eval::detail::SplitMix64 noise{o.seed * 7919 + 2};
  SessionReport rep;
  rep.policy = name;
  double total_us = 0;
  std::optional<Id> prev;
  for (std::size_t k = 0; k < drive.poses.size(); ++k) {
    const auto& pose = drive.poses[k];
    const Id id = 1000000 + static_cast<Id>(k);
    // 1. Create the node (with its odometry link) and its descriptor.
    PoseNode2d node;
    node.id = id;
    node.position = pose.position;
    node.heading = pose.heading;
    node.stamp = 100000.0 + pose.stamp;
    g.add_node(node);
    if (prev) g.add_link(*prev, id, LinkKind::odometry);
    prev = id;
    Descriptor desc = look(pose.position, pose.heading, 0.15, noise);
    // 2. Region of the new node: argmax of the smoothed prediction (the argmax labeller).
    const auto& scores = ema.update(predictor.predict(desc));
    RegionChanges<Id> changes;
    if (!scores.empty()) changes.assigned.push_back({id, ranked(scores).front().region});
    // 3. Loop search over the WM candidates (the host's own matcher): highest hypothesis h.
    std::optional<Id> h;
    float best = -2.0f;
    m.for_each_candidate([&](Id c) {
      const float s = cosine(desc, db.ram.at(c));
      if (s > best) {
        best = s;
        h = c;
      }
    });
    bool accepted = false;
    if (h && best >= o.threshold && true_match(g.node(*h), node, 8.0, 30.0)) {
      accepted = true;
      g.add_link(*h, id, LinkKind::loop_closure);
      ++rep.accepted;
      if (true_match(g.node(*h), node, 5.0, 20.0)) ++rep.correct;
    }
    const bool revisit = !truth.matches(node.position, node.heading, 1.0, rule).empty();
    rep.revisit_nodes += revisit ? 1 : 0;
    rep.revisit_detected += (revisit && accepted && true_match(g.node(*h), node, 5.0, 20.0)) ? 1 : 0;
    // 4. One memory step; 5. apply the same decision to the host's storage.
    db.ram.emplace(id, std::move(desc));
    const auto t0 = std::chrono::steady_clock::now();
    const auto d = m.step(memory::StepInput<Id>(id, changes).with_hypothesis(h).with_scores(scores).with_loop_closure(accepted));
    total_us += std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    db.apply(d);
    if (db.ram.size() != m.wm_size() + m.stm_size() || db.disk.size() != m.ltm_size())
      throw std::logic_error("host storage and memory disagree at node " + std::to_string(id));
    rep.max_wm = std::max(rep.max_wm, m.wm_size());
    rep.retrieved += d.retrieved.size();
    rep.transferred += d.transferred.size();
  }
  rep.us_per_step = total_us / static_cast<double>(std::max<std::size_t>(1, drive.poses.size()));
  return rep;
}

int usage() {
  std::cerr << "usage: regionmem-toy-host [--seed S] [--capacity N] [--threshold T] [--state FILE]\n"
               "  a toy SLAM host on the built-in synthetic town; JSON report on stdout\n";
  return 2;
}

bool parse_number(const std::string& s, double& out) {
  char* end = nullptr;
  out = std::strtod(s.c_str(), &end);
  return !s.empty() && *end == '\0' && std::isfinite(out);
}

}  // namespace

int main(int argc, char** argv) {
  try {
    Options o;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (i + 1 >= argc) return usage();
      const std::string v = argv[++i];
      double x = 0;
      if (a == "--state") {
        o.state_file = v;
        continue;
      }
      if (!parse_number(v, x)) {
        std::cerr << "regionmem-toy-host: " << a << " needs a number, got '" << v << "'\n";
        return 1;
      }
      if (a == "--seed" && x >= 0 && x == std::floor(x)) o.seed = static_cast<std::uint64_t>(x);
      else if (a == "--capacity" && x >= 1 && x == std::floor(x) && x <= 1e6) o.capacity = static_cast<std::size_t>(x);
      else if (a == "--threshold" && x >= -1 && x <= 1) o.threshold = static_cast<float>(x);
      else if (a == "--seed" || a == "--capacity" || a == "--threshold") {
        std::cerr << "regionmem-toy-host: bad value for " << a << ": '" << v << "'\n";
        return 1;
      } else {
        --i;
        return usage();
      }
    }

    const auto town = eval::subsample(eval::synthetic_town(o.seed), 1.0);
    const auto& drive = town.sessions.front();
    const ToyAppearance look(o.seed);
    std::cerr << "session 1: " << drive.poses.size() << " nodes\n";

    // ---- Session 1: explore, cluster, record (descriptor, region) ----
    Graph g;
    clustering::ScatteringClusterer<Graph> clusterer(g);
    memory::WorkingMemory<Graph, memory::UnboundedPolicy> explore(g, memory::MemoryParams{o.capacity, 10});
    std::vector<Descriptor> descriptors;
    eval::detail::SplitMix64 noise{o.seed * 7919 + 1};
    for (std::size_t k = 0; k < drive.poses.size(); ++k) {
      const auto& pose = drive.poses[k];
      PoseNode2d node;
      node.id = static_cast<Id>(k);
      node.position = pose.position;
      node.heading = pose.heading;
      node.stamp = pose.stamp;
      g.add_node(node);
      if (k > 0) g.add_link(static_cast<Id>(k - 1), node.id, LinkKind::odometry);
      const auto changes = clusterer.add_node(node.id);  // may move earlier nodes between regions
      (void)explore.step(memory::StepInput<Id>(node.id, changes));
      descriptors.push_back(look(pose.position, pose.heading, 0.15, noise));
    }
    predict::TrainingSet training;
    for (std::size_t k = 0; k < descriptors.size(); ++k)
      training.add(descriptors[k], clusterer.region_of(static_cast<Id>(k)));
    predict::CentroidRegionPredictor predictor;
    predictor.fit(training);
    std::cerr << "regions: " << clusterer.region_count() << "\n";
    for (std::size_t k = 0; k < descriptors.size(); ++k)  // the memory's regions follow the clusterer
      if (explore.region_of(static_cast<Id>(k)) != clusterer.region_of(static_cast<Id>(k)))
        throw std::logic_error("memory and clusterer disagree on node " + std::to_string(k));

    const nlohmann::json state = io::memory_to_json(explore);
    if (!o.state_file.empty()) io::save_memory_file(o.state_file, explore);

    // ---- Session 2 under three policies ----
    std::vector<SessionReport> reports;
    reports.push_back(session2<memory::RegionPolicy>("region", g, state, descriptors, predictor, drive, look, o));
    std::cerr << "  region done\n";
    reports.push_back(session2<memory::RtabmapPolicy>("rtabmap", g, state, descriptors, predictor, drive, look, o));
    std::cerr << "  rtabmap done\n";
    reports.push_back(session2<memory::UnboundedPolicy>("unbounded", g, state, descriptors, predictor, drive, look, o));

    nlohmann::json out;
    out["appearance"] = "toy plane-wave descriptors (not images; not the DESIGN.md section 7 model)";
    out["seed"] = o.seed;
    out["capacity"] = o.capacity;
    out["threshold"] = o.threshold;
    out["session1_nodes"] = drive.poses.size();
    out["regions"] = clusterer.region_count();
    out["policies"] = nlohmann::json::array();
    for (const auto& r : reports)
      out["policies"].push_back({{"policy", r.policy},
                                 {"closures_accepted", r.accepted},
                                 {"closures_correct", r.correct},
                                 {"revisit_nodes", r.revisit_nodes},
                                 {"revisit_nodes_detected", r.revisit_detected},
                                 {"max_wm", r.max_wm},
                                 {"retrieved", r.retrieved},
                                 {"transferred", r.transferred},
                                 {"us_per_step", r.us_per_step}});
    std::cout << out.dump(1) << "\n";
    return 0;
  } catch (const regionmem::error& e) {
    std::cerr << "regionmem-toy-host: " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "regionmem-toy-host: " << e.what() << "\n";
    return 1;
  }
}
