// SPDX-License-Identifier: BSD-3-Clause
// regionmem::eval — the evaluation component's umbrella (CMake target regionmem::eval): trajectory
// readers, ground-truth loop events from poses, the synthetic appearance model and worlds, the
// replay protocols (paper, sessions, prefix, online) with their pluggable appearance (synthetic or
// real LiDAR objects) and acceptance rule, and the SVG writers.
// A host measures its own integration with these the way regionmem measures its own
// (docs/evaluation.md). Separate from the library's umbrella (regionmem/regionmem.hpp).
#pragma once

#include "regionmem/eval/appearance.hpp"
#include "regionmem/eval/gardens_point_replay.hpp"
#include "regionmem/eval/ground_truth.hpp"
#include "regionmem/eval/large_world.hpp"
#include "regionmem/eval/lidar_objects.hpp"
#include "regionmem/eval/loop_search.hpp"
#include "regionmem/eval/object_appearance.hpp"
#include "regionmem/eval/online.hpp"
#include "regionmem/eval/pose_index.hpp"
#include "regionmem/eval/registration.hpp"
#include "regionmem/eval/rehearsal.hpp"
#include "regionmem/eval/replay.hpp"
#include "regionmem/eval/synthetic_observation.hpp"
#include "regionmem/eval/synthetic_town.hpp"
#include "regionmem/eval/trajectory_graph.hpp"
#include "regionmem/io/clustering_svg.hpp"
#include "regionmem/io/descriptors.hpp"
#include "regionmem/io/svg.hpp"
#include "regionmem/io/trajectory.hpp"
#include "regionmem/regionmem.hpp"
