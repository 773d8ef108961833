// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the default region predictor — per-region nearest neighbours in a metric that adapts
// to the current condition (lighting, season, session) without labels (beyond the paper;
// docs/prediction.md, "GardensPoint").
//
// AdaptiveRegionPredictor models TrainableRegionPredictor; DefaultRegionPredictor names it.
//   fit(s): standardises the training descriptors with the training set's per-dimension mean m0
//     and deviation s0 (a dimension with deviation < 1e-6 is only centred), scales them to unit
//     length and keeps at most `budget` of them (0: all): a region with n_r samples keeps
//     min(n_r, c) of them, c = max(k, ⌊budget / R⌋), evenly spaced in training order (the order of
//     the route, so the kept samples still cover the region's places). The model's size and its
//     prediction cost are therefore bounded by max(budget, R·k) samples, whatever the map's size
//     (a fixed-budget model, not a search over every stored descriptor). Forgets the condition
//     statistics.
//   observe(d): adds one unlabelled descriptor of the current condition to its running sums
//     (count n, Σx, Σx²). new_condition() forgets them (the host calls it when the condition
//     changes: a new session, night falls). The query metric uses the condition statistics
//     shrunk towards the training ones by `prior_weight` pseudo-samples:
//       m = (Σx + w·m0) / (n + w),   s² = (Σx² + w·(s0² + m0²)) / (n + w) − m²      (w = prior_weight)
//     so with no observation (n = 0) the query is standardised exactly like the training set, and
//     after many it is standardised with its own condition's statistics: the night/day change of
//     this CNN feature is to a large part a per-channel shift and rescaling.
//   predict(d): y = unit((d − m) / s); c_j = cos(y, sample j); s_r = mean of the k largest c_j of
//     region r (all of them when r has fewer than k); score_r = softmax_r(temperature · s_r), in
//     [0, 1]. No labels of the new condition are used; the training labels are never changed.
//   Deterministic (no randomness at all: the seed of a run does not change the model).
//   Not a network: nothing to export to PyTorch; the JSON document (io/predict_json.hpp,
//   io::adaptive_schema) holds the samples and statistics.
// Complexity (N = kept samples <= max(budget, R·k)): fit O(M·D) for M training descriptors; observe
//   O(D); predict O(N·D + N·k + R) time, N + R·min(k, N) floats of scratch (allocated per call, besides
//   the output); memory N·D floats + 4D doubles.
// Failure modes: wrong dimension -> dimension_mismatch; non-finite entries -> non_finite_value;
//   predict/observe before fit -> invalid_argument; training mean or deviation beyond 1e30 ->
//   invalid_argument; a config value outside its domain ->
//   invalid_argument (constructor, set_config). Strong guarantee: nothing changes when a member
//   throws (fit also when the progress callback throws).
// Thread-safety: predict() is const and safe to call concurrently; observe(), new_condition(),
//   fit() and set_config() need exclusive access.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "regionmem/core/error.hpp"
#include "regionmem/core/types.hpp"
#include "regionmem/predict/baselines.hpp"
#include "regionmem/predict/region_predictor.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace predict {

/// Tunables of AdaptiveRegionPredictor (defaults chosen on GardensPoint images 0–99 of day_right
/// and night_right; docs/prediction.md lists every variant tried).
struct AdaptiveConfig {
  std::size_t k = 3;           ///< neighbours per region averaged into s_r (>= 1)
  float temperature = 20.0f;   ///< softmax sharpness on cosine similarity (finite, > 0)
  double prior_weight = 20.0;  ///< pseudo-samples of the training statistics in the condition's (finite, >= 0)
  /// Samples kept by fit() in all (0: every training descriptor); each region keeps at least k.
  /// 1024 keeps all of GardensPoint's 200 and bounds a replay's 18,000 (chosen before any run).
  std::size_t budget = 1024;

  /// Throws invalid_argument naming the first value outside its domain.
  void validate() const {
    if (k == 0) throw invalid_argument("AdaptiveConfig: k must be >= 1");
    if (!(temperature > 0.0f) || !std::isfinite(temperature))
      throw invalid_argument("AdaptiveConfig: temperature must be finite and > 0, got " + std::to_string(temperature));
    if (!(prior_weight >= 0.0) || !std::isfinite(prior_weight))
      throw invalid_argument("AdaptiveConfig: prior_weight must be finite and >= 0, got " +
                             std::to_string(prior_weight));
  }
  friend bool operator==(const AdaptiveConfig&, const AdaptiveConfig&) = default;
};

/// Running sums of one condition's unlabelled descriptors.
struct ConditionStatistics {
  std::uint64_t count = 0;
  Eigen::VectorXd sum;          ///< Σx (size D)
  Eigen::VectorXd sum_squares;  ///< Σx² per dimension (size D)
};

