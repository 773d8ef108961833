// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the RegionPredictor concept, its trainable refinement and the training set.
//
// Concept `RegionPredictor` (anything that maps a descriptor to per-region scores; paper §4)
//   Associated types:  descriptor_t<P>, what predict() takes: P::descriptor_type when P declares
//                      one (e.g. predict::BinaryDescriptor, packed bits: predict/binary.hpp), else
//                      std::span<const float>. The facade's descriptor-taking calls take it.
//   Associated values: p.dimension() -> std::size_t, the descriptor dimension D the model expects
//                      (floats, or bits for a binary descriptor; 0 = not fitted yet; predict()
//                      then throws invalid_argument).
//   Valid expressions: p.predict(d) with d a descriptor_t<P> of dimension D
//                      -> std::vector<ScoredRegion>.
//   Invariants: the result holds one entry per region the model knows, in ascending region id,
//               each score finite and in [0, 1] (independent sigmoid-like scores: they need not
//               sum to 1). A region the model does not know scores 0 (score_of() reads it so):
//               a region created after training is absent until the model is retrained.
//               predict() is a const, deterministic function of d; calling it from several
//               threads at once on one object is safe for every model regionmem ships.
//   Failure modes: d.size() != D -> dimension_mismatch; shipped models also reject non-finite
//                  entries (non_finite_value). Nothing changes when predict() throws.
//   Complexity: model-defined; the shipped MLP is O(sum of layer sizes), the baselines O(R·D) and
//               O(N·D).
//   Eigen descriptors: pass descriptor_span(v) (or use the free predict(p, v) overload).
//
// Concept `TrainableRegionPredictor` (a RegionPredictor that learns from (descriptor, region) pairs)
//   Valid expressions: p.fit(s) with s a const TrainingSet&. Afterwards dimension() equals
//                      s.dimension() and the known regions are exactly the distinct s.regions.
//   Failure modes: an empty set -> invalid_argument; the model is unchanged when fit() throws.
//
// A host wraps its own network (TorchScript, ONNX Runtime, TensorRT...) by writing a class with
// these two const members; see examples/usage/wrap_own_network.cpp and docs/concepts.md.
#pragma once

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "regionmem/core/error.hpp"
#include "regionmem/core/types.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace predict {

/// The descriptor type of predictor P (see the file comment): P::descriptor_type, else a float span.
template <class P>
struct descriptor_type_of {
  using type = std::span<const float>;
};
template <class P>
requires requires { typename P::descriptor_type; }
struct descriptor_type_of<P> {
  using type = typename P::descriptor_type;
};
template <class P>
using descriptor_t = typename descriptor_type_of<P>::type;

template <class P>
concept RegionPredictor = requires(const P& p, descriptor_t<P> d) {
  { p.dimension() } -> std::convertible_to<std::size_t>;
  { p.predict(d) } -> std::same_as<std::vector<ScoredRegion>>;
};

/// A contiguous float vector seen as a descriptor span (Eigen::VectorXf, VectorXf::Map, ...).
template <class Derived>
requires(std::same_as<typename Derived::Scalar, float>&& Derived::ColsAtCompileTime == 1)
    [[nodiscard]] std::span<const float> descriptor_span(const Eigen::PlainObjectBase<Derived>& v) noexcept {
  return {v.data(), static_cast<std::size_t>(v.size())};
}

/// p.predict() for an Eigen float vector.
template <RegionPredictor P>
requires std::same_as<descriptor_t<P>, std::span<const float>>
[[nodiscard]] std::vector<ScoredRegion> predict(const P& p, const Eigen::VectorXf& d) {
  return p.predict(descriptor_span(d));
}

/// Score of `region` in a predictor output sorted by ascending region id; 0 when absent.
/// Complexity O(log R).
[[nodiscard]] inline float score_of(std::span<const ScoredRegion> scores, RegionId region) noexcept {
  auto it = std::lower_bound(scores.begin(), scores.end(), region,
                             [](const ScoredRegion& s, RegionId r) { return s.region < r; });
  return (it != scores.end() && it->region == region) ? it->score : 0.0f;
}

/// (descriptor, region) samples for TrainableRegionPredictor::fit. All descriptors share one
/// dimension, fixed by the first add(); values must be finite.
struct TrainingSet {
  std::vector<std::vector<float>> descriptors;
  std::vector<RegionId> regions;

  /// Appends one sample. Throws dimension_mismatch (dimension differs from the first sample's),
  /// non_finite_value (NaN/inf entry), invalid_argument (empty descriptor, region == no_region);
  /// the set is unchanged then. Amortised O(D).
  void add(std::span<const float> descriptor, RegionId region) {
    if (descriptor.empty()) throw invalid_argument("TrainingSet::add: empty descriptor");
    if (!descriptors.empty() && descriptor.size() != descriptors.front().size())
      throw dimension_mismatch("TrainingSet::add", descriptors.front().size(), descriptor.size());
    if (region == no_region) throw invalid_argument("TrainingSet::add: region is no_region");
    for (std::size_t i = 0; i < descriptor.size(); ++i)
      if (!std::isfinite(descriptor[i]))
        throw non_finite_value("TrainingSet::add: descriptor entry " + std::to_string(i) + " is " +
                               std::to_string(descriptor[i]));
    descriptors.emplace_back(descriptor.begin(), descriptor.end());
    try {
      regions.push_back(region);
    } catch (...) {
      descriptors.pop_back();
      throw;
    }
  }
  void add(const Eigen::VectorXf& descriptor, RegionId region) { add(descriptor_span(descriptor), region); }

