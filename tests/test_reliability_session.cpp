// SPDX-License-Identifier: BSD-3-Clause
// The one-document session state (io/session_state.hpp): load(save(x)) behaves exactly like x on
// the next 100 steps; inconsistent documents are refused with the part and the place named; the
// predictor files are saved atomically and refuse numbers beyond every type.
#include <catch2/catch.hpp>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <vector>

#include "regionmem/io/predict_json.hpp"
#include "regionmem/io/session_state.hpp"
#include "regionmem/memory/policies.hpp"
#include "regionmem/predict/baselines.hpp"

using namespace regionmem;
namespace fs = std::filesystem;

namespace {

using Session = io::SessionState<PoseNode2d, predict::CentroidRegionPredictor, memory::RegionPolicy>;
constexpr int lap = 80;

PoseNode2d node_at(int i) {
  const double t = 6.283185307179586 * i / lap;
  PoseNode2d p;
  p.id = 10 + i;
  p.position = Eigen::Vector2d(30.0 * std::cos(t), 15.0 * std::sin(t)) + Eigen::Vector2d(0.1, 0.05) * (i / lap);
  p.heading = std::remainder(t + 1.5707963267948966, 6.283185307179586);
  p.stamp = i;
  return p;
}

Session fresh() {
  Session s;
  s.graph = std::make_unique<Session::graph_type>();
  clustering::ScatteringParams cp;
  cp.desired_cardinality = 12;
  s.clusterer = std::make_unique<Session::clusterer_type>(*s.graph, cp);
  s.ema = predict::EmaFilter(0.6f);
  memory::MemoryParams mp;
  mp.capacity = 15;
  mp.stm_size = 5;
  s.memory = std::make_unique<Session::memory_type>(*s.graph, mp);
  return s;
}

/// What one host step produced, for comparing two sessions.
struct StepResult {
  RegionChanges<std::int64_t> changes;
  std::vector<ScoredRegion> scores;
  memory::Decision<std::int64_t> decision;
};

/// One host step on node i: add it to the map (with its links), cluster it, predict + smooth the
/// region scores (the predictor is fitted once, at step 40, on the regions so far), step memory.
StepResult host_step(Session& s, int i) {
  StepResult r;
  s.graph->add_node(node_at(i));
  const std::int64_t id = 10 + i;
  if (i > 0) s.graph->add_link(id - 1, id, LinkKind::odometry);
  const bool loop = i >= lap && i % 5 == 0;
  if (loop) s.graph->add_link(id - lap, id, LinkKind::loop_closure);
  r.changes = s.clusterer->add_node(id);
  if (i == 40) {
    predict::TrainingSet t;
    for (const auto& e : s.clusterer->state().nodes) {
      const auto& p = s.graph->position(e.id);
      const std::vector<float> d{static_cast<float>(p.x()), static_cast<float>(p.y())};
      t.add(d, e.region);
    }
    s.predictor.fit(t);
  }
  if (i >= 40) {
    const auto& p = s.graph->position(id);
    const std::vector<float> d{static_cast<float>(p.x()), static_cast<float>(p.y())};
    r.scores = s.ema.update(s.predictor.predict(d));
  }
  memory::StepInput<std::int64_t> in;
  in.node = id;
  in.region_changes = &r.changes;
  in.region_scores = r.scores;
  const auto wm = s.memory->candidates();
  if (i % 3 == 0 && !wm.empty()) in.highest_hypothesis = wm[static_cast<std::size_t>(i) % wm.size()];
  in.loop_closure_accepted = loop;
  r.decision = s.memory->step(in);
  return r;
}

void require_same(const StepResult& a, const StepResult& b) {
  REQUIRE(a.changes == b.changes);
  REQUIRE(a.scores == b.scores);
  REQUIRE(a.decision.retrieved == b.decision.retrieved);
  REQUIRE(a.decision.transferred == b.decision.transferred);
  REQUIRE(a.decision.immune == b.decision.immune);
  REQUIRE(a.decision.entered_wm == b.decision.entered_wm);
}

std::string temp_path(const std::string& name) {
  return (fs::temp_directory_path() / ("regionmem-session-" + std::to_string(::getpid()) + "-" + name)).string();
}

}  // namespace

