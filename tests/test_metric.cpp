// SPDX-License-Identifier: BSD-3-Clause
// Conformance of every metric we ship (and of a host metric) with the DistanceMetric laws.
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <cmath>

#include "regionmem/metric/distance.hpp"

using namespace regionmem;

namespace {
// A host metric: Manhattan distance, without a squared form.
struct Manhattan {
  template <class P>
  double distance(const P& a, const P& b) const {
    return static_cast<double>((a - b).cwiseAbs().sum());
  }
};
static_assert(DistanceMetric<Manhattan, Eigen::Vector2d> && !HasSquaredDistance<Manhattan, Eigen::Vector2d>);
struct NotAMetric {
  double dist(const Eigen::Vector2d&, const Eigen::Vector2d&) const { return 0; }
};
static_assert(!DistanceMetric<NotAMetric, Eigen::Vector2d>);

template <class P>
P gen_point(const std::vector<int>& raw) {
  P p;
  for (Eigen::Index i = 0; i < p.size(); ++i)
    p[i] = static_cast<typename P::Scalar>(raw[static_cast<std::size_t>(i) % raw.size()] % 100000) / 100;
  return p;
}

template <class M, class P>
void check_laws(const char* name) {
  INFO(name);
  rc::prop(name, [] {
    const auto ra = *rc::gen::container<std::vector<int>>(3, rc::gen::arbitrary<int>());
    const auto rb = *rc::gen::container<std::vector<int>>(3, rc::gen::arbitrary<int>());
    const auto rcv = *rc::gen::container<std::vector<int>>(3, rc::gen::arbitrary<int>());
    const P a = gen_point<P>(ra), b = gen_point<P>(rb), c = gen_point<P>(rcv);
    const M m{};
    const double ab = m.distance(a, b), ba = m.distance(b, a), ac = m.distance(a, c), bc = m.distance(b, c);
    RC_ASSERT(ab >= 0.0);
    RC_ASSERT(m.distance(a, a) == 0.0);
    RC_ASSERT(ab == ba);
    RC_ASSERT(ac <= ab + bc + 1e-9 * (1.0 + ab + bc));
    const double sq = squared_distance(m, a, b);
    RC_ASSERT(std::abs(sq - ab * ab) <= 1e-6 * (1.0 + ab * ab));
  });
}
}  // namespace

TEST_CASE("metric: shipped and host metrics obey the DistanceMetric laws", "[metric][property]") {
  check_laws<Euclidean, Eigen::Vector2d>("Euclidean 2-D");
  check_laws<Euclidean, Eigen::Vector3d>("Euclidean 3-D");
  check_laws<Euclidean, Eigen::Vector3f>("Euclidean 3-D float");
  check_laws<Manhattan, Eigen::Vector2d>("host Manhattan 2-D");
}

TEST_CASE("metric: Euclidean values", "[metric]") {
  const Euclidean e;
  CHECK(e.distance(Eigen::Vector2d(0, 0), Eigen::Vector2d(3, 4)) == 5.0);
  CHECK(squared_distance(e, Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(1, 2, 5)) == 4.0);
  CHECK(squared_distance(Manhattan{}, Eigen::Vector2d(0, 0), Eigen::Vector2d(1, 2)) == 9.0);
}