  [[nodiscard]] std::size_t size() const noexcept { return regions.size(); }
  [[nodiscard]] bool empty() const noexcept { return regions.empty(); }
  /// Descriptor dimension; 0 while empty.
  [[nodiscard]] std::size_t dimension() const noexcept { return descriptors.empty() ? 0 : descriptors.front().size(); }
  /// Distinct regions in ascending order. O(N log N).
  [[nodiscard]] std::vector<RegionId> distinct_regions() const {
    std::vector<RegionId> r(regions);
    std::sort(r.begin(), r.end());
    r.erase(std::unique(r.begin(), r.end()), r.end());
    return r;
  }
  void clear() noexcept {
    descriptors.clear();
    regions.clear();
  }
};

template <class P>
concept TrainableRegionPredictor = RegionPredictor<P> && requires(P& p, const TrainingSet& s) {
  p.fit(s);
};

/// What a training run reports after every epoch.
struct TrainingProgress {
  std::size_t epoch;       ///< 1-based epoch just finished
  std::size_t max_epochs;  ///< the configured limit
  float loss;              ///< mean training loss of this epoch
  float best_loss;         ///< best epoch loss so far
  float learning_rate;     ///< learning rate for the next epoch
};
/// Called once per epoch from the training thread. An empty function is allowed.
using ProgressCallback = std::function<void(const TrainingProgress&)>;

namespace detail {
/// Validates a training set (non-empty, consistent; add() already checked the values).
inline void check_training_set(const TrainingSet& s, const char* who) {
  if (s.empty()) throw invalid_argument(std::string(who) + ": empty training set");
  if (s.descriptors.size() != s.regions.size())
    throw invalid_argument(std::string(who) + ": " + std::to_string(s.descriptors.size()) + " descriptors but " +
                           std::to_string(s.regions.size()) + " regions");
  const std::size_t d = s.descriptors.front().size();
  if (d == 0) throw invalid_argument(std::string(who) + ": empty descriptor");
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s.descriptors[i].size() != d)
      throw dimension_mismatch(std::string(who) + ": sample " + std::to_string(i), d, s.descriptors[i].size());
    if (s.regions[i] == no_region)
      throw invalid_argument(std::string(who) + ": sample " + std::to_string(i) + " has no_region");
    for (float v : s.descriptors[i])
      if (!std::isfinite(v))
        throw non_finite_value(std::string(who) + ": sample " + std::to_string(i) + " has a non-finite entry");
  }
}

inline void check_descriptor(std::span<const float> d, std::size_t dim, const char* who) {
  if (dim == 0) throw invalid_argument(std::string(who) + ": the model is not fitted");
  if (d.size() != dim) throw dimension_mismatch(who, dim, d.size());
  for (float v : d)
    if (!std::isfinite(v)) throw non_finite_value(std::string(who) + ": descriptor entry is not finite");
}
/// The samples a fixed-budget model keeps of training samples labelled `labels` (indices,
/// ascending): every one when budget == 0 or there are at most `budget`; else per region at most
/// c = max(k, budget / R) (R distinct regions), evenly spaced over the region's samples in
/// training order (the centre of each of c equal slots). O(M log M) for M labels.
template <class Region = RegionId>  // a template: compiled only where a model is fitted
std::vector<std::size_t> budget_samples(const std::vector<Region>& labels, std::size_t k, std::size_t budget) {
  std::vector<std::size_t> all(labels.size());
  for (std::size_t i = 0; i < all.size(); ++i) all[i] = i;
  if (budget == 0 || labels.size() <= budget) return all;
  std::vector<Region> regions(labels);
  std::sort(regions.begin(), regions.end());
  regions.erase(std::unique(regions.begin(), regions.end()), regions.end());
  const std::size_t cap = std::max(k, budget / regions.size());
  std::vector<std::vector<std::size_t>> members(regions.size());
  for (std::size_t i = 0; i < labels.size(); ++i)
    members[static_cast<std::size_t>(std::lower_bound(regions.begin(), regions.end(), labels[i]) - regions.begin())]
        .push_back(i);
  std::vector<std::size_t> kept;
  for (const auto& m : members) {
    if (m.size() <= cap) {
      kept.insert(kept.end(), m.begin(), m.end());
      continue;
    }
    for (std::size_t j = 0; j < cap; ++j) kept.push_back(m[(2 * j + 1) * m.size() / (2 * cap)]);  // centre of slot j
  }
  std::sort(kept.begin(), kept.end());
  return kept;
}
/// The k-nearest models' softmax, in place: each score s becomes exp(temperature · (s − best)),
/// `best` being the largest score, then divided by their float sum and clamped to [0, 1].
inline void softmax_scores(std::vector<ScoredRegion>& out, float best, float temperature) {
  float total = 0;
  for (auto& o : out) {
    o.score = std::exp(temperature * (o.score - best));
    total += o.score;
  }
  for (auto& o : out) o.score = std::clamp(o.score / total, 0.0f, 1.0f);
}
/// A model's region list: no no_region, strictly ascending; invalid_argument naming `who` otherwise.
inline void check_region_list(const std::vector<RegionId>& regions, const std::string& who) {
  for (std::size_t i = 0; i < regions.size(); ++i) {
    if (regions[i] == no_region) throw invalid_argument(who + ": region list holds no_region");
    if (i > 0 && regions[i] <= regions[i - 1])
      throw invalid_argument(who + ": regions not strictly ascending at " + std::to_string(regions[i]));
  }
}
}  // namespace detail

}  // namespace predict
REGIONMEM_END_NAMESPACE
