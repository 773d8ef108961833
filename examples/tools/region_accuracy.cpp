// SPDX-License-Identifier: BSD-3-Clause
// regionmem-region-accuracy: top-1 / top-3 region-prediction accuracy on real image descriptors
// (paper Table I protocol, GardensPoint in docs/prediction.md).
//
//   regionmem-region-accuracy --train-descriptors FILE --train-positions FILE
//       --test-descriptors FILE [--test-positions FILE] [--model default|adaptive|mlp|centroid|knn]
//       [--no-ema] [--alpha A] [--test-range A:B] [--svg OUT.svg] [--mode static|dynamic]
//       [--cardinality N] [--shape-factor F] [--radius R] [--seed S] [--seeds N]
//       [--hidden W1,W2,...] [--epochs E] [--lr L] [--weight-decay W] [--input-noise S]
//       [--no-standardize] [--l2-normalize] [--k K] [--temperature T] [--prior-weight W]
//       [--no-adapt] [--save-model OUT.json] --report OUT.json
//
// --radius inf (the default here) means no radius bound. Regions: the scattering clusterer on
// the training positions, in file order, each node linked
// to its predecessor by an odometry link (no loop links). The true region of test image i is the
// region of training image i, or with --test-positions that of the nearest training position.
// The model is trained on (training descriptor, region) pairs and scores the test descriptors
// in file order, smoothed by the EMA (alpha 0.9) unless --no-ema. --model default (also with no
// --model) is predict::DefaultRegionPredictor, today the adaptive model: it observes every test
// descriptor (unlabelled) before predicting it, so its metric adapts to the test walk's
// condition (--no-adapt: it does not). --k is the adaptive model's neighbours per region
// (default 3) and kNN's k (default 5). --test-range A:B scores test images A..B-1 only; the model
// still sees, and the EMA still runs over, the whole walk in order. --seeds N trains N models with
// seeds S, S+1, ... (every model; only the MLP uses the seed) and reports mean, min and max of
// top-1/top-3 (per seed in top1_per_seed); seconds_train and us_per_prediction are means;
// --save-model keeps the first. --svg draws the first seed's rank of the true region per test
// image along the walk. Progress on stderr, the report (JSON) in --report. Exit 2 on bad usage,
// 1 on bad input.
#include <algorithm>
#include <chrono>
#include <iterator>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli.hpp"

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/graph/map_graph.hpp"
#include "regionmem/io/descriptors.hpp"
#include "regionmem/io/predict_json.hpp"
#include "regionmem/io/svg.hpp"
#include "regionmem/predict/predict.hpp"

using namespace regionmem;
using Clock = std::chrono::steady_clock;

