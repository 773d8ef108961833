// SPDX-License-Identifier: BSD-3-Clause
// regionmem-bench-scale: the full per-node pipeline on the streamed large world (eval/large_world.hpp)
// at growing map sizes, for the `region` policy (WM = N) and `unbounded` (WM = every node
// older than STM; its loop search runs on a sample of steps above --full-limit nodes).
//
// Per run: the first --prefix nodes are explored as the replay harness does (unbounded search,
// online clustering, accepted closures as loop links, eval/loop_search.hpp), a predictor is
// fitted once on them (2 views per node; --predictor: the shipped predict::DefaultRegionPredictor
// within its sample budget, the default, which then observes every step's descriptor as a host
// does, RegionMemory::observe; or the centroid baseline), and the explored map enters the memory
// manager (RegionMemory::adopt). Each later node is one timed step through the facade
// (region_memory.hpp): add_keyframe (graph + odometry link, clustering update, prediction + EMA),
// loop search over the WM candidates (replay acceptance: best cosine >= threshold and the geometric
// check), add_loop_closure for an accepted closure (loop link + clustering update), and decide (the
// memory manager's step with all region changes). Six disjoint phases are timed apart: add_keyframe
// without the predictor (graph, odometry link, clustering, EMA), prediction (the predictor's
// observe + predict inside add_keyframe, timed by TimedPredictor), loop search (scan + acceptance),
// add_loop_closure, decide, WM cache upkeep.
// Not timed: the node's descriptor (the synthetic appearance model is the camera), the ground
// truth. Descriptors of every node are kept in a flat table (the host's database, the LTM side;
// reported apart). As in RTAB-Map, the host keeps the descriptors of the WM nodes in RAM: a compact
// WM cache (WmDescriptors below) that the loop search scans, updated from each step's Decision
// (entered / retrieved nodes are copied in from the database, transferred ones dropped) — that
// upkeep is timed. The cache is checked against WorkingMemory::for_each_candidate on every sampled
// step and at the end (untimed); a mismatch aborts the run.
// Poses: ground truth (no odometry noise). Output: JSON on stdout (or --report), SVG plots.
// --update-poses: after a region pass's drive (and after everything above is measured), times
// RegionMemory::update_poses on the finished map for k = 1, 100, 10^4 moved nodes (time_update_poses).
// Every pass (one policy at one size) runs in a child process of its own (fork): a host maps one
// world per process, and an earlier pass's freed heap must not shape a later pass's memory layout
// (in one process the 10^6 region pass ran ~25 % slower after the unbounded passes). POSIX only.
#include <algorithm>
#include <array>
#include <chrono>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <numbers>
#include <numeric>
#include <set>
#include <span>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "regionmem/core/statistics.hpp"
#include "regionmem/eval/loop_search.hpp"
#include "regionmem/eval/large_world.hpp"
#include "regionmem/eval/replay.hpp"
#include "regionmem/memory/policies.hpp"
#include "regionmem/memory/working_memory.hpp"
#include "regionmem/predict/adaptive.hpp"
#include "regionmem/predict/baselines.hpp"
#include "regionmem/predict/ema.hpp"
#include "regionmem/memory/registry.hpp"
#include "regionmem/predict/registry.hpp"
#include "regionmem/region_memory.hpp"

using namespace regionmem;
using eval::ReplayGraph;
using eval::ReplayId;

