// SPDX-License-Identifier: BSD-3-Clause
// regionmem: small vocabulary types shared by the clustering, prediction and memory parts.
#pragma once

#include <algorithm>
#include <cstdint>
#include <limits>
#include <span>
#include <utility>
#include <vector>

#include "regionmem/version.hpp"

REGIONMEM_BEGIN_NAMESPACE

/// Identifier of a region produced by a clusterer. Stable while the region is non-empty.
using RegionId = std::uint32_t;
/// "No region" marker.
inline constexpr RegionId no_region = std::numeric_limits<RegionId>::max();

/// One region's score in [0, 1] (a sigmoid output, possibly smoothed).
struct ScoredRegion {
  RegionId region;
  float score;
  friend bool operator==(const ScoredRegion&, const ScoredRegion&) = default;
};

/// Order used wherever regions are walked by likelihood: decreasing score, ties by smaller id.
[[nodiscard]] inline bool more_likely(const ScoredRegion& a, const ScoredRegion& b) noexcept {
  if (a.score != b.score) return a.score > b.score;
  return a.region < b.region;
}

/// Regions sorted by more_likely().
[[nodiscard]] inline std::vector<ScoredRegion> ranked(std::span<const ScoredRegion> scores) {
  std::vector<ScoredRegion> out(scores.begin(), scores.end());
  std::sort(out.begin(), out.end(), more_likely);
  return out;
}

REGIONMEM_END_NAMESPACE
