// SPDX-License-Identifier: BSD-3-Clause
// Binary descriptors (predict/binary.hpp): the Hamming-distance predictor's scores, its refusals,
// its JSON document, the binarisation rule, and the facade driven end to end with packed bits
// (RegionMemory's descriptor type is the predictor's).
#include <catch2/catch.hpp>

#include <array>
#include <cmath>
#include <cstdint>
#include <optional>
#include <random>
#include <span>
#include <vector>

#include "regionmem/io/predict_json.hpp"
#include "regionmem/predict/binary.hpp"
#include "regionmem/region_memory.hpp"
#include "support/pose_node.hpp"

using namespace regionmem;
using predict::BinaryDescriptor;
using predict::BinaryKnnRegionPredictor;
using predict::BinaryTrainingSet;
using Words = std::vector<std::uint64_t>;

namespace {

BinaryDescriptor view(const Words& w, std::size_t bits) { return {std::span<const std::uint64_t>(w), bits}; }

/// `regions` regions of `per` samples of 100 bits each: a random prototype per region, each sample
/// the prototype with 8 random bits flipped.
BinaryTrainingSet clustered(std::size_t regions, std::size_t per, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  BinaryTrainingSet s;
  for (std::size_t r = 0; r < regions; ++r) {
    Words proto{rng(), rng() & ((std::uint64_t{1} << 36) - 1)};
    for (std::size_t i = 0; i < per; ++i) {
      Words w = proto;
      for (int f = 0; f < 8; ++f) {
        const auto b = rng() % 100;
        w[b / 64] ^= std::uint64_t{1} << (b % 64);
      }
      s.add(view(w, 100), static_cast<RegionId>(10 + r));
    }
  }
  return s;
}

RegionId best_region(const std::vector<ScoredRegion>& scores) {
  return std::min_element(scores.begin(), scores.end(), more_likely)->region;
}

}  // namespace

TEST_CASE("binary predictor: the region of an exact copy ranks first", "[binary]") {
  const BinaryTrainingSet s = clustered(6, 15, 7);
  for (std::size_t k : {std::size_t{1}, std::size_t{3}}) {
    predict::BinaryKnnConfig cfg;
    cfg.k = k;
    BinaryKnnRegionPredictor p(cfg);
    p.fit(s);
    REQUIRE(p.dimension() == 100);
    REQUIRE(p.regions().size() == 6);
    for (std::size_t i = 0; i < s.size(); ++i) {
      const auto scores = p.predict(s.descriptor(i));
      REQUIRE(scores.size() == 6);
      float total = 0;
      for (std::size_t c = 0; c < scores.size(); ++c) {
        CHECK(scores[c].score >= 0.0f);
        CHECK(scores[c].score <= 1.0f);
        if (c > 0) CHECK(scores[c - 1].region < scores[c].region);
        total += scores[c].score;
      }
      CHECK(total == Approx(1.0f).epsilon(1e-5));
      CHECK(best_region(scores) == s.regions[i]);
    }
  }
}

TEST_CASE("binary predictor: scores are the softmax of 1 - 2h/bits over the k nearest", "[binary]") {
  // Region 1: all zeros and one bit set; region 2: all ones. Query all zeros, k = 2:
  // s_1 = 1 - 2 * (0 + 1) / 2 / 64, s_2 = 1 - 2 * 64 / 64 = -1.
  BinaryTrainingSet s;
  s.add(view(Words{0}, 64), 1);
  s.add(view(Words{1}, 64), 1);
  s.add(view(Words{~std::uint64_t{0}}, 64), 2);
  predict::BinaryKnnConfig cfg;
  cfg.k = 2;
  cfg.temperature = 2.0f;
  BinaryKnnRegionPredictor p(cfg);
  p.fit(s);
  const auto scores = p.predict(view(Words{0}, 64));
  REQUIRE(scores.size() == 2);
  const double s1 = 1.0 - 1.0 / 64, s2 = -1.0;
  const double e2 = std::exp(2.0 * (s2 - s1));
  CHECK(scores[0].region == 1);
  CHECK(scores[0].score == Approx(1.0 / (1.0 + e2)));
  CHECK(scores[1].score == Approx(e2 / (1.0 + e2)));
}

