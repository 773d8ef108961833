// SPDX-License-Identifier: BSD-3-Clause
// regionmem-mrpt-picture: several regionmem-mrpt-graphslam runs of one log, compared. Reads each
// run's report (--out) and map (--map), takes the run whose policy is "unbounded" as the
// reference, prints one table (closures, recall against the reference, cost per keyframe) and
// draws the optimised maps side by side (map_picture.hpp) as SVG and PNG: scan cells, trajectory,
// accepted closures, and the reference closures each bounded run missed, marked in magenta.
//
// Recall = the reference closures that the run also accepted, "the same pair" = both ends within
// the report's pair_tolerance_keyframes (the host's definition, docs/hosts.md).
//
// Usage: regionmem-mrpt-picture --reports A.json,B.json,... --maps A.map.json,B.map.json,...
//          [--svg OUT.svg] [--png OUT.png] [--title TEXT] [--footer TEXT] [--panel-px 620]
// Output: the table on stdout. Exit status 1 with one line on stderr for bad input.
#include <array>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "map_picture.hpp"
#include "policy_style.hpp"

using Json = nlohmann::json;

namespace {

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  for (std::string part; std::getline(in, part, ',');)
    if (!part.empty()) out.push_back(part);
  return out;
}

Json read_json(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error("cannot open '" + path + "'");
  try {
    return Json::parse(f);
  } catch (const Json::exception& e) {
    throw std::runtime_error("'" + path + "' is not JSON: " + e.what());
  }
}

struct Run {
  std::string report_path;
  Json report;
  mrpt_host::MapRun map;
  std::vector<std::array<long, 2>> closures;
};

Run load(const std::string& report_path, const std::string& map_path) {
  Run r;
  r.report_path = report_path;
  r.report = read_json(report_path);
  const Json m = read_json(map_path);
  try {
    if (m.at("schema") != "regionmem.mrpt_map/1")
      throw std::runtime_error("'" + map_path + "' is not a regionmem.mrpt_map/1 file");
    const auto& cells = m.at("cells");
    const auto& traj = m.at("trajectory");
    if (cells.size() % 2 || traj.size() % 2) throw std::runtime_error("'" + map_path + "': odd number of coordinates");
    r.map.cell_m = m.at("cell_m").get<double>();
    for (std::size_t i = 0; i < cells.size(); i += 2)
      r.map.cells.push_back({cells[i].get<long>(), cells[i + 1].get<long>()});
    for (std::size_t i = 0; i < traj.size(); i += 2)
      r.map.trajectory.push_back({traj[i].get<double>(), traj[i + 1].get<double>()});
    if (r.map.trajectory.size() != r.report.at("keyframes").get<std::size_t>())
      throw std::runtime_error("'" + map_path + "' has " + std::to_string(r.map.trajectory.size()) +
                               " keyframes, its report '" + report_path + "' " + r.report.at("keyframes").dump());
    for (const auto& c : r.report.at("closures")) r.closures.push_back({c.at(0).get<long>(), c.at(1).get<long>()});
  } catch (const Json::exception& e) {
    throw std::runtime_error("'" + report_path + "' / '" + map_path + "': " + e.what());
  }
  r.map.closures = r.closures;
  const std::string policy = r.report.at("policy").get<std::string>();
  r.map.colour = mrpt_host::policy_colour(policy);
  r.map.title = mrpt_host::policy_title(policy) +
                (r.report.at("capacity").is_null() ? "" : ", N = " + r.report.at("capacity").dump());
  return r;
}

bool same_pair(const std::array<long, 2>& x, const std::array<long, 2>& y, long tol) {
  return std::abs(x[0] - y[0]) <= tol && std::abs(x[1] - y[1]) <= tol;
}

std::string fixed(double v, int digits) {
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", digits, v);
  return b;
}

std::string pad(std::string s, std::size_t w) {
  // Width in characters: count UTF-8 lead bytes only.
  std::size_t n = 0;
  for (unsigned char c : s) n += (c & 0xC0) != 0x80;
  if (n < w) s.append(w - n, ' ');
  return s;
}

