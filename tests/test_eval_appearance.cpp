// SPDX-License-Identifier: BSD-3-Clause
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <cmath>
#include <numbers>

#include "regionmem/eval/appearance.hpp"

using namespace regionmem;
using eval::AppearanceModel;
using eval::AppearanceParams;
using eval::cosine_similarity;

namespace {
constexpr double deg = std::numbers::pi / 180.0;
// Mean similarity between a view and a second view `dx` metres aside and `dh` radians turned, over
// poses spread over the world, each observation with its own noise.
double mean_similarity(const AppearanceModel& m, double dx, double dh, std::uint32_t c2 = 0, int n = 120) {
  double s = 0;
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector2d q(k * 37.1 - 2000, k * 13.3 + 500);
    const double h = k * 0.7, side = k * 1.3;
    const auto a = m.descriptor(q, h, 0, 2 * static_cast<std::uint64_t>(k) + 100);
    const auto b = m.descriptor(q + dx * Eigen::Vector2d(std::cos(side), std::sin(side)), h + dh, c2,
                                2 * static_cast<std::uint64_t>(k) + 101);
    s += cosine_similarity(a, b);
  }
  return s / n;
}
}  // namespace

TEST_CASE("appearance: deterministic unit descriptors of dimension D") {
  rc::prop("same inputs give the same unit vector", [] {
    AppearanceParams p;
    p.dimension = *rc::gen::inRange<std::size_t>(8, 64);
    const auto seed = *rc::gen::arbitrary<std::uint64_t>();
    const Eigen::Vector2d pos(*rc::gen::inRange(-100000, 100000) * 0.01, *rc::gen::inRange(-100000, 100000) * 0.01);
    const double h = *rc::gen::inRange(-314, 314) * 0.01;
    const auto cond = *rc::gen::inRange<std::uint32_t>(0, 4);
    const auto noise = *rc::gen::arbitrary<std::uint64_t>();
    const AppearanceModel m1(seed, p), m2(seed, p);
    const auto a = m1.descriptor(pos, h, cond, noise);
    RC_ASSERT(a == m2.descriptor(pos, h, cond, noise));
    RC_ASSERT(a.size() == p.dimension);
    double n2 = 0;
    for (float v : a) n2 += static_cast<double>(v) * v;
    RC_ASSERT(std::abs(n2 - 1.0) < 1e-4);
  });
  // Another world seed is another world.
  const AppearanceModel a(1), b(2);
  CHECK(std::abs(cosine_similarity(a.descriptor({10, 10}, 0, 0, 0), b.descriptor({10, 10}, 0, 0, 0))) < 0.3);
}

TEST_CASE("appearance: similarity decays with distance") {
  const AppearanceModel m(7);
  const double s0 = mean_similarity(m, 0, 0), s2 = mean_similarity(m, 2, 0), s5 = mean_similarity(m, 5, 0),
               s12 = mean_similarity(m, 12, 0), s60 = mean_similarity(m, 60, 0);
  CHECK(s0 > 0.95);
  CHECK(s0 > s2);
  CHECK(s2 > s5);
  CHECK(s5 > s12);
  CHECK(s5 > 0.5);  // a ground-truth match (<= 5 m) still looks like the place
  CHECK(std::abs(s60) < 0.05);  // disjoint views are unrelated
}

TEST_CASE("appearance: similarity decays with heading; the opposite view is another place") {
  const AppearanceModel m(7);
  const double s10 = mean_similarity(m, 0, 10 * deg), s20 = mean_similarity(m, 0, 20 * deg),
               s45 = mean_similarity(m, 0, 45 * deg), s180 = mean_similarity(m, 0, 180 * deg);
  CHECK(mean_similarity(m, 0, 0) > s10);
  CHECK(s10 > s20);
  CHECK(s20 > s45);
  CHECK(s20 > 0.5);
  CHECK(std::abs(s180) < 0.05);
}