namespace {

constexpr const char* usage_text =
    "usage: regionmem-region-accuracy --train-descriptors FILE --train-positions FILE\n"
    "           --test-descriptors FILE [--test-positions FILE] [--model default|adaptive|mlp|centroid|knn]\n"
    "           [--no-ema] [--alpha A] [--test-range A:B] [--svg OUT.svg] [--mode static|dynamic]\n"
    "           [--cardinality N] [--shape-factor F] [--radius R] [--seed S] [--seeds N]\n"
    "           [--hidden W1,W2,...] [--epochs E] [--lr L] [--weight-decay W] [--input-noise S]\n"
    "           [--no-standardize] [--l2-normalize] [--k K] [--temperature T] [--prior-weight W]\n"
    "           [--no-adapt] [--save-model OUT.json] --report OUT.json\n";

[[noreturn]] void usage(const std::string& why) {
  std::cerr << "regionmem-region-accuracy: " << why << "\n" << usage_text;
  std::exit(2);
}

double parse_number(const std::string& flag, const std::string& v) {
  try {
    std::size_t used = 0;
    const double x = std::stod(v, &used);
    if (used != v.size() || !std::isfinite(x)) throw std::invalid_argument(v);
    return x;
  } catch (const std::exception&) {
    usage(flag + " expects a finite number, got '" + v + "'");
  }
}

std::size_t parse_count(const std::string& flag, const std::string& v, bool allow_zero = false) {
  try {
    std::size_t used = 0;
    if (v.empty() || v.front() == '-' || v.front() == '+') throw std::invalid_argument(v);
    const unsigned long long x = std::stoull(v, &used);
    if (used != v.size() || (x == 0 && !allow_zero) || x > 1000000000ULL) throw std::invalid_argument(v);
    return static_cast<std::size_t>(x);
  } catch (const std::exception&) {
    usage(flag + " expects a " + (allow_zero ? "non-negative" : "positive") + " integer, got '" + v + "'");
  }
}

std::vector<std::size_t> parse_widths(const std::string& flag, const std::string& v) {
  std::vector<std::size_t> out;
  if (v == "none") return out;
  std::size_t start = 0;
  while (start <= v.size()) {
    const std::size_t comma = std::min(v.find(',', start), v.size());
    out.push_back(parse_count(flag, v.substr(start, comma - start)));
    start = comma + 1;
  }
  return out;
}

/// Rank of the true region (0 = top-1) of every test image along the walk: a step line, the
/// top-1 and top-3 bands shaded, the scored range marked.
void write_rank_svg(const std::string& path, const std::vector<std::size_t>& ranks, std::size_t regions,
                    std::size_t begin, std::size_t end, const std::string& title) {
  const double w = 900, h = 320, left = 50, right = 20, top = 40, bottom = 40;
  const double pw = w - left - right, ph = h - top - bottom;
  const double n = static_cast<double>(std::max<std::size_t>(ranks.size(), 1));
  const double rmax = static_cast<double>(std::max<std::size_t>(regions, 2) - 1);
  auto X = [&](double i) { return left + pw * i / n; };
  auto Y = [&](double r) { return top + ph * r / rmax; };
  std::ostringstream o;
  o << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << w << "\" height=\"" << h << "\" font-family=\"sans-serif\" font-size=\"12\">\n"
    << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    << "<text x=\"" << left << "\" y=\"20\">" << io::escape_xml(title) << ": rank of the true region per image</text>\n"
    << "<rect x=\"" << X(static_cast<double>(begin)) << "\" y=\"" << top << "\" width=\"" << X(static_cast<double>(end)) - X(static_cast<double>(begin))
    << "\" height=\"" << ph << "\" fill=\"#f4f4f4\"/>\n"
    << "<rect x=\"" << left << "\" y=\"" << top << "\" width=\"" << pw << "\" height=\"" << Y(2.5) - top
    << "\" fill=\"#dff0d8\" opacity=\"0.6\"/>\n";
  for (std::size_t r = 0; r <= static_cast<std::size_t>(rmax); r += 2)
    o << "<text x=\"" << left - 8 << "\" y=\"" << Y(static_cast<double>(r)) + 4 << "\" text-anchor=\"end\">" << r << "</text>\n";
  for (std::size_t i = 0; i <= ranks.size(); i += 20)
    o << "<text x=\"" << X(static_cast<double>(i)) << "\" y=\"" << h - bottom + 16 << "\" text-anchor=\"middle\">" << i << "</text>\n";
  o << "<text x=\"" << left + pw / 2 << "\" y=\"" << h - 6 << "\" text-anchor=\"middle\">test image (walk order); shaded: scored range; green band: top-3</text>\n";
  o << "<polyline fill=\"none\" stroke=\"#1f77b4\" stroke-width=\"1.5\" points=\"";
  for (std::size_t i = 0; i < ranks.size(); ++i) {
    const double r = static_cast<double>(std::min<std::size_t>(ranks[i], static_cast<std::size_t>(rmax)));
    o << X(static_cast<double>(i)) << "," << Y(r) << " " << X(static_cast<double>(i + 1)) << "," << Y(r) << " ";
  }
  o << "\"/>\n</svg>\n";
  std::ofstream out(path);
  if (!out) throw io_error("cannot open '" + path + "' for writing");
  out << o.str();
  if (!out) throw io_error("write error in '" + path + "'");
}

}  // namespace

