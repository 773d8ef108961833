// SPDX-License-Identifier: BSD-3-Clause
// Real LiDAR appearance: the semantic-objects reader (strict, hostile inputs), the place
// descriptor's invariance to the scan's rotation, and registration on known transforms, on real
// KITTI 00 revisits (ground truth scores the estimated transform) and on far-apart pairs.
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <numbers>
#include <sstream>
#include <string>

#include "regionmem/eval/registration.hpp"
#include "regionmem/io/trajectory.hpp"

using namespace regionmem;
using namespace regionmem::eval;

namespace {
ObjectFrames parse(const std::string& text) {
  std::istringstream in(text);
  return read_objects(in, "objects.txt");
}
std::vector<SemanticObject> transformed(std::span<const SemanticObject> objs, const Rigid2d& T) {
  std::vector<SemanticObject> out(objs.begin(), objs.end());
  for (auto& o : out) o.position.head<2>() = T(o.position.head<2>());
  return out;
}
// A street-like scene: n objects of mixed classes within 40 m.
std::vector<SemanticObject> scene(std::uint64_t seed, std::size_t n) {
  std::vector<SemanticObject> v;
  std::uint64_t s = seed * 0x9E3779B97F4A7C15ull + 1;
  auto u = [&] {
    s ^= s << 13, s ^= s >> 7, s ^= s << 17;
    return static_cast<double>(s >> 11) / 9007199254740992.0;
  };
  for (std::size_t i = 0; i < n; ++i) {
    SemanticObject o;
    o.cls = static_cast<ObjectClass>(static_cast<int>(u() * 3) % 3);
    o.position = Eigen::Vector3d(80 * u() - 40, 30 * u() - 15, u() - 1.5);
    v.push_back(o);
  }
  return v;
}
std::filesystem::path data_dir() {
  const char* d = std::getenv("REGIONMEM_DATA_DIR");
  return d ? std::filesystem::path(d) : std::filesystem::path("../shared/data");
}
}  // namespace

TEST_CASE("lidar objects: the reader keeps frames and refuses malformed lines with file and line", "[eval][lidar][hostile]") {
  const auto f = parse("# frame class x y z\n0 0 1 2 3\n0 2 -1 0.5 0\n2 1 4 4 -1\n");
  REQUIRE(f.frames() == 3);
  CHECK(f.objects() == 3);
  CHECK(f.frame(0).size() == 2);
  CHECK(f.frame(1).empty());  // a frame without objects
  CHECK(f.frame(2).size() == 1);
  CHECK(f.frame(2)[0].cls == ObjectClass::trunk);
  CHECK(f.frame(2)[0].position == Eigen::Vector3d(4, 4, -1));
  CHECK(f.frame(7).empty());
  CHECK_THROWS_WITH(parse("0 0 1 2\n"), Catch::Contains("objects.txt:1: expected 5 fields"));
  CHECK_THROWS_WITH(parse("0 3 1 2 3\n"), Catch::Contains("objects.txt:1: class 3 is not 0, 1 or 2"));
  CHECK_THROWS_WITH(parse("1 0 1 2 3\n0 0 1 2 3\n"), Catch::Contains("objects.txt:2: frame 0 goes back"));
  CHECK_THROWS_WITH(parse("0 0 nan 2 3\n"), Catch::Contains("objects.txt:1: x 'nan' is not"));
  CHECK_THROWS_WITH(parse("0 0 1 1e300 3\n"), Catch::Contains("objects.txt:1: y '1e300' is out of range"));
  CHECK_THROWS_WITH(parse("0 0 1 2 inf\n"), Catch::Contains("objects.txt:1: z 'inf'"));
  CHECK_THROWS_WITH(parse("-1 0 1 2 3\n"), Catch::Contains("objects.txt:1: frame '-1'"));
  CHECK_THROWS_WITH(parse("99999999999 0 1 2 3\n"), Catch::Contains("overflows"));
  CHECK_THROWS_WITH(parse("0 0 1 2 3 4\n"), Catch::Contains("expected 5 fields"));
  CHECK_THROWS_WITH(parse("# only a comment\n"), Catch::Contains("no object"));
  CHECK_THROWS_WITH(parse(""), Catch::Contains("no object"));
  CHECK_THROWS_AS(read_objects_file("/nonexistent/objects.txt"), io_error);
}

TEST_CASE("lidar objects: the place descriptor is invariant to the scan's rotation and translation", "[eval][lidar][property]") {
  const ObjectPlaceDescriptor desc;
  CHECK(desc.dimension() == 6 * 50);
  CHECK(ObjectPlaceDescriptor::pair_index(ObjectClass::pole, ObjectClass::vehicle) ==
        ObjectPlaceDescriptor::pair_index(ObjectClass::vehicle, ObjectClass::pole));
  rc::prop("descriptor(T · scene) == descriptor(scene)", [&](std::uint64_t seed, double yaw, double tx) {
    const auto s = scene(seed, 2 + seed % 30);
    const Rigid2d T{std::fmod(yaw, 7.0), Eigen::Vector2d(std::fmod(tx, 100.0), -std::fmod(tx, 50.0))};
    const auto a = desc.compute(s), b = desc.compute(transformed(s, T));
    double n = 0;
    for (float x : a) n += static_cast<double>(x) * x;
    RC_ASSERT(std::abs(n - 1.0) < 1e-5);
    for (std::size_t i = 0; i < a.size(); ++i) RC_ASSERT(std::abs(a[i] - b[i]) < 1e-5f);
  });
  // Fewer than two objects: the zero vector; a distance at a bin centre votes into that bin only.
  const auto one = scene(1, 1);
  for (float x : desc.compute(one)) CHECK(x == 0.0f);
  std::vector<SemanticObject> two(2);
  two[1].position = Eigen::Vector3d(3.5, 0, 0);  // centre of bin 3 (3..4 m)
  const auto h = desc.compute(two);
  CHECK(h[3] == Approx(1.0));
  std::vector<float> wrong(5);
  CHECK_THROWS_AS(desc.compute(two, wrong), dimension_mismatch);
  ObjectDescriptorParams bad;
  bad.bin = 0;
  CHECK_THROWS_AS(ObjectPlaceDescriptor(bad), invalid_argument);
}

