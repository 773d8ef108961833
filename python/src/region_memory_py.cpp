// SPDX-License-Identifier: BSD-3-Clause
// regionmem's Python bindings: the RegionMemory facade over 2-D pose nodes with an AnyPredictor,
// one instantiation per policy (RegionPolicy, RtabmapPolicy, ProximityPolicy, UnboundedPolicy),
// with its regionmem.session/2 save / load; Keyframe and Decision. The heaviest translation unit
// of the module (four RegionMemory instantiations), so it is on its own.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <variant>
#include <vector>

#include <nlohmann/json.hpp>

#include "any_predictor.hpp"
#include "bindings.hpp"
#include "numpy_py.hpp"
#include "regionmem/io/json.hpp"
#include "regionmem/io/memory_json.hpp"
#include "regionmem/io/region_memory_json.hpp"
#include "regionmem/memory/registry.hpp"
#include "regionmem/region_memory.hpp"

namespace regionmem_py {
namespace {

using Node2 = rm::PoseNode2d;
template <class Policy>
using RM = rm::RegionMemory<Node2, AnyPredictor, Policy>;
/// The policy a RegionMemory gets when none is named: the paper's.
std::string default_policy() { return std::string(rm::memory::policy_name<rm::memory::RegionPolicy>()); }
/// The region order a RegionMemory gets when none is named: the paper's.
std::string default_region_order() { return std::string(rm::memory::to_string(rm::memory::RegionOrder::oldest_first)); }

/// One RegionMemory per registered policy (memory/registry.hpp), chosen by name at run time.
using AnyRM = rm::memory::variant_over_policies<RM>;

/// Whether a policy composition has a RegionRetrieval part (the one `region_order` sets).
template <class Policy>
struct has_region_retrieval : std::false_type {};
template <class... Parts>
struct has_region_retrieval<rm::memory::WMPolicy<Parts...>>
    : std::bool_constant<(std::is_same_v<Parts, rm::memory::RegionRetrieval> || ...)> {};

/// `name` as a RegionOrder for `policy`: invalid_argument for an unknown order, or for another order
/// than the paper's (oldest-first) with a policy that has no region-ranked retrieval.
rm::memory::RegionOrder region_order_for(const std::string& name, const std::string& policy) {
  const auto order = rm::memory::region_order_from_string(name);
  bool has = false;
  rm::memory::with_policy(policy, [&](auto t) { has = has_region_retrieval<typename decltype(t)::type>::value; });
  if (!has && order != rm::memory::RegionOrder::oldest_first)
    throw rm::invalid_argument("region_order '" + name + "' needs a policy with region-ranked retrieval (region), got '" +
                               policy + "'");
  return order;
}

struct PyKeyframe {
  Id node;
  rm::RegionChanges<Id> changes;
  py::tuple scores;
};

/// What remove_link / remove_node / merge_nodes did: links as (a, b, kind) tuples.
struct PyRemoval {
  py::list removed_links, added_links;
  std::optional<Id> removed_node;
  rm::RegionChanges<Id> changes;
  template <class R>
  static PyRemoval of(const R& r) {
    PyRemoval out;
    for (const auto& l : r.removed_links) out.removed_links.append(py::make_tuple(l.a, l.b, std::string(rm::to_string(l.kind))));
    for (const auto& l : r.added_links) out.added_links.append(py::make_tuple(l.a, l.b, std::string(rm::to_string(l.kind))));
    out.removed_node = r.removed_node;
    out.changes = r.changes;
    return out;
  }
};

class PyRegionMemory {
 public:
  PyRegionMemory(const rm::RegionMemoryParams& params, py::object predictor, const std::string& policy,
                 rm::memory::RegionOrder order)
      : predictor_(std::move(predictor)),
        policy_(policy),
        order_(order),
        rm_(make(params, any_predictor(predictor_), policy)) {
    set_order(rm_, order);
  }

