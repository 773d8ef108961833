// SPDX-License-Identifier: BSD-3-Clause
// regionmem: trajectory readers — KITTI odometry poses, TUM files, OpenLORIS-Scene ground truth.
//
// Every reader produces one Trajectory: sessions of stamped ground-plane poses (position and
// heading). Ground plane: KITTI (t_x, t_z) with heading atan2(R_02, R_22); TUM and OpenLORIS (x, y)
// with the yaw of the unit quaternion.
//
// Failure modes: parse_error (source and 1-based line) for malformed lines, wrong column counts,
// NaN/inf or out-of-range numbers (also coordinates beyond 1e9 m), non-unit quaternions, timestamps that do not increase within a
// session, empty input or empty sessions; io_error for files that cannot be opened. A reader that
// throws returns nothing (no partial trajectory).
// Complexity: O(lines). Thread-safety: the functions are reentrant.
#pragma once

#include <cmath>
#include <cstddef>
#include <istream>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "regionmem/core/error.hpp"
#include "regionmem/io/detail/text.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io {

/// One ground-plane pose with its time.
struct StampedPose {
  double stamp = 0.0;                                  ///< seconds
  Eigen::Vector2d position = Eigen::Vector2d::Zero();  ///< metres, ground plane
  double heading = 0.0;                                ///< radians in (-pi, pi]
};

/// A continuous recording. `id` is the file's own session number (OpenLORIS `seq: N`; 1 otherwise).
struct TrajectorySession {
  int id = 1;
  std::vector<StampedPose> poses;
  [[nodiscard]] double duration() const noexcept {
    return poses.size() < 2 ? 0.0 : poses.back().stamp - poses.front().stamp;
  }
};

/// Sessions of one place, in one map frame.
struct Trajectory {
  std::string name;
  std::vector<TrajectorySession> sessions;
  [[nodiscard]] std::size_t pose_count() const noexcept {
    std::size_t n = 0;
    for (const auto& s : sessions) n += s.poses.size();
    return n;
  }
  /// The session with file id `id`; throws invalid_argument naming the ids that exist.
  [[nodiscard]] const TrajectorySession& session(int id) const {
    std::string known;
    for (const auto& s : sessions) {
      if (s.id == id) return s;
      known += (known.empty() ? "" : ", ") + std::to_string(s.id);
    }
    throw invalid_argument("trajectory '" + name + "' has no session " + std::to_string(id) + " (sessions: " + known +
                           ")");
  }
};

enum class TrajectoryFormat { kitti, tum, openloris };

/// "kitti" | "tum" | "openloris"; throws invalid_argument otherwise.
[[nodiscard]] inline TrajectoryFormat trajectory_format_from_string(std::string_view s) {
  if (s == "kitti") return TrajectoryFormat::kitti;
  if (s == "tum") return TrajectoryFormat::tum;
  if (s == "openloris") return TrajectoryFormat::openloris;
  throw invalid_argument("unknown trajectory format '" + std::string(s) + "' (expected kitti, tum or openloris)");
}

struct TrajectoryReadOptions {
  /// Keep one pose per 1/node_rate_hz seconds of trajectory time (the first pose, then the first
  /// pose at least that much later than the last kept one). 0 keeps every pose.
  double node_rate_hz = 0.0;
  /// KITTI pose files carry no times: pose i gets stamp i * kitti_frame_period (10 Hz camera).
  double kitti_frame_period = 0.1;

  void validate() const {
    if (!(node_rate_hz >= 0.0) || !std::isfinite(node_rate_hz))
      throw invalid_argument("node_rate_hz must be finite and >= 0, got " + std::to_string(node_rate_hz));
    if (!(kitti_frame_period > 0.0) || !std::isfinite(kitti_frame_period))
      throw invalid_argument("kitti_frame_period must be finite and > 0, got " + std::to_string(kitti_frame_period));
  }
};

/// Options that give one node per second (the evaluation protocol).
[[nodiscard]] inline TrajectoryReadOptions one_node_per_second() {
  TrajectoryReadOptions o;
  o.node_rate_hz = 1.0;
  return o;
}

namespace detail {

/// Yaw (rotation about z) of a unit quaternion; throws parse_error if it is far from unit.
[[nodiscard]] inline double yaw_of_quaternion(double qx, double qy, double qz, double qw, const std::string& source,
                                              std::size_t line) {
  const double n2 = qx * qx + qy * qy + qz * qz + qw * qw;
  if (!(std::abs(n2 - 1.0) <= 1e-2))
    throw parse_error(source, line, "quaternion is not of unit norm (squared norm " + std::to_string(n2) + ")");
  return std::atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz));
}

