// SPDX-License-Identifier: BSD-3-Clause
// regionmem-replay: replays a trajectory (or the built-in synthetic town) with a synthetic
// appearance model, or KITTI's real LiDAR objects (--objects), under one of the replay protocols
// (eval/protocols.hpp), compares working-memory policies on ground-truth loop events, and prints
// a table (stdout), a "regionmem.replay/1" JSON report and an SVG. --gardens-point runs the
// GardensPoint mode (replay_gardens_point.hpp). See docs/evaluation.md.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <memory>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <type_traits>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "regionmem/eval/object_appearance.hpp"
#include "regionmem/eval/protocols.hpp"
#include "regionmem/eval/replay_json.hpp"
#include "regionmem/eval/synthetic_town.hpp"
#include "regionmem/io/descriptors.hpp"
#include "regionmem/io/json.hpp"
#include "regionmem/io/svg.hpp"
#include "regionmem/memory/registry.hpp"
#include "regionmem/predict/registry.hpp"
#include "replay_budget.hpp"
#include "replay_gardens_point.hpp"

using namespace regionmem;

namespace {

/// The usage text; the protocol, policy and predictor names come from their lists.
const std::string& usage_text() {
  static const std::string text = [] {
    std::string predictors;
    predict::for_each_predictor(
        [&](const auto& p) { predictors += "             " + std::string(p.name) + ": " + std::string(p.label) + "\n"; },
        predict::in_replay);
    std::string labels;
    eval::for_each_protocol([&](const auto& p) { labels += std::string(p.name) + " " + std::string(p.label) + ", "; },
                            eval::trajectory_protocols);
    return "usage: regionmem-replay [--trajectory PATH --format kitti|tum|openloris] [--sessions 1,2]\n"
           "                        [--protocol " + eval::protocol_names_text(eval::trajectory_protocols, "|", "|") +
           "] [--list-protocols] [--wm-size 50]\n"
           "                        [--policies " + memory::policy_names_text(memory::policies, ",", ",") +
           "] [--objects OBJECTS.txt] [--seed S]\n"
           "                        [--predictor " +
           predict::predictor_names_text(predict::in_replay, predict::predictors, "|", "|") +
           "] [--report OUT.json] [--svg OUT.svg]\n"
           "  --predictor (the first is the default; the online protocol learns with its own continual model):\n" +
           predictors +
           "  --objects: real appearance, the LiDAR objects of every frame of a KITTI trajectory (kitti/objects/00.txt);\n"
           "             descriptor = eval::ObjectPlaceDescriptor, verification = registration of the two scans' objects\n"
           "  --binarize median (with --objects; paper, sessions, prefix): one bit per bin, set above the descriptor's\n"
           "             median; the binary predictor (Hamming k nearest per region) and a Hamming loop search\n"
           "  tuning: [--threshold 0.45 (objects 0.85)] [--inlier-threshold 1.0 (m, x appearance scale; objects 0.5)]\n"
           "          [--min-inliers 5 (objects 7)] [--inlier-ratio 0.5 (objects 0.7)]\n"
           "          [--observation-noise 0.3 (m, x appearance scale)] [--noise 0.15]\n"
           "          [--alias 0.1] [--condition-shift 0.3] [--appearance-scale X] [--radius-bound R]\n"
           "          [--clustering dynamic|static] [--training-views 4] [--epochs E] [--snapshot-step K]\n"
           "          [--town-seed S] [--odometry-noise K (x defaults; 0 = true poses)] [--no-progress]\n"
           "          [--appearance-profile (print the model's similarity profile as JSON and exit)]\n"
           "  online (docs/continual.md): [--budget 4000] [--refresh-every 10] [--temperature 20]\n"
           "  sessions: [--localization (the later sessions add no node: RegionMemory::localize per node)]\n"
           "Real image embeddings: regionmem-replay --gardens-point DIR --session day_right|night_right (--help with it).\n"
           "Without --trajectory: the built-in synthetic town (eval::synthetic_town).\n"
           "Without --objects, descriptors come from a synthetic appearance model of the world, not from images.\n"
           "Protocols: " + labels.substr(0, labels.size() - 2) + " (--list-protocols says more).\n";
  }();
  return text;
}

[[noreturn]] void usage_error(const std::string& msg) {
  std::cerr << "regionmem-replay: " << msg << "\n" << usage_text();
  std::exit(2);
}

double to_double(const std::string& flag, const std::string& v) {
  try {
    std::size_t pos = 0;
    const double d = std::stod(v, &pos);
    if (pos != v.size() || !std::isfinite(d)) throw std::invalid_argument(v);
    return d;
  } catch (const std::exception&) {
    usage_error(flag + " expects a number, got '" + v + "'");
  }
}
unsigned long long to_uint(const std::string& flag, const std::string& v) {
  try {
    return replay_cli::to_count(flag, v);
  } catch (const cli::Args::usage_error& e) {
    usage_error(e.what());
  }
}

struct Options {
  std::string trajectory, format = "kitti", protocol = std::string(eval::PaperProtocol::name), report, svg, objects,
      binarize,
                          predictor = std::string(predict::predictor_name<predict::DefaultRegionPredictor>());
  std::vector<int> sessions;
  std::vector<std::string> policies = eval::default_replay_policies();
  eval::ReplayParams params;
  double appearance_scale = -1, radius_bound = -1;
  std::uint64_t town_seed = 1;
  bool progress = true, profile = false;
  int epochs = -1;
  eval::OnlineParams online;
  double observation_noise = 0.3;  // metres at the outdoor scale
  // Acceptance flags: their defaults depend on the appearance (synthetic or --objects).
  std::optional<double> threshold, inlier_threshold, inlier_ratio;
  std::optional<std::size_t> min_inliers;
  // Of the protocol (eval/protocols.hpp): its label, session default, whether it fits --predictor.
  std::string label;
  eval::SessionDefault session_default = eval::SessionDefault::all;
  bool fits_predictor = true;
  bool online_fields = false;  ///< the report and table carry the online model's cost (OnlineProtocol)
};

/// The input, output, memory and protocol flags; false when f is not one.
template <class Value>
bool main_flag(const std::string& f, Value&& value, Options& o) {
  if (f == "--trajectory") o.trajectory = value();
  else if (f == "--format") o.format = value();
  else if (f == "--sessions") {
    for (const auto& s : replay_cli::split_list(value())) o.sessions.push_back(static_cast<int>(to_uint(f, s)));
  } else if (f == "--protocol") o.protocol = value();
  else if (f == "--wm-size") o.params.wm_size = to_uint(f, value());
  else if (f == "--policies") o.policies = replay_cli::split_list(value());
  else if (f == "--seed") o.params.seed = to_uint(f, value());
  else if (f == "--predictor") o.predictor = value();
  else if (f == "--report") o.report = value();
  else if (f == "--svg") o.svg = value();
  else if (f == "--objects") o.objects = value();
  else if (f == "--binarize") o.binarize = value();
  else if (f == "--snapshot-step") o.params.snapshot_step = to_uint(f, value());
  else if (f == "--town-seed") o.town_seed = to_uint(f, value());
  else if (f == "--budget") o.online.continual.budget = to_uint(f, value());
  else if (f == "--refresh-every") o.online.refresh_every = to_uint(f, value());
  else if (f == "--temperature") o.online.continual.temperature = static_cast<float>(to_double(f, value()));
  else return false;
  return true;
}

/// The appearance, acceptance, clustering, training and odometry flags; false when f is not one.
template <class Value>
bool tuning_flag(const std::string& f, Value&& value, Options& o) {
  auto& a = o.params.appearance;
  if (f == "--threshold") o.threshold = to_double(f, value());
  else if (f == "--inlier-threshold") o.inlier_threshold = to_double(f, value());
  else if (f == "--min-inliers") o.min_inliers = to_uint(f, value());
  else if (f == "--inlier-ratio") o.inlier_ratio = to_double(f, value());
  else if (f == "--observation-noise") o.observation_noise = to_double(f, value());
  else if (f == "--noise") a.noise = to_double(f, value());
  else if (f == "--alias") a.alias_probability = to_double(f, value());
  else if (f == "--condition-shift") a.condition_shift = to_double(f, value());
  else if (f == "--appearance-scale") o.appearance_scale = to_double(f, value());
  else if (f == "--radius-bound") o.radius_bound = to_double(f, value());
  else if (f == "--clustering") o.params.scattering.mode = clustering::clustering_mode_from_string(value());
  else if (f == "--training-views") o.params.training_views = to_uint(f, value());
  else if (f == "--epochs") o.epochs = static_cast<int>(to_uint(f, value()));
  else if (f == "--odometry-noise") {
    const double k = to_double(f, value());
    if (!(k >= 0)) usage_error("--odometry-noise expects a factor >= 0");
    o.params.odometry_heading_noise *= k;
    o.params.odometry_scale_noise *= k;
  } else return false;
  return true;
}

/// Every protocol's name, label and summary (--list-protocols).
void list_protocols() {
  eval::for_each_protocol([](const auto& p) {
    std::printf("%-14s %-14s %s\n", std::string(p.name).c_str(), std::string(p.label).c_str(),
                std::string(p.summary).c_str());
  });
}

/// The protocol's properties and the predictor, checked (usage errors: exit 2).
void resolve_protocol(Options& o) {
  const auto offered = predict::predictor_names(predict::in_replay);
  if (std::find(offered.begin(), offered.end(), o.predictor) == offered.end())
    usage_error("--predictor expects " + predict::predictor_names_text(predict::in_replay) + ", got '" + o.predictor +
                "'");
  eval::with_protocol(o.protocol, [&](const auto& p) {
    o.label = std::string(p.label);
    o.session_default = p.sessions;
    o.fits_predictor = p.fits_predictor;
    o.params.protocol = p.replay_protocol;
    o.online_fields = std::is_same_v<std::remove_cvref_t<decltype(p)>, eval::OnlineProtocol>;
  });
  if (o.params.localization && o.protocol != eval::SessionsProtocol::name)
    usage_error("--localization needs --protocol sessions, got --protocol " + o.protocol);
  if (!o.fits_predictor && o.predictor != offered.front())
    usage_error("--predictor: the " + o.protocol + " protocol learns with its own model (docs/continual.md)");
  if (!o.binarize.empty()) {
    if (o.binarize != "median") usage_error("--binarize expects median, got '" + o.binarize + "'");
    if (o.objects.empty()) usage_error("--binarize needs --objects (it binarises the object descriptors)");
    if (!o.fits_predictor)
      usage_error("--binarize: the " + o.protocol + " protocol learns with its own float model (docs/continual.md)");
    if (o.predictor != offered.front())
      usage_error("--binarize runs the binary predictor (predict::BinaryKnnRegionPredictor), not --predictor " +
                  o.predictor);
  }
  o.params.mlp = eval::harness_mlp_config(o.params.seed);
  if (o.epochs >= 0) o.params.mlp.max_epochs = static_cast<std::size_t>(o.epochs);
}

/// The options of the command line; false when the program is done (--help, --list-protocols).
bool parse(const std::vector<std::string>& args, Options& o) {
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& f = args[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= args.size()) usage_error(f + " needs a value");
      return args[++i];
    };
    if (f == "--help" || f == "-h") {
      std::cout << usage_text() << replay_cli::budget_usage;
      return false;
    }
    if (f == "--list-protocols") {
      list_protocols();
      return false;
    }
    if (f == "--no-progress") o.progress = false;
    else if (f == "--localization") o.params.localization = true;
    else if (f == "--appearance-profile") o.profile = true;
    else if (replay_cli::budget_flags().count(f)) {
      const std::string v = value();
      try {
        (void)replay_cli::set_budget_flag(f, v, o.params.budget);
      } catch (const cli::Args::usage_error& e) {
        usage_error(e.what());
      }
    } else if (!main_flag(f, value, o) && !tuning_flag(f, value, o)) usage_error("unknown argument '" + f + "'");
  }
  resolve_protocol(o);
  return true;
}

