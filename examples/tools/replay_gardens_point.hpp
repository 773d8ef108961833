// SPDX-License-Identifier: BSD-3-Clause
// regionmem-replay --gardens-point D --session day_right|night_right --protocol sessions: the
// GardensPoint relocalisation replay on real image embeddings (eval/gardens_point_replay.hpp,
// docs/evaluation.md "Real appearance"). Included by replay.cpp after its helpers (usage_error,
// to_uint, to_double, split_list, ProgressBar, policy_run_json), inside its anonymous namespace.

constexpr const char* gardens_point_usage =
    "usage: regionmem-replay --gardens-point DIR --session day_right|night_right [--protocol sessions]\n"
    "                        [--map day_left] [--wm-size 20] [--policies rtabmap,proximity,region,unbounded]\n"
    "                        [--seed S] [--threshold 0.80] [--match-window 2] [--metres-per-unit 100]\n"
    "                        [--epochs E] [--predictor mlp|default] [--report OUT.json] [--svg OUT.svg] [--no-progress]\n"
    "                        [--localization (the walk adds no node: RegionMemory::localize per image)]\n"
    "--predictor default (the default): the shipped default model (predict/adaptive.hpp: per-region nearest\n"
    "neighbours within a fixed budget of 1024 samples, adapting to the walk's condition without labels);\n"
    "--predictor mlp: the paper's head.\n"
    "DIR holds embeddings/WALK.txt and gp_pos.csv (../shared/data/gardens_point).\n"
    "Acceptance is the cosine similarity alone: these images have no geometry to verify.\n";

void write_gardens_point_svg(const std::string& path, const eval::GardensPointResult& r) {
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
  io::SvgCanvas svg(wpx, hpx, world, margin);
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

int run_gardens_point(const std::vector<std::string>& args) {
  std::string dir, session, map_walk = "day_left", report, svg, protocol = "sessions", predictor = "default";
  std::vector<std::string> policies = eval::default_gardens_point_policies();
  eval::GardensPointParams prm;
  bool progress = true;
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& f = args[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= args.size()) usage_error(f + " needs a value");
      return args[++i];
    };
    if (f == "--help" || f == "-h") {
      std::cout << gardens_point_usage << budget_usage;
      return 0;
    } else if (f == "--gardens-point") dir = value();
    else if (f == "--session") session = value();
    else if (f == "--map") map_walk = value();
    else if (f == "--protocol") protocol = value();
    else if (f == "--wm-size") prm.wm_size = to_uint(f, value());
    else if (f == "--policies") policies = split_list(value());
    else if (f == "--seed") prm.seed = to_uint(f, value());
    else if (f == "--threshold") prm.similarity_threshold = to_double(f, value());
    else if (f == "--match-window") prm.match_window = to_uint(f, value());
    else if (f == "--metres-per-unit") prm.metres_per_unit = to_double(f, value());
    else if (f == "--epochs") prm.mlp.max_epochs = to_uint(f, value());
    else if (f == "--predictor") predictor = value();
    else if (f == "--report") report = value();
    else if (f == "--svg") svg = value();
    else if (f == "--no-progress") progress = false;
    else if (f == "--localization") prm.localization = true;
    else if (budget_flag(f, value, prm.budget)) {
    } else usage_error("--gardens-point: unknown or unsupported argument '" + f + "'\n" + gardens_point_usage);
  }
  if (protocol != "sessions") usage_error("--gardens-point supports --protocol sessions only, got '" + protocol + "'");
  if (predictor != "mlp" && predictor != "default")
    usage_error("--predictor expects mlp or default, got '" + predictor + "'");
  if (session.empty()) usage_error("--gardens-point needs --session (day_right or night_right)");
  if (session == map_walk) usage_error("--session must be another walk than the map (" + map_walk + ")");
  const io::DescriptorSet map = io::read_descriptor_file(dir + "/embeddings/" + map_walk + ".txt");
  const io::DescriptorSet walk = io::read_descriptor_file(dir + "/embeddings/" + session + ".txt", map.dimension());
  const std::vector<Eigen::Vector2d> route = io::read_position_file(dir + "/gp_pos.csv");

  ProgressBar bar(progress);
  const eval::ReplayProgress show = [&](std::string_view s, std::size_t d, std::size_t n) { bar(s, d, n); };
  const auto r =
      predictor == "mlp"
          ? eval::replay_gardens_point<predict::MlpRegionPredictor>(map.descriptors, walk.descriptors, route, session,
                                                                     policies, prm, show)
          : eval::replay_gardens_point(map.descriptors, walk.descriptors, route, session, policies, prm, show);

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

  if (!report.empty()) {
    nlohmann::json j = eval::gardens_point_result_json(r, prm, map_walk, session, predictor == "mlp");
    j["parameters"]["budget"] = budget_json(prm.budget);
    io::write_json_file(report, j);
  }
  if (!svg.empty()) write_gardens_point_svg(svg, r);
  return 0;
}
