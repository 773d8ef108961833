// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the one home of the library's counter-based random numbers — splitmix64's mixing
// function, a stream over it, uniform numbers and the Box–Muller normal. Everything here is a pure
// function of its integer inputs, bit for bit on every platform (std::log / std::cos / std::sqrt
// of the host libm aside), which is what seeded evaluations, synthetic worlds and tests need.
// (predict/random.hpp maps std::mt19937_64 draws the same portable way for training.)
//
// - mix64(z): splitmix64's output for state z (Steele, Lea & Flood 2014; Stafford's "Mix13"
//   finaliser of z + golden_gamma). A bijection of 64-bit integers with good avalanche.
// - hash_combine(h, v): a seed derived from a seed and a value (cells, nodes, passes, views).
// - light_mix(seed, n): a weaker two-round mix, only for ContinualRegionPredictor's eviction.
// - HashStream{state, step}: the stream mix64(state), mix64(state + step), ...; step 1 (the
//   default) is a counter-based hash stream, step golden_gamma is exactly splitmix64
//   (splitmix64(seed) makes one). at(k) is the k-th number without advancing.
// Thread-safety: a HashStream is a value; do not share one between threads.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>

#include "regionmem/version.hpp"

REGIONMEM_BEGIN_NAMESPACE

/// 2^64 / golden ratio, splitmix64's increment.
inline constexpr std::uint64_t golden_gamma = 0x9E3779B97F4A7C15ull;

/// splitmix64's output for state z: Mix13 of z + golden_gamma.
[[nodiscard]] constexpr std::uint64_t mix64(std::uint64_t z) noexcept {
  z += golden_gamma;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

/// A seed from a seed `h` and a value `v` (order matters).
[[nodiscard]] constexpr std::uint64_t hash_combine(std::uint64_t h, std::uint64_t v) noexcept {
  return mix64(h ^ mix64(v));
}

/// A lighter two-round mix (xor-shift 31, multiply, xor-shift 29) of seed ^ golden_gamma · (n + 1):
/// the n-th draw of ContinualRegionPredictor's eviction. Weaker than mix64 (no second multiply),
/// kept as it is so that a model evicts the same samples as before; prefer mix64 for new code.
[[nodiscard]] constexpr std::uint64_t light_mix(std::uint64_t seed, std::uint64_t n) noexcept {
  std::uint64_t h = seed ^ (golden_gamma * (n + 1));
  h ^= h >> 31;
  h *= 0xBF58476D1CE4E5B9ull;
  h ^= h >> 29;
  return h;
}

/// The uniform double in [0, 1) of the top 53 bits of `x`.
[[nodiscard]] constexpr double unit_interval(std::uint64_t x) noexcept {
  return static_cast<double>(x >> 11) * 0x1.0p-53;
}

/// Box–Muller: a standard normal from u1 in (0, 1] and u2 in [0, 1) (cosine branch).
[[nodiscard]] inline double box_muller(double u1, double u2) noexcept {
  return std::sqrt(-2 * std::log(u1)) * std::cos(2 * std::numbers::pi * u2);
}

/// The stream mix64(state), mix64(state + step), mix64(state + 2 step), ...
struct HashStream {
  std::uint64_t state;
  std::uint64_t step = 1;

  /// The next 64-bit number.
  std::uint64_t next() noexcept {
    const std::uint64_t z = mix64(state);
    state += step;
    return z;
  }
  /// The k-th number from the current state, without advancing.
  [[nodiscard]] constexpr std::uint64_t at(std::uint64_t k) const noexcept { return mix64(state + step * k); }
  /// Uniform in [0, 1) (53 bits of one number).
  double uniform() noexcept { return unit_interval(next()); }
  /// Uniform in [-1, 1) as float: components of random directions in high dimension.
  float symmetric() noexcept { return static_cast<float>(2.0 * uniform() - 1.0); }
  /// Uniform integer in [lo, hi] by modulo (bias negligible for hi - lo far below 2^64).
  int uniform_int(int lo, int hi) noexcept {
    return lo + static_cast<int>(next() % static_cast<std::uint64_t>(hi - lo + 1));
  }
  /// A standard normal from two uniforms (Box–Muller; u1 kept away from 0).
  double normal() noexcept {
    const double u1 = std::max(uniform(), 1e-300), u2 = uniform();
    return box_muller(u1, u2);
  }
};

/// The splitmix64 generator seeded with `seed` (its first number is mix64(seed)).
[[nodiscard]] constexpr HashStream splitmix64(std::uint64_t seed) noexcept { return HashStream{seed, golden_gamma}; }

REGIONMEM_END_NAMESPACE