/// The node-rate rule of every reader and of eval::subsample: a pose is kept when it is the
/// session's first, when `period` is 0 (keep all), or when it comes at least one period after the
/// last kept pose (less a relative 1e-6, so that 10 Hz stamps such as 0.1 · k keep every tenth).
[[nodiscard]] inline bool keeps_pose(bool first, double stamp, double last_kept, double period) noexcept {
  return first || period == 0.0 || stamp >= last_kept + period - 1e-6 * period;
}
/// The period of TrajectoryReadOptions::node_rate_hz (0: keep all).
[[nodiscard]] inline double node_period(const TrajectoryReadOptions& opt) noexcept {
  return opt.node_rate_hz > 0.0 ? 1.0 / opt.node_rate_hz : 0.0;
}

struct SessionBuilder {
  TrajectorySession session;
  double period = 0.0;  // 0: keep all
  double last_kept = 0.0;
  bool any = false;
  double last_seen = 0.0;
  std::size_t first_line = 0;

  void add(const StampedPose& p, const std::string& source, std::size_t line) {
    if (any && !(p.stamp > last_seen))
      throw parse_error(
          source, line,
          "timestamp " + std::to_string(p.stamp) + " does not increase (previous " + std::to_string(last_seen) + ")");
    last_seen = p.stamp;
    if (keeps_pose(!any, p.stamp, last_kept, period)) {
      session.poses.push_back(p);
      last_kept = p.stamp;
    }
    any = true;
  }
};

/// The end of a one-session file: read errors, an empty file, then the session into `t`.
inline void finish_session(const std::istream& in, const std::string& source, std::size_t line, std::size_t poses,
                           SessionBuilder& b, Trajectory& t) {
  if (in.bad()) throw io_error("read error in '" + source + "'");
  if (poses == 0) throw parse_error(source, line, "no poses (empty file)");
  t.sessions.push_back(std::move(b.session));
}

inline void parse_tum_line(std::string_view line_text, const std::string& source, std::size_t line,
                           std::vector<std::string_view>& tok, StampedPose& out) {
  split(line_text, ' ', tok);
  if (tok.size() != 8)
    throw parse_error(source, line,
                      "expected 8 columns (timestamp tx ty tz qx qy qz qw), got " + std::to_string(tok.size()));
  double v[8];
  static constexpr const char* names[8] = {"timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"};
  for (int i = 0; i < 8; ++i) {
    const auto t = tok[static_cast<std::size_t>(i)];
    v[i] = (i >= 1 && i <= 3) ? parse_coordinate(t, source, line, names[i]) : parse_finite(t, source, line, names[i]);
  }
  out.stamp = v[0];
  out.position = Eigen::Vector2d(v[1], v[2]);
  out.heading = yaw_of_quaternion(v[4], v[5], v[6], v[7], source, line);
}

}  // namespace detail

/// KITTI odometry ground truth: one line per frame, the 12 numbers of the row-major 3x4 [R | t].
[[nodiscard]] inline Trajectory read_kitti(std::istream& in, const std::string& source = "<stream>",
                                           const TrajectoryReadOptions& opt = {}) {
  opt.validate();
  Trajectory t;
  t.name = source;
  detail::SessionBuilder b;
  b.period = detail::node_period(opt);
  std::string text;
  std::vector<std::string_view> tok;
  std::size_t line = 0, frames = 0;
  while (detail::get_line(in, text)) {
    ++line;
    if (detail::trim(text).empty()) continue;
    detail::split(text, ' ', tok);
    if (tok.size() != 12)
      throw parse_error(source, line, "expected 12 columns (row-major 3x4 pose), got " + std::to_string(tok.size()));
    double v[12];
    for (std::size_t i = 0; i < 12; ++i)
      v[i] = (i % 4 == 3) ? detail::parse_coordinate(tok[i], source, line, "translation")
                          : detail::parse_finite(tok[i], source, line, "pose value");
    StampedPose p;
    p.stamp = static_cast<double>(frames) * opt.kitti_frame_period;
    p.position = Eigen::Vector2d(v[3], v[11]);
    if (v[2] == 0.0 && v[10] == 0.0)
      throw parse_error(source, line, "rotation has no ground-plane heading (R_02 = R_22 = 0)");
    p.heading = std::atan2(v[2], v[10]);
    b.add(p, source, line);
    ++frames;
  }
  detail::finish_session(in, source, line, frames, b, t);
  return t;
}

