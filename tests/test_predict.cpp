// SPDX-License-Identifier: BSD-3-Clause
// Region prediction: concept conformance of every shipped model and a minimal host type, EMA,
// top-k metrics, training behaviour, JSON round trips, descriptor/position readers.
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <cstdlib>
#include <filesystem>
#include <sstream>

#include "regionmem/io/descriptors.hpp"
#include "regionmem/io/predict_json.hpp"
#include "regionmem/predict/predict.hpp"

using namespace regionmem;
using namespace regionmem::predict;

namespace {

// The smallest host model: a fixed table, what a wrapped external network looks like.
struct MinimalPredictor {
  std::size_t dimension() const { return 2; }
  std::vector<ScoredRegion> predict(std::span<const float> d) const {
    if (d.size() != 2) throw dimension_mismatch("MinimalPredictor", 2, d.size());
    return {{3, d[0] > d[1] ? 1.0f : 0.0f}, {8, d[0] > d[1] ? 0.0f : 1.0f}};
  }
};
struct ReturnsFloats {  // wrong result type
  std::size_t dimension() const { return 2; }
  std::vector<float> predict(std::span<const float>) const { return {}; }
};
struct NoDimension {
  std::vector<ScoredRegion> predict(std::span<const float>) const { return {}; }
};
struct MutablePredict {  // predict is not const
  std::size_t dimension() const { return 2; }
  std::vector<ScoredRegion> predict(std::span<const float>) { return {}; }
};
static_assert(RegionPredictor<MinimalPredictor>);
static_assert(!TrainableRegionPredictor<MinimalPredictor>);
static_assert(!RegionPredictor<ReturnsFloats>);
static_assert(!RegionPredictor<NoDimension>);
static_assert(!RegionPredictor<MutablePredict>);
static_assert(TrainableRegionPredictor<MlpRegionPredictor>);
static_assert(TrainableRegionPredictor<CentroidRegionPredictor>);
static_assert(TrainableRegionPredictor<KnnRegionPredictor>);

// Gaussian blobs: region ids 10, 20, 30 (sparse on purpose), `per` samples each, dimension d.
TrainingSet blobs(std::uint64_t seed, std::size_t per = 20, std::size_t d = 8, float noise = 0.3f) {
  Engine rng(seed);
  TrainingSet s;
  for (std::size_t i = 0; i < 3 * per; ++i) {
    const std::size_t c = i % 3;
    std::vector<float> x(d);
    for (std::size_t j = 0; j < d; ++j)
      x[j] = (j % 3 == c ? 2.0f : 0.2f) + noise * (2 * uniform01(rng) - 1);
    s.add(x, static_cast<RegionId>(10 * (c + 1)));
  }
  return s;
}

MlpConfig small_config() {
  MlpConfig c;
  c.hidden = {16, 8};
  c.batch_size = 16;
  c.max_epochs = 60;
  c.learning_rate = 1e-2f;
  c.seed = 7;
  return c;
}

template <class P>
void check_conformance(const P& p, const TrainingSet& s) {
  REQUIRE(p.dimension() == s.dimension());
  const auto regions = s.distinct_regions();
  std::size_t hits = 0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const auto out = p.predict(s.descriptors[i]);
    REQUIRE(out.size() == regions.size());
    for (std::size_t r = 0; r < out.size(); ++r) {
      CHECK(out[r].region == regions[r]);  // ascending, every known region
      CHECK(out[r].score >= 0.0f);
      CHECK(out[r].score <= 1.0f);
    }
    hits += top_k_hit(out, s.regions[i], 1) ? 1 : 0;
  }
  CHECK(hits == s.size());  // separable blobs are learned perfectly
  std::vector<float> wrong(s.dimension() + 1, 0.0f);
  CHECK_THROWS_AS(p.predict(wrong), dimension_mismatch);
  std::vector<float> nan_d(s.dimension(), std::nanf(""));
  CHECK_THROWS_AS(p.predict(nan_d), non_finite_value);
  CHECK(score_of(p.predict(s.descriptors[0]), 99) == 0.0f);  // unknown region scores 0
  // The Eigen overload gives the same answer.
  const Eigen::VectorXf v = Eigen::Map<const Eigen::VectorXf>(s.descriptors[1].data(), static_cast<Eigen::Index>(s.dimension()));
  CHECK(predict::predict(p, v) == p.predict(s.descriptors[1]));
}

}  // namespace

