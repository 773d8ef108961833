// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the GardensPoint relocalisation replay (`regionmem-replay --gardens-point D --session
// day_right|night_right --protocol sessions`, docs/evaluation.md "Real appearance"): real image
// descriptors (MobileNetV1 embeddings) of three walks of one route, the memory policies of the
// synthetic replays, loop search by cosine similarity over the WM candidates.
//
// Protocol. Session 1 = the map walk (day_left, M images): one node per image at its route
// position, odometry links along the walk, regions from the scattering clusterer on the route
// positions (as regionmem-region-accuracy makes them), the predictor trained on (map descriptor,
// region). The memory manager takes the map in node by node (its regions, no loop search), STM is
// flushed at the session end, and WM is set to the map's last N nodes (unbounded memory keeps them
// all). Session 2 = the walk
// (day_right or night_right, W images) runs against it: each image is a keyframe (odometry link to
// the previous one), predicted + smoothed, compared by cosine with the WM candidates of the map
// (the walk's own nodes enter WM like any node but are not compared: the host relocalises against
// its prior map, as RTAB-Map's localization mode does); the best candidate is the highest
// hypothesis; it is accepted as a loop closure when its similarity reaches
// `similarity_threshold`. GardensPoint has no geometry to verify (images only, no depth, no
// calibration): acceptance is the similarity alone, and a false accept becomes a loop link.
// Ground truth (scoring only): walk image i matches map images i - match_window .. i + match_window.
//
// The policies see odometry poses: dead reckoning of the route positions (gp_pos.csv, normalised,
// scaled by `metres_per_unit` — an assumption, the file is not metric) with eval::Odometry's drift,
// each session starting in its own odometry frame at the origin (both walks start at the same
// place, as the market sessions do); an accepted closure re-anchors it.
//
// Localization mode (`localization`, `--localization`): the walk adds no node. Each walk image
// is one RegionMemory::localize() query against the map — its prediction smoothed, the memory step
// on an anchor (the previous image's best candidate, its hypothesis feedback; the first image: the
// map node nearest its odometry pose) — then searched over the candidates the step leaves; an
// accepted match re-anchors the odometry but adds no link. nodes_added counts the nodes the
// walk added to the map (0 in this mode).
//
// Headline (threshold-free): per policy, on how many walk images the best WM candidate is a true
// match (`wm_top1_true`); next to it the correct / false accepts at the threshold.
//
// Failure modes: invalid_argument for impossible parameters, empty or mismatched inputs (sizes,
// dimensions), an unknown policy name; non_finite_value for a non-finite descriptor or position.
// Determinism: a function of the inputs and the seed. Thread-safety: no shared state.
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numbers>
#include <optional>
#include <span>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/eval/replay.hpp"
#include "regionmem/predict/predict.hpp"
#include "regionmem/region_memory.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

/// The predictor the GardensPoint replay trains on the map walk by default: the shipped default
/// (predict/adaptive.hpp; a fixed budget of 1024 samples, which GardensPoint's 200-image map does not
/// reach, so here it keeps every map image), observing each walk image before predicting it
/// (unlabelled adaptation to the walk's condition, a new condition at the walk's start).
/// replay_gardens_point<predict::MlpRegionPredictor> runs the paper's head instead.
using GardensPointPredictor = predict::DefaultRegionPredictor;

struct GardensPointParams {
  std::size_t wm_size = 20;  ///< N
  std::size_t stm_size = 10;
  std::uint64_t seed = 1;  ///< predictor training and odometry noise
  /// Cosine similarity (L2-normalised embeddings) at which the best candidate is accepted. Chosen
  /// on day_right images 0-99 with unbounded memory (docs/evaluation.md).
  double similarity_threshold = 0.80;
  std::size_t match_window = 2;    ///< walk image i matches map images i ± match_window
  double metres_per_unit = 100.0;  ///< scale of the normalised route positions (an assumption)
  /// Regions: the scattering clusterer on the normalised route positions, no radius bound (as
  /// regionmem-region-accuracy).
  clustering::ScatteringParams scattering = [] {
    clustering::ScatteringParams p;
    p.radius_upper_bound = std::numeric_limits<double>::infinity();
    return p;
  }();
  predict::MlpConfig mlp{};  ///< the paper's head (docs/prediction.md); seed set from `seed`
  double ema_alpha = 0.9;
  double odometry_heading_noise = 0.002;  ///< rad per sqrt(metre)
  double odometry_scale_noise = 0.01;     ///< relative, per step
  ReplayBudget budget{};                  ///< the step's load budget, the controls' settings (replay.hpp)
  bool localization = false;              ///< the walk in localization mode (see the file comment)

