// SPDX-License-Identifier: BSD-3-Clause
// MLP head correctness: loss and gradients against PyTorch (committed fixture) and against
// central finite differences of every layer and of the loss.
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <fstream>

#include <nlohmann/json.hpp>

#include "regionmem/predict/mlp.hpp"

using namespace regionmem;
using namespace regionmem::predict;
template <class S>
using Net = std::vector<detail::Dense<S>>;

namespace {

template <class S>
detail::MatX<S> matrix_from(const nlohmann::json& rows) {
  detail::MatX<S> m(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(rows.at(0).size()));
  for (Eigen::Index r = 0; r < m.rows(); ++r)
    for (Eigen::Index c = 0; c < m.cols(); ++c) m(r, c) = rows.at(static_cast<std::size_t>(r)).at(static_cast<std::size_t>(c)).get<S>();
  return m;
}
template <class S>
detail::VecX<S> vector_from(const nlohmann::json& a) {
  detail::VecX<S> v(static_cast<Eigen::Index>(a.size()));
  for (Eigen::Index i = 0; i < v.size(); ++i) v(i) = a.at(static_cast<std::size_t>(i)).get<S>();
  return v;
}

template <class S>
struct Problem {
  Net<S> net;
  detail::MatX<S> x;  // D × B
  std::vector<std::size_t> targets;
  std::vector<S> weights;  // per sample
  S gamma;
};

template <class S>
S loss_of(const Problem<S>& p) {
  std::vector<detail::MatX<S>> act;
  detail::forward(p.net, p.x, act);
  return detail::sigmoid_focal_loss<S>(act.back(), p.targets, p.weights, p.gamma, nullptr);
}

template <class S>
S gradients(const Problem<S>& p, detail::MatX<S>& dlogits, Net<S>& grads) {
  std::vector<detail::MatX<S>> act;
  detail::forward(p.net, p.x, act);
  const S loss = detail::sigmoid_focal_loss<S>(act.back(), p.targets, p.weights, p.gamma, &dlogits);
  detail::MatX<S> delta = dlogits, scratch;
  detail::backward(p.net, p.x, act, delta, grads, scratch);
  return loss;
}

template <class S>
Problem<S> problem_from(const nlohmann::json& c) {
  Problem<S> p;
  for (const auto& l : c.at("layers")) p.net.push_back({matrix_from<S>(l.at("weight")), vector_from<S>(l.at("bias"))});
  p.x = matrix_from<S>(c.at("inputs")).transpose();
  p.targets = c.at("targets").get<std::vector<std::size_t>>();
  const auto cw = c.at("class_weights").get<std::vector<double>>();
  for (auto t : p.targets) p.weights.push_back(static_cast<S>(cw.at(t)));
  p.gamma = c.at("gamma").get<S>();
  return p;
}

double max_rel(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return (a - b).cwiseAbs().maxCoeff() / std::max(1.0, b.cwiseAbs().maxCoeff());
}

nlohmann::json fixture() {
  std::ifstream in(REGIONMEM_PREDICT_FIXTURE);
  REQUIRE(in.good());
  return nlohmann::json::parse(in);
}

}  // namespace

TEST_CASE("mlp gradients: loss, logits and parameter gradients equal PyTorch's", "[predict][mlp][reference]") {
  const auto doc = fixture();
  REQUIRE(doc.at("schema") == "regionmem.reference.focal_mlp/1");
  REQUIRE(doc.at("cases").size() >= 3);
  for (const auto& c : doc.at("cases")) {
    INFO("case " << c.at("name").get<std::string>());
    // Class-balanced weights from counts (our implementation) equal the script's.
    const auto widths = c.at("widths").get<std::vector<std::size_t>>();
    std::vector<std::size_t> counts(widths.back(), 0);
    for (auto t : c.at("targets").get<std::vector<std::size_t>>()) ++counts.at(t);
    const auto cw = detail::class_balanced_weights<double>(counts, c.at("beta").get<double>());
    const auto ref_cw = c.at("class_weights").get<std::vector<double>>();
    REQUIRE(cw.size() == ref_cw.size());
    for (std::size_t i = 0; i < cw.size(); ++i) CHECK(cw[i] == Approx(ref_cw[i]).epsilon(1e-12));

    const Problem<double> p = problem_from<double>(c);
    Eigen::MatrixXd dz;
    Net<double> g;
    const double loss = gradients(p, dz, g);
    CHECK(loss == Approx(c.at("loss").get<double>()).epsilon(1e-12));
    CHECK(max_rel(dz.transpose(), matrix_from<double>(c.at("grad_logits"))) < 1e-12);
    REQUIRE(g.size() == c.at("grad_layers").size());
    for (std::size_t l = 0; l < g.size(); ++l) {
      INFO("layer " << l);
      CHECK(max_rel(g[l].weight, matrix_from<double>(c.at("grad_layers")[l].at("weight"))) < 1e-12);
      CHECK(max_rel(g[l].bias, vector_from<double>(c.at("grad_layers")[l].at("bias"))) < 1e-12);
    }

    // The float path the predictor trains with agrees to float precision.
    const Problem<float> pf = problem_from<float>(c);
    Eigen::MatrixXf dzf;
    Net<float> gf;
    const float lossf = gradients(pf, dzf, gf);
    CHECK(static_cast<double>(lossf) == Approx(c.at("loss").get<double>()).epsilon(1e-5));
    for (std::size_t l = 0; l < gf.size(); ++l)
      CHECK(max_rel(gf[l].weight.cast<double>(), matrix_from<double>(c.at("grad_layers")[l].at("weight"))) < 1e-5);
  }
}

