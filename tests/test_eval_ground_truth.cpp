// SPDX-License-Identifier: BSD-3-Clause
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>

#include "regionmem/eval/ground_truth.hpp"

using namespace regionmem;
using regionmem::eval::GroundTruthNode;

namespace {
std::filesystem::path data_dir() {
  const char* d = std::getenv("REGIONMEM_DATA_DIR");
  return d ? std::filesystem::path(d) : std::filesystem::path("../shared/data");
}
GroundTruthNode at(double x, double y, double heading, double stamp, int session = 0) {
  return GroundTruthNode{Eigen::Vector2d(x, y), heading, stamp, session};
}
}  // namespace

// [data]: registered as its own ctest case, skipped (not passed) when the data folder is absent.
TEST_CASE("ground truth: KITTI gives the paper's Table II event counts", "[data]") {
  const auto dir = data_dir() / "kitti" / "poses";
  REQUIRE(std::filesystem::exists(dir));
  // Paper Table II (00, 02, 05, 06, 07, 09) and 08 (loops only in the opposite direction). The other
  // sequences are what this rule gives (no loop that passes the heading test).
  const std::map<std::string, std::size_t> expected{{"00", 4}, {"01", 0}, {"02", 2}, {"03", 0},
                                                    {"04", 0}, {"05", 3}, {"06", 1}, {"07", 1},
                                                    {"08", 0}, {"09", 1}, {"10", 0}};
  for (const auto& [seq, count] : expected) {
    const auto t = io::read_trajectory_file((dir / (seq + ".txt")).string(), io::TrajectoryFormat::kitti,
                                        io::one_node_per_second());
    const auto gt = eval::ground_truth_events(eval::ground_truth_nodes(t));
    INFO("sequence " << seq);
    CHECK(gt.events.size() == count);
  }
}

TEST_CASE("ground truth: match rule and event grouping") {
  // An out-and-back-and-out path: along x at 1 m/s, then the same line again later.
  std::vector<GroundTruthNode> n;
  for (int i = 0; i < 40; ++i) n.push_back(at(i, 0, 0, i));                 // 0..39
  for (int i = 0; i < 40; ++i) n.push_back(at(i, 100, 0, 40 + i));         // far away
  for (int i = 0; i < 10; ++i) n.push_back(at(i, 0.5, 0, 80 + i));         // revisit: matched
  for (int i = 0; i < 6; ++i) n.push_back(at(i, 50, 0, 90 + i));           // 6 unmatched nodes
  for (int i = 0; i < 3; ++i) n.push_back(at(i, 0, std::numbers::pi, 96 + i));  // opposite heading
  for (int i = 0; i < 3; ++i) n.push_back(at(i, 0, 0.3, 99 + i));          // 17 degrees: matched
  const auto gt = eval::ground_truth_events(n);
  REQUIRE(gt.events.size() == 2);  // the gap of 6 + 3 unmatched nodes splits the revisit
  CHECK(gt.events[0].first == 80);
  CHECK(gt.events[0].last == 89);
  CHECK(gt.events[1].first == 99);
  CHECK(gt.events[1].matched == 3);
  CHECK(gt.is_match(80, 0));
  CHECK(!gt.has_match(96));
  CHECK(gt.event_of[85] == 0);
  CHECK(gt.event_of[92] == eval::GroundTruth::no_event);
  // Gap of exactly max_gap keeps the event open.
  eval::GroundTruthParams p;
  p.max_gap = 9;
  CHECK(eval::ground_truth_events(n, p).events.size() == 1);
  // Too young: a node revisited after 10 s or less never matches.
  std::vector<GroundTruthNode> young{at(0, 0, 0, 0), at(1, 0, 0, 10), at(0, 0, 0, 10.5)};
  CHECK(eval::ground_truth_events(young).events.size() == 1);
  CHECK(eval::ground_truth_events(young).matches[2] == std::vector<std::size_t>{0});
}

TEST_CASE("ground truth: multi-session matches only earlier sessions") {
  std::vector<GroundTruthNode> n;
  for (int i = 0; i < 30; ++i) n.push_back(at(i % 10, 0, 0, i, 0));   // session 0 loops on itself
  for (int i = 0; i < 5; ++i) n.push_back(at(i, 0.2, 0, 1000 + i, 1));  // session 1 revisits
  for (int i = 0; i < 5; ++i) n.push_back(at(i + 100, 0, 0, 1005 + i, 1));
  for (int i = 0; i < 5; ++i) n.push_back(at(i + 100, 0, 0, 2000 + i, 1));  // own session only
  eval::GroundTruthParams p;
  p.earlier_sessions_only = true;
  const auto gt = eval::ground_truth_events(n, p);
  REQUIRE(gt.events.size() == 1);
  CHECK(gt.events[0].first == 30);
  CHECK(gt.events[0].last == 34);
  for (std::size_t m : gt.matches[30]) CHECK(m < 30);
  // The single-session reading sees session 0's own loops too; session 1's revisit of session 0
  // and of itself (gap of 5 unmatched nodes) form one event.
  const auto single = eval::ground_truth_events(n);
  REQUIRE(single.events.size() == 2);
  CHECK(single.events[0].session == 0);
  CHECK(single.events[1].first == 30);
  CHECK(single.events[1].last == 44);
}

TEST_CASE("ground truth: properties") {
  rc::prop("every match is earlier, old enough, near and aligned; events cover all matched nodes", [] {
    const auto k = *rc::gen::inRange<int>(1, 60);
    std::vector<GroundTruthNode> n;
    for (int i = 0; i < k; ++i)
      n.push_back(at(*rc::gen::inRange(0, 20), *rc::gen::inRange(0, 20), *rc::gen::inRange(0, 6) * 0.3,
                     i * 2.0));
    const auto gt = eval::ground_truth_events(n);
    std::size_t matched = 0;
    for (std::size_t i = 0; i < n.size(); ++i) {
      for (std::size_t j : gt.matches[i]) {
        RC_ASSERT(j < i);
        RC_ASSERT(n[i].stamp - n[j].stamp > 10.0);
        RC_ASSERT((n[i].position - n[j].position).norm() <= 5.0);
        RC_ASSERT(eval::angle_difference(n[i].heading, n[j].heading) <= 20.0 * std::numbers::pi / 180 + 1e-12);
      }
      if (gt.has_match(i)) {
        ++matched;
        RC_ASSERT(gt.event_of[i] != eval::GroundTruth::no_event);
      }
    }
    std::size_t in_events = 0;
    for (const auto& e : gt.events) in_events += e.matched;
    RC_ASSERT(in_events == matched);
  });
}
