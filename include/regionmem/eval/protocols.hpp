// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the replay protocols as types, the one list of their names — what regionmem-replay's
// --protocol, its usage text and --list-protocols, and the Python replays iterate. Each type has
// its name, its label (how its results may be read: in-sample, out-of-sample, online), a summary,
// its session defaults and its run:
//   paper, sessions, prefix (eval/replay.hpp), online (eval/online.hpp) replay a trajectory:
//     Protocol::run<Predictor>(trajectory, sessions, policies, OnlineParams, source, progress)
//     -> OnlineResult (the replay, and the online model's cost for online; empty otherwise).
//     Predictor is the model the offline protocols train (predict/registry.hpp, in_replay); the
//     online protocol learns with the continual model (fits_predictor = false) and ignores it.
//   gardens-point (eval/gardens_point_replay.hpp) replays a walk of image embeddings against a
//     map walk: GardensPointProtocol::run<Predictor>(map, walk, route, session, policies, prm,
//     progress) -> GardensPointResult.
// A new trajectory protocol is a type like these plus a line in `trajectory_protocols`.
// Errors: with_protocol / replay_protocol_from_string throw invalid_argument naming the unknown
// name and the known ones.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>
#include <tuple>
#include <utility>
#include <vector>

#include "regionmem/eval/gardens_point_replay.hpp"
#include "regionmem/eval/online.hpp"
#include "regionmem/eval/replay.hpp"
#include "regionmem/io/trajectory.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

/// Which sessions a protocol replays when none are named.
enum class SessionDefault : std::uint8_t {
  first,  ///< the first session alone when the trajectory has several
  all,    ///< every session
};

/// `sessions`, or the protocol's default when it is empty.
[[nodiscard]] inline std::vector<int> protocol_sessions(std::vector<int> sessions, const io::Trajectory& t,
                                                        SessionDefault d) {
  if (sessions.empty() && d == SessionDefault::first && t.sessions.size() > 1) sessions = {t.sessions.front().id};
  if (sessions.empty())
    for (const auto& s : t.sessions) sessions.push_back(s.id);
  return sessions;
}

/// The part the offline protocols share: they train Predictor (fits_predictor) and run
/// replay<Predictor> with op.replay under their ReplayProtocol P.
template <ReplayProtocol P>
struct OfflineProtocol {
  static constexpr ReplayProtocol replay_protocol = P;
  static constexpr bool fits_predictor = true;
  template <class Predictor>
  [[nodiscard]] static OnlineResult run(const io::Trajectory& t, const std::vector<int>& sessions,
                                        const std::vector<std::string>& policies, const OnlineParams& op,
                                        const AppearanceSource& source, const ReplayProgress& progress) {
    ReplayParams prm = op.replay;
    prm.protocol = P;
    OnlineResult out;
    out.replay = replay<Predictor>(t, sessions, policies, prm, source, progress);
    return out;
  }
};

/// Pass 1 explores the whole drive and trains, pass 2 replays it: the predictor is scored on the
/// drive it was trained on.
struct PaperProtocol : OfflineProtocol<ReplayProtocol::paper> {
  static constexpr std::string_view name = "paper";
  static constexpr std::string_view label = "in-sample";
  static constexpr std::string_view summary = "explore and train on the drive, then replay it at WM = N";
  static constexpr SessionDefault sessions = SessionDefault::first;
};

/// The first session explores and trains; the later ones relocalise against its map.
struct SessionsProtocol : OfflineProtocol<ReplayProtocol::sessions> {
  static constexpr std::string_view name = "sessions";
  static constexpr std::string_view label = "out-of-sample";
  static constexpr std::string_view summary = "explore and train on session 1, replay the later sessions against it";
  static constexpr SessionDefault sessions = SessionDefault::all;
};

/// One session: explore and train before the first revisit, then drive on.
struct PrefixProtocol : OfflineProtocol<ReplayProtocol::prefix> {
  static constexpr std::string_view name = "prefix";
  static constexpr std::string_view label = "out-of-sample";
  static constexpr std::string_view summary = "explore and train up to the first revisit, then drive on";
  static constexpr SessionDefault sessions = SessionDefault::all;
};

