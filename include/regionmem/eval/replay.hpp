// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the replay harness (docs/evaluation.md, "Protocol"). Nodes at 1 Hz from a real trajectory; the
// appearance is pluggable (eval::ReplayAppearance, loop_search.hpp): by default descriptors and
// observations from the synthetic appearance model (eval/appearance.hpp: the images are replaced
// by a model of the world, synthetic_appearance() below), or KITTI's real LiDAR objects
// (eval/object_appearance.hpp). Loop search over the working-memory candidates only, acceptance
// by similarity plus a geometric check of the observations, accepted closures as loop links, and
// per-policy detection of ground-truth events.
//
// Protocols:
// - paper: pass 1 explores the whole sequence with unbounded memory, clusters on-line and records
//   (descriptor, region) pairs (`training_views` noisy views per node, the poses jittered by
//   `view_jitter_m` / `view_jitter_deg`); the predictor is trained on them; pass 2 replays the sequence
//   with fresh observation noise and WM = wm_size for each policy. The region of a pass-2 node is the
//   argmax of the smoothed prediction (the predictor's ids are those of the exploration clustering).
// - sessions: the first session explores and trains as pass 1 does; the memory manager then takes
//   in that map node by node (its clustered regions, no loop search), and the later sessions run with
//   WM = wm_size against it (condition = session index in the appearance model). Ground truth:
//   matches against earlier sessions only (relocalisation events).
//   Localization mode (ReplayParams::localization, `--localization`): the later sessions add no
//   node. Each of their nodes is one RegionMemory::localize() query against session 1's map — its
//   prediction smoothed, the memory step on an anchor (the previous query's best candidate, its
//   hypothesis feedback; the first query and the one after a query without candidates: the map
//   node nearest the odometry pose) — then the loop search and acceptance over the candidates the
//   step leaves; an accepted match re-anchors the odometry but adds no link. With three or more
//   sessions the events against a later session's places cannot be detected (the map holds
//   session 1 only). PolicyRun::nodes_added counts the nodes the evaluated pass added (0 here).
// - prefix: one session; the exploration covers the nodes before the first ground-truth revisit
//   (the first node of the first event), the predictor is trained on it, the memory manager takes
//   in that map as the sessions protocol does (no STM flush: the drive goes on), and the drive
//   continues at WM = wm_size: every revisit is out-of-sample (paper is in-sample).
//
// The predictor: replay<P>() with P = predict::DefaultRegionPredictor (the default; ReplayParams::
// adaptive; a fixed budget of samples, so its cost does not grow with the map) or
// predict::MlpRegionPredictor (the paper's head; ReplayParams::mlp), or
// predict::SignBitsRegionPredictor (the binary model over sign-encoded descriptors, default config). A model that adapts to the
// condition (observe / new_condition) is treated as a host would: every evaluated keyframe's
// descriptor is observed before it is predicted, and new_condition() is called when a later
// session starts (sessions protocol); the map taken in before the evaluated pass is not observed.
//
// One step of pass 2 (timed per step, in microseconds): add the node and its odometry link; its
// descriptor; prediction + EMA; loop search over the WM candidates (the highest hypothesis is the
// best candidate even below the threshold); acceptance; the memory manager's step.
//
// Complexity per pass-2 step: O(|WM| · D) for the search + the predictor + the policy's step.
// Failure modes: invalid parameters -> invalid_argument; unknown policy name -> invalid_argument;
// no node in the replayed sessions -> invalid_argument. Thread-safety: no shared state.
#pragma once

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <numbers>
#include <optional>
#include <string>
#include <string_view>
#include <tuple>
#include <type_traits>
#include <vector>

#include "regionmem/core/random.hpp"
#include "regionmem/eval/loop_search.hpp"
#include "regionmem/eval/rehearsal.hpp"
#include "regionmem/memory/policies.hpp"
#include "regionmem/memory/registry.hpp"
#include "regionmem/memory/working_memory.hpp"
#include "regionmem/predict/adaptive.hpp"
#include "regionmem/predict/binary.hpp"
#include "regionmem/predict/ema.hpp"
#include "regionmem/predict/mlp.hpp"
#include "regionmem/predict/registry.hpp"
#include "regionmem/region_memory.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

/// The offline protocols (their names, labels and session defaults: eval/protocols.hpp).
enum class ReplayProtocol { paper, sessions, prefix };

/// The MLP the harness trains (the predictor's own defaults are the paper's 1280-1024-512-256-128
/// head; the harness uses a smaller one so that a KITTI replay stays well under 30 s on one core).
[[nodiscard]] inline predict::MlpConfig harness_mlp_config(std::uint64_t seed) {
  predict::MlpConfig c;
  c.hidden = {256, 128};
  c.max_epochs = 60;
  c.seed = seed;
  return c;
}

[[nodiscard]] inline clustering::ScatteringParams harness_scattering() {
  clustering::ScatteringParams p;
  p.mode = clustering::ClusteringMode::dynamic_regions;
  return p;
}

/// How a replay row scores the regions: with the predictor, or with a control that replaces it.
enum class ReplayScores : std::uint8_t {
  predictor,  ///< the trained (or continual) model, smoothed by the EMA
  random,  ///< seeded uniform scores in [0, 1) over the regions the model scores, new each step, smoothed by the same EMA
  oracle,  ///< ORACLE (ground truth, never a headline): the true region of the node first, the model's scores halved after it
};