namespace {
// A random problem in double; widths, batch and gamma drawn by the caller.
Problem<double> random_problem(std::uint64_t seed, std::vector<std::size_t> widths, std::size_t batch, double gamma) {
  Engine rng(seed);
  Problem<double> p;
  p.net = detail::init_network<double>(widths, rng);
  p.x.resize(static_cast<Eigen::Index>(widths.front()), static_cast<Eigen::Index>(batch));
  for (Eigen::Index i = 0; i < p.x.size(); ++i) p.x.data()[i] = 4.0 * uniform01d(rng) - 2.0;
  for (std::size_t b = 0; b < batch; ++b) {
    p.targets.push_back(static_cast<std::size_t>(uniform_index(rng, widths.back())));
    p.weights.push_back(0.5 + uniform01d(rng));
  }
  p.gamma = gamma;
  return p;
}

// Central difference of the loss w.r.t. one scalar.
double numeric(Problem<double>& p, double& param) {
  const double h = 1e-6, keep = param;
  param = keep + h;
  const double up = loss_of(p);
  param = keep - h;
  const double down = loss_of(p);
  param = keep;
  return (up - down) / (2 * h);
}
}  // namespace

TEST_CASE("mlp gradients: every layer matches central finite differences", "[predict][mlp][gradcheck]") {
  rc::prop("backprop = finite differences", [] {
    const auto seed = *rc::gen::arbitrary<std::uint64_t>();
    const auto depth = *rc::gen::inRange<std::size_t>(0, 3);
    std::vector<std::size_t> widths{*rc::gen::inRange<std::size_t>(1, 6)};
    for (std::size_t i = 0; i < depth; ++i) widths.push_back(*rc::gen::inRange<std::size_t>(1, 6));
    widths.push_back(*rc::gen::inRange<std::size_t>(1, 5));
    const auto batch = *rc::gen::inRange<std::size_t>(1, 5);
    const double gamma = *rc::gen::element(0.0, 1.0, 2.0, 2.5);
    Problem<double> p = random_problem(seed, widths, batch, gamma);
    Eigen::MatrixXd dz;
    Net<double> g;
    gradients(p, dz, g);
    for (std::size_t l = 0; l < p.net.size(); ++l) {
      for (Eigen::Index i = 0; i < p.net[l].weight.size(); ++i) {
        const double num = numeric(p, p.net[l].weight.data()[i]);
        RC_ASSERT(std::abs(num - g[l].weight.data()[i]) <= 1e-6 * std::max(1.0, std::abs(num)));
      }
      for (Eigen::Index i = 0; i < p.net[l].bias.size(); ++i) {
        const double num = numeric(p, p.net[l].bias.data()[i]);
        RC_ASSERT(std::abs(num - g[l].bias.data()[i]) <= 1e-6 * std::max(1.0, std::abs(num)));
      }
    }
  });
}

TEST_CASE("mlp gradients: the loss gradient w.r.t. logits matches finite differences", "[predict][loss][gradcheck]") {
  rc::prop("dL/dz = finite differences, loss >= 0", [] {
    const auto seed = *rc::gen::arbitrary<std::uint64_t>();
    const auto r = *rc::gen::inRange<Eigen::Index>(1, 6);
    const auto b = *rc::gen::inRange<Eigen::Index>(1, 5);
    const double gamma = *rc::gen::element(0.0, 0.5, 2.0, 3.0);
    const double scale = *rc::gen::element(0.1, 3.0, 12.0);  // include saturated sigmoids
    Engine rng(seed);
    Eigen::MatrixXd z(r, b);
    for (Eigen::Index i = 0; i < z.size(); ++i) z.data()[i] = scale * (2 * uniform01d(rng) - 1);
    std::vector<std::size_t> t;
    std::vector<double> w;
    for (Eigen::Index i = 0; i < b; ++i) {
      t.push_back(static_cast<std::size_t>(uniform_index(rng, static_cast<std::uint64_t>(r))));
      w.push_back(0.1 + uniform01d(rng));
    }
    Eigen::MatrixXd grad;
    const double loss = detail::sigmoid_focal_loss<double>(z, t, w, gamma, &grad);
    RC_ASSERT(loss >= 0.0);
    RC_ASSERT(std::isfinite(loss));
    for (Eigen::Index i = 0; i < z.size(); ++i) {
      const double keep = z.data()[i], h = 1e-6;
      z.data()[i] = keep + h;
      const double up = detail::sigmoid_focal_loss<double>(z, t, w, gamma, nullptr);
      z.data()[i] = keep - h;
      const double down = detail::sigmoid_focal_loss<double>(z, t, w, gamma, nullptr);
      z.data()[i] = keep;
      const double num = (up - down) / (2 * h);
      RC_ASSERT(std::abs(num - grad.data()[i]) <= 1e-6 * std::max(1.0, std::abs(num)));
    }
  });
}

TEST_CASE("mlp gradients: class-balanced weights sum to R and favour rare classes", "[predict][loss]") {
  const std::vector<std::size_t> counts{1, 10, 100, 1000};
  const auto w = detail::class_balanced_weights<double>(counts, 0.999);
  CHECK(w[0] + w[1] + w[2] + w[3] == Approx(4.0));
  CHECK(w[0] > w[1]);
  CHECK(w[1] > w[2]);
  CHECK(w[2] > w[3]);
  // beta = 0: no balancing.
  for (double x : detail::class_balanced_weights<double>(counts, 0.0)) CHECK(x == Approx(1.0));
  // Effective number (1 - b^n)/(1 - b): class 1 of 10 samples, class 0 of 1 sample.
  const double e0 = 1.0, e1 = (1 - std::pow(0.999, 10)) / 0.001;
  CHECK(w[0] / w[1] == Approx(e1 / e0));
}