// One policy's row of a "regionmem.replay/1" report: eval::policy_run_json (eval/replay_json.hpp).
using eval::policy_run_json;

nlohmann::json params_json(const Options& o, const eval::ReplayParams& p) {
  const auto& a = p.appearance;
  nlohmann::json j;
  j["protocol"] = std::string(eval::to_string(p.protocol));
  j["seed"] = p.seed;
  j["stm_size"] = p.stm_size;
  j["acceptance"] = {{"min_similarity", p.accept.min_similarity},
                     {"verification", "registration of the landmarks both views see (no pose)"},
                     {"inlier_threshold_m", p.accept.registration.inlier_threshold},
                     {"min_inliers", p.accept.registration.min_inliers},
                     {"min_inlier_ratio", p.accept.registration.min_inlier_ratio},
                     {"observation_noise_m", p.accept.observation.position_noise}};
  j["ground_truth_rule"] = {{"radius_m", p.ground_truth.match.radius},
                            {"max_heading_deg", p.ground_truth.match.max_heading_deg},
                            {"min_age_s", p.ground_truth.match.min_age_s},
                            {"max_gap_nodes", p.ground_truth.max_gap}};
  j["appearance_model"] = {{"dimension", a.dimension}, {"cell_size_m", a.cell_size},
                           {"landmarks_per_cell", a.landmarks_per_cell}, {"view_range_m", a.view_range},
                           {"field_of_view_deg", a.field_of_view_deg}, {"bearing_bins", a.bearing_bins},
                           {"alias_probability", a.alias_probability}, {"alias_templates", a.alias_templates},
                           {"condition_shift", a.condition_shift}, {"noise", a.noise}};
  j["clustering"] = {{"desired_cardinality", p.scattering.desired_cardinality},
                     {"mesh_shape_factor", p.scattering.mesh_shape_factor},
                     {"radius_upper_bound_m", p.scattering.radius_upper_bound},
                     {"mode", p.scattering.mode == clustering::ClusteringMode::dynamic_regions ? "dynamic" : "static"}};
  j["training"] = {{"views_per_node", p.training_views}, {"view_jitter_m", p.view_jitter_m},
                   {"view_jitter_deg", p.view_jitter_deg}, {"mlp_hidden", p.mlp.hidden},
                   {"mlp_max_epochs", p.mlp.max_epochs}, {"ema_alpha", p.ema_alpha},
                   {"default_model", {{"k", p.adaptive.k}, {"temperature", p.adaptive.temperature},
                                      {"prior_weight", p.adaptive.prior_weight}, {"budget", p.adaptive.budget}}}};
  j["odometry"] = {{"heading_noise_rad_per_sqrt_m", p.odometry_heading_noise}, {"scale_noise", p.odometry_scale_noise}};
  j["sessions"] = o.sessions;
  j["budget"] = replay_cli::budget_json(p.budget);
  if (p.localization) j["localization"] = true;  // absent: the later sessions add their nodes
  return j;
}

