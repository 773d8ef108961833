// SPDX-License-Identifier: BSD-3-Clause
// regionmem-bench-predict: inference cost of the default MLP head against the direct Eigen floor,
// and training time, printed as JSON on stdout.
//
//   regionmem-bench-predict [--input D] [--regions R] [--queries Q] [--train-samples N]
//                           [--epochs E] [--seed S] [--reps K] [--quick]
//
// Inference: the default head (1024-512-256-128) at input D (1280, MobileNetV2's feature) with R
// (64) outputs, random PyTorch-style initial weights; mlp_us_per_prediction is
// MlpRegionPredictor::predict (standardisation on, output vector included);
// predict(d, out) into a warm output vector (standardisation on); the floor is the same
// matrix-vector products on the same matrices, a plain chain of noalias() GEMVs + bias + ReLU
// into warm preallocated vectors. Both are timed the same way in the same run: one call per
// sample after an untimed warm-up pass, head and floor interleaved, K samples each (default
// 400, at least 200, cycling over the Q queries); median and best in µs.
// The default model (DefaultRegionPredictor, adaptive.hpp) fitted on the N training samples is
// timed the same way against its floor (standardise, normalise, one GEMV over the samples).
// The binary model (BinaryKnnRegionPredictor, binary.hpp) is fitted on the same N samples binarised
// (predict::binarize_above_median: D bits) and timed against the default model in one interleaved
// pass (the queries binarised the same way beforehand); *_bytes_per_sample is what each model
// stores per kept sample: the descriptor (D floats, or ⌈D / 64⌉ words) plus its label and region
// index.
// Training: N (5000) random descriptors in R clusters (cluster centre + noise), default MlpConfig
// except max_epochs = E (default 10, the per-epoch time is reported too); train_seconds_5000 is
// the fit() time.
// --quick: a few-second smoke run (N = 300, E = 2, Q = 50, K = 200).
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli.hpp"

#include "regionmem/predict/adaptive.hpp"
#include "regionmem/predict/binary.hpp"
#include "regionmem/predict/mlp.hpp"

using namespace regionmem;
using namespace regionmem::predict;
using Clock = std::chrono::steady_clock;

namespace {

constexpr const char* usage_text =
    "usage: regionmem-bench-predict [--input D] [--regions R] [--queries Q] [--train-samples N]\n"
    "                               [--epochs E] [--seed S] [--reps K] [--quick]\n";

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
    std::size_t input = 1280, regions = 64, queries = 200, train_n = 5000, seed = 1, reps = 400;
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
        reps = 200;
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
      else if (a == "--reps") reps = std::max<std::size_t>(parse_count(a, v), 200);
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
    // Head and floor are timed the same way: one call per sample, warm (one untimed pass over the
    // queries first), interleaved query by query, `reps` samples each (>= 200); median and best.
    std::vector<ScoredRegion> out;  // predict(d, out): the head's no-allocation path once warm
    std::vector<Eigen::VectorXf> h(layers.size());
    for (std::size_t l = 0; l < layers.size(); ++l) h[l].resize(layers[l].weight.rows());
    auto head_once = [&](const Eigen::VectorXf& x) {
      mlp.predict(descriptor_span(x), out);
      sink += static_cast<double>(out.back().score);
    };
    // The floor: a plain chain of noalias() float GEMVs + bias + ReLU on warm preallocated
    // vectors (the head also standardises its input and applies the sigmoid).
    auto floor_once = [&](const Eigen::VectorXf& x) {
      h[0].noalias() = layers[0].weight * x;
      for (std::size_t l = 0;; ++l) {
        h[l] += layers[l].bias;
        if (l + 1 == layers.size()) break;
        h[l] = h[l].cwiseMax(0.0f);
        h[l + 1].noalias() = layers[l + 1].weight * h[l];
      }
      sink += static_cast<double>(h.back()(0));
    };
    auto time_pair = [&](auto&& a_once, auto&& b_once, const std::vector<Eigen::VectorXf>& xs,
                         std::vector<double>& ta, std::vector<double>& tb) {
      for (const auto& x : xs) {  // warm-up
        a_once(x);
        b_once(x);
      }
      for (std::size_t i = 0; i < reps; ++i) {
        const auto& x = xs[i % xs.size()];
        auto t0 = Clock::now();
        a_once(x);
        ta.push_back(seconds_since(t0) * 1e6);
        t0 = Clock::now();
        b_once(x);
        tb.push_back(seconds_since(t0) * 1e6);
      }
    };
    auto median = [](std::vector<double> v) {
      std::sort(v.begin(), v.end());
      return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
    };
    auto best = [](const std::vector<double>& v) { return *std::min_element(v.begin(), v.end()); };
    std::vector<double> t_head, t_floor;
    time_pair(head_once, floor_once, q, t_head, t_floor);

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