  // ----- the whole state as one regionmem.session/2 document (io/region_memory_json.hpp)
  void save(const std::string& path) const {
    // The predictor's refusal comes first: the save streams into its file, so a refusal found
    // while writing would come after the file errors.
    std::visit([](const auto& r) { r.predictor().check_saveable(); }, rm_);
    std::visit([&](const auto& r) { r.save(path); }, rm_);
  }
  std::string to_json() const {
    return std::visit([](const auto& r) { return rm::io::region_memory_to_json(r).dump(); }, rm_);
  }
  /// A memory rebuilt from a document (`from` reads it: a path or a text) under `policy` (policy
  /// tunables are code, not state). `predictor`, when given, replaces the saved model.
  template <class From>
  static std::unique_ptr<PyRegionMemory> load_with(From&& from, const std::string& policy,
                                                   const py::object& predictor, const std::string& region_order) {
    // The replacement and the order are checked before anything is read: bad ones fail fast.
    const auto order = region_order_for(region_order, policy);
    std::optional<AnyPredictor> replacement;
    if (!predictor.is_none()) replacement = any_predictor(predictor);
    auto r = loaded(from, policy);
    set_order(r, order);
    py::object object;
    std::visit(
        [&](auto& m) {
          if (replacement) m.predictor() = std::move(*replacement);
          object = replacement ? predictor : std::as_const(m).predictor().object();
        },
        r);
    return std::unique_ptr<PyRegionMemory>(new PyRegionMemory(std::move(object), policy, order, std::move(r)));
  }

  // ----- the memory's state
  py::array_t<Id> ids_in(const std::string& place) const {
    return std::visit(
        [&](const auto& r) {
          const auto& mem = r.memory();
          if (place == "stm") return ids_to_numpy(mem.stm_nodes());
          rm::memory::Place want{};
          if (place == "wm")
            want = rm::memory::Place::wm;
          else if (place == "ltm")
            want = rm::memory::Place::ltm;
          else
            throw rm::invalid_argument("unknown place '" + place + "' (expected stm, wm or ltm)");
          std::vector<Id> out;
          const auto& g = r.graph();
          for (std::size_t i = 0; i < g.size(); ++i) {
            const Id id = g.id_at(static_cast<std::uint32_t>(i));
            if (mem.knows(id) && mem.is_in(id, want)) out.push_back(id);
          }
          return ids_to_numpy(out);
        },
        rm_);
  }
  int weight_of(Id id) const {
    return std::visit([&](const auto& r) { return r.memory().weight_of(id); }, rm_);
  }
  std::optional<Id> last_loop_closure() const {
    return std::visit([](const auto& r) { return r.memory().last_loop_closure(); }, rm_);
  }
  py::object memory_state() const {
    const std::string text = std::visit([](const auto& r) { return rm::io::memory_to_json(r.memory()).dump(); }, rm_);
    return py::module_::import("json").attr("loads")(text);
  }
  py::dict params() const {
    return std::visit(
        [](const auto& r) {
          const auto& p = r.params();
          py::dict d;
          d["capacity"] = p.memory.capacity;
          d["stm_size"] = p.memory.stm_size;
          d["grid_cell"] = p.memory.grid_cell;
          d["load_timeout"] = p.memory.load_timeout;
          d["max_loads"] = p.memory.max_loads;
          d["desired_cardinality"] = p.clustering.desired_cardinality;
          d["mesh_shape_factor"] = p.clustering.mesh_shape_factor;
          d["radius_upper_bound"] = p.clustering.radius_upper_bound;
          d["mode"] = std::string(rm::clustering::to_string(p.clustering.mode));
          d["epsilon"] = p.clustering.epsilon;
          d["ema_alpha"] = p.ema_alpha;
          d["labelling"] = p.labelling == rm::RegionLabelling::clustering ? "clustering" : "prediction";
          return d;
        },
        rm_);
  }

