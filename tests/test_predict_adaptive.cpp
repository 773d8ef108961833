// SPDX-License-Identifier: BSD-3-Clause
// The default region predictor (predict/adaptive.hpp): conformance, determinism, strong guarantee,
// unsupervised adaptation to a new condition, JSON round trip and a strict reader; on GardensPoint,
// that observing the night walk beats the kNN baseline and the same model without observing.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "regionmem/core/random.hpp"
#include "regionmem/io/descriptors.hpp"
#include "regionmem/io/predict_json.hpp"
#include "regionmem/predict/predict.hpp"

using namespace regionmem;
using namespace regionmem::predict;

static_assert(TrainableRegionPredictor<DefaultRegionPredictor>);
static_assert(std::is_same_v<DefaultRegionPredictor, AdaptiveRegionPredictor>);

namespace {

// Gaussian blobs: region ids 10, 20, 30, `per` samples each, dimension d.
TrainingSet blobs(std::uint64_t seed, std::size_t per = 20, std::size_t d = 8, float noise = 0.3f) {
  Engine rng(seed);
  TrainingSet s;
  for (std::size_t i = 0; i < 3 * per; ++i) {
    const std::size_t c = i % 3;
    std::vector<float> x(d);
    for (std::size_t j = 0; j < d; ++j) x[j] = (j % 3 == c ? 2.0f : 0.2f) + noise * (2 * uniform01(rng) - 1);
    s.add(x, static_cast<RegionId>(10 * (c + 1)));
  }
  return s;
}

// The same place under another "lighting": x' = a x + b per dimension, the offset b along the
// dimensions that mark region 10.
float offset(std::size_t j) { return j % 3 == 0 ? 20.0f : 0.0f; }
std::vector<float> relit(const std::vector<float>& x) {
  std::vector<float> y(x.size());
  for (std::size_t j = 0; j < x.size(); ++j) y[j] = 3.0f * x[j] + offset(j);
  return y;
}

std::size_t hits(const AdaptiveRegionPredictor& m, const TrainingSet& s, bool relight) {
  std::size_t h = 0;
  for (std::size_t i = 0; i < s.size(); ++i)
    h += top_k_hit(m.predict(relight ? relit(s.descriptors[i]) : s.descriptors[i]), s.regions[i], 1) ? 1 : 0;
  return h;
}

}  // namespace

TEST_CASE("adaptive: conforms to TrainableRegionPredictor, scores are a softmax in [0, 1]", "[predict][adaptive]") {
  const TrainingSet s = blobs(1);
  AdaptiveRegionPredictor m;
  CHECK(m.dimension() == 0);
  CHECK_THROWS_AS(m.predict(s.descriptors[0]), invalid_argument);
  CHECK_THROWS_AS(m.observe(s.descriptors[0]), invalid_argument);
  m.fit(s);
  REQUIRE(m.dimension() == 8);
  CHECK(m.regions() == std::vector<RegionId>{10, 20, 30});
  for (const auto& d : s.descriptors) {
    const auto out = m.predict(d);
    REQUIRE(out.size() == 3);
    float total = 0;
    for (std::size_t r = 0; r < 3; ++r) {
      CHECK(out[r].region == m.regions()[r]);
      CHECK(out[r].score >= 0.0f);
      CHECK(out[r].score <= 1.0f);
      total += out[r].score;
    }
    CHECK(total == Approx(1.0f).epsilon(1e-5));
  }
  CHECK(hits(m, s, false) == s.size());
  CHECK(score_of(m.predict(s.descriptors[0]), 99) == 0.0f);
  CHECK_THROWS_AS(m.predict(std::vector<float>(9, 0.0f)), dimension_mismatch);
  CHECK_THROWS_AS(m.predict(std::vector<float>(8, std::nanf(""))), non_finite_value);
  for (const auto& o : m.predict(std::vector<float>(8, 3e38f))) CHECK(std::isfinite(o.score));  // huge but finite
  TrainingSet huge;
  huge.add(std::vector<float>(8, 3e38f), 1);
  huge.add(std::vector<float>(8, -3e38f), 2);
  CHECK_THROWS_AS(AdaptiveRegionPredictor().fit(huge), invalid_argument);
  const Eigen::VectorXf v = Eigen::Map<const Eigen::VectorXf>(s.descriptors[1].data(), 8);
  CHECK(predict::predict(m, v) == m.predict(s.descriptors[1]));
  // A region with fewer samples than k averages the ones it has.
  AdaptiveConfig c;
  c.k = 50;
  AdaptiveRegionPredictor wide(c);
  wide.fit(s);
  CHECK(hits(wide, s, false) == s.size());
}