/// The step's LTM load budget of the replay rows and the settings of the control rows.
struct ReplayBudget {
  /// Every row's per-step budget (MemoryParams::max_loads; 0 = uncapped, the paper's setting),
  /// except random-uncapped (always uncapped) and rtabmap-raised (bounded by its raised counts).
  std::size_t max_loads = 0;
  /// RegionRetrieval's order in the region, random and oracle-region rows (region-oldest-first
  /// always uses the paper's oldest-first order).
  memory::RegionOrder region_order = memory::RegionOrder::oldest_first;
  std::uint64_t control_seed = 1;  ///< seed of the random row's scores
  /// rtabmap-raised: Rtabmap/MaxRetrieved (HypothesisRetrieval::k1) and RGBD/MaxLocalRetrieved
  /// (LocalRetrieval::max_retrieved), raised from RTAB-Map's 2 + 2 to about the region policy's
  /// measured uncapped loads per step (docs/evaluation.md states the value of each table).
  std::size_t raised_retrieved = 7;
  std::size_t raised_local_retrieved = 6;
  /// Asynchronous loads delayed by this many steps (0 = synchronous, the default): every row's
  /// memory runs with MemoryParams::load_timeout = load_delay, and the replay confirms a load
  /// after the decide() of the load_delay-th step after the one that retrieved it (so it is a
  /// candidate load_delay steps later than a synchronous load).
  std::size_t load_delay = 0;
  /// The rows with rehearsal: RehearsalParams::weight_to_previous (true, the default: a moving
  /// robot's weight goes to the previous node, Memory::rehearsalMerge at fa31aff; false: the older
  /// Memory::rehearsal's "increase only weight of the new one").
  bool rehearsal_weight_to_previous = true;
};

struct ReplayParams {
  ReplayProtocol protocol = ReplayProtocol::paper;
  std::size_t wm_size = 50;   ///< N
  std::size_t stm_size = 10;  ///< newest nodes, never candidates
  std::uint64_t seed = 1;     ///< world, observation noise and training
  AppearanceParams appearance{};
  AcceptanceRule accept{};
  GroundTruthParams ground_truth{};
  /// Exploration clustering: n̄ = 30, f = 1, R_ub = 40 m, dynamic mode (nodes may move between
  /// regions: a loop link lets revisited nodes join the old place's region; docs/clustering.md).
  clustering::ScatteringParams scattering = harness_scattering();
  std::size_t training_views = 4;                  ///< noisy views per explored node in the training set
  double view_jitter_m = 1.0;                      ///< uniform position jitter of the training views (each axis)
  double view_jitter_deg = 3.0;                    ///< uniform heading jitter of the training views
  predict::MlpConfig mlp = harness_mlp_config(1);  ///< replay<predict::MlpRegionPredictor>
  predict::AdaptiveConfig adaptive{};              ///< replay<predict::DefaultRegionPredictor>
  double ema_alpha = 0.9;
  /// Odometry of the evaluated pass (eval::Odometry): the memory policies see these map poses, not
  /// ground truth (verification and ground truth use the true poses). 0 and 0: ground truth.
  double odometry_heading_noise = 0.002;  ///< rad per sqrt(metre) of travel
  double odometry_scale_noise = 0.01;     ///< relative, per step
  /// Node at which the SVG shows the WM; npos: the middle of the longest event.
  std::size_t snapshot_step = std::numeric_limits<std::size_t>::max();
  ReplayBudget budget{};  ///< the step's load budget, the controls' settings
  /// The later sessions in localization mode (sessions protocol only; see the file comment).
  bool localization = false;

  void validate() const {
    if (wm_size == 0) throw invalid_argument("ReplayParams: wm_size must be >= 1");
    if (localization && protocol != ReplayProtocol::sessions)
      throw invalid_argument("ReplayParams: localization mode needs the sessions protocol");
    if (training_views == 0) throw invalid_argument("ReplayParams: training_views must be >= 1");
    if (!(view_jitter_m >= 0) || !(view_jitter_deg >= 0))
      throw invalid_argument("ReplayParams: view jitter must be >= 0");
    if (!(odometry_heading_noise >= 0) || !(odometry_scale_noise >= 0) || !std::isfinite(odometry_heading_noise) ||
        !std::isfinite(odometry_scale_noise))
      throw invalid_argument("ReplayParams: odometry noise must be finite and >= 0");
    if (!(ema_alpha > 0) || !(ema_alpha <= 1))
      throw invalid_argument("ReplayParams: ema_alpha must be in (0, 1], got " + std::to_string(ema_alpha));
    appearance.validate();
    accept.validate();
    ground_truth.validate();
    scattering.validate();
  }
};

/// One policy's pass.
struct PolicyRun {
  std::string name;
  std::size_t events_detected = 0;
  std::size_t closures_accepted = 0;
  std::size_t false_accepts = 0;
  double mean_wm_size = 0;
  std::size_t max_wm_size = 0;
  std::size_t candidates_compared = 0;
  double us_per_step_p50 = 0;
  double us_per_step_p99 = 0;
  std::size_t wm_hit_events = 0;     ///< events during which a true match was a WM candidate (memory's share)
  std::size_t correct_closures = 0;  ///< accepted closures to a ground-truth match
  /// correct_closures / unbounded's in the same replay (negative when unbounded did not run)
  double closure_share_of_unbounded = -1;
  double false_accept_median_m = 0, false_accept_max_m = 0;  ///< true distances of false accepts
  std::size_t false_accepts_beyond_15m = 0;                  ///< no view overlap at all
  double retrieved_per_step = 0;                             ///< LTM -> WM moves per evaluated step
  double loads_p95 = 0;                                      ///< LTM -> WM moves of a step: 95th percentile
  std::size_t loads_max = 0;                                 ///< LTM -> WM moves of a step: maximum
  std::size_t loads_total = 0;                               ///< LTM -> WM moves over the evaluated pass
  std::size_t max_loads = 0;                                 ///< the row's per-step budget (0 = uncapped)
  double predictor_top1 = -1;            ///< top-1 of the smoothed prediction on this run (negative: no prediction)
  std::vector<bool> event_detected;      ///< per ground-truth event
  std::vector<ReplayId> wm_at_snapshot;  ///< WM candidates after the snapshot step
  std::vector<std::pair<ReplayId, ReplayId>> closures;  ///< accepted (query, candidate)
  std::size_t nodes_added = 0;  ///< nodes the evaluated pass added to the map (0 in localization mode)
  bool rehearsal = false;       ///< the row ran RTAB-Map's rehearsal after each evaluated keyframe (eval/rehearsal.hpp)
  RehearsalTally rehearsals;    ///< its counts (all zero when rehearsal is false)
};