TEST_CASE("binary predictor: the budget bounds the kept samples like the default predictor's", "[binary]") {
  const BinaryTrainingSet s = clustered(4, 50, 3);
  predict::BinaryKnnConfig cfg;
  cfg.budget = 40;  // 10 per region
  BinaryKnnRegionPredictor p(cfg);
  p.fit(s);
  CHECK(p.size() == 40);
  const auto kept = predict::detail::budget_samples(s.regions, cfg.k, cfg.budget);
  REQUIRE(kept.size() == 40);
  for (std::size_t j = 0; j < kept.size(); ++j) {
    CHECK(p.labels()[j] == s.regions[kept[j]]);
    const auto a = p.sample(j), b = s.descriptor(kept[j]);
    CHECK(std::equal(a.words.begin(), a.words.end(), b.words.begin(), b.words.end()));
  }
}

TEST_CASE("binary predictor: a k past the stored samples scores as k = all of them", "[binary]") {
  const BinaryTrainingSet s = clustered(3, 4, 9);
  predict::BinaryKnnConfig all;
  all.k = s.size();
  BinaryKnnRegionPredictor a(all);
  a.fit(s);
  predict::BinaryKnnConfig huge = all;
  huge.k = std::size_t{1} << 62;  // what a loaded document may hold: R·k would not fit in memory
  BinaryKnnRegionPredictor b(huge);
  b.fit(s);
  for (std::size_t i = 0; i < s.size(); ++i) CHECK(b.predict(s.descriptor(i)) == a.predict(s.descriptor(i)));
}

TEST_CASE("binary predictor: bad input is refused and changes nothing", "[binary][errors]") {
  BinaryKnnRegionPredictor p;
  CHECK_THROWS_AS(p.predict(view(Words{0, 0}, 100)), invalid_argument);  // not fitted
  CHECK_THROWS_WITH(p.fit(BinaryTrainingSet{}), Catch::Contains("empty training set"));
  predict::BinaryKnnConfig bad;
  bad.k = 0;
  CHECK_THROWS_WITH(BinaryKnnRegionPredictor(bad), Catch::Contains("k must be >= 1"));
  bad.k = 1;
  bad.temperature = std::nanf("");
  CHECK_THROWS_WITH(p.set_config(bad), Catch::Contains("temperature"));
  CHECK(p.config() == predict::BinaryKnnConfig{});

  const BinaryTrainingSet s = clustered(3, 5, 11);
  p.fit(s);
  const auto before = p.predict(s.descriptor(0));
  CHECK_THROWS_AS(p.predict(view(Words{0, 0}, 120)), dimension_mismatch);         // another bit count
  CHECK_THROWS_WITH(p.predict(view(Words{0}, 100)), Catch::Contains("2 words"));  // too few words
  CHECK_THROWS_WITH(p.predict(view(Words{0, std::uint64_t{1} << 40}, 100)),       // a padding bit
                    Catch::Contains("past the bit count"));
  CHECK_THROWS_WITH(p.set_state({1, no_region}, 64, Words{0, 0}), Catch::Contains("no_region"));
  CHECK_THROWS_WITH(p.set_state({1, 2}, 64, Words{0}), Catch::Contains("words for 2 samples"));
  CHECK_THROWS_WITH(p.set_state({}, 64, Words{}), Catch::Contains("no samples"));
  CHECK(p.predict(s.descriptor(0)) == before);

  BinaryTrainingSet t = s;
  CHECK_THROWS_AS(t.add(view(Words{0}, 64), 1), dimension_mismatch);
  CHECK_THROWS_WITH(t.add(view(Words{0, 0}, 100), no_region), Catch::Contains("no_region"));
  CHECK_THROWS_WITH(t.add(view(Words{}, 0), 1), Catch::Contains("0 bits"));
  CHECK(t.words == s.words);
  CHECK(t.regions == s.regions);
}

