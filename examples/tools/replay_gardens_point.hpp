// SPDX-License-Identifier: BSD-3-Clause
// regionmem-replay --gardens-point D --session day_right|night_right --protocol sessions: the
// GardensPoint relocalisation replay on real image embeddings (eval::GardensPointProtocol,
// eval/gardens_point_replay.hpp, docs/evaluation.md "Real appearance"): its usage, flags
// (cli::Args), table, report and SVG.
#pragma once

#include <algorithm>
#include <cstdio>
#include <iostream>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <type_traits>
#include <vector>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "regionmem/eval/protocols.hpp"
#include "regionmem/eval/replay_json.hpp"
#include "regionmem/io/descriptors.hpp"
#include "regionmem/io/json.hpp"
#include "regionmem/io/svg.hpp"
#include "regionmem/memory/registry.hpp"
#include "regionmem/predict/registry.hpp"
#include "replay_budget.hpp"

namespace replay_cli {

/// The GardensPoint mode's usage (protocol, predictor and policy names from their registries).
inline const std::string& gardens_point_usage() {
  using GP = rm::eval::GardensPointProtocol;
  static const std::string text = [] {
    std::string s = "usage: regionmem-replay --gardens-point DIR --session day_right|night_right [--protocol " +
                    std::string(rm::eval::to_string(GP::replay_protocol)) + "]\n" +
                    "                        [--map " + std::string(GP::default_map) + "] [--wm-size 20] [--policies " +
                    rm::memory::policy_names_text(rm::memory::policies, ",", ",") + "]\n" +
                    "                        [--seed S] [--threshold 0.80] [--match-window 2] [--metres-per-unit 100]\n" +
                    "                        [--epochs E] [--predictor " +
                    rm::predict::predictor_names_text(rm::predict::in_replay, rm::predict::predictors, "|", "|") +
                    "] [--report OUT.json] [--svg OUT.svg] [--no-progress]\n"
                    "                        [--localization (the walk adds no node: RegionMemory::localize per image)]\n";
    rm::predict::for_each_predictor(
        [&](const auto& p) { s += "--predictor " + std::string(p.name) + ": " + std::string(p.label) + "\n"; },
        rm::predict::in_replay);
    s += "  (the first is the default; the MLP's epochs: --epochs).\n"
         "DIR holds embeddings/WALK.txt and gp_pos.csv (../shared/data/gardens_point).\n"
         "Acceptance is the cosine similarity alone: these images have no geometry to verify.\n";
    return s;
  }();
  return text;
}

inline std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

inline void write_gardens_point_svg(const std::string& path, const rm::eval::GardensPointResult& r) {
  // One route per policy, side by side: each walk image drawn at the map position it revisits.
  const std::size_t k = std::max<std::size_t>(r.policies.size(), 1);
  Eigen::AlignedBox2d box;
  for (const auto& p : r.route) box.extend(p);
  const double panel = 300, margin = 30;
  const Eigen::Vector2d ext = box.sizes().cwiseMax(1e-9);
  const double sx = panel / ext.x(), sy = panel / ext.y(), s = std::min(sx, sy);
  const double gap_world = (panel * 0.15) / s;
  Eigen::AlignedBox2d world = box;
  world.extend(box.min() + Eigen::Vector2d((ext.x() + gap_world) * static_cast<double>(k) - gap_world,
                                           ext.y() * 1.25));
  const Eigen::Vector2d ws = world.sizes();
  const double wpx = ws.x() * s + 2 * margin, hpx = ws.y() * s + 2 * margin;
  rm::io::SvgCanvas svg(wpx, hpx, world, margin);
  for (std::size_t q = 0; q < r.policies.size(); ++q) {
    const auto& run = r.policies[q];
    const Eigen::Vector2d off(static_cast<double>(q) * (ext.x() + gap_world), 0);
    std::vector<Eigen::Vector2d> pts;
    for (const auto& p : r.route) pts.push_back(p + off);
    svg.polyline(pts, "#bbb", 1.0);
    for (std::size_t i = 0; i < run.images.size() && i < r.route.size(); ++i) {
      const auto& im = run.images[i];
      std::string colour = "#d62728";                                   // no true match in WM
      if (im.match_in_wm) colour = "#ff9f1c";                           // in WM, not the best candidate
      if (im.best_true) colour = im.accepted ? "#2ca02c" : "#1f77b4";   // best is true: accepted / below threshold
      if (im.accepted && !im.best_true) colour = "#000";                // false accept
      svg.circle(r.route[i] + off, 3.0, colour);
    }
    char label[160];
    std::snprintf(label, sizeof label, "%s: best WM candidate true %zu/%zu, %zu correct / %zu false",
                  run.run.name.c_str(), run.wm_top1_true, run.images.size(), run.run.correct_closures,
                  run.run.false_accepts);
    svg.text(Eigen::Vector2d(box.min().x() + off.x(), box.max().y() + ext.y() * 0.15), label, 10, "#222");
  }
  svg.legend({{"best WM candidate true, accepted", "#2ca02c"},
              {"best WM candidate true, below threshold", "#1f77b4"},
              {"a true match in WM, not the best", "#ff9f1c"},
              {"no true match in WM", "#d62728"},
              {"false accept", "#000"}});
  svg.write_file(path);
}


/// The GardensPoint mode's options: the walks, the output files, the replay's parameters.
struct GardensPointOptions {
  std::string dir, session, map_walk, report, svg, predictor;
  std::vector<std::string> policies = rm::eval::default_gardens_point_policies();
  rm::eval::GardensPointParams prm;
  bool progress = true;
};

/// The options from `a`; cli::Args::usage_error for a value out of range or a missing --session.
inline GardensPointOptions gardens_point_options(const cli::Args& a) {
  using GP = rm::eval::GardensPointProtocol;
  GardensPointOptions o;
  o.dir = a.required("--gardens-point");
  o.session = a.get("--session");
  o.map_walk = a.get("--map", std::string(GP::default_map));
  o.report = a.get("--report");
  o.svg = a.get("--svg");
  o.predictor = a.get("--predictor", std::string(rm::predict::predictor_name<rm::predict::DefaultRegionPredictor>()));
  if (a.has("--policies")) o.policies = split_list(a.get("--policies"));
  auto count = [&](const char* f, std::size_t def) { return a.has(f) ? to_count(f, a.get(f)) : def; };
  o.prm.wm_size = count("--wm-size", o.prm.wm_size);
  o.prm.seed = count("--seed", o.prm.seed);
  o.prm.match_window = count("--match-window", o.prm.match_window);
  o.prm.mlp.max_epochs = count("--epochs", o.prm.mlp.max_epochs);
  o.prm.similarity_threshold = a.number("--threshold", o.prm.similarity_threshold);
  o.prm.metres_per_unit = a.number("--metres-per-unit", o.prm.metres_per_unit);
  o.progress = !a.has("--no-progress");
  o.prm.localization = a.has("--localization");
  budget_from_args(a, o.prm.budget);
  const std::string protocol = a.get("--protocol", std::string(rm::eval::to_string(GP::replay_protocol)));
  if (protocol != rm::eval::to_string(GP::replay_protocol))
    throw cli::Args::usage_error("--gardens-point supports --protocol " +
                                 std::string(rm::eval::to_string(GP::replay_protocol)) + " only, got '" + protocol + "'");
  const auto offered = rm::predict::predictor_names(rm::predict::in_replay);
  if (std::find(offered.begin(), offered.end(), o.predictor) == offered.end())
    throw cli::Args::usage_error("--predictor expects " + rm::predict::predictor_names_text(rm::predict::in_replay) +
                                 ", got '" + o.predictor + "'");
  if (o.session.empty()) throw cli::Args::usage_error("--gardens-point needs --session (day_right or night_right)");
  if (o.session == o.map_walk)
    throw cli::Args::usage_error("--session must be another walk than the map (" + o.map_walk + ")");
  return o;
}

inline void print_gardens_point_table(const GardensPointOptions& o, const rm::eval::GardensPointResult& r) {
  const auto& prm = o.prm;
  const auto& session = o.session;
  const auto& map_walk = o.map_walk;
  const auto& predictor = o.predictor;
  std::printf("GardensPoint %s against %s: %zu map images, %zu walk images, WM = %zu, protocol sessions "
              "(real MobileNetV1 embeddings; acceptance = cosine >= %.2f, no geometry)\n",
              session.c_str(), map_walk.c_str(), r.map_images, r.walk_images, prm.wm_size, prm.similarity_threshold);
  std::printf("%-19s %13s %8s %6s %7s %17s %6s %11s %9s\n", "policy", "wm_top1_true", "correct", "false", "share",
              "loads mean/p95/max", "top1", "compared", "us_p50");
  for (const auto& p : r.policies)
    std::printf("%-19s %9zu/%-3zu %8zu %6zu %7s %7.2f/%4.0f/%4zu %6s %11zu %9.1f\n", p.run.name.c_str(), p.wm_top1_true,
                r.walk_images, p.run.correct_closures, p.run.false_accepts,
                p.run.closure_share_of_unbounded < 0 ? "-"
                                                     : std::to_string(p.run.closure_share_of_unbounded).substr(0, 5).c_str(),
                p.run.retrieved_per_step, p.run.loads_p95, p.run.loads_max,
                p.run.predictor_top1 < 0 ? "-" : std::to_string(p.run.predictor_top1).substr(0, 4).c_str(),
                p.run.candidates_compared, p.run.us_per_step_p50);
  std::printf("regions %zu, training %zu samples in %.2f s, predictor %s, top-1 on the walk %.2f\n", r.regions,
              r.training_samples, r.training_seconds, predictor.c_str(), r.predictor_top1);

}

/// regionmem-replay --gardens-point ...: the replay, its table (stdout), report and SVG.
inline int run_gardens_point(int argc, char** argv) {
  std::set<std::string> valued{"--gardens-point", "--session", "--map", "--protocol", "--wm-size", "--policies",
                               "--seed", "--threshold", "--match-window", "--metres-per-unit", "--epochs",
                               "--predictor", "--report", "--svg"};
  valued.insert(budget_flags().begin(), budget_flags().end());
  GardensPointOptions o;
  try {  // a usage error prints this mode's usage (exit status 2)
    const cli::Args a(argc, argv, valued, {"--no-progress", "--localization"});
    if (a.help()) {
      std::cout << gardens_point_usage() << budget_usage;
      return 0;
    }
    o = gardens_point_options(a);
  } catch (const cli::Args::usage_error& e) {
    std::cerr << "regionmem-replay: " << e.what() << "\n" << gardens_point_usage();
    return 2;
  }
  const rm::io::DescriptorSet map = rm::io::read_descriptor_file(o.dir + "/embeddings/" + o.map_walk + ".txt");
  const rm::io::DescriptorSet walk =
      rm::io::read_descriptor_file(o.dir + "/embeddings/" + o.session + ".txt", map.dimension());
  const std::vector<Eigen::Vector2d> route = rm::io::read_position_file(o.dir + "/gp_pos.csv");
  cli::ProgressBar bar(o.progress);
  const rm::eval::ReplayProgress show = [&](std::string_view s, std::size_t d, std::size_t n) { bar(s, d, n); };
  std::optional<rm::eval::GardensPointResult> r;
  bool mlp = false;
  rm::predict::with_predictor<rm::predict::in_replay>(o.predictor, [&](const auto& entry) {
    using P = typename std::remove_cvref_t<decltype(entry)>::type;
    r = rm::eval::GardensPointProtocol::run<P>(map.descriptors, walk.descriptors, route, o.session, o.policies, o.prm,
                                                show);
    mlp = std::is_same_v<P, rm::predict::MlpRegionPredictor>;
  });
  print_gardens_point_table(o, *r);
  if (!o.report.empty()) {
    nlohmann::json j = rm::eval::gardens_point_result_json(*r, o.prm, o.map_walk, o.session, mlp);
    j["parameters"]["budget"] = budget_json(o.prm.budget);
    rm::io::write_json_file(o.report, j);
  }
  if (!o.svg.empty()) write_gardens_point_svg(o.svg, *r);
  return 0;
}

}  // namespace replay_cli