struct ReplayResult {
  std::string trajectory;
  std::string appearance = "synthetic";  ///< ReplayAppearance::name
  std::vector<GroundTruthNode> nodes;
  GroundTruth ground_truth;
  std::size_t explored = 0;         ///< nodes of the exploration (all for paper, session 1 for sessions, the prefix)
  std::size_t evaluated_from = 0;   ///< first node index of the evaluated pass
  std::vector<RegionId> region_of;  ///< exploration clustering, per explored node
  std::size_t regions = 0;
  std::size_t training_samples = 0;
  std::size_t model_samples = 0;  ///< descriptors the default model keeps (its budget); 0 for the MLP
  std::string predictor;          ///< the predictor's name in predict/registry.hpp, or "host" (another model)
  double training_seconds = 0;
  double exploration_top1 =
      0;  ///< top-1 accuracy of the smoothed prediction in the evaluated pass (truth: exploration region of the node, or of its nearest ground-truth match)
  std::size_t snapshot_step = 0;
  std::vector<PolicyRun> policies;
};

/// Progress of a replay: (stage, done, total). Stages: "explore", "train", and each policy name.
using ReplayProgress = std::function<void(std::string_view, std::size_t, std::size_t)>;

/// Names `replay` accepts in `policies`: every policy of `registry` (memory/registry.hpp) under its
/// own name, then the control rows (detail::control_rows).
template <class Registry = memory::Policies>
[[nodiscard]] std::vector<std::string> replay_policy_names(const Registry& registry = memory::policies);

/// The rows a replay runs when none are named: RTAB-Map's memory management, the region policy,
/// unbounded memory (the ceiling).
[[nodiscard]] inline std::vector<std::string> default_replay_policies() {
  return {std::string(memory::policy_name<memory::RtabmapPolicy>()),
          std::string(memory::policy_name<memory::RegionPolicy>()),
          std::string(memory::policy_name<memory::UnboundedPolicy>())};
}

namespace detail {

/// How a row's budget is set: the replay's (ReplayBudget::max_loads), uncapped, or RTAB-Map's
/// raised counts (no other budget).
enum class RowBudget : std::uint8_t { shared, uncapped, raised };

/// A policy the replay protocols run, by name: its policy type, how it scores regions, its budget,
/// for RegionPolicy rows whether it keeps the paper's oldest-first order, and whether the host
/// runs RTAB-Map's rehearsal (eval/rehearsal.hpp) after each evaluated keyframe's memory step.
template <class Policy>
struct NamedPolicy {
  std::string_view name;
  ReplayScores scores = ReplayScores::predictor;
  RowBudget budget = RowBudget::shared;
  bool paper_order = false;
  bool rehearsal = false;
  using type = Policy;
};
/// The replay's rows (replay(), replay_online(), replay_gardens_point() and
/// replay_policy_names()): every policy of the registry (memory/registry.hpp) under its own name,
/// then the controls. random, random-uncapped and oracle-region are the region policy's parts with
/// the predictor replaced (oracle-region uses ground truth: a ceiling, never a result);
/// region-oldest-first keeps the paper's order under a budget; rtabmap-raised is RtabmapPolicy with
/// ReplayBudget's raised retrieval counts (no rehearsal). The registry's rtabmap row runs RTAB-Map's
/// rehearsal (its default behaviour); rtabmap-no-rehearsal is the same policy without it;
/// region+rehearsal is the region policy with it. A new policy is a line in memory::policies only.
inline constexpr auto registry_rows = std::apply(
    [](const auto&... p) {
      return std::tuple{NamedPolicy<typename std::remove_cvref_t<decltype(p)>::type>{
          p.name, ReplayScores::predictor, RowBudget::shared, false,
          std::is_same_v<typename std::remove_cvref_t<decltype(p)>::type, memory::RtabmapPolicy>}...};
    },
    memory::policies);
inline constexpr std::tuple control_rows{
    NamedPolicy<memory::RegionPolicy>{"region-oldest-first", ReplayScores::predictor, RowBudget::shared, true},
    NamedPolicy<memory::RegionPolicy>{"random", ReplayScores::random},
    NamedPolicy<memory::RegionPolicy>{"random-uncapped", ReplayScores::random, RowBudget::uncapped},
    NamedPolicy<memory::RegionPolicy>{"oracle-region", ReplayScores::oracle},
    NamedPolicy<memory::RtabmapPolicy>{"rtabmap-raised", ReplayScores::predictor, RowBudget::raised},
    NamedPolicy<memory::RtabmapPolicy>{"rtabmap-no-rehearsal"},
    NamedPolicy<memory::RegionPolicy>{"region+rehearsal", ReplayScores::predictor, RowBudget::shared, false, true}};
inline constexpr auto replay_policies = std::tuple_cat(registry_rows, control_rows);

/// What a row needs besides its policy: how it scores, its per-step budget, its rehearsal.
struct ReplayRow {
  ReplayScores scores = ReplayScores::predictor;
  std::size_t max_loads = 0;
  std::uint64_t control_seed = 1;
  std::size_t load_delay = 0;  ///< ReplayBudget::load_delay
  bool rehearsal = false;      ///< NamedPolicy::rehearsal (the replays run it; the MRPT host uses --rehearsal)
  bool rehearsal_weight_to_previous = true;  ///< ReplayBudget::rehearsal_weight_to_previous
};

/// "rtabmap, proximity, ...": the names of the list, for error messages.
[[nodiscard]] inline std::string replay_policy_list() {
  std::string out;
  std::apply([&](const auto&... p) { ((out += (out.empty() ? "" : ", ") + std::string(p.name)), ...); },
             replay_policies);
  return out;
}

/// Calls f(policy, row) for the policy named `name`, configured by `b` (order, raised counts);
/// invalid_argument for an unknown name.
template <class F>
void with_replay_policy(std::string_view name, const ReplayBudget& b, F&& f) {
  const bool found = std::apply(
      [&](const auto&... p) {
        auto one = [&](const auto& np) {
          if (np.name != name) return false;
          typename std::remove_cvref_t<decltype(np)>::type policy{};
          ReplayRow row{np.scores, np.budget == RowBudget::shared ? b.max_loads : 0, b.control_seed, b.load_delay};
          row.rehearsal = np.rehearsal;
          row.rehearsal_weight_to_previous = b.rehearsal_weight_to_previous;
          if constexpr (std::is_same_v<decltype(policy), memory::RegionPolicy>)
            policy.template part<memory::RegionRetrieval>().order =
                np.paper_order ? memory::RegionOrder::oldest_first : b.region_order;
          if constexpr (std::is_same_v<decltype(policy), memory::RtabmapPolicy>)
            if (np.budget == RowBudget::raised) {
              policy.template part<memory::HypothesisRetrieval>().k1 = b.raised_retrieved;
              policy.template part<memory::LocalRetrieval<>>().max_retrieved = b.raised_local_retrieved;
            }
          f(std::move(policy), row);
          return true;
        };
        return (one(p) || ...);
      },
      replay_policies);
  if (!found)
    throw invalid_argument("unknown policy '" + std::string(name) + "' (expected " + replay_policy_list() + ")");
}

/// Throws invalid_argument for the first name of `policies` that is not a replay policy.
inline void check_policy_names(const std::vector<std::string>& policies) {
  const auto known = replay_policy_names();
  for (const auto& p : policies)
    if (std::find(known.begin(), known.end(), p) == known.end())
      throw invalid_argument("unknown policy '" + p + "' (expected " + replay_policy_list() + ")");
}

/// The predictor of a replay row: the model (public: `model`), whose scores a control may replace
/// (ReplayScores). Forwards what RegionMemory and the protocols use of the model (size, apply,
/// observe, new_condition). Before each keyframe the run sets the step and, for the oracle, the
/// node's true region (set_step). predict() O(R) + the model's.
template <class P>
class RowPredictor {
 public:
  RowPredictor(P m, ReplayScores scores, std::uint64_t seed) : model(std::move(m)), scores_(scores), seed_(seed) {}
  P model;