TEST_CASE("predict: every shipped model conforms to TrainableRegionPredictor", "[predict][concept]") {
  const TrainingSet s = blobs(1);
  SECTION("mlp") {
    MlpRegionPredictor m(small_config());
    CHECK(m.dimension() == 0);
    CHECK_THROWS_AS(m.predict(s.descriptors[0]), invalid_argument);
    m.fit(s);
    check_conformance(m, s);
  }
  SECTION("centroid") {
    CentroidRegionPredictor m;
    m.fit(s);
    check_conformance(m, s);
  }
  SECTION("knn") {
    KnnRegionPredictor m(3);
    m.fit(s);
    check_conformance(m, s);
  }
  SECTION("minimal host type") {
    MinimalPredictor m;
    const std::vector<float> d{2.0f, 1.0f};
    CHECK(m.predict(d) == std::vector<ScoredRegion>{{3, 1.0f}, {8, 0.0f}});
  }
}

TEST_CASE("predict: TrainingSet validates samples and keeps the strong guarantee", "[predict]") {
  TrainingSet s;
  CHECK(s.dimension() == 0);
  s.add(std::vector<float>{1, 2, 3}, 4);
  CHECK_THROWS_AS(s.add(std::vector<float>{1, 2}, 4), dimension_mismatch);
  CHECK_THROWS_AS(s.add(std::vector<float>{1, NAN, 3}, 4), non_finite_value);
  CHECK_THROWS_AS(s.add(std::vector<float>{1, 2, 3}, no_region), invalid_argument);
  CHECK_THROWS_AS(s.add(std::vector<float>{}, 1), invalid_argument);
  CHECK(s.size() == 1);
  s.add(Eigen::Vector3f(0, 0, 1), 2);
  CHECK(s.distinct_regions() == std::vector<RegionId>{2, 4});
  MlpRegionPredictor m(small_config());
  CHECK_THROWS_AS(m.fit(TrainingSet{}), invalid_argument);
}

TEST_CASE("predict: EMA initialises with the first output and follows p = a o + (1 - a) p", "[predict][ema]") {
  EmaFilter f;
  CHECK(f.alpha == 0.9f);
  CHECK(f.scores().empty());
  const std::vector<ScoredRegion> o1{{1, 0.2f}, {2, 0.8f}};
  CHECK(f.update(o1) == o1);
  const std::vector<ScoredRegion> o2{{2, 0.0f}, {1, 1.0f}, {5, 0.4f}};  // unsorted, region 5 is new
  const auto& p = f.update(o2);
  REQUIRE(p.size() == 3);
  CHECK(p[0].region == 1);
  CHECK(p[0].score == Approx(0.9 * 1.0 + 0.1 * 0.2));
  CHECK(p[1].region == 2);
  CHECK(p[1].score == Approx(0.1 * 0.8));
  CHECK(p[2] == ScoredRegion{5, 0.4f});  // enters at its first score
  // A region missing from an update is dropped.
  CHECK(f.update(std::vector<ScoredRegion>{{5, 0.4f}}) == std::vector<ScoredRegion>{{5, 0.4f}});
  // Bad input leaves the state unchanged.
  const auto before = f.scores();
  CHECK_THROWS_AS(f.update(std::vector<ScoredRegion>{{1, 1.5f}}), invalid_argument);
  CHECK_THROWS_AS(f.update(std::vector<ScoredRegion>{{1, NAN}}), invalid_argument);
  CHECK_THROWS_AS(f.update(std::vector<ScoredRegion>{{1, 0.1f}, {1, 0.2f}}), invalid_argument);
  CHECK(f.scores() == before);
  f.reset();
  CHECK(f.scores().empty());
  CHECK(f.update(o1) == o1);
  CHECK_THROWS_AS(EmaFilter(0.0f), invalid_argument);
  CHECK_THROWS_AS(EmaFilter(1.5f), invalid_argument);
  EmaFilter none(1.0f);
  none.update(o1);
  CHECK(none.update(o2) == std::vector<ScoredRegion>{{1, 1.0f}, {2, 0.0f}, {5, 0.4f}});
}

