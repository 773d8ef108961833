// SPDX-License-Identifier: BSD-3-Clause
// regionmem-gp-adapt: GardensPoint day_left as the first session, night_right as the second
// (docs/continual.md). Regions: the scattering clusterer on the route positions (file order,
// odometry links), as regionmem-region-accuracy does; the truth of night image i is the region of
// day image i. Top-1 / top-3 (EMA-smoothed, alpha 0.9, the filter starting at the first evaluated
// image) on night images [prefix, end) of:
//   offline_mlp        the paper's MLP trained on day_left (MlpConfig defaults),
//   continual_before   ContinualRegionPredictor fitted on day_left, night as a new condition
//                      with no statistics yet (the pooled day statistics),
//   continual_after    the same after adaptation on the labelled night prefix [0, prefix): the
//                      prefix images are added (condition 1) and refresh() runs once.
//   default            the shipped DefaultRegionPredictor (predict/adaptive.hpp) fitted on day_left,
//                      new_condition() for the night, then as a host drives it: every night image
//                      is observe()d (unlabelled) before it is predicted, the prefix included.
// The prefix images' places are mostly not in the evaluated rest: what carries over is the
// night condition's statistics (and night samples of the regions the prefix covers).
//
//   regionmem-gp-adapt --day FILE --night FILE --positions FILE [--prefix 50] [--cardinality 30]
//       [--radius inf] [--seed S] [--epochs E] [--budget B] [--temperature T] [--k K]
//       [--no-standardize] [--report OUT.json]
#include <chrono>
#include <cstdint>
#include <iostream>
#include <limits>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/graph/map_graph.hpp"
#include "regionmem/io/descriptors.hpp"
#include "regionmem/io/json.hpp"
#include "regionmem/predict/adaptive.hpp"
#include "regionmem/predict/continual.hpp"
#include "regionmem/predict/predict.hpp"

using namespace regionmem;

