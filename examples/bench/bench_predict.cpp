// SPDX-License-Identifier: BSD-3-Clause
// regionmem-bench-predict: inference cost of the default MLP head against the direct Eigen floor,
// and training time, printed as JSON on stdout.
//
//   regionmem-bench-predict [--input D] [--regions R] [--queries Q] [--train-samples N]
//                           [--epochs E] [--seed S] [--quick]
//
// Inference: the default head (1024-512-256-128) at input D (1280, MobileNetV2's feature) with R
// (64) outputs, random PyTorch-style initial weights; mlp_us_per_prediction is
// MlpRegionPredictor::predict (standardisation on, output vector included);
// floor_us_per_prediction is the same matrix-vector products (W·x + b, ReLU) on the same
// matrices, written directly with Eigen into preallocated vectors, in the same run. Best of 5
// rounds of Q queries each.
// Training: N (5000) random descriptors in R clusters (cluster centre + noise), default MlpConfig
// except max_epochs = E (default 10, the per-epoch time is reported too); train_seconds_5000 is
// the fit() time.
// --quick: a few-second smoke run (N = 300, E = 2, Q = 50).
#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli.hpp"

#include "regionmem/predict/mlp.hpp"

using namespace regionmem;
using namespace regionmem::predict;
using Clock = std::chrono::steady_clock;

namespace {

constexpr const char* usage_text =
    "usage: regionmem-bench-predict [--input D] [--regions R] [--queries Q] [--train-samples N]\n"
    "                               [--epochs E] [--seed S] [--quick]\n";

[[noreturn]] void usage(const std::string& why) {
  std::cerr << "regionmem-bench-predict: " << why << "\n" << usage_text;
  std::exit(2);
}

std::size_t parse_count(const std::string& flag, const std::string& v) {
  try {
    std::size_t used = 0;
    const unsigned long long x = std::stoull(v, &used);
    if (used != v.size() || x == 0 || x > 100000000ULL || v.front() == '-') throw std::invalid_argument(v);
    return static_cast<std::size_t>(x);
  } catch (const std::exception&) {
    usage(flag + " expects a positive integer, got '" + v + "'");
  }
}

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

}  // namespace

int main(int argc, char** argv) {
  return cli::run("regionmem-bench-predict", usage_text, [&] {
    std::size_t input = 1280, regions = 64, queries = 200, train_n = 5000, seed = 1;
    std::size_t epochs = 10;  // 100 (the default) takes ~15 min on the 2-core box; per-epoch time is reported
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "--help" || a == "-h") {
        std::cout << usage_text;
        return 0;
      }
      if (a == "--quick") {
        train_n = 300;
        epochs = 2;
        queries = 50;
        continue;
      }
      if (i + 1 >= argc) usage("missing value after " + a);
      const std::string v = argv[++i];
      if (a == "--input") input = parse_count(a, v);
      else if (a == "--regions") regions = parse_count(a, v);
      else if (a == "--queries") queries = parse_count(a, v);
      else if (a == "--train-samples") train_n = parse_count(a, v);
      else if (a == "--epochs") epochs = parse_count(a, v);
      else if (a == "--seed") seed = parse_count(a, v);
      else usage("unknown flag " + a);
    }

    // ---- inference ----
    const MlpConfig defaults;
    Engine rng(seed);
    std::vector<std::size_t> widths{input};
    widths.insert(widths.end(), defaults.hidden.begin(), defaults.hidden.end());
    widths.push_back(regions);
    auto net = predict::detail::init_network<float>(widths, rng);
    std::vector<MlpLayer> layers;
    for (auto& l : net) layers.push_back({l.weight, l.bias});
    std::vector<RegionId> ids(regions);
    for (std::size_t r = 0; r < regions; ++r) ids[r] = static_cast<RegionId>(r);
    Eigen::VectorXf mean = Eigen::VectorXf::Constant(static_cast<Eigen::Index>(input), 0.1f);
    Eigen::VectorXf scale = Eigen::VectorXf::Constant(static_cast<Eigen::Index>(input), 1.5f);
    MlpRegionPredictor mlp;
    mlp.set_parameters(ids, layers, mean, scale);

    std::vector<Eigen::VectorXf> q(queries);
    for (auto& x : q) {
      x.resize(static_cast<Eigen::Index>(input));
      for (Eigen::Index j = 0; j < x.size(); ++j) x(j) = 2.0f * uniform01(rng);
    }
    double sink = 0;
    auto time_mlp = [&] {
      const auto t0 = Clock::now();
      for (const auto& x : q) sink += mlp.predict(descriptor_span(x)).back().score;
      return seconds_since(t0) * 1e6 / static_cast<double>(queries);
    };
    std::vector<Eigen::VectorXf> h(layers.size());
    for (std::size_t l = 0; l < layers.size(); ++l) h[l].resize(layers[l].weight.rows());
    auto time_floor = [&] {
      const auto t0 = Clock::now();
      for (const auto& x : q) {
        h[0].noalias() = layers[0].weight * x;
        h[0] = (h[0] + layers[0].bias).cwiseMax(0.0f);
        for (std::size_t l = 1; l < layers.size(); ++l) {
          h[l].noalias() = layers[l].weight * h[l - 1];
          h[l] += layers[l].bias;
          if (l + 1 < layers.size()) h[l] = h[l].cwiseMax(0.0f);
        }
        sink += static_cast<double>(h.back()(0));
      }
      return seconds_since(t0) * 1e6 / static_cast<double>(queries);
    };
    double best_mlp = 1e300, best_floor = 1e300;
    for (int round = 0; round < 5; ++round) {  // interleaved, best of 5
      best_mlp = std::min(best_mlp, time_mlp());
      best_floor = std::min(best_floor, time_floor());
    }

    // ---- training ----
    TrainingSet s;
    std::vector<Eigen::VectorXf> centres(regions);
    for (auto& c : centres) {
      c.resize(static_cast<Eigen::Index>(input));
      for (Eigen::Index j = 0; j < c.size(); ++j) c(j) = 2.0f * uniform01(rng);
    }
    Eigen::VectorXf x(static_cast<Eigen::Index>(input));
    for (std::size_t i = 0; i < train_n; ++i) {
      const auto r = static_cast<std::size_t>(uniform_index(rng, regions));
      for (Eigen::Index j = 0; j < x.size(); ++j) x(j) = centres[r](j) + 2.0f * uniform01(rng) - 1.0f;
      s.add(x, static_cast<RegionId>(r));
    }
    MlpConfig cfg;
    cfg.max_epochs = epochs;
    cfg.seed = seed;
    MlpRegionPredictor trained(cfg);
    const auto t0 = Clock::now();
    trained.fit(s, [](const TrainingProgress& p) {
      std::cerr << "\rtraining epoch " << p.epoch << "/" << p.max_epochs << " loss " << p.loss << "   " << std::flush;
    });
    const double train_s = seconds_since(t0);
    std::cerr << "\n";

    nlohmann::json report = {{"input", input},
                             {"regions", regions},
                             {"hidden", defaults.hidden},
                             {"queries", queries},
                             {"mlp_us_per_prediction", best_mlp},
                             {"floor_us_per_prediction", best_floor},
                             {"mlp_over_floor", best_mlp / best_floor},
                             {"train_samples", train_n},
                             {"train_epochs", trained.training_summary().epochs},
                             {"train_seconds_per_epoch", train_s / static_cast<double>(trained.training_summary().epochs)},
                             {"checksum", sink}};
    report[train_n == 5000 ? "train_seconds_5000" : "train_seconds"] = train_s;
    std::cout << report.dump(1) << "\n";
    return 0;
  });
}
