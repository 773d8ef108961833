// SPDX-License-Identifier: BSD-3-Clause
// regionmem-mrpt-graphslam: regionmem inside a real laser graph-SLAM built from MRPT 2.5 parts
// (docs/hosts.md). Read top to bottom as an integration guide. Per laser scan of an MRPT rawlog:
//
//   0. odometry decides keyframes: a new node when the robot moved >= 0.5 m or turned >= 15°
//      since the last keyframe (every scan is remembered as (keyframe, odometry offset) so that
//      the trajectory can be evaluated at any scan);
//   1. the keyframe's scan -> mrpt::maps::CSimplePointsMap; mrpt::slam::CICP against the
//      previous keyframe from the odometry guess gives the odometry edge of the MRPT pose graph
//      (mrpt::graphs::CNetworkOfPoses2DInf); its pose = previous (optimised) pose ⊕ edge;
//   2. the host's rotation-invariant descriptor (scan_descriptor.hpp) and rm.add_keyframe()
//      (regionmem: graph, regions, the continual model's smoothed prediction);
//   3. loop search over rm.for_each_candidate() ONLY (the working memory): candidates at least
//      --min-gap keyframes older, ranked by descriptor similarity; the best --verify are aligned
//      by ICP from three guesses (the map's relative estimate and the two moment alignments of
//      the descriptor); one is accepted when (a) ICP goodness >= --goodness (the fraction of the
//      new scan's points within 15 cm of the old scan's at the ICP result), (b) the match is not
//      ambiguous (shifting the result by 0.5 m in x or y, or turning it by 5°, keeps < 85 % of the
//      inliers: corridors are rejected) and (c) the consistency check passes: the ICP result
//      differs from the map's current relative estimate by at most --consistency-m (1 m) +
//      --consistency-frac (2 %) of the odometry path between the two keyframes in translation and
//      10° + 0.2°/m in rotation (the drift the optimised graph may still hold);
//   4. on acceptance: the loop edge, rm.add_loop_closure(), optimize_graph_spa_levmarq over the
//      whole graph, and the optimised poses back to regionmem with rm.update_poses() (the
//      policies that look at poses, e.g. RTAB-Map's local retrieval, see optimised poses): only
//      the poses that moved by more than --pose-tolerance-m (1 mm) or --pose-tolerance-deg
//      (0.01°) from the pose regionmem holds: 50x and 100x below the σ the host gives every edge
//      (5 cm, 1°), and regionmem uses positions at the scale of metres (keyframes 0.5 m apart,
//      RTAB-Map's 10 m local radius, R_ub 40 m). regionmem's poses stay within the tolerance of
//      the optimiser's; the parts of the map a closure barely moves cost nothing;
//   5. rm.decide(highest hypothesis, accepted): the memory step (what the host would load from
//      and park in its database; the scans of LTM nodes are never searched);
//   6. the continual region model learns node (k − 10) with its current region; refresh() every
//      10 keyframes.
//
// Policies: region (RegionPolicy, paper Algorithm 1), rtabmap (the faithful RtabmapPolicy),
// unbounded (every node older than the STM is a candidate), none (no loop search: the ICP chain
// alone) and odometry (the raw wheel odometry: no ICP, no search; for the relations metric).
// The region predictor is predict::ContinualRegionPredictor (the facade forwards every region
// change to it): it learns on-line from the map as it grows, with no exploration pass and no
// offline fit; the shipped DefaultRegionPredictor would need a periodic fit() over a training set.
//
// Thresholds (--goodness 0.80, --min-gap 30, --verify 3, the ambiguity test, the consistency
// bound) were chosen on Intel (development data) with --policy unbounded only, by looking at the
// optimised map (with 5 % instead of 2 % and without the ambiguity test, corridor aliasing bent
// it); ACES is run with the same values. Field of view: the Radish rawlogs say 90°; the host sets
// 180° (Options::fov_deg), which the CARMEN scans are (with 90° ICP finds half of each rotation).
//
// Storage: the host keeps every keyframe's scan in RAM (for the map picture); the loop search
// touches only the WM candidates' scans, as a host with an LTM database would.
//
// Usage: regionmem-mrpt-graphslam --rawlog FILE --policy P [--capacity N] [--stm 10]
//          [--max-scans K] [--reference UNBOUNDED.json] [--clf aces.clf --relations aces.relations]
//          [--out REPORT.json] [--svg MAP.svg] [--map MAP.json] [--goodness G] [--min-gap G]
//          [--verify K] [--consistency-m 1] [--consistency-frac 0.02] [--pose-tolerance-m 0.001]
//          [--pose-tolerance-deg 0.01]
// Output: the JSON report on stdout (and --out); progress on stderr; --map writes the optimised
// map's geometry (regionmem.mrpt_map/1: occupied 10 cm cells, keyframe trajectory) for
// regionmem-mrpt-picture, which draws several runs side by side (scripts/demo.sh).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <deque>
#include <fstream>
#include <iostream>
#include <map>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <mrpt/graphs/CNetworkOfPoses.h>
#include <mrpt/graphslam/levmarq.h>
#include <mrpt/maps/CSimplePointsMap.h>
#include <mrpt/obs/CObservation2DRangeScan.h>
#include <mrpt/obs/CObservationOdometry.h>
#include <mrpt/obs/CRawlog.h>
#include <mrpt/poses/CPose2D.h>
#include <mrpt/poses/CPosePDFGaussian.h>
#include <mrpt/poses/CPosePDFGaussianInf.h>
#include <mrpt/slam/CICP.h>
#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "policy_style.hpp"
#include "regionmem/io/svg.hpp"
#include "regionmem/memory/registry.hpp"
#include "regionmem/predict/continual.hpp"
#include "regionmem/region_memory.hpp"
#include "scan_descriptor.hpp"