constexpr const char* usage_text =
    "regionmem-mrpt-picture --reports A.json,B.json,... --maps A.map.json,B.map.json,...\n"
    "  [--svg OUT.svg] [--png OUT.png] [--title TEXT] [--footer TEXT] [--panel-px 620]\n"
    "  compares regionmem-mrpt-graphslam runs of one log (one of them --policy unbounded): table on stdout,\n"
    "  the optimised maps side by side as SVG / PNG";

/// The unbounded run among `runs` (the reference), after checking that every run maps the same log.
const Run& reference_run(const std::vector<Run>& runs) {
  const Run* ref = nullptr;
  for (const auto& r : runs)
    if (r.report.at("policy") == regionmem::memory::policy_name<regionmem::memory::UnboundedPolicy>()) {
      if (ref) throw std::runtime_error("two unbounded runs: '" + ref->report_path + "' and '" + r.report_path + "'");
      ref = &r;
    }
  if (!ref) throw std::runtime_error("no run with --policy unbounded among --reports (it is the reference)");
  for (const auto& r : runs)
    if (r.report.at("keyframes") != ref->report.at("keyframes") || r.report.at("rawlog") != ref->report.at("rawlog"))
      throw std::runtime_error("'" + r.report_path + "' is not a run of the same log as '" + ref->report_path + "'");
  return *ref;
}

/// The table's columns: name and width.
const std::vector<std::pair<std::string, std::size_t>>& table_columns() {
  static const std::vector<std::pair<std::string, std::size_t>> cols{{"policy", 12},
                                                                     {"N", 4},
                                                                     {"closures", 9},
                                                                     {"recall vs unbounded", 21},
                                                                     {"also in unbounded", 18},
                                                                     {"max WM", 7},
                                                                     {"regionmem µs", 13},
                                                                     {"ranking µs", 11},
                                                                     {"candidates", 11},
                                                                     {"ICP verify µs", 14},
                                                                     {"optimise µs", 12},
                                                                     {"wall s", 6}};
  return cols;
}

/// Run r against the reference: its missed closures and caption (in r.map), and its table row.
std::vector<std::string> compare_row(Run& r, const Run& ref, long tol) {
  const Json& j = r.report;
  const bool is_ref = &r == &ref;
  const std::size_t n_ref = ref.closures.size();
  std::size_t recalled = 0, agreed = 0;
  for (const auto& c : ref.closures) {
    bool f = false;
    for (const auto& d : r.closures) f = f || same_pair(d, c, tol);
    recalled += f;
    if (!f) r.map.missed.push_back(c);
  }
  for (const auto& d : r.closures) {
    bool f = false;
    for (const auto& c : ref.closures) f = f || same_pair(d, c, tol);
    agreed += f;
  }
  const double recall = n_ref ? 100.0 * static_cast<double>(recalled) / static_cast<double>(n_ref) : 0.0;
  const std::string recall_text =
      std::to_string(recalled) + "/" + std::to_string(n_ref) + " = " + fixed(recall, 1) + " %";
  if (is_ref)
    r.map.caption = {std::to_string(n_ref) + " closures: the reference", "every node older than the STM is a candidate",
                     "max WM " + j.at("max_wm").dump() + " nodes"};
  else
    r.map.caption = {"recall " + recall_text,
                     std::to_string(r.closures.size()) + " closures, " + std::to_string(agreed) + " also in unbounded",
                     std::to_string(n_ref - recalled) + " of unbounded's missed (magenta)"};
  const Json& cost = j.at("cost_us_per_keyframe");
  return {j.at("policy").get<std::string>(),
          j.at("capacity").is_null() ? "—" : j.at("capacity").dump(),
          std::to_string(r.closures.size()),
          is_ref ? "—" : recall_text,
          is_ref ? "—" : std::to_string(agreed),
          j.at("max_wm").dump(),
          fixed(cost.at("regionmem").get<double>(), 0),
          fixed(cost.at("ranking").get<double>(), 0),
          fixed(cost.at("candidates_compared").get<double>(), 1),
          fixed(cost.at("icp_verify").get<double>(), 0),
          fixed(cost.at("optimise").get<double>(), 0),
          fixed(j.at("wall_s").get<double>(), 1)};
}