  void set_step(std::size_t step, RegionId truth) noexcept {
    step_ = step;
    truth_ = truth;
  }
  [[nodiscard]] std::size_t dimension() const { return model.dimension(); }
  [[nodiscard]] std::vector<ScoredRegion> predict(std::span<const float> d) const {
    std::vector<ScoredRegion> s = model.predict(d);
    if (scores_ == ReplayScores::random) {
      for (auto& x : s)
        x.score = static_cast<float>(
            unit_interval(mix64(hash_combine(hash_combine(seed_, step_), static_cast<std::uint64_t>(x.region)))));
    } else if (scores_ == ReplayScores::oracle) {
      for (auto& x : s) x.score *= 0.5f;
      if (truth_ != no_region) {
        auto it = std::lower_bound(s.begin(), s.end(), truth_,
                                   [](const ScoredRegion& a, RegionId r) { return a.region < r; });
        if (it != s.end() && it->region == truth_)
          it->score = 1.0f;
        else
          s.insert(it, ScoredRegion{truth_, 1.0f});
      }
    }
    return s;
  }
  [[nodiscard]] std::size_t size() const requires requires(const P& p) { p.size(); }
  { return model.size(); }
  template <class C>
  void apply(const C& ch) requires requires(P& p) {
    p.apply(ch);
  }
  { model.apply(ch); }
  void observe(std::span<const float> d) requires requires(P& p) { p.observe(d); }
  { model.observe(d); }
  void new_condition() requires requires(P& p) { p.new_condition(); }
  { model.new_condition(); }

