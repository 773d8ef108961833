// SPDX-License-Identifier: BSD-3-Clause
// regionmem: JSON save/load of the shipped region predictors (nlohmann-json ADL hooks).
//
// `nlohmann::json j = model;` and `j.get<MlpRegionPredictor>()` work for MlpRegionPredictor,
// CentroidRegionPredictor and KnnRegionPredictor; io::save_predictor / io::load_predictor<T> do
// the same with files. Loading checks the schema tag and every shape; a bad document throws
// format_error naming what is wrong. Round trip is exact (floats are written with enough digits).
//
// MLP document, schema io::mlp_schema (also the export format for a head trained in PyTorch):
//   {
//     "schema": mlp_schema,
//     "input_dimension": D,
//     "regions": [r_0, ..., r_{R-1}],            // region id of output row i, strictly ascending
//     "l2_normalize": false,                     // optional (default false): x <- x / |x| first
//     "standardize": null | {"mean": [D floats], "scale": [D floats]},   // x' = (x - mean) / scale
//     "activation": "relu", "output": "sigmoid",
//     "layers": [ {"weight": [[in floats] x out rows], "bias": [out floats]}, ... ],
//     "config": { MlpConfig fields }               // optional, informational (used by a later fit)
//   }
//   From torch: for each nn.Linear `lin` of an nn.Sequential(Linear, ReLU, ..., Linear) in order,
//   {"weight": lin.weight.tolist(), "bias": lin.bias.tolist()} (weight is out × in, row-major);
//   the last Linear has R outputs and no activation (the sigmoid is applied by regionmem).
// Centroid: {"schema": centroid_schema, "regions": [...], "centroids": [[D floats] per region]}.
// kNN:      {"schema": knn_schema, "k": k, "labels": [region per sample], "samples": [[D floats]...]}.
// Adaptive (the default model, predict/adaptive.hpp), read strictly (an unknown or missing field is
// a format_error):
//   {"schema": adaptive_schema,
//    "config": {"k": k, "temperature": T, "prior_weight": w, "budget": b},  // budget optional on read
//                                                       // (absent: 0, every sample, as before it existed)
//    "labels": [region per sample], "samples": [[D floats] per sample],   // standardised, unit rows
//    "training_mean": [D], "training_scale": [D],                         // doubles, scale > 0
//    "condition": {"count": n, "sum": [D], "sum_squares": [D]}}            // the current condition
// Binary kNN (predict/binary.hpp), read strictly like the adaptive model:
//   {"schema": binary_knn_schema, "config": {"k": k, "temperature": T, "budget": b}, "bits": B,
//    "labels": [region per sample], "samples": [[⌈B / 64⌉ unsigned 64-bit words] per sample]}
#pragma once

#include <concepts>
#include <cstdint>
#include <fstream>
#include <initializer_list>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "regionmem/core/error.hpp"
#include "regionmem/io/detail/text.hpp"
#include "regionmem/io/json.hpp"
#include "regionmem/predict/adaptive.hpp"
#include "regionmem/predict/baselines.hpp"
#include "regionmem/predict/binary.hpp"
#include "regionmem/predict/mlp.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io::detail {

inline const nlohmann::json& field(const nlohmann::json& j, const char* key) {
  if (!j.contains(key)) throw format_error(std::string("missing field \"") + key + "\"");
  return j[key];
}

inline std::vector<float> float_array(const nlohmann::json& j, const std::string& what) {
  if (!j.is_array()) throw format_error(what + " is not an array");
  std::vector<float> v;
  v.reserve(j.size());
  for (std::size_t i = 0; i < j.size(); ++i)
    v.push_back(real_from_json<float>(j[i], what + "[" + std::to_string(i) + "]"));
  return v;
}

inline Eigen::VectorXf vector_of(const nlohmann::json& j, const std::string& what) {
  const std::vector<float> v = float_array(j, what);
  return Eigen::Map<const Eigen::VectorXf>(v.data(), static_cast<Eigen::Index>(v.size()));
}