/// TUM RGB-D format: `timestamp tx ty tz qx qy qz qw` per line; lines starting with '#' are comments.
[[nodiscard]] inline Trajectory read_tum(std::istream& in, const std::string& source = "<stream>",
                                         const TrajectoryReadOptions& opt = {}) {
  opt.validate();
  Trajectory t;
  t.name = source;
  detail::SessionBuilder b;
  b.period = detail::node_period(opt);
  std::string text;
  std::vector<std::string_view> tok;
  std::size_t line = 0, poses = 0;
  StampedPose p;
  while (detail::get_line(in, text)) {
    ++line;
    const auto s = detail::trim(text);
    if (s.empty() || s.front() == '#') continue;
    detail::parse_tum_line(s, source, line, tok, p);
    b.add(p, source, line);
    ++poses;
  }
  detail::finish_session(in, source, line, poses, b, t);
  return t;
}

/// OpenLORIS-Scene ground truth: `key: value` header lines (`scene`, `frame`), then blocks that
/// start with `seq: N`, each followed by TUM lines. Session ids must be unique.
[[nodiscard]] inline Trajectory read_openloris(std::istream& in, const std::string& source = "<stream>",
                                               const TrajectoryReadOptions& opt = {}) {
  opt.validate();
  Trajectory t;
  t.name = source;
  const double period = detail::node_period(opt);
  std::vector<detail::SessionBuilder> builders;
  std::string text;
  std::vector<std::string_view> tok;
  std::size_t line = 0;
  StampedPose p;
  auto close_session = [&](std::size_t at_line) {
    if (!builders.empty() && builders.back().session.poses.empty())
      throw parse_error(source, at_line,
                        "session " + std::to_string(builders.back().session.id) + " (line " +
                            std::to_string(builders.back().first_line) + ") has no poses");
  };
  while (detail::get_line(in, text)) {
    ++line;
    const auto s = detail::trim(text);
    if (s.empty() || s.front() == '#') continue;
    const auto colon = s.find(':');
    if (colon != std::string_view::npos) {
      const auto key = detail::trim(s.substr(0, colon));
      const auto value = detail::trim(s.substr(colon + 1));
      if (key == "seq") {
        close_session(line);
        const int id = detail::parse_integer<int>(value, source, line, "session number");
        for (const auto& other : builders)
          if (other.session.id == id)
            throw parse_error(source, line, "duplicate session 'seq: " + std::to_string(id) + "'");
        builders.emplace_back();
        builders.back().session.id = id;
        builders.back().period = period;
        builders.back().first_line = line;
      } else if (key == "scene") {
        if (!builders.empty()) throw parse_error(source, line, "'scene:' after the first session");
        t.name = std::string(value);
      } else if (key == "frame") {
        if (!builders.empty()) throw parse_error(source, line, "'frame:' after the first session");
      } else {
        throw parse_error(source, line, "unknown header key '" + std::string(key) + "'");
      }
      continue;
    }
    if (builders.empty()) throw parse_error(source, line, "pose before the first 'seq: N' line");
    detail::parse_tum_line(s, source, line, tok, p);
    builders.back().add(p, source, line);
  }
  if (in.bad()) throw io_error("read error in '" + source + "'");
  if (builders.empty()) throw parse_error(source, line, "no 'seq: N' session in file");
  close_session(line);
  for (auto& b : builders) t.sessions.push_back(std::move(b.session));
  return t;
}

[[nodiscard]] inline Trajectory read_trajectory(std::istream& in, TrajectoryFormat format,
                                                const std::string& source = "<stream>",
                                                const TrajectoryReadOptions& opt = {}) {
  switch (format) {
    case TrajectoryFormat::kitti:
      return read_kitti(in, source, opt);
    case TrajectoryFormat::tum:
      return read_tum(in, source, opt);
    case TrajectoryFormat::openloris:
      return read_openloris(in, source, opt);
  }
  throw invalid_argument("unknown trajectory format");
}

/// Reads a trajectory file; the trajectory's name is the file's stem for KITTI/TUM, the scene for
/// OpenLORIS.
[[nodiscard]] inline Trajectory read_trajectory_file(const std::string& path, TrajectoryFormat format,
                                                     const TrajectoryReadOptions& opt = {}) {
  auto in = detail::open_input(path);
  Trajectory t = read_trajectory(in, format, path, opt);
  if (format != TrajectoryFormat::openloris) {
    auto slash = path.find_last_of('/');
    std::string stem = slash == std::string::npos ? path : path.substr(slash + 1);
    if (auto dot = stem.find_last_of('.'); dot != std::string::npos && dot > 0) stem.resize(dot);
    t.name = stem;
  }
  return t;
}

}  // namespace io
REGIONMEM_END_NAMESPACE
