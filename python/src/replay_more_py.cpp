// SPDX-License-Identifier: BSD-3-Clause
// regionmem's Python bindings, third translation unit: the replays with their own instantiations —
// the online protocol (eval/online.hpp: the continual model learning as the map grows) and the
// GardensPoint relocalisation replay on real image embeddings (eval/gardens_point_replay.hpp) —
// with their regionmem.replay/1 reports as dicts (eval/replay_json.hpp, regionmem-replay's writer).
// Its own TU so that it compiles in parallel with the other two.
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdint>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "regionmem/eval/gardens_point_replay.hpp"
#include "regionmem/eval/online.hpp"
#include "regionmem/eval/protocols.hpp"
#include "regionmem/eval/replay_json.hpp"
#include "regionmem/io/descriptors.hpp"
#include "regionmem/io/trajectory.hpp"
#include "replay_common.hpp"

namespace py = pybind11;
namespace rm = regionmem;
using namespace regionmem_py;

namespace {

using FloatIn = py::array_t<float, py::array::c_style | py::array::forcecast>;
using DoubleIn = py::array_t<double, py::array::c_style | py::array::forcecast>;

std::vector<std::vector<float>> rows_of(const FloatIn& a, const char* what) {
  if (a.ndim() != 2)
    throw rm::invalid_argument(std::string("replay_gardens_point: ") + what + ": expected a 2-D array (N, D), got " +
                               std::to_string(a.ndim()) + " dimensions");
  std::vector<std::vector<float>> out(static_cast<std::size_t>(a.shape(0)));
  const auto d = static_cast<std::size_t>(a.shape(1));
  for (py::ssize_t i = 0; i < a.shape(0); ++i) out[static_cast<std::size_t>(i)].assign(a.data(i, 0), a.data(i, 0) + d);
  return out;
}

void bind_read_positions(py::module_& m) {
  m.def(
      "read_positions",
      [](const std::string& path) {
        const auto p = rm::io::read_position_file(path);
        py::array_t<double> out({static_cast<py::ssize_t>(p.size()), py::ssize_t{2}});
        for (std::size_t i = 0; i < p.size(); ++i)
          for (int k = 0; k < 2; ++k) out.mutable_at(static_cast<py::ssize_t>(i), k) = p[i][k];
        return out;
      },
      py::arg("path"),
      "Reads a position file (one 'x,y' line per item, e.g. GardensPoint's gp_pos.csv): float64 (N, 2). "
      "OSError / FormatError (file:line).");
}

void bind_replay_online(py::module_& m) {
  m.def(
      "replay_online",
      [](const rm::io::Trajectory& t, const std::vector<int>& sessions, const std::vector<std::string>& policies,
         std::size_t wm_size, std::size_t stm_size, std::uint64_t seed, double observation_noise, double scale,
         double radius_upper_bound, std::size_t budget, std::size_t refresh_every, float temperature,
         std::size_t max_loads, const std::string& region_order, std::uint64_t control_seed,
         std::size_t raised_retrieved, std::size_t raised_local_retrieved, std::size_t load_delay,
         const py::object& progress) {
        rm::eval::OnlineParams o;
        o.replay = synthetic_replay_params(wm_size, stm_size, seed, std::nullopt, 4, observation_noise, scale,
                                           radius_upper_bound);
        o.replay.budget = replay_budget(max_loads, region_order, control_seed, raised_retrieved,
                                        raised_local_retrieved, load_delay);
        o.replay.protocol = rm::eval::OnlineProtocol::replay_protocol;  // as regionmem-replay --protocol online
        o.learn_delay = stm_size;
        o.continual.budget = budget;
        o.refresh_every = refresh_every;
        o.continual.temperature = temperature;
        const auto s = rm::eval::protocol_sessions(sessions, t, rm::eval::OnlineProtocol::sessions);
        const auto r = rm::eval::replay_online(t, s, policies, o, rm::eval::synthetic_appearance,
                                               replay_progress(progress));
        auto j = rm::eval::replay_result_json(r.replay, wm_size);
        rm::eval::add_online_json(j, r, o);
        return json_to_python(j);
      },
      py::arg("trajectory"), py::arg("sessions") = std::vector<int>{},
      py::arg("policies") = rm::eval::default_replay_policies(), py::kw_only(),
      py::arg("wm_size") = 50, py::arg("stm_size") = 10, py::arg("seed") = 1, py::arg("observation_noise") = 0.3,
      py::arg("scale") = 1.0, py::arg("radius_upper_bound") = 40.0, py::arg("budget") = 4000,
      py::arg("refresh_every") = 10, py::arg("temperature") = 20.0f, py::arg("max_loads") = default_budget.max_loads,
      py::arg("region_order") = default_region_order_name(), py::arg("control_seed") = default_budget.control_seed,
      py::arg("raised_retrieved") = default_budget.raised_retrieved,
      py::arg("raised_local_retrieved") = default_budget.raised_local_retrieved,
      py::arg("load_delay") = default_budget.load_delay, py::arg("progress") = py::none(),
      "The online protocol (regionmem-replay --protocol online, docs/continual.md): one pass, no exploration, "
      "the continual model learning as the map grows (budget, refresh_every, temperature as the CLI's flags; "
      "a node is learnt stm_size nodes after it was made; budget is the model's sample budget, max_loads the "
      "load budget). Synthetic appearance as replay(), the load budget keywords too. Returns the "
      "regionmem.replay/1 report as a dict with the online fields (\"online\": the model's cost per policy).");
}

void bind_replay_gardens_point(py::module_& m) {
  m.def(
      "replay_gardens_point",
      [](const FloatIn& map, const FloatIn& walk, const DoubleIn& route, const std::string& session,
         const std::vector<std::string>& policies, const std::string& map_name, std::size_t wm_size,
         std::size_t stm_size, std::uint64_t seed, double threshold, std::size_t match_window, double metres_per_unit,
         std::optional<std::size_t> epochs, const std::string& predictor, std::size_t max_loads,
         const std::string& region_order, std::uint64_t control_seed, std::size_t raised_retrieved,
         std::size_t raised_local_retrieved, std::size_t load_delay, const py::object& progress) {
        if (session == map_name)
          throw rm::invalid_argument("replay_gardens_point: the session must be another walk than the map (" +
                                     map_name + ")");
        if (route.ndim() != 2 || route.shape(1) != 2)
          throw rm::invalid_argument("replay_gardens_point: route: expected an (M, 2) array of positions");
        std::vector<Eigen::Vector2d> r(static_cast<std::size_t>(route.shape(0)));
        for (py::ssize_t i = 0; i < route.shape(0); ++i) r[static_cast<std::size_t>(i)] = {route.at(i, 0), route.at(i, 1)};
        const auto mr = rows_of(map, "map"), wr = rows_of(walk, "walk");
        if (!mr.empty() && !wr.empty() && map.shape(1) != walk.shape(1))
          throw rm::invalid_argument("replay_gardens_point: map descriptors have dimension " +
                                     std::to_string(map.shape(1)) + ", walk descriptors " +
                                     std::to_string(walk.shape(1)));
        rm::eval::GardensPointParams prm;
        prm.wm_size = wm_size;
        prm.stm_size = stm_size;
        prm.seed = seed;
        prm.similarity_threshold = threshold;
        prm.match_window = match_window;
        prm.metres_per_unit = metres_per_unit;
        if (epochs) prm.mlp.max_epochs = *epochs;
        prm.budget = replay_budget(max_loads, region_order, control_seed, raised_retrieved, raised_local_retrieved,
                                   load_delay);
        nlohmann::json j;
        with_replay_predictor("replay_gardens_point", predictor, [&](const auto& entry) {
          using P = typename std::remove_cvref_t<decltype(entry)>::type;
          const auto res = rm::eval::GardensPointProtocol::run<P>(mr, wr, r, session, policies, prm,
                                                                  replay_progress(progress));
          j = rm::eval::gardens_point_result_json(res, prm, map_name, session,
                                                  std::is_same_v<P, rm::predict::MlpRegionPredictor>);
        });
        return json_to_python(j);
      },
      py::arg("map"), py::arg("walk"), py::arg("route"), py::arg("session") = "day_right",
      py::arg("policies") = rm::eval::default_gardens_point_policies(), py::kw_only(),
      py::arg("map_name") = std::string(rm::eval::GardensPointProtocol::default_map), py::arg("wm_size") = 20, py::arg("stm_size") = 10, py::arg("seed") = 1,
      py::arg("threshold") = 0.80, py::arg("match_window") = 2, py::arg("metres_per_unit") = 100.0,
      py::arg("epochs") = py::none(), py::arg("predictor") = default_replay_predictor(), py::arg("max_loads") = default_budget.max_loads,
      py::arg("region_order") = default_region_order_name(), py::arg("control_seed") = default_budget.control_seed,
      py::arg("raised_retrieved") = default_budget.raised_retrieved,
      py::arg("raised_local_retrieved") = default_budget.raised_local_retrieved,
      py::arg("load_delay") = default_budget.load_delay,
      py::arg("progress") = py::none(),
      "The GardensPoint relocalisation replay (regionmem-replay --gardens-point, docs/evaluation.md): map = the "
      "map walk's descriptors (M, D), walk = the other walk's (W <= M, D), route = the normalised position of "
      "image i (M, 2) (gp_pos.csv, read_positions()); session names the walk. Acceptance = cosine similarity >= "
      "threshold (no geometry). predictor: one of replay_predictors (the first is the default; epochs applies to the MLP). Returns the CLI's "
      "regionmem.replay/1 report as a dict (per policy wm_top1_true and the per-image outcomes). The load budget "
      "keywords as replay()'s.");
}

}  // namespace

void bind_replay_more(py::module_& m) {
  m.attr("protocols") = rm::eval::protocol_names();  // eval/protocols.hpp, in order
  m.attr("replay_policies") = rm::eval::replay_policy_names();  // the policies, then the control rows
  bind_read_positions(m);
  bind_replay_online(m);
  bind_replay_gardens_point(m);
}