TEST_CASE("predict: EMA stays in [0, 1] and between the old state and the new output", "[predict][ema]") {
  rc::prop("range and convexity", [] {
    const float alpha = *rc::gen::element(0.1f, 0.5f, 0.9f, 1.0f);
    const auto steps = *rc::gen::inRange(1, 20);
    EmaFilter f(alpha);
    for (int t = 0; t < steps; ++t) {
      const auto n = *rc::gen::inRange<RegionId>(0, 6);
      std::vector<ScoredRegion> o;
      for (RegionId r = 0; r < n; ++r)
        o.push_back({r * 2, static_cast<float>(*rc::gen::inRange(0, 1001)) / 1000.0f});
      const auto prev = f.scores();
      const auto& p = f.update(o);
      RC_ASSERT(p.size() == o.size());
      for (std::size_t i = 0; i < p.size(); ++i) {
        RC_ASSERT(p[i].score >= 0.0f && p[i].score <= 1.0f);
        const float old = score_of(prev, p[i].region);
        const bool known = std::any_of(prev.begin(), prev.end(), [&](const ScoredRegion& s) { return s.region == p[i].region; });
        const float lo = known ? std::min(old, o[i].score) : o[i].score;
        const float hi = known ? std::max(old, o[i].score) : o[i].score;
        RC_ASSERT(p[i].score >= lo - 1e-6f && p[i].score <= hi + 1e-6f);
      }
    }
  });
}

TEST_CASE("predict: top-k ranks by score, ties by smaller region id", "[predict][metrics]") {
  const std::vector<ScoredRegion> s{{1, 0.5f}, {2, 0.9f}, {3, 0.5f}, {4, 0.1f}};
  CHECK(rank_of(s, 2) == 0);
  CHECK(rank_of(s, 1) == 1);
  CHECK(rank_of(s, 3) == 2);
  CHECK(rank_of(s, 4) == 3);
  CHECK(rank_of(s, 9) == 4);
  CHECK(top_k_hit(s, 2, 1));
  CHECK_FALSE(top_k_hit(s, 1, 1));
  CHECK(top_k_hit(s, 3, 3));
  CHECK_FALSE(top_k_hit(s, 4, 3));
  CHECK_FALSE(top_k_hit(s, 9, 10));
  CHECK_FALSE(top_k_hit(s, 2, 0));
  const std::vector<std::vector<ScoredRegion>> preds{s, s};
  const std::vector<RegionId> truth{2, 3};
  CHECK(top_k_accuracy(preds, truth, 1) == 0.5);
  CHECK(top_k_accuracy(preds, truth, 3) == 1.0);
  CHECK_THROWS_AS(top_k_accuracy(preds, std::vector<RegionId>{1}, 1), invalid_argument);
}

TEST_CASE("predict: MLP training is deterministic for a seed and reports every epoch", "[predict][mlp]") {
  const TrainingSet s = blobs(2, 10);
  std::vector<TrainingProgress> log;
  MlpRegionPredictor a(small_config()), b(small_config());
  a.fit(s, [&](const TrainingProgress& p) { log.push_back(p); });
  b.fit(s);
  REQUIRE(!log.empty());
  CHECK(log.size() == a.training_summary().epochs);
  for (std::size_t i = 0; i < log.size(); ++i) {
    CHECK(log[i].epoch == i + 1);
    CHECK(log[i].max_epochs == 60);
    CHECK(log[i].best_loss <= log[i].loss);
  }
  CHECK(log.back().loss < log.front().loss);
  for (std::size_t l = 0; l < a.layers().size(); ++l) {
    CHECK(a.layers()[l].weight == b.layers()[l].weight);  // bit-identical
    CHECK(a.layers()[l].bias == b.layers()[l].bias);
  }
  MlpConfig other = small_config();
  other.seed = 8;
  MlpRegionPredictor c(other);
  c.fit(s);
  CHECK(c.layers()[0].weight != a.layers()[0].weight);
}

