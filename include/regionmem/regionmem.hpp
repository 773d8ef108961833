// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the umbrella header — everything that needs only Eigen and the standard library.
// JSON I/O is separate (regionmem/io/json.hpp, io/clustering_json.hpp, io/predict_json.hpp,
// io/memory_json.hpp, io/session_state.hpp), so including this header does not pull in
// nlohmann-json.
#pragma once

#include "regionmem/version.hpp"
#include "regionmem/core/assert.hpp"
#include "regionmem/core/error.hpp"
#include "regionmem/core/types.hpp"
#include "regionmem/graph/node.hpp"
#include "regionmem/graph/map_graph.hpp"
#include "regionmem/metric/distance.hpp"
#include "regionmem/clustering/changes.hpp"
#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/predict/predict.hpp"
#include "regionmem/memory/working_memory.hpp"
#include "regionmem/memory/policies.hpp"
#include "regionmem/io/trajectory.hpp"
#include "regionmem/io/descriptors.hpp"
#include "regionmem/io/svg.hpp"
#include "regionmem/io/clustering_svg.hpp"
#include "regionmem/eval/pose_index.hpp"
#include "regionmem/eval/synthetic_town.hpp"
#include "regionmem/eval/trajectory_graph.hpp"
#include "regionmem/eval/ground_truth.hpp"
#include "regionmem/eval/appearance.hpp"
#include "regionmem/eval/replay.hpp"
