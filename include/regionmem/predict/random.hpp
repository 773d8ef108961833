// SPDX-License-Identifier: BSD-3-Clause
// regionmem: portable random numbers for seeded training (std::mt19937_64 plus our own mappings).
//
// std::uniform_*_distribution differ between standard libraries, so a seeded run would not be
// reproducible across platforms; these mappings are fully specified. Not thread-safe per engine.
#pragma once

#include <cstddef>
#include <cstdint>
#include <random>
#include <utility>
#include <vector>

#include "regionmem/version.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace predict {

using Engine = std::mt19937_64;  // the standard fixes its output sequence for a given seed

/// Uniform float in [0, 1): the top 24 bits of one draw.
[[nodiscard]] inline float uniform01(Engine& rng) { return static_cast<float>(rng() >> 40) * (1.0f / 16777216.0f); }

/// Uniform double in [0, 1): the top 53 bits of one draw.
[[nodiscard]] inline double uniform01d(Engine& rng) {
  return static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0);
}

/// Uniform integer in [0, n), n > 0, unbiased (rejection of the incomplete top range).
[[nodiscard]] inline std::uint64_t uniform_index(Engine& rng, std::uint64_t n) {
  const std::uint64_t limit = UINT64_MAX - (UINT64_MAX % n);
  std::uint64_t x = rng();
  while (x >= limit) x = rng();
  return x % n;
}

/// Fisher-Yates shuffle with uniform_index. O(n).
template <class T>
void shuffle(std::vector<T>& v, Engine& rng) {
  for (std::size_t i = v.size(); i > 1; --i) {
    const auto j = static_cast<std::size_t>(uniform_index(rng, i));
    std::swap(v[i - 1], v[j]);
  }
}

}  // namespace predict
REGIONMEM_END_NAMESPACE