TEST_CASE("predict: MLP learning-rate schedule decays on plateaus and stops below the minimum", "[predict][mlp]") {
  const TrainingSet s = blobs(3, 5);
  MlpConfig c = small_config();
  c.max_epochs = 1000;
  c.learning_rate = 0.3f;  // large: the loss oscillates, plateaus come quickly
  c.plateau_threshold = 0.01f;
  c.patience = 2;
  c.lr_decay = 0.1f;
  c.min_learning_rate = 1e-4f;
  std::vector<TrainingProgress> log;
  MlpRegionPredictor m(c);
  m.fit(s, [&](const TrainingProgress& p) { log.push_back(p); });
  REQUIRE(log.size() < 1000);  // stopped by the learning rate, not the epoch limit
  CHECK(m.training_summary().final_learning_rate < c.min_learning_rate);
  // The lr only changes by the decay factor, after `patience` epochs without a new best loss.
  std::size_t bad = 0;
  float lr = c.learning_rate, best = INFINITY;
  for (const auto& p : log) {
    if (p.loss < best * (1.0f - c.plateau_threshold)) {
      best = p.loss;
      bad = 0;
    } else if (++bad >= c.patience) {
      lr *= c.lr_decay;
      bad = 0;
    }
    CHECK(p.learning_rate == lr);
  }
}

TEST_CASE("predict: MLP fit validates its config and leaves the model unchanged on error", "[predict][mlp]") {
  const TrainingSet s = blobs(4, 5);
  MlpRegionPredictor m(small_config());
  m.fit(s);
  const auto before = m.predict(s.descriptors[0]);
  auto bad = [&](auto mutate) {
    MlpConfig c = small_config();
    mutate(c);
    m.config = c;
    CHECK_THROWS_AS(m.fit(s), invalid_argument);
    CHECK(m.predict(s.descriptors[0]) == before);
  };
  bad([](MlpConfig& c) { c.hidden = {4, 0}; });
  bad([](MlpConfig& c) { c.learning_rate = 0; });
  bad([](MlpConfig& c) { c.batch_size = 0; });
  bad([](MlpConfig& c) { c.lr_decay = 1.5f; });
  bad([](MlpConfig& c) { c.class_balance_beta = 1.0f; });
  bad([](MlpConfig& c) { c.focal_gamma = -1; });
  bad([](MlpConfig& c) { c.min_learning_rate = 2 * c.learning_rate; });
  bad([](MlpConfig& c) { c.input_noise = -0.1f; });
  bad([](MlpConfig& c) { c.weight_decay = NAN; });
  // A throwing progress callback aborts training without touching the model.
  m.config = small_config();
  m.config.seed = 99;
  CHECK_THROWS_AS(m.fit(s, [](const TrainingProgress&) { throw std::runtime_error("stop"); }), std::runtime_error);
  CHECK(m.predict(s.descriptors[0]) == before);
}

TEST_CASE("predict: a region created after training scores 0 until the next fit", "[predict][mlp]") {
  TrainingSet s = blobs(5, 8);
  MlpRegionPredictor m(small_config());
  m.fit(s);
  CHECK_FALSE(m.knows(40));
  std::vector<float> x(s.dimension(), 5.0f);
  for (int i = 0; i < 8; ++i) s.add(x, 40);
  CHECK(score_of(m.predict(x), 40) == 0.0f);
  EmaFilter f;
  f.update(m.predict(x));
  m.fit(s);
  CHECK(m.knows(40));
  const auto out = m.predict(x);
  CHECK(score_of(f.update(out), 40) == score_of(out, 40));  // enters the EMA at its first score
  CHECK(top_k_hit(out, 40, 1));
}