TEST_CASE("registration: recovers a known transform and refuses unrelated scenes", "[eval][lidar]") {
  rc::prop("T is recovered from a transformed, jittered copy", [](std::uint64_t seed) {
    const auto q = scene(seed, 12 + seed % 15);
    const Rigid2d T{static_cast<double>(seed % 628) / 100.0 - 3.14, Eigen::Vector2d(3.0, -2.0)};
    auto c = transformed(q, Rigid2d{-T.yaw, Eigen::Vector2d::Zero()});  // c = T^-1 q
    const double cy = std::cos(-T.yaw), sy = std::sin(-T.yaw);
    for (auto& o : c) o.position.head<2>() -= Eigen::Vector2d(cy * T.t.x() - sy * T.t.y(), sy * T.t.x() + cy * T.t.y());
    const auto r = register_objects(q, c);
    RC_ASSERT(r.accepted);
    RC_ASSERT(r.inliers == q.size());
    RC_ASSERT(std::abs(std::remainder(r.candidate_to_query.yaw - T.yaw, 2 * std::numbers::pi)) < 1e-6);
    RC_ASSERT((r.candidate_to_query.t - T.t).norm() < 1e-6);
  });
  const auto a = scene(11, 20), b = scene(12, 20);
  CHECK_FALSE(register_objects(a, b).accepted);
  CHECK_FALSE(register_objects(a, {}).accepted);
  RegistrationParams bad;
  bad.inlier_threshold = -1;
  CHECK_THROWS_AS(register_objects(a, a, bad), invalid_argument);
}

TEST_CASE("registration: real KITTI 00 revisits are registered to their true relative pose", "[eval][lidar][data]") {
  const auto dir = data_dir() / "kitti";
  const auto objs = read_objects_file((dir / "objects" / "00.txt").string());
  const auto traj = io::read_trajectory_file((dir / "poses" / "00.txt").string(), io::TrajectoryFormat::kitti);
  const auto& P = traj.sessions.at(0).poses;
  REQUIRE(objs.frames() == P.size());
  REQUIRE(objs.objects() == 87219);
  // Sensor frame of scan i in the ground plane: x forward = camera z, y left = -camera x.
  auto yaw = [&](std::size_t i) { return std::numbers::pi / 2 - P[i].heading; };
  std::size_t revisits = 0, accepted = 0, accurate = 0;
  for (std::size_t i = 1500; i < P.size(); i += 41) {
    for (std::size_t j = 0; j + 1000 < i; ++j) {
      if ((P[i].position - P[j].position).norm() >= 3 ||
          std::abs(std::remainder(P[i].heading - P[j].heading, 2 * std::numbers::pi)) >= 0.17)
        continue;
      ++revisits;
      const auto r = register_objects(objs.frame(i), objs.frame(j));
      const double yi = yaw(i);
      const Eigen::Vector2d d = P[j].position - P[i].position;
      const Eigen::Vector2d t(std::cos(yi) * d.x() + std::sin(yi) * d.y(), -std::sin(yi) * d.x() + std::cos(yi) * d.y());
      const double dyaw = std::remainder(yaw(j) - yi - r.candidate_to_query.yaw, 2 * std::numbers::pi);
      if (r.accepted) {
        ++accepted;
        // 1 m: the camera-to-LiDAR lever arm is not modelled by the ground-truth transform.
        if ((t - r.candidate_to_query.t).norm() < 1.0 && std::abs(dyaw) < 0.05) ++accurate;
      }
      break;
    }
  }
  INFO(revisits << " revisits, " << accepted << " accepted, " << accurate << " accurate");
  SUCCEED(revisits << " revisits, " << accepted << " accepted, " << accurate << " within 1 m and 0.05 rad");
  CHECK(revisits >= 10);
  CHECK(accepted >= revisits * 8 / 10);
  CHECK(accurate >= accepted * 9 / 10);
  // Pairs more than 50 m apart are not registered.
  std::size_t far = 0, false_accepts = 0;
  for (std::size_t i = 0; i < P.size(); i += 53) {
    const std::size_t j = (i * 7 + 1234) % P.size();
    if ((P[i].position - P[j].position).norm() <= 50) continue;
    ++far;
    false_accepts += register_objects(objs.frame(i), objs.frame(j)).accepted;
  }
  INFO(far << " far pairs, " << false_accepts << " accepted");
  SUCCEED(far << " far pairs, " << false_accepts << " accepted");
  CHECK(far >= 50);
  CHECK(false_accepts == 0);
}