TEST_CASE("adaptive: the budget bounds the kept samples, evenly spaced per region, at least k each",
          "[predict][adaptive]") {
  // 3 regions × 40 samples (region of sample i: i % 3), each sample's first value its index.
  TrainingSet s;
  for (std::size_t i = 0; i < 120; ++i) {
    std::vector<float> x(4, 0.1f);
    x[0] = static_cast<float>(i + 1);
    x[1 + i % 3] = 50.0f;
    s.add(x, static_cast<RegionId>(i % 3));
  }
  auto kept = [&](std::size_t budget, std::size_t k) {
    AdaptiveConfig c;
    c.budget = budget;
    c.k = k;
    AdaptiveRegionPredictor m(c);
    m.fit(s);
    return m;
  };
  CHECK(kept(0, 3).samples().rows() == 120);    // 0: every sample
  CHECK(kept(120, 3).samples().rows() == 120);  // within the budget: every sample
  const AdaptiveRegionPredictor m = kept(30, 3);  // 10 per region, slot centres 2, 6, 10, ... of 40
  REQUIRE(m.samples().rows() == 30);
  std::vector<std::size_t> per(3, 0);
  for (RegionId r : m.labels()) ++per[static_cast<std::size_t>(r)];
  CHECK(per == std::vector<std::size_t>{10, 10, 10});
  // Sample kept at position p of region 0 is member 2 + 4p, training index 3·(2 + 4p): it scores
  // cosine 1 with its own standardised descriptor, so predicting it ranks region 0 first.
  for (std::size_t p = 0; p < 10; ++p) CHECK(top_k_hit(m.predict(s.descriptors[3 * (2 + 4 * p)]), 0, 1));
  CHECK(m.labels().front() == 0);
  CHECK(kept(2, 3).samples().rows() == 9);  // budget / R < k: each region keeps k
  // A region smaller than its share keeps all of its own.
  TrainingSet u = s;
  for (std::size_t i = 0; i < 2; ++i) u.add(std::vector<float>{0.5f, 0.1f, 0.1f, 60.0f + static_cast<float>(i)}, 7);
  AdaptiveConfig c;
  c.budget = 40;  // 4 regions: 10 each; region 7 has 2
  AdaptiveRegionPredictor small(c);
  small.fit(u);
  CHECK(small.samples().rows() == 32);
  CHECK(std::count(small.labels().begin(), small.labels().end(), 7) == 2);
  // Deterministic.
  CHECK(kept(30, 3).samples() == m.samples());
}

TEST_CASE("adaptive: config values outside their domain are refused", "[predict][adaptive]") {
  AdaptiveConfig c;
  c.k = 0;
  CHECK_THROWS_AS(AdaptiveRegionPredictor(c), invalid_argument);
  c = {};
  c.temperature = 0;
  CHECK_THROWS_AS(AdaptiveRegionPredictor(c), invalid_argument);
  c.temperature = std::numeric_limits<float>::infinity();
  CHECK_THROWS_AS(AdaptiveRegionPredictor(c), invalid_argument);
  c = {};
  c.prior_weight = -1;
  CHECK_THROWS_AS(AdaptiveRegionPredictor(c), invalid_argument);
  c.prior_weight = std::nan("");
  AdaptiveRegionPredictor m;
  CHECK_THROWS_AS(m.set_config(c), invalid_argument);
  CHECK(m.config() == AdaptiveConfig{});
}

TEST_CASE("adaptive: a k past the stored samples scores as k = all of them, without a k-sized scratch",
          "[predict][adaptive]") {
  const TrainingSet s = blobs(5, 6);
  AdaptiveConfig all;
  all.k = s.size();
  AdaptiveRegionPredictor a(all);
  a.fit(s);
  AdaptiveConfig huge = all;
  huge.k = std::size_t{1} << 62;  // what a loaded document may hold: R·k would not fit in memory
  AdaptiveRegionPredictor b(huge);
  b.fit(s);
  for (std::size_t i = 0; i < s.size(); i += 5) CHECK(b.predict(s.descriptors[i]) == a.predict(s.descriptors[i]));
}

