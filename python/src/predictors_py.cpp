// SPDX-License-Identifier: BSD-3-Clause
// regionmem's Python bindings: the predictors (the paper's MLP head, the shipped default model,
// the centroid and kNN baselines, the continual model, a Python callable), TrainingProgress, the
// EMA and the accuracy metrics; AnyPredictor's JSON dispatch on the document's schema.
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "any_predictor.hpp"
#include "bindings.hpp"
#include "numpy_py.hpp"
#include "regionmem/io/json.hpp"
#include "regionmem/io/predict_json.hpp"
#include "regionmem/io/schemas.hpp"
#include "regionmem/predict/ema.hpp"
#include "regionmem/predict/metrics.hpp"
#include "regionmem/predict/registry.hpp"

namespace regionmem_py {

void to_json(nlohmann::json& j, const AnyPredictor& p) {
  j = p.impl_ ? p.impl_->document() : nlohmann::json(Centroid{});
}

/// The Python name of bound class T ("MlpRegionPredictor", ...).
template <class T>
std::string python_name() {
  return py::str(py::type::of<T>().attr("__name__"));
}

// Dispatches on the document's schema to the registered predictor (predict/registry.hpp) that
// writes it, to rebuild the model it describes; format_error for any other.
void from_json(const nlohmann::json& j, AnyPredictor& p) {
  std::vector<std::string_view> schemas;
  rm::predict::for_each_predictor([&](const auto& e) { schemas.push_back(e.schema); });
  const auto schema = rm::io::check_schema(j, "predictor", schemas);
  rm::predict::for_each_predictor([&](const auto& e) {
    using T = typename std::remove_cvref_t<decltype(e)>::type;
    if (e.schema == schema) p.impl_ = std::make_shared<Held<T>>(std::make_shared<T>(j.get<T>()), python_name<T>());
  });
}

AnyPredictor any_predictor(const py::object& o) {
  if (o.is_none()) return {};
  AnyPredictor out;
  bool found = false;
  auto hold = [&]<class T>(std::type_identity<T>) {
    if (found || !py::isinstance<T>(o)) return;
    out = AnyPredictor(std::make_shared<Held<T>>(o.cast<std::shared_ptr<T>>(), python_name<T>()));
    found = true;
  };
  rm::predict::for_each_predictor(
      [&](const auto& e) { hold(std::type_identity<typename std::remove_cvref_t<decltype(e)>::type>{}); });
  hold(std::type_identity<Continual>{});
  if (found) return out;
  if (py::isinstance<CallablePredictor>(o)) return AnyPredictor(o.cast<std::shared_ptr<CallablePredictor>>());
  std::string expected;
  rm::predict::for_each_predictor([&](const auto& e) {
    expected += python_name<typename std::remove_cvref_t<decltype(e)>::type>() + ", ";
  });
  throw rm::invalid_argument("predictor: expected a regionmem predictor (" + expected + python_name<Continual>() +
                             ") or a CallablePredictor");
}

namespace {

// ---------------------------------------------------------------- JSON helpers
template <class T>
void bind_json(py::class_<T, std::shared_ptr<T>>& c) {
  c.def(
      "to_json", [](const T& m) { return nlohmann::json(m).dump(); }, "The model as a JSON document (str).");
  c.def_static(
      "from_json", [](const std::string& text) { return std::make_shared<T>(rm::io::parse_json(text).get<T>()); },
      py::arg("text"), "A model from a JSON document (str); FormatError when malformed.");
  c.def(
      "save", [](const T& m, const std::string& path) { rm::io::save_predictor(path, m); }, py::arg("path"),
      "Writes the model as JSON, atomically (OSError when the file cannot be written).");
  c.def_static(
      "load", [](const std::string& path) { return std::make_shared<T>(rm::io::load_predictor<T>(path)); },
      py::arg("path"), "Reads a model written by save() (or exported from PyTorch for the MLP).");
}

// predict / predict_many / fit shared by the shipped predictors.
template <class T, class Cls>
void bind_predictor_common(Cls& c) {
  c.def_property_readonly(
      "dimension", [](const T& m) { return m.dimension(); }, "Descriptor dimension D (0 before fit).");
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
      py::arg("descriptors"), "Scores of every row of an (N, D) array: (regions uint32 (R,), scores float32 (N, R)).");
  c.def_property_readonly(
      "regions", [](const T& m) { return to_numpy(std::vector<rm::RegionId>(m.regions())); },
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

void bind_training_progress(py::module_& m) {
  py::class_<rm::predict::TrainingProgress>(m, "TrainingProgress", "What a fit reports after every epoch.")
      .def_readonly("epoch", &rm::predict::TrainingProgress::epoch)
      .def_readonly("max_epochs", &rm::predict::TrainingProgress::max_epochs)
      .def_readonly("loss", &rm::predict::TrainingProgress::loss)
      .def_readonly("best_loss", &rm::predict::TrainingProgress::best_loss)
      .def_readonly("learning_rate", &rm::predict::TrainingProgress::learning_rate);
}

py::class_<Mlp, std::shared_ptr<Mlp>> bind_mlp(py::module_& m) {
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
              } else if (k == "learning_rate")
                c.learning_rate = py::cast<float>(v);
              else if (k == "batch_size")
                c.batch_size = size_arg(v, "batch_size");
              else if (k == "max_epochs")
                c.max_epochs = size_arg(v, "max_epochs");
              else if (k == "patience")
                c.patience = size_arg(v, "patience");
              else if (k == "lr_decay")
                c.lr_decay = py::cast<float>(v);
              else if (k == "min_learning_rate")
                c.min_learning_rate = py::cast<float>(v);
              else if (k == "plateau_threshold")
                c.plateau_threshold = py::cast<float>(v);
              else if (k == "focal_gamma")
                c.focal_gamma = py::cast<float>(v);
              else if (k == "class_balance_beta")
                c.class_balance_beta = py::cast<float>(v);
              else if (k == "weight_decay")
                c.weight_decay = py::cast<float>(v);
              else if (k == "input_noise")
                c.input_noise = py::cast<float>(v);
              else if (k == "l2_normalize")
                c.l2_normalize = py::cast<bool>(v);
              else if (k == "standardize")
                c.standardize = py::cast<bool>(v);
              else if (k == "seed")
                c.seed = py::cast<std::uint64_t>(v);
              else
                throw rm::invalid_argument("MlpRegionPredictor: unknown option '" + k + "'");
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
  return mlp;
}

// The MLP's parameters in and out, as torch's nn.Linear lays them out.
void bind_mlp_parameters(py::class_<Mlp, std::shared_ptr<Mlp>>& mlp) {
  mlp.def_property_readonly(
      "layers",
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
}

void bind_default(py::module_& m) {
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
  ad.def(
      "observe", [](Adaptive& self, const FloatIn& d) { self.observe(vector_span(d, "observe")); },
      py::arg("descriptor"), "Adds an unlabelled descriptor of the current condition to its statistics.");
  ad.def("new_condition", &Adaptive::new_condition, "Forgets the current condition's statistics.");
  m.attr("AdaptiveRegionPredictor") = ad;
}

void bind_baselines(py::module_& m) {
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
}

void bind_continual(py::module_& m) {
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
  co.def(
      "add",
      [](Continual& self, Id node, const FloatIn& d, rm::RegionId r) { self.add(node, vector_span(d, "add"), r); },
      py::arg("node"), py::arg("descriptor"), py::arg("region"));
  co.def(
      "observe", [](Continual& self, const FloatIn& d) { self.observe(vector_span(d, "observe")); },
      py::arg("descriptor"));
  co.def("apply", &Continual::apply, py::arg("changes"));
  co.def("refresh", &Continual::refresh);
  co.def("__len__", &Continual::size);
  co.def_property("condition", &Continual::condition, &Continual::set_condition);
  co.def("samples_of", &Continual::samples_of, py::arg("region"));
}

void bind_callable(py::module_& m) {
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
          [](const CallablePredictor& self, const FloatIn& d) {
            return scores_to_numpy(self.predict(vector_span(d, "predict")));
          },
          py::arg("descriptor"));
}

void bind_ema(py::module_& m) {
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
      .def_property_readonly("scores",
                             [](const rm::predict::EmaFilter& self) { return scores_to_numpy(self.scores()); })
      .def("reset", &rm::predict::EmaFilter::reset);
}

void bind_metrics(py::module_& m) {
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
        if (truths.ndim() != 1) throw rm::invalid_argument("top_k_accuracy: truths must be 1-D");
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
}

}  // namespace

/// The registry (predict/registry.hpp) as module attributes: `predictors` (names, in order),
/// `predictor_types` (name -> class), `replay_predictors` (the names the replays train).
void bind_registry(py::module_& m) {
  py::dict types;
  rm::predict::for_each_predictor([&](const auto& e) {
    types[py::str(std::string(e.name))] = py::type::of<typename std::remove_cvref_t<decltype(e)>::type>();
  });
  m.attr("predictors") = rm::predict::predictor_names();
  m.attr("predictor_types") = types;
  m.attr("replay_predictors") = rm::predict::predictor_names(rm::predict::in_replay);
}

void bind_predictors(py::module_& m) {
  bind_training_progress(m);
  auto mlp = bind_mlp(m);
  bind_mlp_parameters(mlp);
  bind_default(m);
  bind_baselines(m);
  bind_continual(m);
  bind_callable(m);
  bind_ema(m);
  bind_metrics(m);
  bind_registry(m);
}

}  // namespace regionmem_py
