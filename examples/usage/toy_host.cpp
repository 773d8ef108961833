// SPDX-License-Identifier: BSD-3-Clause
// regionmem-toy-host: a toy SLAM host on the one facade, regionmem::RegionMemory, read top to
// bottom as an integration guide (docs/integration.md, "The toy host"). Per keyframe the host
//   1. makes the node and its descriptor and calls add_keyframe() (graph + odometry link, the
//      clusterer's regions, the smoothed prediction);
//   2. runs its own loop search over for_each_candidate() (the WM only), with its own matcher;
//   3. verifies the best candidate and, when it passes, calls add_loop_closure();
//   4. calls decide() and applies the decision to its own storage: a RAM table holds the
//      descriptors of STM + WM nodes, a "disk" table those of LTM nodes.
//
// Session 1 explores the built-in synthetic town (eval::synthetic_town, one node per second) with
// UnboundedPolicy (every node older than the STM is a candidate), then fits a
// CentroidRegionPredictor on (descriptor, region) and saves the whole state with save().
// Session 2 loads that file once per policy (RegionPolicy, RtabmapPolicy, UnboundedPolicy, with
// the saved capacity N) and drives the town again with new observation noise: the saved WM is
// brought down to N by the policy, the clusterer keeps placing the new nodes, and an accepted
// closure lets a revisit join the old place's region. A closure is accepted when the most similar
// WM node has cosine similarity >= --threshold and lies within 8 m and 30° (the stand-in for
// geometric verification); the report counts session-2 nodes with a true match in session 1
// (within 5 m and 20°) and how many of them got a correct closure.
//
// Descriptors are a TOY appearance model (not images, and not the replay's appearance model of
// docs/evaluation.md): 32 random plane-wave features of the position plus the heading, with
// Gaussian noise; nearby poses look alike. The counts show that the wiring works, not how the
// policies compare (that is docs/evaluation.md's job).
//
// Usage: regionmem-toy-host [--seed S] [--capacity N] [--threshold T] [--state FILE]
// Output: JSON report on stdout; progress on stderr.
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <numbers>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "toy_world.hpp"
#include "regionmem/core/random.hpp"
#include "regionmem/eval/pose_index.hpp"
#include "regionmem/eval/synthetic_town.hpp"
#include "regionmem/io/region_memory_json.hpp"
#include "regionmem/memory/registry.hpp"
#include "regionmem/predict/baselines.hpp"
#include "regionmem/region_memory.hpp"

using namespace regionmem;
using namespace toy_world;
template <class Policy>
using Memory = RegionMemory<PoseNode2d, predict::CentroidRegionPredictor, Policy>;

