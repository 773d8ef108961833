// SPDX-License-Identifier: BSD-3-Clause
// regionmem: a synthetic appearance model of an unbounded world (docs/evaluation.md, "Synthetic appearance model"). The public pose files
// carry no images, so the replay harness gives each node the descriptor this model computes from
// its pose; every number measured with it says so.
//
// The world: the ground plane is cut into square cells of `cell_size` metres; cell (i, j) holds
// `landmarks_per_cell` landmarks at uniform random places, each with a random appearance vector in
// R^D. Nothing is stored: a cell's landmarks are regenerated from (world seed, i, j) when a query
// needs them, so the world is unbounded and memory is O(D).
//
// Aliasing: with probability `alias_probability` a cell is a copy of one of `alias_templates`
// template cells (same landmark layout relative to the cell corner, same appearance vectors), the
// way repeated corridors or identical crossings look alike. Aliased cells seen from the same relative
// pose give nearly the same descriptor (only landmarks of the neighbouring cells differ).
//
// A view from (position, heading): every landmark within `view_range` metres and within
// `field_of_view_deg` / 2 of the heading contributes its appearance vector, weighted by
//   w = (1 - (d / view_range)^2)^2 · cos(pi · beta / field_of_view)
// (d: distance, beta: bearing relative to the heading), and cyclically shifted by an amount that
// depends on the bearing (linear interpolation between `bearing_bins` shifts of D / bearing_bins),
// so the same landmark seen at another bearing looks different: similarity decays with the
// distance travelled and with the heading difference, and a place seen the opposite way shares
// nothing with itself. Condition (lighting, season): appearance vector a becomes
// a + condition_shift · g(landmark, condition), g a landmark-specific random unit vector, so two
// conditions differ by about `condition_shift` per landmark. Noise: the normalised view plus
// `noise` · n, n a random unit vector from the observation seed; the result is normalised again.
// With no landmark in view, the descriptor is a random unit vector of the pose rounded to
// `cell_size` (rare with the defaults: about 15 landmarks in view).
//
// Cost per descriptor: O(cells within view_range · landmarks_per_cell · D), bounded by the local
// landmark density and independent of where the query is or how many were made before.
// Determinism: the result depends only on (world seed, params, position, heading, condition,
// noise seed), bit for bit on one platform (std::cos / std::exp / std::sqrt of the host libm).
// Failure modes: invalid parameters -> invalid_argument; non-finite pose -> non_finite_value.
// Thread-safety: const member functions may run concurrently.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <numbers>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "regionmem/core/error.hpp"
#include "regionmem/core/grid.hpp"
#include "regionmem/core/random.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

struct AppearanceParams {
  std::size_t dimension = 256;  ///< D, descriptor length
  double cell_size = 20.0;      ///< metres; one landmark cell
  std::size_t landmarks_per_cell = 6;
  double view_range = 30.0;  ///< metres
  double field_of_view_deg = 120.0;
  std::size_t bearing_bins = 3;     ///< distinct cyclic shifts across the field of view
  double alias_probability = 0.1;   ///< share of cells that copy a template cell
  std::size_t alias_templates = 8;  ///< number of template cells aliased cells copy
  double condition_shift = 0.3;     ///< per-landmark appearance change between two conditions
  double noise = 0.15;              ///< norm of the observation noise added to the unit view

  /// The same world at another scale: lengths (cell_size, view_range) times `s` — e.g. 0.25 for
  /// indoor trajectories, where a walking robot covers a quarter of a car's metres per second.
  [[nodiscard]] AppearanceParams scaled(double s) const {
    if (!(s > 0) || !std::isfinite(s))
      throw invalid_argument("AppearanceParams::scaled: factor must be finite and > 0, got " + std::to_string(s));
    AppearanceParams q = *this;
    q.cell_size *= s;
    q.view_range *= s;
    return q;
  }

  void validate() const {
    auto bad = [](const std::string& what) { throw invalid_argument("AppearanceParams: " + what); };
    if (dimension < 2) bad("dimension must be >= 2, got " + std::to_string(dimension));
    if (!(cell_size > 0) || !std::isfinite(cell_size))
      bad("cell_size must be finite and > 0, got " + std::to_string(cell_size));
    if (landmarks_per_cell == 0) bad("landmarks_per_cell must be >= 1");
    if (!(view_range > 0) || !std::isfinite(view_range))
      bad("view_range must be finite and > 0, got " + std::to_string(view_range));
    if (!(field_of_view_deg > 0) || !(field_of_view_deg <= 360))
      bad("field_of_view_deg must be in (0, 360], got " + std::to_string(field_of_view_deg));
    if (bearing_bins == 0 || bearing_bins > dimension)
      bad("bearing_bins must be in [1, dimension], got " + std::to_string(bearing_bins));
    if (!(alias_probability >= 0) || !(alias_probability <= 1))
      bad("alias_probability must be in [0, 1], got " + std::to_string(alias_probability));
    if (alias_templates == 0) bad("alias_templates must be >= 1");
    if (!(condition_shift >= 0) || !std::isfinite(condition_shift))
      bad("condition_shift must be finite and >= 0, got " + std::to_string(condition_shift));
    if (!(noise >= 0) || !std::isfinite(noise)) bad("noise must be finite and >= 0, got " + std::to_string(noise));
  }
};