namespace {

/// The two policies bench-scale runs, by their registered names (memory/registry.hpp).
std::string region_name() { return std::string(memory::policy_name<memory::RegionPolicy>()); }
std::string unbounded_name() { return std::string(memory::policy_name<memory::UnboundedPolicy>()); }

const std::string& usage() {
  static const std::string text =
    "regionmem-bench-scale [--nodes 10000,100000,1000000] [--policies region,unbounded] [--wm-size 50]\n"
    "       [--stm-size 10] [--prefix 6000] [--samples 1000] [--window 20] [--full-limit 10000] [--grid 16]\n"
    "       [--dimension 256] [--repeat 1] [--update-poses] [--bytes-parts] [--predictor " +
    predict::predictor_names_text(predict::in_bench_scale, predict::predictors, "|", "|") + "]\n"
    "       [--seed 1] [--report OUT.json] [--plot-dir DIR] [--quick]\n"
    "       | --plot-from A.json[,B.json] --plot-dir DIR   (plots only)\n"
    "  --samples: searched steps of `unbounded` above --full-limit nodes, in windows of --window\n"
    "             consecutive steps spread evenly over the run (an event spans several steps)\n"
    "  --repeat:  passes over every size and policy, interleaved (pass 1 of each, then pass 2, ...);\n"
    "             a result's times are the median over its passes, each pass's times are listed in\n"
    "             the report, and every pass must reproduce the first one's decisions\n"
    "  --predictor: " + predict::predictor_names_text(predict::in_bench_scale) + "; the default here: " +
    std::string(predict::predictor_name<predict::DefaultRegionPredictor>()) + " (predict::DefaultRegionPredictor;\n"
    "             it also observes each step's descriptor, timed in the prediction phase)\n"
    "  --update-poses: also time RegionMemory::update_poses on each region pass's final map for k = 1,\n"
    "             100, 10^4 moved nodes (the k newest, and k random ones; report key \"update_poses\")\n"
    "  --bytes-parts: also report the bytes of each container of the graph, clusterer and memory\n"
    "             (report key \"bytes_parts\"; they add up to \"bytes\")";
  return text;
}

struct Config {
  std::vector<std::size_t> sizes{10000, 100000, 1000000};
  std::vector<std::string> policies{region_name(), unbounded_name()};
  std::size_t wm_size = 50, stm_size = 10, prefix = 6000, samples = 1000, window = 20, full_limit = 10000,
              dimension = 256, repeat = 1;
  std::uint64_t seed = 1;
  bool update_poses = false;
  bool bytes_parts = false;  // --bytes-parts: the bytes of each container in the report
  /// --predictor: a predict/registry.hpp entry offered in_bench_scale.
  std::string predictor = std::string(predict::predictor_name<predict::DefaultRegionPredictor>());
  eval::LargeWorldParams world{};
  eval::AcceptanceRule accept{};
};

// The numbers of moved nodes --update-poses times, and the two ways of choosing them.
constexpr std::array<std::size_t, 3> update_sizes{1, 100, 10000};
constexpr std::array<const char*, 2> update_sets{"recent", "random"};
using UpdateTimes = std::array<std::array<double, update_sizes.size()>, update_sets.size()>;  // [set][k], µs

// The times of one pass (with --repeat, a result keeps every pass's).
struct PassTimes {
  double us_p50 = 0, us_p99 = 0, us_mean = 0, seconds = 0;
  std::array<double, 6> phase_p50{};
  std::array<double, 4> split_p50{};  // split_names
  UpdateTimes update_us{};
};

// Everything a pass measures, as plain numbers: a child process sends it back as bytes (same
// binary, so the same layout).
struct Measured {
  std::size_t nodes = 0, measured_steps = 0, searched_steps = 0, stride = 1, window = 1;
  double us_p50 = 0, us_p99 = 0, us_mean = 0;
  std::array<double, 6> phase_p50{};  // p50 of each phase (phase_names), µs
  std::array<double, 4> split_p50{};  // p50 of two phases on two kinds of step (split_names), µs
  std::size_t verified_steps = 0;     // searched steps whose best candidate reached verification
  double candidates_per_query = 0;
  std::size_t candidates_max = 0;
  std::size_t events = 0, events_detected = 0, events_detected_sampled = 0;
  // (sampling window, ground-truth event) pairs with a matched node in the window, and those in
  // which a correct closure was accepted in the window: the like-for-like measure when one event
  // spans many windows (a saturated world merges most of a long drive into few events).
  std::size_t event_windows = 0, event_windows_detected = 0;
  std::size_t loop_nodes = 0, closures = 0, false_accepts = 0;
  std::size_t graph_bytes = 0, clusterer_bytes = 0, memory_bytes = 0, descriptor_bytes = 0;
  std::size_t regions = 0, predictor_regions = 0;
  // --bytes-parts: "structure.part" names (string literals of this binary) and their bytes.
  std::size_t part_count = 0;
  std::array<const char*, 48> part_structure{};
  std::array<const char*, 48> part_name{};
  std::array<std::size_t, 48> part_bytes{};
  double seconds = 0;
  // --update-poses (region passes): median µs per update_poses call, its k and its number of calls.
  bool update_measured = false;
  double update_region_size = 0;  // |C| of a node's region, averaged over the nodes (Σ |C|² / n)
  UpdateTimes update_us{};
  UpdateTimes update_moved_region{};  // |C| of a moved node's region, averaged over the moved nodes of every call
  std::array<std::size_t, update_sizes.size()> update_k{}, update_calls{};
  [[nodiscard]] PassTimes times() const { return {us_p50, us_p99, us_mean, seconds, phase_p50, split_p50, update_us}; }
  [[nodiscard]] double bytes_per_node() const {
    return static_cast<double>(graph_bytes + clusterer_bytes + memory_bytes) / static_cast<double>(nodes);
  }
};
static_assert(std::is_trivially_copyable_v<Measured>);

struct Result : Measured {
  std::string policy;
  long peak_rss_kib = 0;  // of the pass's own process (max over passes with --repeat)
  std::vector<PassTimes> passes;
};

/// The host's in-RAM copy of the WM nodes' descriptors: contiguous slots (swap-remove keeps them
/// dense), a slot index per node id. Insert / erase O(D); the scan touches only WM-sized memory.
class WmDescriptors {
 public:
  explicit WmDescriptors(std::size_t dim) : dim_(dim) {}
  void insert(ReplayId id, std::span<const float> d) {
    const auto i = static_cast<std::size_t>(id);
    if (i >= slot_.size()) slot_.resize(std::max(i + 1, 2 * slot_.size()), npos);
    if (slot_[i] != npos) throw std::logic_error("WM cache: node " + std::to_string(id) + " is already cached");
    slot_[i] = static_cast<std::uint32_t>(ids_.size());
    ids_.push_back(id);
    data_.insert(data_.end(), d.begin(), d.end());
  }
  void erase(ReplayId id) {
    const auto i = static_cast<std::size_t>(id);
    if (i >= slot_.size() || slot_[i] == npos) throw std::logic_error("WM cache: node " + std::to_string(id) + " is not cached");
    const std::uint32_t s = slot_[i], last = static_cast<std::uint32_t>(ids_.size() - 1);
    if (s != last) {
      std::copy_n(data_.begin() + static_cast<std::ptrdiff_t>(last * dim_), dim_, data_.begin() + static_cast<std::ptrdiff_t>(s * dim_));
      ids_[s] = ids_[last];
      slot_[static_cast<std::size_t>(ids_[s])] = s;
    }
    ids_.pop_back();
    data_.resize(data_.size() - dim_);
    slot_[i] = npos;
  }
  template <class F>
  void scan(F&& f) const {
    for (std::size_t s = 0; s < ids_.size(); ++s) f(ids_[s], std::span<const float>(data_.data() + s * dim_, dim_));
  }
  [[nodiscard]] std::size_t size() const noexcept { return ids_.size(); }
  /// Throws unless the cached ids are exactly the WM candidates of `wm`.
  template <class Memory>
  void check(const Memory& wm) const {
    std::size_t n = 0;
    wm.for_each_candidate([&](ReplayId c) {
      ++n;
      const auto i = static_cast<std::size_t>(c);
      if (i >= slot_.size() || slot_[i] == npos)
        throw std::logic_error("WM cache: candidate " + std::to_string(c) + " is not cached");
    });
    if (n != ids_.size())
      throw std::logic_error("WM cache holds " + std::to_string(ids_.size()) + " nodes, WM " + std::to_string(n));
  }

 private:
  static constexpr std::uint32_t npos = 0xffffffffu;
  std::size_t dim_;
  std::vector<float> data_;
  std::vector<ReplayId> ids_;
  std::vector<std::uint32_t> slot_;  // by node id (ids are 0, 1, 2, ... here)
};

/// P, with the time of its predict() and observe() calls added up (µs) until take_us() reads and
/// clears it: the prediction phase inside RegionMemory::add_keyframe, timed without changing what
/// the pipeline computes.
template <class P>
class TimedPredictor : public P {
 public:
  [[nodiscard]] std::vector<ScoredRegion> predict(std::span<const float> d) const {
    const auto t0 = std::chrono::steady_clock::now();
    auto r = P::predict(d);
    us_ += std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    return r;
  }
  void observe(std::span<const float> d)
    requires requires(P& p, std::span<const float> x) { p.observe(x); }
  {
    const auto t0 = std::chrono::steady_clock::now();
    P::observe(d);
    us_ += std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
  }
  double take_us() const noexcept { return std::exchange(us_, 0.0); }

