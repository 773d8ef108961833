// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the one list of the shipped region predictors, by name — what every program, binding
// and dispatcher that takes a predictor name iterates (the replay and its GardensPoint mode,
// region-accuracy, bench-scale, the Python module and its schema dispatch of saved models). A new
// predictor is one line in `predictors` below plus its own type and its JSON hooks (to_json /
// from_json writing and checking `schema`); nothing else lists predictor names.
//
//   predict::predictor_name<MlpRegionPredictor>()          -> "mlp"
//   predict::with_predictor<in_replay>("mlp", f)           -> f(NamedPredictor<MlpRegionPredictor, ...>{...})
//   predict::predictor_names(in_replay)                    -> {"default", "mlp"}
//   predict::for_each_predictor(f)                         -> f(entry) for every entry, in order
//
// Every function takes the registry as a last argument (default: `predictors`), so that a host or a
// test can extend it with its own line: `std::tuple_cat(predict::predictors, std::tuple{
// NamedPredictor<MyPredictor, in_replay>{"mine", "", "regionmem-host.mine/1", "my model"}})`.
//
// `uses` says which programs offer the entry (each such program instantiates its work once per
// offered predictor, so the heavy ones offer a subset): in_replay (regionmem-replay's --predictor,
// the Python replays), in_bench_scale (bench-scale's --predictor); region-accuracy and the Python
// module offer every entry.
//
// Errors: with_predictor throws invalid_argument naming the unknown (or not offered) name and the
// offered ones, before f runs. Complexity: O(number of predictors) per lookup.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <tuple>
#include <type_traits>
#include <utility>
#include <vector>

#include "regionmem/core/error.hpp"
#include "regionmem/io/schemas.hpp"
#include "regionmem/predict/adaptive.hpp"
#include "regionmem/predict/baselines.hpp"
#include "regionmem/predict/mlp.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace predict {

/// Which programs offer a registry entry (a bit set; see the header comment).
enum PredictorUses : std::uint8_t {
  in_any = 0,  ///< as a filter: every entry
  in_replay = 1,
  in_bench_scale = 2,
};

/// A predictor with its name (the command-line, report and Python name), the name of its model
/// kind where programs used to print that instead (empty: the name), the schema of its JSON
/// document and a one-line label. `uses`: PredictorUses bits.
template <class Predictor, std::uint8_t Uses = in_any>
struct NamedPredictor {
  std::string_view name;
  std::string_view alias;
  std::string_view schema;
  std::string_view label;
  using type = Predictor;
  static constexpr std::uint8_t uses = Uses;
  /// The alias when it has one, else the name.
  [[nodiscard]] constexpr std::string_view model_name() const { return alias.empty() ? name : alias; }
};

/// The shipped predictors, in the order programs list them.
inline constexpr std::tuple predictors{
    NamedPredictor<DefaultRegionPredictor, in_replay | in_bench_scale>{
        "default", "adaptive", io::adaptive_schema,
        "the shipped default: per-region nearest neighbours in a fixed budget, adapting to the condition"},
    NamedPredictor<MlpRegionPredictor, in_replay>{"mlp", "", io::mlp_schema, "the paper's MLP head"},
    NamedPredictor<CentroidRegionPredictor, in_bench_scale>{"centroid", "", io::centroid_schema,
                                                            "nearest region centroid (cosine)"},
    NamedPredictor<KnnRegionPredictor>{"knn", "", io::knn_schema, "k nearest training samples, majority by region"}};

/// The type of `predictors` (the default registry argument).
using Predictors = std::remove_cv_t<decltype(predictors)>;

/// f(entry) for every entry of `registry` offered by `uses` (every entry for in_any), in order.
template <class F, class Registry = Predictors>
constexpr void for_each_predictor(F&& f, std::uint8_t uses = in_any, const Registry& registry = predictors) {
  std::apply([&](const auto&... p) { ((uses == in_any || (p.uses & uses) != 0 ? f(p) : void()), ...); }, registry);
}

/// The registered name of Predictor; `fallback` when it is not registered.
template <class Predictor, class Registry = Predictors>
[[nodiscard]] constexpr std::string_view predictor_name(std::string_view fallback = {},
                                                        const Registry& registry = predictors) {
  std::string_view out = fallback;
  for_each_predictor(
      [&](const auto& p) {
        if constexpr (std::is_same_v<typename std::remove_cvref_t<decltype(p)>::type, Predictor>) out = p.name;
      },
      in_any, registry);
  return out;
}

/// Every name offered by `uses`, in order.
template <class Registry = Predictors>
[[nodiscard]] std::vector<std::string> predictor_names(std::uint8_t uses = in_any,
                                                       const Registry& registry = predictors) {
  std::vector<std::string> out;
  for_each_predictor([&](const auto& p) { out.emplace_back(p.name); }, uses, registry);
  return out;
}

/// "default, mlp or centroid" (for messages and usage texts; `sep` between all but the last two).
template <class Registry = Predictors>
[[nodiscard]] std::string predictor_names_text(std::uint8_t uses = in_any, const Registry& registry = predictors,
                                               std::string_view sep = ", ", std::string_view last = " or ") {
  const auto names = predictor_names(uses, registry);
  std::string out;
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (i > 0) out += i + 1 == names.size() ? last : sep;
    out += names[i];
  }
  return out;
}

/// Calls f(entry) for the entry offered by `uses` whose name (or alias) is `name`; f is
/// instantiated for the offered entries only. invalid_argument for another name, before f runs.
template <std::uint8_t Uses = in_any, class F, class Registry = Predictors>
void with_predictor(std::string_view name, F&& f, const Registry& registry = predictors) {
  bool found = false;
  std::apply(
      [&](const auto&... p) {
        (
            [&](const auto& e) {
              if constexpr (Uses == in_any || (std::remove_cvref_t<decltype(e)>::uses & Uses) != 0)
                if (!found && (e.name == name || (!e.alias.empty() && e.alias == name))) {
                  found = true;
                  f(e);
                }
            }(p),
            ...);
      },
      registry);
  if (!found)
    throw invalid_argument("unknown predictor '" + std::string(name) + "' (expected " +
                           predictor_names_text(Uses, registry) + ")");
}

}  // namespace predict
REGIONMEM_END_NAMESPACE