 private:
  ReplayScores scores_;
  std::uint64_t seed_;
  std::size_t step_ = 0;
  RegionId truth_ = no_region;
};

/// The memory parameters of a replay row (capacity, STM, the row's budget).
[[nodiscard]] inline memory::MemoryParams row_memory(std::size_t wm_size, std::size_t stm_size, const ReplayRow& row) {
  memory::MemoryParams m;
  m.capacity = wm_size;
  m.stm_size = stm_size;
  m.max_loads = row.max_loads;
  m.load_timeout = row.load_delay;
  return m;
}

/// Asynchronous loads (ReplayBudget::load_delay = the memory's load_timeout >= 1): after a
/// decide(), confirms every pending load retrieved load_timeout steps ago (the replay's loader
/// takes exactly that long; none times out). A no-op with synchronous loads.
template <class RM>
void confirm_due_loads(RM& rm) {
  const auto& st = rm.memory().state();
  const std::size_t delay = st.params().load_timeout;
  if (delay == 0) return;
  std::vector<ReplayId> due;
  for (ReplayId id : rm.pending_loads())
    if (st.clock() - 1 - st.load_issued_at(id) >= delay) due.push_back(id);
  rm.confirm_loaded(due);
}

/// The rehearsal step of a row that runs it (eval/rehearsal.hpp, RTAB-Map's defaults), after
/// keyframe v's memory step: the similarity is the loop search's (the dot product of the unit
/// descriptors `descriptor(id)` returns, = cosine), the movement the dead-reckoned odometry poses
/// (`pose[id]`). Books the outcome and the number of WM nodes with a weight > 0 in run.rehearsals.
/// A no-op for the other rows. O(|STM| + |WM|) + the rehearsal's cost.
template <class RM, class DescriptorOf>
void rehearsal_step(RM& rm, const ReplayRow& row, std::size_t v, DescriptorOf&& descriptor,
                    const std::vector<OdometryPose>& pose, PolicyRun& run) {
  if (!row.rehearsal) return;
  run.rehearsal = true;
  RehearsalParams rp;
  rp.weight_to_previous = row.rehearsal_weight_to_previous;
  run.rehearsals.weight_to_previous = rp.weight_to_previous;
  double sim = 0;
  const auto o = rehearse(
      rm, static_cast<ReplayId>(v), [&](ReplayId a, ReplayId b) { return dot(descriptor(a), descriptor(b)); },
      [&](ReplayId id) { return pose.at(static_cast<std::size_t>(id)); }, rp, &sim);
  run.rehearsals.book(o, sim);
  std::size_t weighted = 0;
  rm.for_each_candidate([&](ReplayId c) { weighted += rm.memory().weight_of(c) > 0; });
  run.rehearsals.max_weighted_wm = std::max(run.rehearsals.max_weighted_wm, weighted);
}

/// The step whose WM the SVG draws: `requested`, or (npos or past the end) the middle of the
/// longest ground-truth event (the last node when there is none).
[[nodiscard]] inline std::size_t snapshot_step(std::size_t requested, std::size_t node_count, const GroundTruth& gt) {
  if (requested < node_count) return requested;
  std::size_t snap = node_count - 1, longest = 0;
  for (const auto& e : gt.events)
    if (e.last - e.first + 1 > longest) {
      longest = e.last - e.first + 1;
      snap = (e.first + e.last) / 2;
    }
  return snap;
}

/// Fills the counts of `run` from a policy's tally and sorts its snapshot WM.
inline void finish_run(PolicyRun& run, const Tally& tally) {
  run.events_detected = tally.events_detected();
  run.closures_accepted = tally.closures_accepted;
  run.false_accepts = tally.false_accepts;
  run.mean_wm_size = tally.mean_wm();
  run.max_wm_size = tally.wm_max;
  run.candidates_compared = tally.candidates_compared;
  run.us_per_step_p50 = tally.step_percentile(0.5);
  run.us_per_step_p99 = tally.step_percentile(0.99);
  run.event_detected = tally.event_detected;
  run.wm_hit_events = tally.wm_hit_events();
  run.correct_closures = tally.closures_accepted - tally.false_accepts;
  run.false_accept_median_m = percentile(tally.false_accept_m, 0.5);
  run.false_accept_max_m =
      tally.false_accept_m.empty() ? 0.0 : *std::max_element(tally.false_accept_m.begin(), tally.false_accept_m.end());
  run.false_accepts_beyond_15m = static_cast<std::size_t>(
      std::count_if(tally.false_accept_m.begin(), tally.false_accept_m.end(), [](double d) { return d > 15.0; }));
  run.retrieved_per_step = tally.steps ? static_cast<double>(tally.retrieved) / static_cast<double>(tally.steps) : 0.0;
  const StepSummary loads = summarize_steps(tally.loads);
  run.loads_p95 = loads.p95;
  run.loads_max = static_cast<std::size_t>(loads.max);
  run.loads_total = tally.retrieved;
  run.predictor_top1 =
      tally.top1_nodes ? static_cast<double>(tally.top1_hits) / static_cast<double>(tally.top1_nodes) : -1.0;
  std::sort(run.wm_at_snapshot.begin(), run.wm_at_snapshot.end());
}

/// Sets every run's closure_share_of_unbounded from the "unbounded" run, if there is one.
inline void share_of_unbounded(std::vector<PolicyRun>& runs) {
  const auto u = std::find_if(runs.begin(), runs.end(), [](const PolicyRun& r) {
    return r.name == memory::policy_name<memory::UnboundedPolicy>();
  });
  if (u == runs.end()) return;
  for (auto& r : runs)
    r.closure_share_of_unbounded =
        u->correct_closures ? static_cast<double>(r.correct_closures) / static_cast<double>(u->correct_closures) : 0.0;
}

/// Top-1 of the smoothed scores against `truth` (no_region: not counted).
inline void book_top1(Tally& tally, std::span<const ScoredRegion> scores, RegionId truth) {
  if (truth == no_region || scores.empty()) return;
  ++tally.top1_nodes;
  tally.top1_hits += std::min_element(scores.begin(), scores.end(), more_likely)->region == truth;
}

/// Node v as a keyframe at its odometry pose (call in node order); a new session starts a new
/// odometry chain in rm.
template <class RM>
[[nodiscard]] PoseNode2d odometry_keyframe(RM& rm, Odometry& odo, const std::vector<GroundTruthNode>& nodes,
                                           std::size_t v) {
  if (v > 0 && nodes[v - 1].session != nodes[v].session) rm.start_session();
  const auto [p, h] = odo.advance(nodes, v);
  PoseNode2d n;
  n.id = static_cast<ReplayId>(v);
  n.position = p;
  n.heading = h;
  n.stamp = nodes[v].stamp;
  return n;
}

/// Node v's loop search over rm's WM candidates, the acceptance, an accepted closure (loop link,
/// odometry re-anchored, booked in `tally` and `run`) and the memory step; returns the search.
/// The observations verify() sees and the ground truth that scores.
template <class RM>
SearchResult search_and_decide(RM& rm, const DescriptorTable& desc, const ObservationTable& obs,
                               const std::vector<GroundTruthNode>& nodes, std::size_t v, const GroundTruth& gt,
                               const AcceptanceRule& accept, Odometry& odo, Tally& tally, PolicyRun& run) {
  SearchResult best;
  rm.for_each_candidate([&](ReplayId c) {
    best.consider(c, dot(desc.at(v), desc.at(static_cast<std::size_t>(c))));
    tally.candidate(gt, v, static_cast<std::size_t>(c));
  });
  tally.candidates_compared += best.compared;
  const bool accepted = accepts(best, obs, v, accept);
  if (accepted) {
    (void)rm.add_loop_closure(best.best, static_cast<ReplayId>(v));
    const auto& hn = rm.graph().node(best.best);
    odo.reanchor(hn.position);
    const auto h = static_cast<std::size_t>(best.best);
    tally.accepted(gt, v, h, (nodes[v].position - nodes[h].position).norm());
    run.closures.emplace_back(static_cast<ReplayId>(v), best.best);
  }
  const auto d = rm.decide(best.best >= 0 ? std::optional<ReplayId>(best.best) : std::nullopt, accepted);
  confirm_due_loads(rm);
  tally.loaded(d.retrieved.size());
  return best;
}

/// The host's side of a predictor that adapts to the condition (observe / new_condition; a no-op
/// for the others): before keyframe v of the evaluated pass is predicted, a new session starts a
/// new condition, then v's descriptor is observed.
template <class P>
void adapt_to_condition(P& predictor, const std::vector<GroundTruthNode>& nodes, std::size_t v, std::size_t start,
                        std::span<const float> d) {
  if constexpr (requires { predictor.observe(d); }) {
    if (v == start || nodes[v].session != nodes[v - 1].session) predictor.new_condition();
    predictor.observe(d);
  }
}

/// The replay's predictor of type P, configured from prm (not fitted).
template <class P>
[[nodiscard]] P replay_predictor(const ReplayParams& prm) {
  if constexpr (std::is_same_v<P, predict::MlpRegionPredictor>)
    return P(prm.mlp);
  else if constexpr (std::is_constructible_v<P, predict::AdaptiveConfig>)
    return P(prm.adaptive);
  else
    return P{};
}

/// Localization mode of the sessions protocol: nodes start.. as localize() queries against the
/// map taken in before them (see the file comment); books the queries in `tally` and `run`.
template <class RM>
void localize_sessions(RM& rm, Odometry& odo, Tally& tally, PolicyRun& run, const std::vector<GroundTruthNode>& nodes,
                       const GroundTruth& gt, std::size_t start, const DescriptorTable& desc,
                       const ObservationTable& obs, const std::vector<RegionId>& truth, const ReplayParams& prm,
                       std::size_t snapshot, const ReplayProgress& progress) {
  std::optional<ReplayId> feedback;
  for (std::size_t v = start; v < nodes.size(); ++v) {
    const auto t0 = std::chrono::steady_clock::now();
    adapt_to_condition(rm.predictor(), nodes, v, start, desc.at(v));
    rm.predictor().set_step(v, truth[v]);
    const Eigen::Vector2d pose = odo.advance(nodes, v).first;
    const auto loc = rm.localize(desc.at(v), feedback ? std::nullopt : std::optional<Eigen::Vector2d>(pose), feedback);
    book_top1(tally, loc.scores, truth[v]);
    SearchResult best;
    for (ReplayId c : loc.candidates) {
      best.consider(c, dot(desc.at(v), desc.at(static_cast<std::size_t>(c))));
      tally.candidate(gt, v, static_cast<std::size_t>(c));
    }
    tally.candidates_compared += best.compared;
    if (accepts(best, obs, v, prm.accept)) {
      odo.reanchor(rm.graph().node(best.best).position);
      const auto h = static_cast<std::size_t>(best.best);
      tally.accepted(gt, v, h, (nodes[v].position - nodes[h].position).norm());
      run.closures.emplace_back(static_cast<ReplayId>(v), best.best);
    }
    feedback = best.best >= 0 ? std::optional<ReplayId>(best.best) : std::nullopt;
    confirm_due_loads(rm);
    tally.loaded(loc.decision.retrieved.size());
    tally.step_us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
    tally.wm(best.compared);
    if (v == snapshot) run.wm_at_snapshot.assign(loc.candidates.begin(), loc.candidates.end());
    if (progress) progress(run.name, v + 1 - start, nodes.size() - start);
  }
}

template <class Predictor, class Policy>
PolicyRun run_policy(const std::string& name, Policy policy, const ReplayRow& row,
                     const std::vector<GroundTruthNode>& nodes, const GroundTruth& gt, const Exploration& ex,
                     const ReplayParams& prm, const DescriptorTable& explored_desc, const DescriptorTable& desc,
                     const ObservationTable& obs, const std::vector<RegionId>& truth, const Predictor& predictor,
                     std::size_t snapshot, const ReplayProgress& progress) {
  // The evaluated pass labels nodes by prediction (the predictor's ids are the exploration's).
  RegionMemoryParams rp;
  rp.memory = row_memory(prm.wm_size, prm.stm_size, row);
  rp.ema_alpha = static_cast<float>(prm.ema_alpha);
  rp.labelling = RegionLabelling::prediction;
  RegionMemory<PoseNode2d, RowPredictor<Predictor>, Policy> rm(
      rp, RowPredictor<Predictor>(predictor, row.scores, row.control_seed), std::move(policy));
  Odometry odo(prm.seed, prm.odometry_heading_noise, prm.odometry_scale_noise);
  std::vector<OdometryPose> odo_pose(nodes.size());  // dead-reckoned, for the rehearsal's movement test
  auto keyframe = [&](std::size_t v) {
    const PoseNode2d n = odometry_keyframe(rm, odo, nodes, v);
    odo_pose[v] = odo.dead_reckoned();
    return n;
  };
  Tally tally(gt.events.size());
  PolicyRun run;
  run.name = name;
  run.max_loads = row.max_loads;
  const std::size_t start = prm.protocol == ReplayProtocol::paper ? 0 : ex.count;
  auto descriptor = [&](ReplayId id) {
    const auto i = static_cast<std::size_t>(id);
    return i < start ? explored_desc.at(i) : desc.at(i);
  };
  // Sessions and prefix protocols: the explored map enters the memory manager as it was built
  // (its regions, its loop links, no loop search).
  for (std::size_t v = 0; v < start; ++v) {
    (void)rm.add_keyframe(keyframe(v), explored_desc.at(v),
                          {.region = ex.clusterer->region_of(static_cast<ReplayId>(v))});
    for (const auto& nb : ex.graph->neighbors(static_cast<ReplayId>(v)))
      if (nb.kind == LinkKind::loop_closure && nb.id < static_cast<ReplayId>(v))
        (void)rm.add_loop_closure(nb.id, static_cast<ReplayId>(v));
    (void)rm.decide(std::nullopt, false);
    confirm_due_loads(rm);
  }
  if (start > 0 && prm.protocol == ReplayProtocol::sessions)
    (void)rm.flush_stm();  // the explored session ends: its STM enters WM
  if (prm.localization) {
    localize_sessions(rm, odo, tally, run, nodes, gt, start, desc, obs, truth, prm, snapshot, progress);
    run.nodes_added = rm.graph().size() - start;
    finish_run(run, tally);
    return run;
  }
  for (std::size_t v = start; v < nodes.size(); ++v) {
    const auto t0 = std::chrono::steady_clock::now();
    adapt_to_condition(rm.predictor(), nodes, v, start, desc.at(v));
    rm.predictor().set_step(v, truth[v]);
    const auto kf = rm.add_keyframe(keyframe(v), desc.at(v));
    book_top1(tally, kf.scores, truth[v]);
    const SearchResult best = search_and_decide(rm, desc, obs, nodes, v, gt, prm.accept, odo, tally, run);
    rehearsal_step(rm, row, v, descriptor, odo_pose, run);
    const auto t1 = std::chrono::steady_clock::now();
    tally.step_us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
    tally.wm(best.compared);
    if (v == snapshot) rm.for_each_candidate([&](ReplayId c) { run.wm_at_snapshot.push_back(c); });
    if (progress) progress(name, v + 1 - start, nodes.size() - start);
  }
  run.nodes_added = rm.graph().size() - start;
  finish_run(run, tally);
  return run;
}

}  // namespace detail

