// SPDX-License-Identifier: BSD-3-Clause
// The replay on real-appearance objects (eval/object_appearance.hpp): end to end on a small
// generated objects file (a drive around a block and back along its first street, the objects of
// each scan seen from the sensor), the bad inputs of the appearance, and KITTI 00's real objects.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "regionmem/eval/object_appearance.hpp"
#include "regionmem/eval/online.hpp"
#include "regionmem/eval/protocols.hpp"
#include "regionmem/eval/replay.hpp"

using namespace regionmem;
using namespace regionmem::eval;

namespace {

std::filesystem::path data_dir() {
  const char* d = std::getenv("REGIONMEM_DATA_DIR");
  return d ? std::filesystem::path(d) : std::filesystem::path("../shared/data");
}

struct Xorshift {
  std::uint64_t s;
  double operator()() {
    s ^= s << 13, s ^= s >> 7, s ^= s << 17;
    return static_cast<double>(s >> 11) / 9007199254740992.0;
  }
};

/// A drive at 8 m/s, 10 frames per second, counter-clockwise around a 240 m x 160 m block and on
/// along its first street for 200 m (a revisit in the same direction); objects at random places
/// beside every street. Writes the scans' objects (within 40 m, sensor frame, 3 cm noise) to
/// `objects_path` and returns the trajectory at 1 Hz (KITTI stamps: frame * 0.1 s).
io::Trajectory drive(const std::filesystem::path& objects_path, std::size_t& frames) {
  Xorshift u{0x5EED5EEDull};
  const std::vector<Eigen::Vector2d> corners{{0, 0}, {240, 0}, {240, 160}, {0, 160}, {0, 0}, {200, 0}};
  std::vector<SemanticObject> world;
  for (std::size_t k = 0; k + 1 < 5; ++k) {  // the block's four streets
    const Eigen::Vector2d a = corners[k], b = corners[k + 1];
    const double len = (b - a).norm();
    const Eigen::Vector2d dir = (b - a) / len, side(-dir.y(), dir.x());
    for (double s = 0; s < len; s += 2 + 6 * u()) {
      SemanticObject o;
      o.cls = static_cast<ObjectClass>(static_cast<int>(u() * 3) % 3);
      const double off = (u() < 0.5 ? -1 : 1) * (5 + 8 * u());
      o.position = Eigen::Vector3d::Zero();
      o.position.head<2>() = a + s * dir + off * side;
      world.push_back(o);
    }
  }
  std::ofstream out(objects_path);
  out << "# frame class x y z\n";
  io::Trajectory t;
  t.name = "toy-drive";
  io::TrajectorySession session;
  std::size_t f = 0;
  for (std::size_t k = 0; k + 1 < corners.size(); ++k) {
    const Eigen::Vector2d a = corners[k], b = corners[k + 1];
    const double len = (b - a).norm(), heading = std::atan2(b.y() - a.y(), b.x() - a.x());
    for (double s = 0; s < len; s += 0.8, ++f) {
      const Eigen::Vector2d p = a + s * (b - a) / len;
      const double c = std::cos(heading), sn = std::sin(heading);
      for (const auto& o : world) {
        const Eigen::Vector2d d = o.position.head<2>() - p;
        if (d.norm() > 40) continue;
        const double x = c * d.x() + sn * d.y() + 0.03 * (2 * u() - 1);
        const double y = -sn * d.x() + c * d.y() + 0.03 * (2 * u() - 1);
        out << f << ' ' << static_cast<int>(o.cls) << ' ' << x << ' ' << y << " 0\n";
      }
      if (f % 10 == 0) session.poses.push_back(io::StampedPose{0.1 * static_cast<double>(f), p, heading});
    }
  }
  frames = f;
  t.sessions.push_back(session);
  return t;
}

ReplayParams small_params(ReplayProtocol protocol) {
  ReplayParams p;
  p.protocol = protocol;
  p.wm_size = 20;
  p.accept.min_similarity = 0.85;
  p.accept.registration = RegistrationParams{};  // 0.5 m, >= 7 inliers, >= 70 %
  p.mlp.max_epochs = 20;
  p.scattering.radius_upper_bound = 40;
  return p;
}

}  // namespace