TEST_CASE("predict: standardisation is learned from the training set and can be off", "[predict][mlp]") {
  const TrainingSet s = blobs(6, 10);
  MlpConfig c = small_config();
  MlpRegionPredictor on(c);
  on.fit(s);
  REQUIRE(on.input_mean().size() == static_cast<Eigen::Index>(s.dimension()));
  double m0 = 0;
  for (const auto& d : s.descriptors) m0 += d[0];
  CHECK(on.input_mean()(0) == Approx(m0 / static_cast<double>(s.size())).epsilon(1e-5));
  CHECK((on.input_scale().array() > 0).all());
  c.standardize = false;
  MlpRegionPredictor off(c);
  off.fit(s);
  CHECK(off.input_mean().size() == 0);
  check_conformance(off, s);
}

TEST_CASE("predict: input noise and weight decay regularise but still learn separable data", "[predict][mlp]") {
  const TrainingSet s = blobs(10, 8);
  MlpRegionPredictor plain(small_config());
  plain.fit(s);
  MlpConfig c = small_config();
  c.input_noise = 0.3f;
  MlpRegionPredictor reg(c), reg2(c);
  reg.fit(s);
  reg2.fit(s);
  CHECK(reg.layers()[0].weight != plain.layers()[0].weight);
  CHECK(reg.layers()[0].weight == reg2.layers()[0].weight);  // the noise is seeded too
  check_conformance(reg, s);
  MlpConfig w = small_config();
  w.weight_decay = 0.05f;
  MlpRegionPredictor decayed(w);
  decayed.fit(s);
  CHECK(decayed.layers()[0].weight.norm() < plain.layers()[0].weight.norm());
  check_conformance(decayed, s);
}

TEST_CASE("predict: l2_normalize makes the MLP invariant to the descriptor scale", "[predict][mlp]") {
  const TrainingSet s = blobs(9, 6);
  MlpConfig c = small_config();
  c.l2_normalize = true;
  MlpRegionPredictor m(c);
  m.fit(s);
  CHECK(m.input_l2_normalized());
  check_conformance(m, s);
  std::vector<float> x = s.descriptors[0], x3 = x;
  for (auto& v : x3) v *= 3.0f;
  const auto a = m.predict(x), b = m.predict(x3);
  for (std::size_t r = 0; r < a.size(); ++r) CHECK(a[r].score == Approx(b[r].score).margin(1e-5));
  const auto back = nlohmann::json::parse(nlohmann::json(m).dump()).get<MlpRegionPredictor>();
  CHECK(back.input_l2_normalized());
  CHECK(back.predict(x) == a);
}

TEST_CASE("predict: JSON round trip of every shipped model is exact", "[predict][json]") {
  const TrainingSet s = blobs(7, 6);
  MlpRegionPredictor mlp(small_config());
  mlp.fit(s);
  CentroidRegionPredictor cen;
  cen.fit(s);
  KnnRegionPredictor knn(4);
  knn.fit(s);
  const nlohmann::json jm = mlp, jc = cen, jk = knn;
  CHECK(jm["schema"] == "regionmem.mlp/1");
  const auto mlp2 = nlohmann::json::parse(jm.dump()).get<MlpRegionPredictor>();
  const auto cen2 = nlohmann::json::parse(jc.dump()).get<CentroidRegionPredictor>();
  const auto knn2 = nlohmann::json::parse(jk.dump()).get<KnnRegionPredictor>();
  CHECK(knn2.k == 4);
  CHECK(mlp2.config.hidden == mlp.config.hidden);
  for (const auto& d : s.descriptors) {
    CHECK(mlp2.predict(d) == mlp.predict(d));
    CHECK(cen2.predict(d) == cen.predict(d));
    CHECK(knn2.predict(d) == knn.predict(d));
  }
  CHECK(nlohmann::json(mlp2) == jm);
  // Files.
  const auto path = (std::filesystem::temp_directory_path() / "regionmem_test_predict_mlp.json").string();
  io::save_predictor(path, mlp);
  CHECK(io::load_predictor<MlpRegionPredictor>(path).predict(s.descriptors[0]) == mlp.predict(s.descriptors[0]));
  std::filesystem::remove(path);
  CHECK_THROWS_AS(io::load_predictor<MlpRegionPredictor>(path), io_error);
}

