// SPDX-License-Identifier: BSD-3-Clause
// regionmem: top-k accuracy of region scores against the true region (paper §6, Table I).
//
// Ranking is by more_likely() (decreasing score, ties by smaller region id), the order the memory
// manager walks regions in. A true region absent from the scores never hits.
#pragma once

#include <cstddef>
#include <span>
#include <string>
#include <vector>

#include "regionmem/core/error.hpp"
#include "regionmem/core/types.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace predict {

/// 0-based rank of `truth` among `scores` by more_likely(); scores.size() when absent. O(R).
[[nodiscard]] inline std::size_t rank_of(std::span<const ScoredRegion> scores, RegionId truth) noexcept {
  const ScoredRegion* t = nullptr;
  for (const auto& s : scores)
    if (s.region == truth) t = &s;
  if (t == nullptr) return scores.size();
  std::size_t rank = 0;
  for (const auto& s : scores)
    if (more_likely(s, *t)) ++rank;
  return rank;
}

/// Whether `truth` is among the k most likely regions (k >= 1; k = 0 never hits). O(R).
[[nodiscard]] inline bool top_k_hit(std::span<const ScoredRegion> scores, RegionId truth, std::size_t k) noexcept {
  const std::size_t r = rank_of(scores, truth);
  return r < scores.size() && r < k;
}

/// Share of predictions whose truth is in the top k. Throws invalid_argument when the sizes
/// differ or are 0.
[[nodiscard]] inline double top_k_accuracy(std::span<const std::vector<ScoredRegion>> predictions,
                                           std::span<const RegionId> truths, std::size_t k) {
  if (predictions.size() != truths.size())
    throw invalid_argument("top_k_accuracy: " + std::to_string(predictions.size()) + " predictions but " +
                           std::to_string(truths.size()) + " truths");
  if (predictions.empty()) throw invalid_argument("top_k_accuracy: no predictions");
  std::size_t hits = 0;
  for (std::size_t i = 0; i < truths.size(); ++i) hits += top_k_hit(predictions[i], truths[i], k) ? 1u : 0u;
  return static_cast<double>(hits) / static_cast<double>(truths.size());
}

}  // namespace predict
REGIONMEM_END_NAMESPACE
