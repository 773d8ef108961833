// SPDX-License-Identifier: BSD-3-Clause
// regionmem::eval — real LiDAR appearance: the semantic objects of each scan (centroids of
// vehicles, trunks and poles, as segmented from KITTI's Velodyne scans; data/README.md), a strict
// reader for them, and a place descriptor a LiDAR host could ship.
//
// File format (one object per line, after optional '#' comment lines):
//   frame class x y z
// frame: scan index, non-decreasing from line to line; class: 0 vehicle, 1 trunk, 2 pole;
// x y z: the centroid in that scan's own sensor frame (metres; x forward, y left, z up).
// Frames without objects are empty frames.
//
// Place descriptor (ObjectPlaceDescriptor): for every unordered pair of a scan's objects, its
// ground-plane distance d (metres) votes into the histogram of its class pair (6 pairs for 3
// classes) with a linear soft bin (the two nearest bin centres share the vote); distances beyond
// max_range are ignored; the concatenated histograms are L2-normalised. Pairwise distances do not
// change under a rotation or translation of the scan, so the descriptor is invariant to the
// sensor's heading (a revisit in the same lane gives the same histograms up to segmentation
// noise). A scan with fewer than two objects gives the zero vector. Cost O(n²) per scan.
// Failure modes: parse_error (file and line) for malformed lines, a class outside 0..2, a frame
// that goes back, a non-finite or out-of-range (|v| > 1e4 m) coordinate; io_error for files.
// Thread-safety: the types are values; compute() is const.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <istream>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "regionmem/core/error.hpp"
#include "regionmem/io/detail/text.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

/// Semantic classes of the objects.
enum class ObjectClass : std::uint8_t { vehicle = 0, trunk = 1, pole = 2 };
inline constexpr std::size_t object_class_count = 3;

struct SemanticObject {
  ObjectClass cls = ObjectClass::vehicle;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  ///< in the scan's sensor frame (m)
};

/// The objects of every scan, frame by frame (frames without objects are empty).
class ObjectFrames {
 public:
  [[nodiscard]] std::size_t frames() const noexcept { return offsets_.empty() ? 0 : offsets_.size() - 1; }
  [[nodiscard]] std::size_t objects() const noexcept { return objects_.size(); }
  /// The objects of frame f (empty for f >= frames()).
  [[nodiscard]] std::span<const SemanticObject> frame(std::size_t f) const noexcept {
    if (f + 1 >= offsets_.size()) return {};
    return {objects_.data() + offsets_[f], offsets_[f + 1] - offsets_[f]};
  }
  /// Appends an object to frame f >= the last frame (frames in between become empty).
  void add(std::size_t f, const SemanticObject& o) {
    if (!offsets_.empty() && f + 2 < offsets_.size())
      throw invalid_argument("ObjectFrames::add: frame " + std::to_string(f) + " is before the last frame " +
                             std::to_string(frames() - 1));
    if (offsets_.empty()) offsets_.push_back(0);
    if (offsets_.size() < f + 2) offsets_.resize(f + 2, offsets_.back());  // frames in between: empty
    objects_.push_back(o);
    ++offsets_.back();
  }
  /// Pads with empty frames up to n frames (n >= frames()).
  void resize_frames(std::size_t n) {
    if (n < frames()) throw invalid_argument("ObjectFrames::resize_frames: would drop frames");
    if (offsets_.empty()) offsets_.push_back(0);
    offsets_.resize(n + 1, offsets_.back());
  }

 private:
  std::vector<std::size_t> offsets_;  // frame f: objects_[offsets_[f], offsets_[f + 1])
  std::vector<SemanticObject> objects_;
};

/// Largest accepted |coordinate| of an object, metres (a LiDAR object is within a few hundred m).
inline constexpr double max_object_coordinate = 1e4;

/// Reads the objects file format above from `in`; `source` names it in errors.
[[nodiscard]] inline ObjectFrames read_objects(std::istream& in, const std::string& source) {
  ObjectFrames out;
  std::string line;
  std::vector<std::string_view> f;
  std::size_t n = 0;
  std::size_t last_frame = 0;
  bool any = false;
  while (io::detail::get_line(in, line)) {
    ++n;
    const auto t = io::detail::trim(line);
    if (t.empty() || t.front() == '#') continue;
    io::detail::split(t, ' ', f);
    if (f.size() != 5)
      throw parse_error(source, n, "expected 5 fields 'frame class x y z', got " + std::to_string(f.size()));
    const auto frame = io::detail::parse_integer<std::uint32_t>(f[0], source, n, "frame");
    const auto cls = io::detail::parse_integer<unsigned>(f[1], source, n, "class");
    if (cls >= object_class_count) throw parse_error(source, n, "class " + std::to_string(cls) + " is not 0, 1 or 2");
    if (any && frame < last_frame)
      throw parse_error(
          source, n, "frame " + std::to_string(frame) + " goes back (after frame " + std::to_string(last_frame) + ")");
    SemanticObject o;
    o.cls = static_cast<ObjectClass>(cls);
    const char* axis[3] = {"x", "y", "z"};
    for (int k = 0; k < 3; ++k) {
      const double v = io::detail::parse_finite(f[static_cast<std::size_t>(k) + 2], source, n, axis[k]);
      if (std::abs(v) > max_object_coordinate)
        throw parse_error(source, n,
                          std::string(axis[k]) + " '" + std::string(f[static_cast<std::size_t>(k) + 2]) +
                              "' is out of range (|coordinate| > 1e4 m)");
      o.position[k] = v;
    }
    out.add(frame, o);
    last_frame = frame;
    any = true;
  }
  if (in.bad()) throw io_error("error while reading '" + source + "'");
  if (!any) throw parse_error(source, n, "no object");
  return out;
}

