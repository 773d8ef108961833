// SPDX-License-Identifier: BSD-3-Clause
// regionmem: two cheap models of TrainableRegionPredictor, the baselines the MLP has to beat.
//
// CentroidRegionPredictor — nearest region centroid by cosine similarity.
//   fit: c_r = mean of the L2-normalised descriptors of region r, normalised again.
//   predict: score_r = (1 + cos(d, c_r)) / 2 in [0, 1]; a zero descriptor scores 0.5 everywhere.
//   Cost: fit O(N·D), predict O(R·D), memory R·D floats.
//
// KnnRegionPredictor — k-nearest-neighbour voting, cosine similarity.
//   predict: the k training descriptors most similar to d (ties: earlier sample) vote for their
//   region with weight (1 + cos) / 2; score_r = (sum of region r's votes) / k, in [0, 1].
//   Public tunable member k (default 5; k > N uses all N samples).
//   Cost: fit O(N·D) (stores every sample), predict O(N·D + N log k), memory N·D floats.
//
// Both: known regions = the distinct regions of the last fit (ascending); predict() is const and
// thread-safe; fit() gives the strong guarantee (also when the progress callback throws: it runs
// before the new model is committed). Raw (unstandardised) descriptors.
#pragma once

#include <algorithm>
#include <cmath>
#include <numeric>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "regionmem/core/error.hpp"
#include "regionmem/core/types.hpp"
#include "regionmem/predict/region_predictor.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace predict {

/// Row-major float matrix: one descriptor per row.
using DescriptorMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

namespace detail {
/// Rows of `m` scaled to unit length (zero rows stay zero; rows already of unit length within
/// float rounding are kept bit-exact, so a saved model reloads identically).
inline void normalise_rows(DescriptorMatrix& m) {
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    const float n = m.row(i).norm();
    if (n > 0.0f && std::abs(n - 1.0f) > 4e-7f) m.row(i) /= n;
  }
}
inline float cosine_to_unit(float c) noexcept { return std::clamp(0.5f * (1.0f + c), 0.0f, 1.0f); }
inline float inverse_norm(std::span<const float> d) noexcept {
  const float n = Eigen::Map<const Eigen::VectorXf>(d.data(), static_cast<Eigen::Index>(d.size())).norm();
  return n > 0.0f ? 1.0f / n : 0.0f;
}
}  // namespace detail

/// A class template only so that its member functions are compiled where they are used: a
/// translation unit that includes the umbrella header without using this model does not pay for
/// them (they instantiate Eigen's products; measured in docs/performance.md, "Compile time").
/// Use the alias below; the parameter has no other meaning.
template <class Lazy = void>
class BasicCentroidRegionPredictor {
 public:
  BasicCentroidRegionPredictor() = default;

  void fit(const TrainingSet& s, const ProgressCallback& progress = {}) {
    detail::check_training_set(s, "CentroidRegionPredictor::fit");
    std::vector<RegionId> regions = s.distinct_regions();
    const auto d = static_cast<Eigen::Index>(s.dimension());
    DescriptorMatrix c = DescriptorMatrix::Zero(static_cast<Eigen::Index>(regions.size()), d);
    for (std::size_t i = 0; i < s.size(); ++i) {
      const auto r = std::lower_bound(regions.begin(), regions.end(), s.regions[i]) - regions.begin();
      Eigen::Map<const Eigen::RowVectorXf> x(s.descriptors[i].data(), d);
      const float n = x.norm();
      if (n > 0.0f) c.row(r) += x / n;
    }
    detail::normalise_rows(c);
    if (progress) progress({1, 1, 0.0f, 0.0f, 0.0f});  // before the commit: a throwing callback changes nothing
    regions_ = std::move(regions);
    centroids_ = std::move(c);
  }

  [[nodiscard]] std::vector<ScoredRegion> predict(std::span<const float> d) const {
    detail::check_descriptor(d, dimension(), "CentroidRegionPredictor::predict");
    Eigen::Map<const Eigen::VectorXf> x(d.data(), static_cast<Eigen::Index>(d.size()));
    const float inv = detail::inverse_norm(d);
    std::vector<ScoredRegion> out(regions_.size());
    for (std::size_t r = 0; r < regions_.size(); ++r)
      out[r] = {regions_[r], detail::cosine_to_unit(centroids_.row(static_cast<Eigen::Index>(r)).dot(x) * inv)};
    return out;
  }

  [[nodiscard]] std::size_t dimension() const noexcept { return static_cast<std::size_t>(centroids_.cols()); }
  [[nodiscard]] const std::vector<RegionId>& regions() const noexcept { return regions_; }
  /// Unit centroids, row r for regions()[r].
  [[nodiscard]] const DescriptorMatrix& centroids() const noexcept { return centroids_; }

  /// Installs a model (for deserialisation): ascending distinct regions, one centroid row each,
  /// finite. Rows are normalised. Throws invalid_argument / non_finite_value; unchanged then.
  void set_state(std::vector<RegionId> regions, DescriptorMatrix centroids) {
    detail::check_region_list(regions, "CentroidRegionPredictor::set_state");
    if (static_cast<std::size_t>(centroids.rows()) != regions.size() || (centroids.cols() == 0 && !regions.empty()))
      throw invalid_argument("CentroidRegionPredictor::set_state: " + std::to_string(centroids.rows()) +
                             " centroids for " + std::to_string(regions.size()) + " regions");
    if (!centroids.allFinite()) throw non_finite_value("CentroidRegionPredictor::set_state: non-finite centroid");
    detail::normalise_rows(centroids);
    regions_ = std::move(regions);
    centroids_ = std::move(centroids);
  }