TEST_CASE("load(save(session)) behaves exactly like the session on the next 100 steps", "[reliability][session]") {
  for (const int saved_at : {41, 50, 59}) {
    INFO("saved after step " << saved_at);
    Session a = fresh();
    for (int i = 0; i <= saved_at; ++i) (void)host_step(a, i);
    const std::string path = temp_path("roundtrip.json");
    io::save_session(path, a);
    Session b = io::load_session<PoseNode2d, predict::CentroidRegionPredictor, memory::RegionPolicy>(path);
    fs::remove(path);
    REQUIRE(io::session_to_json(b) == io::session_to_json(a));
    std::size_t moves = 0;
    for (int i = saved_at + 1; i <= saved_at + 100; ++i) {
      INFO("step " << i);
      const StepResult ra = host_step(a, i), rb = host_step(b, i);
      require_same(ra, rb);
      moves += ra.decision.transferred.size() + ra.decision.retrieved.size();
    }
    REQUIRE(a.memory->snapshot() == b.memory->snapshot());
    REQUIRE(a.clusterer->state() == b.clusterer->state());
    REQUIRE(moves > 0);  // the 100 steps did move nodes between WM and LTM
  }
}

TEST_CASE("inconsistent session documents are refused, naming the part and the place", "[reliability][session]") {
  Session a = fresh();
  for (int i = 0; i < 60; ++i) (void)host_step(a, i);
  const nlohmann::json good = io::session_to_json(a);
  auto load = [](const nlohmann::json& j) {
    return io::session_from_json<PoseNode2d, predict::CentroidRegionPredictor, memory::RegionPolicy>(j);
  };
  REQUIRE_NOTHROW(load(good));
  auto refused = [&](nlohmann::json j, const std::string& says) {
    INFO(says);
    REQUIRE_THROWS_WITH(load(j), Catch::Contains(says));
  };
  {
    auto j = good;
    j["schema"] = "regionmem.session/2";
    refused(j, "regionmem.session/2");
  }
  {
    auto j = good;
    j.erase("memory");
    refused(j, "memory: missing");
  }
  {
    auto j = good;  // a memory node placed in a region the clustering does not give it
    for (auto& n : j["memory"]["nodes"])
      if (!n[2].is_null()) {
        n[2] = n[2].get<RegionId>() + 1;
        break;
      }
    refused(j, "but the clustering has it");
  }
  {
    auto j = good;  // an EMA region the predictor does not know
    j["ema"]["scores"].push_back(nlohmann::json::array({4000, 0.5}));
    refused(j, "ema: region 4000");
  }
  {
    auto j = good;
    j["ema"]["scores"][0][1] = 1.5;
    refused(j, "ema: ");
  }
  {
    auto j = good;  // a clustered node the graph does not have
    j["clustering"]["nodes"][0][0] = 999999;
    refused(j, "clustering: ");
  }
  {
    auto j = good;
    j["graph"]["links"].push_back(nlohmann::json::array({10, 10, "odometry"}));
    refused(j, "graph: links[");
  }
  {
    auto j = good;
    j["predictor"]["schema"] = "regionmem.knn/1";
    refused(j, "predictor: ");
  }
}

TEST_CASE("predictor files: atomic save, overflowing numbers are parse errors", "[reliability][predict]") {
  predict::TrainingSet t;
  for (int i = 0; i < 6; ++i) {
    const std::vector<float> d{static_cast<float>(i), 1.0f};
    t.add(d, static_cast<RegionId>(i % 2));
  }
  predict::CentroidRegionPredictor c;
  c.fit(t);
  const std::string path = temp_path("centroid.json");
  io::save_predictor(path, c);
  for (const auto& e : fs::directory_iterator(fs::path(path).parent_path()))
    REQUIRE(e.path().filename().string().rfind(fs::path(path).filename().string() + ".tmp", 0) != 0);
  REQUIRE(nlohmann::json(io::load_predictor<predict::CentroidRegionPredictor>(path)) == nlohmann::json(c));
  std::ofstream(path) << R"({"schema": "regionmem.centroid/1", "regions": [0],)" << "\n"
                      << R"("centroids": [[1e400, 0]]})";
  REQUIRE_THROWS_AS(io::load_predictor<predict::CentroidRegionPredictor>(path), parse_error);
  REQUIRE_THROWS_WITH(io::load_predictor<predict::CentroidRegionPredictor>(path), Catch::Contains(":2:"));
  fs::remove(path);
}
