// SPDX-License-Identifier: BSD-3-Clause
// regionmem::eval — geometric verification of a loop closure by registering two observations,
// from the observations only: no pose is read. An observation is a set of labelled ground-plane
// points in the sensor's frame: a LiDAR scan's semantic objects (label = class,
// eval/lidar_objects.hpp) or the landmarks a camera view sees (label = appearance, so repeated
// texture — an aliased template — matches as it fools a real matcher; eval/appearance.hpp).
//
// Model: a rigid ground-plane transform T (yaw + translation) with p_query ≈ T · p_candidate for
// matching points. Hypotheses: every pair of candidate points at least `min_pair_separation`
// apart, matched with every pair of query points with the same two labels
// whose separation agrees within 2·inlier_threshold (a 2-point minimal set; the separation test
// prunes most of them), in a fixed order. Score: the number of candidate objects whose
// transformed position has an unused query object of the same class within `inlier_threshold`
// (greedy one-to-one, candidate order). The best hypothesis (most inliers, then smaller residual)
// is refined by least squares on its inliers (2-D Kabsch) and rescored.
// Acceptance: inliers >= min_inliers and inliers >= min_inlier_ratio · min(|query|, |candidate|).
// Pair lookup by label is a scan: meant for tens of points per observation.
// The result carries the relative transform; ground truth can only score it.
// Cost O(H · n_q · n_c) with H <= max_hypotheses. Deterministic (no random sampling).
// Failure modes: invalid_argument for invalid parameters. Thread-safety: a pure function.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "regionmem/core/error.hpp"
#include "regionmem/eval/lidar_objects.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

struct RegistrationParams {
  double inlier_threshold = 0.5;  ///< metres
  std::size_t min_inliers = 7;
  double min_inlier_ratio = 0.7;       ///< of the smaller object set
  double min_pair_separation = 2.0;    ///< metres: closer pairs give a badly conditioned yaw
  std::size_t max_hypotheses = 20000;  ///< 2-point hypotheses scored at most
  void validate() const {
    if (!(inlier_threshold > 0) || !std::isfinite(inlier_threshold))
      throw invalid_argument("RegistrationParams: inlier_threshold must be finite and > 0");
    if (min_inliers < 2) throw invalid_argument("RegistrationParams: min_inliers must be >= 2");
    if (!(min_inlier_ratio >= 0 && min_inlier_ratio <= 1))
      throw invalid_argument("RegistrationParams: min_inlier_ratio must be in [0, 1]");
    if (!(min_pair_separation >= 0) || !std::isfinite(min_pair_separation))
      throw invalid_argument("RegistrationParams: min_pair_separation must be finite and >= 0");
    if (max_hypotheses == 0) throw invalid_argument("RegistrationParams: max_hypotheses must be >= 1");
  }
};

/// A ground-plane rigid transform: p' = R(yaw) p + t.
struct Rigid2d {
  double yaw = 0;
  Eigen::Vector2d t = Eigen::Vector2d::Zero();
  [[nodiscard]] Eigen::Vector2d operator()(const Eigen::Vector2d& p) const noexcept {
    const double c = std::cos(yaw), s = std::sin(yaw);
    return {c * p.x() - s * p.y() + t.x(), s * p.x() + c * p.y() + t.y()};
  }
};

/// One observed point: a label (class, appearance id) and a ground-plane position in the
/// observer's frame (m).
struct LabelledPoint {
  std::uint64_t label = 0;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
};

/// A scan's objects as labelled points (label = class, position = ground-plane x, y).
[[nodiscard]] inline std::vector<LabelledPoint> labelled_points(std::span<const SemanticObject> objects) {
  std::vector<LabelledPoint> v;
  v.reserve(objects.size());
  for (const auto& o : objects) v.push_back({static_cast<std::uint64_t>(o.cls), o.position.head<2>()});
  return v;
}

struct RegistrationResult {
  bool accepted = false;
  std::size_t inliers = 0;
  double inlier_ratio = 0;     ///< inliers / min(|query|, |candidate|)
  double rmse = 0;             ///< of the inliers, metres
  Rigid2d candidate_to_query;  ///< p_query ≈ T · p_candidate
  std::size_t hypotheses = 0;  ///< 2-point hypotheses scored
};

