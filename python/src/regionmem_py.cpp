// SPDX-License-Identifier: BSD-3-Clause
// regionmem's Python bindings (pybind11): one translation unit, the module `regionmem._regionmem`
// that python/regionmem/__init__.py re-exports. It binds the C++ types; nothing is reimplemented.
//
// Template instantiations (compile time is the cost, so only these):
//   graph / clusterer / JSON:  MapGraph<PoseNode2d>, MapGraph<PoseNode3d> and their clusterers;
//   predictors:                Default (= Adaptive), Mlp, Centroid, Knn, Continual<int64>;
//   facade:                    RegionMemory<PoseNode2d, AnyPredictor, P> for P in
//                              {RegionPolicy, RtabmapPolicy, ProximityPolicy, UnboundedPolicy},
//                              with its regionmem.session/2 save / load.
// AnyPredictor is a type-erased RegionPredictor: it holds one of the bound predictor objects
// (shared with Python, so `rm.predictor.fit(...)` refits the model the memory uses) or a Python
// callable (CallablePredictor), so each policy is instantiated once, not once per predictor.
// AnyPredictor's JSON is the held model's own document (regionmem.adaptive/1, mlp/1, centroid/1,
// knn/1); loading dispatches on the document's schema, so a session saved here loads in C++ as
// RegionMemory<PoseNode2d, ThatPredictor, Policy> and the other way round. A CallablePredictor and
// the continual model have no document: saving them is refused (ValueError naming the reason).
//
// Errors: regionmem::format_error / parse_error -> regionmem.FormatError (a ValueError),
// io_error -> OSError, every other regionmem::error -> ValueError. Descriptors are float32
// internally; float64 and non-contiguous / Fortran-ordered input is converted by numpy (a copy).
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <type_traits>
#include <utility>
#include <variant>
#include <vector>

#include <nlohmann/json.hpp>

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/eval/ground_truth.hpp"
#include "regionmem/graph/map_graph.hpp"
#include "regionmem/io/clustering_json.hpp"
#include "regionmem/io/descriptors.hpp"
#include "regionmem/io/json.hpp"
#include "regionmem/io/predict_json.hpp"
#include "regionmem/io/region_memory_json.hpp"
#include "regionmem/io/trajectory.hpp"
#include "regionmem/predict/adaptive.hpp"
#include "regionmem/predict/baselines.hpp"
#include "regionmem/predict/continual.hpp"
#include "regionmem/predict/ema.hpp"
#include "regionmem/predict/metrics.hpp"
#include "regionmem/predict/mlp.hpp"
#include "regionmem/region_memory.hpp"
#include "regionmem/version.hpp"

namespace py = pybind11;
namespace rm = regionmem;
using Id = std::int64_t;

void bind_replay(py::module_& m);       // replay_py.cpp
void bind_replay_more(py::module_& m);  // replay_more_py.cpp

namespace {

// ---------------------------------------------------------------- numpy helpers
using FloatIn = py::array_t<float, py::array::c_style | py::array::forcecast>;
using DoubleIn = py::array_t<double, py::array::c_style | py::array::forcecast>;
using IdIn = py::array_t<Id, py::array::c_style | py::array::forcecast>;

std::span<const float> vector_span(const FloatIn& a, const char* what) {
  if (a.ndim() != 1)
    throw rm::invalid_argument(std::string(what) + ": expected a 1-D array, got " + std::to_string(a.ndim()) +
                               " dimensions");
  return {a.data(), static_cast<std::size_t>(a.shape(0))};
}

void check_matrix(const py::array& a, const char* what) {
  if (a.ndim() != 2)
    throw rm::invalid_argument(std::string(what) + ": expected a 2-D array (rows x columns), got " +
                               std::to_string(a.ndim()) + " dimensions");
}

template <class T>
py::array_t<T> to_numpy(const std::vector<T>& v) {
  py::array_t<T> out(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), out.mutable_data());
  return out;
}

py::array_t<Id> ids_to_numpy(std::span<const Id> v) {
  py::array_t<Id> out(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), out.mutable_data());
  return out;
}

// (regions uint32, scores float32) of a predictor output.
py::tuple scores_to_numpy(std::span<const rm::ScoredRegion> s) {
  py::array_t<rm::RegionId> r(static_cast<py::ssize_t>(s.size()));
  py::array_t<float> v(static_cast<py::ssize_t>(s.size()));
  auto* rp = r.mutable_data();
  auto* vp = v.mutable_data();
  for (std::size_t i = 0; i < s.size(); ++i) {
    rp[i] = s[i].region;
    vp[i] = s[i].score;
  }
  return py::make_tuple(r, v);
}

// Scores from Python: (regions, scores) arrays, a dict {region: score}, or one 1-D array of
// scores for regions 0..R-1. Sorted by region; duplicates and bad scores are refused.
std::vector<rm::ScoredRegion> scores_from_python(const py::handle& o, const char* who) {
  std::vector<rm::ScoredRegion> out;
  auto region_of = [&](const py::handle& h) {
    const long long r = py::cast<long long>(h);
    if (r < 0 || r >= static_cast<long long>(rm::no_region))
      throw rm::invalid_argument(std::string(who) + ": region id " + std::to_string(r) + " is out of range");
    return static_cast<rm::RegionId>(r);
  };
  if (py::isinstance<py::dict>(o)) {
    for (auto kv : py::reinterpret_borrow<py::dict>(o))
      out.push_back({region_of(kv.first), py::cast<float>(kv.second)});
  } else if (py::isinstance<py::tuple>(o) && py::len(o) == 2) {
    auto t = py::reinterpret_borrow<py::tuple>(o);
    auto regions = py::array_t<long long, py::array::c_style | py::array::forcecast>::ensure(t[0]);
    auto scores = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(t[1]);
    if (!regions || !scores) {
      PyErr_Clear();
      throw rm::invalid_argument(std::string(who) + ": (regions, scores) must be numeric arrays");
    }
    if (regions.ndim() != 1 || scores.ndim() != 1 || regions.shape(0) != scores.shape(0))
      throw rm::invalid_argument(std::string(who) + ": regions and scores must be 1-D arrays of one length");
    for (py::ssize_t i = 0; i < regions.shape(0); ++i) {
      const long long r = regions.at(i);
      if (r < 0 || r >= static_cast<long long>(rm::no_region))
        throw rm::invalid_argument(std::string(who) + ": region id " + std::to_string(r) + " is out of range");
      out.push_back({static_cast<rm::RegionId>(r), scores.at(i)});
    }
  } else {
    auto scores = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(o);
    if (!scores) {
      PyErr_Clear();
      throw rm::invalid_argument(std::string(who) +
                                 ": expected a 1-D array of scores, a (regions, scores) pair or a dict");
    }
    if (scores.ndim() != 1) throw rm::invalid_argument(std::string(who) + ": scores must be a 1-D array");
    for (py::ssize_t i = 0; i < scores.shape(0); ++i) out.push_back({static_cast<rm::RegionId>(i), scores.at(i)});
  }
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.region < b.region; });
  for (std::size_t i = 0; i < out.size(); ++i) {
    if (!(out[i].score >= 0.0f && out[i].score <= 1.0f))
      throw rm::invalid_argument(std::string(who) + ": region " + std::to_string(out[i].region) + " has score " +
                                 std::to_string(out[i].score) + " outside [0, 1]");
    if (i > 0 && out[i].region == out[i - 1].region)
      throw rm::invalid_argument(std::string(who) + ": duplicate region " + std::to_string(out[i].region));
  }
  return out;
}

rm::predict::TrainingSet training_set(const FloatIn& x, const py::array_t<long long, py::array::forcecast>& regions) {
  check_matrix(x, "fit: descriptors");
  if (regions.ndim() != 1 || regions.shape(0) != x.shape(0))
    throw rm::invalid_argument("fit: regions must be a 1-D array with one entry per descriptor row (" +
                               std::to_string(x.shape(0)) + ")");
  rm::predict::TrainingSet s;
  const auto d = static_cast<std::size_t>(x.shape(1));
  for (py::ssize_t i = 0; i < x.shape(0); ++i) {
    const long long r = regions.at(i);
    if (r < 0 || r >= static_cast<long long>(rm::no_region))
      throw rm::invalid_argument("fit: region " + std::to_string(r) + " of sample " + std::to_string(i) +
                                 " is out of range");
    s.add(std::span<const float>(x.data(i, 0), d), static_cast<rm::RegionId>(r));
  }
  return s;
}

