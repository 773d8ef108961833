// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the DistanceMetric concept and the Euclidean metric.
//
// Concept `DistanceMetric<M, P>`
//   Valid expressions: `m.distance(a, b)` -> convertible to double, for positions a, b of type P.
//   Optional:          `m.squared_distance(a, b)` -> double, equal to distance(a, b)^2 but cheaper
//                      (no square root). regionmem::squared_distance(m, a, b) uses it when present
//                      and squares distance() otherwise, so the metric stays apart from how the
//                      clusterer computes with it (the nanoflann adaptor habit).
//   Laws (checked for every shipped metric by the property tests, and stated for host metrics):
//     distance(a, b) >= 0; distance(a, a) == 0; distance(a, b) == distance(b, a);
//     distance(a, c) <= distance(a, b) + distance(b, c).
//   Complexity: expected O(dimension); a host metric (e.g. geodesic on a road graph) may cost more.
//   Thread-safety: const calls must be safe to run concurrently.
#pragma once

#include <cmath>
#include <concepts>

#include "regionmem/graph/node.hpp"
#include "regionmem/version.hpp"

REGIONMEM_BEGIN_NAMESPACE

template <class M, class P>
concept DistanceMetric = requires(const M& m, const P& a, const P& b) {
  { m.distance(a, b) } -> std::convertible_to<double>;
};

template <class M, class P>
concept HasSquaredDistance = DistanceMetric<M, P> && requires(const M& m, const P& a, const P& b) {
  { m.squared_distance(a, b) } -> std::convertible_to<double>;
};

/// distance(a, b)^2 through the metric's fast form when it has one.
template <class M, class P>
requires DistanceMetric<M, P>
[[nodiscard]] double squared_distance(const M& m, const P& a, const P& b) {
  if constexpr (HasSquaredDistance<M, P>) {
    return static_cast<double>(m.squared_distance(a, b));
  } else {
    const double d = static_cast<double>(m.distance(a, b));
    return d * d;
  }
}

/// Euclidean distance between fixed-size Eigen positions of any dimension.
struct Euclidean {
  template <class P>
  requires std::is_base_of_v<Eigen::MatrixBase<P>, P>
  [[nodiscard]] double distance(const P& a, const P& b) const { return std::sqrt(squared_distance(a, b)); }
  template <class P>
  requires std::is_base_of_v<Eigen::MatrixBase<P>, P>
  [[nodiscard]] double squared_distance(const P& a, const P& b) const {
    return static_cast<double>((a - b).squaredNorm());
  }
};

static_assert(DistanceMetric<Euclidean, Eigen::Vector2d> && HasSquaredDistance<Euclidean, Eigen::Vector3f>);

REGIONMEM_END_NAMESPACE