/// A class template only so that its member functions are compiled where they are used (the
/// pattern of the other models; docs/performance.md, "Compile time"). Use the alias below.
template <class Lazy = void>
class BasicAdaptiveRegionPredictor {
 public:
  explicit BasicAdaptiveRegionPredictor(AdaptiveConfig config = {}) : config_(config) { config_.validate(); }

  /// Replaces the model by one fitted to `s` (condition statistics forgotten). Throws
  /// invalid_argument for an empty/inconsistent set; strong guarantee. `progress` is called once.
  void fit(const TrainingSet& s, const ProgressCallback& progress = {}) {
    detail::check_training_set(s, "AdaptiveRegionPredictor::fit");
    const auto n = static_cast<Eigen::Index>(s.size()), d = static_cast<Eigen::Index>(s.dimension());
    Eigen::VectorXd sum = Eigen::VectorXd::Zero(d), sq = Eigen::VectorXd::Zero(d);
    for (const auto& x : s.descriptors) {
      const Eigen::Map<const Eigen::VectorXf> v(x.data(), d);
      sum += v.cast<double>();
    }
    const Eigen::VectorXd mean = sum / static_cast<double>(n);
    for (const auto& x : s.descriptors) {
      const Eigen::Map<const Eigen::VectorXf> v(x.data(), d);
      sq += (v.cast<double>() - mean).cwiseAbs2();
    }
    Eigen::VectorXd sd = (sq / static_cast<double>(n)).cwiseSqrt();
    for (Eigen::Index j = 0; j < d; ++j)
      if (sd(j) < 1e-6) sd(j) = 1.0;
    if ((mean.array().abs() > 1e30).any() || (sd.array() > 1e30).any())
      throw invalid_argument(
          "AdaptiveRegionPredictor::fit: training statistics beyond 1e30 (descriptor values too large)");
    const std::vector<std::size_t> kept = kept_samples(s.regions, config_);
    DescriptorMatrix samples(static_cast<Eigen::Index>(kept.size()), d);
    std::vector<RegionId> labels(kept.size());
    for (std::size_t r = 0; r < kept.size(); ++r) {
      const Eigen::Map<const Eigen::VectorXf> v(s.descriptors[kept[r]].data(), d);
      samples.row(static_cast<Eigen::Index>(r)) =
          ((v.cast<double>() - mean).cwiseQuotient(sd)).cast<float>().transpose();
      labels[r] = s.regions[kept[r]];
    }
    BasicAdaptiveRegionPredictor fitted(config_);
    fitted.install(std::move(labels), std::move(samples), mean, sd, {});
    if (progress) progress({1, 1, 0.0f, 0.0f, 0.0f});  // before the commit: a throwing callback changes nothing
    *this = std::move(fitted);
  }

  /// Adds an unlabelled descriptor of the current condition to its statistics. O(D).
  void observe(std::span<const float> d) {
    detail::check_descriptor(d, dimension(), "AdaptiveRegionPredictor::observe");
    const Eigen::Map<const Eigen::VectorXf> v(d.data(), static_cast<Eigen::Index>(d.size()));
    ConditionStatistics next{condition_.count + 1, condition_.sum + v.cast<double>(),
                             condition_.sum_squares + v.cast<double>().cwiseAbs2()};
    auto [mean, scale] = metric_for(next, config_);  // allocations first, then no-throw moves
    condition_ = std::move(next);
    query_mean_ = std::move(mean);
    query_scale_ = std::move(scale);
  }
  void observe(const Eigen::VectorXf& d) { observe(descriptor_span(d)); }

  /// Forgets the current condition's statistics (queries are standardised like the training set
  /// again until observe() is called). No-throw.
  void new_condition() noexcept {
    condition_.count = 0;
    condition_.sum.setZero();
    condition_.sum_squares.setZero();
    query_mean_ = train_mean_;
    query_scale_ = train_scale_;
  }