TEST_CASE("binary predictor: JSON round trip and malformed documents", "[binary][json]") {
  const BinaryTrainingSet s = clustered(3, 6, 5);
  predict::BinaryKnnConfig cfg;
  cfg.k = 2;
  cfg.budget = 12;
  BinaryKnnRegionPredictor p(cfg);
  const nlohmann::json empty = p;
  CHECK(empty.get<BinaryKnnRegionPredictor>().dimension() == 0);
  p.fit(s);
  const nlohmann::json j = p;
  CHECK(j["schema"] == std::string(io::binary_knn_schema));
  const auto q = j.get<BinaryKnnRegionPredictor>();
  CHECK(q.config() == p.config());
  CHECK(q.labels() == p.labels());
  CHECK(q.words() == p.words());
  for (std::size_t i = 0; i < s.size(); ++i) CHECK(q.predict(s.descriptor(i)) == p.predict(s.descriptor(i)));

  auto bad = j;
  bad["samples"][0][1] = std::uint64_t{1} << 63;  // a padding bit of a 100-bit sample
  CHECK_THROWS_AS(bad.get<BinaryKnnRegionPredictor>(), format_error);
  bad = j;
  bad["samples"][0] = nlohmann::json::array({1});
  CHECK_THROWS_WITH(bad.get<BinaryKnnRegionPredictor>(), Catch::Contains("expected 2 words"));
  bad = j;
  bad["extra"] = 1;
  CHECK_THROWS_AS(bad.get<BinaryKnnRegionPredictor>(), format_error);
  bad = j;
  bad["samples"][0][0] = -1;
  CHECK_THROWS_AS(bad.get<BinaryKnnRegionPredictor>(), format_error);
}

TEST_CASE("binarize_above_median: one bit per entry above the lower median", "[binary]") {
  const std::vector<float> d{0, 3, 0, 1, 5, 0, 2};  // sorted 0 0 0 1 2 3 5: lower median 1
  Words out(1, ~std::uint64_t{0});
  predict::binarize_above_median(d, out);
  CHECK(out[0] == ((1u << 1) | (1u << 4) | (1u << 6)));
  const std::vector<float> even{4, 1, 3, 2};  // lower median 2
  predict::binarize_above_median(even, out);
  CHECK(out[0] == ((1u << 0) | (1u << 2)));
  Words two(2, 7);
  CHECK_THROWS_WITH(predict::binarize_above_median(d, two), Catch::Contains("need 1 words"));
  CHECK(two == Words(2, 7));
  const std::vector<float> nan{1, std::nanf("")};
  CHECK_THROWS_AS(predict::binarize_above_median(nan, out), non_finite_value);
}