namespace {
constexpr const char* usage =
    "regionmem-gp-adapt --day FILE --night FILE --positions FILE [--prefix 50] [--cardinality 30]\n"
    "    [--radius inf] [--seed S] [--epochs E] [--budget B] [--temperature T] [--k K] [--no-standardize]\n"
    "    [--report OUT.json]";

struct Accuracy {
  double top1 = 0, top3 = 0;
};

// before_each(i) runs before image i is predicted (the default model observes it there).
template <class Model, class BeforeEach>
Accuracy evaluate(const Model& m, const io::DescriptorSet& night, const std::vector<RegionId>& truth, std::size_t from,
                  BeforeEach before_each) {
  std::vector<std::vector<ScoredRegion>> p;
  std::vector<RegionId> t;
  predict::EmaFilter ema(0.9f);
  for (std::size_t i = from; i < night.size(); ++i) {
    before_each(i);
    p.push_back(ema.update(m.predict(night[i])));
    t.push_back(truth[i]);
  }
  return {predict::top_k_accuracy(p, t, 1), predict::top_k_accuracy(p, t, 3)};
}
template <class Model>
Accuracy evaluate(const Model& m, const io::DescriptorSet& night, const std::vector<RegionId>& truth, std::size_t from) {
  return evaluate(m, night, truth, from, [](std::size_t) {});
}

int body(int argc, char** argv) {
  const cli::Args a(argc, argv,
                    {"--day", "--night", "--positions", "--prefix", "--cardinality", "--radius", "--seed", "--epochs",
                     "--budget", "--temperature", "--k", "--report"},
                    {"--no-standardize"});
  if (a.help()) {
    std::cout << "usage: " << usage << "\n";
    return 0;
  }
  clustering::ScatteringParams sp;
  sp.desired_cardinality = a.number("--cardinality", 30);
  const std::string radius = a.get("--radius", "inf");
  sp.radius_upper_bound = radius == "inf" ? std::numeric_limits<double>::infinity() : a.number("--radius", 0);
  sp.validate();
  predict::MlpConfig mc;
  mc.seed = static_cast<std::uint64_t>(a.integer("--seed", 0));
  const long long epochs = a.integer("--epochs", static_cast<long long>(mc.max_epochs));
  if (epochs < 1) throw cli::Args::usage_error("--epochs must be >= 1");
  mc.max_epochs = static_cast<std::size_t>(epochs);
  predict::ContinualConfig cc;
  const long long budget = a.integer("--budget", static_cast<long long>(cc.budget));
  const long long k = a.integer("--k", static_cast<long long>(cc.k));
  if (budget < 1 || k < 1) throw cli::Args::usage_error("--budget and --k must be >= 1");
  cc.budget = static_cast<std::size_t>(budget);
  cc.k = static_cast<std::size_t>(k);
  cc.temperature = static_cast<float>(a.number("--temperature", cc.temperature));
  cc.standardize = !a.has("--no-standardize");
  cc.validate();

  const auto day = io::read_descriptor_file(a.required("--day"));
  const auto night = io::read_descriptor_file(a.required("--night"), day.dimension());
  const auto pos = io::read_position_file(a.required("--positions"));
  if (pos.size() != day.size() || night.size() != day.size())
    throw invalid_argument("day, night and positions must have the same length (" + std::to_string(day.size()) + ", " +
                           std::to_string(night.size()) + ", " + std::to_string(pos.size()) + ")");
  const long long prefix_in = a.integer("--prefix", 50);
  if (prefix_in < 0 || static_cast<std::size_t>(prefix_in) >= night.size())
    throw cli::Args::usage_error("--prefix must be in [0, " + std::to_string(night.size()) + ")");
  const auto prefix = static_cast<std::size_t>(prefix_in);

  using Node = PointNode<Eigen::Vector2d>;
  MapGraph<Node> graph;
  clustering::ScatteringClusterer<MapGraph<Node>, Euclidean> clusterer(graph, sp);
  for (std::size_t i = 0; i < pos.size(); ++i) {
    graph.add_node(Node{static_cast<std::int64_t>(i), pos[i]});
    if (i > 0) graph.add_link(static_cast<std::int64_t>(i - 1), static_cast<std::int64_t>(i), LinkKind::odometry);
    (void)clusterer.add_node(static_cast<std::int64_t>(i));
  }
  std::vector<RegionId> truth(day.size());
  for (std::size_t i = 0; i < day.size(); ++i) truth[i] = clusterer.region_of(static_cast<std::int64_t>(i));
  predict::TrainingSet set;
  for (std::size_t i = 0; i < day.size(); ++i) set.add(day[i], truth[i]);

  using Clock = std::chrono::steady_clock;
  std::cerr << "training the offline MLP on " << set.size() << " day images, " << clusterer.region_count() << " regions\n";
  predict::MlpRegionPredictor mlp(mc);
  auto t0 = Clock::now();
  mlp.fit(set);
  const double mlp_s = std::chrono::duration<double>(Clock::now() - t0).count();
  const Accuracy offline = evaluate(mlp, night, truth, prefix);

  predict::ContinualRegionPredictor<std::int64_t> cont(cc);
  t0 = Clock::now();
  cont.fit(set);
  const double fit_s = std::chrono::duration<double>(Clock::now() - t0).count();
  cont.set_condition(1);
  const Accuracy before = evaluate(cont, night, truth, prefix);
  t0 = Clock::now();
  for (std::size_t i = 0; i < prefix; ++i) cont.add(static_cast<std::int64_t>(day.size() + i), night[i], truth[i]);
  cont.refresh();
  const double adapt_us = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
  const Accuracy after = evaluate(cont, night, truth, prefix);

  predict::DefaultRegionPredictor def;
  def.fit(set);
  def.new_condition();
  for (std::size_t i = 0; i < prefix; ++i) def.observe(night[i]);
  const Accuracy adaptive = evaluate(def, night, truth, prefix, [&](std::size_t i) { def.observe(night[i]); });

  std::cout << "GardensPoint day_left -> night_right, prefix " << prefix << ", evaluated on " << night.size() - prefix
            << " night images, " << clusterer.region_count() << " regions\n";
  std::printf("%-18s top-1 %.3f  top-3 %.3f\n", "offline_mlp", offline.top1, offline.top3);
  std::printf("%-18s top-1 %.3f  top-3 %.3f\n", "continual_before", before.top1, before.top3);
  std::printf("%-18s top-1 %.3f  top-3 %.3f  (adaptation %.0f us)\n", "continual_after", after.top1, after.top3, adapt_us);
  std::printf("%-18s top-1 %.3f  top-3 %.3f  (unlabelled night images observed)\n", "default", adaptive.top1,
              adaptive.top3);
  if (a.has("--report")) {
    nlohmann::json j;
    j["schema"] = "regionmem.gp_adapt/1";
    j["prefix"] = prefix;
    j["evaluated_images"] = night.size() - prefix;
    j["regions"] = clusterer.region_count();
    j["clustering"] = {{"desired_cardinality", sp.desired_cardinality}, {"radius_upper_bound", radius}};
    j["offline_mlp"] = {{"top1", offline.top1}, {"top3", offline.top3}, {"train_seconds", mlp_s}, {"seed", mc.seed},
                        {"max_epochs", mc.max_epochs}};
    j["continual_before"] = {{"top1", before.top1}, {"top3", before.top3}, {"fit_seconds", fit_s}};
    j["continual_after"] = {{"top1", after.top1}, {"top3", after.top3}, {"adaptation_us", adapt_us}};
    j["default"] = {{"top1", adaptive.top1}, {"top3", adaptive.top3}};
    j["continual_config"] = {{"budget", cc.budget}, {"k", cc.k}, {"temperature", cc.temperature}, {"standardize", cc.standardize}};
    io::write_json_file(a.get("--report"), j);
  }
  return 0;
}
}  // namespace

int main(int argc, char** argv) {
  return cli::run("regionmem-gp-adapt", usage, [&] { return body(argc, argv); });
}
