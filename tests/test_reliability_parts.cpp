// SPDX-License-Identifier: BSD-3-Clause
// Strong guarantee of the clusterer, the working memory and the EMA under injected failures: a
// metric that throws on the k-th call, a policy part that throws mid-step, an allocation that
// fails, a host predictor that throws or emits NaN. After every failed call the object must equal
// its state before the call, and after retrying it must behave exactly like a twin that never
// saw a failure (same decisions, same state) for the rest of the run.
#include <catch2/catch.hpp>

#include <cmath>
#include <optional>
#include <random>
#include <stdexcept>
#include <vector>

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/memory/policies.hpp"
#include "regionmem/memory/working_memory.hpp"
#include "regionmem/predict/ema.hpp"
#include "regionmem/predict/region_predictor.hpp"
#include "test_reliability_alloc.hpp"

using namespace regionmem;

namespace {

long fault_countdown = -1;  // < 0: disarmed; else the countdown-th call from now throws
void tick() {
  if (fault_countdown >= 0 && fault_countdown-- == 0) throw std::runtime_error("injected failure");
}

/// Euclidean distance that throws when the fault countdown reaches 0.
struct FaultyMetric {
  template <class P>
  double distance(const P& a, const P& b) const {
    tick();
    return (a - b).norm();
  }
};

/// A policy part that plans nothing and throws when the fault countdown reaches 0, at any hook.
struct Saboteur {
  template <class Ctx, class Pl>
  void retrieve(const Ctx&, Pl&) const { tick(); }
  template <class Ctx, class Pl>
  void immunize(const Ctx&, Pl&) const { tick(); }
  template <class Ctx, class Pl>
  void evict(const Ctx&, Pl&) const { tick(); }
};

using Graph = MapGraph<PoseNode2d>;
using Policy = memory::WMPolicy<memory::HypothesisRetrieval, memory::RecentImmunity, Saboteur,
                                memory::RegionRetrieval, memory::RegionEviction, Saboteur>;
using Memory = memory::WorkingMemory<Graph, Policy>;

/// Two laps of a 30 m x 15 m ellipse (160 nodes); lap 2 is linked to lap 1 (loop closures).
Graph two_laps() {
  Graph g;
  const int lap = 80;
  for (int i = 0; i < 2 * lap; ++i) {
    const double t = 6.283185307179586 * i / lap;
    PoseNode2d p;
    p.id = 10 + i;
    p.position = Eigen::Vector2d(30.0 * std::cos(t), 15.0 * std::sin(t)) + Eigen::Vector2d(0.1, 0.05) * (i / lap);
    p.heading = std::remainder(t + 1.5707963267948966, 6.283185307179586);
    p.stamp = i;
    g.add_node(p);
    if (i > 0) g.add_link(9 + i, 10 + i, LinkKind::odometry);
    if (i >= lap && i % 5 == 0) g.add_link(10 + i - lap, 10 + i, LinkKind::loop_closure);
  }
  return g;
}

/// A host predictor (models RegionPredictor): region scores from the distance between the
/// descriptor (here: the position) and the region centroids; fails when told to.
template <class Clusterer>
struct HostPredictor {
  const Clusterer* clusterer = nullptr;
  enum class Fault { none, throws, nan } fault = Fault::none;
  [[nodiscard]] std::size_t dimension() const { return 2; }
  [[nodiscard]] std::vector<ScoredRegion> predict(std::span<const float> d) const {
    if (fault == Fault::throws) throw std::runtime_error("predictor failure");
    std::vector<ScoredRegion> out;
    for (RegionId r : clusterer->regions()) {
      const auto c = clusterer->centroid(r);
      const double dist = std::hypot(c.x() - d[0], c.y() - d[1]);
      out.push_back({r, fault == Fault::nan ? std::nanf("") : static_cast<float>(std::exp(-dist / 20.0))});
    }
    return out;
  }
};
static_assert(predict::RegionPredictor<HostPredictor<clustering::ScatteringClusterer<Graph>>>);

template <class Id>
void require_same(const memory::Decision<Id>& a, const memory::Decision<Id>& b) {
  REQUIRE(a.retrieved == b.retrieved);
  REQUIRE(a.transferred == b.transferred);
  REQUIRE(a.immune == b.immune);
  REQUIRE(a.entered_wm == b.entered_wm);
}

memory::MemoryParams small_memory() {
  memory::MemoryParams p;
  p.capacity = 15;
  p.stm_size = 5;
  return p;
}

clustering::ScatteringParams small_regions() {
  clustering::ScatteringParams p;
  p.desired_cardinality = 12;
  return p;
}

/// Runs `op` on `obj` with the k-th injected failure for k = 0, 1, ... until it completes; after
/// every failure `obj` must still equal `before` (compared with `same`). Returns the failures seen.
template <class Obj, class Op, class Same>
int until_success(Obj& obj, Op&& op, Same&& same, bool allocation) {
  const Obj before = obj;
  for (long k = 0;; ++k) {
    bool failed = false;
    try {
      if (allocation) {
        ArmAllocFailure arm(k);
        op();
      } else {
        fault_countdown = k;
        op();
        fault_countdown = -1;
      }
    } catch (const std::bad_alloc&) {
      failed = true;
    } catch (const std::runtime_error&) {
      fault_countdown = -1;
      failed = true;
    }
    if (!failed) return static_cast<int>(k);
    same(before, obj);
  }
}

}  // namespace