 private:
  mutable double us_ = 0;
};

// Times RegionMemory::update_poses on a finished map of nodes 0 .. n-1 (ids = indices). For each
// k (update_sizes, at most n) and each way of choosing the moved nodes (update_sets: the k newest,
// as an incremental smoother like iSAM2 moves the recent part of the trajectory; k distinct random
// nodes, a new draw per call), `calls` calls, each moving every chosen node to its true position
// plus a uniform offset of at most 2 cm in a random direction and its heading by at most 0.1° (a
// re-optimisation's small correction: regions keep their members). Between two calls the bench
// writes 32 MiB of unrelated memory (untimed: the host's other work between two keyframes), so a
// call starts with cold caches as it would in a host. us_per_call = the median over the calls.
template <class Memory>
void time_update_poses(Memory& rm, const std::vector<eval::GroundTruthNode>& nodes, std::uint64_t seed, Measured& res) {
  using Update = typename Memory::PoseUpdate;
  const std::size_t n = nodes.size();
  std::vector<ReplayId> order(n);  // a permutation: a partial Fisher-Yates draws k distinct nodes in O(k)
  std::iota(order.begin(), order.end(), ReplayId{0});
  std::vector<unsigned char> other_work(std::size_t{32} << 20);
  HashStream s{eval::observation_seed(seed, 7, 0)};
  for (std::size_t ki = 0; ki < update_sizes.size(); ++ki) {
    const std::size_t k = std::min(update_sizes[ki], n);
    const std::size_t calls = update_sizes[ki] >= 10000 ? 10 : update_sizes[ki] >= 100 ? 100 : 300;
    res.update_k[ki] = k;
    res.update_calls[ki] = calls;
    for (std::size_t set = 0; set < update_sets.size(); ++set) {
      std::vector<Update> up(k);
      std::vector<double> us;
      us.reserve(calls);
      double region_sum = 0;
      for (std::size_t c = 0; c < calls; ++c) {
        for (std::size_t j = 0; j < k; ++j) {
          std::size_t v = n - k + j;
          if (set == 1) {
            std::swap(order[j], order[j + static_cast<std::size_t>(s.next() % (n - j))]);
            v = static_cast<std::size_t>(order[j]);
          }
          const double a = 2 * std::numbers::pi * s.uniform(), d = 0.02 * s.uniform();
          up[j] = {static_cast<ReplayId>(v), nodes[v].position + d * Eigen::Vector2d(std::cos(a), std::sin(a)),
                   nodes[v].heading + (2 * s.uniform() - 1) * 0.1 * std::numbers::pi / 180.0};
        }
        for (const Update& u : up) region_sum += static_cast<double>(rm.clusterer().region_size(rm.clusterer().region_of(u.id)));
        for (std::size_t b = 0; b < other_work.size(); b += 64) other_work[b] = static_cast<unsigned char>(other_work[b] + c);
        const auto t0 = std::chrono::steady_clock::now();
        rm.update_poses(up);
        us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
      }
      res.update_us[set][ki] = percentile(us, 0.5);
      res.update_moved_region[set][ki] = region_sum / static_cast<double>(calls * k);
    }
  }
  double sq = 0;
  for (const RegionId r : rm.clusterer().regions())
    sq += static_cast<double>(rm.clusterer().region_size(r)) * static_cast<double>(rm.clusterer().region_size(r));
  res.update_region_size = sq / static_cast<double>(n);
  res.update_measured = true;
}

template <class Policy, class Predictor>
Result run(const std::string& name, std::size_t n, const Config& cfg) {
  const auto wall0 = std::chrono::steady_clock::now();
  Result res;
  res.policy = name;
  res.nodes = n;
  const std::size_t P = std::min(cfg.prefix, n);
  const bool sampled_search = name == unbounded_name() && n > cfg.full_limit;
  // Sampled steps: windows of `window` consecutive steps, one window every `stride` steps.
  // The same windows at every size (the detection measure is defined on them); only `unbounded`
  // above --full-limit restricts its search to them.
  res.window = cfg.window;
  res.stride = std::max<std::size_t>(res.window, (n - P) * res.window / std::max<std::size_t>(1, cfg.samples));

  eval::LargeWorld world(cfg.seed, cfg.world);
  eval::AppearanceParams ap;
  ap.dimension = cfg.dimension;
  const eval::AppearanceModel model(cfg.seed, ap);
  eval::StreamedLoopTruth truth;
  std::vector<eval::GroundTruthNode> nodes;
  nodes.reserve(n);
  eval::DescriptorTable desc;
  desc.dim = cfg.dimension;
  desc.data.reserve(n * cfg.dimension);
  auto next_node = [&](std::size_t i) {
    nodes.push_back(world.next());
    const bool m = truth.add(nodes.back());
    desc.data.resize((i + 1) * desc.dim);
    model.descriptor(nodes[i].position, nodes[i].heading, 0, eval::observation_seed(cfg.seed, 1, i), desc.at(i));
    return m;
  };

  // Exploration prefix, exactly as the replay harness explores.
  for (std::size_t i = 0; i < P; ++i) (void)next_node(i);
  const auto gt_prefix = eval::ground_truth_events(nodes);
  // What verification sees of node i (eval/synthetic_observation.hpp), computed when asked.
  auto observation_of = [&](std::size_t i) {
    return eval::observe_landmarks(model, nodes[i].position, nodes[i].heading, eval::observation_seed(cfg.seed, 1, i, 9),
                                   cfg.accept.observation);
  };
  eval::ObservationTable prefix_obs;
  for (std::size_t i = 0; i < P; ++i) prefix_obs.views.push_back(observation_of(i));
  auto ex = eval::explore(nodes, P, desc, prefix_obs, gt_prefix, cfg.stm_size, cfg.accept, eval::harness_scattering(),
                                  [](std::size_t, std::size_t) {});
  ex.graph->reserve(n);
  const auto& explored = *ex.clusterer;

  // Predictor: fitted once on the exploration prefix (the centroids of its regions, or the shipped
  // default model within its sample budget, which also observes each step's descriptor).
  predict::TrainingSet training;
  {
    std::vector<float> d(cfg.dimension);
    for (std::size_t i = 0; i < P; ++i) {
      training.add(desc.at(i), explored.region_of(static_cast<ReplayId>(i)));
      HashStream s{eval::observation_seed(cfg.seed, 3, i)};
      const Eigen::Vector2d jitter((2 * s.uniform() - 1), (2 * s.uniform() - 1));
      model.descriptor(nodes[i].position + jitter, nodes[i].heading + (2 * s.uniform() - 1) * 0.05, 0,
                       eval::observation_seed(cfg.seed, 3, i, 1), d);
      training.add(d, explored.region_of(static_cast<ReplayId>(i)));
    }
  }
  Predictor predictor;
  predictor.fit(training);
  training.clear();
  res.predictor_regions = predictor.regions().size();

  // The explored map enters the memory manager node by node (RegionMemory::adopt, as the replay's
  // sessions protocol), with N = wm_size already; the drive goes on from the prefix, so its last
  // nodes stay in STM (no flush_stm(), which would put N + STM nodes in WM for a step).
  RegionMemoryParams rp;
  rp.clustering = eval::harness_scattering();
  rp.memory.capacity = name == unbounded_name() ? std::max<std::size_t>(1, n) : cfg.wm_size;
  rp.memory.stm_size = cfg.stm_size;
  rp.ema_alpha = 0.9f;
  auto rm = RegionMemory<PoseNode2d, Predictor, Policy>::adopt(
      rp, std::move(ex.graph), std::move(ex.clusterer), std::move(predictor),
      [&](ReplayId v) { return desc.at(static_cast<std::size_t>(v)); });
  (void)std::as_const(rm).predictor().take_us();  // the adoption's predictions are not a step's
  WmDescriptors wm_desc(cfg.dimension);
  rm.for_each_candidate([&](ReplayId c) { wm_desc.insert(c, desc.at(static_cast<std::size_t>(c))); });

  // Measured steps.
  std::vector<double> us;
  us.reserve(n - P);
  std::vector<char> detected, detected_sampled;
  std::set<std::pair<std::size_t, std::size_t>> present, found;  // (window, event)
  std::array<std::vector<double>, 6> phase;
  std::array<std::vector<double>, 4> split;  // split_names
  std::size_t compared_total = 0;
  cli::Progress bar(name + " " + std::to_string(n), n - P);
  for (std::size_t v = P; v < n; ++v) {
    const bool matched = next_node(v);
    const bool sample = (v - P) % res.stride < res.window;
    const std::size_t window_id = (v - P) / res.stride;
    if (sample && matched) present.insert({window_id, truth.events().size() - 1});
    const bool search = !sampled_search || sample;
    const auto t0 = std::chrono::steady_clock::now();
    PoseNode2d node;
    node.id = static_cast<ReplayId>(v);
    node.position = nodes[v].position;
    node.heading = nodes[v].heading;
    node.stamp = nodes[v].stamp;
    rm.observe(desc.at(v));                   // the default model's condition statistics (no-op for centroid)
    (void)rm.add_keyframe(node, desc.at(v));  // graph + odometry link, clustering, prediction + EMA
    const auto t_keyframe = std::chrono::steady_clock::now();
    const double predictor_us = std::as_const(rm).predictor().take_us();
    eval::SearchResult best;
    if (search) {
      const auto q = desc.at(v);
      wm_desc.scan([&](ReplayId c, std::span<const float> d) { best.consider(c, eval::dot(q, d)); });
    }
    const bool accepted = eval::accepts(best, observation_of, v, cfg.accept);
    const auto t_accept = std::chrono::steady_clock::now();
    if (accepted) (void)rm.add_loop_closure(best.best, static_cast<ReplayId>(v));
    const auto t_search = std::chrono::steady_clock::now();
    const auto decision = rm.decide(best.best >= 0 ? std::optional<ReplayId>(best.best) : std::nullopt, accepted);
    const auto t_memory = std::chrono::steady_clock::now();
    // A step may move a node STM -> WM and then WM -> LTM (or LTM -> WM -> LTM): additions first.
    if (decision.entered_wm) wm_desc.insert(*decision.entered_wm, desc.at(static_cast<std::size_t>(*decision.entered_wm)));
    for (const ReplayId r : decision.retrieved) wm_desc.insert(r, desc.at(static_cast<std::size_t>(r)));
    for (const ReplayId t : decision.transferred) wm_desc.erase(t);
    const auto t1 = std::chrono::steady_clock::now();
    if (sample) wm_desc.check(rm.memory());
    if (search) {
      us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
      auto micro = [](auto a, auto b) { return std::chrono::duration<double, std::micro>(b - a).count(); };
      phase[0].push_back(micro(t0, t_keyframe) - predictor_us);  // add_keyframe: graph, clustering, EMA
      phase[1].push_back(predictor_us);                          // the predictor's observe + predict
      phase[2].push_back(micro(t_keyframe, t_accept));           // loop search over the WM cache + acceptance
      phase[3].push_back(micro(t_accept, t_search));             // add_loop_closure (0 when none is accepted)
      phase[4].push_back(micro(t_search, t_memory));             // decide: the memory manager step
      phase[5].push_back(micro(t_memory, t1));                   // WM descriptor cache upkeep
      const bool verified = best.best >= 0 && best.similarity >= cfg.accept.min_similarity;
      split[verified ? 0 : 1].push_back(phase[2].back());
      split[accepted ? 2 : 3].push_back(phase[4].back());
      res.verified_steps += verified ? 1 : 0;
      compared_total += best.compared;
      res.candidates_max = std::max(res.candidates_max, best.compared);
      ++res.searched_steps;
    }
    if (accepted) {
      ++res.closures;
      if (!truth.is_match(v, static_cast<std::size_t>(best.best))) {
        ++res.false_accepts;
      } else {
        const std::size_t e = truth.events().size() - 1;  // v is matched: it is in the newest event
        detected.resize(truth.events().size(), 0);
        detected_sampled.resize(truth.events().size(), 0);
        detected[e] = 1;
        if (sample) {
          detected_sampled[e] = 1;
          found.insert({window_id, e});
        }
      }
    }
    bar.update(v + 1 - P);
  }
  bar.finish();
  wm_desc.check(rm.memory());
  res.measured_steps = n - P;
  res.us_p50 = percentile(us, 0.5);
  for (std::size_t k = 0; k < phase.size(); ++k) res.phase_p50[k] = percentile(phase[k], 0.5);
  for (std::size_t k = 0; k < split.size(); ++k) res.split_p50[k] = split[k].empty() ? 0 : percentile(split[k], 0.5);
  res.us_p99 = percentile(us, 0.99);
  double sum = 0;
  for (double x : us) sum += x;
  res.us_mean = us.empty() ? 0 : sum / static_cast<double>(us.size());
  res.candidates_per_query = res.searched_steps ? static_cast<double>(compared_total) / static_cast<double>(res.searched_steps) : 0;
  // Events of the measured part (the exploration's own events are not counted).
  for (std::size_t e = 0; e < truth.events().size(); ++e)
    if (truth.events()[e].last >= P) ++res.events;
  res.events_detected = static_cast<std::size_t>(std::count(detected.begin(), detected.end(), 1));
  res.events_detected_sampled = static_cast<std::size_t>(std::count(detected_sampled.begin(), detected_sampled.end(), 1));
  res.event_windows = present.size();
  res.event_windows_detected = found.size();
  for (std::size_t v = P; v < n; ++v) res.loop_nodes += truth.matched(v) ? 1 : 0;
  res.graph_bytes = rm.graph().memory_bytes();
  res.clusterer_bytes = rm.clusterer().memory_bytes();
  res.memory_bytes = rm.memory().memory_bytes();
  if (cfg.bytes_parts) {
    auto part = [&](const char* structure) {
      return [&res, structure](std::string_view part_name, std::size_t bytes) {
        if (res.part_count == res.part_bytes.size()) throw std::logic_error("bench-scale: too many memory parts");
        res.part_structure[res.part_count] = structure;
        res.part_name[res.part_count] = part_name.data();  // the libraries' names are string literals
        res.part_bytes[res.part_count++] = bytes;
      };
    };
    rm.graph().memory_parts(part("graph"));
    rm.clusterer().memory_parts(part("clusterer"));
    rm.memory().memory_parts(part("memory"));
  }
  res.descriptor_bytes = desc.data.capacity() * sizeof(float);
  res.regions = rm.clusterer().region_count();
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  if (cfg.update_poses && name == region_name()) time_update_poses(rm, nodes, cfg.seed, res);
  return res;
}

// The report's names of the six timed phases, in Result::phase_p50's order (disjoint parts of a step).
constexpr std::array<const char*, 6> phase_names{"add_keyframe", "prediction", "loop_search", "add_loop_closure", "decide", "wm_cache"};

// The loop-search phase on the steps whose best candidate went to verification and on the others;
// the decide phase on the steps that accepted a closure and on the others (Result::split_p50).
constexpr std::array<const char*, 4> split_names{"loop_search_verified", "loop_search_not_verified", "decide_closure",
                                                 "decide_no_closure"};

template <std::size_t K>
nlohmann::json phases_json(const std::array<double, K>& p, const std::array<const char*, K>& names) {
  nlohmann::json j = nlohmann::json::object();
  for (std::size_t k = 0; k < p.size(); ++k) j[names[k]] = p[k];
  return j;
}

nlohmann::json to_json_common(const Result& r) {
  return {{"policy", r.policy},
          {"nodes", r.nodes},
          {"us_per_node_p50", r.us_p50},
          {"us_per_node_p99", r.us_p99},
          {"us_per_node_mean", r.us_mean},
          {"candidates_per_query", r.candidates_per_query},
          {"candidates_max", r.candidates_max},
          {"events", r.events},
          {"events_detected", r.events_detected},
          {"events_detected_on_sampled_steps", r.events_detected_sampled},
          {"event_windows", r.event_windows},
          {"event_windows_detected", r.event_windows_detected},
          {"bytes_per_node", r.bytes_per_node()},
          {"bytes", {{"graph", r.graph_bytes}, {"clusterer", r.clusterer_bytes}, {"memory", r.memory_bytes},
                     {"descriptors_host_table", r.descriptor_bytes}}},
          {"measured_steps", r.measured_steps},
          {"searched_steps", r.searched_steps},
          {"sample_stride", r.stride},
          {"sample_window", r.window},
          {"phase_us_p50", phases_json(r.phase_p50, phase_names)},
          {"phase_us_p50_by_step_kind", phases_json(r.split_p50, split_names)},
          {"verified_steps", r.verified_steps},
          {"loop_nodes", r.loop_nodes},
          {"closures_accepted", r.closures},
          {"false_accepts", r.false_accepts},
          {"regions", r.regions},
          {"predictor_regions", r.predictor_regions},
          {"wall_seconds", r.seconds},
          {"peak_rss_mib", static_cast<double>(r.peak_rss_kib) / 1024.0},
          {"passes", [&] {
             nlohmann::json a = nlohmann::json::array();
             for (const PassTimes& t : r.passes)
               a.push_back({{"us_per_node_p50", t.us_p50}, {"us_per_node_p99", t.us_p99}, {"us_per_node_mean", t.us_mean},
                            {"phase_us_p50", phases_json(t.phase_p50, phase_names)},
                            {"phase_us_p50_by_step_kind", phases_json(t.split_p50, split_names)},
                            {"wall_seconds", t.seconds}});
             return a;
           }()}};
}

nlohmann::json to_json(const Result& r) {
  nlohmann::json j = to_json_common(r);
  if (r.part_count > 0) {  // --bytes-parts
    nlohmann::json parts = nlohmann::json::object();
    for (std::size_t k = 0; k < r.part_count; ++k)
      parts[std::string(r.part_structure[k]) + "." + r.part_name[k]] = r.part_bytes[k];
    j["bytes_parts"] = parts;
  }
  return j;
}

// Runs f() (one pass of `policy`) in a child process and returns its Result, with the child's
// peak RSS. The child sends 'k' + its Measured bytes, or 'e' + its exception message, which is
// rethrown here.
template <class F>
Result in_child_process(const std::string& policy, F&& f) {
  int fd[2];
  if (pipe(fd) != 0) throw std::runtime_error("pipe() failed");
  std::fflush(stdout);
  std::fflush(stderr);
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error("fork() failed");
  if (pid == 0) {  // child: run, send the result or the error, exit without unwinding
    close(fd[0]);
    std::string out;
    int code = 0;
    try {
      const Measured m = f();
      out = 'k' + std::string(reinterpret_cast<const char*>(&m), sizeof m);
    } catch (const std::exception& e) {
      out = std::string("e") + e.what();
      code = 1;
    }
    for (std::size_t done = 0; done < out.size();) {
      const ssize_t w = write(fd[1], out.data() + done, out.size() - done);
      if (w <= 0) _exit(2);
      done += static_cast<std::size_t>(w);
    }
    close(fd[1]);
    std::fflush(stderr);
    _exit(code);
  }
  close(fd[1]);
  std::string in;
  char buf[65536];
  for (ssize_t n; (n = read(fd[0], buf, sizeof buf)) != 0;) {
    if (n < 0) {
      if (errno == EINTR) continue;
      break;
    }
    in.append(buf, static_cast<std::size_t>(n));
  }
  close(fd[0]);
  int status = 0;
  rusage ru{};
  while (wait4(pid, &status, 0, &ru) < 0)
    if (errno != EINTR) throw std::runtime_error("wait4() failed");
  if (WIFSIGNALED(status)) throw std::runtime_error("a benchmark pass died of signal " + std::to_string(WTERMSIG(status)));
  if (!in.empty() && in[0] == 'e') throw std::runtime_error(in.substr(1));
  if (in.size() != 1 + sizeof(Measured) || in[0] != 'k')
    throw std::runtime_error("a benchmark pass exited with status " + std::to_string(WEXITSTATUS(status)) + " and no result");
  Result r;
  std::memcpy(static_cast<Measured*>(&r), in.data() + 1, sizeof(Measured));
  r.policy = policy;
  r.peak_rss_kib = ru.ru_maxrss;
  return r;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t m = v.size() / 2;
  return v.empty() ? 0 : v.size() % 2 ? v[m] : 0.5 * (v[m - 1] + v[m]);
}

// Adds pass `t` to r: r's times become the medians over its passes.
void add_pass(Result& r, const PassTimes& t) {
  r.passes.push_back(t);
  auto med = [&](auto get) {
    std::vector<double> v;
    for (const PassTimes& p : r.passes) v.push_back(get(p));
    return median(v);
  };
  r.us_p50 = med([](const PassTimes& p) { return p.us_p50; });
  r.us_p99 = med([](const PassTimes& p) { return p.us_p99; });
  r.us_mean = med([](const PassTimes& p) { return p.us_mean; });
  for (std::size_t k = 0; k < r.phase_p50.size(); ++k) r.phase_p50[k] = med([k](const PassTimes& p) { return p.phase_p50[k]; });
  for (std::size_t k = 0; k < r.split_p50.size(); ++k) r.split_p50[k] = med([k](const PassTimes& p) { return p.split_p50[k]; });
  for (std::size_t s = 0; s < r.update_us.size(); ++s)
    for (std::size_t k = 0; k < r.update_us[s].size(); ++k)
      r.update_us[s][k] = med([s, k](const PassTimes& p) { return p.update_us[s][k]; });
  r.seconds = 0;
  for (const PassTimes& p : r.passes) r.seconds += p.seconds;
}

// Every pass replays the same seeded drive: anything but the times must come out the same.
void check_same_decisions(const Result& a, const Result& b) {
  const bool same = a.candidates_per_query == b.candidates_per_query && a.candidates_max == b.candidates_max &&
                    a.events == b.events && a.events_detected == b.events_detected &&
                    a.events_detected_sampled == b.events_detected_sampled && a.event_windows == b.event_windows &&
                    a.event_windows_detected == b.event_windows_detected && a.loop_nodes == b.loop_nodes &&
                    a.closures == b.closures && a.verified_steps == b.verified_steps && a.false_accepts == b.false_accepts && a.regions == b.regions &&
                    a.graph_bytes == b.graph_bytes && a.clusterer_bytes == b.clusterer_bytes && a.memory_bytes == b.memory_bytes;
  if (!same)
    throw std::runtime_error("a repeated pass of " + a.policy + " at " + std::to_string(a.nodes) +
                             " nodes made different decisions than the first (not deterministic)");
}

// A small log-log line plot of y(nodes), one polyline per series.
void write_plot(const std::string& path, const std::string& title, const std::string& ylabel,
                const std::vector<std::pair<std::string, std::vector<std::pair<double, double>>>>& series) {
  const double W = 520, H = 320, L = 70, R = 20, T = 36, B = 50;
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const auto& [n, pts] : series)
    for (const auto& [x, y] : pts) {
      if (!(x > 0) || !(y > 0)) continue;
      x0 = std::min(x0, std::log10(x)); x1 = std::max(x1, std::log10(x));
      y0 = std::min(y0, std::log10(y)); y1 = std::max(y1, std::log10(y));
    }
  if (x0 > x1) return;
  x0 = std::floor(x0); x1 = std::max(std::ceil(x1), x0 + 1);
  y0 = std::floor(y0); y1 = std::max(std::ceil(y1), y0 + 1);
  auto px = [&](double x) { return L + (std::log10(x) - x0) / (x1 - x0) * (W - L - R); };
  auto py = [&](double y) { return H - B - (std::log10(y) - y0) / (y1 - y0) * (H - T - B); };
  const char* colors[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd"};
  std::ostringstream s;
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << H << "\" font-family=\"sans-serif\">\n"
    << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    << "<text x=\"" << W / 2 << "\" y=\"20\" text-anchor=\"middle\" font-size=\"14\">" << title << "</text>\n";
  for (double e = x0; e <= x1 + 1e-9; ++e)
    s << "<line x1=\"" << px(std::pow(10, e)) << "\" y1=\"" << T << "\" x2=\"" << px(std::pow(10, e)) << "\" y2=\"" << H - B
      << "\" stroke=\"#ddd\"/><text x=\"" << px(std::pow(10, e)) << "\" y=\"" << H - B + 16
      << "\" text-anchor=\"middle\" font-size=\"11\">1e" << e << "</text>\n";
  for (double e = y0; e <= y1 + 1e-9; ++e)
    s << "<line x1=\"" << L << "\" y1=\"" << py(std::pow(10, e)) << "\" x2=\"" << W - R << "\" y2=\"" << py(std::pow(10, e))
      << "\" stroke=\"#ddd\"/><text x=\"" << L - 6 << "\" y=\"" << py(std::pow(10, e)) + 4
      << "\" text-anchor=\"end\" font-size=\"11\">1e" << e << "</text>\n";
  s << "<text x=\"" << (L + W - R) / 2 << "\" y=\"" << H - 12 << "\" text-anchor=\"middle\" font-size=\"12\">map size (nodes)</text>\n"
    << "<text x=\"16\" y=\"" << (T + H - B) / 2 << "\" text-anchor=\"middle\" font-size=\"12\" transform=\"rotate(-90 16 "
    << (T + H - B) / 2 << ")\">" << ylabel << "</text>\n";
  for (std::size_t k = 0; k < series.size(); ++k) {
    const auto& [label, pts] = series[k];
    const char* c = colors[k % 4];
    s << "<polyline fill=\"none\" stroke=\"" << c << "\" stroke-width=\"2\" points=\"";
    for (const auto& [x, y] : pts)
      if (x > 0 && y > 0) s << px(x) << "," << py(y) << " ";
    s << "\"/>\n";
    for (const auto& [x, y] : pts)
      if (x > 0 && y > 0) s << "<circle cx=\"" << px(x) << "\" cy=\"" << py(y) << "\" r=\"3.5\" fill=\"" << c << "\"/>\n";
    s << "<text x=\"" << L + 10 << "\" y=\"" << T + 14 + 15 * static_cast<double>(k) << "\" font-size=\"12\" fill=\"" << c << "\">"
      << label << "</text>\n";
  }
  s << "</svg>\n";
  std::ofstream f(path, std::ios::trunc);
  f << s.str();
  if (!f) throw io_error("cannot write " + path);
}

// The three plots of docs/performance.md from a report's "results" array.
void write_plots(const std::string& dir, const nlohmann::json& results) {
  std::filesystem::create_directories(dir);  // throws filesystem_error (one line on stderr) if it cannot
  std::vector<std::string> policies;
  for (const auto& r : results)
    if (std::find(policies.begin(), policies.end(), r.at("policy").get<std::string>()) == policies.end())
      policies.push_back(r.at("policy").get<std::string>());
  std::vector<std::pair<std::string, std::vector<std::pair<double, double>>>> t, b, cq;
  for (const auto& p : policies) {
    std::vector<std::pair<double, double>> p50, p99, bytes, cand;
    for (const auto& r : results)
      if (r.at("policy") == p) {
        const double n = r.at("nodes").get<double>();
        p50.emplace_back(n, r.at("us_per_node_p50").get<double>());
        p99.emplace_back(n, r.at("us_per_node_p99").get<double>());
        bytes.emplace_back(n, r.at("bytes_per_node").get<double>());
        cand.emplace_back(n, r.at("candidates_per_query").get<double>());
      }
    t.emplace_back(p + " p50", p50);
    t.emplace_back(p + " p99", p99);
    b.emplace_back(p, bytes);
    cq.emplace_back(p, cand);
  }
  write_plot(dir + "/scale_time.svg", "per-node pipeline time", "microseconds per node", t);
  write_plot(dir + "/scale_bytes.svg", "library bookkeeping per node", "bytes per node", b);
  write_plot(dir + "/scale_candidates.svg", "loop-search candidates per query", "candidates", cq);
}

std::vector<std::size_t> parse_sizes(const std::string& s) {
  std::vector<std::size_t> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t used = 0;
    unsigned long long v = 0;
    try {
      v = std::stoull(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != item.size() || item.empty() || item[0] == '-' || v < 2)
      throw cli::Args::usage_error("--nodes expects sizes >= 2, got '" + item + "'");
    out.push_back(static_cast<std::size_t>(v));
  }
  if (out.empty()) throw cli::Args::usage_error("--nodes is empty");
  return out;
}

std::size_t positive(const cli::Args& a, const std::string& k, std::size_t def, std::size_t min = 1) {
  const long long v = a.integer(k, static_cast<long long>(def));
  if (v < static_cast<long long>(min)) throw cli::Args::usage_error(k + " must be >= " + std::to_string(min));
  return static_cast<std::size_t>(v);
}

/// --plot-from A.json[,B.json] --plot-dir DIR: the plots of reports written earlier.
int plot_from(const cli::Args& a) {
  if (!a.has("--plot-dir")) throw cli::Args::usage_error("--plot-from needs --plot-dir");
  nlohmann::json all = nlohmann::json::array();
  std::stringstream ss(a.get("--plot-from"));
  std::string path;
  while (std::getline(ss, path, ',')) {
    std::ifstream f(path);
    if (!f) throw io_error("cannot read " + path);
    nlohmann::json j;
    try {
      f >> j;
    } catch (const std::exception& e) {
      throw format_error(path + ": " + e.what());
    }
    for (const auto& r : j.at("results")) all.push_back(r);
  }
  std::stable_sort(all.begin(), all.end(), [](const nlohmann::json& x, const nlohmann::json& y) {
    return x.at("nodes").get<double>() < y.at("nodes").get<double>();
  });
  write_plots(a.get("--plot-dir"), all);
  return 0;
}

/// The configuration of the command line (--quick first, then each flag).
Config parse_config(const cli::Args& a) {
  Config c;
  if (a.has("--quick")) {
    c.sizes = {1500, 3000};
    c.prefix = 1000;
    c.samples = 200;
    c.full_limit = 1500;
    c.dimension = 64;
    c.world.grid = 8;
  }
  if (a.has("--nodes")) c.sizes = parse_sizes(a.get("--nodes"));
  if (a.has("--policies")) {
    c.policies.clear();
    std::stringstream ss(a.get("--policies"));
    std::string p;
    while (std::getline(ss, p, ',')) {
      if (p != region_name() && p != unbounded_name())
        throw cli::Args::usage_error("unknown policy '" + p + "' (" + region_name() + ", " + unbounded_name() + ")");
      c.policies.push_back(p);
    }
  }
  c.wm_size = positive(a, "--wm-size", c.wm_size);
  c.stm_size = positive(a, "--stm-size", c.stm_size, 0);
  c.prefix = positive(a, "--prefix", c.prefix);
  c.samples = positive(a, "--samples", c.samples);
  c.window = positive(a, "--window", c.window);
  c.full_limit = positive(a, "--full-limit", c.full_limit, 0);
  c.world.grid = positive(a, "--grid", c.world.grid, 2);
  c.dimension = positive(a, "--dimension", c.dimension, 2);
  c.seed = static_cast<std::uint64_t>(positive(a, "--seed", c.seed, 0));
  c.repeat = positive(a, "--repeat", c.repeat);
  c.update_poses = a.has("--update-poses");
  c.bytes_parts = a.has("--bytes-parts");
  c.predictor = a.get("--predictor", c.predictor);
  const auto offered = predict::predictor_names(predict::in_bench_scale);
  if (std::find(offered.begin(), offered.end(), c.predictor) == offered.end())
    throw cli::Args::usage_error("unknown --predictor '" + c.predictor + "' (" +
                                 predict::predictor_names_text(predict::in_bench_scale, predict::predictors, ", ", ", ") +
                                 ")");
  c.world.validate();
  for (std::size_t n : c.sizes)
    if (n <= c.prefix) throw cli::Args::usage_error("every --nodes size must exceed --prefix (" + std::to_string(c.prefix) + ")");
  return c;
}

/// The report's description of predictor P (registered as `name`).
template <class P>
std::string predictor_description(std::string_view name) {
  if constexpr (std::is_same_v<P, predict::DefaultRegionPredictor>)
    return std::string(name) + ": predict::DefaultRegionPredictor (fitted once on the exploration "
                               "prefix, budget 1024 samples; observes each step's descriptor)";
  else
    return std::string(name) + " (fitted once on the exploration prefix)";
}

/// The report of `results` so far.
nlohmann::json report_json(const Config& c, const std::vector<Result>& results) {
  nlohmann::json j;
  j["schema"] = "regionmem.bench_scale/1";
  j["appearance"] = "synthetic";
  predict::with_predictor<predict::in_bench_scale>(c.predictor, [&](const auto& e) {
    j["predictor"] = predictor_description<typename std::remove_cvref_t<decltype(e)>::type>(e.name);
  });
  j["parameters"] = {{"wm_size", c.wm_size}, {"stm_size", c.stm_size}, {"prefix", c.prefix}, {"samples", c.samples}, {"window", c.window},
                     {"full_limit", c.full_limit}, {"dimension", c.dimension}, {"repeat", c.repeat}, {"seed", c.seed},
                     {"world", {{"grid", c.world.grid}, {"block_m", c.world.block}, {"step_m", c.world.step},
                                {"levy_exponent", c.world.levy_exponent}}},
                     {"acceptance", {{"min_similarity", c.accept.min_similarity},
                                     {"verification", "registration of the landmarks both views see (no pose)"},
                                     {"inlier_threshold_m", c.accept.registration.inlier_threshold},
                                     {"min_inliers", c.accept.registration.min_inliers},
                                     {"min_inlier_ratio", c.accept.registration.min_inlier_ratio},
                                     {"observation_noise_m", c.accept.observation.position_noise}}}};
  j["results"] = nlohmann::json::array();
  for (const auto& r : results) j["results"].push_back(to_json(r));
  if (c.update_poses) {
    j["update_poses_protocol"] =
        "RegionMemory::update_poses on the region pass's final map; moved = the k newest nodes (recent) or k "
        "random distinct nodes, a new draw per call (random); each moved to its true position + <= 2 cm, heading "
        "+ <= 0.1 deg; 32 MiB of other memory written between calls (cold caches); us_per_call = median over calls";
    j["update_poses"] = nlohmann::json::array();
    for (const auto& r : results)
      if (r.update_measured)
        for (std::size_t k = 0; k < update_sizes.size(); ++k)
          for (std::size_t s = 0; s < update_sets.size(); ++s)
            j["update_poses"].push_back({{"policy", r.policy}, {"nodes", r.nodes}, {"k", r.update_k[k]},
                                         {"moved", update_sets[s]}, {"us_per_call", r.update_us[s][k]},
                                         {"calls", r.update_calls[k]}, {"region_size_of_a_node", r.update_region_size},
                                         {"region_size_of_a_moved_node", r.update_moved_region[s][k]}});
  }
  return j;
}

/// One run's line on stderr (and its update_poses line).
void print_result(const Result& r, std::size_t pass, std::size_t repeat) {
  if (repeat > 1) std::fprintf(stderr, "pass %zu/%zu: ", pass + 1, repeat);
  std::fprintf(stderr, "%s n=%zu: p50 %.1f us, p99 %.1f us, %.1f candidates/query, events %zu/%zu (sampled %zu; event-windows %zu/%zu), %.1f B/node, %.0f s, peak RSS %.0f MiB\n",
               r.policy.c_str(), r.nodes, r.us_p50, r.us_p99, r.candidates_per_query, r.events_detected, r.events,
               r.events_detected_sampled, r.event_windows_detected, r.event_windows, r.bytes_per_node(), r.seconds,
               static_cast<double>(r.peak_rss_kib) / 1024.0);
  std::fprintf(stderr, "  phases p50 (us):");
  for (std::size_t q = 0; q < phase_names.size(); ++q) std::fprintf(stderr, " %s %.1f", phase_names[q], r.phase_p50[q]);
  for (std::size_t q = 0; q < split_names.size(); ++q) std::fprintf(stderr, "; %s %.1f", split_names[q], r.split_p50[q]);
  std::fprintf(stderr, "; verified steps %zu of %zu\n", r.verified_steps, r.searched_steps);
  if (!r.update_measured) return;
  std::fprintf(stderr, "  update_poses n=%zu (a node's region: %.1f nodes on average):", r.nodes, r.update_region_size);
  for (std::size_t u = 0; u < update_sizes.size(); ++u)
    std::fprintf(stderr, " k=%zu %.1f / %.1f us (|C| %.0f / %.0f)", r.update_k[u], r.update_us[0][u], r.update_us[1][u],
                 r.update_moved_region[0][u], r.update_moved_region[1][u]);
  std::fprintf(stderr, " (recent / random)\n");
}

/// Policy p at n nodes with the configured predictor (predict/registry.hpp, in_bench_scale), in a
/// child process.
Result run_one(const std::string& p, std::size_t n, const Config& c) {
  return in_child_process(p, [&] {
    Result r;
    predict::with_predictor<predict::in_bench_scale>(c.predictor, [&](const auto& e) {
      using P = typename std::remove_cvref_t<decltype(e)>::type;
      r = p == region_name() ? run<memory::RegionPolicy, TimedPredictor<P>>(p, n, c)
                             : run<memory::UnboundedPolicy, TimedPredictor<P>>(p, n, c);
    });
    return r;
  });
}

int body(int argc, char** argv) {
  cli::Args a(argc, argv,
              {"--nodes", "--policies", "--wm-size", "--stm-size", "--prefix", "--samples", "--window", "--full-limit", "--grid",
               "--dimension", "--repeat", "--seed", "--report", "--plot-dir", "--plot-from", "--predictor"},
              {"--quick", "--update-poses", "--bytes-parts"});
  if (a.help()) {
    std::cout << "usage: " << usage() << "\n";
    return 0;
  }
  if (a.has("--plot-from")) return plot_from(a);  // plots only, from reports written earlier
  const Config c = parse_config(a);
  std::vector<Result> results;
  // The report is rewritten after every run, so a long run that is stopped keeps what it measured.
  auto report = [&] {
    nlohmann::json j = report_json(c, results);
    if (!a.has("--report")) return j;
    std::ofstream f(a.get("--report"), std::ios::trunc);
    f << j.dump(1) << "\n";
    if (!f) throw io_error("cannot write " + a.get("--report"));
    return j;
  };
  for (std::size_t pass = 0; pass < c.repeat; ++pass) {
    std::size_t k = 0;
    for (std::size_t n : c.sizes)
      for (const auto& p : c.policies) {
        const Result r = run_one(p, n, c);
        if (pass == 0) {
          results.push_back(r);
        } else {
          check_same_decisions(results[k], r);
        }
        results[k].peak_rss_kib = std::max(results[k].peak_rss_kib, r.peak_rss_kib);
        add_pass(results[k++], r.times());
        print_result(r, pass, c.repeat);
        (void)report();
      }
  }
  if (c.repeat > 1)
    for (const Result& r : results) {
      std::fprintf(stderr, "median of %zu passes: %s n=%zu: p50 %.1f us (passes:", r.passes.size(), r.policy.c_str(), r.nodes, r.us_p50);
      for (const PassTimes& t : r.passes) std::fprintf(stderr, " %.1f", t.us_p50);
      std::fprintf(stderr, "), p99 %.1f us\n", r.us_p99);
    }
  const auto j = report();
  if (!a.has("--report")) std::cout << j.dump(1) << "\n";
  if (a.has("--plot-dir")) write_plots(a.get("--plot-dir"), j["results"]);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return cli::run("regionmem-bench-scale", usage().c_str(), [&] { return body(argc, argv); });
}