  PyKeyframe add_keyframe(Id id, const DoubleIn& position, double heading, double stamp, const py::object& descriptor,
                          bool link_previous, std::optional<long long> region) {
    if (position.ndim() != 1 || position.shape(0) != 2)
      throw rm::invalid_argument("add_keyframe: position: expected 2 coordinates");
    Node2 n;
    n.id = id;
    n.position = {position.at(0), position.at(1)};
    n.heading = heading;
    n.stamp = stamp;
    rm::KeyframeOptions<Id> opt;
    opt.link_previous = link_previous;
    if (region) {
      if (*region < 0 || *region >= static_cast<long long>(rm::no_region))
        throw rm::invalid_argument("add_keyframe: region " + std::to_string(*region) + " is out of range");
      opt.region = static_cast<rm::RegionId>(*region);
    }
    FloatIn d;
    std::span<const float> ds;
    if (!descriptor.is_none()) {
      d = py::cast<FloatIn>(descriptor);
      ds = vector_span(d, "add_keyframe: descriptor");
    }
    return std::visit(
        [&](auto& r) {
          auto kf = r.add_keyframe(n, ds, opt);
          return PyKeyframe{kf.node, kf.changes, scores_to_numpy(kf.scores)};
        },
        rm_);
  }
  py::dict localize(const py::object& descriptor, const py::object& pose, std::optional<Id> hypothesis) {
    std::optional<Eigen::Vector2d> p;
    if (!pose.is_none()) {
      const auto a = py::cast<DoubleIn>(pose);
      if (a.ndim() != 1 || a.shape(0) != 2) throw rm::invalid_argument("localize: pose: expected 2 coordinates");
      p = Eigen::Vector2d(a.at(0), a.at(1));
    }
    FloatIn d;
    std::span<const float> ds;
    if (!descriptor.is_none()) {
      d = py::cast<FloatIn>(descriptor);
      ds = vector_span(d, "localize: descriptor");
    }
    return std::visit(
        [&](auto& r) {
          auto loc = r.localize(ds, p, hypothesis);
          py::dict out;
          out["decision"] = py::cast(std::move(loc.decision));
          out["candidates"] = ids_to_numpy(loc.candidates);
          out["scores"] = scores_to_numpy(loc.scores);
          out["anchor"] = loc.anchor;
          return out;
        },
        rm_);
  }
  bool add_loop_closure(Id a, Id b) {
    return std::visit([&](auto& r) { return r.add_loop_closure(a, b); }, rm_);
  }
  PyRemoval remove_link(Id a, Id b) {
    return std::visit([&](auto& r) { return PyRemoval::of(r.remove_link(a, b)); }, rm_);
  }
  PyRemoval remove_node(Id id) {
    return std::visit([&](auto& r) { return PyRemoval::of(r.remove_node(id)); }, rm_);
  }
  PyRemoval merge_nodes(Id from, Id into) {
    return std::visit([&](auto& r) { return PyRemoval::of(r.merge_nodes(from, into)); }, rm_);
  }
  void set_weight(Id id, int w) {
    std::visit([&](auto& r) { r.set_weight(id, w); }, rm_);
  }
  void add_weight(Id id, int dw) {
    std::visit([&](auto& r) { r.add_weight(id, dw); }, rm_);
  }
  rm::memory::Decision<Id> decide(std::optional<Id> hypothesis, bool accepted) {
    return std::visit([&](auto& r) { return r.decide(hypothesis, accepted); }, rm_);
  }
  py::array_t<Id> candidates() const {
    return std::visit([&](const auto& r) { return ids_to_numpy(r.candidates()); }, rm_);
  }
  void update_poses(const IdIn& ids, const DoubleIn& positions, std::optional<DoubleIn> headings) {
    check_matrix(positions, "update_poses: positions");
    if (ids.ndim() != 1 || positions.shape(0) != ids.shape(0) || positions.shape(1) != 2)
      throw rm::invalid_argument("update_poses: ids (N,) and positions (N, 2) do not match");
    if (headings && (headings->ndim() != 1 || headings->shape(0) != ids.shape(0)))
      throw rm::invalid_argument("update_poses: headings must be (N,)");
    std::visit(
        [&](auto& r) {
          using U = typename std::remove_cvref_t<decltype(r)>::PoseUpdate;
          std::vector<U> u;
          for (py::ssize_t i = 0; i < ids.shape(0); ++i) {
            U x{ids.at(i), {positions.at(i, 0), positions.at(i, 1)}, std::nullopt};
            if (headings) x.heading = headings->at(i);
            u.push_back(x);
          }
          r.update_poses(u);
        },
        rm_);
  }
  void start_session() {
    std::visit([](auto& r) { r.start_session(); }, rm_);
  }
  py::array_t<Id> flush_stm() {
    return std::visit([](auto& r) { return ids_to_numpy(r.flush_stm()); }, rm_);
  }
  void set_working_memory(const IdIn& ids) {
    if (ids.ndim() != 1) throw rm::invalid_argument("set_working_memory: ids must be 1-D");
    std::visit(
        [&](auto& r) { r.set_working_memory(std::span<const Id>(ids.data(), static_cast<std::size_t>(ids.shape(0)))); },
        rm_);
  }
  void confirm_loaded(const IdIn& ids) {
    if (ids.ndim() != 1) throw rm::invalid_argument("confirm_loaded: ids must be 1-D");
    const std::span<const Id> v(ids.data(), static_cast<std::size_t>(ids.shape(0)));
    std::visit([&](auto& r) { r.confirm_loaded(v); }, rm_);
  }
  void load_failed(const IdIn& ids) {
    if (ids.ndim() != 1) throw rm::invalid_argument("load_failed: ids must be 1-D");
    const std::span<const Id> v(ids.data(), static_cast<std::size_t>(ids.shape(0)));
    std::visit([&](auto& r) { r.load_failed(v); }, rm_);
  }
  py::array_t<Id> pending_loads() const {
    return std::visit([](const auto& r) { return ids_to_numpy(r.pending_loads()); }, rm_);
  }
  bool pending() const {
    return std::visit([](const auto& r) { return r.pending(); }, rm_);
  }
  rm::RegionId region_of(Id id) const {
    return std::visit([&](const auto& r) { return r.region_of(id); }, rm_);
  }
  std::string place_of(Id id) const {
    return std::visit([&](const auto& r) { return std::string(rm::memory::to_string(r.memory().place_of(id))); }, rm_);
  }
  py::dict sizes() const {
    return std::visit(
        [](const auto& r) {
          py::dict d;
          d["stm"] = r.memory().stm_size();
          d["wm"] = r.memory().wm_size();
          d["ltm"] = r.memory().ltm_size();
          d["nodes"] = r.graph().live_count();
          d["regions"] = r.clusterer().region_count();
          return d;
        },
        rm_);
  }
  py::tuple ema_scores() const {
    return std::visit([](const auto& r) { return scores_to_numpy(r.ema().scores()); }, rm_);
  }
  py::array_t<Id> ids() const {
    return std::visit(
        [](const auto& r) {
          const auto& g = r.graph();
          py::array_t<Id> out(static_cast<py::ssize_t>(g.live_count()));
          py::ssize_t k = 0;
          for (std::size_t i = 0; i < g.size(); ++i)
            if (g.alive_at(static_cast<std::uint32_t>(i))) out.mutable_at(k++) = g.id_at(static_cast<std::uint32_t>(i));
          return out;
        },
        rm_);
  }
  py::array_t<double> positions() const {
    return std::visit(
        [](const auto& r) {
          const auto& g = r.graph();
          const auto nodes = g.nodes();
          py::array_t<double> out({static_cast<py::ssize_t>(g.live_count()), py::ssize_t{2}});
          py::ssize_t j = 0;
          for (std::size_t i = 0; i < nodes.size(); ++i) {
            if (!g.alive_at(static_cast<std::uint32_t>(i))) continue;
            for (int k = 0; k < 2; ++k) out.mutable_at(j, k) = nodes[i].position[k];
            ++j;
          }
          return out;
        },
        rm_);
  }
  const py::object& predictor() const noexcept { return predictor_; }
  const std::string& policy() const noexcept { return policy_; }
  /// The region-ranked retrieval's order ("oldest-first" for a policy without that part).
  std::string region_order() const { return std::string(rm::memory::to_string(order_)); }