// --- Real appearance: KITTI's LiDAR objects (--objects) -------------------------------------

/// The KITTI poses and objects (eval::kitti_objects_replay): sets t to the trajectory at 1 Hz and
/// returns the objects appearance.
eval::AppearanceSource kitti_objects_source(const Options& o, io::Trajectory& t) {
  if (o.trajectory.empty())
    throw invalid_argument("--objects needs --trajectory (the KITTI poses of the objects' sequence)");
  if (io::trajectory_format_from_string(o.format) != io::TrajectoryFormat::kitti)
    throw invalid_argument("--objects needs --format kitti (the objects are frame-aligned with KITTI poses)");
  auto k = eval::kitti_objects_replay(o.trajectory, o.objects);
  t = std::move(k.trajectory);
  return std::move(k.source);
}

/// The acceptance on real objects (eval::use_objects_acceptance); each flag overrides its value.
void objects_acceptance(eval::AcceptanceRule& a, std::optional<double> threshold,
                        std::optional<double> inlier_threshold, std::optional<std::size_t> min_inliers,
                        std::optional<double> inlier_ratio) {
  eval::use_objects_acceptance(a);
  a.min_similarity = threshold.value_or(a.min_similarity);
  a.registration.inlier_threshold = inlier_threshold.value_or(a.registration.inlier_threshold);
  a.registration.min_inliers = min_inliers.value_or(a.registration.min_inliers);
  a.registration.min_inlier_ratio = inlier_ratio.value_or(a.registration.min_inlier_ratio);
}