using namespace regionmem;
using mrpt::poses::CPose2D;
using Id = std::int64_t;
using Model = predict::ContinualRegionPredictor<Id>;
using Json = nlohmann::json;

namespace {

using clock_type = std::chrono::steady_clock;
double us_since(clock_type::time_point t0) {
  return std::chrono::duration<double, std::micro>(clock_type::now() - t0).count();
}
double wrap(double a) { return std::remainder(a, 2 * std::numbers::pi); }
double deg(double r) { return r * 180.0 / std::numbers::pi; }

struct Options {
  std::string rawlog, policy, reference, clf, relations, out, svg, map;
  std::size_t capacity = 50, stm = 10, max_scans = 0, min_gap = 30, verify = 3;
  double goodness = 0.80;
  double fov_deg = 180.0;
  double consistency_m = 1.0, consistency_frac = 0.02;
  double pose_tol_m = 0.001, pose_tol_deg = 0.01;  ///< hand-back tolerance (step 4)
  double kf_dist = 0.5, kf_angle = 15.0 * std::numbers::pi / 180.0;
};

/// One laser scan of the log: where it sits relative to its keyframe.
struct ScanRef {
  Id keyframe;
  CPose2D offset;  ///< odometry from the keyframe's scan to this scan
};

struct Keyframe {
  CPose2D odometry;  ///< raw wheel odometry at the scan
  mrpt::maps::CSimplePointsMap points;
  std::vector<mrpt_host::Point2> pts;
  std::vector<float> descriptor;
  double path = 0;  ///< odometry path length from the first keyframe (m)
};

struct Closure {
  Id a, b;  ///< a older
  double goodness;
};

/// Fixed information of every edge: σ = 5 cm, 5 cm, 1° (ICP's own covariance is not used).
mrpt::math::CMatrixDouble33 edge_information() {
  mrpt::math::CMatrixDouble33 inf;
  inf.setZero();
  inf(0, 0) = inf(1, 1) = 1.0 / (0.05 * 0.05);
  const double s = 1.0 * std::numbers::pi / 180.0;
  inf(2, 2) = 1.0 / (s * s);
  return inf;
}

struct IcpResult {
  CPose2D pose;
  double goodness = 0;
};

/// The fraction of b's points (every other one) that land within `inlier_m` of a point of a when
/// b is placed at `p` in a's frame.
double inlier_ratio(const mrpt::maps::CSimplePointsMap& a, const mrpt::maps::CSimplePointsMap& b, const CPose2D& p,
                    double inlier_m = 0.15) {
  std::size_t in = 0, n = 0;
  const double c = std::cos(p.phi()), s = std::sin(p.phi());
  const auto r2 = static_cast<float>(inlier_m * inlier_m);
  for (std::size_t i = 0; i < b.size(); i += 2) {
    float x, y, z;
    b.getPoint(i, x, y, z);
    const auto qx = static_cast<float>(p.x() + c * x - s * y), qy = static_cast<float>(p.y() + s * x + c * y);
    in += a.kdTreeClosestPoint2DsqrError(qx, qy) <= r2;
    ++n;
  }
  return n ? static_cast<double>(in) / static_cast<double>(n) : 0.0;
}

/// ICP of b against a from `guess`; goodness = inlier_ratio at the result (CICP's own goodness
/// counts correspondences at its coarse thresholds and is high for wrong alignments too).
IcpResult icp(mrpt::slam::CICP& matcher, const mrpt::maps::CSimplePointsMap& a, const mrpt::maps::CSimplePointsMap& b,
              const CPose2D& guess) {
  mrpt::slam::CICP::TReturnInfo info;
  const CPose2D p = matcher.Align(&a, &b, guess, info)->getMeanVal();
  return {p, inlier_ratio(a, b, p)};
}

/// A corridor-like alignment: shifting b by 0.5 m (in x or y of a's frame) or turning it by 5°
/// keeps at least 85 % of the inliers, so the match does not fix the pose along that direction.
bool ambiguous(const mrpt::maps::CSimplePointsMap& a, const mrpt::maps::CSimplePointsMap& b, const IcpResult& r) {
  const double rad = 5.0 * std::numbers::pi / 180.0;
  for (const auto& d : {CPose2D(0.5, 0, 0), CPose2D(-0.5, 0, 0), CPose2D(0, 0.5, 0), CPose2D(0, -0.5, 0),
                        CPose2D(0, 0, rad), CPose2D(0, 0, -rad)}) {
    const CPose2D moved(r.pose.x() + d.x(), r.pose.y() + d.y(), r.pose.phi() + d.phi());
    if (inlier_ratio(a, b, moved) >= 0.85 * r.goodness) return true;
  }
  return false;
}

struct Timing {
  double regionmem = 0, ranking = 0, icp_odometry = 0, icp_verify = 0, optimise = 0, descriptor = 0;
  double update_poses = 0;  ///< the rm.update_poses() calls alone (part of regionmem)
  std::size_t keyframes = 0, icp_runs = 0, optimisations = 0, compared = 0, poses_passed = 0;
};

/// The ACES relations: scan k of the rawlog = FLASER line k of the CARMEN log.
std::vector<double> flaser_times(const std::string& clf) {
  std::ifstream f(clf);
  if (!f) throw std::runtime_error("cannot open '" + clf + "'");
  std::vector<double> t;
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("FLASER ", 0) != 0) continue;
    std::istringstream s(line);
    std::string tag;
    std::size_t n = 0;
    s >> tag >> n;
    double v = 0;
    for (std::size_t i = 0; i < n + 6; ++i) s >> v;
    double ipc = 0;
    if (!(s >> ipc)) throw std::runtime_error("malformed FLASER line in '" + clf + "'");
    t.push_back(ipc);
  }
  return t;
}