TEST_CASE("predict: an unfitted model's document loads as an unfitted model with its config", "[predict][json]") {
  // A RegionMemory saved before its predictor is fitted writes this document: it must load.
  MlpRegionPredictor fresh(small_config());
  const nlohmann::json j = fresh;
  const auto back = nlohmann::json::parse(j.dump()).get<MlpRegionPredictor>();
  CHECK(back.dimension() == 0);
  CHECK(back.config.hidden == fresh.config.hidden);
  CHECK(nlohmann::json(back) == j);
  auto fitted = j;  // an empty layer list with a dimension is not an unfitted model
  fitted["input_dimension"] = 4;
  CHECK_THROWS_WITH(fitted.get<MlpRegionPredictor>(), Catch::Contains("\"layers\" is not a non-empty array"));
  auto with_regions = j;
  with_regions["regions"] = {0, 1};
  CHECK_THROWS_AS(with_regions.get<MlpRegionPredictor>(), format_error);
}

TEST_CASE("predict: malformed model documents are rejected with format_error", "[predict][json]") {
  const TrainingSet s = blobs(8, 4);
  MlpRegionPredictor mlp(small_config());
  mlp.fit(s);
  const nlohmann::json good = mlp;
  auto rejects = [](nlohmann::json j) { CHECK_THROWS_AS(j.get<MlpRegionPredictor>(), format_error); };
  { auto j = good; j["schema"] = "regionmem.mlp/2"; rejects(j); }
  { auto j = good; j.erase("layers"); rejects(j); }
  { auto j = good; j["regions"] = {1, 2}; rejects(j); }           // 3 outputs
  { auto j = good; j["regions"] = {30, 20, 10}; rejects(j); }     // not ascending
  { auto j = good; j["layers"][1]["weight"][0].push_back(1.0); rejects(j); }  // ragged
  { auto j = good; j["layers"][0]["bias"].push_back(1.0); rejects(j); }
  { auto j = good; j["input_dimension"] = 3; rejects(j); }
  { auto j = good; j["standardize"]["scale"][0] = -1.0; rejects(j); }
  { auto j = good; j["activation"] = "tanh"; rejects(j); }
  { auto j = good; j["layers"][0]["weight"][0][0] = "x"; rejects(j); }
  // Numbers of the wrong kind or range (fuzz_predict_json found the first: a float read as size_t).
  { auto j = good; j["config"]["batch_size"] = 1e300; rejects(j); }
  { auto j = good; j["config"]["max_epochs"] = -1; rejects(j); }
  { auto j = good; j["config"]["seed"] = 1.5; rejects(j); }
  { auto j = good; j["config"]["hidden"] = {1e300}; rejects(j); }
  { auto j = good; j["config"]["learning_rate"] = 1e300; rejects(j); }  // finite double, not a float
  { auto j = good; j["config"]["standardize"] = "yes"; rejects(j); }
  { auto j = good; j["input_dimension"] = 1e300; rejects(j); }
  { auto j = good; j["input_dimension"] = 4.0; rejects(j); }
  { auto j = good; j["layers"][0]["weight"][0][0] = 1e39; rejects(j); }
  { auto j = good; j["layers"][0]["bias"][0] = -1e300; rejects(j); }
  { auto j = good; j["regions"][0] = 0.5; rejects(j); }
  for (const double k : {1e300, 2.5, -3.0})
    CHECK_THROWS_AS(nlohmann::json({{"schema", "regionmem.knn/1"}, {"k", k}, {"labels", {1}}, {"samples", {{1.0}}}}).get<KnnRegionPredictor>(), format_error);
  CHECK_THROWS_AS(nlohmann::json({{"schema", "regionmem.knn/1"}, {"k", 0}, {"labels", {1}}, {"samples", {{1.0}}}}).get<KnnRegionPredictor>(), format_error);
  CHECK_THROWS_AS(nlohmann::json({{"schema", "regionmem.centroid/1"}, {"regions", {1, 2}}, {"centroids", {{1.0}}}}).get<CentroidRegionPredictor>(), format_error);
}