/// Prints the comparison table (and fills every run's missed closures and caption).
void print_table(std::vector<Run>& runs, const Run& ref, long tol) {
  std::cout << ref.report.at("rawlog").get<std::string>() << ": " << ref.report.at("scans").get<std::size_t>()
            << " scans, " << ref.report.at("keyframes").get<std::size_t>()
            << " keyframes; loop search over the working memory only\n\n";
  const auto& cols = table_columns();
  std::string header, rule;
  for (const auto& [name, w] : cols) {
    header += pad(name, w) + " ";
    rule += std::string(w, '-') + " ";
  }
  std::cout << header << "\n" << rule << "\n";
  for (auto& r : runs) {
    const auto cells = compare_row(r, ref, tol);
    for (std::size_t i = 0; i < cells.size(); ++i) std::cout << pad(cells[i], cols[i].second) << " ";
    std::cout << "\n";
  }
  std::cout << "\nrecall = unbounded memory's closures the run also accepted (both ends within " << tol
            << " keyframes); cost columns: mean per keyframe (µs); candidates = descriptor comparisons per keyframe\n";
}

/// The maps side by side, as --svg and / or --png ask.
void write_pictures(const cli::Args& args, const std::vector<Run>& runs, std::size_t keyframes, long long panel_px) {
  std::vector<mrpt_host::MapRun> panels;
  for (const auto& r : runs) panels.push_back(r.map);
  const std::vector<std::string> heading{
      args.get("--title", "regionmem: the same log mapped with three working-memory policies"),
      std::to_string(keyframes) +
          " keyframes; the loop search sees only the working memory; optimised maps at one scale",
      "recall = unbounded memory's closures the run also found"};
  const std::vector<mrpt_host::LegendItem> legend{
      {mrpt_host::LegendItem::Swatch::squares, mrpt_host::cell_colour, "scan points (10 cm cells)"},
      {mrpt_host::LegendItem::Swatch::line, mrpt_host::trajectory_colour, "trajectory"},
      {mrpt_host::LegendItem::Swatch::line, "#555555", "accepted closures (run's colour)"},
      {mrpt_host::LegendItem::Swatch::missed, mrpt_host::missed_colour, "unbounded's closures this run missed"}};
  const auto figure =
      mrpt_host::side_by_side(panels, heading, legend, args.get("--footer"), static_cast<int>(panel_px));
  if (args.has("--svg")) {
    std::ofstream f(args.get("--svg"));
    if (!(f << mrpt_host::to_svg(figure))) throw std::runtime_error("cannot write '" + args.get("--svg") + "'");
  }
  if (args.has("--png")) mrpt_host::write_png(args.get("--png"), mrpt_host::to_raster(figure));
}

int body(int argc, char** argv) {
  const cli::Args args(argc, argv, {"--reports", "--maps", "--svg", "--png", "--title", "--footer", "--panel-px"});
  if (args.help()) {
    std::cout << "usage: " << usage_text << "\n";
    return 0;
  }
  const auto reports = split(args.required("--reports")), maps = split(args.required("--maps"));
  if (reports.size() != maps.size())
    throw cli::Args::usage_error("--reports lists " + std::to_string(reports.size()) + " files, --maps " +
                                 std::to_string(maps.size()));
  const long long panel_px = args.integer("--panel-px", 620);
  if (panel_px < 100 || panel_px > 4000) throw cli::Args::usage_error("--panel-px must be in [100, 4000]");
  std::vector<Run> runs;
  for (std::size_t i = 0; i < reports.size(); ++i) runs.push_back(load(reports[i], maps[i]));
  const Run& ref = reference_run(runs);
  const long tol = ref.report.at("parameters").at("pair_tolerance_keyframes").get<long>();
  print_table(runs, ref, tol);
  if (args.has("--svg") || args.has("--png"))
    write_pictures(args, runs, ref.report.at("keyframes").get<std::size_t>(), panel_px);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return cli::run("regionmem-mrpt-picture", usage_text, [&] { return body(argc, argv); });
}