std::size_t size_arg(const py::handle& v, const char* name) {
  const long long x = py::cast<long long>(v);
  if (x < 0) throw rm::invalid_argument(std::string(name) + " is negative (" + std::to_string(x) + ")");
  return static_cast<std::size_t>(x);
}

// ---------------------------------------------------------------- type-erased predictor
struct PredictorIface {
  virtual ~PredictorIface() = default;
  [[nodiscard]] virtual std::size_t dimension() const = 0;
  [[nodiscard]] virtual bool ready() const { return dimension() > 0; }
  [[nodiscard]] virtual std::vector<rm::ScoredRegion> predict(std::span<const float> d) const = 0;
  virtual void apply(const rm::RegionChanges<Id>&) {}
  /// Throws the invalid_argument document() would throw (checked before a save opens its file).
  virtual void check_saveable() const {}
  /// The model's own JSON document; invalid_argument when it has none.
  [[nodiscard]] virtual nlohmann::json document() const = 0;
  /// The Python object of the model (the same object Python passed in, or a new one after a load).
  [[nodiscard]] virtual py::object object() const = 0;
};

template <class T>
struct Held final : PredictorIface {
  Held(std::shared_ptr<T> m, const char* n) : model(std::move(m)), name(n) {}
  std::shared_ptr<T> model;
  const char* name;
  [[nodiscard]] std::size_t dimension() const override { return model->dimension(); }
  [[nodiscard]] bool ready() const override { return rm::detail::predictor_ready(*model); }
  [[nodiscard]] std::vector<rm::ScoredRegion> predict(std::span<const float> d) const override {
    return model->predict(d);
  }
  void apply(const rm::RegionChanges<Id>& c) override {
    if constexpr (requires { model->apply(c); }) model->apply(c);
  }
  void check_saveable() const override {
    if constexpr (std::is_same_v<T, rm::predict::ContinualRegionPredictor<Id>>)
      throw rm::invalid_argument(std::string("RegionMemory.save: the predictor is a ") + name +
                                 ", which has no JSON document (regionmem ships none for it); use a model with "
                                 "one (DefaultRegionPredictor, MlpRegionPredictor, CentroidRegionPredictor, "
                                 "KnnRegionPredictor)");
  }
  [[nodiscard]] nlohmann::json document() const override {
    check_saveable();
    if constexpr (!std::is_same_v<T, rm::predict::ContinualRegionPredictor<Id>>)
      return nlohmann::json(*model);
    else
      return {};  // not reached: check_saveable() threw
  }
  [[nodiscard]] py::object object() const override { return py::cast(model); }
};

/// A Python callable as a RegionPredictor: fn(descriptor float32 (D,)) -> scores.
struct CallablePredictor final : PredictorIface {
  CallablePredictor(py::object f, std::size_t dim) : fn(std::move(f)), dim_(dim) {
    if (!PyCallable_Check(fn.ptr())) throw rm::invalid_argument("CallablePredictor: fn is not callable");
    if (dim_ == 0) throw rm::invalid_argument("CallablePredictor: dimension must be > 0");
  }
  py::object fn;
  std::size_t dim_;
  [[nodiscard]] std::size_t dimension() const override { return dim_; }
  [[nodiscard]] std::vector<rm::ScoredRegion> predict(std::span<const float> d) const override {
    if (d.size() != dim_) throw rm::dimension_mismatch("CallablePredictor::predict", dim_, d.size());
    for (float v : d)
      if (!std::isfinite(v)) throw rm::non_finite_value("CallablePredictor::predict: descriptor entry is not finite");
    py::gil_scoped_acquire gil;
    py::array_t<float> a(static_cast<py::ssize_t>(d.size()));
    std::copy(d.begin(), d.end(), a.mutable_data());
    return scores_from_python(fn(a), "CallablePredictor");
  }
  void check_saveable() const override {
    throw rm::invalid_argument(
        "RegionMemory.save: the predictor is a CallablePredictor (a Python function), which has no JSON "
        "document; save the memory with a bound model and pass your function again with "
        "RegionMemory.load(path, predictor=CallablePredictor(fn, D))");
  }
  [[nodiscard]] nlohmann::json document() const override {
    check_saveable();
    return {};  // not reached
  }
  // Never asked: a loaded memory holds a model rebuilt from its document, not a callable.
  [[nodiscard]] py::object object() const override { return py::none(); }
};

class AnyPredictor {
 public:
  AnyPredictor() = default;
  explicit AnyPredictor(std::shared_ptr<PredictorIface> p) : impl_(std::move(p)) {}
  [[nodiscard]] std::size_t dimension() const { return impl_ && impl_->ready() ? impl_->dimension() : 0; }
  [[nodiscard]] std::vector<rm::ScoredRegion> predict(std::span<const float> d) const {
    if (!impl_) throw rm::invalid_argument("no predictor");
    return impl_->predict(d);
  }
  void apply(const rm::RegionChanges<Id>& c) {
    if (impl_) impl_->apply(c);
  }
  /// The Python object of the held model (None without one).
  [[nodiscard]] py::object object() const { return impl_ ? impl_->object() : py::none(); }
  /// invalid_argument when the held model has no JSON document (see PredictorIface).
  void check_saveable() const {
    if (impl_) impl_->check_saveable();
  }

  // JSON: the held model's own document (an unfitted model's too: it loads back unfitted). Without
  // a model: an empty regionmem.centroid/1 (a C++ host reads the file as
  // RegionMemory<PoseNode2d, CentroidRegionPredictor>), loaded back as an unfitted centroid model.
  friend void to_json(nlohmann::json& j, const AnyPredictor& p);
  friend void from_json(const nlohmann::json& j, AnyPredictor& p);

 private:
  std::shared_ptr<PredictorIface> impl_;
};
static_assert(rm::predict::RegionPredictor<AnyPredictor>);

using Mlp = rm::predict::MlpRegionPredictor;
using Adaptive = rm::predict::DefaultRegionPredictor;
using Centroid = rm::predict::CentroidRegionPredictor;
using Knn = rm::predict::KnnRegionPredictor;
using Continual = rm::predict::ContinualRegionPredictor<Id>;

void to_json(nlohmann::json& j, const AnyPredictor& p) {
  j = p.impl_ ? p.impl_->document() : nlohmann::json(Centroid{});
}

// Dispatches on the document's schema (io/predict_json.hpp) to rebuild the model it describes.
void from_json(const nlohmann::json& j, AnyPredictor& p) {
  const auto schema =
      rm::io::check_schema(j, "predictor", {rm::io::adaptive_schema, rm::io::mlp_schema, rm::io::centroid_schema,
                                            rm::io::knn_schema});  // format_error for any other
  if (schema == rm::io::adaptive_schema)
    p.impl_ = std::make_shared<Held<Adaptive>>(std::make_shared<Adaptive>(j.get<Adaptive>()), "DefaultRegionPredictor");
  else if (schema == rm::io::mlp_schema)
    p.impl_ = std::make_shared<Held<Mlp>>(std::make_shared<Mlp>(j.get<Mlp>()), "MlpRegionPredictor");
  else if (schema == rm::io::centroid_schema)
    p.impl_ = std::make_shared<Held<Centroid>>(std::make_shared<Centroid>(j.get<Centroid>()), "CentroidRegionPredictor");
  else
    p.impl_ = std::make_shared<Held<Knn>>(std::make_shared<Knn>(j.get<Knn>()), "KnnRegionPredictor");
}

