// SPDX-License-Identifier: BSD-3-Clause
// regionmem-replay's load-budget flags (eval::ReplayBudget), shared by its trajectory and
// GardensPoint modes: the usage text, the flag names, their parsing (cli::Args or a flag at a
// time) and the report's "budget" parameters.
#pragma once

#include <cstddef>
#include <set>
#include <string>

#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "regionmem/eval/replay.hpp"

namespace replay_cli {

namespace rm = regionmem;

inline constexpr const char* budget_usage =
    "  budget: [--max-loads K (LTM loads per step, every mode; 0 = uncapped, the paper's setting)]\n"
    "          [--region-order oldest-first|spread|linked (region, random, oracle-region rows)] [--control-seed S]\n"
    "          [--raised-retrieved 7 --raised-local-retrieved 6 (rtabmap-raised: MaxRetrieved, MaxLocalRetrieved)]\n"
    "          [--load-delay D (asynchronous loads, each a candidate D steps after a synchronous one; 0 = synchronous)]\n"
    "          [--rehearsal-weight-to previous|new (rows with rehearsal, moving robot: previous = RTAB-Map's\n"
    "          Memory::rehearsalMerge at fa31aff, the default; new = an older Memory::rehearsal's\n"
    "          'increase only weight of the new one')]\n"
    "  control rows for --policies: region-oldest-first (the paper's order), random (seeded random region\n"
    "          scores, EMA-smoothed, same budget), random-uncapped, oracle-region (ORACLE: the true region first;\n"
    "          a ceiling, never a result), rtabmap-raised (RTAB-Map with the raised counts, no other budget)\n";

/// The budget flags (each takes a value).
inline const std::set<std::string>& budget_flags() {
  static const std::set<std::string> flags{"--max-loads", "--region-order", "--control-seed", "--raised-retrieved",
                                           "--raised-local-retrieved", "--load-delay", "--rehearsal-weight-to"};
  return flags;
}

/// Non-negative integer `v` of `flag`; cli::Args::usage_error otherwise.
inline unsigned long long to_count(const std::string& flag, const std::string& v) {
  std::size_t pos = 0;
  unsigned long long d = 0;
  try {
    if (v.empty() || v[0] == '-') throw std::invalid_argument(v);
    d = std::stoull(v, &pos);
  } catch (const std::exception&) {
    pos = 0;
  }
  if (pos == 0 || pos != v.size())
    throw cli::Args::usage_error(flag + " expects a non-negative integer, got '" + v + "'");
  return d;
}

/// Sets the budget flag f to v in b; false when f is not one.
inline bool set_budget_flag(const std::string& f, const std::string& v, rm::eval::ReplayBudget& b) {
  if (f == "--max-loads") b.max_loads = to_count(f, v);
  else if (f == "--region-order") b.region_order = rm::memory::region_order_from_string(v);
  else if (f == "--control-seed") b.control_seed = to_count(f, v);
  else if (f == "--raised-retrieved") b.raised_retrieved = to_count(f, v);
  else if (f == "--raised-local-retrieved") b.raised_local_retrieved = to_count(f, v);
  else if (f == "--load-delay") b.load_delay = to_count(f, v);
  else if (f == "--rehearsal-weight-to") {
    if (v != "new" && v != "previous")
      throw cli::Args::usage_error("--rehearsal-weight-to expects new or previous, got '" + v + "'");
    b.rehearsal_weight_to_previous = v == "previous";
  } else return false;
  return true;
}

/// Every budget flag `a` holds, into b.
inline void budget_from_args(const cli::Args& a, rm::eval::ReplayBudget& b) {
  for (const auto& f : budget_flags())
    if (a.has(f)) (void)set_budget_flag(f, a.get(f), b);
}

/// The report's "budget" parameters.
inline nlohmann::json budget_json(const rm::eval::ReplayBudget& b) {
  nlohmann::json j{
      {"max_loads", b.max_loads},
      {"uncapped", b.max_loads == 0},
      {"region_order", std::string(rm::memory::to_string(b.region_order))},
      {"control_seed", b.control_seed},
      {"rtabmap_raised", {{"max_retrieved", b.raised_retrieved}, {"max_local_retrieved", b.raised_local_retrieved}}}};
  if (b.load_delay != 0) j["load_delay"] = b.load_delay;  // absent: synchronous loads
  if (!b.rehearsal_weight_to_previous) j["rehearsal_weight_to"] = "new";  // absent: previous
  return j;
}

}  // namespace replay_cli