    // ---- the default (adaptive) model on the same training set ----
    // Fitted on the N training samples, one condition observed (the queries); its floor: the
    // standardisation, normalisation and the one GEMV against the N stored samples, preallocated.
    DefaultRegionPredictor adaptive;
    const auto t1 = Clock::now();
    adaptive.fit(s);
    const double adaptive_train_s = seconds_since(t1);
    for (const auto& xq : q) adaptive.observe(descriptor_span(xq));
    Eigen::VectorXd yd(static_cast<Eigen::Index>(input));
    Eigen::VectorXf y(static_cast<Eigen::Index>(input)), sims(adaptive.samples().rows());
    auto adaptive_once = [&](const Eigen::VectorXf& xq) {
      sink += static_cast<double>(adaptive.predict(descriptor_span(xq)).back().score);
    };
    auto adaptive_floor_once = [&](const Eigen::VectorXf& xq) {
      yd = (xq.cast<double>() - adaptive.query_mean()).cwiseQuotient(adaptive.query_scale());
      y = (yd / yd.norm()).cast<float>();
      sims.noalias() = adaptive.samples() * y;
      sink += static_cast<double>(sims(0));
    };
    std::vector<double> t_adaptive, t_adaptive_floor;
    time_pair(adaptive_once, adaptive_floor_once, q, t_adaptive, t_adaptive_floor);

    // ---- the binary model on the same training set, binarised, against the default model ----
    const std::size_t words = binary_words(input);
    BinaryTrainingSet bs;
    std::vector<std::uint64_t> w(words);
    for (std::size_t i = 0; i < s.size(); ++i) {
      binarize_above_median(s.descriptors[i], w);
      bs.add({w, input}, s.regions[i]);
    }
    BinaryKnnRegionPredictor binary;
    const auto t2 = Clock::now();
    binary.fit(bs);
    const double binary_train_s = seconds_since(t2);
    std::vector<std::vector<std::uint64_t>> qb(q.size(), std::vector<std::uint64_t>(words));
    for (std::size_t i = 0; i < q.size(); ++i) binarize_above_median(descriptor_span(q[i]), qb[i]);
    auto binary_once = [&](const Eigen::VectorXf& xq) {
      const auto& b = qb[static_cast<std::size_t>(&xq - q.data())];
      sink += static_cast<double>(binary.predict({b, input}).back().score);
    };
    std::vector<double> t_adaptive2, t_binary;
    time_pair(adaptive_once, binary_once, q, t_adaptive2, t_binary);
    const std::size_t label_bytes = sizeof(RegionId) + sizeof(std::size_t);  // label + region index, both models
    const double adaptive_bytes =
        static_cast<double>(adaptive.samples().cols()) * sizeof(float) + static_cast<double>(label_bytes);
    const double binary_bytes = static_cast<double>(binary.words().size() * sizeof(std::uint64_t)) /
                                    static_cast<double>(binary.size()) +
                                static_cast<double>(label_bytes);

    nlohmann::json report = {{"input", input},
                             {"regions", regions},
                             {"hidden", defaults.hidden},
                             {"queries", queries},
                             {"repetitions", reps},
                             {"mlp_us_median", median(t_head)},
                             {"mlp_us_best", best(t_head)},
                             {"floor_us_median", median(t_floor)},
                             {"floor_us_best", best(t_floor)},
                             {"mlp_over_floor_median", median(t_head) / median(t_floor)},
                             {"mlp_over_floor_best", best(t_head) / best(t_floor)},
                             {"adaptive_samples", adaptive.samples().rows()},
                             {"adaptive_train_seconds", adaptive_train_s},
                             {"adaptive_us_median", median(t_adaptive)},
                             {"adaptive_us_best", best(t_adaptive)},
                             {"adaptive_floor_us_median", median(t_adaptive_floor)},
                             {"adaptive_floor_us_best", best(t_adaptive_floor)},
                             {"adaptive_over_floor_median", median(t_adaptive) / median(t_adaptive_floor)},
                             {"binary_bits", binary.dimension()},
                             {"binary_samples", binary.size()},
                             {"binary_train_seconds", binary_train_s},
                             {"binary_us_median", median(t_binary)},
                             {"binary_us_best", best(t_binary)},
                             {"adaptive_us_median_with_binary", median(t_adaptive2)},
                             {"binary_over_adaptive_median", median(t_binary) / median(t_adaptive2)},
                             {"adaptive_bytes_per_sample", adaptive_bytes},
                             {"binary_bytes_per_sample", binary_bytes},
                             {"train_samples", train_n},
                             {"train_epochs", trained.training_summary().epochs},
                             {"train_seconds_per_epoch", train_s / static_cast<double>(trained.training_summary().epochs)},
                             {"checksum", sink}};
    report[train_n == 5000 ? "train_seconds_5000" : "train_seconds"] = train_s;
    std::cout << report.dump(1) << "\n";
    return 0;
  });
}