namespace detail {
/// Fills `out` with a random vector of unit norm from `seed`.
inline void random_unit(std::uint64_t seed, std::span<float> out) {
  HashStream s{mix64(seed)};
  double n2 = 0;
  for (float& v : out) {
    v = s.symmetric();
    n2 += static_cast<double>(v) * v;
  }
  const float inv = n2 > 0 ? static_cast<float>(1.0 / std::sqrt(n2)) : 0.0f;
  for (float& v : out) v *= inv;
}
}  // namespace detail

/// Cosine similarity of two descriptors of equal length (0 when one is zero); throws
/// dimension_mismatch on different lengths.
[[nodiscard]] inline double cosine_similarity(std::span<const float> a, std::span<const float> b) {
  if (a.size() != b.size()) throw dimension_mismatch("cosine_similarity", a.size(), b.size());
  double ab = 0, aa = 0, bb = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    ab += static_cast<double>(a[i]) * b[i];
    aa += static_cast<double>(a[i]) * a[i];
    bb += static_cast<double>(b[i]) * b[i];
  }
  return aa > 0 && bb > 0 ? ab / std::sqrt(aa * bb) : 0.0;
}

class AppearanceModel {
 public:
  struct Landmark {
    Eigen::Vector2d position;
    std::uint64_t appearance_seed;  ///< equal seeds = equal appearance (aliased copies)
  };

  explicit AppearanceModel(std::uint64_t world_seed, AppearanceParams params = {}) : seed_(world_seed), p_(params) {
    p_.validate();
  }

  [[nodiscard]] const AppearanceParams& params() const noexcept { return p_; }
  [[nodiscard]] std::uint64_t world_seed() const noexcept { return seed_; }
  [[nodiscard]] std::size_t dimension() const noexcept { return p_.dimension; }

  /// The template a cell copies, or -1 when the cell is its own (probability 1 - alias_probability).
  [[nodiscard]] long long alias_template(long long cx, long long cy) const noexcept {
    HashStream s{cell_hash(cx, cy) ^ 0xA11A5ull};
    if (s.uniform() >= p_.alias_probability) return -1;
    return static_cast<long long>(s.next() % p_.alias_templates);
  }

  /// The landmarks of cell (cx, cy) (the cell spans [cx, cx + 1) · cell_size in x, same in y).
  [[nodiscard]] std::vector<Landmark> landmarks_in_cell(long long cx, long long cy) const {
    std::vector<Landmark> out;
    out.reserve(p_.landmarks_per_cell);
    const long long t = alias_template(cx, cy);
    const std::uint64_t layout =
        t < 0 ? cell_hash(cx, cy) : hash_combine(seed_ ^ 0x7E3Bull, static_cast<std::uint64_t>(t));
    HashStream s{layout};
    for (std::size_t k = 0; k < p_.landmarks_per_cell; ++k) {
      const double u = s.uniform(), v = s.uniform();
      out.push_back(Landmark{
          Eigen::Vector2d((static_cast<double>(cx) + u) * p_.cell_size, (static_cast<double>(cy) + v) * p_.cell_size),
          hash_combine(layout, k)});
    }
    return out;
  }

  /// The landmarks that contribute to the view from (position, heading), in the order the
  /// descriptor visits them.
  [[nodiscard]] std::vector<Landmark> visible_landmarks(const Eigen::Vector2d& position, double heading) const {
    std::vector<Landmark> v;
    for_each_visible(position, heading, [&](const Landmark& l, double, double) { v.push_back(l); });
    return v;
  }

  /// Number of landmarks that contribute to the view from (position, heading).
  [[nodiscard]] std::size_t landmarks_in_view(const Eigen::Vector2d& position, double heading) const {
    std::size_t n = 0;
    for_each_visible(position, heading, [&](const Landmark&, double, double) { ++n; });
    return n;
  }

