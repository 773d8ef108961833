// SPDX-License-Identifier: BSD-3-Clause
// regionmem::eval — what a camera with depth would give a host for geometric verification in the
// synthetic world (eval/appearance.hpp): the landmarks of one view, each as its appearance label
// and its ground-plane position in the camera's frame (x forward, y left), with the view's own
// position noise. Aliased template cells copy their layout and appearance, so their landmarks
// carry the same labels as the template's: a repeated facade fools this verification as it
// fools PnP on real images. The observation is made at the node's true pose (the world makes the
// sensor data); the verifier (eval/registration.hpp, register_points) sees only two observations,
// never a pose.
// Cost O(landmarks in view). Deterministic for (model, pose, noise seed, params).
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "regionmem/core/random.hpp"
#include "regionmem/eval/appearance.hpp"
#include "regionmem/eval/registration.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

struct ObservationParams {
  double position_noise = 0.3;  ///< standard deviation of each landmark's position, per axis (m)
  void validate() const {
    if (!(position_noise >= 0) || !std::isfinite(position_noise))
      throw invalid_argument("ObservationParams: position_noise must be finite and >= 0");
  }
};

/// The landmarks the view from (position, heading) sees, in the view's frame.
[[nodiscard]] inline std::vector<LabelledPoint> observe_landmarks(const AppearanceModel& model,
                                                                  const Eigen::Vector2d& position, double heading,
                                                                  std::uint64_t noise_seed,
                                                                  const ObservationParams& p = {}) {
  p.validate();
  if (!position.allFinite() || !std::isfinite(heading)) throw non_finite_value("observe_landmarks: pose is not finite");
  const auto seen = model.visible_landmarks(position, heading);
  std::vector<LabelledPoint> out;
  out.reserve(seen.size());
  HashStream rng{hash_combine(noise_seed, 0x0B5E7ull)};
  const double c = std::cos(heading), s = std::sin(heading);
  for (const auto& l : seen) {
    const Eigen::Vector2d d = l.position - position;
    Eigen::Vector2d body(c * d.x() + s * d.y(), -s * d.x() + c * d.y());
    if (p.position_noise > 0) {
      const double nx = rng.normal(), ny = rng.normal();
      body += p.position_noise * Eigen::Vector2d(nx, ny);
    }
    out.push_back({l.appearance_seed, body});
  }
  return out;
}

}  // namespace eval
REGIONMEM_END_NAMESPACE