TEST_CASE("predict: a head given as layer tensors (PyTorch export) predicts sigmoid(W2 relu(W1 x + b1) + b2)", "[predict][json]") {
  // Hand-made 2-2-2 network, rows = out, columns = in (torch nn.Linear layout).
  const nlohmann::json j = {{"schema", "regionmem.mlp/1"}, {"input_dimension", 2}, {"regions", {4, 9}},
                            {"standardize", nullptr}, {"activation", "relu"}, {"output", "sigmoid"},
                            {"layers", {{{"weight", {{1.0, 0.0}, {0.0, -1.0}}}, {"bias", {0.0, 0.5}}},
                                        {{"weight", {{2.0, 1.0}, {-1.0, 0.0}}}, {"bias", {0.0, 1.0}}}}}};
  const auto m = j.get<MlpRegionPredictor>();
  const std::vector<float> x{1.0f, 2.0f};  // h = relu([1, -1.5]) = [1, 0]; z = [2, 0]
  const auto out = m.predict(x);
  REQUIRE(out.size() == 2);
  CHECK(out[0].region == 4);
  CHECK(out[0].score == Approx(1.0 / (1.0 + std::exp(-2.0))));
  CHECK(out[1].score == Approx(0.5));
}

TEST_CASE("io: descriptor and position files parse strictly, errors name file and line", "[predict][io]") {
  {
    std::istringstream in("a.jpg 1 2.5 -3\nb.jpg 0 0 1e2\r\n");
    const auto d = io::read_descriptors(in, "t.txt");
    REQUIRE(d.size() == 2);
    CHECK(d.dimension() == 3);
    CHECK(d.names[1] == "b.jpg");
    CHECK(d.descriptors[1][2] == 100.0f);
  }
  auto fails_at = [](const std::string& text, std::size_t line, std::size_t dim = 0) {
    std::istringstream in(text);
    try {
      (void)io::read_descriptors(in, "t.txt", dim);
      FAIL("no parse_error for: " << text);
    } catch (const parse_error& e) {
      CHECK(e.line() == line);
      CHECK(e.source() == "t.txt");
    }
  };
  fails_at("a 1 2\nb 1\n", 2);         // dimension changes
  fails_at("a 1 2\n\nb 1 2\n", 2);    // blank line
  fails_at("a 1 x\n", 1);
  fails_at("a 1 nan\n", 1);
  fails_at("a 1 1e60\n", 1);           // overflows float
  fails_at("a\n", 1);
  fails_at("", 1);
  fails_at("a 1 2\n", 1, 3);           // expected dimension
  {
    std::istringstream in("0.5,1\n -2 , 3e-1\n");
    const auto p = io::read_positions(in, "p.csv");
    REQUIRE(p.size() == 2);
    CHECK(p[1].x() == -2.0);
    CHECK(p[1].y() == 0.3);
  }
  for (const char* bad : {"1,2,3\n", "1\n", "1,x\n", "1,2\n\n", "1,inf\n"}) {
    std::istringstream in(bad);
    CHECK_THROWS_AS(io::read_positions(in, "p.csv"), parse_error);
  }
  CHECK_THROWS_AS(io::read_descriptor_file("/nonexistent/regionmem.txt"), io_error);
}

TEST_CASE("io: the GardensPoint embeddings and positions load with consistent sizes", "[predict][io][data]") {
  const char* env = std::getenv("REGIONMEM_DATA_DIR");
  const std::filesystem::path root = env ? env : "";
  const auto gp = root / "gardens_point";
  REQUIRE(std::filesystem::exists(gp));  // [data]: its ctest case is skipped when the folder is absent
  const auto pos = io::read_position_file((gp / "gp_pos.csv").string());
  for (const char* walk : {"day_left", "day_right", "night_right"}) {
    const auto d = io::read_descriptor_file((gp / "embeddings" / (std::string(walk) + ".txt")).string(), 1024);
    CHECK(d.size() == pos.size());
    CHECK(d.names.front() == "Image000.jpg");
  }
}