int main(int argc, char** argv) {
  return cli::run("regionmem-region-accuracy", usage_text, [&] {
    std::string train_d, train_p, test_d, test_p, report_path, model_name = "default", save_model, svg_path;
    bool ema = true, adapt = true, k_given = false;
    std::size_t range_begin = 0, range_end = std::numeric_limits<std::size_t>::max();
    predict::AdaptiveConfig acfg;
    float alpha = 0.9f;
    clustering::ScatteringParams params;
    params.radius_upper_bound = std::numeric_limits<double>::infinity();
    predict::MlpConfig cfg;
    std::size_t k = 5, seeds = 1;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "--help" || a == "-h") {
        std::cout << usage_text;
        return 0;
      }
      if (a == "--no-ema") {
        ema = false;
        continue;
      }
      if (a == "--no-standardize") {
        cfg.standardize = false;
        continue;
      }
      if (a == "--l2-normalize") {
        cfg.l2_normalize = true;
        continue;
      }
      if (a == "--no-adapt") {
        adapt = false;
        continue;
      }
      static const char* const valued[] = {"--train-descriptors", "--train-positions", "--test-descriptors",
                                           "--test-positions", "--report", "--save-model", "--model", "--alpha",
                                           "--mode", "--cardinality", "--shape-factor", "--radius", "--seed",
                                           "--hidden", "--epochs", "--lr", "--weight-decay", "--input-noise",
                                           "--k", "--seeds", "--test-range", "--svg", "--temperature",
                                           "--prior-weight"};
      if (std::find(std::begin(valued), std::end(valued), a) == std::end(valued)) usage("unknown flag " + a);
      if (i + 1 >= argc) usage("missing value after " + a);
      const std::string v = argv[++i];
      if (a == "--train-descriptors") train_d = v;
      else if (a == "--train-positions") train_p = v;
      else if (a == "--test-descriptors") test_d = v;
      else if (a == "--test-positions") test_p = v;
      else if (a == "--report") report_path = v;
      else if (a == "--save-model") save_model = v;
      else if (a == "--svg") svg_path = v;
      else if (a == "--model") {
        if (v != "default" && v != "adaptive" && v != "mlp" && v != "centroid" && v != "knn")
          usage("--model expects default|adaptive|mlp|centroid|knn, got '" + v + "'");
        model_name = v;
      } else if (a == "--test-range") {
        const std::size_t colon = v.find(':');
        if (colon == std::string::npos) usage("--test-range expects A:B, got '" + v + "'");
        range_begin = parse_count(a, v.substr(0, colon), true);
        range_end = parse_count(a, v.substr(colon + 1));
        if (range_begin >= range_end) usage("--test-range A:B needs A < B, got '" + v + "'");
      } else if (a == "--temperature") acfg.temperature = static_cast<float>(parse_number(a, v));
      else if (a == "--prior-weight") acfg.prior_weight = parse_number(a, v); else if (a == "--alpha") alpha = static_cast<float>(parse_number(a, v));
      else if (a == "--mode") params.mode = clustering::clustering_mode_from_string(v);
      else if (a == "--cardinality") params.desired_cardinality = parse_number(a, v);
      else if (a == "--shape-factor") params.mesh_shape_factor = parse_number(a, v);
      else if (a == "--radius") params.radius_upper_bound = (v == "inf") ? std::numeric_limits<double>::infinity() : parse_number(a, v);
      else if (a == "--seed") cfg.seed = parse_count(a, v, true);
      else if (a == "--hidden") cfg.hidden = parse_widths(a, v);
      else if (a == "--epochs") cfg.max_epochs = parse_count(a, v);
      else if (a == "--lr") cfg.learning_rate = static_cast<float>(parse_number(a, v));
      else if (a == "--weight-decay") cfg.weight_decay = static_cast<float>(parse_number(a, v));
      else if (a == "--input-noise") cfg.input_noise = static_cast<float>(parse_number(a, v));
      else if (a == "--k") {
        k = parse_count(a, v);
        k_given = true;
      }
      else if (a == "--seeds") seeds = parse_count(a, v);
      else usage("unknown flag " + a);
    }
    if (train_d.empty() || train_p.empty() || test_d.empty() || report_path.empty())
      usage("--train-descriptors, --train-positions, --test-descriptors and --report are required");
    params.validate();
    predict::MlpRegionPredictor::check_config(cfg);
    if (model_name == "default") model_name = "adaptive";  // predict::DefaultRegionPredictor
    if (k_given) acfg.k = k;
    acfg.validate();
    (void)predict::EmaFilter(alpha);  // validates alpha

    // ---- data ----
    const io::DescriptorSet train = io::read_descriptor_file(train_d);
    const std::vector<Eigen::Vector2d> pos = io::read_position_file(train_p);
    if (pos.size() != train.size())
      throw invalid_argument(train_p + " has " + std::to_string(pos.size()) + " positions for " +
                             std::to_string(train.size()) + " training descriptors");
    const io::DescriptorSet test = io::read_descriptor_file(test_d, train.dimension());
    std::vector<Eigen::Vector2d> test_pos;
    if (!test_p.empty()) {
      test_pos = io::read_position_file(test_p);
      if (test_pos.size() != test.size())
        throw invalid_argument(test_p + " has " + std::to_string(test_pos.size()) + " positions for " +
                               std::to_string(test.size()) + " test descriptors");
    } else if (test.size() != train.size()) {
      throw invalid_argument(test_d + " has " + std::to_string(test.size()) + " descriptors but the training set " +
                             std::to_string(train.size()) + " (give --test-positions)");
    }
    if (range_end == std::numeric_limits<std::size_t>::max()) range_end = test.size();
    if (range_end > test.size())
      throw invalid_argument("--test-range ends at " + std::to_string(range_end) + " but " + test_d + " has " +
                             std::to_string(test.size()) + " descriptors");

    // ---- regions: scattering clustering of the training positions ----
    using Node = PointNode<Eigen::Vector2d>;
    MapGraph<Node> graph;
    clustering::ScatteringClusterer<MapGraph<Node>, Euclidean> clusterer(graph, params);
    for (std::size_t i = 0; i < pos.size(); ++i) {
      graph.add_node(Node{static_cast<std::int64_t>(i), pos[i]});
      if (i > 0) graph.add_link(static_cast<std::int64_t>(i - 1), static_cast<std::int64_t>(i), LinkKind::odometry);
      clusterer.add_node(static_cast<std::int64_t>(i));
    }
    std::vector<RegionId> train_region(train.size());
    for (std::size_t i = 0; i < train.size(); ++i) train_region[i] = clusterer.region_of(static_cast<std::int64_t>(i));
    std::vector<RegionId> truth(test.size());
    for (std::size_t i = 0; i < test.size(); ++i) {
      if (test_pos.empty()) {
        truth[i] = train_region[i];
      } else {
        std::size_t best = 0;
        for (std::size_t j = 1; j < pos.size(); ++j)
          if ((pos[j] - test_pos[i]).squaredNorm() < (pos[best] - test_pos[i]).squaredNorm()) best = j;
        truth[i] = train_region[best];
      }
    }
    std::map<RegionId, std::size_t> sizes;
    for (RegionId r : train_region) ++sizes[r];
    std::cerr << "regions: " << sizes.size() << " from " << train.size() << " training positions\n";

    predict::TrainingSet set;
    for (std::size_t i = 0; i < train.size(); ++i) set.add(train[i], train_region[i]);

    // ---- model(s) and evaluation ----
    auto bar = [](const predict::TrainingProgress& p) {
      const std::size_t width = 30, done = width * p.epoch / p.max_epochs;
      std::cerr << "\rtraining [" << std::string(done, '#') << std::string(width - done, '.') << "] epoch " << p.epoch
                << "/" << p.max_epochs << " loss " << p.loss << " lr " << p.learning_rate << "   " << std::flush;
    };
    // Scores every test descriptor in order (timed; an adaptive model observes it first), smoothed
    // by a fresh EMA over the whole walk unless --no-ema; ranks of the truth for every image; top-k
    // over the test range only.
    auto evaluate = [&](auto& model, double& top1, double& top3, double& us, std::vector<std::size_t>& ranks) {
      std::vector<std::vector<ScoredRegion>> raw(test.size());
      const auto t1 = Clock::now();
      for (std::size_t i = 0; i < test.size(); ++i) {
        if constexpr (requires { model.observe(test[i]); })
          if (adapt) model.observe(test[i]);
        raw[i] = model.predict(test[i]);
      }
      us = std::chrono::duration<double>(Clock::now() - t1).count() * 1e6 / static_cast<double>(test.size());
      predict::EmaFilter f(alpha);
      for (std::size_t i = 0; i < test.size(); ++i)
        if (ema) raw[i] = f.update(raw[i]);
      ranks.resize(test.size());
      for (std::size_t i = 0; i < test.size(); ++i) ranks[i] = predict::rank_of(raw[i], truth[i]);
      const auto first = static_cast<std::ptrdiff_t>(range_begin), last = static_cast<std::ptrdiff_t>(range_end);
      const std::vector<std::vector<ScoredRegion>> scored(raw.begin() + first, raw.begin() + last);
      const std::vector<RegionId> scored_truth(truth.begin() + first, truth.begin() + last);
      top1 = predict::top_k_accuracy(scored, scored_truth, 1);
      top3 = predict::top_k_accuracy(scored, scored_truth, 3);
    };
    double top1 = 0, top3 = 0, us = 0, seconds_train = 0;
    std::vector<double> top1_seeds, top3_seeds;
    std::vector<std::size_t> first_ranks;
    predict::MlpTrainingSummary summary;
    for (std::size_t rep = 0; rep < seeds; ++rep) {
      double t1v = 0, t3v = 0, usv = 0, train_s = 0;
      std::vector<std::size_t> ranks;
      auto run = [&](auto& model) {
        const auto t0 = Clock::now();
        if constexpr (requires { model.training_summary(); }) {
          model.fit(set, bar);
          std::cerr << "\n";
        } else {
          model.fit(set);
        }
        train_s = std::chrono::duration<double>(Clock::now() - t0).count();
        if (rep == 0 && !save_model.empty()) io::save_predictor(save_model, model);  // the fitted model, before the test walk
        evaluate(model, t1v, t3v, usv, ranks);
      };
      if (model_name == "mlp") {
        predict::MlpConfig c = cfg;
        c.seed = cfg.seed + rep;
        predict::MlpRegionPredictor mlp(c);
        run(mlp);
        if (rep == 0) summary = mlp.training_summary();
      } else if (model_name == "adaptive") {
        predict::DefaultRegionPredictor model(acfg);
        run(model);
      } else if (model_name == "centroid") {
        predict::CentroidRegionPredictor model;
        run(model);
      } else {
        predict::KnnRegionPredictor model(k);
        run(model);
      }
      top1_seeds.push_back(t1v);
      top3_seeds.push_back(t3v);
      seconds_train += train_s / static_cast<double>(seeds);
      us += usv / static_cast<double>(seeds);
      top1 += t1v / static_cast<double>(seeds);
      top3 += t3v / static_cast<double>(seeds);
      if (rep == 0) first_ranks = ranks;
    }
    const auto [top1_min, top1_max] = std::minmax_element(top1_seeds.begin(), top1_seeds.end());
    const auto [top3_min, top3_max] = std::minmax_element(top3_seeds.begin(), top3_seeds.end());

    nlohmann::json region_sizes = nlohmann::json::object();
    for (auto [r, n] : sizes) region_sizes[std::to_string(r)] = n;
    nlohmann::json report = {
        {"model", model_name},
        {"regions", sizes.size()},
        {"train", train_d},
        {"test", test_d},
        {"top1", top1},
        {"top3", top3},
        {"top1_min", *top1_min},
        {"top1_max", *top1_max},
        {"top3_min", *top3_min},
        {"top3_max", *top3_max},
        {"seeds", seeds},
        {"seed", cfg.seed},
        {"top1_per_seed", top1_seeds},
        {"top3_per_seed", top3_seeds},
        {"test_range", {range_begin, range_end}},
        {"ranks", first_ranks},
        {"seconds_train", seconds_train},
        {"us_per_prediction", us},
        {"ema", ema},
        {"alpha", alpha},
        {"region_sizes", region_sizes},
        {"clustering",
         {{"mode", std::string(clustering::to_string(params.mode))},
          {"cardinality", params.desired_cardinality},
          {"shape_factor", params.mesh_shape_factor},
          {"radius", std::isfinite(params.radius_upper_bound) ? nlohmann::json(params.radius_upper_bound) : nlohmann::json("inf")}}},
        {"train_images", train.size()},
        {"test_images", test.size()},
        {"descriptor_dimension", train.dimension()}};
    if (model_name == "mlp") {
      report["mlp"] = cfg;
      report["mlp_epochs"] = summary.epochs;  // of the first seed
      report["mlp_final_loss"] = summary.final_loss;
    }
    if (model_name == "knn") report["k"] = k;
    if (model_name == "adaptive") {
      report["adaptive"] = acfg;
      report["adapt"] = adapt;
    }
    std::ofstream out(report_path);
    if (!out) throw io_error("cannot open '" + report_path + "' for writing");
    out << report.dump(1) << "\n";
    if (!out) throw io_error("write error in '" + report_path + "'");
    if (!svg_path.empty())
      write_rank_svg(svg_path, first_ranks, sizes.size(), range_begin, range_end,
                     model_name + (ema ? " +EMA" : "") + " on " + test_d);
    std::cerr << model_name << (ema ? " +EMA" : "") << ", test images " << range_begin << ".." << range_end - 1
              << ", " << seeds << " seed(s): top1 mean " << top1 << " (min " << *top1_min << ", max " << *top1_max
              << ") top3 mean " << top3 << " (min " << *top3_min << ", max " << *top3_max << ") (" << sizes.size()
              << " regions)\n";
    return 0;
  });
}
