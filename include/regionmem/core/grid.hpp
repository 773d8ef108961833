// SPDX-License-Identifier: BSD-3-Clause
// regionmem: cell coordinates and keys of the 2-D spatial hashes (memory/detail/spatial_grid.hpp,
// eval/pose_index.hpp). Internal.
#pragma once

#include <cmath>
#include <cstdint>

#include "regionmem/version.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace detail {

/// The cell coordinate floor(v / cell), saturated to [-2^31, 2^31 - 1] before the conversion (a
/// coordinate of 1e300 m would overflow long long: undefined behaviour). Far-away positions then
/// share the edge cells, which keeps a query a superset of the true neighbourhood (callers check
/// the distance). Precondition: cell > 0.
[[nodiscard]] inline long long grid_cell(double v, double cell) noexcept {
  constexpr double edge = 2147483648.0;  // 2^31
  const double q = std::floor(v / cell);
  if (!(q > -edge)) return -static_cast<long long>(edge);  // also NaN (positions are finite)
  if (!(q < edge)) return static_cast<long long>(edge) - 1;
  return static_cast<long long>(q);
}

/// Packs two cell coordinates (32 bits each) into one key: distinct cells within +-2^31 cells never
/// share a key (a shared key would report a cell's entries twice).
[[nodiscard]] inline std::uint64_t grid_key(long long x, long long y) noexcept {
  return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(x)) << 32) |
         static_cast<std::uint64_t>(static_cast<std::uint32_t>(y));
}

}  // namespace detail
REGIONMEM_END_NAMESPACE