struct Relation {
  double t1, t2, x, y, yaw;
};
std::vector<Relation> read_relations(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error("cannot open '" + path + "'");
  std::vector<Relation> r;
  std::string line;
  while (std::getline(f, line)) {
    if (line.empty()) continue;
    std::istringstream s(line);
    Relation q{};
    double z, roll, pitch;
    if (!(s >> q.t1 >> q.t2 >> q.x >> q.y >> z >> roll >> pitch >> q.yaw))
      throw std::runtime_error("malformed relation line in '" + path + "': " + line);
    r.push_back(q);
  }
  return r;
}

/// Kümmerle et al. 2009: for every relation, e = δ*⁻¹ ⊕ (x1⁻¹ ⊕ x2); |trans(e)|, |rot(e)|.
Json relations_metric(const std::vector<CPose2D>& scan_pose, const std::vector<double>& times,
                      const std::vector<Relation>& rel) {
  std::map<long long, std::size_t> by_time;  // times in microseconds
  for (std::size_t k = 0; k < times.size() && k < scan_pose.size(); ++k) by_time[std::llround(times[k] * 1e6)] = k;
  auto find = [&](double t) -> std::optional<std::size_t> {
    const auto it = by_time.find(std::llround(t * 1e6));
    if (it == by_time.end()) return std::nullopt;
    return it->second;
  };
  std::vector<double> et, er;
  std::size_t missing = 0;
  for (const auto& q : rel) {
    const auto i = find(q.t1), j = find(q.t2);
    if (!i || !j) {
      ++missing;
      continue;
    }
    const CPose2D est = scan_pose[*j] - scan_pose[*i];  // x_j in the frame of x_i
    const CPose2D e = est - CPose2D(q.x, q.y, q.yaw);
    et.push_back(std::hypot(e.x(), e.y()));
    er.push_back(std::abs(deg(wrap(e.phi()))));
  }
  auto mean_sd = [](const std::vector<double>& v) {
    double m = 0, s = 0;
    for (double x : v) m += x;
    m /= static_cast<double>(std::max<std::size_t>(1, v.size()));
    for (double x : v) s += (x - m) * (x - m);
    return std::pair{m, std::sqrt(s / static_cast<double>(std::max<std::size_t>(1, v.size())))};
  };
  const auto [tm, ts] = mean_sd(et);
  const auto [rm, rs] = mean_sd(er);
  return {{"relations_used", et.size()}, {"relations_unmatched", missing}, {"trans_mean_m", tm}, {"trans_std_m", ts},
          {"rot_mean_deg", rm}, {"rot_std_deg", rs}};
}

/// Closures of a reference (unbounded) report.
std::vector<Closure> read_reference(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error("cannot open reference report '" + path + "'");
  const Json j = Json::parse(f);
  std::vector<Closure> c;
  for (const auto& x : j.at("closures")) c.push_back({x.at(0).get<Id>(), x.at(1).get<Id>(), x.at(2).get<double>()});
  return c;
}

constexpr Id pair_tolerance = 5;  ///< "same pair": both ends within 5 keyframes
bool same_pair(const Closure& x, const Closure& y) {
  return std::abs(x.a - y.a) <= pair_tolerance && std::abs(x.b - y.b) <= pair_tolerance;
}

/// Scan points (range <= 15 m) in the optimised frames, binned into `cell` cells: the number of
/// points per cell, ordered by cell.
std::map<std::pair<long, long>, int> occupied_cells(const std::deque<Keyframe>& kfs, const std::vector<CPose2D>& pose,
                                                    double cell) {
  std::map<std::pair<long, long>, int> occupied;
  for (std::size_t k = 0; k < kfs.size(); ++k) {
    const CPose2D& p = pose[k];
    const double c = std::cos(p.phi()), s = std::sin(p.phi());
    for (const auto& q : kfs[k].pts) {
      if (std::hypot(q.x, q.y) > 15.0) continue;
      const double x = p.x() + c * q.x - s * q.y, y = p.y() + s * q.x + c * q.y;
      ++occupied[{std::lround(x / cell), std::lround(y / cell)}];
    }
  }
  return occupied;
}

