// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the umbrella header — everything that needs only Eigen and the standard library.
// JSON I/O is separate (regionmem/io/json.hpp and the other io/*_json.hpp headers), so including
// this header does not pull in nlohmann-json.
#pragma once

#include "regionmem/version.hpp"
#include "regionmem/core/assert.hpp"
#include "regionmem/core/error.hpp"
#include "regionmem/core/types.hpp"
#include "regionmem/graph/node.hpp"
#include "regionmem/graph/map_graph.hpp"
#include "regionmem/metric/distance.hpp"
#include "regionmem/clustering/changes.hpp"
#include "regionmem/io/trajectory.hpp"
#include "regionmem/io/svg.hpp"
#include "regionmem/eval/pose_index.hpp"
#include "regionmem/eval/synthetic_town.hpp"
#include "regionmem/eval/trajectory_graph.hpp"
