// SPDX-License-Identifier: BSD-3-Clause
// regionmem-region-accuracy: top-1 / top-3 region-prediction accuracy on real image descriptors
// (paper Table I protocol, GardensPoint in docs/prediction.md).
//
//   regionmem-region-accuracy --train-descriptors FILE --train-positions FILE
//       --test-descriptors FILE [--test-positions FILE] [--model mlp|centroid|knn] [--no-ema]
//       [--alpha A] [--mode static|dynamic] [--cardinality N] [--shape-factor F] [--radius R]
//       [--seed S] [--seeds N] [--hidden W1,W2,...] [--epochs E] [--lr L] [--weight-decay W]
//       [--input-noise S] [--no-standardize] [--l2-normalize] [--k K] [--save-model OUT.json] --report OUT.json
//
// --radius inf (the default here) means no radius bound. Regions: the scattering clusterer on
// the training positions, in file order, each node linked
// to its predecessor by an odometry link (no loop links). The true region of test image i is the
// region of training image i, or with --test-positions that of the nearest training position.
// The model is trained on (training descriptor, region) pairs and scores the test descriptors
// in file order, smoothed by the EMA (alpha 0.9) unless --no-ema. --seeds N (MLP) trains N
// models with seeds S, S+1, ... and reports the mean top-1/top-3 (per seed in top1_per_seed);
// seconds_train and us_per_prediction are then means too; --save-model keeps the first. Progress on stderr, the
// report (JSON) in --report. Exit 2 on bad usage, 1 on bad input.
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
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli.hpp"

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/graph/map_graph.hpp"
#include "regionmem/io/descriptors.hpp"
#include "regionmem/io/predict_json.hpp"
#include "regionmem/predict/predict.hpp"

using namespace regionmem;
using Clock = std::chrono::steady_clock;

namespace {

constexpr const char* usage_text =
    "usage: regionmem-region-accuracy --train-descriptors FILE --train-positions FILE\n"
    "           --test-descriptors FILE [--test-positions FILE] [--model mlp|centroid|knn] [--no-ema]\n"
    "           [--alpha A] [--mode static|dynamic] [--cardinality N] [--shape-factor F] [--radius R]\n"
    "           [--seed S] [--seeds N] [--hidden W1,W2,...] [--epochs E] [--lr L] [--weight-decay W]\n"
    "           [--input-noise S] [--no-standardize] [--l2-normalize] [--k K] [--save-model OUT.json] --report OUT.json\n";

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

}  // namespace