  void validate() const {
    if (wm_size == 0) throw invalid_argument("GardensPointParams: wm_size must be >= 1");
    if (!(similarity_threshold >= -1) || !(similarity_threshold <= 1))
      throw invalid_argument("GardensPointParams: similarity_threshold must be in [-1, 1], got " +
                             std::to_string(similarity_threshold));
    if (!(metres_per_unit > 0) || !std::isfinite(metres_per_unit))
      throw invalid_argument("GardensPointParams: metres_per_unit must be finite and > 0");
    if (!(ema_alpha > 0) || !(ema_alpha <= 1))
      throw invalid_argument("GardensPointParams: ema_alpha must be in (0, 1], got " + std::to_string(ema_alpha));
    if (!(odometry_heading_noise >= 0) || !(odometry_scale_noise >= 0) || !std::isfinite(odometry_heading_noise) ||
        !std::isfinite(odometry_scale_noise))
      throw invalid_argument("GardensPointParams: odometry noise must be finite and >= 0");
    scattering.validate();
  }
};

/// What happened at one walk image, for one policy.
struct GardensPointImage {
  double best_similarity = -2;  ///< of the best WM candidate (-2: no candidate)
  std::int64_t best = -1;       ///< map / walk node of the best candidate (-1: none)
  bool best_true = false;       ///< the best candidate is a true match
  bool match_in_wm = false;     ///< some true match was a candidate
  bool accepted = false;        ///< the best candidate was accepted as a loop closure
};

struct GardensPointRun {
  PolicyRun run;                 ///< the synthetic replays' fields (one event: the whole walk)
  std::size_t wm_top1_true = 0;  ///< walk images whose best WM candidate is a true match
  std::size_t nodes_added = 0;   ///< nodes the walk added to the map (0 in localization mode)
  std::vector<GardensPointImage> images;
};

struct GardensPointResult {
  std::string session;  ///< name of the walk
  std::size_t map_images = 0, walk_images = 0, regions = 0;
  std::size_t training_samples = 0;
  double training_seconds = 0;
  double predictor_top1 = 0;           ///< smoothed prediction on the walk (truth: region of map image i)
  std::vector<RegionId> region_of;     ///< per map image
  std::vector<Eigen::Vector2d> route;  ///< map image positions (metres)
  std::vector<GardensPointRun> policies;
};