/// The report's parameters for the objects appearance (no synthetic model).
void objects_params_json(nlohmann::json& j, const Options& o) {
  const eval::ObjectAppearanceParams op;
  const eval::ObjectPlaceDescriptor d(op.descriptor);
  j.erase("appearance_model");
  j["acceptance"].erase("observation_noise_m");
  j["acceptance"]["verification"] =
      "registration of the two scans' semantic objects (2-point RANSAC over class-consistent pairs; no pose)";
  j["acceptance"]["min_pair_separation_m"] = o.params.accept.registration.min_pair_separation;
  j["object_descriptor"] = {{"objects_file", o.objects},
                            {"class_pairs", eval::ObjectPlaceDescriptor::class_pairs},
                            {"bins", d.bins()},
                            {"bin_m", op.descriptor.bin},
                            {"max_range_m", op.descriptor.max_range},
                            {"normalisation", "L2"},
                            {"similarity", "cosine"}};
  j["training"]["views"] = "neighbouring scans at frame offsets (cyclic)";
  j["training"]["view_frame_offsets"] = op.training_offsets;
}

/// Accepted closures of every policy: a dot per query node, one row per policy above the track
/// (green: a ground-truth match, red: a false accept, drawn with a line to the wrong node).
void draw_closures(io::SvgCanvas& svg, const eval::ReplayResult& r, double scale) {
  for (std::size_t k = 0; k < r.policies.size(); ++k) {
    const Eigen::Vector2d off(0, (4.0 + 3.5 * static_cast<double>(k)) / scale);
    for (const auto& [q, c] : r.policies[k].closures) {
      const auto qi = static_cast<std::size_t>(q), ci = static_cast<std::size_t>(c);
      const bool ok = r.ground_truth.is_match(qi, ci);
      if (!ok) svg.line(r.nodes[qi].position, r.nodes[ci].position, "#d22", 0.8, 0.8);
      svg.circle(r.nodes[qi].position + off, 1.4, ok ? "#1a1" : "#d22");
    }
  }
}