/// The optimised map's geometry (regionmem.mrpt_map/1): the 10 cm cells holding >= 2 scan points
/// (flattened integer pairs: x = ix * cell_m, y = iy * cell_m) and the keyframe trajectory
/// (flattened x, y pairs, keyframe order). The closures are in the report.
void write_map(const std::string& path, const std::deque<Keyframe>& kfs, const std::vector<CPose2D>& pose) {
  const double cell = 0.10;
  Json cells = Json::array(), trajectory = Json::array();
  for (const auto& [k, n] : occupied_cells(kfs, pose, cell))
    if (n >= 2) {
      cells.push_back(k.first);
      cells.push_back(k.second);
    }
  for (const auto& p : pose) {
    trajectory.push_back(std::round(p.x() * 1000.0) / 1000.0);
    trajectory.push_back(std::round(p.y() * 1000.0) / 1000.0);
  }
  const Json j{{"schema", "regionmem.mrpt_map/1"}, {"cell_m", cell}, {"cells", cells}, {"trajectory", trajectory}};
  std::ofstream f(path);
  if (!(f << j.dump() << "\n")) throw std::runtime_error("cannot write '" + path + "'");
}

void write_svg(const Options& o, const std::deque<Keyframe>& kfs, const std::vector<CPose2D>& pose,
               const std::vector<Closure>& closures, const std::vector<Closure>& reference, const std::string& title) {
  // Scan points in the optimised frames, binned into 10 cm cells (one dot per occupied cell).
  const double cell = 0.10;
  const auto occupied = occupied_cells(kfs, pose, cell);
  Eigen::AlignedBox2d box;
  for (const auto& p : pose) box.extend(Eigen::Vector2d(p.x(), p.y()));
  for (const auto& [k, n] : occupied)
    if (n >= 2) box.extend(Eigen::Vector2d(static_cast<double>(k.first) * cell, static_cast<double>(k.second) * cell));
  io::SvgCanvas svg(1400, 1400, box, 30);
  const double r = std::max(0.4, 0.5 * cell * svg.scale());
  for (const auto& [k, n] : occupied)
    if (n >= 2) svg.circle({static_cast<double>(k.first) * cell, static_cast<double>(k.second) * cell}, r, "#222222", "none", 1.0, 0.6);
  std::vector<Eigen::Vector2d> traj;
  for (const auto& p : pose) traj.emplace_back(p.x(), p.y());
  svg.polyline(traj, "#ff9900", 0.8, 0.6);
  auto at = [&](Id id) { return Eigen::Vector2d(pose[static_cast<std::size_t>(id)].x(), pose[static_cast<std::size_t>(id)].y()); };
  for (const auto& c : reference)
    if (static_cast<std::size_t>(std::max(c.a, c.b)) < pose.size()) svg.line(at(c.a), at(c.b), "#999999", 2.5, 0.5);
  for (const auto& c : closures) svg.line(at(c.a), at(c.b), mrpt_host::policy_colour(o.policy), 1.2, 0.9);
  std::vector<io::SvgCanvas::LegendEntry> legend{{title, ""},
                                                 {"scan points (10 cm cells, optimised frames)", "#222222"},
                                                 {"trajectory", "#ff9900"},
                                                 {o.policy + " closures (" + std::to_string(closures.size()) + ")",
                                                  mrpt_host::policy_colour(o.policy)}};
  if (!reference.empty()) legend.push_back({"unbounded closures (" + std::to_string(reference.size()) + ")", "#999999"});
  svg.legend(legend);
  svg.write_file(o.svg);
}

/// The ICP settings of odometry and of loop verification (loop guesses are coarser).
inline void configure_icp(mrpt::slam::CICP& odo_icp, mrpt::slam::CICP& loop_icp) {
  for (auto* m : {&odo_icp, &loop_icp}) {
    m->options.maxIterations = 80;
    m->options.thresholdDist = 0.75;
    m->options.thresholdAng = 0.15 * std::numbers::pi / 180.0;
    m->options.ALFA = 0.5;
    m->options.smallestThresholdDist = 0.10;
    m->options.skip_cov_calculation = true;
    m->options.corresponding_points_decimation = 5;
  }
  loop_icp.options.thresholdDist = 1.5;
}

/// The run against the reference (unbounded memory's closures): recall, agreement, and the misses
/// that no closure of this run matches in the end (a reference closure missed at its keyframe may
/// still be matched a few keyframes later), split into memory and search misses.
inline Json reference_report(const std::string& file, const std::vector<Closure>& reference,
                             const std::vector<Closure>& closures, std::size_t keyframes, const Json& misses) {
  std::size_t recalled = 0, agreed = 0, miss_memory = 0, miss_search = 0;
  for (const auto& r : reference) {
    if (static_cast<std::size_t>(r.b) >= keyframes) continue;
    bool f = false;
    for (const auto& c : closures) f |= same_pair(c, r);
    recalled += f;
  }
  for (const auto& c : closures) {
    bool f = false;
    for (const auto& r : reference) f |= same_pair(c, r);
    agreed += f;
  }
  Json final_misses = Json::array();
  for (const auto& m : misses) {
    const Closure r{m.at("a").get<Id>(), m.at("b").get<Id>(), 0.0};
    bool f = false;
    for (const auto& c : closures) f |= same_pair(c, r);
    if (f) continue;
    (m.at("cause") == "memory" ? miss_memory : miss_search) += 1;
    final_misses.push_back(m);
  }
  return {{"file", file},
          {"reference_closures", reference.size()},
          {"recalled", recalled},
          {"recall", reference.empty() ? 0.0 : static_cast<double>(recalled) / static_cast<double>(reference.size())},
          {"accepted_also_in_reference", agreed},
          {"missed_memory", miss_memory},
          {"missed_search", miss_search},
          {"misses", final_misses}};
}