namespace {
/// Grows two laps node by node (odometry links; lap 2's loop closures are added to the graph after
/// both ends are clustered and reported with add_link), injecting the k-th failure into every
/// add_node / add_link for k = 0, 1, ... until the call completes; compares with a twin.
void clusterer_under_failures(bool allocation, clustering::ClusteringMode mode) {
  const Graph laps = two_laps();
  Graph g;
  using C = clustering::ScatteringClusterer<Graph, FaultyMetric>;
  clustering::ScatteringParams params = small_regions();
  params.mode = mode;
  C c(g, params), twin(g, params);
  auto same = [](const C& a, const C& b) { REQUIRE(a.state() == b.state()); };
  int failures = 0, calls = 0;
  std::size_t moved = 0;
  for (std::size_t i = 0; i < laps.size(); ++i) {
    const auto id = laps.id_at(static_cast<Graph::index_type>(i));
    g.add_node(laps.node(id));
    if (i > 0) g.add_link(id - 1, id, LinkKind::odometry);
    RegionChanges<std::int64_t> got;
    INFO((allocation ? "allocation" : "metric") << " failure, add_node " << id);
    failures += until_success(c, [&] { got = c.add_node(id); }, same, allocation);
    REQUIRE(got == twin.add_node(id));
    REQUIRE(c.state() == twin.state());
    ++calls;
    for (const auto& n : laps.neighbors(id)) {
      if (n.kind != LinkKind::loop_closure || n.id > id) continue;
      g.add_link(n.id, id, LinkKind::loop_closure);
      INFO("add_link " << n.id << "-" << id);
      failures += until_success(c, [&] { got = c.add_link(n.id, id); }, same, allocation);
      REQUIRE(got == twin.add_link(n.id, id));
      REQUIRE(c.state() == twin.state());
      moved += got.moved.size();
      ++calls;
    }
  }
  REQUIRE(failures > calls);  // the injection reached the calls' work
  if (mode == clustering::ClusteringMode::dynamic_regions) REQUIRE(moved > 0);  // cascades were exercised
}
}  // namespace

TEST_CASE("ScatteringClusterer add_node / add_link are unchanged by a throwing metric", "[reliability][clustering]") {
  clusterer_under_failures(false, clustering::ClusteringMode::static_regions);
  clusterer_under_failures(false, clustering::ClusteringMode::dynamic_regions);
}
TEST_CASE("ScatteringClusterer add_node / add_link are unchanged by a failed allocation", "[reliability][clustering]") {
  clusterer_under_failures(true, clustering::ClusteringMode::static_regions);
  clusterer_under_failures(true, clustering::ClusteringMode::dynamic_regions);
}