// ---------------------------------------------------------------------------------------------

void write_svg(const std::string& path, const eval::ReplayResult& r) {
  Eigen::AlignedBox2d box;
  for (const auto& n : r.nodes) box.extend(n.position);
  const Eigen::Vector2d pad = Eigen::Vector2d::Constant(std::max(5.0, 0.03 * box.sizes().maxCoeff()));
  box.extend(box.min() - pad);
  box.extend(box.max() + pad);
  // Room in world units for the legend band above the map and for half an event label (centred
  // text, about 200 px) on either side, at the scale the map will be drawn with.
  const double w = 1000, margin = 30, label_px = 110;
  const double legend_px = 16.0 * static_cast<double>(3 + r.policies.size()) + 24;
  const double scale = std::min((w - 2 * margin - 2 * label_px) / std::max(1e-9, box.sizes().x()),
                                (1400 - 2 * margin - legend_px) / std::max(1e-9, box.sizes().y()));
  box.extend(box.min() - Eigen::Vector2d(label_px / scale, 0));
  box.extend(box.max() + Eigen::Vector2d(label_px / scale, legend_px / scale));
  const double h = std::max(300.0, box.sizes().y() * scale + 2 * margin);
  io::SvgCanvas svg(w, h, box, margin);
  // Trajectory per session, nodes coloured by exploration region.
  for (int s = 0; s <= r.nodes.back().session; ++s) {
    std::vector<Eigen::Vector2d> pts;
    for (const auto& n : r.nodes)
      if (n.session == s) pts.push_back(n.position);
    svg.polyline(pts, s == 0 ? "#999" : "#555", 1.0);
  }
  for (std::size_t i = 0; i < r.explored; ++i) svg.circle(r.nodes[i].position, 2.5, io::region_color(r.region_of[i]));
  // WM of the region policy (else the first policy) at the snapshot step.
  const eval::PolicyRun* shown = nullptr;
  for (const auto& p : r.policies)
    if (p.name == memory::policy_name<memory::RegionPolicy>()) shown = &p;
  if (!shown && !r.policies.empty()) shown = &r.policies.front();
  if (shown)
    for (auto id : shown->wm_at_snapshot) svg.circle(r.nodes[static_cast<std::size_t>(id)].position, 5, "none", "#000", 1.0);
  svg.cross(r.nodes[r.snapshot_step].position, 8, "#000", 2.0);
  draw_closures(svg, r, scale);
  // Events: detected (green) or missed (red) by each policy, one marker row per policy.
  for (std::size_t e = 0; e < r.ground_truth.events.size(); ++e) {
    const auto& ev = r.ground_truth.events[e];
    const auto& at = r.nodes[(ev.first + ev.last) / 2].position;
    std::string label = "E" + std::to_string(e + 1) + ":";
    for (const auto& p : r.policies) label += " " + p.name + (p.event_detected[e] ? "+" : "-");
    svg.text(at + Eigen::Vector2d(0, pad.y() * 0.5), label, 10, "#222");
    for (std::size_t k = 0; k < r.policies.size(); ++k)
      svg.circle(r.nodes[ev.first + std::min(k * 2, ev.last - ev.first)].position, 6,
                 r.policies[k].event_detected[e] ? "#2a2" : "#d22", "#000", 0.5);
  }
  std::vector<io::SvgCanvas::LegendEntry> legend{
      {r.trajectory + ": " + std::to_string(r.regions) + " regions (colours), " + r.appearance + " appearance", ""},
      {"black rings: WM of '" + (shown ? shown->name : std::string("-")) + "' at node " + std::to_string(r.snapshot_step) + " (cross)", ""},
      {"event markers: green = detected, red = missed; label: policy+ / policy-", ""},
      {"dots above the track, one row per policy (legend order, bottom up): accepted closures, green = true, red = false (line to the wrong node)", ""}};
  for (const auto& p : r.policies)
    legend.push_back({p.name + ": " + std::to_string(p.events_detected) + "/" + std::to_string(r.ground_truth.events.size()) + " events", ""});
  svg.legend(legend);
  svg.write_file(path);
}