 private:
  PyRegionMemory(py::object predictor, std::string policy, rm::memory::RegionOrder order, AnyRM r)
      : predictor_(std::move(predictor)), policy_(std::move(policy)), order_(order), rm_(std::move(r)) {}

  // Sets RegionRetrieval's order (region_order_for checked it against the policy).
  static void set_order(AnyRM& any, rm::memory::RegionOrder order) {
    std::visit(
        [&](auto& r) {
          using Policy = std::remove_cvref_t<decltype(r.policy())>;
          if constexpr (has_region_retrieval<Policy>::value)
            r.policy().template part<rm::memory::RegionRetrieval>().order = order;
        },
        any);
  }
  static AnyRM make(const rm::RegionMemoryParams& p, AnyPredictor pred, const std::string& policy) {
    std::optional<AnyRM> out;
    rm::memory::with_policy(policy, [&](auto t) {
      out.emplace(std::in_place_type<RM<typename decltype(t)::type>>, p, std::move(pred));
    });
    return std::move(*out);
  }
  // From a file path (RegionMemory::load: errors prefixed with the path) or a parsed document.
  template <class R>
  static R loaded_as(const std::string& path) {
    return R::load(path);
  }
  template <class R>
  static R loaded_as(const nlohmann::json& j) {
    return rm::io::region_memory_from_json<R>(j);
  }
  template <class From>
  static AnyRM loaded(const From& from, const std::string& policy) {
    std::optional<AnyRM> out;
    rm::memory::with_policy(policy, [&](auto t) {
      using R = RM<typename decltype(t)::type>;
      out.emplace(std::in_place_type<R>, loaded_as<R>(from));
    });
    return std::move(*out);
  }
  py::object predictor_;
  std::string policy_;
  rm::memory::RegionOrder order_;
  AnyRM rm_;
};

void bind_results(py::module_& m) {
  py::class_<PyKeyframe>(m, "Keyframe", "What add_keyframe produced.")
      .def_readonly("node", &PyKeyframe::node)
      .def_readonly("changes", &PyKeyframe::changes)
      .def_readonly("scores", &PyKeyframe::scores, "(regions, smoothed scores); empty when the predictor is not ready");
  py::class_<PyRemoval>(m, "Removal", "What remove_link / remove_node / merge_nodes did (apply it to your storage).")
      .def_readonly("removed_links", &PyRemoval::removed_links, "[(a, b, kind)] links gone")
      .def_readonly("added_links", &PyRemoval::added_links, "[(a, b, kind)] links the kept node inherited")
      .def_readonly("removed_node", &PyRemoval::removed_node)
      .def_readonly("changes", &PyRemoval::changes, "region changes, already filed in the memory");
  py::class_<rm::memory::Decision<Id>>(m, "Decision", "What a memory step decided.")
      .def_property_readonly("retrieved", [](const rm::memory::Decision<Id>& d) { return ids_to_numpy(d.retrieved); })
      .def_property_readonly("transferred",
                             [](const rm::memory::Decision<Id>& d) { return ids_to_numpy(d.transferred); })
      .def_property_readonly("immune", [](const rm::memory::Decision<Id>& d) { return ids_to_numpy(d.immune); })
      .def_readonly("entered_wm", &rm::memory::Decision<Id>::entered_wm)
      .def_property_readonly("expired", [](const rm::memory::Decision<Id>& d) { return ids_to_numpy(d.expired); },
                             "Asynchronous loads: pending loads that timed out and went back to LTM this step.");
}

void bind_loop(py::class_<PyRegionMemory>& c) {
  c.def("add_keyframe", &PyRegionMemory::add_keyframe, py::arg("id"), py::arg("position"), py::kw_only(),
        py::arg("heading") = 0.0, py::arg("stamp") = 0.0, py::arg("descriptor") = py::none(),
        py::arg("link_previous") = true, py::arg("region") = py::none(),
        "Adds a keyframe (graph node, odometry link, regions, smoothed scores); then search "
        "candidates() and call decide().")
      .def("candidates", &PyRegionMemory::candidates, "Loop-closure candidates (WM ids, oldest first).")
      .def("add_loop_closure", &PyRegionMemory::add_loop_closure, py::arg("a"), py::arg("b"))
      .def("decide", &PyRegionMemory::decide, py::arg("hypothesis") = py::none(), py::arg("accepted") = false,
           "Closes the pending keyframe: the memory step; returns a Decision.")
      .def("update_poses", &PyRegionMemory::update_poses, py::arg("ids"), py::arg("positions"),
           py::arg("headings") = py::none())
      .def("start_session", &PyRegionMemory::start_session)
      .def("flush_stm", &PyRegionMemory::flush_stm)
      .def("set_working_memory", &PyRegionMemory::set_working_memory, py::arg("ids"))
      .def("remove_link", &PyRegionMemory::remove_link, py::arg("a"), py::arg("b"),
           "Takes back the link a-b (a rejected loop closure); regions it held together split.")
      .def("remove_node", &PyRegionMemory::remove_node, py::arg("id"),
           "Removes a node and its links (a culled keyframe); its id is retired.")
      .def("merge_nodes", &PyRegionMemory::merge_nodes, py::arg("from_id"), py::arg("into"),
           "RTAB-Map rehearsal: into keeps its id, inherits from's links, weight += weight(from) + 1.")
      .def("set_weight", &PyRegionMemory::set_weight, py::arg("id"), py::arg("weight"))
      .def("add_weight", &PyRegionMemory::add_weight, py::arg("id"), py::arg("delta"))
      .def("confirm_loaded", &PyRegionMemory::confirm_loaded, py::arg("ids"),
           "Asynchronous loads (load_timeout >= 1): these pending loads are in the host's RAM; they become "
           "candidates. Raises ValueError (nothing changed) for an id that is not a pending load or is listed twice.")
      .def("load_failed", &PyRegionMemory::load_failed, py::arg("ids"),
           "Asynchronous loads: these pending loads failed; they go back to LTM. Raises as confirm_loaded.")
      .def("pending_loads", &PyRegionMemory::pending_loads, "Asynchronous loads: the pending loads, oldest first.")
      .def("localize", &PyRegionMemory::localize, py::arg("descriptor") = py::none(), py::kw_only(),
           py::arg("pose") = py::none(), py::arg("hypothesis") = py::none(),
           "Localization mode: one query against the fixed map, adding no node (RegionMemory::localize). Returns "
           "{'decision': Decision, 'candidates': ids to search, 'scores': smoothed scores, 'anchor': id}.");
}

void bind_state(py::class_<PyRegionMemory>& c) {
  c.def_property_readonly("pending", &PyRegionMemory::pending)
      .def("region_of", &PyRegionMemory::region_of, py::arg("id"))
      .def("place_of", &PyRegionMemory::place_of, py::arg("id"), "'stm', 'wm' or 'ltm'.")
      .def("sizes", &PyRegionMemory::sizes, "{'stm', 'wm', 'ltm', 'nodes', 'regions'} counts.")
      .def("ema_scores", &PyRegionMemory::ema_scores)
      .def("ids", &PyRegionMemory::ids)
      .def("positions", &PyRegionMemory::positions)
      .def_property_readonly("predictor", &PyRegionMemory::predictor)
      .def_property_readonly("policy", &PyRegionMemory::policy)
      .def_property_readonly("region_order", &PyRegionMemory::region_order,
                             "The order of region-ranked retrieval under a load budget (policy region).")
      .def_property_readonly("params", &PyRegionMemory::params,
                             "The parameters in force (a loaded memory: the saved ones).")
      .def("memory_ids", &PyRegionMemory::ids_in, py::arg("place"),
           "Ids of the nodes in 'stm' (oldest first), 'wm' or 'ltm' (graph order), int64.")
      .def("weight_of", &PyRegionMemory::weight_of, py::arg("id"))
      .def_property_readonly("last_loop_closure", &PyRegionMemory::last_loop_closure,
                             "Node of the step that last accepted a loop closure (None before any).")
      .def("memory_state", &PyRegionMemory::memory_state,
           "The working memory's state as its regionmem.memory/1 document (a dict).");
}

void bind_sessions(py::class_<PyRegionMemory>& c) {
  c.def("save", &PyRegionMemory::save, py::arg("path"),
        "Writes the whole state (graph, regions, predictor + EMA, working memory) atomically as one "
        "regionmem.session/2 document, the file C++ RegionMemory::save writes. ValueError while a keyframe "
        "is pending, for prediction labelling, or for a predictor without a JSON document "
        "(CallablePredictor, ContinualRegionPredictor); OSError when the file cannot be written.")
      .def("to_json", &PyRegionMemory::to_json, "The regionmem.session/2 document of save() as a str.")
      .def_static(
          "load",
          [](const std::string& path, const std::string& policy, const py::object& predictor,
             const std::string& region_order) {
            return PyRegionMemory::load_with(path, policy, predictor, region_order);
          },
          py::arg("path"), py::kw_only(), py::arg("policy") = default_policy(), py::arg("predictor") = py::none(),
          py::arg("region_order") = default_region_order(),
          "Reads a regionmem.session/2 file (written by save() or by C++ RegionMemory::save) under `policy` "
          "(policies are code, not state). The predictor is rebuilt from its document's schema "
          "(adaptive -> DefaultRegionPredictor, mlp, centroid, knn) unless `predictor` is given: it then "
          "replaces the saved model (e.g. a CallablePredictor); region_order as the constructor's (code, not state; "
          "the load budget max_loads is state and comes back). OSError / FormatError (path: part: ...).")
      .def_static(
          "from_json",
          [](const std::string& text, const std::string& policy, const py::object& predictor,
             const std::string& region_order) {
            return PyRegionMemory::load_with(rm::io::parse_json(text), policy, predictor, region_order);
          },
          py::arg("text"), py::kw_only(), py::arg("policy") = default_policy(), py::arg("predictor") = py::none(),
          py::arg("region_order") = default_region_order(),
          "load() from a document in a str.");
}

}  // namespace

void bind_region_memory(py::module_& m) {
  m.attr("policies") = rm::memory::policy_names();  // the registry's names (memory/registry.hpp), in order
  m.attr("region_orders") = rm::memory::region_order_names();  // RegionOrder's names, in order
  bind_results(m);
  py::class_<PyRegionMemory> c(m, "RegionMemory",
                               "The per-keyframe loop (region_memory.hpp) over 2-D pose nodes: graph, clusterer, "
                               "predictor + EMA, working memory with policy region | rtabmap | proximity | unbounded "
                               "(proximity retrieves LTM nodes near the keyframe's position: give positions in a "
                               "global frame, e.g. GNSS or a prior map).");
  c.def(py::init([](py::object predictor, const std::string& policy, const py::handle& capacity,
                    const py::handle& stm_size, double grid_cell, double desired_cardinality, double mesh_shape_factor,
                    double radius_upper_bound, const std::string& mode, double epsilon, float ema_alpha,
                    const std::string& labelling, const py::handle& load_timeout, const py::handle& max_loads,
                    const std::string& region_order) {
          rm::RegionMemoryParams p;
          p.memory.capacity = size_arg(capacity, "capacity");
          p.memory.stm_size = size_arg(stm_size, "stm_size");
          p.memory.grid_cell = grid_cell;
          p.memory.load_timeout = size_arg(load_timeout, "load_timeout");
          p.memory.max_loads = size_arg(max_loads, "max_loads");
          const auto order = region_order_for(region_order, policy);
          p.clustering.desired_cardinality = desired_cardinality;
          p.clustering.mesh_shape_factor = mesh_shape_factor;
          p.clustering.radius_upper_bound = radius_upper_bound;
          p.clustering.mode = rm::clustering::clustering_mode_from_string(mode);
          p.clustering.epsilon = epsilon;
          p.ema_alpha = ema_alpha;
          if (labelling == "clustering")
            p.labelling = rm::RegionLabelling::clustering;
          else if (labelling == "prediction")
            p.labelling = rm::RegionLabelling::prediction;
          else
            throw rm::invalid_argument("unknown labelling '" + labelling + "' (expected clustering or prediction)");
          return std::make_unique<PyRegionMemory>(p, std::move(predictor), policy, order);
        }),
        py::arg("predictor") = py::none(), py::kw_only(), py::arg("policy") = default_policy(), py::arg("capacity") = 50,
        py::arg("stm_size") = 10, py::arg("grid_cell") = 10.0, py::arg("desired_cardinality") = 30.0,
        py::arg("mesh_shape_factor") = 1.0, py::arg("radius_upper_bound") = 40.0, py::arg("mode") = "static",
        py::arg("epsilon") = 1e-9, py::arg("ema_alpha") = 0.9f, py::arg("labelling") = "clustering",
        py::arg("load_timeout") = 0, py::arg("max_loads") = 0, py::arg("region_order") = default_region_order(),
        "max_loads: the step's LTM load budget (MemoryParams::max_loads; 0 = uncapped, the paper's setting). "
        "region_order: which LTM nodes of a ranked region the region policy loads first under a budget "
        "(region_orders; oldest-first is the paper's).");
  bind_loop(c);
  bind_state(c);
  bind_sessions(c);
}

}  // namespace regionmem_py