TEST_CASE("WorkingMemory::step is unchanged by a policy part or an allocation that fails mid-step",
          "[reliability][memory]") {
  const Graph g = two_laps();
  for (const bool allocation : {false, true}) {
    clustering::ScatteringClusterer<Graph> clusterer(g, small_regions());
    HostPredictor<decltype(clusterer)> predictor{&clusterer};
    Memory m(g, small_memory()), twin(g, small_memory());
    int failures = 0;
    std::size_t transferred = 0;
    for (std::size_t i = 0; i < g.size(); ++i) {
      const auto id = g.id_at(static_cast<Graph::index_type>(i));
      const auto changes = clusterer.add_node(id);
      const auto& p = g.position(id);
      const std::vector<float> d{static_cast<float>(p.x()), static_cast<float>(p.y())};
      const auto scores = predictor.predict(d);
      memory::StepInput<std::int64_t> in(id, changes);
      in.with_scores(scores);
      const auto wm = m.candidates();
      if (i % 3 == 0 && !wm.empty()) in.with_hypothesis(wm[i % wm.size()]);
      memory::Decision<std::int64_t> got;
      INFO((allocation ? "allocation" : "policy") << " failure, node " << id);
      failures += until_success(
          m, [&] { got = m.step(in); },
          [](const Memory& a, const Memory& b) { REQUIRE(a.snapshot() == b.snapshot()); }, allocation);
      require_same(got, twin.step(in));
      REQUIRE(m.snapshot() == twin.snapshot());
      transferred += got.transferred.size();
    }
    INFO((allocation ? "allocation" : "policy") << " failures injected: " << failures);
    REQUIRE(failures > static_cast<int>(g.size()));
    REQUIRE(transferred > 0);  // the run did exercise eviction
  }
}

TEST_CASE("a host predictor that throws or emits NaN leaves the EMA and the working memory unchanged",
          "[reliability][predict][memory]") {
  const Graph g = two_laps();
  using C = clustering::ScatteringClusterer<Graph>;
  C clusterer(g, small_regions());
  HostPredictor<C> predictor{&clusterer};
  predict::EmaFilter ema(0.5f), ema_twin(0.5f);
  memory::WorkingMemory<Graph, memory::RegionPolicy> m(g, small_memory()), twin(g, small_memory());
  std::mt19937 rng(7);
  int faults = 0;
  for (std::size_t i = 0; i < g.size(); ++i) {
    const auto id = g.id_at(static_cast<Graph::index_type>(i));
    const auto changes = clusterer.add_node(id);
    const auto& p = g.position(id);
    const std::vector<float> d{static_cast<float>(p.x()), static_cast<float>(p.y())};
    memory::StepInput<std::int64_t> in(id, changes);
    // One host step: predict, smooth, step the memory. A failure anywhere aborts the whole step.
    auto host_step = [&](auto& e, auto& mem) {
      in.with_scores(e.update(predictor.predict(d)));
      return mem.step(in);
    };
    if (rng() % 4 == 0) {
      predictor.fault = rng() % 2 ? HostPredictor<C>::Fault::throws : HostPredictor<C>::Fault::nan;
      const auto ema_before = ema.scores();
      const auto m_before = m.snapshot();
      REQUIRE_THROWS(host_step(ema, m));
      ++faults;
      REQUIRE(ema.scores() == ema_before);
      REQUIRE(m.snapshot() == m_before);
      predictor.fault = HostPredictor<C>::Fault::none;
    }
    require_same(host_step(ema, m), host_step(ema_twin, twin));
    REQUIRE(ema.scores() == ema_twin.scores());
    REQUIRE(m.snapshot() == twin.snapshot());
  }
  REQUIRE(faults > 10);
}