  /// Scores of every known region (ascending id), softmax in [0, 1].
  [[nodiscard]] std::vector<ScoredRegion> predict(std::span<const float> d) const {
    detail::check_descriptor(d, dimension(), "AdaptiveRegionPredictor::predict");
    const auto dim = static_cast<Eigen::Index>(d.size());
    const Eigen::Map<const Eigen::VectorXf> x(d.data(), dim);
    // In double: any finite float descriptor stays finite through the standardisation.
    const Eigen::VectorXd yd = (x.cast<double>() - query_mean_).cwiseQuotient(query_scale_);
    const double nrm = yd.norm();
    const Eigen::VectorXf y = (nrm > 0.0 && std::isfinite(nrm)) ? Eigen::VectorXf((yd / nrm).cast<float>())
                                                                : Eigen::VectorXf(Eigen::VectorXf::Zero(dim));
    Eigen::VectorXf sim(samples_.rows());
    sim.noalias() = samples_ * y;
    // A region holds at most samples().rows() samples: k past that changes nothing and must not
    // size the scratch (a loaded document may hold any k).
    const std::size_t r = regions_.size(), k = std::min(config_.k, static_cast<std::size_t>(samples_.rows()));
    std::vector<float> top(r * k, -std::numeric_limits<float>::infinity());  // per region, descending
    std::vector<std::size_t> filled(r, 0);
    for (Eigen::Index i = 0; i < sim.size(); ++i) {
      const std::size_t c = label_index_[static_cast<std::size_t>(i)];
      float* t = top.data() + c * k;
      float v = sim(i);
      if (filled[c] < k)
        ++filled[c];
      else if (!(v > t[k - 1]))
        continue;
      std::size_t p = filled[c] - 1;  // insertion into the sorted top-k of region c
      while (p > 0 && t[p - 1] < v) {
        t[p] = t[p - 1];
        --p;
      }
      t[p] = v;
    }
    std::vector<ScoredRegion> out(r);
    float best = -std::numeric_limits<float>::infinity();
    for (std::size_t c = 0; c < r; ++c) {
      float m = 0;
      for (std::size_t j = 0; j < filled[c]; ++j) m += top[c * k + j];
      out[c] = {regions_[c], m / static_cast<float>(filled[c])};
      best = std::max(best, out[c].score);
    }
    detail::softmax_scores(out, best, config_.temperature);
    return out;
  }

  [[nodiscard]] std::size_t dimension() const noexcept { return static_cast<std::size_t>(samples_.cols()); }
  [[nodiscard]] const std::vector<RegionId>& regions() const noexcept { return regions_; }
  [[nodiscard]] const std::vector<RegionId>& labels() const noexcept { return labels_; }
  /// Stored samples: training descriptors standardised with the training statistics, unit rows.
  [[nodiscard]] const DescriptorMatrix& samples() const noexcept { return samples_; }
  [[nodiscard]] const Eigen::VectorXd& training_mean() const noexcept { return train_mean_; }
  [[nodiscard]] const Eigen::VectorXd& training_scale() const noexcept { return train_scale_; }
  [[nodiscard]] const ConditionStatistics& condition() const noexcept { return condition_; }
  /// The standardisation a query gets now: y = (d − query_mean) / query_scale.
  [[nodiscard]] const Eigen::VectorXd& query_mean() const noexcept { return query_mean_; }
  [[nodiscard]] const Eigen::VectorXd& query_scale() const noexcept { return query_scale_; }
  [[nodiscard]] const AdaptiveConfig& config() const noexcept { return config_; }

  /// Replaces the tunables (validated; throws invalid_argument, unchanged then).
  void set_config(const AdaptiveConfig& c) {
    c.validate();
    if (dimension() > 0) {
      auto [mean, scale] = metric_for(condition_, c);
      query_mean_ = std::move(mean);
      query_scale_ = std::move(scale);
    }
    config_ = c;
  }

  /// Installs a model (deserialisation): one label per sample row (no no_region), finite rows
  /// (normalised here), training mean of size D with |mean| <= 1e30, training scale of size D in
  /// [1e-6, 1e30] (fit() never makes a smaller one), condition sums of size D (or both empty with
  /// count 0), finite, sum_squares >= 0, giving a query mean and scale within the same bounds.
  /// Throws invalid_argument / dimension_mismatch / non_finite_value; unchanged then.
  void set_state(std::vector<RegionId> labels, DescriptorMatrix samples, Eigen::VectorXd training_mean,
                 Eigen::VectorXd training_scale, ConditionStatistics condition) {
    const std::string who = "AdaptiveRegionPredictor::set_state";
    if (labels.empty()) throw invalid_argument(who + ": no samples");
    if (static_cast<std::size_t>(samples.rows()) != labels.size())
      throw invalid_argument(who + ": " + std::to_string(samples.rows()) + " samples for " +
                             std::to_string(labels.size()) + " labels");
    const auto d = samples.cols();
    if (d == 0) throw invalid_argument(who + ": empty samples");
    if (!samples.allFinite()) throw non_finite_value(who + ": non-finite sample");
    for (RegionId r : labels)
      if (r == no_region) throw invalid_argument(who + ": label no_region");
    auto check_vec = [&](const Eigen::VectorXd& v, const char* what) {
      if (v.size() != d)
        throw dimension_mismatch(who + ": " + what, static_cast<std::size_t>(d), static_cast<std::size_t>(v.size()));
      if (!v.allFinite()) throw non_finite_value(who + ": non-finite " + what);
    };
    check_vec(training_mean, "training mean");
    check_vec(training_scale, "training scale");
    if ((training_scale.array() < 1e-6).any() || (training_scale.array() > 1e30).any())
      throw invalid_argument(who + ": training scale outside [1e-6, 1e30]");
    if ((training_mean.array().abs() > 1e30).any()) throw invalid_argument(who + ": |training mean| > 1e30");
    if (condition.sum.size() == 0 && condition.sum_squares.size() == 0) {
      if (condition.count != 0) throw invalid_argument(who + ": condition count without sums");
    } else {
      check_vec(condition.sum, "condition sum");
      check_vec(condition.sum_squares, "condition sum_squares");
      if ((condition.sum_squares.array() < 0.0).any()) throw invalid_argument(who + ": condition sum_squares < 0");
    }
    BasicAdaptiveRegionPredictor fresh(config_);
    fresh.install(std::move(labels), std::move(samples), std::move(training_mean), std::move(training_scale),
                  std::move(condition));
    *this = std::move(fresh);
  }