namespace {

using BinaryMemory = RegionMemory<PoseNode2d, BinaryKnnRegionPredictor, memory::RegionPolicy>;
constexpr std::size_t bits = 128;

/// A square loop of 60 m sides, 2 m per keyframe; 128 bits: signs of fixed random projections of
/// the place's (cos, sin) features, so a revisit has the same bits.
PoseNode2d pose(std::size_t k) {
  const double s = std::fmod(2.0 * static_cast<double>(k), 240.0);
  PoseNode2d n;
  n.id = static_cast<std::int64_t>(k);
  n.position = s < 60    ? Eigen::Vector2d(s, 0)
               : s < 120 ? Eigen::Vector2d(60, s - 60)
               : s < 180 ? Eigen::Vector2d(180 - s, 60)
                         : Eigen::Vector2d(0, 240 - s);
  n.stamp = static_cast<double>(k);
  return n;
}
Words bits_of(const Eigen::Vector2d& p) {
  static const std::vector<std::array<double, 4>> proj = [] {
    std::mt19937_64 rng(42);
    std::normal_distribution<double> g;
    std::vector<std::array<double, 4>> out(bits);
    for (auto& a : out)
      for (auto& v : a) v = g(rng);
    return out;
  }();
  const std::array<double, 4> f{std::cos(p.x() / 20), std::sin(p.x() / 20), std::cos(p.y() / 20), std::sin(p.y() / 20)};
  Words w(2, 0);
  for (std::size_t b = 0; b < bits; ++b) {
    double dot = 0;
    for (std::size_t c = 0; c < 4; ++c) dot += proj[b][c] * f[c];
    if (dot > 0) w[b / 64] |= std::uint64_t{1} << (b % 64);
  }
  return w;
}
std::size_t hamming(const Words& a, const Words& b) {
  return static_cast<std::size_t>(std::popcount(a[0] ^ b[0]) + std::popcount(a[1] ^ b[1]));
}
/// Keyframes [from, to) through the facade with a Hamming loop search (accepted at distance 0).
std::size_t drive(BinaryMemory& rm, std::size_t from, std::size_t to) {
  std::size_t closures = 0;
  for (std::size_t k = from; k < to; ++k) {
    const PoseNode2d n = pose(k);
    const Words w = bits_of(n.position);
    (void)rm.add_keyframe(n, view(w, bits));
    std::optional<std::int64_t> best;
    std::size_t best_h = bits + 1;
    rm.for_each_candidate([&](std::int64_t c) {
      const std::size_t h = hamming(w, bits_of(rm.graph().position(c)));
      if (h < best_h) best_h = h, best = c;
    });
    const bool accepted = best && best_h == 0 && *best + 1 < n.id;
    if (accepted) {
      (void)rm.add_loop_closure(*best, n.id);
      ++closures;
    }
    (void)rm.decide(best, accepted);
  }
  return closures;
}

}  // namespace

TEST_CASE("region memory with packed bits: add_keyframe, decide, localize; a wrong bit count changes nothing",
          "[binary][facade]") {
  static_assert(std::same_as<BinaryMemory::descriptor_type, BinaryDescriptor>);
  RegionMemoryParams prm;
  prm.clustering.desired_cardinality = 8;
  prm.clustering.radius_upper_bound = 15;
  prm.memory.capacity = 12;
  prm.memory.stm_size = 3;
  BinaryMemory rm(prm);
  (void)drive(rm, 0, 120);  // the first lap, predictor not fitted: no scores
  CHECK(rm.ema().scores().empty());
  BinaryTrainingSet set;
  for (std::size_t k = 0; k < 120; ++k) {
    const Words w = bits_of(pose(k).position);
    set.add(view(w, bits), rm.region_of(static_cast<std::int64_t>(k)));
  }
  rm.predictor().fit(set);
  const std::size_t closures = drive(rm, 120, 240);  // the second lap, scored
  CHECK(closures > 0);
  CHECK(rm.ema().scores().size() == rm.predictor().regions().size());
  CHECK(rm.graph().size() == 240);

  // A keyframe whose descriptor has another bit count: refused, nothing changed.
  const std::size_t wm = rm.memory().size();
  const auto scores = rm.ema().scores();
  const auto cands = rm.candidates();
  const Words w64{0};
  CHECK_THROWS_AS(rm.add_keyframe(pose(240), view(w64, 64)), dimension_mismatch);
  CHECK(rm.graph().size() == 240);
  CHECK_FALSE(rm.graph().contains(240));
  CHECK_FALSE(rm.pending());
  CHECK(rm.memory().size() == wm);
  CHECK(rm.ema().scores() == scores);
  CHECK(rm.candidates() == cands);
  CHECK_THROWS_AS(rm.localize(view(w64, 64)), dimension_mismatch);
  CHECK(rm.ema().scores() == scores);
  CHECK(rm.candidates() == cands);

  // Localization against the fixed map: no node added; the anchor is a node at the estimated pose.
  const PoseNode2d at = pose(30);
  const Words q = bits_of(at.position);
  const auto loc = rm.localize(view(q, bits), at.position);
  CHECK(rm.graph().size() == 240);
  CHECK_FALSE(loc.candidates.empty());
  CHECK(loc.scores.size() == rm.predictor().regions().size());
  CHECK(rm.graph().position(loc.anchor).isApprox(at.position));
}