 private:
  std::vector<RegionId> regions_;
  DescriptorMatrix centroids_;
};

template <class Lazy = void>
class BasicKnnRegionPredictor {
 public:
  explicit BasicKnnRegionPredictor(std::size_t k_ = 5) : k(k_) {}

  void fit(const TrainingSet& s, const ProgressCallback& progress = {}) {
    detail::check_training_set(s, "KnnRegionPredictor::fit");
    const auto n = static_cast<Eigen::Index>(s.size());
    const auto d = static_cast<Eigen::Index>(s.dimension());
    DescriptorMatrix x(n, d);
    for (Eigen::Index i = 0; i < n; ++i)
      x.row(i) = Eigen::Map<const Eigen::RowVectorXf>(s.descriptors[static_cast<std::size_t>(i)].data(), d);
    BasicKnnRegionPredictor fitted(k);  // fit into a temporary, then move: a throw changes nothing
    fitted.set_state(s.regions, std::move(x));
    if (progress) progress({1, 1, 0.0f, 0.0f, 0.0f});
    *this = std::move(fitted);
  }

  /// Throws invalid_argument when k == 0, plus the RegionPredictor failure modes.
  [[nodiscard]] std::vector<ScoredRegion> predict(std::span<const float> d) const {
    detail::check_descriptor(d, dimension(), "KnnRegionPredictor::predict");
    if (k == 0) throw invalid_argument("KnnRegionPredictor::predict: k is 0");
    Eigen::Map<const Eigen::VectorXf> x(d.data(), static_cast<Eigen::Index>(d.size()));
    const Eigen::VectorXf sim = (samples_ * x) * detail::inverse_norm(d);
    const std::size_t n = labels_.size();
    const std::size_t kk = std::min(k, n);
    std::vector<std::size_t> idx(n);
    std::iota(idx.begin(), idx.end(), std::size_t{0});
    auto better = [&](std::size_t a, std::size_t b) {
      const float sa = sim(static_cast<Eigen::Index>(a)), sb = sim(static_cast<Eigen::Index>(b));
      return sa != sb ? sa > sb : a < b;
    };
    std::partial_sort(idx.begin(), idx.begin() + static_cast<std::ptrdiff_t>(kk), idx.end(), better);
    std::vector<ScoredRegion> out(regions_.size());
    for (std::size_t r = 0; r < regions_.size(); ++r) out[r] = {regions_[r], 0.0f};
    for (std::size_t j = 0; j < kk; ++j) {
      const std::size_t i = idx[j];
      out[label_index_[i]].score += detail::cosine_to_unit(sim(static_cast<Eigen::Index>(i)));
    }
    for (auto& o : out) o.score = std::clamp(o.score / static_cast<float>(k), 0.0f, 1.0f);
    return out;
  }

  [[nodiscard]] std::size_t dimension() const noexcept { return static_cast<std::size_t>(samples_.cols()); }
  [[nodiscard]] const std::vector<RegionId>& regions() const noexcept { return regions_; }
  /// Region of each stored sample, in training order.
  [[nodiscard]] const std::vector<RegionId>& labels() const noexcept { return labels_; }
  /// Stored samples (unit rows), in training order.
  [[nodiscard]] const DescriptorMatrix& samples() const noexcept { return samples_; }

  /// Installs a model (for deserialisation): one label per row, finite rows; rows are normalised.
  void set_state(std::vector<RegionId> labels, DescriptorMatrix samples) {
    if (static_cast<std::size_t>(samples.rows()) != labels.size())
      throw invalid_argument("KnnRegionPredictor::set_state: " + std::to_string(samples.rows()) + " samples for " +
                             std::to_string(labels.size()) + " labels");
    if (!labels.empty() && samples.cols() == 0) throw invalid_argument("KnnRegionPredictor::set_state: empty samples");
    if (!samples.allFinite()) throw non_finite_value("KnnRegionPredictor::set_state: non-finite sample");
    for (RegionId r : labels)
      if (r == no_region) throw invalid_argument("KnnRegionPredictor::set_state: label no_region");
    std::vector<RegionId> regions(labels);
    std::sort(regions.begin(), regions.end());
    regions.erase(std::unique(regions.begin(), regions.end()), regions.end());
    std::vector<std::size_t> li(labels.size());
    for (std::size_t i = 0; i < labels.size(); ++i)
      li[i] = static_cast<std::size_t>(std::lower_bound(regions.begin(), regions.end(), labels[i]) - regions.begin());
    detail::normalise_rows(samples);
    regions_ = std::move(regions);
    labels_ = std::move(labels);
    label_index_ = std::move(li);
    samples_ = std::move(samples);
  }

  std::size_t k;  ///< public tunable: number of voting neighbours (> 0)

 private:
  std::vector<RegionId> regions_, labels_;
  std::vector<std::size_t> label_index_;
  DescriptorMatrix samples_;
};

using CentroidRegionPredictor = BasicCentroidRegionPredictor<>;
using KnnRegionPredictor = BasicKnnRegionPredictor<>;
static_assert(TrainableRegionPredictor<CentroidRegionPredictor>);
static_assert(TrainableRegionPredictor<KnnRegionPredictor>);

}  // namespace predict
REGIONMEM_END_NAMESPACE