template <class Policy>
Json run(const Options& o) {
  // ---- the log ----
  mrpt::obs::CRawlog log;
  if (!log.loadFromRawLogFile(o.rawlog)) throw std::runtime_error("cannot read rawlog '" + o.rawlog + "'");
  const bool search = o.policy != "none" && o.policy != "odometry";
  const bool use_icp = o.policy != "odometry";

  // ---- regionmem ----
  RegionMemoryParams params;
  const bool unbounded = std::is_same_v<Policy, memory::UnboundedPolicy>;
  params.memory.capacity = unbounded ? std::max<std::size_t>(o.capacity, 1) : o.capacity;
  params.memory.stm_size = o.stm;
  RegionMemory<PoseNode2d, Model, Policy> rm(params, Model(predict::ContinualConfig{}));
  constexpr std::size_t learn_delay = 10, refresh_every = 10;

  // ---- MRPT: ICP and the pose graph ----
  mrpt::slam::CICP odo_icp, loop_icp;
  configure_icp(odo_icp, loop_icp);
  mrpt::graphs::CNetworkOfPoses2DInf graph;
  graph.root = 0;
  const auto information = edge_information();

  std::deque<Keyframe> kfs;  // never relocated: a CSimplePointsMap's cached KD-tree refers to the map
  std::vector<ScanRef> scans;
  std::vector<Closure> closures;
  const std::vector<Closure> reference = o.reference.empty() ? std::vector<Closure>{} : read_reference(o.reference);
  Json misses = Json::array();  // reference closures this run missed: memory or search
  Timing t;
  std::size_t retrieved = 0, transferred = 0, max_wm = 0, odo_icp_fallback = 0, rejected_consistency = 0, rejected_ambiguous = 0,
              rejected_goodness = 0;
  std::optional<CPose2D> odometry;
  const auto t_start = clock_type::now();

  auto pose_of = [&](Id id) { return graph.nodes.at(static_cast<mrpt::graphs::TNodeID>(id)); };
  // Only the poses that moved by more than the tolerance from the pose regionmem holds.
  auto give_poses_back = [&] {
    std::vector<typename decltype(rm)::PoseUpdate> up;
    for (const auto& [id, p] : graph.nodes) {
      const PoseNode2d& held = rm.graph().node(static_cast<Id>(id));
      if (std::hypot(p.x() - held.position.x(), p.y() - held.position.y()) <= o.pose_tol_m &&
          std::abs(deg(wrap(p.phi() - held.heading))) <= o.pose_tol_deg)
        continue;
      up.push_back({static_cast<Id>(id), Eigen::Vector2d(p.x(), p.y()), p.phi()});
    }
    t.poses_passed += up.size();
    const auto t0 = clock_type::now();
    rm.update_poses(up);
    t.update_poses += us_since(t0);
  };

  for (std::size_t e = 0; e < log.size(); ++e) {
    const auto obs = log.getAsObservation(e);
    if (auto od = std::dynamic_pointer_cast<mrpt::obs::CObservationOdometry>(obs)) {
      odometry = od->odometry;
      continue;
    }
    const auto scan = std::dynamic_pointer_cast<mrpt::obs::CObservation2DRangeScan>(obs);
    if (!scan || !odometry) continue;
    if (o.max_scans && scans.size() >= o.max_scans) break;

    // 0. Keyframe decision from odometry.
    if (!kfs.empty()) {
      const CPose2D since = *odometry - kfs.back().odometry;
      if (std::hypot(since.x(), since.y()) < o.kf_dist && std::abs(wrap(since.phi())) < o.kf_angle) {
        scans.push_back({static_cast<Id>(kfs.size() - 1), since});
        continue;
      }
    }
    const Id id = static_cast<Id>(kfs.size());
    scans.push_back({id, CPose2D(0, 0, 0)});
    Keyframe kf;
    kf.odometry = *odometry;
    // The Radish rawlogs (converted by carmen2rawlog) say aperture = 90°; the CARMEN logs are
    // 180-beam SICK scans over 180° (with 90°, ICP finds half of every odometry rotation).
    mrpt::obs::CObservation2DRangeScan fixed(*scan);
    fixed.aperture = static_cast<float>(o.fov_deg * std::numbers::pi / 180.0);
    kf.points.insertionOptions.minDistBetweenLaserPoints = 0;
    kf.points.insertObservation(fixed);
    for (std::size_t i = 0; i < kf.points.size(); ++i) {
      float x, y, z;
      kf.points.getPoint(i, x, y, z);
      kf.pts.push_back({x, y});
    }
    if (!kfs.empty()) kf.path = kfs.back().path + std::hypot((kf.odometry - kfs.back().odometry).x(), (kf.odometry - kfs.back().odometry).y());
    ++t.keyframes;

    // 1. Odometry edge by ICP against the previous keyframe.
    CPose2D pose(0, 0, 0);
    if (id > 0) {
      const Keyframe& prev = kfs.back();
      const CPose2D guess = kf.odometry - prev.odometry;
      CPose2D rel = guess;
      if (use_icp) {
        const auto t0 = clock_type::now();
        const IcpResult r = icp(odo_icp, prev.points, kf.points, guess);
        t.icp_odometry += us_since(t0);
        ++t.icp_runs;
        const CPose2D diff = r.pose - guess;
        if (r.goodness >= 0.5 && std::hypot(diff.x(), diff.y()) < 0.5 && std::abs(wrap(diff.phi())) < 0.35)
          rel = r.pose;
        else
          ++odo_icp_fallback;
      }
      pose = pose_of(id - 1) + rel;
      graph.insertEdge(static_cast<mrpt::graphs::TNodeID>(id - 1), static_cast<mrpt::graphs::TNodeID>(id),
                       mrpt::poses::CPosePDFGaussianInf(rel, information));
    }
    graph.nodes[static_cast<mrpt::graphs::TNodeID>(id)] = pose;

    // 2. Descriptor and the keyframe in regionmem.
    {
      const auto t0 = clock_type::now();
      kf.descriptor = kf.pts.empty() ? std::vector<float>(48, 0.0f) : mrpt_host::describe(kf.pts);
      t.descriptor += us_since(t0);
    }
    kfs.push_back(std::move(kf));
    const Keyframe& cur = kfs.back();
    PoseNode2d node;
    node.id = id;
    node.position = {pose.x(), pose.y()};
    node.heading = pose.phi();
    node.stamp = static_cast<double>(id);
    auto t0 = clock_type::now();
    (void)rm.add_keyframe(node, cur.descriptor);
    t.regionmem += us_since(t0);

    // 3. Loop search over the working memory only.
    std::optional<Id> hypothesis;
    bool accepted = false;
    if (search && !cur.pts.empty()) {
      t0 = clock_type::now();
      std::vector<std::pair<float, Id>> ranked;
      rm.for_each_candidate([&](Id c) {
        if (c + static_cast<Id>(o.min_gap) > id || kfs[static_cast<std::size_t>(c)].pts.empty()) return;
        ranked.emplace_back(mrpt_host::similarity(cur.descriptor, kfs[static_cast<std::size_t>(c)].descriptor), c);
      });
      t.compared += ranked.size();
      const std::size_t top = std::min(o.verify, ranked.size());
      std::partial_sort(ranked.begin(), ranked.begin() + static_cast<std::ptrdiff_t>(top), ranked.end(),
                        [](const auto& x, const auto& y) { return x.first > y.first || (x.first == y.first && x.second < y.second); });
      t.ranking += us_since(t0);
      if (top > 0) hypothesis = ranked.front().second;
      std::optional<std::pair<Id, IcpResult>> best;
      for (std::size_t i = 0; i < top; ++i) {
        const Id c = ranked[i].second;
        const Keyframe& old = kfs[static_cast<std::size_t>(c)];
        const CPose2D map_rel = pose - pose_of(c);  // current in the candidate's frame, as the map has it
        std::vector<CPose2D> guesses{map_rel};
        for (const auto& g : mrpt_host::alignment_guesses(old.pts, cur.pts)) guesses.emplace_back(g.x, g.y, g.theta);
        t0 = clock_type::now();
        IcpResult r;
        for (const auto& g : guesses) {
          const IcpResult q = icp(loop_icp, old.points, cur.points, g);
          ++t.icp_runs;
          if (q.goodness > r.goodness) r = q;
        }
        t.icp_verify += us_since(t0);
        if (r.goodness < o.goodness) {
          ++rejected_goodness;
          continue;
        }
        if (ambiguous(old.points, cur.points, r)) {
          ++rejected_ambiguous;
          continue;
        }
        const CPose2D diff = r.pose - map_rel;
        const double path = std::abs(cur.path - old.path);
        if (std::hypot(diff.x(), diff.y()) > o.consistency_m + o.consistency_frac * path ||
            std::abs(deg(wrap(diff.phi()))) > 10.0 + 0.5 * o.consistency_frac / 0.05 * path) {
          ++rejected_consistency;
          continue;
        }
        if (!best || r.goodness > best->second.goodness) best = std::pair{c, r};
      }
      if (best) {
        // 4. The closure: edge, regionmem link, optimisation, optimised poses back.
        accepted = true;
        const Id c = best->first;
        graph.insertEdge(static_cast<mrpt::graphs::TNodeID>(c), static_cast<mrpt::graphs::TNodeID>(id),
                         mrpt::poses::CPosePDFGaussianInf(best->second.pose, information));
        closures.push_back({c, id, best->second.goodness});
        t0 = clock_type::now();
        (void)rm.add_loop_closure(c, id);
        t.regionmem += us_since(t0);
        t0 = clock_type::now();
        mrpt::graphslam::TResultInfoSpaLevMarq info;
        mrpt::containers::yaml lm;
        lm["max_iterations"] = 30;
        mrpt::graphslam::optimize_graph_spa_levmarq(graph, info, nullptr, lm);
        t.optimise += us_since(t0);
        ++t.optimisations;
        t0 = clock_type::now();
        give_poses_back();
        t.regionmem += us_since(t0);
      }
    }
    // Where a reference closure ending here was missed: memory (no node near its old end in WM)
    // or search (in WM but not ranked / verified / accepted).
    for (const auto& ref : reference) {
      if (ref.b != id) continue;
      bool found = false;
      for (const auto& c : closures)
        if (same_pair(c, ref)) found = true;
      if (found) continue;
      bool in_wm = false;
      rm.for_each_candidate([&](Id c) { in_wm |= std::abs(c - ref.a) <= pair_tolerance; });
      misses.push_back({{"a", ref.a}, {"b", ref.b}, {"cause", in_wm ? "search" : "memory"}});
    }

    // 5. The memory step.
    t0 = clock_type::now();
    const auto d = rm.decide(hypothesis, accepted);
    retrieved += d.retrieved.size();
    transferred += d.transferred.size();
    // 6. The continual model learns an older node with its current region.
    if (static_cast<std::size_t>(id) >= learn_delay) {
      const Id u = id - static_cast<Id>(learn_delay);
      rm.predictor().add(u, kfs[static_cast<std::size_t>(u)].descriptor, rm.region_of(u));
    }
    if ((static_cast<std::size_t>(id) + 1) % refresh_every == 0 && rm.predictor().size() > 0) rm.predictor().refresh();
    t.regionmem += us_since(t0);
    max_wm = std::max(max_wm, rm.memory().wm_size());
    if (t.keyframes % 250 == 0)
      std::cerr << "[" << o.policy << "] keyframe " << t.keyframes << ", scan " << scans.size() << ", closures "
                << closures.size() << ", WM " << rm.memory().wm_size() << ", " << std::llround(us_since(t_start) / 1e6)
                << " s\n";
  }

  // ---- the report ----
  std::vector<CPose2D> kf_pose(kfs.size());
  for (std::size_t k = 0; k < kfs.size(); ++k) kf_pose[k] = pose_of(static_cast<Id>(k));
  std::vector<CPose2D> scan_pose(scans.size());
  for (std::size_t k = 0; k < scans.size(); ++k)
    scan_pose[k] = kf_pose[static_cast<std::size_t>(scans[k].keyframe)] + scans[k].offset;

  Json j;
  j["rawlog"] = o.rawlog;
  j["policy"] = o.policy;
  j["capacity"] = unbounded ? Json() : Json(o.capacity);
  j["stm_size"] = o.stm;
  j["predictor"] = "ContinualRegionPredictor (on-line; learn delay 10, refresh every 10)";
  j["scans"] = scans.size();
  j["keyframes"] = kfs.size();
  j["parameters"] = {{"keyframe_m", o.kf_dist},          {"keyframe_deg", deg(o.kf_angle)},
                     {"min_gap_keyframes", o.min_gap},   {"verify_top", o.verify},
                     {"icp_goodness_min", o.goodness},   {"consistency_m", o.consistency_m}, {"consistency_frac", o.consistency_frac},
                     {"pair_tolerance_keyframes", pair_tolerance},
                     {"pose_tolerance_m", o.pose_tol_m}, {"pose_tolerance_deg", o.pose_tol_deg}};
  j["closures_accepted"] = closures.size();
  j["closures"] = Json::array();
  for (const auto& c : closures) j["closures"].push_back({c.a, c.b, c.goodness});
  j["rejected_goodness"] = rejected_goodness;
  j["rejected_consistency"] = rejected_consistency;
  j["rejected_ambiguous"] = rejected_ambiguous;
  j["odometry_icp_fallbacks"] = odo_icp_fallback;
  j["retrieved"] = retrieved;
  j["transferred"] = transferred;
  j["max_wm"] = max_wm;
  j["regions"] = rm.clusterer().region_count();
  const double n = static_cast<double>(std::max<std::size_t>(1, t.keyframes));
  j["poses_passed_per_optimisation"] =
      t.optimisations ? static_cast<double>(t.poses_passed) / static_cast<double>(t.optimisations) : 0.0;
  j["cost_us_per_keyframe"] = {{"regionmem", t.regionmem / n},
                               {"update_poses", t.update_poses / n},
                               {"descriptor", t.descriptor / n},
                               {"ranking", t.ranking / n},
                               {"icp_odometry", t.icp_odometry / n},
                               {"icp_verify", t.icp_verify / n},
                               {"optimise", t.optimise / n},
                               {"candidates_compared", static_cast<double>(t.compared) / n},
                               {"icp_runs", static_cast<double>(t.icp_runs) / n},
                               {"optimisations", t.optimisations}};
  j["wall_s"] = us_since(t_start) / 1e6;
  if (!o.reference.empty()) j["reference"] = reference_report(o.reference, reference, closures, kfs.size(), misses);
  if (!o.relations.empty()) {
    j["relations"] = relations_metric(scan_pose, flaser_times(o.clf), read_relations(o.relations));
    j["relations"]["metric"] = "Kümmerle et al. 2009, absolute errors over aces.relations";
  }
  if (!o.svg.empty())
    write_svg(o, kfs, kf_pose, closures, reference,
              o.policy + (j["capacity"].is_null() ? std::string() : " N=" + std::to_string(o.capacity)) + ", " +
                  std::to_string(kfs.size()) + " keyframes");
  if (!o.map.empty()) write_map(o.map, kfs, kf_pose);
  return j;
}