template <class Registry>
[[nodiscard]] std::vector<std::string> replay_policy_names(const Registry& registry) {
  auto out = memory::policy_names(registry);
  std::apply([&](const auto&... p) { (out.emplace_back(p.name), ...); }, detail::control_rows);
  return out;
}

/// The synthetic appearance of `nodes` (eval/appearance.hpp, seeded by prm.seed): pass 1
/// (exploration) and pass 2 (evaluation) with independent observation noise; training view k > 0
/// of a node is a view from a pose jittered by prm.view_jitter_m / view_jitter_deg.
[[nodiscard]] inline ReplayAppearance synthetic_appearance(const std::vector<GroundTruthNode>& nodes,
                                                           const ReplayParams& prm) {
  auto model = std::make_shared<const AppearanceModel>(prm.seed, prm.appearance);
  ReplayAppearance a;
  a.name = "synthetic";
  a.explore_descriptors = describe(*model, nodes, prm.seed, 1);
  a.explore_observations = observe(*model, nodes, prm.seed, 1, prm.accept.observation);
  a.evaluate_descriptors = describe(*model, nodes, prm.seed, 2);
  a.evaluate_observations = observe(*model, nodes, prm.seed, 2, prm.accept.observation);
  a.training_view = [model, nodes, seed = prm.seed, jm = prm.view_jitter_m, jd = prm.view_jitter_deg](
                        std::size_t i, std::size_t k, std::span<float> out) {
    HashStream s{observation_seed(seed, 3, i, k)};
    const Eigen::Vector2d jitter((2 * s.uniform() - 1) * jm, (2 * s.uniform() - 1) * jm);
    const double dh = (2 * s.uniform() - 1) * jd * std::numbers::pi / 180.0;
    model->descriptor(nodes[i].position + (k == 0 ? Eigen::Vector2d::Zero() : jitter),
                      nodes[i].heading + (k == 0 ? 0.0 : dh), static_cast<std::uint32_t>(nodes[i].session),
                      observation_seed(seed, 3, i, k + 1), out);
  };
  return a;
}

