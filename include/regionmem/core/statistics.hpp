// SPDX-License-Identifier: BSD-3-Clause
// regionmem: small summary statistics of measured samples (per-step times of the replay and the
// benchmarks).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include "regionmem/version.hpp"

REGIONMEM_BEGIN_NAMESPACE

/// Percentile q in [0, 1] of `v` by nearest rank: the k-th smallest value, k = ceil(q · n)
/// (at least 1); 0 for no sample. Takes `v` by value (partially reordered). O(n).
[[nodiscard]] inline double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const auto k = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size())));
  const std::size_t idx = k == 0 ? 0 : std::min(k, v.size()) - 1;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(idx), v.end());
  return v[idx];
}

/// Mean, 95th percentile (nearest rank, as percentile()), maximum and sum of per-step samples
/// (e.g. the LTM loads of each step: the replay's and the MRPT host's `loads_per_step`); all 0
/// for no sample. O(n).
struct StepSummary {
  double mean = 0, p95 = 0, max = 0, total = 0;
};
[[nodiscard]] inline StepSummary summarize_steps(const std::vector<double>& v) {
  StepSummary s;
  if (v.empty()) return s;
  for (double x : v) s.total += x;
  s.mean = s.total / static_cast<double>(v.size());
  s.p95 = percentile(v, 0.95);
  s.max = *std::max_element(v.begin(), v.end());
  return s;
}

REGIONMEM_END_NAMESPACE