namespace detail {

/// Unit copies of a descriptor set (throws non_finite_value / invalid_argument for a bad row).
/// The predictor sees the raw rows (its standardisation was fitted on them); the search the unit ones.
[[nodiscard]] inline DescriptorTable unit_table(const std::vector<std::vector<float>>& rows, std::size_t dim,
                                                const char* what) {
  DescriptorTable t;
  t.dim = dim;
  t.data.reserve(rows.size() * dim);
  for (std::size_t i = 0; i < rows.size(); ++i) {
    if (rows[i].size() != dim)
      throw invalid_argument(std::string("replay_gardens_point: ") + what + " descriptor " + std::to_string(i) +
                             " has " + std::to_string(rows[i].size()) + " values, expected " + std::to_string(dim));
    double n2 = 0;
    for (float x : rows[i]) {
      if (!std::isfinite(x))
        throw non_finite_value(std::string("replay_gardens_point: ") + what + " descriptor " + std::to_string(i) +
                               " is not finite");
      n2 += static_cast<double>(x) * x;
    }
    const double n = std::sqrt(n2);
    for (float x : rows[i]) t.data.push_back(n > 0 ? static_cast<float>(x / n) : 0.0f);
  }
  return t;
}

/// A fitted predictor of type P for the map's training set.
template <class P>
[[nodiscard]] P gardens_point_predictor(const GardensPointParams& prm) {
  if constexpr (std::is_same_v<P, predict::MlpRegionPredictor>) {
    predict::MlpConfig mc = prm.mlp;
    mc.seed = prm.seed;
    return P(mc);
  } else {
    return P{};
  }
}

/// Scores walk image v against the candidates for_each visits (for_each(f) calls f(c) once per
/// candidate): the most similar one by descriptor, the ground-truth bookkeeping, and acceptance by
/// the similarity threshold alone (no geometry to verify). Returns the image and the comparisons made.
template <class ForEach>
std::pair<GardensPointImage, std::size_t> score_image(ForEach&& for_each, Tally& tally, const GroundTruth& gt,
                                                      std::size_t v, const DescriptorTable& desc,
                                                      double similarity_threshold) {
  GardensPointImage img;
  SearchResult best;
  for_each([&](ReplayId c) {
    best.consider(c, dot(desc.at(v), desc.at(static_cast<std::size_t>(c))));
    tally.candidate(gt, v, static_cast<std::size_t>(c));
    img.match_in_wm = img.match_in_wm || gt.is_match(v, static_cast<std::size_t>(c));
  });
  tally.candidates_compared += best.compared;
  img.best = best.best;
  img.best_similarity = best.similarity;
  img.best_true = best.best >= 0 && gt.is_match(v, static_cast<std::size_t>(best.best));
  img.accepted = best.best >= 0 && best.similarity >= similarity_threshold;
  return {img, best.compared};
}

/// Localization mode: walk images map_count.. as localize() queries (see the file comment).
template <class RM>
void localize_walk(RM& rm, Odometry& odo, Tally& tally, GardensPointRun& out, const std::vector<GroundTruthNode>& nodes,
                   const GroundTruth& gt, std::size_t map_count, const DescriptorTable& raw,
                   const DescriptorTable& desc, const std::vector<RegionId>& truth, const GardensPointParams& prm,
                   const ReplayProgress& progress) {
  std::optional<ReplayId> feedback;
  for (std::size_t v = map_count; v < nodes.size(); ++v) {
    const auto t0 = std::chrono::steady_clock::now();
    adapt_to_condition(rm.predictor(), nodes, v, map_count, raw.at(v));
    rm.predictor().set_step(v, truth[v]);
    const Eigen::Vector2d pose = odo.advance(nodes, v).first;
    const auto loc = rm.localize(raw.at(v), feedback ? std::nullopt : std::optional<Eigen::Vector2d>(pose), feedback);
    book_top1(tally, loc.scores, truth[v]);
    const auto [img, compared] = score_image(
        [&](auto&& f) {
          for (ReplayId c : loc.candidates) f(c);
        },
        tally, gt, v, desc, prm.similarity_threshold);
    out.wm_top1_true += img.best_true;
    if (img.accepted) {
      const auto h = static_cast<std::size_t>(img.best);
      odo.reanchor(rm.graph().node(img.best).position);
      tally.accepted(gt, v, h, (nodes[v].position - nodes[h].position).norm());
      out.run.closures.emplace_back(static_cast<ReplayId>(v), img.best);
    }
    feedback = img.best >= 0 ? std::optional<ReplayId>(img.best) : std::nullopt;
    tally.loaded(loc.decision.retrieved.size());
    tally.step_us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
    tally.wm(compared);
    out.images.push_back(img);
    if (progress) progress(out.run.name, v + 1 - map_count, nodes.size() - map_count);
  }
  out.nodes_added = rm.graph().size() - map_count;
}

template <class Predictor, class Policy>
GardensPointRun run_gardens_point_policy(const std::string& name, Policy policy, const ReplayRow& row,
                                         const std::vector<GroundTruthNode>& nodes, const GroundTruth& gt,
                                         std::size_t map_count, const DescriptorTable& raw, const DescriptorTable& desc,
                                         const std::vector<RegionId>& region_of, const std::vector<RegionId>& truth,
                                         const Predictor& predictor, const GardensPointParams& prm,
                                         const ReplayProgress& progress) {
  RegionMemoryParams rp;
  rp.memory = row_memory(prm.wm_size, prm.stm_size, row);
  rp.ema_alpha = static_cast<float>(prm.ema_alpha);
  rp.labelling = RegionLabelling::prediction;
  RegionMemory<PoseNode2d, RowPredictor<Predictor>, Policy> rm(
      rp, RowPredictor<Predictor>(predictor, row.scores, row.control_seed), std::move(policy));
  Odometry odo(prm.seed, prm.odometry_heading_noise, prm.odometry_scale_noise);
  std::vector<OdometryPose> odo_pose(nodes.size());  // dead-reckoned, for the rehearsal's movement test
  Tally tally(gt.events.size());
  GardensPointRun out;
  out.run.name = name;
  out.run.max_loads = row.max_loads;
  // Session 1: the map as it was built (its regions; no loop search), then WM = its last N nodes.
  for (std::size_t v = 0; v < map_count; ++v) {
    (void)rm.add_keyframe(odometry_keyframe(rm, odo, nodes, v), raw.at(v), {.region = region_of[v]});
    (void)rm.decide(std::nullopt, false);
    confirm_due_loads(rm);
  }
  (void)rm.flush_stm();
  if (name != memory::policy_name<memory::UnboundedPolicy>()) {  // unbounded memory keeps every map node: the ceiling
    std::vector<ReplayId> last;
    for (std::size_t v = map_count > prm.wm_size ? map_count - prm.wm_size : 0; v < map_count; ++v)
      last.push_back(static_cast<ReplayId>(v));
    rm.set_working_memory(last);
  }
  if (prm.localization) {
    localize_walk(rm, odo, tally, out, nodes, gt, map_count, raw, desc, truth, prm, progress);
    finish_run(out.run, tally);
    return out;
  }
  for (std::size_t v = map_count; v < nodes.size(); ++v) {
    const auto t0 = std::chrono::steady_clock::now();
    adapt_to_condition(rm.predictor(), nodes, v, map_count, raw.at(v));  // the walk: a new condition
    rm.predictor().set_step(v, truth[v]);
    const auto kf = rm.add_keyframe(odometry_keyframe(rm, odo, nodes, v), raw.at(v));
    odo_pose[v] = odo.dead_reckoned();
    book_top1(tally, kf.scores, truth[v]);
    const auto [img, compared] = score_image(
        [&](auto&& f) {
          rm.for_each_candidate([&](ReplayId c) {
            if (static_cast<std::size_t>(c) < map_count) f(c);  // not the walk's own nodes
          });
        },
        tally, gt, v, desc, prm.similarity_threshold);
    out.wm_top1_true += img.best_true;
    if (img.accepted) {
      (void)rm.add_loop_closure(img.best, static_cast<ReplayId>(v));
      const auto h = static_cast<std::size_t>(img.best);
      odo.reanchor(rm.graph().node(img.best).position);
      tally.accepted(gt, v, h, (nodes[v].position - nodes[h].position).norm());
      out.run.closures.emplace_back(static_cast<ReplayId>(v), img.best);
    }
    const auto d = rm.decide(img.best >= 0 ? std::optional<ReplayId>(img.best) : std::nullopt, img.accepted);
    confirm_due_loads(rm);
    tally.loaded(d.retrieved.size());
    rehearsal_step(
        rm, row, v, [&](ReplayId id) { return desc.at(static_cast<std::size_t>(id)); }, odo_pose, out.run);
    tally.step_us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
    tally.wm(compared);
    out.images.push_back(img);
    if (progress) progress(name, v + 1 - map_count, nodes.size() - map_count);
  }
  out.nodes_added = rm.graph().live_count() - map_count;
  finish_run(out.run, tally);
  return out;
}

}  // namespace detail

