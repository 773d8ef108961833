// SPDX-License-Identifier: BSD-3-Clause
// regionmem's Python bindings: descriptor files, trajectories (KITTI / TUM / OpenLORIS readers)
// and ground-truth loop events.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "bindings.hpp"
#include "numpy_py.hpp"
#include "regionmem/eval/ground_truth.hpp"
#include "regionmem/io/descriptors.hpp"
#include "regionmem/io/trajectory.hpp"

namespace regionmem_py {
namespace {

void bind_descriptor_io(py::module_& m) {
  m.def(
      "read_descriptors",
      [](const std::string& path, const py::handle& dimension) {
        const auto set = rm::io::read_descriptor_file(path, size_arg(dimension, "dimension"));
        const auto n = static_cast<py::ssize_t>(set.size()), d = static_cast<py::ssize_t>(set.dimension());
        py::array_t<float> x({n, d});
        for (py::ssize_t i = 0; i < n; ++i)
          std::copy(set.descriptors[static_cast<std::size_t>(i)].begin(),
                    set.descriptors[static_cast<std::size_t>(i)].end(), x.mutable_data(i, 0));
        return py::make_tuple(set.names, x);
      },
      py::arg("path"), py::arg("dimension") = 0,
      "Reads a descriptor file (one line per item: name, then D numbers): (names, float32 (N, D)).");
  m.def(
      "_pass_descriptor", [](const FloatIn& d) { return vector_span(d, "descriptor").size(); }, py::arg("descriptor"),
      "Benchmark hook: the cost of handing a descriptor to C++ (conversion + span), nothing else.");
}

void bind_trajectories(py::module_& m) {
  py::class_<rm::io::TrajectorySession>(m, "TrajectorySession", "A continuous recording of one trajectory file.")
      .def_readonly("id", &rm::io::TrajectorySession::id, "The file's own session number (OpenLORIS seq; 1 otherwise).")
      .def("__len__", [](const rm::io::TrajectorySession& s) { return s.poses.size(); })
      .def_property_readonly("duration", &rm::io::TrajectorySession::duration)
      .def_property_readonly("stamps",
                             [](const rm::io::TrajectorySession& s) {
                               py::array_t<double> out(static_cast<py::ssize_t>(s.poses.size()));
                               for (std::size_t i = 0; i < s.poses.size(); ++i)
                                 out.mutable_at(static_cast<py::ssize_t>(i)) = s.poses[i].stamp;
                               return out;
                             })
      .def_property_readonly(
          "positions",
          [](const rm::io::TrajectorySession& s) {
            py::array_t<double> out({static_cast<py::ssize_t>(s.poses.size()), py::ssize_t{2}});
            for (std::size_t i = 0; i < s.poses.size(); ++i)
              for (int k = 0; k < 2; ++k) out.mutable_at(static_cast<py::ssize_t>(i), k) = s.poses[i].position[k];
            return out;
          },
          "Ground-plane positions, float64 (N, 2), metres.")
      .def_property_readonly("headings", [](const rm::io::TrajectorySession& s) {
        py::array_t<double> out(static_cast<py::ssize_t>(s.poses.size()));
        for (std::size_t i = 0; i < s.poses.size(); ++i)
          out.mutable_at(static_cast<py::ssize_t>(i)) = s.poses[i].heading;
        return out;
      });
  py::class_<rm::io::Trajectory, std::shared_ptr<rm::io::Trajectory>>(m, "Trajectory",
                                                              "Sessions of one place, in one map frame.")
      .def_readonly("name", &rm::io::Trajectory::name)
      .def_readonly("sessions", &rm::io::Trajectory::sessions)
      .def_property_readonly("pose_count", &rm::io::Trajectory::pose_count)
      .def("session", &rm::io::Trajectory::session, py::arg("id"), py::return_value_policy::copy,
           "The session with file id `id` (ValueError naming the ids that exist).");
  m.def(
      "read_trajectory",
      [](const std::string& path, const std::string& format, double node_rate_hz, double kitti_frame_period) {
        rm::io::TrajectoryReadOptions o;
        o.node_rate_hz = node_rate_hz;
        o.kitti_frame_period = kitti_frame_period;
        o.validate();
        return std::make_shared<rm::io::Trajectory>(
            rm::io::read_trajectory_file(path, rm::io::trajectory_format_from_string(format), o));
      },
      py::arg("path"), py::arg("format"), py::kw_only(), py::arg("node_rate_hz") = 0.0,
      py::arg("kitti_frame_period") = 0.1,
      "Reads a KITTI / TUM / OpenLORIS trajectory (format 'kitti' | 'tum' | 'openloris'); node_rate_hz=1 "
      "keeps one pose per second (the evaluation protocol). OSError / FormatError (file:line) on bad files.");
}

void bind_ground_truth(py::module_& m) {
  py::class_<rm::eval::GroundTruth>(m, "GroundTruth", "Ground-truth loop matches and events of a node sequence.")
      .def("__len__", &rm::eval::GroundTruth::size)
      .def_property_readonly(
          "events",
          [](const rm::eval::GroundTruth& g) {
            py::array_t<std::int64_t> out({static_cast<py::ssize_t>(g.events.size()), py::ssize_t{4}});
            for (std::size_t i = 0; i < g.events.size(); ++i) {
              const auto& e = g.events[i];
              const auto r = static_cast<py::ssize_t>(i);
              out.mutable_at(r, 0) = static_cast<std::int64_t>(e.first);
              out.mutable_at(r, 1) = static_cast<std::int64_t>(e.last);
              out.mutable_at(r, 2) = static_cast<std::int64_t>(e.matched);
              out.mutable_at(r, 3) = e.session;
            }
            return out;
          },
          "int64 (E, 4): first node, last node, matched nodes, session of each event.")
      .def_property_readonly(
          "event_of",
          [](const rm::eval::GroundTruth& g) {
            py::array_t<std::int64_t> out(static_cast<py::ssize_t>(g.event_of.size()));
            for (std::size_t i = 0; i < g.event_of.size(); ++i)
              out.mutable_at(static_cast<py::ssize_t>(i)) =
                  g.event_of[i] == rm::eval::GroundTruth::no_event ? -1 : static_cast<std::int64_t>(g.event_of[i]);
            return out;
          },
          "Event of each node (int64 (N,), -1 outside every event).")
      .def(
          "matches", [](const rm::eval::GroundTruth& g, std::size_t i) { return to_numpy(g.matches.at(i)); },
          py::arg("node"), "Indices of the earlier nodes matching node i, nearest first.")
      .def("is_match", &rm::eval::GroundTruth::is_match, py::arg("i"), py::arg("j"));
  m.def(
      "ground_truth",
      [](const rm::io::Trajectory& t, const std::vector<int>& sessions, double radius, double max_heading_deg,
         double min_age_s, const py::handle& max_gap, bool earlier_sessions_only) {
        rm::eval::GroundTruthParams p;
        p.match.radius = radius;
        p.match.max_heading_deg = max_heading_deg;
        p.match.min_age_s = min_age_s;
        p.max_gap = size_arg(max_gap, "max_gap");
        p.earlier_sessions_only = earlier_sessions_only;
        return rm::eval::ground_truth_events(rm::eval::ground_truth_nodes(t, sessions), p);
      },
      py::arg("trajectory"), py::arg("sessions") = std::vector<int>{}, py::kw_only(), py::arg("radius") = 5.0,
      py::arg("max_heading_deg") = 20.0, py::arg("min_age_s") = 10.0, py::arg("max_gap") = 5,
      py::arg("earlier_sessions_only") = false,
      "Ground-truth loop events of the trajectory's nodes (sessions by file id, in order; empty = all): a "
      "match is an earlier node within radius metres and max_heading_deg, more than min_age_s older.");
}

}  // namespace

void bind_data(py::module_& m) {
  bind_descriptor_io(m);
  bind_trajectories(m);
  bind_ground_truth(m);
}

}  // namespace regionmem_py