TEST_CASE("appearance: a tunable share of places look alike") {
  for (double share : {0.0, 0.1, 0.3}) {
    AppearanceParams p;
    p.alias_probability = share;
    const AppearanceModel m(11, p);
    int aliased = 0;
    const int n = 4000;
    for (int i = 0; i < n; ++i) aliased += m.alias_template(i % 80 - 40, i / 80 - 25) >= 0;
    CHECK(std::abs(aliased / double(n) - share) < 0.03);
  }
  // Two cells copying the same template, seen from the same relative pose, look alike; a plain cell
  // seen the same way does not.
  AppearanceParams p;
  p.alias_probability = 0.3;
  p.alias_templates = 2;
  p.landmarks_per_cell = 12;
  p.noise = 0;
  const AppearanceModel m(5, p);
  std::vector<std::pair<long long, long long>> same, plain;
  for (long long x = 0; x < 60; x += 3)
    for (long long y = 0; y < 60; y += 3) {
      const long long t = m.alias_template(x, y);
      if (t == 0) same.emplace_back(x, y);
      if (t < 0) plain.emplace_back(x, y);
    }
  REQUIRE(same.size() >= 2);
  REQUIRE(plain.size() >= 2);
  const Eigen::Vector2d rel(0.2 * p.cell_size, 0.5 * p.cell_size);
  auto view = [&](std::pair<long long, long long> c) {
    return m.descriptor(Eigen::Vector2d(double(c.first), double(c.second)) * p.cell_size + rel, 0, 0, 0);
  };
  CHECK(m.landmarks_in_cell(same[0].first, same[0].second)[0].appearance_seed ==
        m.landmarks_in_cell(same[1].first, same[1].second)[0].appearance_seed);
  CHECK(cosine_similarity(view(same[0]), view(same[1])) > 0.5);
  CHECK(std::abs(cosine_similarity(view(plain[0]), view(plain[1]))) < 0.3);
}

TEST_CASE("appearance: session condition shifts descriptors by a tunable amount") {
  double last = 2;
  for (double shift : {0.0, 0.3, 1.0}) {
    AppearanceParams p;
    p.condition_shift = shift;
    const AppearanceModel m(3, p);
    const double same = mean_similarity(m, 0, 0, 0), other = mean_similarity(m, 0, 0, 1);
    INFO("shift " << shift);
    if (shift == 0.0) CHECK(std::abs(same - other) < 1e-9);
    else CHECK(other < same - 0.05);
    CHECK(other < last);
    last = other;
  }
}

TEST_CASE("appearance: observation noise is tunable") {
  double last = 2;
  for (double noise : {0.0, 0.15, 0.5}) {
    AppearanceParams p;
    p.noise = noise;
    const AppearanceModel m(3, p);
    const double s = mean_similarity(m, 0, 0);
    INFO("noise " << noise);
    if (noise == 0.0) CHECK(s == Approx(1.0).margin(1e-5));
    // Two independent noise draws of norm sigma around the same unit view: about 1 / (1 + sigma^2).
    CHECK(s == Approx(1.0 / (1.0 + noise * noise)).margin(0.02));
    CHECK(s < last);
    last = s;
  }
}

TEST_CASE("appearance: cost is bounded by the local landmark density") {
  const AppearanceModel m(9);
  const auto& p = m.params();
  const double cells = std::pow(std::ceil(2 * p.view_range / p.cell_size) + 1, 2);
  rc::prop("landmarks in view never exceed the landmarks of the cells within range", [&] {
    const Eigen::Vector2d pos(*rc::gen::inRange(-1000000, 1000000) * 1.0, *rc::gen::inRange(-1000000, 1000000) * 1.0);
    const std::size_t n = m.landmarks_in_view(pos, *rc::gen::inRange(-314, 314) * 0.01);
    RC_ASSERT(n <= static_cast<std::size_t>(cells) * p.landmarks_per_cell);
  });
  // Every landmark is inside its cell.
  for (long long c = -3; c <= 3; ++c)
    for (const auto& l : m.landmarks_in_cell(c, -c)) {
      CHECK(l.position.x() >= double(c) * p.cell_size);
      CHECK(l.position.x() < double(c + 1) * p.cell_size);
    }
}

TEST_CASE("appearance: bad input throws") {
  AppearanceParams p;
  p.dimension = 1;
  CHECK_THROWS_AS(AppearanceModel(1, p), invalid_argument);
  p = {};
  p.alias_probability = 1.5;
  CHECK_THROWS_AS(AppearanceModel(1, p), invalid_argument);
  const AppearanceModel m(1);
  std::vector<float> out(3);
  CHECK_THROWS_AS(m.descriptor({0, 0}, 0, 0, 0, out), dimension_mismatch);
  CHECK_THROWS_AS(m.descriptor({std::nan(""), 0}, 0, 0, 0), non_finite_value);
  CHECK_THROWS_AS(cosine_similarity(std::vector<float>(2), std::vector<float>(3)), dimension_mismatch);
}
