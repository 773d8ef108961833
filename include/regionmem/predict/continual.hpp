// SPDX-License-Identifier: BSD-3-Clause
// regionmem: a continual region predictor (beyond the paper; docs/continual.md) — learns
// while the robot drives, one sample at a time, with a bounded replay memory instead of a
// training set.
//
// ContinualRegionPredictor<Id> models TrainableRegionPredictor (and so RegionPredictor).
//   Replay memory: at most `budget` stored (node, descriptor, region, condition) samples, kept per
//     region balanced: when full, the region holding the most samples (ties: the lowest id) gives
//     up one, chosen by a seeded hash of (seed, samples seen), so a region keeps samples from its
//     whole history (reservoir-like), not only its newest.
//   Outputs: every region that has a stored sample is an output; a sample of a region never seen
//     before adds that output (nothing is retrained). RegionChanges relabel stored samples
//     (moved: node's samples from -> to), drop regions (removed) and are otherwise ignored.
//   Metric: per-condition standardisation (running mean / variance of every descriptor seen in a
//     condition, labelled or not — a condition is a session or a lighting regime), then L2
//     normalisation; a query is standardised with the current condition's statistics, a stored
//     sample with those of the condition it was seen in (the day/night shift is largely a shift
//     of these statistics). A condition with fewer than `min_condition_samples` descriptors uses
//     the pooled statistics of all conditions.
//   Scores: s_r = mean of the `k` highest cosine similarities between the query and region r's
//     samples; score_r = softmax_r(temperature · s_r), in [0, 1].
//   refresh(): re-standardises the stored samples with the current statistics — the cheap
//     incremental update (no gradient step), O(B·D); add() standardises the new sample with the
//     statistics of that moment, so predictions between refreshes use slightly stale samples.
// Complexity: add O(D + R) (+ O(R) eviction), predict O(B·D + R), apply O(B) per move,
//   refresh O(B·D); memory B·2D floats + 2D floats per condition.
// Failure modes: wrong dimension -> dimension_mismatch; non-finite entries -> non_finite_value;
//   region == no_region, budget 0, k 0, temperature <= 0 -> invalid_argument; predict() with no
//   stored sample -> invalid_argument. Strong guarantee: nothing changes when a member throws.
// Thread-safety: const members (predict) may run concurrently; mutation needs external locking.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "regionmem/clustering/changes.hpp"
#include "regionmem/core/error.hpp"
#include "regionmem/core/random.hpp"
#include "regionmem/core/types.hpp"
#include "regionmem/graph/node.hpp"
#include "regionmem/predict/region_predictor.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace predict {

/// Tunables of ContinualRegionPredictor (public; validate() before use).
struct ContinualConfig {
  std::size_t budget = 4000;               ///< B: stored samples at most (>= 1)
  std::size_t k = 1;                       ///< neighbours per region averaged into s_r (>= 1)
  float temperature = 20.0f;               ///< softmax sharpness on cosine similarity (> 0)
  bool standardize = true;                 ///< per-condition standardisation before L2 normalisation
  std::size_t min_condition_samples = 20;  ///< below: the pooled statistics
  std::uint64_t seed = 0;                  ///< eviction choice
  void validate() const {
    if (budget == 0) throw invalid_argument("ContinualConfig: budget must be >= 1");
    if (k == 0) throw invalid_argument("ContinualConfig: k must be >= 1");
    if (!(temperature > 0) || !std::isfinite(temperature))
      throw invalid_argument("ContinualConfig: temperature must be finite and > 0, got " + std::to_string(temperature));
  }
};

template <NodeIdType Id = std::int64_t>
class ContinualRegionPredictor {
 public:
  using id_type = Id;

  explicit ContinualRegionPredictor(ContinualConfig config = {}) : config_(config) { config_.validate(); }