/// One pass, no exploration: the continual model learns as the map grows (op.replay.protocol is
/// ignored; the sessions protocol's ground truth across sessions).
struct OnlineProtocol {
  static constexpr std::string_view name = "online";
  static constexpr std::string_view label = "online";
  static constexpr std::string_view summary = "one pass, the continual model learning as the map grows";
  static constexpr SessionDefault sessions = SessionDefault::first;
  static constexpr ReplayProtocol replay_protocol = ReplayProtocol::sessions;
  static constexpr bool fits_predictor = false;
  static constexpr std::string_view predictor = "continual";  ///< the model it learns with, by name
  template <class Predictor>
  [[nodiscard]] static OnlineResult run(const io::Trajectory& t, const std::vector<int>& s,
                                        const std::vector<std::string>& policies, const OnlineParams& op,
                                        const AppearanceSource& source, const ReplayProgress& progress) {
    return replay_online(t, s, policies, op, source, progress);
  }
};

/// Real image embeddings: a walk of GardensPoint relocalises against the map walk.
struct GardensPointProtocol {
  static constexpr std::string_view name = "gardens-point";
  static constexpr std::string_view label = "out-of-sample";
  static constexpr std::string_view summary = "a GardensPoint walk's image embeddings against the map walk's";
  static constexpr std::string_view default_map = "day_left";  ///< the map walk when none is named
  static constexpr ReplayProtocol replay_protocol = ReplayProtocol::sessions;
  static constexpr bool fits_predictor = true;
  template <class Predictor>
  [[nodiscard]] static GardensPointResult run(const std::vector<std::vector<float>>& map,
                                              const std::vector<std::vector<float>>& walk,
                                              const std::vector<Eigen::Vector2d>& route, const std::string& session,
                                              const std::vector<std::string>& policies, const GardensPointParams& prm,
                                              const ReplayProgress& progress) {
    return replay_gardens_point<Predictor>(map, walk, route, session, policies, prm, progress);
  }
};

/// The protocols that replay a trajectory, in the order programs list them.
inline constexpr std::tuple trajectory_protocols{PaperProtocol{}, SessionsProtocol{}, PrefixProtocol{},
                                                 OnlineProtocol{}};
/// Every protocol.
inline constexpr auto protocols = std::tuple_cat(trajectory_protocols, std::tuple{GardensPointProtocol{}});

/// f(protocol) for every entry of `list` (default: every protocol), in order.
template <class F, class List = std::remove_cv_t<decltype(protocols)>>
constexpr void for_each_protocol(F&& f, const List& list = protocols) {
  std::apply([&](const auto&... p) { (f(p), ...); }, list);
}

/// The names of `list`, in order.
template <class List = std::remove_cv_t<decltype(protocols)>>
[[nodiscard]] std::vector<std::string> protocol_names(const List& list = protocols) {
  std::vector<std::string> out;
  for_each_protocol([&](const auto& p) { out.emplace_back(p.name); }, list);
  return out;
}

/// "paper, sessions, prefix or online" (for messages; `sep` between all but the last two).
template <class List = std::remove_cv_t<decltype(protocols)>>
[[nodiscard]] std::string protocol_names_text(const List& list = protocols, std::string_view sep = ", ",
                                              std::string_view last = " or ") {
  const auto names = protocol_names(list);
  std::string out;
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (i > 0) out += i + 1 == names.size() ? last : sep;
    out += names[i];
  }
  return out;
}

/// Calls f(protocol) for the trajectory protocol named `name`; invalid_argument for another name.
template <class F>
void with_protocol(std::string_view name, F&& f) {
  bool found = false;
  for_each_protocol(
      [&](const auto& p) {
        if (!found && p.name == name) {
          found = true;
          f(p);
        }
      },
      trajectory_protocols);
  if (!found)
    throw invalid_argument("unknown protocol '" + std::string(name) + "' (expected " +
                           protocol_names_text(trajectory_protocols) + ")");
}

/// The ReplayProtocol of an offline protocol's name (paper, sessions, prefix).
[[nodiscard]] inline ReplayProtocol replay_protocol_from_string(std::string_view s) {
  constexpr std::tuple offline{PaperProtocol{}, SessionsProtocol{}, PrefixProtocol{}};
  ReplayProtocol out{};
  bool found = false;
  for_each_protocol(
      [&](const auto& p) {
        if (p.name == s) out = p.replay_protocol, found = true;
      },
      offline);
  if (!found)
    throw invalid_argument("unknown protocol '" + std::string(s) + "' (expected " + protocol_names_text(offline) + ")");
  return out;
}

/// The name of the offline protocol `p` runs.
[[nodiscard]] inline std::string_view to_string(ReplayProtocol p) noexcept {
  constexpr std::tuple offline{PaperProtocol{}, SessionsProtocol{}, PrefixProtocol{}};
  std::string_view out = PaperProtocol::name;
  for_each_protocol(
      [&](const auto& e) {
        if (e.replay_protocol == p) out = e.name;
      },
      offline);
  return out;
}

}  // namespace eval
REGIONMEM_END_NAMESPACE
