// SPDX-License-Identifier: BSD-3-Clause
// regionmem's Python bindings: the topics the module assembles (regionmem_py.cpp), one
// translation unit each, so that they compile in parallel and each stays short:
//   graph_py.cpp          LinkKind, RegionChanges, Graph2d / Graph3d, Clusterer2d / Clusterer3d
//   predictors_py.cpp     the predictors, TrainingProgress, EmaFilter, rank_of / top_k_accuracy
//   data_py.cpp           read_descriptors, trajectories, ground truth
//   replay_py.cpp         replay(), replay_kitti_objects() (eval/replay.hpp)
//   replay_more_py.cpp    replay_online(), replay_gardens_point(), read_positions()
//   region_memory_py.cpp  RegionMemory (the facade), Keyframe, Decision
// numpy_py.hpp holds the numpy helpers, any_predictor.hpp the type-erased predictor.
#pragma once

#include <pybind11/pybind11.h>

namespace regionmem_py {
void bind_graphs(pybind11::module_& m);
void bind_predictors(pybind11::module_& m);
void bind_data(pybind11::module_& m);
void bind_region_memory(pybind11::module_& m);
}  // namespace regionmem_py

void bind_replay(pybind11::module_& m);       // replay_py.cpp
void bind_replay_more(pybind11::module_& m);  // replay_more_py.cpp