// Mean similarity between a view and a second one `dx` metres aside and `dh` radians turned, over
// 120 poses spread over the world, two independent noise draws (as tests/test_eval_appearance.cpp).
double mean_similarity(const eval::AppearanceModel& m, double dx, double dh, std::uint32_t c2) {
  double s = 0;
  const int n = 120;
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector2d q(k * 37.1 - 2000, k * 13.3 + 500);
    const double h = k * 0.7, side = k * 1.3;
    const auto a = m.descriptor(q, h, 0, 2 * static_cast<std::uint64_t>(k) + 100);
    const auto b = m.descriptor(q + dx * Eigen::Vector2d(std::cos(side), std::sin(side)), h + dh, c2,
                                2 * static_cast<std::uint64_t>(k) + 101);
    s += eval::cosine_similarity(a, b);
  }
  return s / n;
}

void print_appearance_profile(const eval::AppearanceParams& p, std::uint64_t seed) {
  const eval::AppearanceModel m(seed, p);
  nlohmann::json j;
  j["schema"] = "regionmem.appearance_profile/1";
  j["cell_size_m"] = p.cell_size;
  j["view_range_m"] = p.view_range;
  for (double dx : {0.0, 1.0, 2.0, 5.0, 12.0, 40.0})
    j["similarity_by_distance_m"].push_back({dx, mean_similarity(m, dx, 0, 0)});
  for (double dh : {10.0, 20.0, 45.0, 90.0, 180.0})
    j["similarity_by_heading_deg"].push_back({dh, mean_similarity(m, 0, dh * std::numbers::pi / 180, 0)});
  j["similarity_other_condition"] = mean_similarity(m, 0, 0, 1);
  std::cout << j.dump(1) << "\n";
}

