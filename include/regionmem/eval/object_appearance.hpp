// SPDX-License-Identifier: BSD-3-Clause
// regionmem::eval — the replay's real LiDAR appearance (docs/evaluation.md, "Real appearance"):
// node i of a replay is the scan `frame_of_node[i]` of an objects file (eval/lidar_objects.hpp);
// its descriptor is the ObjectPlaceDescriptor of that scan's objects (cosine similarity = dot of
// the L2-normalised histograms), its observation the scan's objects as labelled ground-plane
// points (label = class), which verify() registers (eval/registration.hpp: 2-point RANSAC over
// class-consistent pairs). No pose enters either: the trajectory's poses only place the nodes and
// score the result.
//
// There is one scan per node, so the exploration and the evaluated pass see the same data (the
// paper protocol is in-sample by construction). Training view k of explored node i is a real
// neighbouring scan: frame_of_node[i] + training_offsets[k] (clamped to the file; views past the
// list reuse it cyclically), i.e. the same place a few metres along the drive.
//
// kitti_frames_of_nodes(): KITTI stamps are frame · 0.1 s (io/trajectory.hpp), so the scan of a
// 1 Hz node is stamp / period rounded. kitti_objects_replay() reads a KITTI sequence's poses and
// objects file into what replay() takes (regionmem-replay --objects and the Python bindings);
// use_objects_acceptance() sets the acceptance chosen for real objects.
// Failure modes: invalid_argument when a node's scan is past the objects file or a stamp is not a
// frame time; invalid descriptor parameters -> invalid_argument.
// Cost: O(n · k²) descriptors (k objects per scan), memory O(n · D). Thread-safety: pure functions.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "regionmem/eval/ground_truth.hpp"
#include "regionmem/eval/lidar_objects.hpp"
#include "regionmem/eval/loop_search.hpp"
#include "regionmem/eval/registration.hpp"
#include "regionmem/eval/replay.hpp"
#include "regionmem/eval/synthetic_town.hpp"
#include "regionmem/io/trajectory.hpp"
#include "regionmem/predict/binary.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

struct ObjectAppearanceParams {
  ObjectDescriptorParams descriptor{};  ///< 1 m soft bins to 50 m
  /// Scan offsets of the training views (frames, relative to the node's scan): 0, then the scans
  /// 0.2 s and 0.4 s before and after.
  std::vector<long> training_offsets{0, 2, -2, 4, -4};
  void validate() const {
    descriptor.validate();
    if (training_offsets.empty()) throw invalid_argument("ObjectAppearanceParams: training_offsets is empty");
  }
};

/// The scan index of every node from its stamp (KITTI: stamp = frame · frame_period).
[[nodiscard]] inline std::vector<std::size_t> kitti_frames_of_nodes(const std::vector<GroundTruthNode>& nodes,
                                                                    double frame_period = 0.1) {
  if (!(frame_period > 0) || !std::isfinite(frame_period))
    throw invalid_argument("kitti_frames_of_nodes: frame_period must be finite and > 0");
  std::vector<std::size_t> out;
  out.reserve(nodes.size());
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    const double f = nodes[i].stamp / frame_period;
    const double r = std::round(f);
    if (!(r >= 0) || std::abs(f - r) > 1e-3)
      throw invalid_argument("kitti_frames_of_nodes: node " + std::to_string(i) + " stamp " +
                             std::to_string(nodes[i].stamp) + " s is not a frame time");
    out.push_back(static_cast<std::size_t>(r));
  }
  return out;
}

/// The replay appearance of nodes whose scans are `frame_of_node` in `frames` (see the file comment).
[[nodiscard]] inline ReplayAppearance object_appearance(std::shared_ptr<const ObjectFrames> frames,
                                                        const std::vector<std::size_t>& frame_of_node,
                                                        const ObjectAppearanceParams& p = {}) {
  p.validate();
  if (!frames) throw invalid_argument("object_appearance: no objects");
  for (std::size_t i = 0; i < frame_of_node.size(); ++i)
    if (frame_of_node[i] >= frames->frames())
      throw invalid_argument("object_appearance: node " + std::to_string(i) + " is scan " +
                             std::to_string(frame_of_node[i]) + " but the objects file has " +
                             std::to_string(frames->frames()) + " frames");
  auto describer = std::make_shared<const ObjectPlaceDescriptor>(p.descriptor);
  ReplayAppearance a;
  a.name = "kitti-objects";
  DescriptorTable d;
  d.dim = describer->dimension();
  d.data.resize(frame_of_node.size() * d.dim);
  ObservationTable o;
  o.views.reserve(frame_of_node.size());
  for (std::size_t i = 0; i < frame_of_node.size(); ++i) {
    const auto objs = frames->frame(frame_of_node[i]);
    describer->compute(objs, d.at(i));
    o.views.push_back(labelled_points(objs));
  }
  a.explore_descriptors = d;
  a.evaluate_descriptors = std::move(d);
  a.explore_observations = o;
  a.evaluate_observations = std::move(o);
  a.training_view = [frames, describer, frame_of_node, offsets = p.training_offsets](std::size_t i, std::size_t k,
                                                                                     std::span<float> out) {
    const long last = static_cast<long>(frames->frames()) - 1;
    const long f = std::clamp(static_cast<long>(frame_of_node[i]) + offsets[k % offsets.size()], 0L, last);
    describer->compute(frames->frame(static_cast<std::size_t>(f)), out);
  };
  return a;
}