constexpr const char* usage_text =
    "regionmem-mrpt-graphslam --rawlog FILE --policy region|rtabmap|proximity|unbounded|none|odometry [--capacity N]\n"
    "  [--stm 10] [--max-scans K] [--reference UNBOUNDED.json] [--clf aces.clf --relations aces.relations]\n"
    "  [--out REPORT.json] [--svg MAP.svg] [--map MAP.json] [--goodness 0.8] [--min-gap 30] [--verify 3]\n"
    "  [--consistency-m 1] [--consistency-frac 0.02] [--pose-tolerance-m 0.001] [--pose-tolerance-deg 0.01]\n"
    "  MRPT laser graph-SLAM with regionmem's working memory; JSON report on stdout";

int body(int argc, char** argv) {
  const cli::Args args(argc, argv,
                       {"--rawlog", "--policy", "--capacity", "--stm", "--max-scans", "--reference", "--clf",
                        "--relations", "--out", "--svg", "--map", "--goodness", "--min-gap", "--verify", "--consistency-m",
                        "--consistency-frac", "--pose-tolerance-m", "--pose-tolerance-deg"});
  if (args.help()) {
    std::cout << "usage: " << usage_text << "\n";
    return 0;
  }
  Options o;
  o.rawlog = args.required("--rawlog");
  o.policy = args.required("--policy");
  const long long cap = args.integer("--capacity", 50), stm = args.integer("--stm", 10),
                  max_scans = args.integer("--max-scans", 0), gap = args.integer("--min-gap", 30),
                  verify = args.integer("--verify", 3);
  if (cap < 1 || cap > 1000000) throw cli::Args::usage_error("--capacity must be in [1, 1e6]");
  if (stm < 0 || stm > 1000) throw cli::Args::usage_error("--stm must be in [0, 1000]");
  if (max_scans < 0) throw cli::Args::usage_error("--max-scans must be >= 0");
  if (gap < 0) throw cli::Args::usage_error("--min-gap must be >= 0");
  if (verify < 1 || verify > 100) throw cli::Args::usage_error("--verify must be in [1, 100]");
  o.capacity = static_cast<std::size_t>(cap);
  o.stm = static_cast<std::size_t>(stm);
  o.max_scans = static_cast<std::size_t>(max_scans);
  o.min_gap = static_cast<std::size_t>(gap);
  o.verify = static_cast<std::size_t>(verify);
  o.goodness = args.number("--goodness", 0.80);
  if (!(o.goodness >= 0 && o.goodness <= 1)) throw cli::Args::usage_error("--goodness must be in [0, 1]");
  o.consistency_m = args.number("--consistency-m", 1.0);
  o.consistency_frac = args.number("--consistency-frac", 0.02);
  if (!(o.consistency_m >= 0) || !(o.consistency_frac >= 0) || !std::isfinite(o.consistency_m + o.consistency_frac))
    throw cli::Args::usage_error("--consistency-m and --consistency-frac must be finite and >= 0");
  o.pose_tol_m = args.number("--pose-tolerance-m", 0.001);
  o.pose_tol_deg = args.number("--pose-tolerance-deg", 0.01);
  if (!(o.pose_tol_m >= 0) || !(o.pose_tol_deg >= 0) || !std::isfinite(o.pose_tol_m + o.pose_tol_deg))
    throw cli::Args::usage_error("--pose-tolerance-m and --pose-tolerance-deg must be finite and >= 0");
  o.reference = args.get("--reference");
  o.clf = args.get("--clf");
  o.relations = args.get("--relations");
  if (o.clf.empty() != o.relations.empty()) throw cli::Args::usage_error("--clf and --relations go together");
  o.out = args.get("--out");
  o.svg = args.get("--svg");
  o.map = args.get("--map");
  Json j;
  if (o.policy == "none" || o.policy == "odometry")  // host modes: no loop search (memory unbounded)
    j = run<memory::UnboundedPolicy>(o);
  else if (memory::is_policy_name(o.policy))
    memory::with_policy(o.policy, [&](auto t) { j = run<typename decltype(t)::type>(o); });
  else
    throw invalid_argument("unknown --policy '" + o.policy + "' (" + memory::policy_names_text() +
                           ", or the host modes none, odometry)");
  const std::string text = j.dump(1);
  std::cout << text << "\n";
  if (!o.out.empty()) {
    std::ofstream f(o.out);
    if (!(f << text << "\n")) throw std::runtime_error("cannot write '" + o.out + "'");
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return cli::run("regionmem-mrpt-graphslam", usage_text, [&] { return body(argc, argv); });
}
