// SPDX-License-Identifier: BSD-3-Clause
// regionmem: JSON save/load of a ScatteringClusterer's state (schema io::clustering_schema,
// io/schemas.hpp).
//
// Document:
//   {"schema": clustering_schema,
//    "parameters": {"desired_cardinality": 30, "mesh_shape_factor": 1, "radius_upper_bound": 40,
//                   "mode": "static" | "dynamic", "epsilon": 1e-9},
//    "next_region": 12, "link_count": 250, "link_length_sum": 1234.5,
//    "nodes": [[id, region, known_links], ...],
//    "retired_regions": [3, 7]}   (only when a removal emptied a region: ids that hold no node)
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
// Streamed (io/detail/json_stream.hpp): save_clustering writes the text without a nlohmann tree
// (the same bytes as clustering_to_json(c).dump()), load_clustering reads the file in chunks.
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

namespace detail {

/// Appends the clusterer's clustering_schema document to `out` (streamed; the text is
/// clustering_to_json(c).dump()).
template <class Graph, class Metric>
void append_clustering(TextOut& out, const clustering::ScatteringClusterer<Graph, Metric>& c) {
  const auto st = c.state();
  out += "{\"link_count\":";
  append_integer(out, st.link_count);
  out += ",\"link_length_sum\":";
  append_double(out, st.link_length_sum);
  out += ",\"next_region\":";
  append_integer(out, st.next_region);
  out += ",\"nodes\":[";
  bool first = true;
  for (const auto& e : st.nodes) {
    out.flush_if_full();
    out += first ? "[" : ",[";
    first = false;
    append_integer(out, e.id);
    out += ',';
    append_integer(out, e.region);
    out += ',';
    append_integer(out, e.known_links);
    out += ']';
  }
  out += "],\"parameters\":";
  out += scattering_params_to_json(st.params).dump();
  if (!st.retired_regions.empty()) {
    out += ",\"retired_regions\":[";
    for (std::size_t k = 0; k < st.retired_regions.size(); ++k) {
      if (k > 0) out += ',';
      append_integer(out, st.retired_regions[k]);
    }
    out += ']';
  }
  out += ",\"schema\":\"";
  out += clustering_schema;
  out += "\"}";
}

/// The clusterer state of the document indexed at `doc` (checked field by field; the checks
/// against the graph are C::from_state's).
template <class C>
[[nodiscard]] typename C::state_type read_clustering_state(JsonReader& in, const JsonPlace& doc) {
  using Id = typename C::id_type;
  check_schema(in, doc, "clustering", {clustering_schema});
  typename C::state_type st;
  if (!doc.find("parameters")) throw format_error("parameters: missing");
  st.params = scattering_params_from_json(member_value(in, doc, "parameters"));
  auto count = [&](const char* key) -> std::uint64_t {
    const auto v = unsigned_from_json(member_value(in, doc, key));
    if (!v) throw format_error(std::string(key) + ": expected a non-negative integer");
    return *v;
  };
  const std::uint64_t next = count("next_region");
  if (next >= no_region) throw format_error("next_region: " + std::to_string(next) + " is out of range");
  st.next_region = static_cast<RegionId>(next);
  st.link_count = static_cast<std::size_t>(count("link_count"));
  const nlohmann::json sum = member_value(in, doc, "link_length_sum");
  if (!sum.is_number() || !std::isfinite(sum.get<double>()) || sum.get<double>() < 0)
    throw format_error("link_length_sum: expected a finite non-negative number");
  st.link_length_sum = sum.get<double>();
  const JsonPlace* nodes = doc.find("nodes");
  if (!nodes || !nodes->is_array()) throw format_error("nodes: expected an array");
  st.nodes.reserve(nodes->size);
  std::vector<nlohmann::json> e;
  in.seek(*nodes);
  in.expect('[');
  for (std::size_t i = 0; in.next(']', i == 0); ++i) {
    const auto where = [&] { return "nodes[" + std::to_string(i) + "]"; };
    if (!in.row(e) || e.size() != 3) throw format_error(where() + ": expected [id, region, known_links]");
    const Id id = id_at<Id>(e[0], [&] { return where() + "[0]"; });
    const auto region = unsigned_from_json(e[1]);
    const auto known = unsigned_from_json(e[2]);
    if (!region || *region >= no_region) throw format_error(where() + "[1]: expected a region id");
    if (!known || *known > std::numeric_limits<std::uint32_t>::max())
      throw format_error(where() + "[2]: expected a link count");
    st.nodes.push_back({id, static_cast<RegionId>(*region), static_cast<std::uint32_t>(*known)});
  }
  if (doc.find("retired_regions")) {
    const nlohmann::json r = member_value(in, doc, "retired_regions");
    if (!r.is_array()) throw format_error("retired_regions: expected an array of region ids");
    for (const auto& x : r) {
      const auto v = unsigned_from_json(x);
      if (!v || *v >= no_region) throw format_error("retired_regions: expected an array of region ids");
      st.retired_regions.push_back(static_cast<RegionId>(*v));
    }
  }
  return st;
}

}  // namespace detail

/// The clusterer's state as a clustering_schema document.
template <class Graph, class Metric>
[[nodiscard]] nlohmann::json clustering_to_json(const clustering::ScatteringClusterer<Graph, Metric>& c) {
  return detail::json_of([&](detail::TextOut& out) { detail::append_clustering(out, c); });
}

/// Rebuilds a clusterer over `graph` (which must outlive it) from a clustering_schema
/// document, checking it against the graph. Throws format_error with the reason.
template <class Graph, class Metric = Euclidean>
[[nodiscard]] clustering::ScatteringClusterer<Graph, Metric> clustering_from_json(const nlohmann::json& j,
                                                                                  const Graph& graph,
                                                                                  Metric metric = {}) {
  using C = clustering::ScatteringClusterer<Graph, Metric>;
  const std::string text = j.dump();
  detail::JsonReader in(text, "<json>");
  const detail::JsonPlace doc = in.index(1);
  return C::from_state(graph, detail::read_clustering_state<C>(in, doc), std::move(metric));
}

template <class Graph, class Metric>
void save_clustering(const std::string& path, const clustering::ScatteringClusterer<Graph, Metric>& c) {
  detail::save_streamed(path, [&](detail::TextOut& out) { detail::append_clustering(out, c); });
}

template <class Graph, class Metric = Euclidean>
[[nodiscard]] clustering::ScatteringClusterer<Graph, Metric> load_clustering(const std::string& path,
                                                                             const Graph& graph, Metric metric = {}) {
  using C = clustering::ScatteringClusterer<Graph, Metric>;
  detail::JsonReader in(path);
  const detail::JsonPlace doc = in.index(1);
  try {
    return C::from_state(graph, detail::read_clustering_state<C>(in, doc), std::move(metric));
  } catch (const format_error& e) {
    throw format_error(path + ": " + e.what());
  }
}

}  // namespace io
REGIONMEM_END_NAMESPACE
