// SPDX-License-Identifier: BSD-3-Clause
// The threading contract of RegionMemory (docs/integration.md, "Threads"): const members may run
// concurrently with each other — here four threads query one memory at once, with no lock, and
// see what one thread sees — and a host that guards the memory with a shared_mutex (mutations
// under the exclusive lock, queries under the shared lock) reads consistent sizes while another
// thread drives it. Run under ThreadSanitizer by scripts/test.sh (the TSan pass): a data race in a
// const member (a lazily filled cache, say) is a report there.
#include <catch2/catch.hpp>

#include <atomic>
#include <cmath>
#include <cstdint>
#include <mutex>
#include <optional>
#include <shared_mutex>
#include <thread>
#include <vector>

#include "regionmem/predict/baselines.hpp"
#include "regionmem/region_memory.hpp"

using namespace regionmem;
using Id = std::int64_t;
using Memory = RegionMemory<PoseNode2d, predict::CentroidRegionPredictor, memory::RegionPolicy>;

namespace {

// Laps of a 60 m square, 2 m per keyframe; the descriptor is a smooth function of the position.
PoseNode2d pose(std::size_t k) {
  const double s = std::fmod(2.0 * static_cast<double>(k), 240.0);
  PoseNode2d n;
  n.id = static_cast<Id>(k);
  n.position = s < 60 ? Eigen::Vector2d(s, 0) : s < 120 ? Eigen::Vector2d(60, s - 60)
             : s < 180 ? Eigen::Vector2d(180 - s, 60) : Eigen::Vector2d(0, 240 - s);
  n.stamp = static_cast<double>(k);
  return n;
}
std::vector<float> descriptor(const Eigen::Vector2d& p) {
  return {static_cast<float>(std::cos(p.x() / 20)), static_cast<float>(std::sin(p.x() / 20)),
          static_cast<float>(std::cos(p.y() / 20)), static_cast<float>(std::sin(p.y() / 20))};
}

Memory make_memory() {
  RegionMemoryParams p;
  p.clustering.desired_cardinality = 8;
  p.clustering.radius_upper_bound = 15;
  p.memory.capacity = 20;
  p.memory.stm_size = 5;
  return Memory(p);
}

// One keyframe of the loop: add, the best candidate by descriptor (closure when it is close), decide.
void step(Memory& rm, std::size_t k) {
  const PoseNode2d n = pose(k);
  const auto d = descriptor(n.position);
  (void)rm.add_keyframe(n, d);
  std::optional<Id> best;
  double best_dist = 1e18;
  rm.for_each_candidate([&](Id c) {
    const double dist = (rm.graph().position(c) - n.position).norm();
    if (dist < best_dist) {
      best_dist = dist;
      best = c;
    }
  });
  const bool accepted = best && best_dist < 3.0;
  if (accepted) (void)rm.add_loop_closure(*best, n.id);
  (void)rm.decide(best, accepted);
}

void fit_first_lap(Memory& rm) {
  predict::TrainingSet s;
  for (std::size_t k = 0; k < 120; ++k) s.add(descriptor(pose(k).position), rm.region_of(static_cast<Id>(k)));
  rm.predictor().fit(s);
}

// What a reader computes from const members only.
struct View {
  std::vector<Id> candidates;
  std::vector<RegionId> regions;
  std::vector<int> places;
  std::vector<ScoredRegion> prediction;
  std::size_t wm = 0, members = 0, links = 0;
  bool operator==(const View& o) const {
    auto same_scores = [](const std::vector<ScoredRegion>& a, const std::vector<ScoredRegion>& b) {
      if (a.size() != b.size()) return false;
      for (std::size_t i = 0; i < a.size(); ++i)
        if (a[i].region != b[i].region || a[i].score != b[i].score) return false;
      return true;
    };
    return candidates == o.candidates && regions == o.regions && places == o.places &&
           same_scores(prediction, o.prediction) && wm == o.wm && members == o.members && links == o.links;
  }
};

View read(const Memory& rm) {
  View v;
  v.candidates = rm.candidates();
  for (std::size_t k = 0; k < rm.graph().size(); ++k) {
    const auto id = static_cast<Id>(k);
    v.regions.push_back(rm.region_of(id));
    v.places.push_back(static_cast<int>(rm.memory().place_of(id)));
    v.links += rm.graph().degree(id);
  }
  v.prediction = rm.predictor().predict(descriptor(pose(37).position));
  v.wm = rm.memory().wm_size();
  for (RegionId r : rm.clusterer().regions()) v.members += rm.clusterer().members(r).size();
  return v;
}

}  // namespace

TEST_CASE("const members of RegionMemory may run concurrently: four readers, no lock", "[threads]") {
  Memory rm = make_memory();
  for (std::size_t k = 0; k < 120; ++k) step(rm, k);
  fit_first_lap(rm);
  for (std::size_t k = 120; k < 400; ++k) step(rm, k);
  const Memory& crm = rm;
  const View expected = read(crm);
  REQUIRE(expected.wm == 20);
  REQUIRE(!expected.prediction.empty());
  std::vector<View> seen(4);
  std::vector<std::thread> readers;
  for (std::size_t t = 0; t < seen.size(); ++t)
    readers.emplace_back([&, t] {
      for (int rep = 0; rep < 20; ++rep) seen[t] = read(crm);
    });
  for (auto& th : readers) th.join();
  for (const auto& v : seen) CHECK(v == expected);
}

TEST_CASE("a shared_mutex host: readers see bounded, consistent sizes while the owner drives", "[threads]") {
  Memory rm = make_memory();
  std::shared_mutex mutex;
  std::atomic<bool> done{false};
  std::atomic<std::size_t> reads{0}, bad{0};
  std::vector<std::thread> readers;
  for (int t = 0; t < 2; ++t)
    readers.emplace_back([&] {
      while (!done) {
        std::shared_lock lock(mutex);
        const auto& m = rm.memory();
        // Between two steps: |WM| <= N, and every graph node is in one place (the pending
        // keyframe is taken and closed under one exclusive lock, so a reader never sees it).
        if (m.wm_size() > 20 || m.wm_size() + m.stm_size() + m.ltm_size() != rm.graph().size()) ++bad;
        ++reads;
      }
    });
  for (std::size_t k = 0; k < 300; ++k) {
    {
      std::unique_lock lock(mutex);
      step(rm, k);
      if (k == 119) fit_first_lap(rm);
    }
    if (k % 10 == 0) {  // let the readers in between steps (a writer re-locking at once may starve them)
      const std::size_t before = reads;
      while (reads == before) std::this_thread::yield();
    }
  }
  done = true;
  for (auto& th : readers) th.join();
  CHECK(bad == 0);
  CHECK(reads >= 30);
  CHECK(rm.graph().size() == 300);
}