namespace {

struct Options {
  std::uint64_t seed = 1;
  std::size_t capacity = 50;
  float threshold = 0.85f;
  std::string state_file;
};

struct DriveReport {
  std::string policy;
  std::size_t accepted = 0, correct = 0, revisit_nodes = 0, revisit_detected = 0, retrieved = 0, transferred = 0;
  std::size_t wm_first = 0;                   ///< WM size after the first step (a loaded WM may exceed N)
  std::optional<std::size_t> within_from;     ///< first step whose WM is within the capacity N
  std::size_t max_wm_within = 0;              ///< largest WM from then on
  double us_per_step = 0;
};

/// Drives `poses` through `rm` (ids first_id, first_id + 1, ...): the per-keyframe loop of the
/// file comment. `db` is the host's storage, consistent with rm's memory on entry and on exit.
/// `truth` (optional) holds the poses of an earlier session: revisits are counted against it.
template <class Policy>
DriveReport drive(Memory<Policy>& rm, HostDatabase& db, const std::vector<io::StampedPose>& poses, Id first_id,
                  double stamp_offset, const ToyAppearance& look, HashStream& noise, const Options& o,
                  std::vector<Descriptor>* descriptors_out, const eval::PoseIndex<Id>* truth) {
  const eval::PoseMatchRule rule{5.0, 20.0, 0.0};
  DriveReport rep;
  double total_us = 0;
  for (std::size_t k = 0; k < poses.size(); ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    // 1. The node at its pose, its descriptor: graph, regions, smoothed prediction.
    PoseNode2d node;
    node.id = first_id + static_cast<Id>(k);
    node.position = poses[k].position;
    node.heading = poses[k].heading;
    node.stamp = stamp_offset + poses[k].stamp;
    Descriptor desc = look(node.position, node.heading, 0.15, noise);
    (void)rm.add_keyframe(node, desc);
    // 2. The host's loop search over the WM candidates: the highest hypothesis h.
    std::optional<Id> h;
    float best = -2.0f;
    rm.for_each_candidate([&](Id c) {
      const float s = cosine(desc, db.ram.at(c));
      if (s > best) {
        best = s;
        h = c;
      }
    });
    // 3. Verification (here: similarity and a pose check) and the loop closure.
    const bool accepted = h && best >= o.threshold && within(rm.graph().node(*h), node, 8.0, 30.0);
    const bool correct = accepted && within(rm.graph().node(*h), node, 5.0, 20.0);
    if (accepted) (void)rm.add_loop_closure(*h, node.id);
    // 4. The memory step, and the same moves in the host's storage.
    if (descriptors_out) descriptors_out->push_back(desc);
    db.ram.emplace(node.id, std::move(desc));
    const auto d = rm.decide(h, accepted);
    db.apply(d);
    total_us += std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();

    const auto& m = rm.memory();
    if (db.ram.size() != m.wm_size() + m.stm_size() || db.disk.size() != m.ltm_size())
      throw std::logic_error("host storage and memory disagree at node " + std::to_string(node.id));
    rep.accepted += accepted;
    rep.correct += correct;
    if (truth && !truth->matches(node.position, node.heading, 1.0, rule).empty()) {
      ++rep.revisit_nodes;
      rep.revisit_detected += correct;
    }
    if (k == 0) rep.wm_first = m.wm_size();
    if (!rep.within_from && m.wm_size() <= m.params().capacity) rep.within_from = k;
    if (rep.within_from) rep.max_wm_within = std::max(rep.max_wm_within, m.wm_size());
    rep.retrieved += d.retrieved.size();
    rep.transferred += d.transferred.size();
  }
  rep.us_per_step = total_us / static_cast<double>(std::max<std::size_t>(1, poses.size()));
  return rep;
}

/// Session 2 under `Policy`: load the saved state, rebuild the host's storage from the memory's
/// places, drive the town again.
template <class Policy>
DriveReport session2(const Options& o, const std::vector<Descriptor>& map_descriptors,
                     const std::vector<io::StampedPose>& poses, const ToyAppearance& look) {
  const std::string name(memory::policy_name<Policy>());
  auto rm = Memory<Policy>::load(o.state_file);
  rm.start_session();  // no odometry link to session 1's last node
  HostDatabase db;
  eval::PoseIndex<Id> truth(5.0);
  for (std::size_t i = 0; i < map_descriptors.size(); ++i) {
    const auto id = static_cast<Id>(i);
    (rm.memory().place_of(id) == memory::Place::ltm ? db.disk : db.ram).emplace(id, map_descriptors[i]);
    const auto& n = rm.graph().node(id);
    truth.insert(id, n.position, n.heading, 0.0);
  }
  HashStream noise = splitmix64(o.seed * 7919 + 2);
  DriveReport rep = drive(rm, db, poses, 1000000, 100000.0, look, noise, o, nullptr, &truth);
  rep.policy = name;
  return rep;
}

constexpr const char* usage_text =
    "regionmem-toy-host [--seed S] [--capacity N] [--threshold T] [--state FILE]\n"
    "  a toy SLAM host on the built-in synthetic town; JSON report on stdout";

int body(int argc, char** argv) {
  const cli::Args args(argc, argv, {"--seed", "--capacity", "--threshold", "--state"});
  if (args.help()) {
    std::cout << "usage: " << usage_text << "\n";
    return 0;
  }
  Options o;
  const long long seed = args.integer("--seed", 1), capacity = args.integer("--capacity", 50);
  const double threshold = args.number("--threshold", 0.85);
  if (seed < 0) throw cli::Args::usage_error("--seed must be >= 0");
  if (capacity < 1 || capacity > 1000000) throw cli::Args::usage_error("--capacity must be in [1, 1e6]");
  if (!(threshold >= -1 && threshold <= 1)) throw cli::Args::usage_error("--threshold must be in [-1, 1]");
  o.seed = static_cast<std::uint64_t>(seed);
  o.capacity = static_cast<std::size_t>(capacity);
  o.threshold = static_cast<float>(threshold);
  o.state_file = args.get("--state", (std::filesystem::temp_directory_path() / "regionmem_toy_host_state.json").string());

  const auto town = eval::subsample(eval::synthetic_town(o.seed), 1.0);
  const auto& poses = town.sessions.front().poses;
  const ToyAppearance look(o.seed);
  std::cerr << "session 1: " << poses.size() << " nodes\n";

  // ---- Session 1: explore with unbounded search, cluster on line, fit the predictor, save ----
  RegionMemoryParams params;
  params.memory.capacity = o.capacity;  // saved with the state: session 2's N
  params.memory.stm_size = 10;
  Memory<memory::UnboundedPolicy> explore(params);
  HostDatabase db;
  HashStream noise = splitmix64(o.seed * 7919 + 1);
  std::vector<Descriptor> descriptors;
  const DriveReport explored = drive(explore, db, poses, 0, 0.0, look, noise, o, &descriptors, nullptr);
  predict::TrainingSet training;
  for (std::size_t k = 0; k < descriptors.size(); ++k) training.add(descriptors[k], explore.region_of(static_cast<Id>(k)));
  explore.predictor().fit(training);  // after exploring: (descriptor, region) pairs
  explore.save(o.state_file);
  std::cerr << "regions: " << explore.clusterer().region_count() << ", saved to " << o.state_file << "\n";

  // ---- Session 2: load the saved state under each policy and drive again ----
  std::vector<DriveReport> reports;
  reports.push_back(session2<memory::RegionPolicy>(o, descriptors, poses, look));
  reports.push_back(session2<memory::RtabmapPolicy>(o, descriptors, poses, look));
  reports.push_back(session2<memory::UnboundedPolicy>(o, descriptors, poses, look));

  nlohmann::json out;
  out["appearance"] = "toy plane-wave descriptors (not images; not the replay's appearance model)";
  out["seed"] = o.seed;
  out["capacity"] = o.capacity;
  out["threshold"] = o.threshold;
  out["session1_nodes"] = poses.size();
  out["session1_closures_accepted"] = explored.accepted;
  out["regions"] = explore.clusterer().region_count();
  out["policies"] = nlohmann::json::array();
  for (const auto& r : reports)
    out["policies"].push_back({{"policy", r.policy},
                               {"closures_accepted", r.accepted},
                               {"closures_correct", r.correct},
                               {"revisit_nodes", r.revisit_nodes},
                               {"revisit_nodes_detected", r.revisit_detected},
                               {"wm_after_first_step", r.wm_first},
                               {"steps_until_wm_within_capacity", r.within_from ? nlohmann::json(*r.within_from) : nlohmann::json()},
                               {"max_wm_from_then_on", r.max_wm_within},
                               {"retrieved", r.retrieved},
                               {"transferred", r.transferred},
                               {"us_per_step", r.us_per_step}});
  std::cout << out.dump(1) << "\n";
  // A meaningful smoke run: every policy detects most revisits; the bounded ones bring the loaded
  // WM (session 1's, unbounded) down to N and keep it there.
  for (const auto& r : reports) {
    if (r.revisit_nodes == 0 || 2 * r.revisit_detected < r.revisit_nodes)
      throw std::runtime_error(r.policy + ": fewer than half of the revisits detected");
    if (r.policy != memory::policy_name<memory::UnboundedPolicy>() && (!r.within_from || r.max_wm_within > o.capacity))
      throw std::runtime_error(r.policy + ": WM not brought within the capacity");
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return cli::run("regionmem-toy-host", usage_text, [&] { return body(argc, argv); });
}