/// The replayed trajectory and its appearance: the KITTI objects (--objects), a trajectory file,
/// or the synthetic town; `indoor` for the indoor formats (OpenLORIS / TUM).
struct World {
  io::Trajectory t;
  eval::AppearanceSource source = eval::synthetic_appearance;
  bool indoor = false;
};

World load_world(const Options& o) {
  World w;
  if (!o.objects.empty()) {
    w.source = kitti_objects_source(o, w.t);
  } else if (o.trajectory.empty()) {
    w.t = eval::subsample(eval::synthetic_town(o.town_seed), 1.0);
  } else {
    const auto fmt = io::trajectory_format_from_string(o.format);
    w.indoor = fmt != io::TrajectoryFormat::kitti;
    w.t = io::read_trajectory_file(o.trajectory, fmt, io::one_node_per_second());
  }
  return w;
}

/// The clustering bound and the acceptance at the world's scale (indoors a quarter of the
/// outdoor metres), or the objects' acceptance; each flag overrides its value.
void scale_acceptance(Options& o, bool indoor, double scale) {
  o.params.scattering.radius_upper_bound = o.radius_bound > 0 ? o.radius_bound : (indoor ? 5.0 : 40.0);
  auto& acc = o.params.accept;
  if (!o.objects.empty()) {
    objects_acceptance(acc, o.threshold, o.inlier_threshold, o.min_inliers, o.inlier_ratio);
    return;
  }
  acc.min_similarity = o.threshold.value_or(acc.min_similarity);
  acc.registration.min_inliers = o.min_inliers.value_or(acc.registration.min_inliers);
  acc.registration.min_inlier_ratio = o.inlier_ratio.value_or(acc.registration.min_inlier_ratio);
  acc.registration.inlier_threshold = o.inlier_threshold.value_or(1.0) * scale;
  acc.registration.min_pair_separation *= scale;
  acc.observation.position_noise = o.observation_noise * scale;
}

/// The protocol's run with the chosen predictor (eval/protocols.hpp, predict/registry.hpp).
eval::OnlineResult run_protocol(Options& o, const World& w) {
  cli::ProgressBar bar(o.progress);
  const eval::ReplayProgress show = [&](std::string_view s, std::size_t d, std::size_t n) { bar(s, d, n); };
  o.online.replay = o.params;
  o.online.learn_delay = o.params.stm_size;
  eval::OnlineResult out;
  if (!o.binarize.empty()) {  // the median-binarised descriptors, the binary predictor, a Hamming search
    const eval::AppearanceSource binary = [inner = w.source](const std::vector<eval::GroundTruthNode>& nodes,
                                                            const eval::ReplayParams& prm) {
      eval::ReplayAppearance a = inner(nodes, prm);
      eval::binarize_appearance(a);
      return a;
    };
    eval::with_protocol(o.protocol, [&](const auto& protocol) {
      using Protocol = std::remove_cvref_t<decltype(protocol)>;
      if constexpr (Protocol::fits_predictor)
        out = Protocol::template run<predict::SignBitsRegionPredictor>(w.t, o.sessions, o.policies, o.online, binary,
                                                                        show);
    });
    out.replay.predictor = "binary-knn";
    return out;
  }
  predict::with_predictor<predict::in_replay>(o.predictor, [&](const auto& entry) {
    using P = typename std::remove_cvref_t<decltype(entry)>::type;
    eval::with_protocol(o.protocol, [&](const auto& protocol) {
      out = std::remove_cvref_t<decltype(protocol)>::template run<P>(w.t, o.sessions, o.policies, o.online, w.source,
                                                                     show);
    });
  });
  return out;
}