AnyPredictor any_predictor(const py::object& o) {
  if (o.is_none()) return {};
  auto held = [&]<class T>(std::type_identity<T>, const char* name) {
    return AnyPredictor(std::make_shared<Held<T>>(o.cast<std::shared_ptr<T>>(), name));
  };
  if (py::isinstance<Adaptive>(o)) return held(std::type_identity<Adaptive>{}, "DefaultRegionPredictor");
  if (py::isinstance<Mlp>(o)) return held(std::type_identity<Mlp>{}, "MlpRegionPredictor");
  if (py::isinstance<Centroid>(o)) return held(std::type_identity<Centroid>{}, "CentroidRegionPredictor");
  if (py::isinstance<Knn>(o)) return held(std::type_identity<Knn>{}, "KnnRegionPredictor");
  if (py::isinstance<Continual>(o)) return held(std::type_identity<Continual>{}, "ContinualRegionPredictor");
  if (py::isinstance<CallablePredictor>(o)) return AnyPredictor(o.cast<std::shared_ptr<CallablePredictor>>());
  throw rm::invalid_argument(
      "predictor: expected a regionmem predictor (DefaultRegionPredictor, MlpRegionPredictor, "
      "CentroidRegionPredictor, KnnRegionPredictor, ContinualRegionPredictor) or a CallablePredictor");
}

// ---------------------------------------------------------------- JSON helpers
template <class T>
void bind_json(py::class_<T, std::shared_ptr<T>>& c) {
  c.def("to_json", [](const T& m) { return nlohmann::json(m).dump(); }, "The model as a JSON document (str).");
  c.def_static(
      "from_json", [](const std::string& text) { return std::make_shared<T>(rm::io::parse_json(text).get<T>()); },
      py::arg("text"), "A model from a JSON document (str); FormatError when malformed.");
  c.def("save", [](const T& m, const std::string& path) { rm::io::save_predictor(path, m); }, py::arg("path"),
        "Writes the model as JSON, atomically (OSError when the file cannot be written).");
  c.def_static(
      "load", [](const std::string& path) { return std::make_shared<T>(rm::io::load_predictor<T>(path)); },
      py::arg("path"), "Reads a model written by save() (or exported from PyTorch for the MLP).");
}

// predict / predict_many / fit shared by the shipped predictors.
template <class T, class Cls>
void bind_predictor_common(Cls& c) {
  c.def_property_readonly("dimension", [](const T& m) { return m.dimension(); },
                          "Descriptor dimension D (0 before fit).");
  c.def(
      "predict", [](const T& m, const FloatIn& d) { return scores_to_numpy(m.predict(vector_span(d, "predict"))); },
      py::arg("descriptor"), "Scores of every known region: (regions uint32 (R,), scores float32 (R,)).");
  c.def(
      "predict_many",
      [](const T& m, const FloatIn& x) {
        check_matrix(x, "predict_many");
        const auto n = x.shape(0);
        const auto d = static_cast<std::size_t>(x.shape(1));
        std::vector<rm::ScoredRegion> first;
        py::array_t<float> out;
        std::vector<rm::RegionId> regions;
        for (py::ssize_t i = 0; i < n; ++i) {
          const auto s = m.predict(std::span<const float>(x.data(i, 0), d));
          if (i == 0) {
            for (const auto& e : s) regions.push_back(e.region);
            out = py::array_t<float>({n, static_cast<py::ssize_t>(regions.size())});
          } else if (s.size() != regions.size()) {
            throw rm::invalid_argument("predict_many: the model scored a different set of regions on row " +
                                       std::to_string(i));
          }
          for (std::size_t k = 0; k < s.size(); ++k) {
            if (s[k].region != regions[k])
              throw rm::invalid_argument("predict_many: the model scored a different set of regions on row " +
                                         std::to_string(i));
            out.mutable_at(i, static_cast<py::ssize_t>(k)) = s[k].score;
          }
        }
        if (n == 0) out = py::array_t<float>(std::vector<py::ssize_t>{0, 0});
        return py::make_tuple(to_numpy(regions), out);
      },
      py::arg("descriptors"),
      "Scores of every row of an (N, D) array: (regions uint32 (R,), scores float32 (N, R)).");
  c.def_property_readonly("regions", [](const T& m) { return to_numpy(std::vector<rm::RegionId>(m.regions())); },
                          "Regions the model scores, ascending.");
}

// fit(descriptors (N, D), regions (N,), progress=None): progress(TrainingProgress) once per epoch;
// an exception it raises (KeyboardInterrupt included, also Ctrl-C between epochs) aborts the fit
// and leaves the model as it was.
template <class T, class Cls>
void bind_fit(Cls& c) {
  c.def(
      "fit",
      [](T& m, const FloatIn& x, const py::array_t<long long, py::array::forcecast>& regions,
         const py::object& progress) {
        const auto s = training_set(x, regions);
        rm::predict::ProgressCallback cb = [&](const rm::predict::TrainingProgress& p) {
          if (!progress.is_none()) progress(p);
          if (PyErr_CheckSignals() != 0) throw py::error_already_set();
        };
        m.fit(s, cb);
      },
      py::arg("descriptors"), py::arg("regions"), py::arg("progress") = py::none(),
      "Fits the model to (descriptors (N, D), regions (N,)). progress(TrainingProgress) is called "
      "after every epoch; an exception it raises (or Ctrl-C) aborts the fit and the model is unchanged.");
}

