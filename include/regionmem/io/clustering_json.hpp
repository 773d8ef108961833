// SPDX-License-Identifier: BSD-3-Clause
// regionmem: JSON save/load of a ScatteringClusterer's state (schema "regionmem.clustering/1").
//
// Document:
//   {"schema": "regionmem.clustering/1",
//    "parameters": {"desired_cardinality": 30, "mesh_shape_factor": 1, "radius_upper_bound": 40,
//                   "mode": "static" | "dynamic", "epsilon": 1e-9},
//    "next_region": 12, "link_count": 250, "link_length_sum": 1234.5,
//    "nodes": [[id, region, known_links], ...]}
// "nodes" lists the clustered nodes in the order they were clustered; known_links is how many of
// the node's links the clusterer has counted in m_tot. "radius_upper_bound": null means +infinity.
// Positions are not stored: the state refers to the host's graph, which is saved on its own
// (io/json.hpp). Gaps, centroids and scattering are recomputed on load.
//
// Failure modes: format_error naming the offending value — wrong schema, missing or mistyped
// fields, bad parameters, and every inconsistency with the graph that
// ScatteringClusterer::from_state detects (unknown or repeated node, region id out of range,
// link counts that do not add up, a region not connected in the graph). parse_error / io_error
// for files. A failed load returns nothing. Complexity: O(nodes + Σ|C|² + links). Reentrant.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/io/json.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io {

inline constexpr const char* clustering_schema = "regionmem.clustering/1";

[[nodiscard]] inline nlohmann::json scattering_params_to_json(const clustering::ScatteringParams& p) {
  nlohmann::json j;
  j["desired_cardinality"] = p.desired_cardinality;
  j["mesh_shape_factor"] = p.mesh_shape_factor;
  if (std::isinf(p.radius_upper_bound))
    j["radius_upper_bound"] = nullptr;
  else
    j["radius_upper_bound"] = p.radius_upper_bound;
  j["mode"] = std::string(clustering::to_string(p.mode));
  j["epsilon"] = p.epsilon;
  return j;
}

/// Reads parameters; format_error naming the field (and validate()'s message for bad values).
[[nodiscard]] inline clustering::ScatteringParams scattering_params_from_json(const nlohmann::json& j,
                                                                              const std::string& where = "parameters") {
  if (!j.is_object()) throw format_error(where + ": expected an object");
  clustering::ScatteringParams p;
  p.desired_cardinality = detail::number_from_json(j, "desired_cardinality", where);
  p.mesh_shape_factor = detail::number_from_json(j, "mesh_shape_factor", where);
  const auto r = j.find("radius_upper_bound");
  if (r != j.end() && r->is_null())
    p.radius_upper_bound = std::numeric_limits<double>::infinity();
  else
    p.radius_upper_bound = detail::number_from_json(j, "radius_upper_bound", where);
  p.epsilon = detail::number_from_json(j, "epsilon", where);
  const auto m = j.find("mode");
  if (m == j.end() || !m->is_string()) throw format_error(where + ".mode: expected \"static\" or \"dynamic\"");
  try {
    p.mode = clustering::clustering_mode_from_string(m->get<std::string>());
    p.validate();
  } catch (const invalid_argument& e) {
    throw format_error(where + ": " + e.what());
  }
  return p;
}

namespace detail {
/// A non-negative integer (signed or unsigned in nlohmann's model), or nullopt.
inline std::optional<std::uint64_t> unsigned_from_json(const nlohmann::json& j) {
  if (j.is_number_unsigned()) return j.get<std::uint64_t>();
  if (j.is_number_integer() && j.get<std::int64_t>() >= 0) return static_cast<std::uint64_t>(j.get<std::int64_t>());
  return std::nullopt;
}
}  // namespace detail

