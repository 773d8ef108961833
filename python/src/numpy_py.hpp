// SPDX-License-Identifier: BSD-3-Clause
// regionmem's Python bindings: numpy in and out — the array types the bindings accept, 1-D / 2-D
// checks that name the argument, scores as (regions, scores) arrays, scores from Python (arrays,
// a pair or a dict), a TrainingSet from arrays, size arguments that refuse negatives. Shared by
// every translation unit of the module; binding glue only.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "regionmem/core/error.hpp"
#include "regionmem/core/types.hpp"
#include "regionmem/predict/region_predictor.hpp"

namespace regionmem_py {

namespace py = pybind11;
namespace rm = regionmem;
using Id = std::int64_t;

using FloatIn = py::array_t<float, py::array::c_style | py::array::forcecast>;
using DoubleIn = py::array_t<double, py::array::c_style | py::array::forcecast>;
using IdIn = py::array_t<Id, py::array::c_style | py::array::forcecast>;

inline std::span<const float> vector_span(const FloatIn& a, const char* what) {
  if (a.ndim() != 1)
    throw rm::invalid_argument(std::string(what) + ": expected a 1-D array, got " + std::to_string(a.ndim()) +
                               " dimensions");
  return {a.data(), static_cast<std::size_t>(a.shape(0))};
}

inline void check_matrix(const py::array& a, const char* what) {
  if (a.ndim() != 2)
    throw rm::invalid_argument(std::string(what) + ": expected a 2-D array (rows x columns), got " +
                               std::to_string(a.ndim()) + " dimensions");
}

template <class T>
py::array_t<T> to_numpy(const std::vector<T>& v) {
  py::array_t<T> out(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), out.mutable_data());
  return out;
}

inline py::array_t<Id> ids_to_numpy(std::span<const Id> v) {
  py::array_t<Id> out(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), out.mutable_data());
  return out;
}

// (regions uint32, scores float32) of a predictor output.
inline py::tuple scores_to_numpy(std::span<const rm::ScoredRegion> s) {
  py::array_t<rm::RegionId> r(static_cast<py::ssize_t>(s.size()));
  py::array_t<float> v(static_cast<py::ssize_t>(s.size()));
  auto* rp = r.mutable_data();
  auto* vp = v.mutable_data();
  for (std::size_t i = 0; i < s.size(); ++i) {
    rp[i] = s[i].region;
    vp[i] = s[i].score;
  }
  return py::make_tuple(r, v);
}

// Scores from Python: (regions, scores) arrays, a dict {region: score}, or one 1-D array of
// scores for regions 0..R-1. Sorted by region; duplicates and bad scores are refused.
inline std::vector<rm::ScoredRegion> scores_from_python(const py::handle& o, const char* who) {
  std::vector<rm::ScoredRegion> out;
  auto region_of = [&](const py::handle& h) {
    const long long r = py::cast<long long>(h);
    if (r < 0 || r >= static_cast<long long>(rm::no_region))
      throw rm::invalid_argument(std::string(who) + ": region id " + std::to_string(r) + " is out of range");
    return static_cast<rm::RegionId>(r);
  };
  if (py::isinstance<py::dict>(o)) {
    for (auto kv : py::reinterpret_borrow<py::dict>(o))
      out.push_back({region_of(kv.first), py::cast<float>(kv.second)});
  } else if (py::isinstance<py::tuple>(o) && py::len(o) == 2) {
    auto t = py::reinterpret_borrow<py::tuple>(o);
    auto regions = py::array_t<long long, py::array::c_style | py::array::forcecast>::ensure(t[0]);
    auto scores = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(t[1]);
    if (!regions || !scores) {
      PyErr_Clear();
      throw rm::invalid_argument(std::string(who) + ": (regions, scores) must be numeric arrays");
    }
    if (regions.ndim() != 1 || scores.ndim() != 1 || regions.shape(0) != scores.shape(0))
      throw rm::invalid_argument(std::string(who) + ": regions and scores must be 1-D arrays of one length");
    for (py::ssize_t i = 0; i < regions.shape(0); ++i) {
      const long long r = regions.at(i);
      if (r < 0 || r >= static_cast<long long>(rm::no_region))
        throw rm::invalid_argument(std::string(who) + ": region id " + std::to_string(r) + " is out of range");
      out.push_back({static_cast<rm::RegionId>(r), scores.at(i)});
    }
  } else {
    auto scores = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(o);
    if (!scores) {
      PyErr_Clear();
      throw rm::invalid_argument(std::string(who) +
                                 ": expected a 1-D array of scores, a (regions, scores) pair or a dict");
    }
    if (scores.ndim() != 1) throw rm::invalid_argument(std::string(who) + ": scores must be a 1-D array");
    for (py::ssize_t i = 0; i < scores.shape(0); ++i) out.push_back({static_cast<rm::RegionId>(i), scores.at(i)});
  }
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.region < b.region; });
  for (std::size_t i = 0; i < out.size(); ++i) {
    if (!(out[i].score >= 0.0f && out[i].score <= 1.0f))
      throw rm::invalid_argument(std::string(who) + ": region " + std::to_string(out[i].region) + " has score " +
                                 std::to_string(out[i].score) + " outside [0, 1]");
    if (i > 0 && out[i].region == out[i - 1].region)
      throw rm::invalid_argument(std::string(who) + ": duplicate region " + std::to_string(out[i].region));
  }
  return out;
}

inline rm::predict::TrainingSet training_set(const FloatIn& x,
                                             const py::array_t<long long, py::array::forcecast>& regions) {
  check_matrix(x, "fit: descriptors");
  if (regions.ndim() != 1 || regions.shape(0) != x.shape(0))
    throw rm::invalid_argument("fit: regions must be a 1-D array with one entry per descriptor row (" +
                               std::to_string(x.shape(0)) + ")");
  rm::predict::TrainingSet s;
  const auto d = static_cast<std::size_t>(x.shape(1));
  for (py::ssize_t i = 0; i < x.shape(0); ++i) {
    const long long r = regions.at(i);
    if (r < 0 || r >= static_cast<long long>(rm::no_region))
      throw rm::invalid_argument("fit: region " + std::to_string(r) + " of sample " + std::to_string(i) +
                                 " is out of range");
    s.add(std::span<const float>(x.data(i, 0), d), static_cast<rm::RegionId>(r));
  }
  return s;
}

inline std::size_t size_arg(const py::handle& v, const char* name) {
  const long long x = py::cast<long long>(v);
  if (x < 0) throw rm::invalid_argument(std::string(name) + " is negative (" + std::to_string(x) + ")");
  return static_cast<std::size_t>(x);
}

}  // namespace regionmem_py