/// Makes the appearance of the replayed nodes (synthetic_appearance, object_appearance(...)).
using AppearanceSource =
    std::function<ReplayAppearance(const std::vector<GroundTruthNode>& nodes, const ReplayParams& prm)>;

namespace detail {

/// The predictor fitted on views of every explored node, each labelled with its final region; the
/// training fields of `res` (samples, seconds, the predictor's name and kept samples).
template <class Predictor>
Predictor train_on_exploration(ReplayResult& res, const ReplayAppearance& app, std::size_t explored,
                               const ReplayParams& prm, const ReplayProgress& progress) {
  predict::TrainingSet training;
  {
    std::vector<float> d(app.dimension());
    for (std::size_t i = 0; i < explored; ++i)
      for (std::size_t k = 0; k < prm.training_views; ++k) {
        app.training_view(i, k, d);
        training.add(d, res.region_of[i]);
      }
  }
  res.training_samples = training.size();
  Predictor predictor = replay_predictor<Predictor>(prm);
  const auto t0 = std::chrono::steady_clock::now();
  predictor.fit(training, [&](const predict::TrainingProgress& tp) {
    if (progress) progress("train", tp.epoch, tp.max_epochs);
  });
  res.training_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  res.predictor = predict::predictor_name<Predictor>("host");
  if constexpr (std::is_same_v<Predictor, predict::DefaultRegionPredictor>)
    res.model_samples = static_cast<std::size_t>(predictor.samples().rows());
  else if constexpr (std::is_same_v<Predictor, predict::SignBitsRegionPredictor>)
    res.model_samples = predictor.size();
  return predictor;
}

/// Truth of a node's region: its own exploration region, or (nodes after the exploration) that of
/// its nearest ground-truth match in the explored map; no_region when neither exists.
[[nodiscard]] inline std::vector<RegionId> region_truth(const ReplayResult& res, std::size_t explored) {
  const auto& nodes = res.nodes;
  const auto& gt = res.ground_truth;
  std::vector<RegionId> truth(nodes.size(), no_region);
  for (std::size_t v = 0; v < nodes.size(); ++v) {
    if (v < explored)
      truth[v] = res.region_of[v];
    else
      for (std::size_t m : gt.matches[v])
        if (m < explored) {
          truth[v] = res.region_of[m];
          break;
        }
  }
  return truth;
}

/// Top-1 of the smoothed prediction over the evaluated pass against `truth` (the model adapting
/// to each session's condition as the policies' runs do).
template <class Predictor>
[[nodiscard]] double evaluated_top1(const Predictor& predictor, const ReplayResult& res, const DescriptorTable& desc2,
                                    const std::vector<RegionId>& truth, double ema_alpha) {
  predict::EmaFilter ema(static_cast<float>(ema_alpha));
  std::size_t hit = 0, known = 0;
  Predictor adapted = predictor;
  for (std::size_t v = res.evaluated_from; v < res.nodes.size(); ++v) {
    adapt_to_condition(adapted, res.nodes, v, res.evaluated_from, desc2.at(v));
    const auto sc = ema.update(adapted.predict(desc2.at(v)));
    if (truth[v] != no_region && !sc.empty()) {
      ++known;
      hit += std::min_element(sc.begin(), sc.end(), more_likely)->region == truth[v];
    }
  }
  return known ? static_cast<double>(hit) / static_cast<double>(known) : 0.0;
}

}  // namespace detail

