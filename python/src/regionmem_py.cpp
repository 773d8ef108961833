// SPDX-License-Identifier: BSD-3-Clause
// regionmem's Python bindings (pybind11): the module `regionmem._regionmem` that
// python/regionmem/__init__.py re-exports. It binds the C++ types; nothing is reimplemented. This
// file assembles the topics (bindings.hpp lists them, one translation unit each) in the order
// their types are needed (a default argument or a docstring names types bound before it).
//
// Template instantiations (compile time is the cost, so only these):
//   graph / clusterer / JSON:  MapGraph<PoseNode2d>, MapGraph<PoseNode3d> and their clusterers;
//   predictors:                Default (= Adaptive), Mlp, Centroid, Knn, Continual<int64>;
//   facade:                    RegionMemory<PoseNode2d, AnyPredictor, P> for P in
//                              {RegionPolicy, RtabmapPolicy, ProximityPolicy, UnboundedPolicy},
//                              with its regionmem.session/2 save / load (any_predictor.hpp).
//
// Errors: regionmem::format_error / parse_error -> regionmem.FormatError (a ValueError),
// io_error -> OSError, every other regionmem::error -> ValueError. Descriptors are float32
// internally; float64 and non-contiguous / Fortran-ordered input is converted by numpy (a copy).
#include <pybind11/pybind11.h>

#include <exception>

#include <nlohmann/json.hpp>

#include "bindings.hpp"
#include "regionmem/core/error.hpp"
#include "regionmem/core/types.hpp"
#include "regionmem/version.hpp"

namespace py = pybind11;
namespace rm = regionmem;

PYBIND11_MODULE(_regionmem, m) {
  m.doc() = "regionmem: region prediction for a bounded SLAM working memory (C++ bindings).";
  m.attr("__version__") = REGIONMEM_VERSION_STRING;
  m.attr("no_region") = rm::no_region;

  // Exceptions: translated in one place.
  static py::exception<rm::format_error> format_exc(m, "FormatError", PyExc_ValueError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const rm::format_error& e) {
      PyErr_SetString(format_exc.ptr(), e.what());
    } catch (const rm::parse_error& e) {
      PyErr_SetString(format_exc.ptr(), e.what());
    } catch (const nlohmann::json::exception& e) {
      PyErr_SetString(format_exc.ptr(), e.what());
    } catch (const rm::io_error& e) {
      PyErr_SetString(PyExc_OSError, e.what());
    } catch (const rm::error& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });

  regionmem_py::bind_graphs(m);
  regionmem_py::bind_predictors(m);
  regionmem_py::bind_data(m);
  bind_replay(m);
  bind_replay_more(m);
  regionmem_py::bind_region_memory(m);
}