  [[nodiscard]] const ContinualConfig& config() const noexcept { return config_; }
  /// D (0 before the first descriptor).
  [[nodiscard]] std::size_t dimension() const noexcept { return dim_; }
  /// Stored samples (<= budget).
  [[nodiscard]] std::size_t size() const noexcept { return stored_; }
  /// Regions with at least one stored sample, ascending.
  [[nodiscard]] std::vector<RegionId> regions() const {
    std::vector<RegionId> r;
    for (const auto& [id, b] : buckets_)
      if (!b.empty()) r.push_back(id);
    return r;
  }
  /// Stored samples of region r (0 if none).
  [[nodiscard]] std::size_t samples_of(RegionId r) const {
    const auto it = buckets_.find(r);
    return it == buckets_.end() ? 0 : it->second.size();
  }
  /// Descriptors seen so far (labelled and unlabelled).
  [[nodiscard]] std::uint64_t seen() const noexcept { return seen_; }
  /// The condition new descriptors and queries belong to (default 0).
  [[nodiscard]] std::uint32_t condition() const noexcept { return condition_; }
  void set_condition(std::uint32_t c) {
    condition_ = c;
    (void)stats_for_write(c);
  }
  /// Bytes held by the stored samples and statistics.
  [[nodiscard]] std::size_t memory_bytes() const noexcept {
    return stored_ * (sizeof(Sample) + 2 * dim_ * sizeof(float)) +
           (stats_.size() + 1) * (2 * dim_ * sizeof(double) + sizeof(Stats));
  }

  /// Stores (node, d, region) in the current condition (and updates its statistics). Amortised
  /// O(D + R).
  void add(Id node, std::span<const float> d, RegionId region) {
    if (region == no_region) throw invalid_argument("ContinualRegionPredictor::add: region is no_region");
    check(d, "ContinualRegionPredictor::add");
    Sample s;
    s.node = node;
    s.condition = condition_;
    s.raw.assign(d.begin(), d.end());
    // Everything that can throw (allocations) happens before the first mutation.
    auto& bucket = buckets_[region];
    bucket.reserve(bucket.size() + 1);
    if (dim_ == 0) dim_ = d.size();
    observe_impl(d);
    s.unit = normalise(s.raw, s.condition);
    bucket.push_back(std::move(s));
    ++stored_;
    if (stored_ > config_.budget) evict();
  }
  void add(Id node, const Eigen::VectorXf& d, RegionId region) { add(node, descriptor_span(d), region); }

  /// Updates the current condition's statistics from an unlabelled descriptor. O(D).
  void observe(std::span<const float> d) {
    check(d, "ContinualRegionPredictor::observe");
    (void)stats_for_write(condition_);
    if (dim_ == 0) dim_ = d.size();
    observe_impl(d);
  }

  /// Applies a clusterer's changes: moves relabel the node's stored samples, removed regions lose
  /// their outputs. O(B) per move + O(log R) per removal.
  void apply(const RegionChanges<Id>& ch) {
    for (const auto& m : ch.moved) {
      auto from = buckets_.find(m.from);
      if (from == buckets_.end() || m.from == m.to) continue;
      auto& src = from->second;
      for (std::size_t i = 0; i < src.size();) {
        if (src[i].node == m.node) {
          buckets_[m.to].push_back(std::move(src[i]));
          src[i] = std::move(src.back());
          src.pop_back();
        } else {
          ++i;
        }
      }
    }
    for (RegionId r : ch.removed) {
      auto it = buckets_.find(r);
      if (it != buckets_.end()) {
        stored_ -= it->second.size();
        buckets_.erase(it);
      }
    }
  }

  /// Re-standardises every stored sample with the current statistics. O(B·D).
  void refresh() {
    for (auto& [r, b] : buckets_)
      for (auto& s : b) s.unit = normalise(s.raw, s.condition);
  }

  /// Replaces the memory by `s` (node ids 0..n-1, current condition), then refresh(). O(N·D).
  void fit(const TrainingSet& s, const ProgressCallback& = {}) {
    detail::check_training_set(s, "ContinualRegionPredictor::fit");
    ContinualRegionPredictor fresh(config_);
    fresh.condition_ = condition_;
    for (std::size_t i = 0; i < s.size(); ++i) fresh.add(static_cast<Id>(i), s.descriptors[i], s.regions[i]);
    fresh.refresh();
    *this = std::move(fresh);
  }

