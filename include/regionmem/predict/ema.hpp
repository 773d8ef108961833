// SPDX-License-Identifier: BSD-3-Clause
// regionmem: exponential moving average of region scores over time (paper §4).
//
//   p_t(r) = alpha · o_t(r) + (1 − alpha) · p_{t−1}(r)
//
// The state starts with the first output (p_1 = o_1); a region absent from the state enters at
// its first score (no shrinking towards 0); a region absent from an update is dropped from the
// state (it is no longer known to the predictor). Scores are not normalised. Inputs and outputs
// are in [0, 1], so the state stays in [0, 1].
// Thread-safety: none (one filter per stream of observations).
#pragma once

#include <algorithm>
#include <cmath>
#include <span>
#include <string>
#include <vector>

#include "regionmem/core/error.hpp"
#include "regionmem/core/types.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace predict {

class EmaFilter {
 public:
  /// alpha in (0, 1]: the weight of the newest output (1 = no smoothing). Throws invalid_argument.
  explicit EmaFilter(float alpha_ = 0.9f) : alpha(alpha_) { check_alpha(); }

  /// Folds one predictor output (any order, distinct regions, scores in [0, 1]) into the state
  /// and returns it (ascending region id). Throws invalid_argument on a duplicate region, a score
  /// outside [0, 1] or NaN, or alpha outside (0, 1]; the state is unchanged then.
  /// O(R log R) for unsorted input, O(R) for input sorted by region; no allocation once the
  /// buffers have grown to R.
  const std::vector<ScoredRegion>& update(std::span<const ScoredRegion> scores) {
    check_alpha();
    in_.assign(scores.begin(), scores.end());
    if (!std::is_sorted(in_.begin(), in_.end(), by_region)) std::sort(in_.begin(), in_.end(), by_region);
    for (std::size_t i = 0; i < in_.size(); ++i) {
      if (!(in_[i].score >= 0.0f && in_[i].score <= 1.0f))
        throw invalid_argument("EmaFilter::update: region " + std::to_string(in_[i].region) + " has score " +
                               std::to_string(in_[i].score) + " outside [0, 1]");
      if (i > 0 && in_[i].region == in_[i - 1].region)
        throw invalid_argument("EmaFilter::update: duplicate region " + std::to_string(in_[i].region));
    }
    next_.clear();
    std::size_t j = 0;
    for (const ScoredRegion& o : in_) {
      while (j < state_.size() && state_[j].region < o.region) ++j;
      if (j < state_.size() && state_[j].region == o.region) {
        float p = alpha * o.score + (1.0f - alpha) * state_[j].score;
        next_.push_back({o.region, std::clamp(p, 0.0f, 1.0f)});
      } else {
        next_.push_back(o);  // a region new to the filter enters at its first score
      }
    }
    state_.swap(next_);
    return state_;
  }

  /// The current smoothed scores (ascending region id; empty before the first update).
  [[nodiscard]] const std::vector<ScoredRegion>& scores() const noexcept { return state_; }

  /// Forgets the history: the next update initialises the state again.
  void reset() noexcept { state_.clear(); }

  float alpha;  ///< public tunable: weight of the newest output, in (0, 1]

 private:
  static bool by_region(const ScoredRegion& a, const ScoredRegion& b) noexcept { return a.region < b.region; }
  void check_alpha() const {
    if (!(alpha > 0.0f && alpha <= 1.0f))
      throw invalid_argument("EmaFilter: alpha " + std::to_string(alpha) + " is outside (0, 1]");
  }
  std::vector<ScoredRegion> state_, next_, in_;
};

}  // namespace predict
REGIONMEM_END_NAMESPACE
