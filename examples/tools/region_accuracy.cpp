// SPDX-License-Identifier: BSD-3-Clause
// regionmem-region-accuracy: top-1 / top-3 region-prediction accuracy on real image descriptors
// (paper Table I protocol, GardensPoint in docs/prediction.md).
//
//   regionmem-region-accuracy --train-descriptors FILE --train-positions FILE
//       --test-descriptors FILE [--test-positions FILE] [--model NAME (--help lists them)]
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
#include "regionmem/predict/registry.hpp"

using namespace regionmem;
using Clock = std::chrono::steady_clock;

namespace {

/// "default|adaptive|mlp|centroid|knn": every registered predictor's name and alias.
std::string model_choices() {
  std::string out;
  predict::for_each_predictor([&](const auto& p) {
    out += (out.empty() ? "" : "|") + std::string(p.name);
    if (!p.alias.empty()) out += "|" + std::string(p.alias);
  });
  return out;
}

const std::string& usage_text() {
  static const std::string text =
      "usage: regionmem-region-accuracy --train-descriptors FILE --train-positions FILE\n"
      "           --test-descriptors FILE [--test-positions FILE] [--model " + model_choices() + "]\n"
      "           [--no-ema] [--alpha A] [--test-range A:B] [--svg OUT.svg] [--mode static|dynamic]\n"
      "           [--cardinality N] [--shape-factor F] [--radius R] [--seed S] [--seeds N]\n"
      "           [--hidden W1,W2,...] [--epochs E] [--lr L] [--weight-decay W] [--input-noise S]\n"
      "           [--no-standardize] [--l2-normalize] [--k K] [--temperature T] [--prior-weight W]\n"
      "           [--no-adapt] [--save-model OUT.json] --report OUT.json\n";
  return text;
}

[[noreturn]] void usage(const std::string& why) {
  std::cerr << "regionmem-region-accuracy: " << why << "\n" << usage_text();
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

struct Options {
  std::string train_d, train_p, test_d, test_p, report_path, save_model, svg_path;
  std::string model_name = std::string(predict::predictor_name<predict::DefaultRegionPredictor>());
  bool ema = true, adapt = true, k_given = false;
  std::size_t range_begin = 0, range_end = std::numeric_limits<std::size_t>::max();
  predict::AdaptiveConfig acfg;
  float alpha = 0.9f;
  clustering::ScatteringParams params = [] {
    clustering::ScatteringParams p;
    p.radius_upper_bound = std::numeric_limits<double>::infinity();
    return p;
  }();
  predict::MlpConfig cfg;
  std::size_t k = 5, seeds = 1;
};

/// Sets the switch `a`; false when it is not one.
bool set_switch(Options& o, const std::string& a) {
  if (a == "--no-ema") o.ema = false;
  else if (a == "--no-standardize") o.cfg.standardize = false;
  else if (a == "--l2-normalize") o.cfg.l2_normalize = true;
  else if (a == "--no-adapt") o.adapt = false;
  else return false;
  return true;
}

/// The input, output and evaluation flags; false when `a` is not one.
bool set_data_flag(Options& o, const std::string& a, const std::string& v) {
  if (a == "--train-descriptors") o.train_d = v;
  else if (a == "--train-positions") o.train_p = v;
  else if (a == "--test-descriptors") o.test_d = v;
  else if (a == "--test-positions") o.test_p = v;
  else if (a == "--report") o.report_path = v;
  else if (a == "--save-model") o.save_model = v;
  else if (a == "--svg") o.svg_path = v;
  else if (a == "--alpha") o.alpha = static_cast<float>(parse_number(a, v));
  else if (a == "--seeds") o.seeds = parse_count(a, v);
  else if (a == "--test-range") {
    const std::size_t colon = v.find(':');
    if (colon == std::string::npos) usage("--test-range expects A:B, got '" + v + "'");
    o.range_begin = parse_count(a, v.substr(0, colon), true);
    o.range_end = parse_count(a, v.substr(colon + 1));
    if (o.range_begin >= o.range_end) usage("--test-range A:B needs A < B, got '" + v + "'");
  } else return false;
  return true;
}

/// The clustering flags; false when `a` is not one.
bool set_clustering_flag(Options& o, const std::string& a, const std::string& v) {
  auto& p = o.params;
  if (a == "--mode") p.mode = clustering::clustering_mode_from_string(v);
  else if (a == "--cardinality") p.desired_cardinality = parse_number(a, v);
  else if (a == "--shape-factor") p.mesh_shape_factor = parse_number(a, v);
  else if (a == "--radius") p.radius_upper_bound = (v == "inf") ? std::numeric_limits<double>::infinity() : parse_number(a, v);
  else return false;
  return true;
}

/// --model and the models' flags (the MLP's, the adaptive model's, kNN's); false when `a` is not one.
bool set_model_flag(Options& o, const std::string& a, const std::string& v) {
  if (a == "--model") {
    bool known = false;
    predict::for_each_predictor([&](const auto& p) { known = known || p.name == v || (!p.alias.empty() && p.alias == v); });
    if (!known) usage("--model expects " + model_choices() + ", got '" + v + "'");
    o.model_name = v;
  } else if (a == "--temperature") o.acfg.temperature = static_cast<float>(parse_number(a, v));
  else if (a == "--prior-weight") o.acfg.prior_weight = parse_number(a, v);
  else if (a == "--seed") o.cfg.seed = parse_count(a, v, true);
  else if (a == "--hidden") o.cfg.hidden = parse_widths(a, v);
  else if (a == "--epochs") o.cfg.max_epochs = parse_count(a, v);
  else if (a == "--lr") o.cfg.learning_rate = static_cast<float>(parse_number(a, v));
  else if (a == "--weight-decay") o.cfg.weight_decay = static_cast<float>(parse_number(a, v));
  else if (a == "--input-noise") o.cfg.input_noise = static_cast<float>(parse_number(a, v));
  else if (a == "--k") {
    o.k = parse_count(a, v);
    o.k_given = true;
  } else return false;
  return true;
}

/// The checks after parsing; the model name becomes the registry entry's model name ("adaptive"
/// for default).
void check_options(Options& o) {
  if (o.train_d.empty() || o.train_p.empty() || o.test_d.empty() || o.report_path.empty())
    usage("--train-descriptors, --train-positions, --test-descriptors and --report are required");
  o.params.validate();
  predict::MlpRegionPredictor::check_config(o.cfg);
  predict::with_predictor(o.model_name, [&](const auto& p) { o.model_name = std::string(p.model_name()); });
  if (o.k_given) o.acfg.k = o.k;
  o.acfg.validate();
  (void)predict::EmaFilter(o.alpha);  // validates alpha
}

/// The options of the command line; false for --help.
bool parse_options(int argc, char** argv, Options& o) {
  static const char* const valued[] = {"--train-descriptors", "--train-positions", "--test-descriptors",
                                       "--test-positions", "--report", "--save-model", "--model", "--alpha",
                                       "--mode", "--cardinality", "--shape-factor", "--radius", "--seed",
                                       "--hidden", "--epochs", "--lr", "--weight-decay", "--input-noise",
                                       "--k", "--seeds", "--test-range", "--svg", "--temperature",
                                       "--prior-weight"};
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") return false;
    if (set_switch(o, a)) continue;
    if (std::find(std::begin(valued), std::end(valued), a) == std::end(valued)) usage("unknown flag " + a);
    if (i + 1 >= argc) usage("missing value after " + a);
    const std::string v = argv[++i];
    if (!set_data_flag(o, a, v) && !set_clustering_flag(o, a, v) && !set_model_flag(o, a, v))
      usage("unknown flag " + a);
  }
  check_options(o);
  return true;
}

/// The descriptor and position files, checked against each other.
struct Data {
  io::DescriptorSet train, test;
  std::vector<Eigen::Vector2d> pos, test_pos;
};

/// Reads the inputs; sets o.range_end to the test walk's end when not given (invalid_argument when
/// it lies beyond).
Data read_data(Options& o) {
  Data d;
  d.train = io::read_descriptor_file(o.train_d);
  d.pos = io::read_position_file(o.train_p);
  if (d.pos.size() != d.train.size())
    throw invalid_argument(o.train_p + " has " + std::to_string(d.pos.size()) + " positions for " +
                           std::to_string(d.train.size()) + " training descriptors");
  d.test = io::read_descriptor_file(o.test_d, d.train.dimension());
  if (!o.test_p.empty()) {
    d.test_pos = io::read_position_file(o.test_p);
    if (d.test_pos.size() != d.test.size())
      throw invalid_argument(o.test_p + " has " + std::to_string(d.test_pos.size()) + " positions for " +
                             std::to_string(d.test.size()) + " test descriptors");
  } else if (d.test.size() != d.train.size()) {
    throw invalid_argument(o.test_d + " has " + std::to_string(d.test.size()) + " descriptors but the training set " +
                           std::to_string(d.train.size()) + " (give --test-positions)");
  }
  if (o.range_end == std::numeric_limits<std::size_t>::max()) o.range_end = d.test.size();
  if (o.range_end > d.test.size())
    throw invalid_argument("--test-range ends at " + std::to_string(o.range_end) + " but " + o.test_d + " has " +
                           std::to_string(d.test.size()) + " descriptors");
  return d;
}

/// The regions of the training positions and the true region of every test image.
struct Regions {
  std::vector<RegionId> train, truth;
  std::map<RegionId, std::size_t> sizes;
};

/// Scattering clustering of the training positions (file order, odometry links only); the truth of
/// test image i is training image i's region, or that of the nearest training position.
Regions cluster_regions(const Options& o, const Data& d) {
  using Node = PointNode<Eigen::Vector2d>;
  MapGraph<Node> graph;
  clustering::ScatteringClusterer<MapGraph<Node>, Euclidean> clusterer(graph, o.params);
  for (std::size_t i = 0; i < d.pos.size(); ++i) {
    graph.add_node(Node{static_cast<std::int64_t>(i), d.pos[i]});
    if (i > 0) graph.add_link(static_cast<std::int64_t>(i - 1), static_cast<std::int64_t>(i), LinkKind::odometry);
    clusterer.add_node(static_cast<std::int64_t>(i));
  }
  Regions r;
  r.train.resize(d.train.size());
  for (std::size_t i = 0; i < d.train.size(); ++i) r.train[i] = clusterer.region_of(static_cast<std::int64_t>(i));
  r.truth.resize(d.test.size());
  for (std::size_t i = 0; i < d.test.size(); ++i) {
    if (d.test_pos.empty()) {
      r.truth[i] = r.train[i];
    } else {
      std::size_t best = 0;
      for (std::size_t j = 1; j < d.pos.size(); ++j)
        if ((d.pos[j] - d.test_pos[i]).squaredNorm() < (d.pos[best] - d.test_pos[i]).squaredNorm()) best = j;
      r.truth[i] = r.train[best];
    }
  }
  for (RegionId id : r.train) ++r.sizes[id];
  return r;
}

/// One model's scores on the test walk.
struct Scores {
  double top1 = 0, top3 = 0, us = 0, seconds_train = 0;
  std::vector<std::size_t> ranks;
};

/// Scores every test descriptor in order (timed; an adaptive model observes it first), smoothed by
/// a fresh EMA over the whole walk unless --no-ema; ranks of the truth for every image; top-k over
/// the test range only.
template <class Model>
void evaluate(Model& model, const Options& o, const Data& d, const std::vector<RegionId>& truth, Scores& s) {
  const auto& test = d.test;
  std::vector<std::vector<ScoredRegion>> raw(test.size());
  const auto t1 = Clock::now();
  for (std::size_t i = 0; i < test.size(); ++i) {
    if constexpr (requires { model.observe(test[i]); })
      if (o.adapt) model.observe(test[i]);
    raw[i] = model.predict(test[i]);
  }
  s.us = std::chrono::duration<double>(Clock::now() - t1).count() * 1e6 / static_cast<double>(test.size());
  predict::EmaFilter f(o.alpha);
  for (std::size_t i = 0; i < test.size(); ++i)
    if (o.ema) raw[i] = f.update(raw[i]);
  s.ranks.resize(test.size());
  for (std::size_t i = 0; i < test.size(); ++i) s.ranks[i] = predict::rank_of(raw[i], truth[i]);
  const auto first = static_cast<std::ptrdiff_t>(o.range_begin), last = static_cast<std::ptrdiff_t>(o.range_end);
  const std::vector<std::vector<ScoredRegion>> scored(raw.begin() + first, raw.begin() + last);
  const std::vector<RegionId> scored_truth(truth.begin() + first, truth.begin() + last);
  s.top1 = predict::top_k_accuracy(scored, scored_truth, 1);
  s.top3 = predict::top_k_accuracy(scored, scored_truth, 3);
}

/// The model of seed `rep` (the MLP seeded cfg.seed + rep; the adaptive model with --k,
/// --temperature, --prior-weight; kNN with --k; any other registered predictor default-built).
template <class P>
P make_model(const Options& o, std::size_t rep) {
  if constexpr (std::is_same_v<P, predict::MlpRegionPredictor>) {
    predict::MlpConfig c = o.cfg;
    c.seed = o.cfg.seed + rep;
    return P(c);
  } else if constexpr (std::is_constructible_v<P, predict::AdaptiveConfig>) {
    return P(o.acfg);
  } else if constexpr (std::is_same_v<P, predict::KnnRegionPredictor>) {
    return P(o.k);
  } else {
    return P{};
  }
}

/// Every seed's scores (mean, per seed, the first seed's ranks) and the first MLP's summary.
struct Summary {
  Scores mean;
  std::vector<double> top1_seeds, top3_seeds;
  predict::MlpTrainingSummary mlp;
};

template <class P>
Summary run_seeds(const Options& o, const Data& d, const Regions& regions, const predict::TrainingSet& set,
                  cli::ProgressBar& bar) {
  Summary sum;
  const auto n = static_cast<double>(o.seeds);
  for (std::size_t rep = 0; rep < o.seeds; ++rep) {
    P model = make_model<P>(o, rep);
    Scores s;
    const auto t0 = Clock::now();
    if constexpr (requires { model.training_summary(); }) {
      model.fit(set, [&](const predict::TrainingProgress& p) {
        bar("training", p.epoch, p.max_epochs,
            "loss " + std::to_string(p.loss) + " lr " + std::to_string(p.learning_rate));
      });
      bar.end();
      if (rep == 0) sum.mlp = model.training_summary();
    } else {
      model.fit(set);
    }
    s.seconds_train = std::chrono::duration<double>(Clock::now() - t0).count();
    if (rep == 0 && !o.save_model.empty()) io::save_predictor(o.save_model, model);  // fitted, before the walk
    evaluate(model, o, d, regions.truth, s);
    sum.top1_seeds.push_back(s.top1);
    sum.top3_seeds.push_back(s.top3);
    sum.mean.seconds_train += s.seconds_train / n;
    sum.mean.us += s.us / n;
    sum.mean.top1 += s.top1 / n;
    sum.mean.top3 += s.top3 / n;
    if (rep == 0) sum.mean.ranks = s.ranks;
  }
  return sum;
}

/// The report's model-specific fields of predictor P.
template <class P>
void model_json(nlohmann::json& report, const Options& o, const Summary& s) {
  if constexpr (std::is_same_v<P, predict::MlpRegionPredictor>) {
    report["mlp"] = o.cfg;
    report["mlp_epochs"] = s.mlp.epochs;  // of the first seed
    report["mlp_final_loss"] = s.mlp.final_loss;
  } else if constexpr (std::is_same_v<P, predict::KnnRegionPredictor>) {
    report["k"] = o.k;
  } else if constexpr (std::is_same_v<P, predict::DefaultRegionPredictor>) {
    report["adaptive"] = o.acfg;
    report["adapt"] = o.adapt;
  }
}

nlohmann::json report_json(const Options& o, const Data& d, const Regions& r, const Summary& s) {
  const auto [top1_min, top1_max] = std::minmax_element(s.top1_seeds.begin(), s.top1_seeds.end());
  const auto [top3_min, top3_max] = std::minmax_element(s.top3_seeds.begin(), s.top3_seeds.end());
  nlohmann::json region_sizes = nlohmann::json::object();
  for (auto [id, n] : r.sizes) region_sizes[std::to_string(id)] = n;
  const auto& p = o.params;
  return {{"model", o.model_name},
          {"regions", r.sizes.size()},
          {"train", o.train_d},
          {"test", o.test_d},
          {"top1", s.mean.top1},
          {"top3", s.mean.top3},
          {"top1_min", *top1_min},
          {"top1_max", *top1_max},
          {"top3_min", *top3_min},
          {"top3_max", *top3_max},
          {"seeds", o.seeds},
          {"seed", o.cfg.seed},
          {"top1_per_seed", s.top1_seeds},
          {"top3_per_seed", s.top3_seeds},
          {"test_range", {o.range_begin, o.range_end}},
          {"ranks", s.mean.ranks},
          {"seconds_train", s.mean.seconds_train},
          {"us_per_prediction", s.mean.us},
          {"ema", o.ema},
          {"alpha", o.alpha},
          {"region_sizes", region_sizes},
          {"clustering",
           {{"mode", std::string(clustering::to_string(p.mode))},
            {"cardinality", p.desired_cardinality},
            {"shape_factor", p.mesh_shape_factor},
            {"radius", std::isfinite(p.radius_upper_bound) ? nlohmann::json(p.radius_upper_bound) : nlohmann::json("inf")}}},
          {"train_images", d.train.size()},
          {"test_images", d.test.size()},
          {"descriptor_dimension", d.train.dimension()}};
}

int run(int argc, char** argv) {
  Options o;
  if (!parse_options(argc, argv, o)) {
    std::cout << usage_text();
    return 0;
  }
  const Data d = read_data(o);
  const Regions r = cluster_regions(o, d);
  std::cerr << "regions: " << r.sizes.size() << " from " << d.train.size() << " training positions\n";
  predict::TrainingSet set;
  for (std::size_t i = 0; i < d.train.size(); ++i) set.add(d.train[i], r.train[i]);
  cli::ProgressBar bar;
  nlohmann::json report;
  Summary s;
  predict::with_predictor(o.model_name, [&](const auto& entry) {
    using P = typename std::remove_cvref_t<decltype(entry)>::type;
    s = run_seeds<P>(o, d, r, set, bar);
    report = report_json(o, d, r, s);
    model_json<P>(report, o, s);
  });
  std::ofstream out(o.report_path);
  if (!out) throw io_error("cannot open '" + o.report_path + "' for writing");
  out << report.dump(1) << "\n";
  if (!out) throw io_error("write error in '" + o.report_path + "'");
  const std::string title = o.model_name + (o.ema ? " +EMA" : "");
  if (!o.svg_path.empty())
    write_rank_svg(o.svg_path, s.mean.ranks, r.sizes.size(), o.range_begin, o.range_end, title + " on " + o.test_d);
  std::cerr << title << ", test images " << o.range_begin << ".." << o.range_end - 1 << ", " << o.seeds
            << " seed(s): top1 mean " << s.mean.top1 << " (min " << report["top1_min"].get<double>() << ", max "
            << report["top1_max"].get<double>() << ") top3 mean " << s.mean.top3 << " (min "
            << report["top3_min"].get<double>() << ", max " << report["top3_max"].get<double>() << ") ("
            << r.sizes.size() << " regions)\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return cli::run("regionmem-region-accuracy", usage_text().c_str(), [&] { return run(argc, argv); });
}