int main(int argc, char** argv) {
  return cli::run("regionmem-region-accuracy", usage_text, [&] {
    std::string train_d, train_p, test_d, test_p, report_path, model_name = "mlp", save_model;
    bool ema = true;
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
      static const char* const valued[] = {"--train-descriptors", "--train-positions", "--test-descriptors",
                                           "--test-positions", "--report", "--save-model", "--model", "--alpha",
                                           "--mode", "--cardinality", "--shape-factor", "--radius", "--seed",
                                           "--hidden", "--epochs", "--lr", "--weight-decay", "--input-noise",
                                           "--k", "--seeds"};
      if (std::find(std::begin(valued), std::end(valued), a) == std::end(valued)) usage("unknown flag " + a);
      if (i + 1 >= argc) usage("missing value after " + a);
      const std::string v = argv[++i];
      if (a == "--train-descriptors") train_d = v;
      else if (a == "--train-positions") train_p = v;
      else if (a == "--test-descriptors") test_d = v;
      else if (a == "--test-positions") test_p = v;
      else if (a == "--report") report_path = v;
      else if (a == "--save-model") save_model = v;
      else if (a == "--model") {
        if (v != "mlp" && v != "centroid" && v != "knn") usage("--model expects mlp|centroid|knn, got '" + v + "'");
        model_name = v;
      } else if (a == "--alpha") alpha = static_cast<float>(parse_number(a, v));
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
      else if (a == "--k") k = parse_count(a, v);
      else if (a == "--seeds") seeds = parse_count(a, v);
      else usage("unknown flag " + a);
    }
    if (train_d.empty() || train_p.empty() || test_d.empty() || report_path.empty())
      usage("--train-descriptors, --train-positions, --test-descriptors and --report are required");
    params.validate();
    predict::MlpRegionPredictor::check_config(cfg);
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
    // Scores every test descriptor in order (timed), smoothed by a fresh EMA unless --no-ema.
    auto evaluate = [&](const auto& model, double& top1, double& top3, double& us) {
      std::vector<std::vector<ScoredRegion>> raw(test.size());
      const auto t1 = Clock::now();
      for (std::size_t i = 0; i < test.size(); ++i) raw[i] = model.predict(test[i]);
      us = std::chrono::duration<double>(Clock::now() - t1).count() * 1e6 / static_cast<double>(test.size());
      predict::EmaFilter f(alpha);
      for (std::size_t i = 0; i < test.size(); ++i)
        if (ema) raw[i] = f.update(raw[i]);
      top1 = predict::top_k_accuracy(raw, truth, 1);
      top3 = predict::top_k_accuracy(raw, truth, 3);
    };
    double top1 = 0, top3 = 0, us = 0, seconds_train = 0;
    std::vector<double> top1_seeds, top3_seeds;
    predict::MlpTrainingSummary summary;
    if (model_name == "mlp") {
      for (std::size_t rep = 0; rep < seeds; ++rep) {
        predict::MlpConfig c = cfg;
        c.seed = cfg.seed + rep;
        predict::MlpRegionPredictor mlp(c);
        const auto t0 = Clock::now();
        mlp.fit(set, bar);
        std::cerr << "\n";
        seconds_train += std::chrono::duration<double>(Clock::now() - t0).count();
        double t1v = 0, t3v = 0, usv = 0;
        evaluate(mlp, t1v, t3v, usv);
        top1_seeds.push_back(t1v);
        top3_seeds.push_back(t3v);
        us += usv;
        if (rep == 0) {
          summary = mlp.training_summary();
          if (!save_model.empty()) io::save_predictor(save_model, mlp);
        }
      }
      for (std::size_t rep = 0; rep < seeds; ++rep) {
        top1 += top1_seeds[rep] / static_cast<double>(seeds);
        top3 += top3_seeds[rep] / static_cast<double>(seeds);
      }
      seconds_train /= static_cast<double>(seeds);
      us /= static_cast<double>(seeds);
    } else {
      predict::CentroidRegionPredictor centroid;
      predict::KnnRegionPredictor knn(k);
      const auto t0 = Clock::now();
      if (model_name == "centroid") centroid.fit(set);
      else knn.fit(set);
      seconds_train = std::chrono::duration<double>(Clock::now() - t0).count();
      if (model_name == "centroid") evaluate(centroid, top1, top3, us);
      else evaluate(knn, top1, top3, us);
      if (!save_model.empty()) {
        if (model_name == "centroid") io::save_predictor(save_model, centroid);
        else io::save_predictor(save_model, knn);
      }
    }

    nlohmann::json region_sizes = nlohmann::json::object();
    for (auto [r, n] : sizes) region_sizes[std::to_string(r)] = n;
    nlohmann::json report = {
        {"model", model_name},
        {"regions", sizes.size()},
        {"train", train_d},
        {"test", test_d},
        {"top1", top1},
        {"top3", top3},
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
      report["seeds"] = seeds;
      report["top1_per_seed"] = top1_seeds;
      report["top3_per_seed"] = top3_seeds;
    }
    if (model_name == "knn") report["k"] = k;
    std::ofstream out(report_path);
    if (!out) throw io_error("cannot open '" + report_path + "' for writing");
    out << report.dump(1) << "\n";
    if (!out) throw io_error("write error in '" + report_path + "'");
    std::cerr << model_name << (ema ? " +EMA" : "") << ": top1 " << top1 << " top3 " << top3 << " (" << sizes.size()
              << " regions)\n";
    return 0;
  });
}