/// The GardensPoint sessions replay (see the file comment). `map` / `walk`: one descriptor per
/// image (same dimension); `route`: the normalised position of image i (map and walk alike).
/// The rows of the GardensPoint replay when none are named: the outdoor default plus the position
/// rule (proximity), which GardensPoint's normalised route positions make meaningful.
[[nodiscard]] inline std::vector<std::string> default_gardens_point_policies() {
  auto p = default_replay_policies();
  p.insert(p.begin() + 1, std::string(memory::policy_name<memory::ProximityPolicy>()));
  return p;
}

namespace detail {

/// invalid_argument / non_finite_value for inputs replay_gardens_point cannot replay.
inline void check_gardens_point_input(const std::vector<std::vector<float>>& map,
                                      const std::vector<std::vector<float>>& walk,
                                      const std::vector<Eigen::Vector2d>& route) {
  if (map.empty() || walk.empty()) throw invalid_argument("replay_gardens_point: no map or no walk image");
  if (route.size() != map.size())
    throw invalid_argument("replay_gardens_point: " + std::to_string(route.size()) + " route positions for " +
                           std::to_string(map.size()) + " map images");
  if (walk.size() > map.size())
    throw invalid_argument("replay_gardens_point: the walk has " + std::to_string(walk.size()) +
                           " images, more than the map's " + std::to_string(map.size()));
  for (std::size_t i = 0; i < route.size(); ++i)
    if (!route[i].allFinite())
      throw non_finite_value("replay_gardens_point: route position " + std::to_string(i) + " is not finite");
}

/// The nodes: the map walk (session 0) then the walk (session 1, its first `w` images), at 1 Hz,
/// heading along the route.
[[nodiscard]] inline std::vector<GroundTruthNode> gardens_point_nodes(const std::vector<Eigen::Vector2d>& route,
                                                                      std::size_t w, double metres_per_unit) {
  const std::size_t m = route.size();
  std::vector<GroundTruthNode> nodes;
  nodes.reserve(m + w);
  auto heading_at = [&](std::size_t i) {
    const std::size_t a = i + 1 < m ? i : i - 1, b = a + 1;
    const Eigen::Vector2d d = route[b] - route[a];
    return std::atan2(d.y(), d.x());
  };
  for (int s = 0; s < 2; ++s)
    for (std::size_t i = 0; i < (s == 0 ? m : w); ++i)
      nodes.push_back(
          GroundTruthNode{route[i] * metres_per_unit, m > 1 ? heading_at(i) : 0.0, static_cast<double>(i), s});
  return nodes;
}

/// Ground truth: walk image i matches map images i ± window (nearest first); one event.
[[nodiscard]] inline GroundTruth gardens_point_truth(std::size_t m, std::size_t w, std::size_t window) {
  GroundTruth gt;
  gt.matches.resize(m + w);
  gt.event_of.assign(m + w, GroundTruth::no_event);
  for (std::size_t i = 0; i < w; ++i) {
    auto& mt = gt.matches[m + i];
    mt.push_back(i);
    for (std::size_t k = 1; k <= window; ++k) {
      if (i >= k) mt.push_back(i - k);
      if (i + k < m) mt.push_back(i + k);
    }
    gt.event_of[m + i] = 0;
  }
  gt.events.push_back(LoopEvent{m, m + w - 1, w, 1});
  return gt;
}

/// Regions of the map: the clusterer on the normalised route, each image linked to the previous
/// (res.region_of, res.regions).
inline void cluster_route(const std::vector<Eigen::Vector2d>& route, const clustering::ScatteringParams& scattering,
                          GardensPointResult& res) {
  using Node = PointNode<Eigen::Vector2d>;
  MapGraph<Node> g;
  clustering::ScatteringClusterer<MapGraph<Node>, Euclidean> c(g, scattering);
  const std::size_t m = route.size();
  for (std::size_t i = 0; i < m; ++i) {
    g.add_node(Node{static_cast<std::int64_t>(i), route[i]});
    if (i > 0) g.add_link(static_cast<std::int64_t>(i - 1), static_cast<std::int64_t>(i), LinkKind::odometry);
    c.add_node(static_cast<std::int64_t>(i));
  }
  for (std::size_t i = 0; i < m; ++i) res.region_of.push_back(c.region_of(static_cast<std::int64_t>(i)));
  res.regions = c.region_count();
}

}  // namespace detail