// ---------------------------------------------------------------- graph & clusterer
template <class Node>
void bind_graph(py::module_& m, const char* name, const char* cname) {
  using G = rm::MapGraph<Node>;
  using P = rm::node_position_t<Node>;
  constexpr int dim = P::RowsAtCompileTime;
  auto pos_of = [](const DoubleIn& a) {
    if (a.ndim() != 1 || a.shape(0) != dim)
      throw rm::invalid_argument("position: expected " + std::to_string(dim) + " coordinates");
    P p;
    for (int i = 0; i < dim; ++i) p[i] = a.at(i);
    return p;
  };
  py::class_<G, std::shared_ptr<G>> g(m, name);
  g.doc() = "The map graph over pose nodes (id, position, heading, stamp) with links by kind.";
  g.def(py::init<>());
  g.def(
      "add_node",
      [pos_of](G& self, Id id, const DoubleIn& position, double heading, double stamp) {
        Node n;
        n.id = id;
        n.position = pos_of(position);
        n.heading = heading;
        n.stamp = stamp;
        self.add_node(n);
      },
      py::arg("id"), py::arg("position"), py::arg("heading") = 0.0, py::arg("stamp") = 0.0,
      "Adds a node; ValueError for a duplicate id or a non-finite pose (the graph is unchanged).");
  g.def(
      "add_nodes",
      [](G& self, const IdIn& ids, const DoubleIn& positions, std::optional<DoubleIn> headings,
         std::optional<DoubleIn> stamps) {
        check_matrix(positions, "add_nodes: positions");
        const auto n = ids.ndim() == 1 ? ids.shape(0) : -1;
        if (n < 0 || positions.shape(0) != n || positions.shape(1) != dim)
          throw rm::invalid_argument("add_nodes: ids (N,) and positions (N, " + std::to_string(dim) +
                                     ") do not match");
        if ((headings && (headings->ndim() != 1 || headings->shape(0) != n)) ||
            (stamps && (stamps->ndim() != 1 || stamps->shape(0) != n)))
          throw rm::invalid_argument("add_nodes: headings / stamps must be (N,)");
        const std::size_t before = self.size();
        try {
          for (py::ssize_t i = 0; i < n; ++i) {
            Node node;
            node.id = ids.at(i);
            for (int k = 0; k < dim; ++k) node.position[k] = positions.at(i, k);
            if (headings) node.heading = headings->at(i);
            if (stamps) node.stamp = stamps->at(i);
            self.add_node(node);
          }
        } catch (...) {
          while (self.size() > before) self.undo_add_node();
          throw;
        }
      },
      py::arg("ids"), py::arg("positions"), py::arg("headings") = py::none(), py::arg("stamps") = py::none(),
      "Adds N nodes at once (all or none).");
  g.def(
      "add_link", [](G& self, Id a, Id b, rm::LinkKind k) { return self.add_link(a, b, k); }, py::arg("a"),
      py::arg("b"), py::arg("kind") = rm::LinkKind::odometry,
      "Adds a link a-b; False (nothing changed) when they are already linked. ValueError for an "
      "unknown id or a self-link.");
  g.def("__len__", &G::size);
  g.def_property_readonly("link_count", &G::link_count);
  g.def("__contains__", [](const G& self, Id id) { return self.contains(id); });
  g.def("contains", [](const G& self, Id id) { return self.contains(id); }, py::arg("id"));
  g.def("linked", [](const G& self, Id a, Id b) { return self.linked(a, b); }, py::arg("a"), py::arg("b"));
  g.def("degree", [](const G& self, Id id) { return self.degree(id); }, py::arg("id"));
  g.def(
      "neighbors",
      [](const G& self, Id id) {
        py::list out;
        for (const auto& nb : self.neighbors(id)) out.append(py::make_tuple(nb.id, nb.kind));
        return out;
      },
      py::arg("id"), "[(neighbour id, LinkKind)] in the order the links were added.");
  g.def(
      "ids",
      [](const G& self) {
        py::array_t<Id> out(static_cast<py::ssize_t>(self.size()));
        for (std::size_t i = 0; i < self.size(); ++i)
          out.mutable_at(static_cast<py::ssize_t>(i)) = self.id_at(static_cast<typename G::index_type>(i));
        return out;
      },
      "Node ids in insertion order, int64 (N,).");
  g.def(
      "positions",
      [](const G& self) {
        py::array_t<double> out({static_cast<py::ssize_t>(self.size()), static_cast<py::ssize_t>(dim)});
        const auto nodes = self.nodes();
        for (std::size_t i = 0; i < nodes.size(); ++i)
          for (int k = 0; k < dim; ++k) out.mutable_at(static_cast<py::ssize_t>(i), k) = nodes[i].position[k];
        return out;
      },
      "Node positions in insertion order, float64 (N, dim).");
  g.def(
      "position", [](const G& self, Id id) { return to_numpy(std::vector<double>(self.position(id).data(), self.position(id).data() + dim)); },
      py::arg("id"));
  g.def(
      "links",
      [](const G& self) {
        const auto links = self.links();
        py::array_t<Id> ends({static_cast<py::ssize_t>(links.size()), py::ssize_t{2}});
        py::array_t<std::uint8_t> kinds(static_cast<py::ssize_t>(links.size()));
        for (std::size_t i = 0; i < links.size(); ++i) {
          ends.mutable_at(static_cast<py::ssize_t>(i), 0) = links[i].a;
          ends.mutable_at(static_cast<py::ssize_t>(i), 1) = links[i].b;
          kinds.mutable_at(static_cast<py::ssize_t>(i)) = static_cast<std::uint8_t>(links[i].kind);
        }
        return py::make_tuple(ends, kinds);
      },
      "Every link once: (ends int64 (L, 2), kinds uint8 (L,), values of LinkKind).");
  g.def("to_json", [](const G& self) { return rm::io::graph_to_json(self).dump(); },
        "The graph as a regionmem.graph/2 document (str).");
  g.def_static(
      "from_json", [](const std::string& t) { return std::make_shared<G>(rm::io::graph_from_json<Node>(rm::io::parse_json(t))); },
      py::arg("text"));
  g.def("save", [](const G& self, const std::string& path) { rm::io::write_json_file(path, rm::io::graph_to_json(self)); },
        py::arg("path"));
  g.def_static(
      "load", [](const std::string& path) { return std::make_shared<G>(rm::io::graph_from_json<Node>(rm::io::read_json_file(path))); },
      py::arg("path"));

  using C = rm::clustering::ScatteringClusterer<G>;
  py::class_<C, std::shared_ptr<C>> c(m, cname);
  c.doc() = "The scattering clusterer (paper §3) over a graph (kept alive by the clusterer).";
  c.def(py::init([](std::shared_ptr<G> graph, double desired_cardinality, double mesh_shape_factor,
                    double radius_upper_bound, const std::string& mode, double epsilon) {
          rm::clustering::ScatteringParams p;
          p.desired_cardinality = desired_cardinality;
          p.mesh_shape_factor = mesh_shape_factor;
          p.radius_upper_bound = radius_upper_bound;
          p.mode = rm::clustering::clustering_mode_from_string(mode);
          p.epsilon = epsilon;
          return std::make_shared<C>(*graph, p);
        }),
        py::arg("graph"), py::kw_only(), py::arg("desired_cardinality") = 30.0, py::arg("mesh_shape_factor") = 1.0,
        py::arg("radius_upper_bound") = 40.0, py::arg("mode") = "static", py::arg("epsilon") = 1e-9,
        py::keep_alive<1, 2>());
  c.def("add_node", &C::add_node, py::arg("id"),
        "Clusters a node already in the graph with its links to earlier nodes; returns RegionChanges.");
  c.def(
      "add_nodes",
      [](C& self, const IdIn& ids) {
        if (ids.ndim() != 1) throw rm::invalid_argument("add_nodes: ids must be 1-D");
        rm::RegionChanges<Id> all;
        for (py::ssize_t i = 0; i < ids.shape(0); ++i) rm::detail::append_changes_to(all, self.add_node(ids.at(i)));
        return all;
      },
      py::arg("ids"),
      "Clusters the nodes one after the other (each as add_node); returns the concatenated changes. "
      "On an error the nodes before the failing one stay clustered.");
  c.def("add_link", &C::add_link, py::arg("a"), py::arg("b"),
        "Reports a loop-closure link a-b already added to the graph; returns RegionChanges.");
  c.def("region_of", &C::region_of, py::arg("id"));
  c.def(
      "labels",
      [](const C& self) {
        const G& gr = self.graph();
        py::array_t<std::int64_t> out(static_cast<py::ssize_t>(gr.size()));
        for (std::size_t i = 0; i < gr.size(); ++i) {
          const Id id = gr.id_at(static_cast<typename G::index_type>(i));
          out.mutable_at(static_cast<py::ssize_t>(i)) = self.contains(id) ? static_cast<std::int64_t>(self.region_of(id)) : -1;
        }
        return out;
      },
      "Region of every graph node in insertion order (int64 (N,); -1 for a node not clustered).");
  c.def("contains", &C::contains, py::arg("id"));
  c.def_property_readonly("regions", [](const C& self) { return to_numpy(self.regions()); },
                          "Ids of the non-empty regions, ascending.");
  c.def_property_readonly("region_count", &C::region_count);
  c.def_property_readonly("node_count", &C::node_count);
  c.def_property_readonly("next_region", &C::next_region);
  c.def("members", [](const C& self, rm::RegionId r) { return ids_to_numpy(self.members(r)); }, py::arg("region"));
  c.def(
      "centroid",
      [](const C& self, rm::RegionId r) {
        const auto p = self.centroid(r);
        return to_numpy(std::vector<double>(p.data(), p.data() + dim));
      },
      py::arg("region"));
  c.def("mesh", &C::mesh, py::arg("region"));
  c.def("scattering", &C::scattering, py::arg("region"));
  c.def("equivalent_radius", &C::equivalent_radius, py::arg("region"));
  c.def_property_readonly("global_mesh", &C::global_mesh);
  c.def_property_readonly("threshold", &C::threshold);
  c.def_property_readonly("default_scattering", &C::default_scattering);
  c.def_property_readonly("mode", [](const C& self) { return std::string(rm::clustering::to_string(self.params().mode)); });
  c.def("to_json", [](const C& self) { return rm::io::clustering_to_json(self).dump(); },
        "The regions as a regionmem.clustering/1 document (str).");
  c.def("save", [](const C& self, const std::string& path) { rm::io::save_clustering(path, self); }, py::arg("path"));
  c.def_static(
      "load",
      [](const std::string& path, std::shared_ptr<G> graph) {
        return std::make_shared<C>(rm::io::load_clustering(path, *graph));
      },
      py::arg("path"), py::arg("graph"), py::keep_alive<0, 2>(),
      "Reads regions written by save() over `graph` (which must hold the same nodes and links).");
}

// ---------------------------------------------------------------- facade
using Node2 = rm::PoseNode2d;
template <class Policy>
using RM = rm::RegionMemory<Node2, AnyPredictor, Policy>;
using AnyRM = std::variant<RM<rm::memory::RegionPolicy>, RM<rm::memory::RtabmapPolicy>, RM<rm::memory::ProximityPolicy>,
                           RM<rm::memory::UnboundedPolicy>>;

struct PyKeyframe {
  Id node;
  rm::RegionChanges<Id> changes;
  py::tuple scores;
};

