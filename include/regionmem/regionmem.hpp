// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the library's umbrella header — core, graph, metric, clustering, predict, memory and
// the per-keyframe facade RegionMemory; it needs only Eigen and the standard library.
// JSON I/O is separate (regionmem/io/json.hpp, io/clustering_json.hpp, io/predict_json.hpp,
// io/memory_json.hpp, io/session_state.hpp, io/region_memory_json.hpp), so including this header
// does not pull in nlohmann-json. The evaluation component (ground truth, appearance models,
// replay protocols, readers) has its own umbrella, regionmem/eval/eval.hpp (CMake target
// regionmem::eval).
#pragma once

#include "regionmem/clustering/changes.hpp"
#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/core/assert.hpp"
#include "regionmem/core/error.hpp"
#include "regionmem/core/types.hpp"
#include "regionmem/graph/map_graph.hpp"
#include "regionmem/graph/node.hpp"
#include "regionmem/memory/policies.hpp"
#include "regionmem/memory/registry.hpp"
#include "regionmem/memory/working_memory.hpp"
#include "regionmem/metric/distance.hpp"
#include "regionmem/predict/predict.hpp"
#include "regionmem/region_memory.hpp"
#include "regionmem/version.hpp"