/// `policies`: names from replay_policy_names(). `Predictor`: see GardensPointPredictor.
template <class Predictor = GardensPointPredictor>
[[nodiscard]] GardensPointResult replay_gardens_point(
    const std::vector<std::vector<float>>& map, const std::vector<std::vector<float>>& walk,
    const std::vector<Eigen::Vector2d>& route, const std::string& session_name,
    const std::vector<std::string>& policies, const GardensPointParams& prm, const ReplayProgress& progress = {}) {
  prm.validate();
  detail::check_policy_names(policies);
  detail::check_gardens_point_input(map, walk, route);
  const std::size_t m = map.size(), w = walk.size(), dim = map.front().size();
  if (dim == 0) throw invalid_argument("replay_gardens_point: descriptors have no value");

  GardensPointResult res;
  res.session = session_name;
  res.map_images = m;
  res.walk_images = w;

  const std::vector<GroundTruthNode> nodes = detail::gardens_point_nodes(route, w, prm.metres_per_unit);
  for (std::size_t i = 0; i < m; ++i) res.route.push_back(nodes[i].position);

  const GroundTruth gt = detail::gardens_point_truth(m, w, prm.match_window);
  detail::cluster_route(route, prm.scattering, res);
  std::vector<RegionId> truth(m + w, no_region);
  for (std::size_t i = 0; i < m; ++i) truth[i] = res.region_of[i];
  for (std::size_t i = 0; i < w; ++i) truth[m + i] = res.region_of[i];

  // Descriptors: unit copies (cosine = dot); the predictor sees the raw map descriptors.
  std::vector<std::vector<float>> all;
  all.reserve(m + w);
  all.insert(all.end(), map.begin(), map.end());
  all.insert(all.end(), walk.begin(), walk.end());
  const DescriptorTable desc = detail::unit_table(all, dim, "image");
  DescriptorTable raw;
  raw.dim = dim;
  raw.data.reserve(all.size() * dim);
  for (const auto& row : all) raw.data.insert(raw.data.end(), row.begin(), row.end());
  predict::TrainingSet training;
  for (std::size_t i = 0; i < m; ++i) training.add(map[i], res.region_of[i]);
  res.training_samples = training.size();
  Predictor predictor = detail::gardens_point_predictor<Predictor>(prm);
  const auto t0 = std::chrono::steady_clock::now();
  predictor.fit(training, [&](const predict::TrainingProgress& tp) {
    if (progress) progress("train", tp.epoch, tp.max_epochs);
  });
  res.training_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  {
    predict::EmaFilter ema(static_cast<float>(prm.ema_alpha));
    std::size_t hit = 0;
    Predictor adapted = predictor;
    for (std::size_t i = 0; i < w; ++i) {
      detail::adapt_to_condition(adapted, nodes, m + i, m, walk[i]);
      const auto sc = ema.update(adapted.predict(walk[i]));
      hit += !sc.empty() && std::min_element(sc.begin(), sc.end(), more_likely)->region == res.region_of[i];
    }
    res.predictor_top1 = static_cast<double>(hit) / static_cast<double>(w);
  }
  for (const auto& name : policies)
    detail::with_replay_policy(name, prm.budget, [&](auto policy, const detail::ReplayRow& row) {
      res.policies.push_back(detail::run_gardens_point_policy(name, std::move(policy), row, nodes, gt, m, raw, desc,
                                                              res.region_of, truth, predictor, prm, progress));
    });
  std::vector<PolicyRun> runs;
  for (const auto& p : res.policies) runs.push_back(p.run);
  detail::share_of_unbounded(runs);
  for (std::size_t k = 0; k < runs.size(); ++k)
    res.policies[k].run.closure_share_of_unbounded = runs[k].closure_share_of_unbounded;
  return res;
}

}  // namespace eval
REGIONMEM_END_NAMESPACE