/// The binarised appearance (regionmem-replay --binarize median): every descriptor d of `a` (both
/// tables and every training view) is replaced by the sign encoding of its bits
/// predict::binarize_above_median(d) — +1/√D where the bit is set, −1/√D elsewhere — so the loop
/// search's dot product of two descriptors is 1 − 2h/D for their Hamming distance h (a Hamming
/// search), and predict::SignBitsRegionPredictor reads the bits back from the signs.
/// Throws what binarize_above_median throws (a non-finite or empty descriptor). O(n · D).
inline void binarize_appearance(ReplayAppearance& a) {
  auto encode = [](std::span<float> d) {
    std::vector<std::uint64_t> w(predict::binary_words(d.size()));
    predict::binarize_above_median(d, w);
    const float v = 1.0f / std::sqrt(static_cast<float>(d.size()));
    for (std::size_t i = 0; i < d.size(); ++i) d[i] = ((w[i / 64] >> (i % 64)) & 1U) != 0 ? v : -v;
  };
  for (DescriptorTable* t : {&a.explore_descriptors, &a.evaluate_descriptors})
    if (t->dim > 0)
      for (std::size_t i = 0; i < t->data.size() / t->dim; ++i) encode(t->at(i));
  a.training_view = [view = std::move(a.training_view), encode](std::size_t i, std::size_t k, std::span<float> out) {
    view(i, k, out);
    encode(out);
  };
  a.name += "-binary-median";
}

/// The acceptance on real objects: similarity >= 0.85, registration with RegistrationParams'
/// defaults (eps 0.5 m, >= 7 inliers, >= 70 % of the smaller scan), chosen on KITTI 00 with
/// unbounded memory (docs/evaluation.md). The other fields of `a` are kept.
inline void use_objects_acceptance(AcceptanceRule& a) {
  a.min_similarity = 0.85;
  a.registration = RegistrationParams{};
}

/// A KITTI sequence replayed on its real LiDAR objects: the trajectory at 1 Hz and the appearance
/// source replay() takes.
struct KittiObjectsReplay {
  io::Trajectory trajectory;
  AppearanceSource source;
};

/// Reads the KITTI poses of every frame of a sequence (`poses_path`) and its objects file
/// (`objects_path`, eval/lidar_objects.hpp). Throws invalid_argument when the objects file does not
/// cover the poses' frames (not the same sequence); the readers' io_error / format_error otherwise.
[[nodiscard]] inline KittiObjectsReplay kitti_objects_replay(const std::string& poses_path,
                                                             const std::string& objects_path,
                                                             const ObjectAppearanceParams& p = {}) {
  p.validate();
  const io::Trajectory full =
      io::read_trajectory_file(poses_path, io::TrajectoryFormat::kitti, io::TrajectoryReadOptions{});
  auto frames = std::make_shared<const ObjectFrames>(read_objects_file(objects_path));
  if (frames->frames() != full.pose_count())
    throw invalid_argument("kitti_objects_replay: '" + objects_path + "' covers " + std::to_string(frames->frames()) +
                           " frames but the trajectory '" + poses_path + "' has " + std::to_string(full.pose_count()) +
                           " poses: not the same sequence");
  KittiObjectsReplay out;
  out.trajectory = subsample(full, 1.0);
  out.source = [frames, p](const std::vector<GroundTruthNode>& nodes, const ReplayParams&) {
    return object_appearance(frames, kitti_frames_of_nodes(nodes), p);
  };
  return out;
}

}  // namespace eval
REGIONMEM_END_NAMESPACE