class PyRegionMemory {
 public:
  PyRegionMemory(const rm::RegionMemoryParams& params, py::object predictor, const std::string& policy)
      : predictor_(std::move(predictor)), policy_(policy), rm_(make(params, any_predictor(predictor_), policy)) {}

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
  static std::unique_ptr<PyRegionMemory> load_with(From&& from, const std::string& policy, const py::object& predictor) {
    // The replacement is checked before anything is read: a bad one fails fast.
    std::optional<AnyPredictor> replacement;
    if (!predictor.is_none()) replacement = any_predictor(predictor);
    auto r = loaded(from, policy);
    py::object object;
    std::visit(
        [&](auto& m) {
          if (replacement)
            m.predictor() = std::move(*replacement);
          object = replacement ? predictor : std::as_const(m).predictor().object();
        },
        r);
    return std::unique_ptr<PyRegionMemory>(new PyRegionMemory(std::move(object), policy, std::move(r)));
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
  bool add_loop_closure(Id a, Id b) {
    return std::visit([&](auto& r) { return r.add_loop_closure(a, b); }, rm_);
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
    std::visit([&](auto& r) { r.set_working_memory(std::span<const Id>(ids.data(), static_cast<std::size_t>(ids.shape(0)))); },
               rm_);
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
          d["nodes"] = r.graph().size();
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
          py::array_t<Id> out(static_cast<py::ssize_t>(r.graph().size()));
          for (std::size_t i = 0; i < r.graph().size(); ++i)
            out.mutable_at(static_cast<py::ssize_t>(i)) = r.graph().id_at(static_cast<std::uint32_t>(i));
          return out;
        },
        rm_);
  }
  py::array_t<double> positions() const {
    return std::visit(
        [](const auto& r) {
          const auto nodes = r.graph().nodes();
          py::array_t<double> out({static_cast<py::ssize_t>(nodes.size()), py::ssize_t{2}});
          for (std::size_t i = 0; i < nodes.size(); ++i)
            for (int k = 0; k < 2; ++k) out.mutable_at(static_cast<py::ssize_t>(i), k) = nodes[i].position[k];
          return out;
        },
        rm_);
  }
  const py::object& predictor() const noexcept { return predictor_; }
  const std::string& policy() const noexcept { return policy_; }

 private:
  PyRegionMemory(py::object predictor, std::string policy, AnyRM r)
      : predictor_(std::move(predictor)), policy_(std::move(policy)), rm_(std::move(r)) {}

  static std::size_t policy_index(const std::string& policy) {
    if (policy == "region") return 0;
    if (policy == "rtabmap") return 1;
    if (policy == "proximity") return 2;
    if (policy == "unbounded") return 3;
    throw rm::invalid_argument("unknown policy '" + policy + "' (expected region, rtabmap, proximity or unbounded)");
  }
  static AnyRM make(const rm::RegionMemoryParams& p, AnyPredictor pred, const std::string& policy) {
    switch (policy_index(policy)) {
      case 0: return AnyRM(std::in_place_index<0>, p, std::move(pred));
      case 1: return AnyRM(std::in_place_index<1>, p, std::move(pred));
      case 2: return AnyRM(std::in_place_index<2>, p, std::move(pred));
      default: return AnyRM(std::in_place_index<3>, p, std::move(pred));
    }
  }
  // From a file path (RegionMemory::load: errors prefixed with the path) or a parsed document.
  template <std::size_t I>
  static AnyRM loaded_as(const std::string& path) {
    return AnyRM(std::in_place_index<I>, std::variant_alternative_t<I, AnyRM>::load(path));
  }
  template <std::size_t I>
  static AnyRM loaded_as(const nlohmann::json& j) {
    return AnyRM(std::in_place_index<I>, rm::io::region_memory_from_json<std::variant_alternative_t<I, AnyRM>>(j));
  }
  template <class From>
  static AnyRM loaded(const From& from, const std::string& policy) {
    switch (policy_index(policy)) {
      case 0: return loaded_as<0>(from);
      case 1: return loaded_as<1>(from);
      case 2: return loaded_as<2>(from);
      default: return loaded_as<3>(from);
    }
  }
  py::object predictor_;
  std::string policy_;
  AnyRM rm_;
};

template <class T>
void set_field(T& field, const py::handle& v) {
  if constexpr (std::is_same_v<T, std::size_t>)
    field = size_arg(v, "value");
  else
    field = py::cast<T>(v);
}

}  // namespace