/// Rows of equal length (cols > 0 when rows > 0).
template <class Matrix>
Matrix matrix_of(const nlohmann::json& j, const std::string& what) {
  if (!j.is_array()) throw format_error(what + " is not an array of rows");
  const auto rows = static_cast<Eigen::Index>(j.size());
  Matrix m;
  for (Eigen::Index r = 0; r < rows; ++r) {
    const std::vector<float> row = float_array(j[static_cast<std::size_t>(r)], what + " row " + std::to_string(r));
    if (r == 0) m.resize(rows, static_cast<Eigen::Index>(row.size()));
    if (static_cast<Eigen::Index>(row.size()) != m.cols())
      throw format_error(what + " row " + std::to_string(r) + " has " + std::to_string(row.size()) +
                         " values, expected " + std::to_string(m.cols()));
    for (Eigen::Index c = 0; c < m.cols(); ++c) m(r, c) = row[static_cast<std::size_t>(c)];
  }
  return m;
}

template <class Matrix>
nlohmann::json rows_of(const Matrix& m) {
  nlohmann::json a = nlohmann::json::array();
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    nlohmann::json row = nlohmann::json::array();
    for (Eigen::Index c = 0; c < m.cols(); ++c) row.push_back(m(r, c));
    a.push_back(std::move(row));
  }
  return a;
}

inline nlohmann::json array_of(const Eigen::VectorXf& v) {
  nlohmann::json a = nlohmann::json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v(i));
  return a;
}

inline std::vector<RegionId> regions_of(const nlohmann::json& j, const std::string& what) {
  if (!j.is_array()) throw format_error(what + " is not an array");
  std::vector<RegionId> out;
  for (const auto& x : j) {
    const auto r = x.is_number_integer() ? integer_from_json<std::uint64_t>(x, what) : std::uint64_t{no_region};
    if (r >= std::uint64_t{no_region}) throw format_error(what + " holds an invalid region id: " + x.dump());
    out.push_back(static_cast<RegionId>(r));
  }
  return out;
}

/// Runs `f`, turning the library's own argument errors into format_error (the document is bad).
template <class F>
void as_format_error(std::string_view what, F&& f) {
  try {
    f();
  } catch (const format_error&) {
    throw;
  } catch (const error& e) {
    throw format_error(std::string(what) + ": " + e.what());
  } catch (const nlohmann::json::exception& e) {
    throw format_error(std::string(what) + ": " + e.what());
  }
}

/// Throws format_error when `j` is not an object or holds a key outside `allowed`.
inline void only_keys(const nlohmann::json& j, std::initializer_list<const char*> allowed, const std::string& what) {
  if (!j.is_object()) throw format_error(what + " is not an object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    bool ok = false;
    for (const char* a : allowed) ok = ok || it.key() == a;
    if (!ok) throw format_error(what + ": unknown field \"" + it.key() + "\"");
  }
}

inline Eigen::VectorXd double_vector_of(const nlohmann::json& j, const std::string& what) {
  if (!j.is_array()) throw format_error(what + " is not an array");
  Eigen::VectorXd v(static_cast<Eigen::Index>(j.size()));
  for (std::size_t i = 0; i < j.size(); ++i)
    v(static_cast<Eigen::Index>(i)) = real_from_json<double>(j[i], what + "[" + std::to_string(i) + "]");
  return v;
}

inline nlohmann::json array_of(const Eigen::VectorXd& v) {
  nlohmann::json a = nlohmann::json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v(i));
  return a;
}

}  // namespace io::detail

