// SPDX-License-Identifier: BSD-3-Clause
// regionmem's Python bindings: what the replay translation units (replay_py.cpp,
// replay_more_py.cpp) share: the progress callback, regionmem-replay's outdoor parameters, the
// session defaults and the report as a dict. Binding glue only; the replays are eval/*.hpp's.
#pragma once

#include <pybind11/pybind11.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "regionmem/eval/protocols.hpp"
#include "regionmem/eval/replay.hpp"
#include "regionmem/predict/registry.hpp"
#include "regionmem/io/trajectory.hpp"
#include "regionmem/memory/policies.hpp"

namespace regionmem_py {

namespace py = pybind11;
namespace rm = regionmem;

/// progress(stage, done, total) from Python; an exception it raises (or Ctrl-C) stops the replay.
inline rm::eval::ReplayProgress replay_progress(const py::object& progress) {
  if (progress.is_none()) return [](std::string_view, std::size_t, std::size_t) {
    if (PyErr_CheckSignals() != 0) throw py::error_already_set();
  };
  return [progress](std::string_view stage, std::size_t done, std::size_t total) {
    progress(std::string(stage), done, total);
    if (PyErr_CheckSignals() != 0) throw py::error_already_set();
  };
}

/// The parameters every replay binding takes as keywords (memory sizes, seed, the MLP's harness
/// config and epochs, training views, the clustering radius bound), as regionmem-replay sets them.
inline rm::eval::ReplayParams base_replay_params(std::size_t wm_size, std::size_t stm_size, std::uint64_t seed,
                                                 std::optional<std::size_t> epochs, std::size_t training_views,
                                                 double radius_upper_bound) {
  rm::eval::ReplayParams p;
  p.wm_size = wm_size;
  p.stm_size = stm_size;
  p.seed = seed;
  p.training_views = training_views;
  p.mlp = rm::eval::harness_mlp_config(seed);
  if (epochs) p.mlp.max_epochs = *epochs;
  p.scattering.radius_upper_bound = radius_upper_bound;
  return p;
}

/// regionmem-replay's parameters for an outdoor trajectory with the synthetic appearance at
/// `scale` (examples/tools/replay.cpp): appearance, clustering radius bound, verification lengths.
inline rm::eval::ReplayParams synthetic_replay_params(std::size_t wm_size, std::size_t stm_size, std::uint64_t seed,
                                                      std::optional<std::size_t> epochs, std::size_t training_views,
                                                      double observation_noise, double scale,
                                                      double radius_upper_bound) {
  rm::eval::ReplayParams p = base_replay_params(wm_size, stm_size, seed, epochs, training_views, radius_upper_bound);
  p.appearance = p.appearance.scaled(scale);
  p.accept.registration.inlier_threshold = 1.0 * scale;
  p.accept.registration.min_pair_separation *= scale;
  p.accept.observation.position_noise = observation_noise * scale;
  return p;
}

/// The replays' load budget and control settings (eval::ReplayBudget; regionmem-replay's
/// --max-loads, --region-order, --control-seed, --raised-retrieved, --raised-local-retrieved,
/// --load-delay). invalid_argument (ValueError) for an unknown region order.
inline rm::eval::ReplayBudget replay_budget(std::size_t max_loads, const std::string& region_order,
                                            std::uint64_t control_seed, std::size_t raised_retrieved,
                                            std::size_t raised_local_retrieved, std::size_t load_delay) {
  rm::eval::ReplayBudget b;
  b.max_loads = max_loads;
  b.region_order = rm::memory::region_order_from_string(region_order);
  b.control_seed = control_seed;
  b.raised_retrieved = raised_retrieved;
  b.raised_local_retrieved = raised_local_retrieved;
  b.load_delay = load_delay;
  return b;
}
/// ReplayBudget's defaults, as the keywords' defaults.
inline const rm::eval::ReplayBudget default_budget{};
inline std::string default_region_order_name() { return std::string(rm::memory::to_string(default_budget.region_order)); }

/// The docstring paragraph of the budget keywords.
inline constexpr const char* budget_doc =
    " Budget (regionmem-replay's flags): max_loads = the step's LTM load budget of every row (0 = uncapped, the "
    "paper's setting); region_order = the region, random and oracle-region rows' order in a region "
    "(region_orders); control_seed = the random rows' seed; raised_retrieved, raised_local_retrieved = "
    "rtabmap-raised's MaxRetrieved and MaxLocalRetrieved; load_delay = asynchronous loads delayed by that many "
    "steps (0 = synchronous). policies: replay_policies (the memory policies, then the control rows "
    "region-oldest-first, random, random-uncapped, oracle-region (an ORACLE), rtabmap-raised). Every policy "
    "row of the report carries loads_per_step {mean, p95, max}, loads_total and max_loads.";

/// The name of the predictor the replays train by default (the registry's first in_replay entry).
inline std::string default_replay_predictor() { return rm::predict::predictor_names(rm::predict::in_replay).front(); }

/// f(entry) for the replay predictor named `name` (predict/registry.hpp, in_replay);
/// invalid_argument (ValueError) naming the offered ones for another name.
template <class F>
void with_replay_predictor(const char* what, const std::string& name, F&& f) {
  const auto offered = rm::predict::predictor_names(rm::predict::in_replay);
  if (std::find(offered.begin(), offered.end(), name) == offered.end())
    throw rm::invalid_argument(std::string(what) + ": predictor must be " +
                               rm::predict::predictor_names_text(rm::predict::in_replay) + ", got '" + name + "'");
  rm::predict::with_predictor<rm::predict::in_replay>(name, std::forward<F>(f));
}

inline py::object json_to_python(const nlohmann::json& j) {
  return py::module_::import("json").attr("loads")(j.dump());
}

}  // namespace regionmem_py