template <class Graph, class Metric>
[[nodiscard]] nlohmann::json clustering_to_json(const clustering::ScatteringClusterer<Graph, Metric>& c) {
  const auto st = c.state();
  nlohmann::json j;
  j["schema"] = clustering_schema;
  j["parameters"] = scattering_params_to_json(st.params);
  j["next_region"] = st.next_region;
  j["link_count"] = st.link_count;
  j["link_length_sum"] = st.link_length_sum;
  nlohmann::json nodes = nlohmann::json::array();
  for (const auto& e : st.nodes) nodes.push_back(nlohmann::json::array({e.id, e.region, e.known_links}));
  j["nodes"] = std::move(nodes);
  return j;
}

/// Rebuilds a clusterer over `graph` (which must outlive it) from a "regionmem.clustering/1"
/// document, checking it against the graph. Throws format_error with the reason.
template <class Graph, class Metric = Euclidean>
[[nodiscard]] clustering::ScatteringClusterer<Graph, Metric> clustering_from_json(const nlohmann::json& j,
                                                                                  const Graph& graph,
                                                                                  Metric metric = {}) {
  using C = clustering::ScatteringClusterer<Graph, Metric>;
  using Id = typename C::id_type;
  check_schema(j, clustering_schema);
  typename C::state_type st;
  const auto params = j.find("parameters");
  if (params == j.end()) throw format_error("parameters: missing");
  st.params = scattering_params_from_json(*params);
  auto count = [&](const char* key) -> std::uint64_t {
    const auto it = j.find(key);
    const auto v = it == j.end() ? std::nullopt : detail::unsigned_from_json(*it);
    if (!v) throw format_error(std::string(key) + ": expected a non-negative integer");
    return *v;
  };
  const std::uint64_t next = count("next_region");
  if (next >= no_region) throw format_error("next_region: " + std::to_string(next) + " is out of range");
  st.next_region = static_cast<RegionId>(next);
  st.link_count = static_cast<std::size_t>(count("link_count"));
  const auto sum = j.find("link_length_sum");
  if (sum == j.end() || !sum->is_number() || !std::isfinite(sum->get<double>()) || sum->get<double>() < 0)
    throw format_error("link_length_sum: expected a finite non-negative number");
  st.link_length_sum = sum->get<double>();
  const auto nodes = j.find("nodes");
  if (nodes == j.end() || !nodes->is_array()) throw format_error("nodes: expected an array");
  st.nodes.reserve(nodes->size());
  for (std::size_t i = 0; i < nodes->size(); ++i) {
    const std::string where = "nodes[" + std::to_string(i) + "]";
    const auto& e = (*nodes)[i];
    if (!e.is_array() || e.size() != 3) throw format_error(where + ": expected [id, region, known_links]");
    const Id id = detail::id_from_json<Id>(e[0], where + "[0]");
    const auto region = detail::unsigned_from_json(e[1]);
    const auto known = detail::unsigned_from_json(e[2]);
    if (!region || *region >= no_region) throw format_error(where + "[1]: expected a region id");
    if (!known || *known > std::numeric_limits<std::uint32_t>::max())
      throw format_error(where + "[2]: expected a link count");
    st.nodes.push_back({id, static_cast<RegionId>(*region), static_cast<std::uint32_t>(*known)});
  }
  return C::from_state(graph, st, std::move(metric));
}

template <class Graph, class Metric>
void save_clustering(const std::string& path, const clustering::ScatteringClusterer<Graph, Metric>& c) {
  write_json_file(path, clustering_to_json(c), -1);
}

template <class Graph, class Metric = Euclidean>
[[nodiscard]] clustering::ScatteringClusterer<Graph, Metric> load_clustering(const std::string& path,
                                                                             const Graph& graph, Metric metric = {}) {
  const auto j = read_json_file(path);
  try {
    return clustering_from_json<Graph, Metric>(j, graph, std::move(metric));
  } catch (const format_error& e) {
    throw format_error(path + ": " + e.what());
  }
}

}  // namespace io
REGIONMEM_END_NAMESPACE
