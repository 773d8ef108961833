// SPDX-License-Identifier: BSD-3-Clause
// regionmem's Python bindings: AnyPredictor, a type-erased RegionPredictor. It holds one of the
// bound predictor objects (shared with Python, so `rm.predictor.fit(...)` refits the model the
// memory uses) or a Python callable (CallablePredictor), so each policy of the facade is
// instantiated once, not once per predictor. Its JSON is the held model's own document
// (the schema of its predict/registry.hpp entry); loading dispatches on the document's schema
// (predictors_py.cpp), so a session saved in Python loads in C++ as
// RegionMemory<PoseNode2d, ThatPredictor, Policy> and the other way round. A CallablePredictor and
// the continual model have no document: saving them is refused (ValueError naming the reason).
#pragma once

#include <pybind11/pybind11.h>

#include <cmath>
#include <cstddef>
#include <memory>
#include <span>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "numpy_py.hpp"
#include "regionmem/clustering/changes.hpp"
#include "regionmem/predict/adaptive.hpp"
#include "regionmem/predict/baselines.hpp"
#include "regionmem/predict/continual.hpp"
#include "regionmem/predict/mlp.hpp"
#include "regionmem/predict/region_predictor.hpp"
#include "regionmem/region_memory.hpp"  // detail::predictor_ready / append_changes_to

namespace regionmem_py {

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
  Held(std::shared_ptr<T> m, std::string n) : model(std::move(m)), name(std::move(n)) {}
  std::shared_ptr<T> model;
  std::string name;  ///< the Python class name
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
      throw rm::invalid_argument("RegionMemory.save: the predictor is a " + name +
                                 ", which has no JSON document (regionmem ships none for it); use a model with "
                                 "one (regionmem.predictor_types)");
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

/// The predictor argument of RegionMemory: None, a bound model or a CallablePredictor
/// (predictors_py.cpp); ValueError for anything else.
AnyPredictor any_predictor(const py::object& o);

}  // namespace regionmem_py