TEST_CASE("adaptive: fit is deterministic and gives the strong guarantee", "[predict][adaptive]") {
  const TrainingSet s = blobs(2), other = blobs(3, 5, 4);
  AdaptiveRegionPredictor a, b;
  a.fit(s);
  b.fit(s);
  for (const auto& d : s.descriptors) CHECK(a.predict(d) == b.predict(d));
  a.observe(relit(s.descriptors[0]));
  const auto before = a.predict(s.descriptors[3]);
  const auto cond = a.condition().count;
  CHECK_THROWS_AS(a.fit(TrainingSet{}), invalid_argument);
  TrainingSet broken = other;
  broken.regions.pop_back();  // inconsistent sizes
  CHECK_THROWS_AS(a.fit(broken), invalid_argument);
  CHECK_THROWS_AS(a.fit(other, [](const TrainingProgress&) { throw std::runtime_error("stop"); }), std::runtime_error);
  CHECK(a.dimension() == 8);
  CHECK(a.condition().count == cond);
  CHECK(a.predict(s.descriptors[3]) == before);
  // A successful fit forgets the condition.
  a.fit(s);
  CHECK(a.condition().count == 0);
  CHECK(a.predict(s.descriptors[3]) == b.predict(s.descriptors[3]));
}

TEST_CASE("adaptive: observing a relit condition recovers the day-time predictions", "[predict][adaptive]") {
  const TrainingSet s = blobs(4, 30);
  AdaptiveConfig c;
  c.prior_weight = 0;  // the condition's own statistics once observed
  AdaptiveRegionPredictor m(c);
  m.fit(s);
  const std::size_t unadapted = hits(m, s, true);
  CHECK(unadapted < s.size() / 2);  // the offset dominates the relit queries: region 10 wins
  for (const auto& d : s.descriptors) m.observe(relit(d));
  CHECK(m.condition().count == s.size());
  CHECK(hits(m, s, true) == s.size());
  // The condition's standardisation is the affine map's: mean a·m0 + b, scale a·s0.
  for (Eigen::Index j = 0; j < 8; ++j) {
    CHECK(m.query_mean()(j) == Approx(3.0 * m.training_mean()(j) + offset(static_cast<std::size_t>(j))).epsilon(1e-5));
    CHECK(m.query_scale()(j) == Approx(3.0 * m.training_scale()(j)).epsilon(1e-4));
  }
  // Bad observations change nothing.
  const auto q = m.query_mean();
  CHECK_THROWS_AS(m.observe(std::vector<float>(8, std::nanf(""))), non_finite_value);
  CHECK_THROWS_AS(m.observe(std::vector<float>(3, 1.0f)), dimension_mismatch);
  CHECK(m.condition().count == s.size());
  CHECK(m.query_mean() == q);
  // new_condition() goes back to the training statistics.
  m.new_condition();
  CHECK(m.condition().count == 0);
  CHECK(hits(m, s, true) == unadapted);
  CHECK(m.query_mean() == m.training_mean());
}

TEST_CASE("adaptive: the prior weight shrinks the condition statistics towards the training ones", "[predict][adaptive]") {
  const TrainingSet s = blobs(5);
  AdaptiveConfig c;
  c.prior_weight = 3;
  AdaptiveRegionPredictor m(c);
  m.fit(s);
  std::vector<float> x(8, 10.0f);
  m.observe(x);
  for (Eigen::Index j = 0; j < 8; ++j) {
    const double m0 = m.training_mean()(j), s0 = m.training_scale()(j);
    const double mean = (10.0 + 3 * m0) / 4, ex2 = (100.0 + 3 * (s0 * s0 + m0 * m0)) / 4;
    CHECK(m.query_mean()(j) == Approx(mean).epsilon(1e-6));
    CHECK(m.query_scale()(j) == Approx(std::sqrt(ex2 - mean * mean)).epsilon(1e-5));
  }
}