 private:
  // The training samples fit() keeps under cfg.budget (detail::budget_samples).
  [[nodiscard]] static std::vector<std::size_t> kept_samples(const std::vector<RegionId>& labels,
                                                             const AdaptiveConfig& cfg) {
    return detail::budget_samples(labels, cfg.k, cfg.budget);
  }

  // Everything that allocates; called on a fresh object only (the callers move it in after).
  void install(std::vector<RegionId> labels, DescriptorMatrix samples, Eigen::VectorXd mean, Eigen::VectorXd scale,
               ConditionStatistics condition) {
    detail::normalise_rows(samples);
    std::vector<RegionId> regions(labels);
    std::sort(regions.begin(), regions.end());
    regions.erase(std::unique(regions.begin(), regions.end()), regions.end());
    label_index_.resize(labels.size());
    for (std::size_t i = 0; i < labels.size(); ++i)
      label_index_[i] =
          static_cast<std::size_t>(std::lower_bound(regions.begin(), regions.end(), labels[i]) - regions.begin());
    const auto d = samples.cols();
    regions_ = std::move(regions);
    labels_ = std::move(labels);
    samples_ = std::move(samples);
    train_mean_ = std::move(mean);
    train_scale_ = std::move(scale);
    if (condition.sum.size() == 0) {
      condition.sum = Eigen::VectorXd::Zero(d);
      condition.sum_squares = Eigen::VectorXd::Zero(d);
      condition.count = 0;
    }
    auto [qm, qs] = metric_for(condition, config_);
    if (!qm.allFinite() || !qs.allFinite() || (qm.array().abs() > 1e30).any() || (qs.array() > 1e30).any())
      throw invalid_argument("AdaptiveRegionPredictor: condition statistics out of range (|mean| or scale > 1e30)");
    condition_ = std::move(condition);
    query_mean_ = std::move(qm);
    query_scale_ = std::move(qs);
  }

  // The query standardisation from condition sums shrunk towards the training statistics.
  [[nodiscard]] std::pair<Eigen::VectorXd, Eigen::VectorXd> metric_for(const ConditionStatistics& c,
                                                                       const AdaptiveConfig& cfg) const {
    const double n = static_cast<double>(c.count), w = cfg.prior_weight;
    if (c.count == 0) return {train_mean_, train_scale_};
    const Eigen::VectorXd m = (c.sum + w * train_mean_) / (n + w);
    const Eigen::VectorXd ex2 = (c.sum_squares + w * (train_scale_.cwiseAbs2() + train_mean_.cwiseAbs2())) / (n + w);
    Eigen::VectorXd sd = (ex2 - m.cwiseAbs2()).cwiseMax(0.0).cwiseSqrt();
    for (Eigen::Index j = 0; j < sd.size(); ++j)
      if (!(sd(j) >= 1e-6)) sd(j) = 1.0;
    return {m, sd};
  }

  AdaptiveConfig config_;
  std::vector<RegionId> regions_, labels_;
  std::vector<std::size_t> label_index_;
  DescriptorMatrix samples_;
  Eigen::VectorXd train_mean_, train_scale_;
  ConditionStatistics condition_;
  Eigen::VectorXd query_mean_, query_scale_;
};

using AdaptiveRegionPredictor = BasicAdaptiveRegionPredictor<>;
/// The model regionmem ships as its default (regionmem-region-accuracy --model default).
using DefaultRegionPredictor = AdaptiveRegionPredictor;
static_assert(TrainableRegionPredictor<AdaptiveRegionPredictor>);

}  // namespace predict
REGIONMEM_END_NAMESPACE
