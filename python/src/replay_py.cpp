// SPDX-License-Identifier: BSD-3-Clause
// regionmem's Python bindings, second translation unit: the replay harness (eval/replay.hpp) with
// the synthetic appearance or KITTI's LiDAR objects (eval/object_appearance.hpp), its report as a
// dict (eval/replay_json.hpp, the writer regionmem-replay uses). Its own TU so that the parts of
// the module compile in parallel; the two replay instantiations (default model, MLP) live here
// only, both appearances go through them.
#include <pybind11/functional.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdint>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include "regionmem/eval/object_appearance.hpp"
#include "regionmem/eval/protocols.hpp"
#include "regionmem/eval/replay.hpp"
#include "regionmem/eval/replay_json.hpp"
#include "regionmem/io/trajectory.hpp"
#include "replay_common.hpp"

namespace py = pybind11;
namespace rm = regionmem;
using namespace regionmem_py;

namespace {

/// The offline protocol named `protocol` (eval/protocols.hpp; replay_online() runs the online
/// one) with the replay predictor named `predictor`: the regionmem.replay/1 report as a dict.
py::object run_replay(const rm::io::Trajectory& t, const std::vector<int>& sessions,
                      const std::vector<std::string>& policies, const std::string& protocol, rm::eval::ReplayParams p,
                      const rm::eval::AppearanceSource& source, const std::string& predictor,
                      const py::object& progress) {
  p.protocol = rm::eval::replay_protocol_from_string(protocol);  // invalid_argument for online / unknown
  rm::eval::OnlineParams op;
  op.replay = p;
  nlohmann::json j;
  with_replay_predictor("replay", predictor, [&](const auto& entry) {
    using P = typename std::remove_cvref_t<decltype(entry)>::type;
    rm::eval::with_protocol(protocol, [&](const auto& proto) {
      using Protocol = std::remove_cvref_t<decltype(proto)>;
      if constexpr (Protocol::fits_predictor) {
        const auto s = rm::eval::protocol_sessions(sessions, t, Protocol::sessions);
        const auto r = Protocol::template run<P>(t, s, policies, op, source, replay_progress(progress));
        j = rm::eval::replay_result_json(r.replay, p.wm_size);
        j["protocol_sample"] = Protocol::label;
      }
    });
  });
  return json_to_python(j);
}

}  // namespace

void bind_replay(py::module_& m) {
  m.def(
      "replay",
      [](const rm::io::Trajectory& t, const std::vector<int>& sessions, const std::vector<std::string>& policies,
         const std::string& protocol, std::size_t wm_size, std::size_t stm_size, std::uint64_t seed,
         std::optional<std::size_t> epochs, std::size_t training_views, double observation_noise, double scale,
         double radius_upper_bound, const std::string& predictor, std::size_t max_loads,
         const std::string& region_order, std::uint64_t control_seed, std::size_t raised_retrieved,
         std::size_t raised_local_retrieved, std::size_t load_delay, const py::object& progress) {
        auto p = synthetic_replay_params(wm_size, stm_size, seed, epochs, training_views, observation_noise, scale,
                                         radius_upper_bound);
        p.budget = replay_budget(max_loads, region_order, control_seed, raised_retrieved, raised_local_retrieved,
                                 load_delay);
        return run_replay(t, sessions, policies, protocol, p, rm::eval::synthetic_appearance, predictor, progress);
      },
      py::arg("trajectory"), py::arg("sessions") = std::vector<int>{},
      py::arg("policies") = rm::eval::default_replay_policies(), py::kw_only(),
      py::arg("protocol") = std::string(rm::eval::PaperProtocol::name), py::arg("wm_size") = 50, py::arg("stm_size") = 10, py::arg("seed") = 1,
      py::arg("epochs") = py::none(), py::arg("training_views") = 4, py::arg("observation_noise") = 0.3,
      py::arg("scale") = 1.0, py::arg("radius_upper_bound") = 40.0, py::arg("predictor") = default_replay_predictor(),
      py::arg("max_loads") = default_budget.max_loads,
      py::arg("region_order") = default_region_order_name(), py::arg("control_seed") = default_budget.control_seed,
      py::arg("raised_retrieved") = default_budget.raised_retrieved,
      py::arg("raised_local_retrieved") = default_budget.raised_local_retrieved,
      py::arg("load_delay") = default_budget.load_delay, py::arg("progress") = py::none(),
      (std::string("The replay harness (regionmem-replay's defaults for an outdoor trajectory, synthetic appearance): "
                   "returns the regionmem.replay/1 report as a dict. "
                   "protocol: one of protocols but online (replay_online() runs it). predictor: one of replay_predictors "
                   "(the first is the default; epochs applies to the MLP). progress(stage, done, total) "
                   "is called as it goes; an exception it raises (or Ctrl-C) stops the replay.") +
       budget_doc)
          .c_str());

  m.def(
      "replay_kitti_objects",
      [](const std::string& poses, const std::string& objects, const std::vector<std::string>& policies,
         const std::string& protocol, std::size_t wm_size, std::size_t stm_size, std::uint64_t seed,
         std::optional<std::size_t> epochs, std::size_t training_views, double radius_upper_bound,
         const std::string& predictor, std::size_t max_loads, const std::string& region_order,
         std::uint64_t control_seed, std::size_t raised_retrieved, std::size_t raised_local_retrieved,
         std::size_t load_delay, const py::object& progress) {
        rm::eval::ReplayParams p = base_replay_params(wm_size, stm_size, seed, epochs, training_views, radius_upper_bound);
        p.budget = replay_budget(max_loads, region_order, control_seed, raised_retrieved, raised_local_retrieved,
                                 load_delay);
        (void)rm::eval::replay_protocol_from_string(protocol);  // before the files are read
        rm::eval::use_objects_acceptance(p.accept);
        const auto k = rm::eval::kitti_objects_replay(poses, objects);
        return run_replay(k.trajectory, {}, policies, protocol, p, k.source, predictor, progress);
      },
      py::arg("poses"), py::arg("objects"),
      py::arg("policies") = rm::eval::default_replay_policies(), py::kw_only(),
      py::arg("protocol") = std::string(rm::eval::PaperProtocol::name), py::arg("wm_size") = 50, py::arg("stm_size") = 10, py::arg("seed") = 1,
      py::arg("epochs") = py::none(), py::arg("training_views") = 4, py::arg("radius_upper_bound") = 40.0,
      py::arg("predictor") = default_replay_predictor(), py::arg("max_loads") = default_budget.max_loads,
      py::arg("region_order") = default_region_order_name(), py::arg("control_seed") = default_budget.control_seed,
      py::arg("raised_retrieved") = default_budget.raised_retrieved,
      py::arg("raised_local_retrieved") = default_budget.raised_local_retrieved,
      py::arg("load_delay") = default_budget.load_delay, py::arg("progress") = py::none(),
      "The replay of a KITTI sequence on its real LiDAR objects (regionmem-replay --trajectory POSES --objects "
      "OBJECTS): poses = the KITTI poses file (every frame), objects = the sequence's objects file "
      "(kitti/objects/00.txt). Acceptance as the CLI's defaults for objects (similarity >= 0.85, registration of "
      "the two scans' objects). Returns the regionmem.replay/1 report as a dict; the other arguments (the budget "
      "too) as replay().");
}