namespace predict {

inline void to_json(nlohmann::json& j, const MlpConfig& c) {
  j = {{"hidden", c.hidden},
       {"learning_rate", c.learning_rate},
       {"batch_size", c.batch_size},
       {"max_epochs", c.max_epochs},
       {"patience", c.patience},
       {"lr_decay", c.lr_decay},
       {"min_learning_rate", c.min_learning_rate},
       {"plateau_threshold", c.plateau_threshold},
       {"focal_gamma", c.focal_gamma},
       {"class_balance_beta", c.class_balance_beta},
       {"weight_decay", c.weight_decay},
       {"input_noise", c.input_noise},
       {"l2_normalize", c.l2_normalize},
       {"standardize", c.standardize},
       {"seed", c.seed}};
}

inline void from_json(const nlohmann::json& j, MlpConfig& c) {
  io::detail::as_format_error("MlpConfig", [&] {
    MlpConfig out;
    if (!j.is_object()) throw format_error("MlpConfig is not an object");
    auto get = [&](const char* k, auto& v) {
      using T = std::remove_cvref_t<decltype(v)>;
      const auto it = j.find(k);
      if (it == j.end()) return;
      const std::string where = std::string("MlpConfig.") + k;
      if constexpr (std::is_same_v<T, bool>) {
        if (!it->is_boolean()) throw format_error(where + ": expected a boolean");
        v = it->template get<bool>();
      } else if constexpr (std::is_integral_v<T>) {
        v = io::detail::integer_from_json<T>(*it, where);
      } else if constexpr (std::is_floating_point_v<T>) {
        v = io::detail::real_from_json<T>(*it, where);
      } else {  // std::vector<std::size_t> hidden
        if (!it->is_array()) throw format_error(where + ": expected an array of integers");
        T out_v;
        for (std::size_t i = 0; i < it->size(); ++i)
          out_v.push_back(
              io::detail::integer_from_json<typename T::value_type>((*it)[i], where + "[" + std::to_string(i) + "]"));
        v = std::move(out_v);
      }
    };
    get("hidden", out.hidden);
    get("learning_rate", out.learning_rate);
    get("batch_size", out.batch_size);
    get("max_epochs", out.max_epochs);
    get("patience", out.patience);
    get("lr_decay", out.lr_decay);
    get("min_learning_rate", out.min_learning_rate);
    get("plateau_threshold", out.plateau_threshold);
    get("focal_gamma", out.focal_gamma);
    get("class_balance_beta", out.class_balance_beta);
    get("weight_decay", out.weight_decay);
    get("input_noise", out.input_noise);
    get("l2_normalize", out.l2_normalize);
    get("standardize", out.standardize);
    get("seed", out.seed);
    MlpRegionPredictor::check_config(out);
    c = std::move(out);
  });
}

inline void to_json(nlohmann::json& j, const MlpRegionPredictor& m) {
  nlohmann::json layers = nlohmann::json::array();
  for (const auto& L : m.layers())
    layers.push_back({{"weight", io::detail::rows_of(L.weight)}, {"bias", io::detail::array_of(L.bias)}});
  j = {{"schema", io::mlp_schema}, {"input_dimension", m.dimension()},
       {"regions", m.regions()},   {"l2_normalize", m.input_l2_normalized()},
       {"standardize", nullptr},   {"activation", "relu"},
       {"output", "sigmoid"},      {"layers", std::move(layers)},
       {"config", m.config}};
  if (m.input_mean().size() > 0)
    j["standardize"] = {{"mean", io::detail::array_of(m.input_mean())},
                        {"scale", io::detail::array_of(m.input_scale())}};
}

inline void from_json(const nlohmann::json& j, MlpRegionPredictor& m) {
  io::check_schema(j, "MLP predictor", {io::mlp_schema});
  io::detail::as_format_error(io::mlp_schema, [&] {
    const auto& fj = [&](const char* k) -> const nlohmann::json& { return io::detail::field(j, k); };
    if (fj("activation") != "relu" || fj("output") != "sigmoid")
      throw format_error("only activation \"relu\" and output \"sigmoid\" are supported");
    std::vector<RegionId> regions = io::detail::regions_of(fj("regions"), "regions");
    const auto& lj = fj("layers");
    // The document of an unfitted model (what to_json writes before fit()): no layers, input
    // dimension 0, no regions, no standardization. It loads as an unfitted model with its config.
    if (lj.is_array() && lj.empty() && regions.empty() && fj("standardize").is_null() &&
        io::detail::integer_from_json<std::size_t>(fj("input_dimension"), "input_dimension") == 0) {
      MlpRegionPredictor out;
      if (j.contains("config")) out.config = j["config"].get<MlpConfig>();
      m = std::move(out);
      return;
    }
    if (!lj.is_array() || lj.empty()) throw format_error("\"layers\" is not a non-empty array");
    std::vector<MlpLayer> layers;
    for (std::size_t l = 0; l < lj.size(); ++l) {
      const std::string what = "layers[" + std::to_string(l) + "]";
      MlpLayer L;
      L.weight = io::detail::matrix_of<Eigen::MatrixXf>(io::detail::field(lj[l], "weight"), what + ".weight");
      L.bias = io::detail::vector_of(io::detail::field(lj[l], "bias"), what + ".bias");
      layers.push_back(std::move(L));
    }
    const auto dim = io::detail::integer_from_json<std::size_t>(fj("input_dimension"), "input_dimension");
    if (static_cast<std::size_t>(layers.front().weight.cols()) != dim)
      throw format_error("input_dimension " + std::to_string(dim) + " but layers[0].weight has " +
                         std::to_string(layers.front().weight.cols()) + " columns");
    Eigen::VectorXf mean, scale;
    if (!fj("standardize").is_null()) {
      mean = io::detail::vector_of(io::detail::field(fj("standardize"), "mean"), "standardize.mean");
      scale = io::detail::vector_of(io::detail::field(fj("standardize"), "scale"), "standardize.scale");
    }
    bool l2 = false;
    if (j.contains("l2_normalize")) {
      if (!j["l2_normalize"].is_boolean()) throw format_error("\"l2_normalize\" is not a boolean");
      l2 = j["l2_normalize"].get<bool>();
    }
    MlpRegionPredictor out;
    if (j.contains("config")) out.config = j["config"].get<MlpConfig>();
    out.set_parameters(std::move(regions), std::move(layers), std::move(mean), std::move(scale), l2);
    m = std::move(out);
  });
}

inline void to_json(nlohmann::json& j, const CentroidRegionPredictor& m) {
  j = {{"schema", io::centroid_schema}, {"regions", m.regions()}, {"centroids", io::detail::rows_of(m.centroids())}};
}

inline void from_json(const nlohmann::json& j, CentroidRegionPredictor& m) {
  io::check_schema(j, "centroid predictor", {io::centroid_schema});
  io::detail::as_format_error(io::centroid_schema, [&] {
    CentroidRegionPredictor out;
    out.set_state(io::detail::regions_of(io::detail::field(j, "regions"), "regions"),
                  io::detail::matrix_of<DescriptorMatrix>(io::detail::field(j, "centroids"), "centroids"));
    m = std::move(out);
  });
}

inline void to_json(nlohmann::json& j, const KnnRegionPredictor& m) {
  j = {{"schema", io::knn_schema}, {"k", m.k}, {"labels", m.labels()}, {"samples", io::detail::rows_of(m.samples())}};
}

inline void from_json(const nlohmann::json& j, KnnRegionPredictor& m) {
  io::check_schema(j, "kNN predictor", {io::knn_schema});
  io::detail::as_format_error(io::knn_schema, [&] {
    KnnRegionPredictor out(io::detail::integer_from_json<std::size_t>(io::detail::field(j, "k"), "k"));
    if (out.k == 0) throw format_error("k is 0");
    out.set_state(io::detail::regions_of(io::detail::field(j, "labels"), "labels"),
                  io::detail::matrix_of<DescriptorMatrix>(io::detail::field(j, "samples"), "samples"));
    m = std::move(out);
  });
}

/// The condition statistics, as the "condition" member of the adaptive model's document (the
/// SQLite store writes them alone in this form when only they changed; io::condition_to_json).
inline void to_json(nlohmann::json& j, const ConditionStatistics& c) {
  j = {{"count", c.count}, {"sum", io::detail::array_of(c.sum)}, {"sum_squares", io::detail::array_of(c.sum_squares)}};
}

/// Reads what to_json wrote, strictly (format_error naming the field); the sizes are checked by
/// the model's set_state.
inline void from_json(const nlohmann::json& j, ConditionStatistics& c) {
  io::detail::only_keys(j, {"count", "sum", "sum_squares"}, "condition");
  ConditionStatistics out;
  out.count = io::detail::integer_from_json<std::uint64_t>(io::detail::field(j, "count"), "condition.count");
  out.sum = io::detail::double_vector_of(io::detail::field(j, "sum"), "condition.sum");
  out.sum_squares = io::detail::double_vector_of(io::detail::field(j, "sum_squares"), "condition.sum_squares");
  c = std::move(out);
}

inline void to_json(nlohmann::json& j, const AdaptiveConfig& c) {
  j = {{"k", c.k}, {"temperature", c.temperature}, {"prior_weight", c.prior_weight}, {"budget", c.budget}};
}

inline void from_json(const nlohmann::json& j, AdaptiveConfig& c) {
  io::detail::as_format_error("AdaptiveConfig", [&] {
    io::detail::only_keys(j, {"k", "temperature", "prior_weight", "budget"}, "config");
    AdaptiveConfig out;
    out.k = io::detail::integer_from_json<std::size_t>(io::detail::field(j, "k"), "config.k");
    out.temperature = io::detail::real_from_json<float>(io::detail::field(j, "temperature"), "config.temperature");
    out.prior_weight = io::detail::real_from_json<double>(io::detail::field(j, "prior_weight"), "config.prior_weight");
    // Documents written before the budget existed hold every training sample: refits keep all.
    out.budget = j.contains("budget") ? io::detail::integer_from_json<std::size_t>(j.at("budget"), "config.budget") : 0;
    out.validate();
    c = out;
  });
}

// Templates (like the model), so that a translation unit that does not save or load the adaptive
// model does not compile its members.
template <class Lazy>
void to_json(nlohmann::json& j, const BasicAdaptiveRegionPredictor<Lazy>& m) {
  j = {{"schema", io::adaptive_schema},
       {"config", m.config()},
       {"labels", m.labels()},
       {"samples", io::detail::rows_of(m.samples())},
       {"training_mean", io::detail::array_of(m.training_mean())},
       {"training_scale", io::detail::array_of(m.training_scale())},
       {"condition", m.condition()}};
}

template <class Lazy>
void from_json(const nlohmann::json& j, BasicAdaptiveRegionPredictor<Lazy>& m) {
  io::check_schema(j, "adaptive predictor", {io::adaptive_schema});
  io::detail::as_format_error(io::adaptive_schema, [&] {
    io::detail::only_keys(j, {"schema", "config", "labels", "samples", "training_mean", "training_scale", "condition"},
                          std::string(io::adaptive_schema));
    BasicAdaptiveRegionPredictor<Lazy> out(io::detail::field(j, "config").get<AdaptiveConfig>());
    ConditionStatistics cond;
    from_json(io::detail::field(j, "condition"), cond);
    auto labels = io::detail::regions_of(io::detail::field(j, "labels"), "labels");
    auto samples = io::detail::matrix_of<DescriptorMatrix>(io::detail::field(j, "samples"), "samples");
    auto mean = io::detail::double_vector_of(io::detail::field(j, "training_mean"), "training_mean");
    auto scale = io::detail::double_vector_of(io::detail::field(j, "training_scale"), "training_scale");
    // The document of an unfitted model (what to_json writes before fit()): everything empty. It
    // loads as an unfitted model with its config; anything else goes through set_state's checks.
    if (labels.empty() && samples.size() == 0 && mean.size() == 0 && scale.size() == 0 && cond.count == 0 &&
        cond.sum.size() == 0 && cond.sum_squares.size() == 0) {
      m = std::move(out);
      return;
    }
    out.set_state(std::move(labels), std::move(samples), std::move(mean), std::move(scale), std::move(cond));
    m = std::move(out);
  });
}

inline void to_json(nlohmann::json& j, const BinaryKnnConfig& c) {
  j = {{"k", c.k}, {"temperature", c.temperature}, {"budget", c.budget}};
}

inline void from_json(const nlohmann::json& j, BinaryKnnConfig& c) {
  io::detail::as_format_error("BinaryKnnConfig", [&] {
    io::detail::only_keys(j, {"k", "temperature", "budget"}, "config");
    BinaryKnnConfig out;
    out.k = io::detail::integer_from_json<std::size_t>(io::detail::field(j, "k"), "config.k");
    out.temperature = io::detail::real_from_json<float>(io::detail::field(j, "temperature"), "config.temperature");
    out.budget = io::detail::integer_from_json<std::size_t>(io::detail::field(j, "budget"), "config.budget");
    out.validate();
    c = out;
  });
}

template <class Lazy>
void to_json(nlohmann::json& j, const BasicBinaryKnnRegionPredictor<Lazy>& m) {
  nlohmann::json samples = nlohmann::json::array();
  for (std::size_t i = 0; i < m.size(); ++i) {
    const auto d = m.sample(i);
    samples.push_back(std::vector<std::uint64_t>(d.words.begin(), d.words.end()));
  }
  j = {{"schema", io::binary_knn_schema},
       {"config", m.config()},
       {"bits", m.dimension()},
       {"labels", m.labels()},
       {"samples", std::move(samples)}};
}

template <class Lazy>
void from_json(const nlohmann::json& j, BasicBinaryKnnRegionPredictor<Lazy>& m) {
  io::check_schema(j, "binary kNN predictor", {io::binary_knn_schema});
  io::detail::as_format_error(io::binary_knn_schema, [&] {
    io::detail::only_keys(j, {"schema", "config", "bits", "labels", "samples"}, std::string(io::binary_knn_schema));
    BasicBinaryKnnRegionPredictor<Lazy> out(io::detail::field(j, "config").get<BinaryKnnConfig>());
    const auto bits = io::detail::integer_from_json<std::size_t>(io::detail::field(j, "bits"), "bits");
    auto labels = io::detail::regions_of(io::detail::field(j, "labels"), "labels");
    const auto& rows = io::detail::field(j, "samples");
    if (!rows.is_array()) throw format_error("samples: expected an array");
    // The document of an unfitted model (what to_json writes before fit()): it loads as one.
    if (bits == 0 && labels.empty() && rows.empty()) {
      m = std::move(out);
      return;
    }
    if (bits == 0) throw format_error("bits is 0");
    const std::size_t w = predict::binary_words(bits);
    std::vector<std::uint64_t> words;
    words.reserve(rows.size() * w);
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const std::string where = "samples[" + std::to_string(i) + "]";
      if (!rows[i].is_array() || rows[i].size() != w)
        throw format_error(where + ": expected " + std::to_string(w) + " words");
      for (std::size_t k = 0; k < w; ++k)
        words.push_back(
            io::detail::integer_from_json<std::uint64_t>(rows[i][k], where + "[" + std::to_string(k) + "]"));
    }
    out.set_state(std::move(labels), bits, std::move(words));
    m = std::move(out);
  });
}

}  // namespace predict

