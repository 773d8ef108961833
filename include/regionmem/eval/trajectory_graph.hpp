// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the node graph of a trajectory session, as the evaluation protocol builds it — one
// node per pose (read the trajectory at 1 Hz first), odometry links between consecutive nodes, and
// proximity links to earlier nodes that match the PoseMatchRule (standing in for loop closures).
//
// Complexity: O(nodes · local density) through PoseIndex. Throws what MapGraph throws.
#pragma once

#include <cstdint>

#include "regionmem/eval/pose_index.hpp"
#include "regionmem/graph/map_graph.hpp"
#include "regionmem/io/trajectory.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

struct TrajectoryGraphOptions {
  bool proximity_links = true;
  PoseMatchRule proximity{};            ///< 5 m, 20 degrees, more than 10 s older
  std::size_t max_proximity_links = 0;  ///< per new node, nearest first; 0 = all matches
  std::int64_t first_id = 0;            ///< node i of the session gets id first_id + i
};

using TrajectoryGraph = MapGraph<PoseNode2d>;

/// Builds the graph of one session. Node i has id options.first_id + i, the pose's position,
/// heading and stamp.
[[nodiscard]] inline TrajectoryGraph build_trajectory_graph(const io::TrajectorySession& session,
                                                            const TrajectoryGraphOptions& options = {}) {
  options.proximity.validate();
  TrajectoryGraph g;
  g.reserve(session.poses.size());
  PoseIndex<std::int64_t> index(options.proximity.radius);
  for (std::size_t i = 0; i < session.poses.size(); ++i) {
    const auto& p = session.poses[i];
    PoseNode2d n;
    n.id = options.first_id + static_cast<std::int64_t>(i);
    n.position = p.position;
    n.heading = p.heading;
    n.stamp = p.stamp;
    g.add_node(n);
    if (i > 0) g.add_link(n.id - 1, n.id, LinkKind::odometry);
    if (options.proximity_links) {
      const auto m = index.matches(p.position, p.heading, p.stamp, options.proximity);
      std::size_t added = 0;
      for (const auto& e : m) {
        if (options.max_proximity_links != 0 && added >= options.max_proximity_links) break;
        if (g.add_link(e.id, n.id, LinkKind::proximity)) ++added;
      }
      index.insert(n.id, p.position, p.heading, p.stamp);
    }
  }
  return g;
}

}  // namespace eval
REGIONMEM_END_NAMESPACE