  /// The descriptor of a view, written to `out` (size D, unit norm). `condition`: the session's
  /// lighting/season; `noise_seed`: this observation's noise (use a fresh one per observation).
  void descriptor(const Eigen::Vector2d& position, double heading, std::uint32_t condition, std::uint64_t noise_seed,
                  std::span<float> out) const {
    if (out.size() != p_.dimension)
      throw dimension_mismatch("AppearanceModel::descriptor output", p_.dimension, out.size());
    if (!position.allFinite() || !std::isfinite(heading))
      throw non_finite_value("AppearanceModel::descriptor: pose is not finite");
    const std::size_t d = p_.dimension;
    std::vector<float> acc(d, 0.0f), a(d), g(d);
    const std::size_t shift = d / p_.bearing_bins;
    const double half = p_.field_of_view_deg * std::numbers::pi / 360.0;
    bool any = false;
    for_each_visible(position, heading, [&](const Landmark& l, double w, double beta) {
      detail::random_unit(l.appearance_seed, a);
      if (p_.condition_shift > 0) {
        detail::random_unit(hash_combine(l.appearance_seed ^ 0xC0D1ull, condition), g);
        for (std::size_t i = 0; i < d; ++i) a[i] += static_cast<float>(p_.condition_shift) * g[i];
      }
      // Bearing -> fractional bin in [0, bins - 1].
      const double t =
          p_.bearing_bins == 1 ? 0.0 : (beta + half) / (2 * half) * static_cast<double>(p_.bearing_bins - 1);
      const std::size_t k = std::min(static_cast<std::size_t>(t), p_.bearing_bins - 1);
      const double f = t - static_cast<double>(k);
      const auto w0 = static_cast<float>(w * (1 - f)), w1 = static_cast<float>(w * f);
      const std::size_t s0 = k * shift, s1 = std::min(k + 1, p_.bearing_bins - 1) * shift;
      for (std::size_t i = 0; i < d; ++i) acc[(i + s0) % d] += w0 * a[i];
      if (w1 != 0.0f)
        for (std::size_t i = 0; i < d; ++i) acc[(i + s1) % d] += w1 * a[i];
      any = true;
    });
    if (!any) {
      const long long cx = cell_of(position.x()), cy = cell_of(position.y());
      detail::random_unit(hash_combine(cell_hash(cx, cy), 0xE3B7ull), acc);
    }
    normalise(acc);
    if (p_.noise > 0) {
      detail::random_unit(hash_combine(noise_seed, 0x40153ull), g);
      for (std::size_t i = 0; i < d; ++i) acc[i] += static_cast<float>(p_.noise) * g[i];
      normalise(acc);
    }
    std::copy(acc.begin(), acc.end(), out.begin());
  }

  [[nodiscard]] std::vector<float> descriptor(const Eigen::Vector2d& position, double heading, std::uint32_t condition,
                                              std::uint64_t noise_seed) const {
    std::vector<float> out(p_.dimension);
    descriptor(position, heading, condition, noise_seed, out);
    return out;
  }

 private:
  [[nodiscard]] std::uint64_t cell_hash(long long cx, long long cy) const noexcept {
    return hash_combine(hash_combine(seed_, static_cast<std::uint64_t>(cx)), static_cast<std::uint64_t>(cy));
  }
  /// The landmark cell of coordinate v (saturated, core/grid.hpp: a position beyond ±2^31 cells
  /// sees the edge cell, whose landmarks are out of range, so its view is the no-landmark one).
  [[nodiscard]] long long cell_of(double v) const noexcept { return regionmem::detail::grid_cell(v, p_.cell_size); }
  static void normalise(std::vector<float>& v) {
    double n2 = 0;
    for (float x : v) n2 += static_cast<double>(x) * x;
    if (n2 <= 0) return;
    const auto inv = static_cast<float>(1.0 / std::sqrt(n2));
    for (float& x : v) x *= inv;
  }
  /// visit(landmark, weight, bearing) for each landmark in view (weight > 0).
  template <class Visit>
  void for_each_visible(const Eigen::Vector2d& p, double heading, Visit&& visit) const {
    const double r = p_.view_range, r2 = r * r;
    const double fov = p_.field_of_view_deg * std::numbers::pi / 180.0, half = fov / 2;
    const long long x0 = cell_of(p.x() - r), x1 = cell_of(p.x() + r);
    const long long y0 = cell_of(p.y() - r), y1 = cell_of(p.y() + r);
    for (long long cx = x0; cx <= x1; ++cx)
      for (long long cy = y0; cy <= y1; ++cy)
        for (const Landmark& l : landmarks_in_cell(cx, cy)) {
          const Eigen::Vector2d v = l.position - p;
          const double d2 = v.squaredNorm();
          if (d2 >= r2) continue;
          double beta = std::atan2(v.y(), v.x()) - heading;
          beta = std::remainder(beta, 2 * std::numbers::pi);  // (-pi, pi]
          if (std::abs(beta) >= half) continue;
          const double q = 1 - d2 / r2;
          const double w = q * q * std::cos(std::numbers::pi * beta / fov);
          if (w > 0) visit(l, w, beta);
        }
  }

  std::uint64_t seed_;
  AppearanceParams p_;
};

}  // namespace eval
REGIONMEM_END_NAMESPACE