/// Replays `sessions` (file session ids, in order; empty = all) of `trajectory` with the
/// appearance `source` makes of its nodes. `Predictor`: see the header comment.
template <class Predictor = predict::DefaultRegionPredictor>
[[nodiscard]] ReplayResult replay(const io::Trajectory& trajectory, const std::vector<int>& sessions,
                                  const std::vector<std::string>& policies, const ReplayParams& prm,
                                  const AppearanceSource& source, const ReplayProgress& progress = {}) {
  prm.validate();
  detail::check_policy_names(policies);
  ReplayResult res;
  res.trajectory = trajectory.name;
  res.nodes = ground_truth_nodes(trajectory, sessions);
  if (res.nodes.empty()) throw invalid_argument("replay: trajectory '" + trajectory.name + "' has no node");
  const bool multi = prm.protocol == ReplayProtocol::sessions;
  const bool prefix = prm.protocol == ReplayProtocol::prefix;
  if (multi && (res.nodes.back().session == 0))
    throw invalid_argument("replay: the sessions protocol needs at least two sessions");
  if (prefix && res.nodes.back().session != 0)
    throw invalid_argument("replay: the prefix protocol replays one session");
  GroundTruthParams gtp = prm.ground_truth;
  gtp.earlier_sessions_only = multi;
  res.ground_truth = ground_truth_events(res.nodes, gtp);
  const auto& nodes = res.nodes;
  const auto& gt = res.ground_truth;
  if (prefix && (gt.events.empty() || gt.events.front().first == 0))
    throw invalid_argument("replay: the prefix protocol needs a ground-truth revisit after the first node");

  const ReplayAppearance app = source(nodes, prm);
  app.check(nodes.size());
  res.appearance = app.name;

  // Exploration.
  std::size_t explored = nodes.size();
  if (multi)
    explored = static_cast<std::size_t>(
        std::find_if(nodes.begin(), nodes.end(), [](const auto& n) { return n.session != 0; }) - nodes.begin());
  if (prefix) explored = gt.events.front().first;  // just before the first revisit
  auto ex = explore(nodes, explored, app.explore_descriptors, app.explore_observations, gt, prm.stm_size, prm.accept,
                    prm.scattering, [&](std::size_t d, std::size_t t) {
                      if (progress) progress("explore", d, t);
                    });
  res.explored = explored;
  res.evaluated_from = multi || prefix ? explored : 0;
  for (std::size_t i = 0; i < explored; ++i) res.region_of.push_back(ex.clusterer->region_of(static_cast<ReplayId>(i)));
  res.regions = ex.clusterer->region_count();

  Predictor predictor = detail::train_on_exploration<Predictor>(res, app, explored, prm, progress);
  // Evaluation pass.
  const auto& desc2 = app.evaluate_descriptors;
  const auto& obs2 = app.evaluate_observations;
  const std::vector<RegionId> truth = detail::region_truth(res, explored);
  res.exploration_top1 = detail::evaluated_top1(predictor, res, desc2, truth, prm.ema_alpha);
  const std::size_t snap = detail::snapshot_step(prm.snapshot_step, nodes.size(), gt);
  res.snapshot_step = snap;
  for (const auto& name : policies)
    detail::with_replay_policy(name, prm.budget, [&](auto policy, const detail::ReplayRow& row) {
      res.policies.push_back(detail::run_policy(name, std::move(policy), row, nodes, gt, ex, prm,
                                                app.explore_descriptors, desc2, obs2, truth, predictor, snap,
                                                progress));
    });
  detail::share_of_unbounded(res.policies);
  return res;
}

/// Replays `sessions` (file session ids, in order; empty = all) of `trajectory` with the
/// synthetic appearance model.
template <class Predictor = predict::DefaultRegionPredictor>
[[nodiscard]] ReplayResult replay(const io::Trajectory& trajectory, const std::vector<int>& sessions,
                                  const std::vector<std::string>& policies, const ReplayParams& prm,
                                  const ReplayProgress& progress = {}) {
  return replay<Predictor>(trajectory, sessions, policies, prm, AppearanceSource(synthetic_appearance), progress);
}

}  // namespace eval
REGIONMEM_END_NAMESPACE
