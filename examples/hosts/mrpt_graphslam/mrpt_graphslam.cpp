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
//   5. rm.decide(highest hypothesis, accepted): the memory step; with --ltm-on-disk the host
//      writes d.transferred's scans to its database and reads d.retrieved's back (the scans of
//      LTM nodes are never searched);
//   5b. with --rehearsal, RTAB-Map's rehearsal weight rule (Memory::rehearsalMerge at fa31aff):
//      when a keyframe's descriptor cosine to the previous keyframe is >= 0.6, the previous one
//      gains the new one's weight + 1 and the new one's drops to 0 (the robot always moved, so
//      RTAB-Map would not merge); --rehearsal-weight-to new: an older Memory::rehearsal's rule,
//      the new one takes the previous one's weight + 1;
//   6. the continual region model learns node (k − 10) with its current region; refresh() every
//      10 keyframes.
//   7. with --robust-check, after a keyframe that closed loops, two χ² tests at p = 0.99 on the
//      residuals e = z⁻¹ ⊕ (x_a⁻¹ ⊕ x_b) as (x, y, θ), χ² = eᵀ Ω e with the edge's information Ω
//      (3 degrees of freedom per SE(2) edge): (a) the keyframe's k closures raise the optimised
//      graph's total χ² by at most χ²(3k, 0.99) (11.345 for k = 1), (b) every closure's own χ² is at
//      most χ²(3, 0.99) = 11.345. A closure that fails (the largest χ² first) is taken back: its
//      edge leaves the pose graph, rm.remove_link() takes it out of regionmem (regions it held
//      together split), and the graph is optimised again (poses back as in 4.). Off by default.
//
// Testing the robust check (--inject-wrong-closures K --inject-seed S): after step 4, a keyframe
// draws (p = 1/20, seeded) whether it gets a wrong closure, until K are injected: to a WM
// candidate at least --min-gap keyframes older and 10 m away in the current estimate, drawn
// uniformly, measured as "the same pose", and accepted through step 4 like a verified closure
// (the memory step sees it as the accepted hypothesis when the search accepted nothing). The
// report's "wrong_closures" lists the injected pairs, the closures taken back with their χ², and
// which of those were injected.
//
// Policies (--policy): every policy of the registry (memory/registry.hpp: region = RegionPolicy,
// paper Algorithm 1; rtabmap = the faithful RtabmapPolicy; proximity; unbounded = every node older
// than the STM is a candidate) and the replay's control rows (eval::detail::control_rows:
// region-oldest-first, random and random-uncapped = the region policy's parts with seeded random
// region scores, rtabmap-raised = RTAB-Map with --raised-retrieved / --raised-local-retrieved),
// plus the host modes none (no loop search: the ICP chain alone) and odometry (the raw wheel
// odometry: no ICP, no search; for the relations metric). oracle-region is refused: it needs the
// true region from ground-truth poses, which the logs do not have. --max-loads K caps the LTM loads
// of every step (MemoryParams::max_loads; 0 = uncapped, the paper's setting) as in regionmem-replay.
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
// Storage: without --ltm-on-disk every keyframe's scan stays in RAM; the loop search still reads
// only the WM candidates' scans. With --ltm-on-disk FILE (ltm_store.hpp, SQLite, one row per
// keyframe: the points and the descriptor) the scans of LTM nodes live in FILE only: a keyframe in
// d.transferred is written (once) and dropped from RAM, one in d.retrieved is read back; the loop
// search throws if a WM candidate's scan is not in RAM. The closures and poses are the same either
// way (the rows hold the exact floats). The report gives the loads per step ("loads_per_step":
// mean, p95, max; "loads_total"), the milliseconds of the step's loads and writes per keyframe
// ("ltm_on_disk") and the peak RSS. The rawlog is read as a stream, never held in RAM.
//
// Usage: regionmem-mrpt-graphslam --rawlog FILE --policy P [--capacity N] [--stm 10]
//          [--max-scans K] [--reference UNBOUNDED.json] [--clf aces.clf --relations aces.relations]
//          [--out REPORT.json] [--svg MAP.svg] [--map MAP.json] [--goodness G] [--min-gap G]
//          [--verify K] [--consistency-m 1] [--consistency-frac 0.02] [--pose-tolerance-m 0.001]
//          [--pose-tolerance-deg 0.01] [--max-loads K] [--region-order oldest-first|spread|linked]
//          [--control-seed S] [--raised-retrieved 7 --raised-local-retrieved 6] [--ltm-on-disk FILE]
//          [--rehearsal] [--robust-check] [--inject-wrong-closures K --inject-seed S]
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
#include <memory>
#include <numbers>
#include <optional>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <sys/resource.h>

#include <mrpt/graphs/CNetworkOfPoses.h>
#include <mrpt/graphslam/levmarq.h>
#include <mrpt/io/CFileGZInputStream.h>
#include <mrpt/maps/CSimplePointsMap.h>
#include <mrpt/obs/CActionCollection.h>
#include <mrpt/obs/CObservation2DRangeScan.h>
#include <mrpt/obs/CObservationOdometry.h>
#include <mrpt/obs/CRawlog.h>
#include <mrpt/obs/CSensoryFrame.h>
#include <mrpt/poses/CPose2D.h>
#include <mrpt/poses/CPosePDFGaussian.h>
#include <mrpt/poses/CPosePDFGaussianInf.h>
#include <mrpt/slam/CICP.h>
#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "ltm_store.hpp"
#include "policy_style.hpp"
#include "regionmem/core/statistics.hpp"
#include "regionmem/eval/replay.hpp"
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
  std::string ltm_file;  ///< --ltm-on-disk: the SQLite file of the LTM scans (empty: every scan in RAM)
  eval::ReplayBudget budget;  ///< --max-loads and the control rows' settings, as the replay's
  std::size_t capacity = 50, stm = 10, max_scans = 0, min_gap = 30, verify = 3;
  double goodness = 0.80;
  double fov_deg = 180.0;
  double consistency_m = 1.0, consistency_frac = 0.02;
  double pose_tol_m = 0.001, pose_tol_deg = 0.01;  ///< hand-back tolerance (step 4)
  double kf_dist = 0.5, kf_angle = 15.0 * std::numbers::pi / 180.0;
  bool rehearsal = false;     ///< --rehearsal: RTAB-Map's rehearsal weight rule (step 5b)
  bool rehearsal_to_previous = true;  ///< --rehearsal-weight-to previous (default) | new (step 5b)
  bool robust_check = false;  ///< --robust-check: take back closures that fail the χ² test (step 7)
  std::size_t inject = 0;     ///< --inject-wrong-closures K: K wrong closures accepted (testing)
  std::uint64_t inject_seed = 1;  ///< --inject-seed
  double inject_min_m = 10.0;     ///< an injected pair is at least this far apart in the estimate
};