void print_table(const Options& o, const eval::OnlineResult& on) {
  const auto& r = on.replay;
  const std::size_t events = r.ground_truth.events.size();
  std::printf("%s: %zu nodes, %zu ground-truth events, WM = %zu, protocol %s (%s), %s\n", r.trajectory.c_str(),
              r.nodes.size(), events, o.params.wm_size, o.protocol.c_str(), o.label.c_str(),
              o.objects.empty() ? "synthetic appearance model, not images" : "real LiDAR objects (kitti-objects)");
  std::printf("%-19s %9s %9s %8s %7s %6s %8s %17s %6s %8s %11s %9s\n", "policy", "detected", "wm_hit", "correct",
              "share", "false", ">15m", "loads mean/p95/max", "top1", "mean_wm", "compared", "us_p50");
  for (const auto& p : r.policies)
    std::printf("%-19s %5zu/%-3zu %5zu/%-3zu %8zu %7s %6zu %8zu %7.2f/%4.0f/%4zu %6s %8.1f %11zu %9.1f\n", p.name.c_str(),
                p.events_detected, events, p.wm_hit_events, events, p.correct_closures,
                p.closure_share_of_unbounded < 0 ? "-" : std::to_string(p.closure_share_of_unbounded).substr(0, 5).c_str(),
                p.false_accepts, p.false_accepts_beyond_15m, p.retrieved_per_step, p.loads_p95, p.loads_max,
                p.predictor_top1 < 0 ? "-" : std::to_string(p.predictor_top1).substr(0, 4).c_str(), p.mean_wm_size,
                p.candidates_compared, p.us_per_step_p50);
  if (o.params.localization)
    for (const auto& p : r.policies)
      std::printf("localization mode, %s: %zu nodes added by the later sessions\n", p.name.c_str(), p.nodes_added);
  const std::string predictor = !o.online_fields ? r.predictor : std::string(eval::OnlineProtocol::predictor);
  std::printf("regions %zu, training %zu samples in %.2f s, predictor %s (%zu samples kept), top-1 %.2f\n",
              r.regions, r.training_samples, r.training_seconds, predictor.c_str(), r.model_samples,
              r.exploration_top1);
  for (const auto& c : on.cost)
    std::printf("online %-9s top-1 %.2f (%zu nodes), add %.1f us, refresh p50 %.0f us p99 %.0f us, add_keyframe p50 %.0f us, %zu samples, %zu bytes\n",
                c.policy.c_str(), c.top1, c.top1_nodes, c.add_us_mean, c.refresh_us_p50, c.refresh_us_p99, c.add_keyframe_us_p50,
                c.stored_samples, c.model_bytes);
}

void write_report(const Options& o, const eval::OnlineResult& on) {
  nlohmann::json j = eval::replay_result_json(on.replay, o.params.wm_size);
  j["protocol_sample"] = o.label;
  j["parameters"] = params_json(o, o.params);
  if (!o.objects.empty()) objects_params_json(j["parameters"], o);
  if (!o.binarize.empty())
    j["parameters"]["object_descriptor"]["binarised"] = {
        {"rule", "bit i set when bin i > the descriptor's lower median"},
        {"predictor", "binary-knn: per-region k nearest by Hamming distance within the budget"},
        {"similarity", "1 - 2 h / bits (the cosine of the +-1 encodings)"}};
  if (o.online_fields) eval::add_online_json(j, on, o.online);
  if (o.params.localization)
    for (const auto& p : on.replay.policies) j["policies"][p.name]["nodes_added"] = p.nodes_added;
  io::write_json_file(o.report, j);
}

int run(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  if (std::find(args.begin(), args.end(), "--gardens-point") != args.end())
    return replay_cli::run_gardens_point(argc, argv);
  Options o;
  if (!parse(args, o)) return 0;
  const World w = load_world(o);
  // Scale of the world: outdoor drives (KITTI, the town) vs indoor walks (OpenLORIS / TUM).
  const double scale = o.appearance_scale > 0 ? o.appearance_scale : (w.indoor ? 0.25 : 1.0);
  o.params.appearance = o.params.appearance.scaled(scale);
  if (o.profile) {
    print_appearance_profile(o.params.appearance, o.params.seed);
    return 0;
  }
  scale_acceptance(o, w.indoor, scale);
  o.sessions = eval::protocol_sessions(o.sessions, w.t, o.session_default);
  const eval::OnlineResult on = run_protocol(o, w);
  print_table(o, on);
  if (!o.report.empty()) write_report(o, on);
  if (!o.svg.empty()) write_svg(o.svg, on.replay);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return cli::run("regionmem-replay", usage_text().c_str(), [&] { return run(argc, argv); });
}