  /// Scores of every region with stored samples, ascending id. O(B·D + R).
  [[nodiscard]] std::vector<ScoredRegion> predict(std::span<const float> d) const {
    detail::check_descriptor(d, dim_, "ContinualRegionPredictor::predict");
    if (stored_ == 0) throw invalid_argument("ContinualRegionPredictor::predict: no stored sample");
    const std::vector<float> q = normalise(d, condition_);
    const Eigen::Map<const Eigen::VectorXf> qv(q.data(), static_cast<Eigen::Index>(q.size()));
    std::vector<ScoredRegion> out;
    out.reserve(buckets_.size());
    std::vector<float> top;
    float best = -2.0f;
    for (const auto& [r, b] : buckets_) {
      if (b.empty()) continue;
      top.clear();
      for (const auto& s : b)
        top.push_back(
            Eigen::Map<const Eigen::VectorXf>(s.unit.data(), static_cast<Eigen::Index>(s.unit.size())).dot(qv));
      const std::size_t k = std::min(config_.k, top.size());
      std::partial_sort(top.begin(), top.begin() + static_cast<std::ptrdiff_t>(k), top.end(), std::greater<>());
      float m = 0;
      for (std::size_t i = 0; i < k; ++i) m += top[i];
      m /= static_cast<float>(k);
      out.push_back({r, m});
      best = std::max(best, m);
    }
    double z = 0;
    for (auto& o : out) {
      o.score = std::exp(config_.temperature * (o.score - best));
      z += o.score;
    }
    for (auto& o : out) o.score = std::clamp(static_cast<float>(o.score / z), 0.0f, 1.0f);
    return out;
  }

 private:
  struct Sample {
    Id node{};
    std::uint32_t condition = 0;
    std::vector<float> raw, unit;
  };
  struct Stats {
    std::uint64_t n = 0;
    std::vector<double> mean, m2;  // Welford
  };

  void check(std::span<const float> d, const char* who) const {
    if (d.empty()) throw invalid_argument(std::string(who) + ": empty descriptor");
    if (dim_ != 0 && d.size() != dim_) throw dimension_mismatch(who, dim_, d.size());
    for (std::size_t i = 0; i < d.size(); ++i)
      if (!std::isfinite(d[i]))
        throw non_finite_value(std::string(who) + ": descriptor entry " + std::to_string(i) + " is not finite");
  }
  Stats& stats_for_write(std::uint32_t c) { return stats_[c]; }
  static void welford(Stats& s, std::span<const float> d) {
    if (s.mean.empty()) {
      s.mean.assign(d.size(), 0.0);
      s.m2.assign(d.size(), 0.0);
    }
    ++s.n;
    for (std::size_t i = 0; i < d.size(); ++i) {
      const double x = d[i], delta = x - s.mean[i];
      s.mean[i] += delta / static_cast<double>(s.n);
      s.m2[i] += delta * (x - s.mean[i]);
    }
  }
  void observe_impl(std::span<const float> d) {
    welford(stats_[condition_], d);
    welford(pooled_, d);
    ++seen_;
  }
  [[nodiscard]] std::vector<float> normalise(std::span<const float> d, std::uint32_t c) const {
    std::vector<float> u(d.begin(), d.end());
    if (config_.standardize) {
      const auto it = stats_.find(c);
      const Stats* s = (it != stats_.end() && it->second.n >= config_.min_condition_samples) ? &it->second : &pooled_;
      if (s->n >= 2)
        for (std::size_t i = 0; i < u.size(); ++i) {
          const double var = s->m2[i] / static_cast<double>(s->n - 1);
          u[i] = static_cast<float>((u[i] - s->mean[i]) / std::sqrt(var + 1e-6));
        }
    }
    float n = 0;
    for (float x : u) n += x * x;
    n = std::sqrt(n);
    if (n > 0)
      for (float& x : u) x /= n;
    return u;
  }
  void evict() {
    auto victim = buckets_.end();
    for (auto it = buckets_.begin(); it != buckets_.end(); ++it)
      if (victim == buckets_.end() || it->second.size() > victim->second.size()) victim = it;
    auto& b = victim->second;
    const std::uint64_t h = light_mix(config_.seed, seen_);
    const std::size_t i = static_cast<std::size_t>(h % b.size());
    b[i] = std::move(b.back());
    b.pop_back();
    --stored_;
  }

  ContinualConfig config_;
  std::size_t dim_ = 0;
  std::size_t stored_ = 0;
  std::uint64_t seen_ = 0;
  std::uint32_t condition_ = 0;
  std::map<RegionId, std::vector<Sample>> buckets_;
  std::map<std::uint32_t, Stats> stats_;
  Stats pooled_;
};

static_assert(TrainableRegionPredictor<ContinualRegionPredictor<>>);

}  // namespace predict
REGIONMEM_END_NAMESPACE