TEST_CASE("adaptive: JSON round trip is exact, also of the condition statistics", "[predict][adaptive][json]") {
  const TrainingSet s = blobs(6, 6);
  AdaptiveConfig c;
  c.k = 2;
  c.temperature = 7.5f;
  c.prior_weight = 4;
  AdaptiveRegionPredictor m(c);
  m.fit(s);
  for (std::size_t i = 0; i < 5; ++i) m.observe(relit(s.descriptors[i]));
  const nlohmann::json j = m;
  CHECK(j["schema"] == "regionmem.adaptive/1");
  const auto back = nlohmann::json::parse(j.dump()).get<AdaptiveRegionPredictor>();
  CHECK(back.config() == c);
  CHECK(back.condition().count == 5);
  {  // a document written before the budget existed: refits keep every sample
    auto old = j;
    old["config"].erase("budget");
    CHECK(old.get<AdaptiveRegionPredictor>().config().budget == 0);
  }
  for (const auto& d : s.descriptors) CHECK(back.predict(relit(d)) == m.predict(relit(d)));
  CHECK(nlohmann::json(back) == j);
  const auto path = (std::filesystem::temp_directory_path() / "regionmem_test_predict_adaptive.json").string();
  io::save_predictor(path, m);
  CHECK(io::load_predictor<AdaptiveRegionPredictor>(path).predict(s.descriptors[0]) == m.predict(s.descriptors[0]));
  std::filesystem::remove(path);
}

TEST_CASE("adaptive: an unfitted model's document loads as an unfitted model with its config", "[predict][adaptive][json]") {
  // A RegionMemory saved before its predictor is fitted writes this document: it must load.
  AdaptiveConfig c;
  c.k = 3;
  c.budget = 64;
  const AdaptiveRegionPredictor fresh(c);
  const nlohmann::json j = fresh;
  const auto back = nlohmann::json::parse(j.dump()).get<AdaptiveRegionPredictor>();
  CHECK(back.dimension() == 0);
  CHECK(back.config() == c);
  CHECK(nlohmann::json(back) == j);
  CHECK_THROWS_AS(back.predict(std::vector<float>(4, 1.0f)), invalid_argument);  // still unfitted
  auto half = j;  // samples without labels is not an unfitted model: set_state refuses it
  half["samples"] = {{1.0, 2.0}};
  CHECK_THROWS_AS(half.get<AdaptiveRegionPredictor>(), format_error);
  auto counted = j;
  counted["condition"]["count"] = 3;
  CHECK_THROWS_AS(counted.get<AdaptiveRegionPredictor>(), format_error);
}

