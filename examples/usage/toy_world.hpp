// SPDX-License-Identifier: BSD-3-Clause
// The toy world of the usage examples (regionmem-toy-host, regionmem-threaded-host): a TOY
// appearance model (not images, and not the replay's appearance model of docs/evaluation.md: 32
// random plane-wave features of the position plus the heading, with Gaussian noise; nearby poses
// look alike), the cosine the hosts search with, a pose check standing in for geometric
// verification, and the host's own storage (descriptors of STM + WM nodes in RAM, LTM nodes on
// "disk") that applies a Decision. Example code, not part of the library.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <numbers>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "regionmem/core/random.hpp"
#include "regionmem/eval/pose_index.hpp"
#include "regionmem/graph/node.hpp"
#include "regionmem/memory/params.hpp"

namespace toy_world {

using namespace regionmem;
using Id = std::int64_t;
using Descriptor = std::vector<float>;

constexpr std::size_t dim = 32;

/// Toy appearance: plane waves of the position (wavelengths 40-120 m) and the heading, plus noise.
struct ToyAppearance {
  std::vector<Eigen::Vector2d> dirs;
  std::vector<double> phases;
  explicit ToyAppearance(std::uint64_t seed) {
    HashStream rng = splitmix64(seed);
    for (std::size_t j = 0; j < dim - 2; ++j) {
      const double a = 2.0 * std::numbers::pi * rng.uniform();
      const double wavelength = 40.0 + 80.0 * rng.uniform();
      dirs.emplace_back(std::cos(a) * 2.0 * std::numbers::pi / wavelength, std::sin(a) * 2.0 * std::numbers::pi / wavelength);
      phases.push_back(2.0 * std::numbers::pi * rng.uniform());
    }
  }
  Descriptor operator()(const Eigen::Vector2d& p, double heading, double noise, HashStream& rng) const {
    Descriptor d(dim);
    for (std::size_t j = 0; j + 2 < dim; ++j) d[j] = static_cast<float>(std::cos(dirs[j].dot(p) + phases[j]));
    d[dim - 2] = static_cast<float>(2.0 * std::cos(heading));
    d[dim - 1] = static_cast<float>(2.0 * std::sin(heading));
    double n2 = 0;
    for (auto& x : d) {
      x += static_cast<float>(noise * rng.normal());
      n2 += static_cast<double>(x) * static_cast<double>(x);
    }
    const auto inv = static_cast<float>(1.0 / std::sqrt(n2));
    for (auto& x : d) x *= inv;
    return d;
  }
};

float cosine(const Descriptor& a, const Descriptor& b) {
  float s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}

bool within(const PoseNode2d& a, const PoseNode2d& b, double radius, double max_deg) {
  return (a.position - b.position).norm() <= radius &&
         eval::angle_difference(a.heading, b.heading) <= max_deg * std::numbers::pi / 180.0;
}

/// The host's own storage: descriptors of STM + WM nodes in RAM, LTM nodes on "disk".
struct HostDatabase {
  std::unordered_map<Id, Descriptor> ram, disk;
  void apply(const memory::Decision<Id>& d) {
    for (Id id : d.retrieved) move(disk, ram, id, "retrieved node is not on disk");
    for (Id id : d.transferred) move(ram, disk, id, "transferred node is not in RAM");
  }
  static void move(std::unordered_map<Id, Descriptor>& from, std::unordered_map<Id, Descriptor>& to, Id id,
                   const char* what) {
    auto it = from.find(id);
    if (it == from.end()) throw std::logic_error(std::string(what) + ": " + std::to_string(id));
    to.emplace(id, std::move(it->second));
    from.erase(it);
  }
};


}  // namespace toy_world