TEST_CASE("object replay: a revisit whose objects repeat is found and verified, from the objects file only",
          "[eval][lidar][replay]") {
  const auto dir = std::filesystem::temp_directory_path() / "regionmem_test_object_replay";
  std::filesystem::create_directories(dir);
  std::size_t frames = 0;
  const io::Trajectory t = drive(dir / "objects.txt", frames);
  auto objects = std::make_shared<const ObjectFrames>(read_objects_file((dir / "objects.txt").string()));
  REQUIRE(objects->frames() == frames);
  const AppearanceSource source = [&](const std::vector<GroundTruthNode>& nodes, const ReplayParams&) {
    return object_appearance(objects, kitti_frames_of_nodes(nodes));
  };
  for (const auto protocol : {ReplayProtocol::prefix, ReplayProtocol::paper}) {
    INFO("protocol " << to_string(protocol));
    const auto r = replay(t, {}, {"region", "unbounded"}, small_params(protocol), source);
    CHECK(r.appearance == "kitti-objects");
    REQUIRE(r.ground_truth.events.size() == 1);  // the first street, driven again
    if (protocol == ReplayProtocol::prefix) CHECK(r.explored == r.ground_truth.events.front().first);
    for (const auto& p : r.policies) {
      INFO(p.name);
      CHECK(p.events_detected == 1);
      CHECK(p.correct_closures >= r.ground_truth.events.front().matched / 2);
      // A closure the ground truth calls false still joins views that share objects: the paper
      // protocol also searches the drive's end down the block's last street towards the start,
      // turned 90 degrees from node 0 and 8-24 m from it (more than 20 degrees: not a match).
      CHECK(p.false_accept_max_m < 30);
      if (protocol == ReplayProtocol::prefix) CHECK(p.false_accepts == 0);
      for (const auto& [q, c] : p.closures) CHECK(q > c);
    }
  }
  OnlineParams op;
  op.replay = small_params(ReplayProtocol::paper);
  const auto on = replay_online(t, {}, {"region"}, op, source);
  CHECK(on.replay.appearance == "kitti-objects");
  CHECK(on.replay.policies.front().events_detected == 1);
  std::filesystem::remove_all(dir);
}

TEST_CASE("object replay: scans past the objects file and stamps off the frame grid are refused",
          "[eval][lidar][hostile]") {
  auto frames = std::make_shared<ObjectFrames>();
  frames->add(0, SemanticObject{});
  frames->add(2, SemanticObject{});
  CHECK_THROWS_WITH(object_appearance(frames, {0, 3}),
                    Catch::Contains("node 1 is scan 3 but the objects file has 3 frames"));
  CHECK_THROWS_AS(object_appearance(nullptr, {0}), invalid_argument);
  std::vector<GroundTruthNode> nodes(2);
  nodes[1].stamp = 1.05;
  CHECK_THROWS_WITH(kitti_frames_of_nodes(nodes), Catch::Contains("node 1 stamp"));
  nodes[1].stamp = 1.0;
  CHECK(kitti_frames_of_nodes(nodes) == std::vector<std::size_t>{0, 10});
  // An appearance that does not cover the nodes is refused before anything runs.
  io::Trajectory t;
  t.name = "short";
  t.sessions.emplace_back();
  for (int i = 0; i < 30; ++i) t.sessions.back().poses.push_back(io::StampedPose{double(i), {10.0 * i, 0}, 0});
  const AppearanceSource one_node = [&](const std::vector<GroundTruthNode>&, const ReplayParams&) {
    return object_appearance(frames, {0});
  };
  CHECK_THROWS_WITH(replay(t, {}, {"unbounded"}, ReplayParams{}, one_node),
                    Catch::Contains("do not cover the 30 replayed nodes"));
  // The prefix protocol needs a revisit.
  ReplayParams prefix;
  prefix.protocol = ReplayProtocol::prefix;
  CHECK_THROWS_WITH(replay(t, {}, {"unbounded"}, prefix), Catch::Contains("prefix protocol needs a ground-truth revisit"));
  io::Trajectory two = t;
  two.sessions.push_back(t.sessions.front());
  two.sessions.back().id = 2;
  CHECK_THROWS_WITH(replay(two, {}, {"unbounded"}, prefix), Catch::Contains("prefix protocol replays one session"));
}

TEST_CASE("object replay: KITTI 00's real objects, online, WM = 20", "[eval][lidar][data]") {
  const auto kitti = data_dir() / "kitti";
  const io::Trajectory t =
      io::read_trajectory_file((kitti / "poses/00.txt").string(), io::TrajectoryFormat::kitti, io::one_node_per_second());
  auto objects = std::make_shared<const ObjectFrames>(read_objects_file((kitti / "objects/00.txt").string()));
  const AppearanceSource source = [&](const std::vector<GroundTruthNode>& nodes, const ReplayParams&) {
    return object_appearance(objects, kitti_frames_of_nodes(nodes));
  };
  OnlineParams op;
  op.replay = small_params(ReplayProtocol::paper);
  op.learn_delay = op.replay.stm_size;
  const auto r = replay_online(t, {}, {"region"}, op, source).replay;
  REQUIRE(r.ground_truth.events.size() == 4);
  const auto& p = r.policies.front();
  // docs/evaluation.md, "Real appearance": every event, no false accept without view overlap.
  CHECK(p.events_detected == 4);
  CHECK(p.false_accepts_beyond_15m == 0);
  CHECK(p.max_wm_size <= 20);
}