TEST_CASE("adaptive: malformed documents are rejected with format_error, the target unchanged", "[predict][adaptive][json]") {
  const TrainingSet s = blobs(7, 4, 3);
  AdaptiveRegionPredictor m;
  m.fit(s);
  m.observe(s.descriptors[0]);
  const nlohmann::json good = m;
  AdaptiveRegionPredictor target;
  target.fit(blobs(8, 2, 3));
  const auto reference = target.predict(s.descriptors[1]);
  auto rejects = [&](const nlohmann::json& j) {
    CHECK_THROWS_AS(from_json(j, target), format_error);
    CHECK(target.predict(s.descriptors[1]) == reference);
  };
  rejects(nlohmann::json::array());
  { auto j = good; j["schema"] = "regionmem.adaptive/2"; rejects(j); }
  { auto j = good; j["extra"] = 1; rejects(j); }                       // unknown field
  { auto j = good; j["config"]["extra"] = 1; rejects(j); }
  { auto j = good; j["condition"]["extra"] = 1; rejects(j); }
  for (const char* key : {"config", "labels", "samples", "training_mean", "training_scale", "condition"}) {
    auto j = good;
    j.erase(key);
    rejects(j);
  }
  { auto j = good; j["config"].erase("k"); rejects(j); }
  { auto j = good; j["config"]["k"] = 0; rejects(j); }
  { auto j = good; j["config"]["k"] = 2.5; rejects(j); }
  { auto j = good; j["config"]["k"] = 1e300; rejects(j); }
  { auto j = good; j["config"]["temperature"] = -1.0; rejects(j); }
  { auto j = good; j["config"]["temperature"] = 1e300; rejects(j); }  // not a float
  { auto j = good; j["config"]["prior_weight"] = -0.5; rejects(j); }
  { auto j = good; j["config"]["prior_weight"] = "20"; rejects(j); }
  { auto j = good; j["config"]["budget"] = -1; rejects(j); }
  { auto j = good; j["config"]["budget"] = 2.5; rejects(j); }
  { auto j = good; j["labels"].push_back(10); rejects(j); }            // one label too many
  { auto j = good; j["labels"][0] = -1; rejects(j); }
  { auto j = good; j["labels"] = nlohmann::json::array(); j["samples"] = nlohmann::json::array(); rejects(j); }
  { auto j = good; j["samples"][1].push_back(0.0); rejects(j); }       // ragged
  { auto j = good; j["samples"][0][0] = 1e39; rejects(j); }
  { auto j = good; j["samples"][0][0] = "x"; rejects(j); }
  { auto j = good; j["training_mean"].push_back(0.0); rejects(j); }
  { auto j = good; j["training_scale"][0] = 0.0; rejects(j); }
  { auto j = good; j["training_scale"][0] = -2.0; rejects(j); }
  { auto j = good; j["training_scale"][0] = 1e-7; rejects(j); }      // below fit()'s floor
  { auto j = good; j["training_mean"][0] = 1e31; rejects(j); }
  { auto j = good; j["condition"]["sum"][0] = 1e300; rejects(j); }     // query mean out of range
  { auto j = good; j["condition"]["count"] = -1; rejects(j); }
  { auto j = good; j["condition"]["count"] = 1.5; rejects(j); }
  { auto j = good; j["condition"]["sum"].push_back(1.0); rejects(j); }
  { auto j = good; j["condition"]["sum_squares"][0] = -1.0; rejects(j); }
  { auto j = good; j["condition"]["sum"] = nlohmann::json::array(); j["condition"]["sum_squares"] = nlohmann::json::array(); rejects(j); }
  // Empty condition sums with count 0 are allowed (a model that has not observed yet).
  {
    auto j = good;
    j["condition"] = {{"count", 0}, {"sum", nlohmann::json::array()}, {"sum_squares", nlohmann::json::array()}};
    CHECK(j.get<AdaptiveRegionPredictor>().condition().count == 0);
  }
  CHECK_THROWS_AS(nlohmann::json::parse(R"({"schema": "regionmem.adaptive/1"})").get<AdaptiveRegionPredictor>(), format_error);
}

TEST_CASE("adaptive: on GardensPoint night, observing the walk beats kNN and the unadapted model", "[predict][adaptive][data]") {
  const char* env = std::getenv("REGIONMEM_DATA_DIR");
  const std::filesystem::path gp = std::filesystem::path(env ? env : "") / "gardens_point" / "embeddings";
  REQUIRE(std::filesystem::exists(gp));
  const auto day = io::read_descriptor_file((gp / "day_left.txt").string(), 1024);
  const auto night = io::read_descriptor_file((gp / "night_right.txt").string(), 1024);
  REQUIRE(day.size() == night.size());
  // 10 places of 20 consecutive images (image i of both walks shows the same place).
  auto region = [](std::size_t i) { return static_cast<RegionId>(i / 20); };
  TrainingSet s;
  for (std::size_t i = 0; i < day.size(); ++i) s.add(day[i], region(i));
  AdaptiveRegionPredictor adaptive, fixed;
  adaptive.fit(s);
  fixed.fit(s);
  KnnRegionPredictor knn;
  knn.fit(s);
  std::size_t h_adaptive = 0, h_fixed = 0, h_knn = 0;
  for (std::size_t i = 0; i < night.size(); ++i) {
    adaptive.observe(night[i]);  // unlabelled, in walk order, before the prediction
    h_adaptive += top_k_hit(adaptive.predict(night[i]), region(i), 1) ? 1 : 0;
    h_fixed += top_k_hit(fixed.predict(night[i]), region(i), 1) ? 1 : 0;
    h_knn += top_k_hit(knn.predict(night[i]), region(i), 1) ? 1 : 0;
  }
  INFO("top-1 hits of 200: adaptive " << h_adaptive << ", unadapted " << h_fixed << ", kNN " << h_knn);
  CHECK(h_adaptive > h_knn);
  CHECK(h_adaptive > h_fixed);
}
