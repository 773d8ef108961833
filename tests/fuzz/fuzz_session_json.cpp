// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: io::session_from_json ("regionmem.session/2" or /1: graph, clustering, centroid
// predictor, EMA, memory with their cross-references) on the fuzz input parsed by io::parse_json.
// An accepted document must save and reload to the same document.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <regionmem/io/predict_json.hpp>
#include <regionmem/io/session_state.hpp>
#include <regionmem/memory/policies.hpp>
#include <regionmem/predict/baselines.hpp>

#include "fuzz_check.hpp"

namespace {

using Session = regionmem::io::SessionState<regionmem::PoseNode2d, regionmem::predict::CentroidRegionPredictor,
                                            regionmem::memory::RegionPolicy>;

Session load(const nlohmann::json& j) {
  return regionmem::io::session_from_json<regionmem::PoseNode2d, regionmem::predict::CentroidRegionPredictor,
                                          regionmem::memory::RegionPolicy>(j);
}

/// A session of 60 steps on a loop (the predictor is fitted at step 30).
Session example() {
  using namespace regionmem;
  Session s;
  s.graph = std::make_unique<Session::graph_type>();
  clustering::ScatteringParams cp;
  cp.desired_cardinality = 8;
  s.clusterer = std::make_unique<Session::clusterer_type>(*s.graph, cp);
  memory::MemoryParams mp;
  mp.capacity = 10;
  mp.stm_size = 3;
  s.memory = std::make_unique<Session::memory_type>(*s.graph, mp);
  for (int i = 0; i < 60; ++i) {
    const double t = 6.283185307179586 * i / 40;
    PoseNode2d p;
    p.id = 5 + i;
    p.position = Eigen::Vector2d(15.0 * std::cos(t), 8.0 * std::sin(t));
    p.stamp = i;
    s.graph->add_node(p);
    if (i > 0) s.graph->add_link(4 + i, 5 + i, LinkKind::odometry);
    const auto ch = s.clusterer->add_node(5 + i);
    if (i == 30) {
      predict::TrainingSet ts;
      for (const auto& e : s.clusterer->state().nodes) {
        const auto& q = s.graph->position(e.id);
        const std::vector<float> d{static_cast<float>(q.x()), static_cast<float>(q.y())};
        ts.add(d, e.region);
      }
      s.predictor.fit(ts);
    }
    std::vector<ScoredRegion> scores;
    if (i >= 30) {
      const std::vector<float> d{static_cast<float>(p.position.x()), static_cast<float>(p.position.y())};
      scores = s.ema.update(s.predictor.predict(d));
    }
    memory::StepInput<std::int64_t> in(5 + i, ch);
    in.with_scores(scores);
    (void)s.memory->step(in);
  }
  return s;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  regionmem_fuzz::write_seed("session.json", regionmem::io::session_to_json(example()).dump(1));
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  namespace io = regionmem::io;
  nlohmann::json j;
  if (!regionmem_fuzz::accepts([&] { j = io::parse_json(std::string(reinterpret_cast<const char*>(data), size), "<fuzz>"); }))
    return 0;
  Session s;
  if (!regionmem_fuzz::accepts([&] { s = load(j); })) return 0;
  const nlohmann::json saved = io::session_to_json(s);
  Session back;
  FUZZ_CHECK(regionmem_fuzz::accepts([&] { back = load(io::parse_json(saved.dump())); }));
  FUZZ_CHECK(io::session_to_json(back) == saved);
  return 0;
}