/// One laser scan of the log: where it sits relative to its keyframe.
struct ScanRef {
  Id keyframe;
  CPose2D offset;  ///< odometry from the keyframe's scan to this scan
};

/// A keyframe. With --ltm-on-disk, `points`, `pts` and `descriptor` are dropped from RAM while
/// the keyframe is in LTM (its row is in the file) and loaded back when the memory retrieves it.
struct Keyframe {
  CPose2D odometry;                                      ///< raw wheel odometry at the scan
  std::unique_ptr<mrpt::maps::CSimplePointsMap> points;  ///< the scan as ICP reads it; null: on disk only
  std::vector<mrpt_host::Point2> pts;                    ///< the same points (sensor frame), for the descriptor
  std::vector<float> descriptor;
  double path = 0;      ///< odometry path length from the first keyframe (m)
  bool stored = false;  ///< its row is in the LTM file
  [[nodiscard]] bool resident() const { return points != nullptr; }
};

/// The scan points of `points` as (x, y, z) floats, and back (the LTM file's row).
std::vector<float> xyz_of(const mrpt::maps::CSimplePointsMap& points) {
  std::vector<float> v(3 * points.size());
  for (std::size_t i = 0; i < points.size(); ++i) points.getPoint(i, v[3 * i], v[3 * i + 1], v[3 * i + 2]);
  return v;
}
void set_points(Keyframe& kf, const std::vector<float>& xyz) {
  const std::size_t n = xyz.size() / 3;
  std::vector<float> x(n), y(n), z(n);
  kf.pts.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    x[i] = xyz[3 * i];
    y[i] = xyz[3 * i + 1];
    z[i] = xyz[3 * i + 2];
    kf.pts[i] = {x[i], y[i]};
  }
  kf.points = std::make_unique<mrpt::maps::CSimplePointsMap>();
  kf.points->insertionOptions.minDistBetweenLaserPoints = 0;
  kf.points->setAllPoints(x, y, z);
}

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
using ScanPoints = std::vector<std::vector<mrpt_host::Point2>>;  ///< every keyframe's points
std::map<std::pair<long, long>, int> occupied_cells(const ScanPoints& kfs, const std::vector<CPose2D>& pose,
                                                    double cell) {
  std::map<std::pair<long, long>, int> occupied;
  for (std::size_t k = 0; k < kfs.size(); ++k) {
    const CPose2D& p = pose[k];
    const double c = std::cos(p.phi()), s = std::sin(p.phi());
    for (const auto& q : kfs[k]) {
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
void write_map(const std::string& path, const ScanPoints& kfs, const std::vector<CPose2D>& pose) {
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

void write_svg(const Options& o, const ScanPoints& kfs, const std::vector<CPose2D>& pose,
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

/// The host's modes besides the memory policies: no loop search (the ICP chain alone) and the raw
/// wheel odometry (no ICP either); both run with unbounded memory.
constexpr std::string_view mode_none = "none", mode_odometry = "odometry";

double ms_since(clock_type::time_point t0) { return us_since(t0) / 1e3; }

Json summary_json(const StepSummary& s) { return {{"mean", s.mean}, {"p95", s.p95}, {"max", s.max}}; }

/// Peak resident set size of the process so far (MiB; getrusage's ru_maxrss).
double peak_rss_mib() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

/// The LTM on disk (--ltm-on-disk) and what it cost: per keyframe, the milliseconds of the step's
/// loads (d.retrieved: read, rebuild the points map) and of its writes (d.transferred keyframes
/// whose row is not yet in the file; then dropped from RAM).
struct DiskLtm {
  explicit DiskLtm(const std::string& path) : store(path), file(path) {}
  mrpt_host::ScanStore store;
  std::string file;
  std::vector<double> load_ms, write_ms;
  std::size_t rows_written = 0, scans_loaded = 0, extra_reads = 0, resident = 0, max_resident = 0;
};

/// The SLAM loop of the file comment, one object per run: scan() is steps 0-6 for one laser scan,
/// report() the JSON report.
template <class Policy>
class Slam {
 public:
  using Predictor = eval::detail::RowPredictor<Model>;
  using Memory = RegionMemory<PoseNode2d, Predictor, Policy>;

  Slam(const Options& o, Policy policy, const eval::detail::ReplayRow& row)
      : o_(o),
        row_(row),
        rm_(memory_params(o, row), Predictor(Model(predict::ContinualConfig{}), row.scores, row.control_seed),
            std::move(policy)),
        search_(o.policy != mode_none && o.policy != mode_odometry),
        use_icp_(o.policy != mode_odometry),
        reference_(o.reference.empty() ? std::vector<Closure>{} : read_reference(o.reference)) {
    configure_icp(odo_icp_, loop_icp_);
    graph_.root = 0;
    if (!o.ltm_file.empty()) ltm_.emplace(o.ltm_file);
  }

  /// One laser scan with the wheel odometry at it: steps 0-6 when it makes a keyframe.
  void scan(const mrpt::obs::CObservation2DRangeScan& s, const CPose2D& odometry) {
    // 0. Keyframe decision from odometry.
    if (!kfs_.empty()) {
      const CPose2D since = odometry - kfs_.back().odometry;
      if (std::hypot(since.x(), since.y()) < o_.kf_dist && std::abs(wrap(since.phi())) < o_.kf_angle) {
        scans_.push_back({static_cast<Id>(kfs_.size() - 1), since});
        return;
      }
    }
    const Id id = static_cast<Id>(kfs_.size());
    scans_.push_back({id, CPose2D(0, 0, 0)});
    Keyframe kf = make_keyframe(s, odometry);
    ++t_.keyframes;
    const CPose2D pose = odometry_edge(id, kf);  // 1.
    add_to_memory(id, pose, std::move(kf));      // 2.
    closed_now_ = false;
    Search found = search_ ? loop_search(id, pose) : Search{};  // 3. and 4.
    if (injected_.size() < o_.inject && inject_rng_() % inject_every_ == 0) inject_closure(id, pose, found);
    book_misses(id);
    memory_step(id, found);                                 // 5. and 6.
    if (o_.robust_check && closed_now_) take_back_closures();  // 7.
    if (t_.keyframes % 250 == 0)
      std::cerr << "[" << o_.policy << "] keyframe " << t_.keyframes << ", scan " << scans_.size() << ", closures "
                << closures_.size() << ", WM " << rm_.memory().wm_size() << ", " << std::llround(us_since(t_start_) / 1e6)
                << " s\n";
  }
  [[nodiscard]] std::size_t scans() const { return scans_.size(); }

  /// The JSON report (and --svg / --map).
  Json report() {
    std::vector<CPose2D> kf_pose(kfs_.size());
    for (std::size_t k = 0; k < kfs_.size(); ++k) kf_pose[k] = pose_of(static_cast<Id>(k));
    std::vector<CPose2D> scan_pose(scans_.size());
    for (std::size_t k = 0; k < scans_.size(); ++k)
      scan_pose[k] = kf_pose[static_cast<std::size_t>(scans_[k].keyframe)] + scans_[k].offset;
    Json j = run_json();
    j["poses_passed_per_optimisation"] =
        t_.optimisations ? static_cast<double>(t_.poses_passed) / static_cast<double>(t_.optimisations) : 0.0;
    j["cost_us_per_keyframe"] = cost_json();
    j["wall_s"] = us_since(t_start_) / 1e6;
    if (!o_.reference.empty())
      j["reference"] = reference_report(o_.reference, reference_, closures_, kfs_.size(), misses_);
    if (!o_.relations.empty()) {
      j["relations"] = relations_metric(scan_pose, flaser_times(o_.clf), read_relations(o_.relations));
      j["relations"]["metric"] = "Kümmerle et al. 2009, absolute errors over aces.relations";
    }
    j["peak_rss_mib"] = peak_rss_mib();  // before the pictures read every scan back
    if (!o_.svg.empty() || !o_.map.empty()) {
      const ScanPoints points = all_points();
      if (!o_.svg.empty())
        write_svg(o_, points, kf_pose, closures_, reference_,
                  o_.policy + (j["capacity"].is_null() ? std::string() : " N=" + std::to_string(o_.capacity)) + ", " +
                      std::to_string(kfs_.size()) + " keyframes");
      if (!o_.map.empty()) write_map(o_.map, points, kf_pose);
    }
    return j;
  }

 private:
  struct Search {
    std::optional<Id> hypothesis;  ///< the most similar candidate, accepted or not
    bool accepted = false;
  };
  static constexpr bool unbounded_ = std::is_same_v<Policy, memory::UnboundedPolicy>;
  static constexpr std::size_t learn_delay_ = 10, refresh_every_ = 10;
  static constexpr std::uint64_t inject_every_ = 20;  ///< a keyframe draws an injection with p = 1/20
  /// A closure's edge in the pose graph, and whether rm_.add_loop_closure() made a link for it.
  struct ClosureEdge {
    mrpt::graphs::CNetworkOfPoses2DInf::edges_map_t::iterator edge;
    bool linked;
  };
  struct Removed {
    Closure closure;
    double chi2;
    bool injected;
    const char* test;  ///< "delta" (the keyframe's χ² increase) or "residual" (its own χ²)
  };

  const Options& o_;
  eval::detail::ReplayRow row_;
  Memory rm_;
  bool search_, use_icp_;
  mrpt::slam::CICP odo_icp_, loop_icp_;
  mrpt::graphs::CNetworkOfPoses2DInf graph_;
  const mrpt::math::CMatrixDouble33 information_ = edge_information();
  std::deque<Keyframe> kfs_;
  std::vector<ScanRef> scans_;
  std::vector<Closure> closures_;            ///< the closures in the graph, oldest first
  std::vector<ClosureEdge> closure_edges_;   ///< closure_edges_[i]: the edge of closures_[i]
  std::vector<Closure> injected_;            ///< --inject-wrong-closures: the pairs injected
  std::vector<Removed> removed_;             ///< --robust-check: the closures taken back
  std::mt19937_64 inject_rng_{o_.inject_seed};
  bool closed_now_ = false;  ///< the current keyframe closed a loop (the graph was optimised)
  std::size_t first_new_ = 0;  ///< closures_[first_new_..]: the current keyframe's closures
  double chi2_before_ = 0;     ///< --robust-check: the graph's χ² before the keyframe's closures
  decltype(mrpt::graphs::CNetworkOfPoses2DInf::nodes) poses_before_;  ///< and its poses
  Json delta_chi2_ = Json::array();  ///< --robust-check: every test (a) of the report
  const std::vector<Closure> reference_;
  Json misses_ = Json::array();  // reference closures this run missed: memory or search
  Timing t_;
  std::size_t retrieved_ = 0, transferred_ = 0, max_wm_ = 0, odo_icp_fallback_ = 0, rejected_consistency_ = 0,
              rejected_ambiguous_ = 0, rejected_goodness_ = 0, weight_transfers_ = 0, rehearsal_pairs_ = 0,
              max_weighted_wm_ = 0;
  double lowest_similarity_ = 1.0;  ///< --rehearsal: the lowest cosine of two consecutive keyframes
  std::vector<double> loads_;  ///< d.retrieved.size() of every keyframe's step
  std::optional<DiskLtm> ltm_;
  const clock_type::time_point t_start_ = clock_type::now();

  static RegionMemoryParams memory_params(const Options& o, const eval::detail::ReplayRow& row) {
    RegionMemoryParams params;
    params.memory.capacity = unbounded_ ? std::max<std::size_t>(o.capacity, 1) : o.capacity;
    params.memory.stm_size = o.stm;
    params.memory.max_loads = row.max_loads;
    return params;
  }
  [[nodiscard]] CPose2D pose_of(Id id) const { return graph_.nodes.at(static_cast<mrpt::graphs::TNodeID>(id)); }

  /// The keyframe of a WM node: its scan must be in RAM (the loop search never reads the disk).
  const Keyframe& in_wm(Id c) const {
    const Keyframe& k = kfs_[static_cast<std::size_t>(c)];
    if (!k.resident()) throw std::logic_error("keyframe " + std::to_string(c) + " is a candidate but not in RAM");
    return k;
  }
  /// A keyframe the host needs outside the loop search (the previous keyframe for odometry, the
  /// model's learning): read from disk when it is not in RAM (counted, not kept).
  Keyframe resident_copy(Id v) {
    Keyframe k;
    const mrpt_host::StoredScan s = ltm_->store.get(v);
    set_points(k, s.xyz);
    k.descriptor = s.descriptor;
    ++ltm_->extra_reads;
    return k;
  }

  Keyframe make_keyframe(const mrpt::obs::CObservation2DRangeScan& scan, const CPose2D& odometry) const {
    Keyframe kf;
    kf.odometry = odometry;
    // The Radish rawlogs (converted by carmen2rawlog) say aperture = 90°; the CARMEN logs are
    // 180-beam SICK scans over 180° (with 90°, ICP finds half of every odometry rotation).
    mrpt::obs::CObservation2DRangeScan fixed(scan);
    fixed.aperture = static_cast<float>(o_.fov_deg * std::numbers::pi / 180.0);
    kf.points = std::make_unique<mrpt::maps::CSimplePointsMap>();
    kf.points->insertionOptions.minDistBetweenLaserPoints = 0;
    kf.points->insertObservation(fixed);
    for (std::size_t i = 0; i < kf.points->size(); ++i) {
      float x, y, z;
      kf.points->getPoint(i, x, y, z);
      kf.pts.push_back({x, y});
    }
    if (!kfs_.empty()) {
      const CPose2D d = kf.odometry - kfs_.back().odometry;
      kf.path = kfs_.back().path + std::hypot(d.x(), d.y());
    }
    return kf;
  }

  /// 1. The odometry edge by ICP against the previous keyframe; the new node's pose.
  CPose2D odometry_edge(Id id, const Keyframe& kf) {
    CPose2D pose(0, 0, 0);
    if (id > 0) {
      std::optional<Keyframe> copy;
      if (!kfs_.back().resident()) copy = resident_copy(id - 1);
      const Keyframe& prev = copy ? *copy : kfs_.back();
      const CPose2D guess = kf.odometry - kfs_.back().odometry;
      CPose2D rel = guess;
      if (use_icp_) {
        const auto t0 = clock_type::now();
        const IcpResult r = icp(odo_icp_, *prev.points, *kf.points, guess);
        t_.icp_odometry += us_since(t0);
        ++t_.icp_runs;
        const CPose2D diff = r.pose - guess;
        if (r.goodness >= 0.5 && std::hypot(diff.x(), diff.y()) < 0.5 && std::abs(wrap(diff.phi())) < 0.35)
          rel = r.pose;
        else
          ++odo_icp_fallback_;
      }
      pose = pose_of(id - 1) + rel;
      graph_.insertEdge(static_cast<mrpt::graphs::TNodeID>(id - 1), static_cast<mrpt::graphs::TNodeID>(id),
                        mrpt::poses::CPosePDFGaussianInf(rel, information_));
    }
    graph_.nodes[static_cast<mrpt::graphs::TNodeID>(id)] = pose;
    return pose;
  }

  /// 2. The descriptor and the keyframe in regionmem.
  void add_to_memory(Id id, const CPose2D& pose, Keyframe kf) {
    {
      const auto t0 = clock_type::now();
      kf.descriptor = kf.pts.empty() ? std::vector<float>(48, 0.0f) : mrpt_host::describe(kf.pts);
      t_.descriptor += us_since(t0);
    }
    kfs_.push_back(std::move(kf));
    if (ltm_) ltm_->max_resident = std::max(ltm_->max_resident, ++ltm_->resident);
    PoseNode2d node;
    node.id = id;
    node.position = {pose.x(), pose.y()};
    node.heading = pose.phi();
    node.stamp = static_cast<double>(id);
    rm_.predictor().set_step(static_cast<std::size_t>(id), no_region);
    const auto t0 = clock_type::now();
    (void)rm_.add_keyframe(node, kfs_.back().descriptor);
    t_.regionmem += us_since(t0);
  }

  /// 3. Loop search over the working memory only; 4. the closure when one is accepted.
  Search loop_search(Id id, const CPose2D& pose) {
    Search out;
    const Keyframe& cur = kfs_.back();
    if (cur.pts.empty()) return out;
    const auto ranked = rank_candidates(id, cur);
    const std::size_t top = std::min(o_.verify, ranked.size());
    if (top > 0) out.hypothesis = ranked.front().second;
    std::optional<std::pair<Id, IcpResult>> best;
    for (std::size_t i = 0; i < top; ++i) {
      const Id c = ranked[i].second;
      const auto r = verify(c, cur, pose);
      if (r && (!best || r->goodness > best->second.goodness)) best = std::pair{c, *r};
    }
    if (best) {
      close_loop(best->first, id, best->second);
      out.accepted = true;
    }
    return out;
  }

  /// The WM candidates at least --min-gap keyframes older, by descriptor similarity; the first
  /// --verify sorted (ties: smaller id).
  std::vector<std::pair<float, Id>> rank_candidates(Id id, const Keyframe& cur) {
    const auto t0 = clock_type::now();
    std::vector<std::pair<float, Id>> ranked;
    rm_.for_each_candidate([&](Id c) {
      const Keyframe& k = in_wm(c);
      if (c + static_cast<Id>(o_.min_gap) > id || k.pts.empty()) return;
      ranked.emplace_back(mrpt_host::similarity(cur.descriptor, k.descriptor), c);
    });
    t_.compared += ranked.size();
    const std::size_t top = std::min(o_.verify, ranked.size());
    std::partial_sort(ranked.begin(), ranked.begin() + static_cast<std::ptrdiff_t>(top), ranked.end(),
                      [](const auto& x, const auto& y) { return x.first > y.first || (x.first == y.first && x.second < y.second); });
    t_.ranking += us_since(t0);
    return ranked;
  }

  /// ICP of the new scan against candidate c from three guesses and the acceptance tests (a)-(c).
  std::optional<IcpResult> verify(Id c, const Keyframe& cur, const CPose2D& pose) {
    const Keyframe& old = in_wm(c);
    const CPose2D map_rel = pose - pose_of(c);  // current in the candidate's frame, as the map has it
    std::vector<CPose2D> guesses{map_rel};
    for (const auto& g : mrpt_host::alignment_guesses(old.pts, cur.pts)) guesses.emplace_back(g.x, g.y, g.theta);
    const auto t0 = clock_type::now();
    IcpResult r;
    for (const auto& g : guesses) {
      const IcpResult q = icp(loop_icp_, *old.points, *cur.points, g);
      ++t_.icp_runs;
      if (q.goodness > r.goodness) r = q;
    }
    t_.icp_verify += us_since(t0);
    if (r.goodness < o_.goodness) {
      ++rejected_goodness_;
      return std::nullopt;
    }
    if (ambiguous(*old.points, *cur.points, r)) {
      ++rejected_ambiguous_;
      return std::nullopt;
    }
    const CPose2D diff = r.pose - map_rel;
    const double path = std::abs(cur.path - old.path);
    if (std::hypot(diff.x(), diff.y()) > o_.consistency_m + o_.consistency_frac * path ||
        std::abs(deg(wrap(diff.phi()))) > 10.0 + 0.5 * o_.consistency_frac / 0.05 * path) {
      ++rejected_consistency_;
      return std::nullopt;
    }
    return r;
  }

  /// 4. The closure: edge, regionmem link, optimisation, optimised poses back.
  void close_loop(Id c, Id id, const IcpResult& r) {
    const mrpt::graphs::TPairNodeIDs key(static_cast<mrpt::graphs::TNodeID>(c), static_cast<mrpt::graphs::TNodeID>(id));
    if (!std::exchange(closed_now_, true)) {
      first_new_ = closures_.size();
      if (o_.robust_check) {
        chi2_before_ = total_chi2();
        poses_before_ = graph_.nodes;
      }
    }
    graph_.insertEdge(key.first, key.second, mrpt::poses::CPosePDFGaussianInf(r.pose, information_));
    closures_.push_back({c, id, r.goodness});
    const auto t0 = clock_type::now();
    const bool linked = rm_.add_loop_closure(c, id);  // false: c and id were linked already
    t_.regionmem += us_since(t0);
    closure_edges_.push_back({std::prev(graph_.edges.equal_range(key).second), linked});  // a multimap inserts last
    optimise();
  }

  /// The whole graph optimised (Levenberg-Marquardt, SPA); the moved poses back to regionmem.
  void optimise() {
    auto t0 = clock_type::now();
    mrpt::graphslam::TResultInfoSpaLevMarq info;
    mrpt::containers::yaml lm;
    lm["max_iterations"] = 30;
    mrpt::graphslam::optimize_graph_spa_levmarq(graph_, info, nullptr, lm);
    t_.optimise += us_since(t0);
    ++t_.optimisations;
    t0 = clock_type::now();
    give_poses_back();
    t_.regionmem += us_since(t0);
  }

  /// Testing (--inject-wrong-closures): a wrong closure from keyframe `id` to a WM candidate at least
  /// --min-gap keyframes older and inject_min_m away in the current estimate (drawn uniformly by
  /// id with the seeded generator), with the measurement "the same pose", accepted through
  /// close_loop() like a verified one; the memory step sees it as the accepted hypothesis when the
  /// search accepted nothing.
  void inject_closure(Id id, const CPose2D& pose, Search& found) {
    std::vector<Id> far;
    rm_.for_each_candidate([&](Id c) {
      const CPose2D d = pose_of(c) - pose;
      if (c + static_cast<Id>(o_.min_gap) <= id && std::hypot(d.x(), d.y()) >= o_.inject_min_m && !rm_.graph().linked(c, id))
        far.push_back(c);
    });
    if (far.empty()) return;
    std::sort(far.begin(), far.end());
    const Id c = far[static_cast<std::size_t>(inject_rng_() % far.size())];
    close_loop(c, id, IcpResult{CPose2D(0, 0, 0), 0.0});
    injected_.push_back({c, id, 0.0});
    if (!found.accepted) found = Search{c, true};
  }

  /// χ² of a closure's residual at the current estimate: e = z⁻¹ ⊕ (x_a⁻¹ ⊕ x_b) as (x, y, θ),
  /// eᵀ Ω e with the edge's information matrix Ω.
  [[nodiscard]] double chi2_of(const ClosureEdge& c) const { return chi2_of(*c.edge); }
  [[nodiscard]] double chi2_of(const mrpt::graphs::CNetworkOfPoses2DInf::edges_map_t::value_type& entry) const {
    const auto& [key, edge] = entry;
    const CPose2D e = (pose_of(static_cast<Id>(key.second)) - pose_of(static_cast<Id>(key.first))) - edge.mean;
    const Eigen::Vector3d v(e.x(), e.y(), wrap(e.phi()));
    return v.dot(edge.cov_inv.asEigen() * v);
  }

  /// χ² of the whole pose graph at the current estimate (every edge's eᵀ Ω e).
  [[nodiscard]] double total_chi2() const {
    double x = 0;
    for (const auto& e : graph_.edges) x += chi2_of(e);
    return x;
  }

  /// 7. (--robust-check) After a keyframe that closed loops, two χ² tests at p = 0.99 (chi2_99):
  /// (a) the keyframe's k new closures: the optimised graph's χ² minus its χ² before them (the
  /// closures add 3k residual dimensions and no variable) must be <= χ²(3k, 0.99); while it is not,
  /// the new closure with the largest χ² is taken back and the graph optimised again (a wrong
  /// closure far along a chain passes (b): the chain absorbs it, but not (a)); (b) while the closure
  /// with the largest own χ² fails χ² <= χ²(3, 0.99) = 11.345, it is taken back likewise. Taking
  /// back: its edge leaves the pose graph (for (a), the poses return to those before the keyframe's
  /// closures first), rm.remove_link() (after decide()) takes it out of
  /// regionmem; the host keeps no region state, so the returned Removal needs nothing applied.
  void take_back_closures() {
    while (closures_.size() > first_new_) {
      const std::size_t k = closures_.size() - first_new_;
      const double delta = total_chi2() - chi2_before_;
      delta_chi2_.push_back({{"keyframe", closures_.back().b}, {"closures", k}, {"delta_chi2", delta}});
      if (delta <= chi2_99(3 * k)) break;
      take_back(worst_closure(first_new_), "delta");
    }
    while (!closures_.empty()) {
      const std::size_t worst = worst_closure(0);
      if (chi2_of(closure_edges_[worst]) <= chi2_99(3)) return;
      take_back(worst, "residual");
    }
  }
  /// The closure with the largest own χ² among closures_[from..].
  [[nodiscard]] std::size_t worst_closure(std::size_t from) const {
    std::size_t worst = from;
    for (std::size_t i = from + 1; i < closures_.size(); ++i)
      if (chi2_of(closure_edges_[i]) > chi2_of(closure_edges_[worst])) worst = i;
    return worst;
  }
  /// χ²(ν, 0.99): the table for ν = 3, 6; Wilson–Hilferty's approximation beyond.
  static double chi2_99(std::size_t nu) {
    if (nu == 3) return 11.345;
    if (nu == 6) return 16.812;
    const double v = static_cast<double>(nu), h = 2.0 / (9.0 * v);
    return v * std::pow(1.0 - h + 2.3263 * std::sqrt(h), 3);
  }
  /// Closure i leaves the pose graph and regionmem; the graph is optimised again (test (a): from the
  /// poses before the keyframe's closures, so that a wrong closure leaves no trace in the estimate).
  void take_back(std::size_t i, const char* test) {
    const Closure c = closures_[i];
    const double chi2 = chi2_of(closure_edges_[i]);
    if (test == std::string_view("delta")) graph_.nodes = poses_before_;
    graph_.edges.erase(closure_edges_[i].edge);
    if (closure_edges_[i].linked) {
      const auto t0 = clock_type::now();
      (void)rm_.remove_link(c.a, c.b);
      t_.regionmem += us_since(t0);
    }
    const bool injected =
        std::any_of(injected_.begin(), injected_.end(), [&](const Closure& x) { return x.a == c.a && x.b == c.b; });
    removed_.push_back({c, chi2, injected, test});
    closures_.erase(closures_.begin() + static_cast<std::ptrdiff_t>(i));
    closure_edges_.erase(closure_edges_.begin() + static_cast<std::ptrdiff_t>(i));
    optimise();
  }

  /// The robust check's and the injection's fields of the report (null when both are off).
  Json robust_json() const {
    if (!o_.robust_check && o_.inject == 0) return Json();
    Json inj = Json::array(), rem = Json::array();
    for (const auto& c : injected_) inj.push_back({c.a, c.b});
    std::size_t removed_injected = 0;
    for (const auto& r : removed_) {
      rem.push_back({{"a", r.closure.a}, {"b", r.closure.b}, {"chi2", r.chi2}, {"test", r.test}, {"injected", r.injected}});
      removed_injected += r.injected;
    }
    return {{"robust_check", o_.robust_check},
            {"tests", "p = 0.99: (a) a keyframe's k closures raise the graph's chi2 by <= chi2(3k); (b) every "
                      "closure's residual (x, y, theta) has chi2 <= chi2(3) = 11.345 (its information matrix)"},
            {"delta_chi2", delta_chi2_},
            {"inject_seed", o_.inject_seed},
            {"injected", inj},
            {"removed", rem},
            {"removed_injected", removed_injected},
            {"removed_true", removed_.size() - removed_injected},
            {"injected_kept", injected_.size() - removed_injected}};
  }

  /// Only the poses that moved by more than the tolerance from the pose regionmem holds.
  void give_poses_back() {
    std::vector<typename Memory::PoseUpdate> up;
    for (const auto& [id, p] : graph_.nodes) {
      const PoseNode2d& held = rm_.graph().node(static_cast<Id>(id));
      if (std::hypot(p.x() - held.position.x(), p.y() - held.position.y()) <= o_.pose_tol_m &&
          std::abs(deg(wrap(p.phi() - held.heading))) <= o_.pose_tol_deg)
        continue;
      up.push_back({static_cast<Id>(id), Eigen::Vector2d(p.x(), p.y()), p.phi()});
    }
    t_.poses_passed += up.size();
    const auto t0 = clock_type::now();
    rm_.update_poses(up);
    t_.update_poses += us_since(t0);
  }

  /// Where a reference closure ending here was missed: memory (no node near its old end in WM)
  /// or search (in WM but not ranked / verified / accepted).
  void book_misses(Id id) {
    for (const auto& ref : reference_) {
      if (ref.b != id) continue;
      bool found = false;
      for (const auto& c : closures_)
        if (same_pair(c, ref)) found = true;
      if (found) continue;
      bool in_wm = false;
      rm_.for_each_candidate([&](Id c) { in_wm |= std::abs(c - ref.a) <= pair_tolerance; });
      misses_.push_back({{"a", ref.a}, {"b", ref.b}, {"cause", in_wm ? "search" : "memory"}});
    }
  }

  /// 5. The memory step; 6. the continual model learns an older node with its current region; then
  /// the decision applied to the scans (LTM on disk).
  void memory_step(Id id, const Search& found) {
    const auto t0 = clock_type::now();
    const auto d = rm_.decide(found.hypothesis, found.accepted);
    retrieved_ += d.retrieved.size();
    transferred_ += d.transferred.size();
    loads_.push_back(static_cast<double>(d.retrieved.size()));
    if (static_cast<std::size_t>(id) >= learn_delay_) {
      const Id u = id - static_cast<Id>(learn_delay_);
      const Keyframe& k = kfs_[static_cast<std::size_t>(u)];
      rm_.predictor().model.add(u, k.resident() ? k.descriptor : resident_copy(u).descriptor, rm_.region_of(u));
    }
    if ((static_cast<std::size_t>(id) + 1) % refresh_every_ == 0 && rm_.predictor().size() > 0)
      rm_.predictor().model.refresh();
    t_.regionmem += us_since(t0);
    max_wm_ = std::max(max_wm_, rm_.memory().wm_size());
    if (o_.rehearsal && id > 0) rehearse(id);
    if (ltm_) apply_to_disk(d);
  }

  /// 5b. (--rehearsal) RTAB-Map's rehearsal weight rule (corelib/src/Memory.cpp at fa31aff:
  /// Memory::rehearsal calls Memory::rehearsalMerge; incremental mapping,
  /// Mem/RehearsalWeightIgnoredWhileMoving = false, Mem/RehearsalIdUpdatedToNewOne = false): when the
  /// new keyframe's similarity to the previous one (the newest STM node) is >= Mem/RehearsalSimilarity
  /// (0.6) and the robot moved (the previous pose in the new one's frame, as RTAB-Map's neighbour link
  /// holds it, beyond RGBD/LinearUpdate 0.1 m on x or y or RGBD/AngularUpdate 0.1 rad in heading),
  /// "update only weights": weight(prev) = weight(new) + weight(prev) + 1 and weight(new) = 0
  /// (--rehearsal-weight-to new: the older Memory::rehearsal's weight(new) = weight(prev) +
  /// weight(new) + 1, weight(prev) = 0). When it did not move, RTAB-Map merges the two
  /// (rm.merge_nodes), which the keyframe rule (>= 0.5 m or >= 15°) never lets happen here. The
  /// similarity is the host's descriptor cosine (RTAB-Map compares visual words). After decide():
  /// the memory tracks the new keyframe only then.
  void rehearse(Id id) {
    const Keyframe& cur = kfs_[static_cast<std::size_t>(id)];
    const Keyframe& prev = kfs_[static_cast<std::size_t>(id - 1)];
    if (!cur.resident() || !prev.resident() || cur.pts.empty() || prev.pts.empty()) return;
    const float sim = mrpt_host::similarity(cur.descriptor, prev.descriptor);
    ++rehearsal_pairs_;
    lowest_similarity_ = std::min(lowest_similarity_, static_cast<double>(sim));
    if (sim < 0.6f) return;
    const CPose2D back = prev.odometry - cur.odometry;  // the previous pose in the new one's frame
    if (!(std::abs(back.x()) > 0.1 || std::abs(back.y()) > 0.1 || std::abs(wrap(back.phi())) > 0.1))
      throw std::logic_error("keyframe " + std::to_string(id) + " did not move: the rehearsal merge is not implemented");
    const auto t0 = clock_type::now();
    const int sum = rm_.memory().weight_of(id - 1) + rm_.memory().weight_of(id) + 1;
    rm_.set_weight(o_.rehearsal_to_previous ? id : id - 1, 0);
    rm_.set_weight(o_.rehearsal_to_previous ? id - 1 : id, sum);
    t_.regionmem += us_since(t0);
    ++weight_transfers_;
    std::size_t weighted = 0;
    rm_.for_each_candidate([&](Id w) { weighted += rm_.memory().weight_of(w) > 0; });  // the WM nodes
    max_weighted_wm_ = std::max(max_weighted_wm_, weighted);
  }

  /// d.transferred: written to the file (first time only), dropped from RAM; d.retrieved: read back.
  template <class Decision>
  void apply_to_disk(const Decision& d) {
    auto t0 = clock_type::now();
    bool open = false;
    for (const Id v : d.transferred) {
      Keyframe& k = kfs_[static_cast<std::size_t>(v)];
      if (!k.resident()) continue;
      if (!k.stored) {
        if (!std::exchange(open, true)) ltm_->store.begin();
        ltm_->store.put(v, xyz_of(*k.points), k.descriptor);
        k.stored = true;
        ++ltm_->rows_written;
      }
      k.points.reset();
      std::vector<mrpt_host::Point2>().swap(k.pts);
      std::vector<float>().swap(k.descriptor);
      --ltm_->resident;
    }
    if (open) ltm_->store.commit();
    ltm_->write_ms.push_back(ms_since(t0));
    t0 = clock_type::now();
    for (const Id v : d.retrieved) {
      Keyframe& k = kfs_[static_cast<std::size_t>(v)];
      if (k.resident()) continue;
      const mrpt_host::StoredScan s = ltm_->store.get(v);
      set_points(k, s.xyz);
      k.descriptor = s.descriptor;
      ++ltm_->scans_loaded;
      ltm_->max_resident = std::max(ltm_->max_resident, ++ltm_->resident);
    }
    ltm_->load_ms.push_back(ms_since(t0));
  }

  /// Every keyframe's points (those on disk read back): for the pictures after the run.
  ScanPoints all_points() {
    ScanPoints out;
    for (std::size_t k = 0; k < kfs_.size(); ++k)
      out.push_back(kfs_[k].resident() ? kfs_[k].pts : resident_copy(static_cast<Id>(k)).pts);
    return out;
  }

  /// The run's fields of the report: parameters, closures, rejections, memory and its loads.
  Json run_json() const {
    Json j;
    j["rawlog"] = o_.rawlog;
    j["policy"] = o_.policy;
    j["capacity"] = unbounded_ ? Json() : Json(o_.capacity);
    j["stm_size"] = o_.stm;
    j["predictor"] = "ContinualRegionPredictor (on-line; learn delay 10, refresh every 10)";
    j["scans"] = scans_.size();
    j["keyframes"] = kfs_.size();
    j["parameters"] = {{"keyframe_m", o_.kf_dist},          {"keyframe_deg", deg(o_.kf_angle)},
                       {"min_gap_keyframes", o_.min_gap},   {"verify_top", o_.verify},
                       {"icp_goodness_min", o_.goodness},   {"consistency_m", o_.consistency_m}, {"consistency_frac", o_.consistency_frac},
                       {"pair_tolerance_keyframes", pair_tolerance},
                       {"pose_tolerance_m", o_.pose_tol_m}, {"pose_tolerance_deg", o_.pose_tol_deg}};
    j["closures_accepted"] = closures_.size();
    j["closures"] = Json::array();
    for (const auto& c : closures_) j["closures"].push_back({c.a, c.b, c.goodness});
    j["rejected_goodness"] = rejected_goodness_;
    j["rejected_consistency"] = rejected_consistency_;
    j["rejected_ambiguous"] = rejected_ambiguous_;
    j["odometry_icp_fallbacks"] = odo_icp_fallback_;
    j["retrieved"] = retrieved_;
    j["transferred"] = transferred_;
    j["max_wm"] = max_wm_;
    j["regions"] = rm_.clusterer().region_count();
    j["max_loads"] = row_.max_loads;
    j["budget"] = budget_json();
    j["loads_per_step"] = summary_json(summarize_steps(loads_));
    j["loads_total"] = retrieved_;
    j["ltm_on_disk"] = ltm_json();
    if (o_.robust_check || o_.inject > 0) j["wrong_closures"] = robust_json();
    if (o_.rehearsal)
      j["rehearsal"] = {{"rule", o_.rehearsal_to_previous
                                     ? "RTAB-Map Memory::rehearsalMerge at fa31aff, robot moving: weight(prev) += "
                                       "weight(new) + 1, weight(new) = 0"
                                     : "an older RTAB-Map Memory::rehearsal, robot moving: weight(new) += "
                                       "weight(prev) + 1, weight(prev) = 0"},
                        {"weight_to", o_.rehearsal_to_previous ? "previous" : "new"},
                        {"max_weighted_wm", max_weighted_wm_},
                        {"similarity_min", 0.6},
                        {"pairs_compared", rehearsal_pairs_},
                        {"lowest_similarity", lowest_similarity_},
                        {"weight_transfers", weight_transfers_},
                        {"merges", 0}};
    return j;
  }
  Json budget_json() const {
    const auto& b = o_.budget;
    return {{"max_loads", row_.max_loads},
            {"uncapped", row_.max_loads == 0},
            {"region_order", std::string(memory::to_string(b.region_order))},
            {"control_seed", row_.control_seed},
            {"rtabmap_raised", {{"max_retrieved", b.raised_retrieved}, {"max_local_retrieved", b.raised_local_retrieved}}}};
  }
  Json ltm_json() const {
    if (!ltm_) return Json();
    return {{"file", ltm_->file},
            {"load_ms_per_keyframe", summary_json(summarize_steps(ltm_->load_ms))},
            {"load_ms_total", summarize_steps(ltm_->load_ms).total},
            {"write_ms_per_keyframe", summary_json(summarize_steps(ltm_->write_ms))},
            {"rows_written", ltm_->rows_written},
            {"scans_loaded", ltm_->scans_loaded},
            {"reads_outside_retrieval", ltm_->extra_reads},
            {"max_scans_in_ram", ltm_->max_resident}};
  }
  Json cost_json() const {
    const double n = static_cast<double>(std::max<std::size_t>(1, t_.keyframes));
    return {{"regionmem", t_.regionmem / n},
            {"update_poses", t_.update_poses / n},
            {"descriptor", t_.descriptor / n},
            {"ranking", t_.ranking / n},
            {"icp_odometry", t_.icp_odometry / n},
            {"icp_verify", t_.icp_verify / n},
            {"optimise", t_.optimise / n},
            {"candidates_compared", static_cast<double>(t_.compared) / n},
            {"icp_runs", static_cast<double>(t_.icp_runs) / n},
            {"optimisations", t_.optimisations}};
  }
};

/// Steps 0-6 over every laser scan of the log (read as a stream: the log is never held in RAM).
template <class Policy>
Json run(const Options& o, Policy policy, const eval::detail::ReplayRow& row) {
  mrpt::io::CFileGZInputStream in;
  if (!in.open(o.rawlog)) throw std::runtime_error("cannot read rawlog '" + o.rawlog + "'");
  auto archive = mrpt::serialization::archiveFrom(in);
  Slam<Policy> slam(o, std::move(policy), row);
  std::optional<CPose2D> odometry;
  mrpt::obs::CActionCollection::Ptr action;
  mrpt::obs::CSensoryFrame::Ptr frame;
  mrpt::obs::CObservation::Ptr obs;
  std::size_t entry = 0;
  while (mrpt::obs::CRawlog::getActionObservationPairOrObservation(archive, action, frame, obs, entry)) {
    if (!obs) throw std::runtime_error("rawlog '" + o.rawlog + "': entry " + std::to_string(entry) +
                                       " is not an observation (the host reads observation-only rawlogs)");
    if (auto od = std::dynamic_pointer_cast<mrpt::obs::CObservationOdometry>(obs)) {
      odometry = od->odometry;
      continue;
    }
    const auto scan = std::dynamic_pointer_cast<mrpt::obs::CObservation2DRangeScan>(obs);
    if (!scan || !odometry) continue;
    if (o.max_scans && slam.scans() >= o.max_scans) break;
    slam.scan(*scan, *odometry);
  }
  return slam.report();
}

/// Runs the row named o.policy: a host mode, a registered policy or one of the replay's control
/// rows (eval::detail::control_rows), configured by o.budget. An oracle row is refused: it needs
/// the node's true region, and the MRPT logs have no ground-truth poses.
Json run_named(const Options& o) {
  if (o.policy == mode_none || o.policy == mode_odometry)  // no loop search (memory unbounded)
    return run(o, memory::UnboundedPolicy{}, eval::detail::ReplayRow{eval::ReplayScores::predictor, 0, 1});
  const auto names = eval::replay_policy_names();
  if (std::find(names.begin(), names.end(), o.policy) == names.end())
    throw invalid_argument("unknown --policy '" + o.policy + "' (" + eval::detail::replay_policy_list() +
                           ", or the host modes none, odometry)");
  Json j;
  eval::detail::with_replay_policy(o.policy, o.budget, [&](auto policy, const eval::detail::ReplayRow& row) {
    if (row.scores == eval::ReplayScores::oracle)
      throw invalid_argument("--policy '" + o.policy +
                             "' is an oracle (the true region from ground-truth poses); the MRPT logs have none");
    j = run(o, std::move(policy), row);
  });
  return j;
}

constexpr const char* usage_text =
    "regionmem-mrpt-graphslam --rawlog FILE --policy P [--capacity N]\n"
    "  [--stm 10] [--max-scans K] [--reference UNBOUNDED.json] [--clf aces.clf --relations aces.relations]\n"
    "  [--out REPORT.json] [--svg MAP.svg] [--map MAP.json] [--goodness 0.8] [--min-gap 30] [--verify 3]\n"
    "  [--consistency-m 1] [--consistency-frac 0.02] [--pose-tolerance-m 0.001] [--pose-tolerance-deg 0.01]\n"
    "  [--max-loads K (LTM loads per step; 0 = uncapped)] [--region-order oldest-first|spread|linked]\n"
    "  [--control-seed S (random)] [--raised-retrieved 7 --raised-local-retrieved 6 (rtabmap-raised)]\n"
    "  [--ltm-on-disk FILE.sqlite (LTM scans on disk, WM scans in RAM)]\n"
    "  [--rehearsal (RTAB-Map's rehearsal weights) [--rehearsal-weight-to previous|new (new: an older rule)]]\n"
    "  [--robust-check (take back closures failing chi2 tests at p = 0.99 after optimising)]\n"
    "  [--inject-wrong-closures K --inject-seed S (testing: K wrong closures accepted)]\n"
    "  P: a policy of the registry, a control row of regionmem-replay (an unknown P lists both; the oracle\n"
    "  row is refused: the logs have no ground truth) or a host mode (none, odometry).\n"
    "  MRPT laser graph-SLAM with regionmem's working memory; JSON report on stdout";

/// --rehearsal [--rehearsal-weight-to previous|new], --robust-check and --inject-wrong-closures K
/// [--inject-seed S].
void parse_test_options(const cli::Args& args, Options& o) {
  o.robust_check = args.has("--robust-check");
  o.rehearsal = args.has("--rehearsal");
  const std::string to = args.get("--rehearsal-weight-to");
  if (!to.empty() && to != "previous" && to != "new")
    throw cli::Args::usage_error("--rehearsal-weight-to expects previous or new, got '" + to + "'");
  o.rehearsal_to_previous = to != "new";
  const long long k = args.integer("--inject-wrong-closures", 0), seed = args.integer("--inject-seed", 1);
  if (k < 0 || k > 100000) throw cli::Args::usage_error("--inject-wrong-closures must be in [0, 1e5]");
  if (seed < 0) throw cli::Args::usage_error("--inject-seed must be >= 0");
  o.inject = static_cast<std::size_t>(k);
  o.inject_seed = static_cast<std::uint64_t>(seed);
}

int body(int argc, char** argv) {
  const cli::Args args(argc, argv,
                       {"--rawlog", "--policy", "--capacity", "--stm", "--max-scans", "--reference", "--clf",
                        "--relations", "--out", "--svg", "--map", "--goodness", "--min-gap", "--verify", "--consistency-m",
                        "--consistency-frac", "--pose-tolerance-m", "--pose-tolerance-deg", "--max-loads",
                        "--region-order", "--control-seed", "--raised-retrieved", "--raised-local-retrieved",
                        "--ltm-on-disk", "--inject-wrong-closures", "--inject-seed", "--rehearsal-weight-to"},
                       {"--robust-check", "--rehearsal"});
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
  o.ltm_file = args.get("--ltm-on-disk");
  const long long max_loads = args.integer("--max-loads", 0), seed = args.integer("--control-seed", 1),
                  raised = args.integer("--raised-retrieved", 7), raised_local = args.integer("--raised-local-retrieved", 6);
  if (max_loads < 0 || max_loads > 1000000) throw cli::Args::usage_error("--max-loads must be in [0, 1e6] (0 = uncapped)");
  if (seed < 0) throw cli::Args::usage_error("--control-seed must be >= 0");
  if (raised < 0 || raised > 1000 || raised_local < 0 || raised_local > 1000)
    throw cli::Args::usage_error("--raised-retrieved and --raised-local-retrieved must be in [0, 1000]");
  o.budget.max_loads = static_cast<std::size_t>(max_loads);
  o.budget.control_seed = static_cast<std::uint64_t>(seed);
  o.budget.raised_retrieved = static_cast<std::size_t>(raised);
  o.budget.raised_local_retrieved = static_cast<std::size_t>(raised_local);
  o.budget.region_order = memory::region_order_from_string(args.get("--region-order", "oldest-first"));
  parse_test_options(args, o);
  const Json j = run_named(o);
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