namespace detail {
struct Inliers {
  std::size_t count = 0;
  double sq = 0;
};
/// Greedy one-to-one same-class matching of the transformed candidate objects; `pairs` gets
/// (query index, candidate index) of the inliers when non-null.
inline Inliers count_inliers(std::span<const LabelledPoint> q, std::span<const LabelledPoint> c, const Rigid2d& T,
                             double eps, std::vector<char>& used,
                             std::vector<std::pair<std::size_t, std::size_t>>* pairs) {
  used.assign(q.size(), 0);
  Inliers r;
  const double eps2 = eps * eps;
  for (std::size_t j = 0; j < c.size(); ++j) {
    const Eigen::Vector2d p = T(c[j].position);
    std::size_t best = q.size();
    double best_d2 = eps2;
    for (std::size_t i = 0; i < q.size(); ++i) {
      if (used[i] || q[i].label != c[j].label) continue;
      const double d2 = (q[i].position - p).squaredNorm();
      if (d2 <= best_d2) best_d2 = d2, best = i;
    }
    if (best < q.size()) {
      used[best] = 1;
      ++r.count;
      r.sq += best_d2;
      if (pairs) pairs->emplace_back(best, j);
    }
  }
  return r;
}
/// Least-squares rigid transform taking src[k] to dst[k] (2-D Kabsch); needs >= 2 pairs.
inline Rigid2d fit_rigid(const std::vector<Eigen::Vector2d>& dst, const std::vector<Eigen::Vector2d>& src) {
  Eigen::Vector2d md = Eigen::Vector2d::Zero(), ms = Eigen::Vector2d::Zero();
  for (std::size_t k = 0; k < dst.size(); ++k) md += dst[k], ms += src[k];
  md /= static_cast<double>(dst.size());
  ms /= static_cast<double>(src.size());
  double sxx = 0, sxy = 0;  // sum of cross and dot terms
  for (std::size_t k = 0; k < dst.size(); ++k) {
    const Eigen::Vector2d a = src[k] - ms, b = dst[k] - md;
    sxx += a.dot(b);
    sxy += a.x() * b.y() - a.y() * b.x();
  }
  Rigid2d T;
  T.yaw = std::atan2(sxy, sxx);
  const double c = std::cos(T.yaw), s = std::sin(T.yaw);
  T.t = md - Eigen::Vector2d(c * ms.x() - s * ms.y(), s * ms.x() + c * ms.y());
  return T;
}
}  // namespace detail

/// Registers the candidate observation onto the query observation (see the file comment).
[[nodiscard]] inline RegistrationResult register_points(std::span<const LabelledPoint> query,
                                                        std::span<const LabelledPoint> candidate,
                                                        const RegistrationParams& prm = {}) {
  prm.validate();
  RegistrationResult res;
  const std::size_t smaller = std::min(query.size(), candidate.size());
  if (smaller < 2) return res;
  std::vector<char> used;
  detail::Inliers best;
  Rigid2d best_T;
  const double eps = prm.inlier_threshold;
  const double min_sep2 = prm.min_pair_separation * prm.min_pair_separation;
  for (std::size_t a = 0; a < candidate.size() && res.hypotheses < prm.max_hypotheses; ++a)
    for (std::size_t b = a + 1; b < candidate.size() && res.hypotheses < prm.max_hypotheses; ++b) {
      const Eigen::Vector2d ca = candidate[a].position, cb = candidate[b].position;
      const Eigen::Vector2d dc = cb - ca;
      if (dc.squaredNorm() < min_sep2) continue;
      const double sep = dc.norm();
      for (std::size_t i = 0; i < query.size() && res.hypotheses < prm.max_hypotheses; ++i) {
        if (query[i].label != candidate[a].label) continue;
        for (std::size_t k = 0; k < query.size() && res.hypotheses < prm.max_hypotheses; ++k) {
          if (k == i || query[k].label != candidate[b].label) continue;
          const Eigen::Vector2d qi = query[i].position, qk = query[k].position;
          const Eigen::Vector2d dq = qk - qi;
          if (std::abs(dq.norm() - sep) > 2 * eps) continue;
          Rigid2d T;
          T.yaw = std::atan2(dq.y(), dq.x()) - std::atan2(dc.y(), dc.x());
          const double c = std::cos(T.yaw), s = std::sin(T.yaw);
          // Translation from the midpoints (the two points' errors share it).
          const Eigen::Vector2d mc = 0.5 * (ca + cb), mq = 0.5 * (qi + qk);
          T.t = mq - Eigen::Vector2d(c * mc.x() - s * mc.y(), s * mc.x() + c * mc.y());
          ++res.hypotheses;
          const auto in = detail::count_inliers(query, candidate, T, eps, used, nullptr);
          if (in.count > best.count || (in.count == best.count && in.count > 0 && in.sq < best.sq)) {
            best = in;
            best_T = T;
          }
        }
      }
    }
  if (best.count < 2) return res;
  std::vector<std::pair<std::size_t, std::size_t>> pairs;
  (void)detail::count_inliers(query, candidate, best_T, eps, used, &pairs);
  std::vector<Eigen::Vector2d> dst, src;
  for (const auto& [i, j] : pairs) {
    dst.push_back(query[i].position);
    src.push_back(candidate[j].position);
  }
  const Rigid2d refined = detail::fit_rigid(dst, src);
  const auto again = detail::count_inliers(query, candidate, refined, eps, used, nullptr);
  if (again.count > best.count || (again.count == best.count && again.sq <= best.sq)) {
    best = again;
    best_T = refined;
  }
  res.inliers = best.count;
  res.inlier_ratio = static_cast<double>(best.count) / static_cast<double>(smaller);
  res.rmse = best.count ? std::sqrt(best.sq / static_cast<double>(best.count)) : 0.0;
  res.candidate_to_query = best_T;
  res.accepted = best.count >= prm.min_inliers && res.inlier_ratio >= prm.min_inlier_ratio;
  return res;
}

/// Registers the candidate scan's objects onto the query scan's (label = class).
[[nodiscard]] inline RegistrationResult register_objects(std::span<const SemanticObject> query,
                                                         std::span<const SemanticObject> candidate,
                                                         const RegistrationParams& prm = {}) {
  const auto q = labelled_points(query), c = labelled_points(candidate);
  return register_points(q, c, prm);
}

}  // namespace eval
REGIONMEM_END_NAMESPACE
