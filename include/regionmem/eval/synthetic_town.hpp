// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the built-in synthetic trajectory — a drive through a small grid town with several
// large loops, so that demos and tests need no data.
//
// The town is a grid of streets (`blocks_x` x `blocks_y` blocks of `block_size` metres). The route
// drives `loops` counter-clockwise circuits around rectangles of blocks drawn from the seed, joined
// by shortest street paths, and ends by driving the first circuit again, so it revisits streets in
// the same direction at several time scales (and some in the opposite direction). Poses come at
// `rate_hz` (10 Hz, like KITTI), at constant `speed`; heading is the direction of travel.
// Deterministic for a seed on every platform (splitmix64 of core/random.hpp, no std distributions).
// Complexity: O(poses). Throws invalid_argument for impossible parameters.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "regionmem/core/error.hpp"
#include "regionmem/core/random.hpp"
#include "regionmem/io/trajectory.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

struct SyntheticTownParams {
  std::uint64_t seed = 1;
  int blocks_x = 6;           ///< blocks along x
  int blocks_y = 5;           ///< blocks along y
  double block_size = 120.0;  ///< metres between parallel streets
  int loops = 4;              ///< circuits before the first one is driven again
  double speed = 10.0;        ///< metres per second
  double rate_hz = 10.0;      ///< poses per second
  void validate() const {
    if (blocks_x < 2 || blocks_y < 2 || blocks_x > 1000 || blocks_y > 1000)
      throw invalid_argument("SyntheticTownParams: blocks_x and blocks_y must be in [2, 1000], got " +
                             std::to_string(blocks_x) + " x " + std::to_string(blocks_y));
    if (!(block_size > 0) || !std::isfinite(block_size))
      throw invalid_argument("SyntheticTownParams: block_size must be finite and > 0");
    if (loops < 1 || loops > 10000) throw invalid_argument("SyntheticTownParams: loops must be in [1, 10000]");
    if (!(speed > 0) || !std::isfinite(speed)) throw invalid_argument("SyntheticTownParams: speed must be > 0");
    if (!(rate_hz > 0) || !std::isfinite(rate_hz)) throw invalid_argument("SyntheticTownParams: rate_hz must be > 0");
  }
};

/// The town drive as one session of stamped poses (not yet subsampled: read it at 1 Hz by keeping
/// every rate_hz-th pose, as the KITTI reader does).
[[nodiscard]] inline io::Trajectory synthetic_town(const SyntheticTownParams& p) {
  p.validate();
  HashStream rng = splitmix64(p.seed);
  using P = Eigen::Vector2i;  // grid intersection
  std::vector<P> corners;     // route as grid intersections, consecutive ones on one street
  auto go_to = [&](const P& target) {
    if (corners.empty()) {
      corners.push_back(target);
      return;
    }
    P at = corners.back();
    if (at.x() != target.x()) corners.push_back(P(target.x(), at.y()));
    if (corners.back() != target) corners.push_back(target);
  };
  std::vector<std::array<int, 4>> rects;  // x0, y0, x1, y1
  for (int i = 0; i < p.loops; ++i) {
    const int x0 = rng.uniform_int(0, p.blocks_x - 2), y0 = rng.uniform_int(0, p.blocks_y - 2);
    const int x1 = rng.uniform_int(x0 + 2 <= p.blocks_x ? x0 + 2 : x0 + 1, p.blocks_x);
    const int y1 = rng.uniform_int(y0 + 2 <= p.blocks_y ? y0 + 2 : y0 + 1, p.blocks_y);
    rects.push_back({x0, y0, x1, y1});
  }
  rects.push_back(rects.front());
  for (const auto& r : rects) {  // counter-clockwise circuit from the lower-left corner
    go_to(P(r[0], r[1]));
    go_to(P(r[2], r[1]));
    go_to(P(r[2], r[3]));
    go_to(P(r[0], r[3]));
    go_to(P(r[0], r[1]));
  }
  io::Trajectory t;
  t.name = "synthetic-town";
  io::TrajectorySession s;
  s.id = 1;
  const double step = p.speed / p.rate_hz;
  double carried = 0.0;  // distance already travelled past the last pose
  std::size_t k = 0;
  for (std::size_t i = 0; i + 1 < corners.size(); ++i) {
    const Eigen::Vector2d a = corners[i].cast<double>() * p.block_size;
    const Eigen::Vector2d b = corners[i + 1].cast<double>() * p.block_size;
    const double len = (b - a).norm();
    if (len == 0.0) continue;
    const Eigen::Vector2d dir = (b - a) / len;
    const double heading = std::atan2(dir.y(), dir.x());
    double d = carried;
    for (; d < len; d += step) {
      io::StampedPose pose;
      pose.stamp = static_cast<double>(k++) / p.rate_hz;
      pose.position = a + dir * d;
      pose.heading = heading;
      s.poses.push_back(pose);
    }
    carried = d - len;
  }
  t.sessions.push_back(std::move(s));
  return t;
}

[[nodiscard]] inline io::Trajectory synthetic_town(std::uint64_t seed) {
  SyntheticTownParams p;
  p.seed = seed;
  return synthetic_town(p);
}

/// Keeps one pose per `1 / node_rate_hz` seconds, like TrajectoryReadOptions::node_rate_hz does for
/// the file readers. Throws invalid_argument for a non-positive rate.
[[nodiscard]] inline io::Trajectory subsample(const io::Trajectory& t, double node_rate_hz) {
  if (!(node_rate_hz > 0) || !std::isfinite(node_rate_hz))
    throw invalid_argument("subsample: node_rate_hz must be finite and > 0, got " + std::to_string(node_rate_hz));
  const double period = 1.0 / node_rate_hz;
  io::Trajectory out;
  out.name = t.name;
  for (const auto& s : t.sessions) {
    io::TrajectorySession o;
    o.id = s.id;
    double last = 0.0;
    for (std::size_t i = 0; i < s.poses.size(); ++i)
      if (io::detail::keeps_pose(i == 0, s.poses[i].stamp, last, period)) {
        o.poses.push_back(s.poses[i]);
        last = s.poses[i].stamp;
      }
    out.sessions.push_back(std::move(o));
  }
  return out;
}

}  // namespace eval
REGIONMEM_END_NAMESPACE