namespace io {

/// A predictor whose condition statistics can change alone (predict::DefaultRegionPredictor:
/// observe(), new_condition()).
template <class P>
concept has_condition_statistics = requires(const P& p) {
  { p.condition() } -> std::convertible_to<const predict::ConditionStatistics&>;
};

/// p's condition statistics as its own document writes them (the member "condition"); null for
/// a predictor without them.
template <class P>
[[nodiscard]] nlohmann::json condition_to_json(const P& p) {
  if constexpr (has_condition_statistics<P>)
    return nlohmann::json(p.condition());
  else
    return nullptr;
}

/// Replaces p's condition statistics by those condition_to_json wrote. Throws format_error for a
/// malformed member, for statistics that do not fit the model (set_state's checks), or for a
/// predictor without condition statistics; p is unchanged then.
template <class P>
void condition_from_json(P& p, const nlohmann::json& j) {
  if constexpr (has_condition_statistics<P>) {
    detail::as_format_error("condition", [&] {
      auto c = j.get<predict::ConditionStatistics>();
      p.set_state(p.labels(), p.samples(), p.training_mean(), p.training_scale(), std::move(c));
    });
  } else {
    throw format_error("condition statistics for a predictor without them");
  }
}

/// Writes a shipped predictor as JSON, atomically (io/json.hpp write_file_atomic). Throws io_error
/// when the file cannot be written; the previous file is then intact.
template <class Model>
void save_predictor(const std::string& path, const Model& model) {
  write_file_atomic(path, nlohmann::json(model).dump() + "\n");  // a failed save keeps the old file
}

/// Reads a predictor written by save_predictor (or exported from PyTorch, see above).
/// Throws io_error, parse_error (not JSON) or format_error (wrong schema or shapes).
template <class Model>
[[nodiscard]] Model load_predictor(const std::string& path) {
  const nlohmann::json j = read_json_file(path);  // parse_error with the line, also for 1e400
  return j.get<Model>();
}

}  // namespace io
REGIONMEM_END_NAMESPACE