PYBIND11_MODULE(_regionmem, m) {
  m.doc() = "regionmem: region prediction for a bounded SLAM working memory (C++ bindings).";
  m.attr("__version__") = REGIONMEM_VERSION_STRING;
  m.attr("no_region") = rm::no_region;

  // Exceptions: translated in one place.
  static py::exception<rm::format_error> format_exc(m, "FormatError", PyExc_ValueError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const rm::format_error& e) {
      PyErr_SetString(format_exc.ptr(), e.what());
    } catch (const rm::parse_error& e) {
      PyErr_SetString(format_exc.ptr(), e.what());
    } catch (const nlohmann::json::exception& e) {
      PyErr_SetString(format_exc.ptr(), e.what());
    } catch (const rm::io_error& e) {
      PyErr_SetString(PyExc_OSError, e.what());
    } catch (const rm::error& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });

  py::enum_<rm::LinkKind>(m, "LinkKind")
      .value("odometry", rm::LinkKind::odometry)
      .value("loop_closure", rm::LinkKind::loop_closure)
      .value("proximity", rm::LinkKind::proximity);

  py::class_<rm::RegionChanges<Id>>(m, "RegionChanges", "What a clusterer call changed.")
      .def_property_readonly("created", [](const rm::RegionChanges<Id>& c) { return c.created; })
      .def_property_readonly("assigned",
                             [](const rm::RegionChanges<Id>& c) {
                               py::list l;
                               for (const auto& a : c.assigned) l.append(py::make_tuple(a.node, a.region));
                               return l;
                             },
                             "[(node, region)] nodes placed for the first time")
      .def_property_readonly("moved",
                             [](const rm::RegionChanges<Id>& c) {
                               py::list l;
                               for (const auto& a : c.moved) l.append(py::make_tuple(a.node, a.from, a.to));
                               return l;
                             },
                             "[(node, from, to)] nodes that changed region")
      .def_property_readonly("removed", [](const rm::RegionChanges<Id>& c) { return c.removed; })
      .def("empty", &rm::RegionChanges<Id>::empty)
      .def("__repr__", [](const rm::RegionChanges<Id>& c) {
        return "RegionChanges(created=" + std::to_string(c.created.size()) +
               ", assigned=" + std::to_string(c.assigned.size()) + ", moved=" + std::to_string(c.moved.size()) +
               ", removed=" + std::to_string(c.removed.size()) + ")";
      });

  bind_graph<rm::PoseNode2d>(m, "Graph2d", "Clusterer2d");
  bind_graph<rm::PoseNode3d>(m, "Graph3d", "Clusterer3d");

  py::class_<rm::predict::TrainingProgress>(m, "TrainingProgress", "What a fit reports after every epoch.")
      .def_readonly("epoch", &rm::predict::TrainingProgress::epoch)
      .def_readonly("max_epochs", &rm::predict::TrainingProgress::max_epochs)
      .def_readonly("loss", &rm::predict::TrainingProgress::loss)
      .def_readonly("best_loss", &rm::predict::TrainingProgress::best_loss)
      .def_readonly("learning_rate", &rm::predict::TrainingProgress::learning_rate);

  // --- MLP (the paper's head)
  py::class_<Mlp, std::shared_ptr<Mlp>> mlp(m, "MlpRegionPredictor",
                                            "The paper's MLP head (focal loss, Adam, plateau decay).");
  mlp.def(py::init([](const py::kwargs& kw) {
            rm::predict::MlpConfig c;
            for (auto kv : kw) {
              const auto k = py::cast<std::string>(kv.first);
              const auto v = kv.second;
              if (k == "hidden") {
                c.hidden.clear();
                for (auto h : v) c.hidden.push_back(size_arg(h, "hidden"));
              } else if (k == "learning_rate") c.learning_rate = py::cast<float>(v);
              else if (k == "batch_size") c.batch_size = size_arg(v, "batch_size");
              else if (k == "max_epochs") c.max_epochs = size_arg(v, "max_epochs");
              else if (k == "patience") c.patience = size_arg(v, "patience");
              else if (k == "lr_decay") c.lr_decay = py::cast<float>(v);
              else if (k == "min_learning_rate") c.min_learning_rate = py::cast<float>(v);
              else if (k == "plateau_threshold") c.plateau_threshold = py::cast<float>(v);
              else if (k == "focal_gamma") c.focal_gamma = py::cast<float>(v);
              else if (k == "class_balance_beta") c.class_balance_beta = py::cast<float>(v);
              else if (k == "weight_decay") c.weight_decay = py::cast<float>(v);
              else if (k == "input_noise") c.input_noise = py::cast<float>(v);
              else if (k == "l2_normalize") c.l2_normalize = py::cast<bool>(v);
              else if (k == "standardize") c.standardize = py::cast<bool>(v);
              else if (k == "seed") c.seed = py::cast<std::uint64_t>(v);
              else throw rm::invalid_argument("MlpRegionPredictor: unknown option '" + k + "'");
            }
            Mlp::check_config(c);
            return std::make_shared<Mlp>(c);
          }),
          "MlpRegionPredictor(**config): hidden=[1024, 512, 256, 128], learning_rate, batch_size, "
          "max_epochs, patience, lr_decay, min_learning_rate, plateau_threshold, focal_gamma, "
          "class_balance_beta, weight_decay, input_noise, l2_normalize, standardize, seed.");
  bind_predictor_common<Mlp>(mlp);
  bind_fit<Mlp>(mlp);
  bind_json(mlp);
  mlp.def_property_readonly("layers",
                            [](const Mlp& self) {
                              py::list l;
                              for (const auto& L : self.layers()) {
                                py::array_t<float> w({L.weight.rows(), L.weight.cols()});
                                for (Eigen::Index r = 0; r < L.weight.rows(); ++r)
                                  for (Eigen::Index c = 0; c < L.weight.cols(); ++c) w.mutable_at(r, c) = L.weight(r, c);
                                l.append(py::make_tuple(w, to_numpy(std::vector<float>(L.bias.data(), L.bias.data() + L.bias.size()))));
                              }
                              return l;
                            },
                            "[(weight (out, in) float32, bias (out,) float32)] like torch's nn.Linear.");
  mlp.def(
      "set_parameters",
      [](Mlp& self, const py::array_t<long long, py::array::forcecast>& regions, const py::list& layers,
         std::optional<FloatIn> mean, std::optional<FloatIn> scale, bool l2) {
        std::vector<rm::RegionId> r;
        for (py::ssize_t i = 0; i < regions.size(); ++i) {
          const long long v = regions.data()[i];
          if (v < 0 || v >= static_cast<long long>(rm::no_region))
            throw rm::invalid_argument("set_parameters: region " + std::to_string(v) + " is out of range");
          r.push_back(static_cast<rm::RegionId>(v));
        }
        std::vector<rm::predict::MlpLayer> ls;
        for (auto item : layers) {
          auto t = py::cast<py::tuple>(item);
          if (t.size() != 2) throw rm::invalid_argument("set_parameters: each layer is (weight, bias)");
          auto w = py::cast<FloatIn>(t[0]);
          auto b = py::cast<FloatIn>(t[1]);
          check_matrix(w, "set_parameters: weight");
          rm::predict::MlpLayer L;
          L.weight.resize(w.shape(0), w.shape(1));
          for (py::ssize_t i = 0; i < w.shape(0); ++i)
            for (py::ssize_t j = 0; j < w.shape(1); ++j) L.weight(i, j) = w.at(i, j);
          const auto bs = vector_span(b, "set_parameters: bias");
          L.bias = Eigen::Map<const Eigen::VectorXf>(bs.data(), static_cast<Eigen::Index>(bs.size()));
          ls.push_back(std::move(L));
        }
        Eigen::VectorXf mu, sc;
        if (mean) {
          const auto s = vector_span(*mean, "set_parameters: mean");
          mu = Eigen::Map<const Eigen::VectorXf>(s.data(), static_cast<Eigen::Index>(s.size()));
        }
        if (scale) {
          const auto s = vector_span(*scale, "set_parameters: scale");
          sc = Eigen::Map<const Eigen::VectorXf>(s.data(), static_cast<Eigen::Index>(s.size()));
        }
        self.set_parameters(std::move(r), std::move(ls), std::move(mu), std::move(sc), l2);
      },
      py::arg("regions"), py::arg("layers"), py::arg("mean") = py::none(), py::arg("scale") = py::none(),
      py::arg("l2_normalize") = false,
      "Installs trained parameters (e.g. from torch): layers [(weight (out, in), bias (out,))]; the "
      "last layer has one output per region; the sigmoid is applied by regionmem.");
  mlp.def_property_readonly("epochs_trained", [](const Mlp& self) { return self.training_summary().epochs; });
  mlp.def_property_readonly("final_loss", [](const Mlp& self) { return self.training_summary().final_loss; });

  // --- the default model
  py::class_<Adaptive, std::shared_ptr<Adaptive>> ad(
      m, "DefaultRegionPredictor",
      "The shipped default model (predict/adaptive.hpp): per-region kNN on cosine similarity with "
      "condition-adaptive standardisation. Call observe(d) with every keyframe's descriptor.");
  ad.def(py::init([](std::size_t k, float temperature, double prior_weight) {
           rm::predict::AdaptiveConfig c;
           c.k = k;
           c.temperature = temperature;
           c.prior_weight = prior_weight;
           return std::make_shared<Adaptive>(c);
         }),
         py::kw_only(), py::arg("k") = 3, py::arg("temperature") = 20.0f, py::arg("prior_weight") = 20.0);
  bind_predictor_common<Adaptive>(ad);
  bind_fit<Adaptive>(ad);
  bind_json(ad);
  ad.def("observe", [](Adaptive& self, const FloatIn& d) { self.observe(vector_span(d, "observe")); },
         py::arg("descriptor"), "Adds an unlabelled descriptor of the current condition to its statistics.");
  ad.def("new_condition", &Adaptive::new_condition, "Forgets the current condition's statistics.");
  m.attr("AdaptiveRegionPredictor") = ad;

  py::class_<Centroid, std::shared_ptr<Centroid>> ce(m, "CentroidRegionPredictor",
                                                     "Cosine similarity to each region's mean descriptor.");
  ce.def(py::init([] { return std::make_shared<Centroid>(); }));
  bind_predictor_common<Centroid>(ce);
  bind_fit<Centroid>(ce);
  bind_json(ce);

  py::class_<Knn, std::shared_ptr<Knn>> kn(m, "KnnRegionPredictor", "k nearest stored descriptors vote.");
  kn.def(py::init([](const py::handle& k) { return std::make_shared<Knn>(size_arg(k, "k")); }), py::arg("k") = 5);
  kn.def_property(
      "k", [](const Knn& self) { return self.k; }, [](Knn& self, const py::handle& k) { self.k = size_arg(k, "k"); });
  bind_predictor_common<Knn>(kn);
  bind_fit<Knn>(kn);
  bind_json(kn);

  py::class_<Continual, std::shared_ptr<Continual>> co(
      m, "ContinualRegionPredictor", "A bounded sample memory learning online from the clusterer's labels.");
  co.def(py::init([](const py::handle& budget, const py::handle& k, float temperature, bool standardize,
                     const py::handle& min_condition_samples, std::uint64_t seed) {
           rm::predict::ContinualConfig c;
           c.budget = size_arg(budget, "budget");
           c.k = size_arg(k, "k");
           c.temperature = temperature;
           c.standardize = standardize;
           c.min_condition_samples = size_arg(min_condition_samples, "min_condition_samples");
           c.seed = seed;
           return std::make_shared<Continual>(c);
         }),
         py::kw_only(), py::arg("budget") = 4000, py::arg("k") = 1, py::arg("temperature") = 20.0f,
         py::arg("standardize") = true, py::arg("min_condition_samples") = 20, py::arg("seed") = 0);
  bind_predictor_common<Continual>(co);
  bind_fit<Continual>(co);
  co.def("add", [](Continual& self, Id node, const FloatIn& d, rm::RegionId r) { self.add(node, vector_span(d, "add"), r); },
         py::arg("node"), py::arg("descriptor"), py::arg("region"));
  co.def("observe", [](Continual& self, const FloatIn& d) { self.observe(vector_span(d, "observe")); },
         py::arg("descriptor"));
  co.def("apply", &Continual::apply, py::arg("changes"));
  co.def("refresh", &Continual::refresh);
  co.def("__len__", &Continual::size);
  co.def_property("condition", &Continual::condition, &Continual::set_condition);
  co.def("samples_of", &Continual::samples_of, py::arg("region"));

  py::class_<CallablePredictor, std::shared_ptr<CallablePredictor>>(
      m, "CallablePredictor",
      "A Python callable as a region predictor: fn(descriptor float32 (D,)) returns scores in [0, 1] as "
      "a 1-D array (regions 0..R-1), a (regions, scores) pair or a dict {region: score}.")
      .def(py::init([](py::object fn, const py::handle& dimension) {
             return std::make_shared<CallablePredictor>(std::move(fn), size_arg(dimension, "dimension"));
           }),
           py::arg("fn"), py::arg("dimension"))
      .def_property_readonly("dimension", &CallablePredictor::dimension)
      .def(
          "predict",
          [](const CallablePredictor& self, const FloatIn& d) { return scores_to_numpy(self.predict(vector_span(d, "predict"))); },
          py::arg("descriptor"));

  // --- EMA and metrics
  py::class_<rm::predict::EmaFilter>(m, "EmaFilter", "Exponential moving average of region scores (paper §4).")
      .def(py::init<float>(), py::arg("alpha") = 0.9f)
      .def_readwrite("alpha", &rm::predict::EmaFilter::alpha)
      .def(
          "update",
          [](rm::predict::EmaFilter& self, const py::object& regions, const py::object& scores) {
            const auto s = scores_from_python(py::make_tuple(regions, scores), "EmaFilter.update");
            return scores_to_numpy(self.update(s));
          },
          py::arg("regions"), py::arg("scores"), "Folds one output in; returns (regions, smoothed scores).")
      .def_property_readonly("scores", [](const rm::predict::EmaFilter& self) { return scores_to_numpy(self.scores()); })
      .def("reset", &rm::predict::EmaFilter::reset);

  auto scored = [](const py::object& regions, const py::object& scores) {
    return scores_from_python(py::make_tuple(regions, scores), "scores");
  };
  m.def(
      "rank_of",
      [scored](const py::object& regions, const py::object& scores, rm::RegionId truth) {
        return rm::predict::rank_of(scored(regions, scores), truth);
      },
      py::arg("regions"), py::arg("scores"), py::arg("truth"),
      "0-based rank of truth by decreasing score (ties: smaller region first); len(scores) when absent.");
  m.def(
      "top_k_accuracy",
      [](const py::array_t<long long, py::array::forcecast>& regions, const FloatIn& scores,
         const py::array_t<long long, py::array::forcecast>& truths, const py::handle& k) {
        check_matrix(scores, "top_k_accuracy: scores");
        if (regions.ndim() != 1 || regions.shape(0) != scores.shape(1))
          throw rm::invalid_argument("top_k_accuracy: regions must be (R,) with R = scores.shape[1]");
        if (truths.ndim() != 1)
          throw rm::invalid_argument("top_k_accuracy: truths must be 1-D");
        std::vector<std::vector<rm::ScoredRegion>> preds(static_cast<std::size_t>(scores.shape(0)));
        for (py::ssize_t i = 0; i < scores.shape(0); ++i) {
          py::array_t<float> row(scores.shape(1), scores.data(i, 0));
          preds[static_cast<std::size_t>(i)] = scores_from_python(py::make_tuple(regions, row), "top_k_accuracy");
        }
        std::vector<rm::RegionId> t;
        for (py::ssize_t i = 0; i < truths.shape(0); ++i) t.push_back(static_cast<rm::RegionId>(truths.at(i)));
        return rm::predict::top_k_accuracy(preds, t, size_arg(k, "k"));
      },
      py::arg("regions"), py::arg("scores"), py::arg("truths"), py::arg("k"),
      "Share of rows of scores (N, R) (columns = regions (R,)) whose truth is in the top k.");

  m.def(
      "read_descriptors",
      [](const std::string& path, const py::handle& dimension) {
        const auto set = rm::io::read_descriptor_file(path, size_arg(dimension, "dimension"));
        const auto n = static_cast<py::ssize_t>(set.size()), d = static_cast<py::ssize_t>(set.dimension());
        py::array_t<float> x({n, d});
        for (py::ssize_t i = 0; i < n; ++i)
          std::copy(set.descriptors[static_cast<std::size_t>(i)].begin(), set.descriptors[static_cast<std::size_t>(i)].end(),
                    x.mutable_data(i, 0));
        return py::make_tuple(set.names, x);
      },
      py::arg("path"), py::arg("dimension") = 0,
      "Reads a descriptor file (one line per item: name, then D numbers): (names, float32 (N, D)).");
  m.def(
      "_pass_descriptor", [](const FloatIn& d) { return vector_span(d, "descriptor").size(); }, py::arg("descriptor"),
      "Benchmark hook: the cost of handing a descriptor to C++ (conversion + span), nothing else.");

  // --- trajectories and ground truth
  py::class_<rm::io::TrajectorySession>(m, "TrajectorySession", "A continuous recording of one trajectory file.")
      .def_readonly("id", &rm::io::TrajectorySession::id, "The file's own session number (OpenLORIS seq; 1 otherwise).")
      .def("__len__", [](const rm::io::TrajectorySession& s) { return s.poses.size(); })
      .def_property_readonly("duration", &rm::io::TrajectorySession::duration)
      .def_property_readonly("stamps",
                             [](const rm::io::TrajectorySession& s) {
                               py::array_t<double> out(static_cast<py::ssize_t>(s.poses.size()));
                               for (std::size_t i = 0; i < s.poses.size(); ++i)
                                 out.mutable_at(static_cast<py::ssize_t>(i)) = s.poses[i].stamp;
                               return out;
                             })
      .def_property_readonly("positions",
                             [](const rm::io::TrajectorySession& s) {
                               py::array_t<double> out({static_cast<py::ssize_t>(s.poses.size()), py::ssize_t{2}});
                               for (std::size_t i = 0; i < s.poses.size(); ++i)
                                 for (int k = 0; k < 2; ++k)
                                   out.mutable_at(static_cast<py::ssize_t>(i), k) = s.poses[i].position[k];
                               return out;
                             },
                             "Ground-plane positions, float64 (N, 2), metres.")
      .def_property_readonly("headings", [](const rm::io::TrajectorySession& s) {
        py::array_t<double> out(static_cast<py::ssize_t>(s.poses.size()));
        for (std::size_t i = 0; i < s.poses.size(); ++i) out.mutable_at(static_cast<py::ssize_t>(i)) = s.poses[i].heading;
        return out;
      });
  py::class_<rm::io::Trajectory, std::shared_ptr<rm::io::Trajectory>>(m, "Trajectory", "Sessions of one place, in one map frame.")
      .def_readonly("name", &rm::io::Trajectory::name)
      .def_readonly("sessions", &rm::io::Trajectory::sessions)
      .def_property_readonly("pose_count", &rm::io::Trajectory::pose_count)
      .def("session", &rm::io::Trajectory::session, py::arg("id"), py::return_value_policy::copy,
           "The session with file id `id` (ValueError naming the ids that exist).");
  m.def(
      "read_trajectory",
      [](const std::string& path, const std::string& format, double node_rate_hz, double kitti_frame_period) {
        rm::io::TrajectoryReadOptions o;
        o.node_rate_hz = node_rate_hz;
        o.kitti_frame_period = kitti_frame_period;
        o.validate();
        return std::make_shared<rm::io::Trajectory>(
            rm::io::read_trajectory_file(path, rm::io::trajectory_format_from_string(format), o));
      },
      py::arg("path"), py::arg("format"), py::kw_only(), py::arg("node_rate_hz") = 0.0,
      py::arg("kitti_frame_period") = 0.1,
      "Reads a KITTI / TUM / OpenLORIS trajectory (format 'kitti' | 'tum' | 'openloris'); node_rate_hz=1 "
      "keeps one pose per second (the evaluation protocol). OSError / FormatError (file:line) on bad files.");

  py::class_<rm::eval::GroundTruth>(m, "GroundTruth", "Ground-truth loop matches and events of a node sequence.")
      .def("__len__", &rm::eval::GroundTruth::size)
      .def_property_readonly("events",
                             [](const rm::eval::GroundTruth& g) {
                               py::array_t<std::int64_t> out({static_cast<py::ssize_t>(g.events.size()), py::ssize_t{4}});
                               for (std::size_t i = 0; i < g.events.size(); ++i) {
                                 const auto& e = g.events[i];
                                 const auto r = static_cast<py::ssize_t>(i);
                                 out.mutable_at(r, 0) = static_cast<std::int64_t>(e.first);
                                 out.mutable_at(r, 1) = static_cast<std::int64_t>(e.last);
                                 out.mutable_at(r, 2) = static_cast<std::int64_t>(e.matched);
                                 out.mutable_at(r, 3) = e.session;
                               }
                               return out;
                             },
                             "int64 (E, 4): first node, last node, matched nodes, session of each event.")
      .def_property_readonly("event_of",
                             [](const rm::eval::GroundTruth& g) {
                               py::array_t<std::int64_t> out(static_cast<py::ssize_t>(g.event_of.size()));
                               for (std::size_t i = 0; i < g.event_of.size(); ++i)
                                 out.mutable_at(static_cast<py::ssize_t>(i)) =
                                     g.event_of[i] == rm::eval::GroundTruth::no_event ? -1
                                                                                       : static_cast<std::int64_t>(g.event_of[i]);
                               return out;
                             },
                             "Event of each node (int64 (N,), -1 outside every event).")
      .def("matches", [](const rm::eval::GroundTruth& g, std::size_t i) { return to_numpy(g.matches.at(i)); },
           py::arg("node"), "Indices of the earlier nodes matching node i, nearest first.")
      .def("is_match", &rm::eval::GroundTruth::is_match, py::arg("i"), py::arg("j"));
  m.def(
      "ground_truth",
      [](const rm::io::Trajectory& t, const std::vector<int>& sessions, double radius, double max_heading_deg,
         double min_age_s, const py::handle& max_gap, bool earlier_sessions_only) {
        rm::eval::GroundTruthParams p;
        p.match.radius = radius;
        p.match.max_heading_deg = max_heading_deg;
        p.match.min_age_s = min_age_s;
        p.max_gap = size_arg(max_gap, "max_gap");
        p.earlier_sessions_only = earlier_sessions_only;
        return rm::eval::ground_truth_events(rm::eval::ground_truth_nodes(t, sessions), p);
      },
      py::arg("trajectory"), py::arg("sessions") = std::vector<int>{}, py::kw_only(), py::arg("radius") = 5.0,
      py::arg("max_heading_deg") = 20.0, py::arg("min_age_s") = 10.0, py::arg("max_gap") = 5,
      py::arg("earlier_sessions_only") = false,
      "Ground-truth loop events of the trajectory's nodes (sessions by file id, in order; empty = all): a "
      "match is an earlier node within radius metres and max_heading_deg, more than min_age_s older.");

  bind_replay(m);
  bind_replay_more(m);

  // --- facade
  py::class_<PyKeyframe>(m, "Keyframe", "What add_keyframe produced.")
      .def_readonly("node", &PyKeyframe::node)
      .def_readonly("changes", &PyKeyframe::changes)
      .def_readonly("scores", &PyKeyframe::scores, "(regions, smoothed scores); empty when the predictor is not ready");
  py::class_<rm::memory::Decision<Id>>(m, "Decision", "What a memory step decided.")
      .def_property_readonly("retrieved", [](const rm::memory::Decision<Id>& d) { return ids_to_numpy(d.retrieved); })
      .def_property_readonly("transferred", [](const rm::memory::Decision<Id>& d) { return ids_to_numpy(d.transferred); })
      .def_property_readonly("immune", [](const rm::memory::Decision<Id>& d) { return ids_to_numpy(d.immune); })
      .def_readonly("entered_wm", &rm::memory::Decision<Id>::entered_wm);
  py::class_<PyRegionMemory>(m, "RegionMemory",
                             "The per-keyframe loop (region_memory.hpp) over 2-D pose nodes: graph, clusterer, "
                             "predictor + EMA, working memory with policy region | rtabmap | proximity | unbounded "
                             "(proximity retrieves LTM nodes near the keyframe's position: give positions in a "
                             "global frame, e.g. GNSS or a prior map).")
      .def(py::init([](py::object predictor, const std::string& policy, const py::handle& capacity,
                       const py::handle& stm_size, double grid_cell, double desired_cardinality,
                       double mesh_shape_factor, double radius_upper_bound, const std::string& mode, double epsilon,
                       float ema_alpha, const std::string& labelling) {
             rm::RegionMemoryParams p;
             p.memory.capacity = size_arg(capacity, "capacity");
             p.memory.stm_size = size_arg(stm_size, "stm_size");
             p.memory.grid_cell = grid_cell;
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
             return std::make_unique<PyRegionMemory>(p, std::move(predictor), policy);
           }),
           py::arg("predictor") = py::none(), py::kw_only(), py::arg("policy") = "region", py::arg("capacity") = 50,
           py::arg("stm_size") = 10, py::arg("grid_cell") = 10.0, py::arg("desired_cardinality") = 30.0,
           py::arg("mesh_shape_factor") = 1.0, py::arg("radius_upper_bound") = 40.0, py::arg("mode") = "static",
           py::arg("epsilon") = 1e-9, py::arg("ema_alpha") = 0.9f, py::arg("labelling") = "clustering")
      .def("add_keyframe", &PyRegionMemory::add_keyframe, py::arg("id"), py::arg("position"), py::kw_only(),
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
      .def_property_readonly("pending", &PyRegionMemory::pending)
      .def("region_of", &PyRegionMemory::region_of, py::arg("id"))
      .def("place_of", &PyRegionMemory::place_of, py::arg("id"), "'stm', 'wm' or 'ltm'.")
      .def("sizes", &PyRegionMemory::sizes, "{'stm', 'wm', 'ltm', 'nodes', 'regions'} counts.")
      .def("ema_scores", &PyRegionMemory::ema_scores)
      .def("ids", &PyRegionMemory::ids)
      .def("positions", &PyRegionMemory::positions)
      .def_property_readonly("predictor", &PyRegionMemory::predictor)
      .def_property_readonly("policy", &PyRegionMemory::policy)
      .def_property_readonly("params", &PyRegionMemory::params, "The parameters in force (a loaded memory: the saved ones).")
      .def("memory_ids", &PyRegionMemory::ids_in, py::arg("place"),
           "Ids of the nodes in 'stm' (oldest first), 'wm' or 'ltm' (graph order), int64.")
      .def("weight_of", &PyRegionMemory::weight_of, py::arg("id"))
      .def_property_readonly("last_loop_closure", &PyRegionMemory::last_loop_closure,
                             "Node of the step that last accepted a loop closure (None before any).")
      .def("memory_state", &PyRegionMemory::memory_state,
           "The working memory's state as its regionmem.memory/1 document (a dict).")
      .def("save", &PyRegionMemory::save, py::arg("path"),
           "Writes the whole state (graph, regions, predictor + EMA, working memory) atomically as one "
           "regionmem.session/2 document, the file C++ RegionMemory::save writes. ValueError while a keyframe "
           "is pending, for prediction labelling, or for a predictor without a JSON document "
           "(CallablePredictor, ContinualRegionPredictor); OSError when the file cannot be written.")
      .def("to_json", &PyRegionMemory::to_json, "The regionmem.session/2 document of save() as a str.")
      .def_static(
          "load",
          [](const std::string& path, const std::string& policy, const py::object& predictor) {
            return PyRegionMemory::load_with(path, policy, predictor);
          },
          py::arg("path"), py::kw_only(), py::arg("policy") = "region", py::arg("predictor") = py::none(),
          "Reads a regionmem.session/2 file (written by save() or by C++ RegionMemory::save) under `policy` "
          "(policies are code, not state). The predictor is rebuilt from its document's schema "
          "(adaptive -> DefaultRegionPredictor, mlp, centroid, knn) unless `predictor` is given: it then "
          "replaces the saved model (e.g. a CallablePredictor). OSError / FormatError (path: part: ...).")
      .def_static(
          "from_json",
          [](const std::string& text, const std::string& policy, const py::object& predictor) {
            return PyRegionMemory::load_with(rm::io::parse_json(text), policy, predictor);
          },
          py::arg("text"), py::kw_only(), py::arg("policy") = "region", py::arg("predictor") = py::none(),
          "load() from a document in a str.");
}