[[nodiscard]] inline ObjectFrames read_objects_file(const std::string& path) {
  auto in = io::detail::open_input(path);
  return read_objects(in, path);
}

struct ObjectDescriptorParams {
  double max_range = 50.0;  ///< pair distances beyond are ignored (m)
  double bin = 1.0;         ///< histogram bin width (m)
  void validate() const {
    if (!(bin > 0) || !std::isfinite(bin)) throw invalid_argument("ObjectDescriptorParams: bin must be finite and > 0");
    if (!(max_range >= bin) || !std::isfinite(max_range))
      throw invalid_argument("ObjectDescriptorParams: max_range must be finite and >= bin");
    if (max_range / bin > 100000) throw invalid_argument("ObjectDescriptorParams: more than 100000 bins");
  }
  friend bool operator==(const ObjectDescriptorParams&, const ObjectDescriptorParams&) = default;
};

/// Rotation-invariant place descriptor of a scan's objects (see the file comment).
class ObjectPlaceDescriptor {
 public:
  static constexpr std::size_t class_pairs = object_class_count * (object_class_count + 1) / 2;

  explicit ObjectPlaceDescriptor(ObjectDescriptorParams p = {}) : p_((p.validate(), p)) {
    bins_ = static_cast<std::size_t>(std::ceil(p_.max_range / p_.bin));
  }
  [[nodiscard]] const ObjectDescriptorParams& params() const noexcept { return p_; }
  [[nodiscard]] std::size_t bins() const noexcept { return bins_; }
  [[nodiscard]] std::size_t dimension() const noexcept { return class_pairs * bins_; }

  /// Index of the unordered class pair (a, b) in 0..5.
  [[nodiscard]] static std::size_t pair_index(ObjectClass a, ObjectClass b) noexcept {
    auto i = static_cast<std::size_t>(a), j = static_cast<std::size_t>(b);
    if (i > j) std::swap(i, j);
    return i * object_class_count - i * (i + 1) / 2 + j;
  }

  /// Writes the descriptor of `objects` into out (size dimension(); dimension_mismatch otherwise).
  void compute(std::span<const SemanticObject> objects, std::span<float> out) const {
    if (out.size() != dimension()) throw dimension_mismatch("ObjectPlaceDescriptor::compute", dimension(), out.size());
    std::fill(out.begin(), out.end(), 0.0f);
    std::vector<double> h(dimension(), 0.0);
    for (std::size_t a = 0; a < objects.size(); ++a)
      for (std::size_t b = a + 1; b < objects.size(); ++b) {
        const double d = (objects[a].position.head<2>() - objects[b].position.head<2>()).norm();
        if (!(d < p_.max_range)) continue;
        // Bin centres at (k + 0.5) * bin: the vote is shared by the two nearest centres.
        const double x = d / p_.bin - 0.5;
        const double lo = std::floor(x);
        const double w_hi = x - lo;
        const std::size_t base = pair_index(objects[a].cls, objects[b].cls) * bins_;
        const auto k = static_cast<std::ptrdiff_t>(lo);
        if (k >= 0)
          h[base + static_cast<std::size_t>(k)] += 1.0 - w_hi;
        else
          h[base] += 1.0 - w_hi;  // below the first centre: all to bin 0
        if (k + 1 < static_cast<std::ptrdiff_t>(bins_))
          h[base + static_cast<std::size_t>(k + 1)] += w_hi;
        else
          h[base + bins_ - 1] += w_hi;
      }
    double n2 = 0;
    for (double v : h) n2 += v * v;
    if (n2 == 0) return;
    const double inv = 1.0 / std::sqrt(n2);
    for (std::size_t i = 0; i < h.size(); ++i) out[i] = static_cast<float>(h[i] * inv);
  }
  [[nodiscard]] std::vector<float> compute(std::span<const SemanticObject> objects) const {
    std::vector<float> out(dimension());
    compute(objects, out);
    return out;
  }

 private:
  ObjectDescriptorParams p_;
  std::size_t bins_ = 0;
};

}  // namespace eval
REGIONMEM_END_NAMESPACE
