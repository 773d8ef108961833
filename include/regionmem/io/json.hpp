// SPDX-License-Identifier: BSD-3-Clause
// regionmem: JSON I/O of the map graph (schema "regionmem.graph/1") and JSON file helpers.
//
// Document:
//   {"schema": "regionmem.graph/1", "dimension": 2,
//    "nodes": [{"id": 7, "position": [x, y], "heading": h, "stamp": t, "descriptor": [...]}, ...],
//    "links": [[a, b, "odometry" | "loop_closure" | "proximity"], ...]}
// Nodes are listed in insertion order (so ages survive a round trip); "heading", "stamp" and
// "descriptor" appear when the node type has them. Node types: PointNode and PoseNode are handled
// here; a host type is serialised through its own nlohmann `to_json`/`from_json` (ADL or
// adl_serializer), which must write/read "id" and "position" as above.
//
// Failure modes: format_error naming the JSON path of the first bad value (wrong schema or
// version, wrong dimension, non-numbers, duplicate ids, links to unknown ids, self-links, duplicate
// links); parse_error for text that is not JSON; io_error for files. Loading builds a new graph, so a
// failed load changes nothing. Thread-safety: reentrant.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <type_traits>
#include <vector>

#include <nlohmann/json.hpp>

#include "regionmem/core/error.hpp"
#include "regionmem/graph/map_graph.hpp"
#include "regionmem/io/atomic_file.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io {

inline constexpr const char* graph_schema = "regionmem.graph/1";

namespace detail {

/// An integer of type T read from `x`: the JSON value must be an integer (not a float such as 3.0
/// or 1e300, not a bool) within T's range. nlohmann's own get<T>() would static_cast a float,
/// which is undefined behaviour out of range; every integer field of every loader goes through here.
template <class T>
requires std::is_integral_v<T> &&(!std::is_same_v<T, bool>)T
    integer_from_json(const nlohmann::json& x, const std::string& where) {
  if (!x.is_number_integer()) throw format_error(where + ": expected an integer, got " + x.dump());
  if (x.is_number_unsigned()) {
    const auto u = x.get<std::uint64_t>();
    if (u > static_cast<std::uint64_t>(std::numeric_limits<T>::max()))
      throw format_error(where + ": " + std::to_string(u) + " is out of range");
    return static_cast<T>(u);
  }
  const auto s = x.get<std::int64_t>();
  if (s < 0 ? (!std::is_signed_v<T> || s < static_cast<std::int64_t>(std::numeric_limits<T>::min()))
            : static_cast<std::uint64_t>(s) > static_cast<std::uint64_t>(std::numeric_limits<T>::max()))
    throw format_error(where + ": " + std::to_string(s) + " is out of range");
  return static_cast<T>(s);
}

/// A finite floating-point number of type T read from `x` (an integer is accepted); a value that is
/// finite as a double but overflows T (1e39 as a float) is refused too.
template <class T>
requires std::is_floating_point_v<T> T real_from_json(const nlohmann::json& x, const std::string& where) {
  if (!x.is_number()) throw format_error(where + ": expected a number, got " + x.dump());
  const double d = x.get<double>();
  if (!std::isfinite(d)) throw format_error(where + ": not finite");
  if (std::fabs(d) > static_cast<double>(std::numeric_limits<T>::max()))
    throw format_error(where + ": " + x.dump() + " is out of range");
  return static_cast<T>(d);
}

template <class V>
nlohmann::json vector_to_json(const V& v) {
  nlohmann::json a = nlohmann::json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v[i]);
  return a;
}

/// Reads a JSON array of finite numbers into a fixed-size Eigen vector; format_error names `where`.
template <class V>
V vector_from_json(const nlohmann::json& j, const std::string& where) {
  V v;
  if (!j.is_array() || j.size() != static_cast<std::size_t>(V::RowsAtCompileTime))
    throw format_error(where + ": expected an array of " + std::to_string(V::RowsAtCompileTime) + " numbers");
  for (Eigen::Index i = 0; i < V::RowsAtCompileTime; ++i) {
    v[i] = real_from_json<typename V::Scalar>(j[static_cast<std::size_t>(i)], where + "[" + std::to_string(i) + "]");
  }
  return v;
}

inline double number_from_json(const nlohmann::json& j, const char* key, const std::string& where) {
  auto it = j.find(key);
  if (it == j.end() || !it->is_number()) throw format_error(where + "." + key + ": expected a number");
  return real_from_json<double>(*it, where + "." + key);
}

/// A node id of type Id: an integer that fits (message "... overflows the id type" otherwise).
template <class Id>
Id id_from_json(const nlohmann::json& j, const std::string& where) {
  if (!j.is_number_integer()) throw format_error(where + ": expected an integer id");
  try {
    return integer_from_json<Id>(j, where);
  } catch (const format_error&) {
    throw format_error(where + ": id " + j.dump() + " overflows the id type");
  }
}

template <class D>
constexpr bool is_float_vector_v = std::is_same_v<D, std::vector<float>> || std::is_same_v<D, std::vector<double>> ||
                                   std::is_same_v<D, Eigen::VectorXf> || std::is_same_v<D, Eigen::VectorXd>;

template <class D>
void descriptor_to_json(nlohmann::json& j, const D& d) {
  if constexpr (std::is_same_v<D, no_descriptor>) {
    (void)j;
    (void)d;
  } else if constexpr (std::is_same_v<D, Eigen::VectorXf> || std::is_same_v<D, Eigen::VectorXd>) {
    j["descriptor"] = vector_to_json(d);
  } else {
    j["descriptor"] = d;  // std::vector or a host type with its own to_json
  }
}

template <class D>
void descriptor_from_json(const nlohmann::json& j, D& d, const std::string& where) {
  if constexpr (std::is_same_v<D, no_descriptor>) {
    (void)j;
    (void)d;
    (void)where;
  } else {
    auto it = j.find("descriptor");
    if (it == j.end()) throw format_error(where + ".descriptor: missing");
    if constexpr (is_float_vector_v<D>) {
      if (!it->is_array()) throw format_error(where + ".descriptor: expected an array of numbers");
      d.resize(static_cast<decltype(d.size())>(it->size()));
      for (std::size_t i = 0; i < it->size(); ++i) {
        using Scalar = std::remove_cvref_t<decltype(d[0])>;
        d[static_cast<decltype(d.size())>(i)] =
            real_from_json<Scalar>((*it)[i], where + ".descriptor[" + std::to_string(i) + "]");
      }
    } else {
      d = it->template get<D>();
    }
  }
}

}  // namespace detail

/// Writes a PointNode / PoseNode as a JSON object.
template <Position P, NodeIdType Id>
void node_to_json(nlohmann::json& j, const PointNode<P, Id>& n) {
  j = nlohmann::json{{"id", n.id}, {"position", detail::vector_to_json(n.position)}};
}
template <Position P, class D, NodeIdType Id>
void node_to_json(nlohmann::json& j, const PoseNode<P, D, Id>& n) {
  j = nlohmann::json{
      {"id", n.id}, {"position", detail::vector_to_json(n.position)}, {"heading", n.heading}, {"stamp", n.stamp}};
  detail::descriptor_to_json(j, n.descriptor);
}
template <class Node>
void node_to_json(nlohmann::json& j, const Node& n) {
  j = n;  // host type: its own to_json
}

template <Position P, NodeIdType Id>
void node_from_json(const nlohmann::json& j, PointNode<P, Id>& n, const std::string& where) {
  if (!j.is_object()) throw format_error(where + ": expected an object");
  n.id = detail::id_from_json<Id>(j.value("id", nlohmann::json()), where + ".id");
  n.position = detail::vector_from_json<P>(j.value("position", nlohmann::json()), where + ".position");
}
template <Position P, class D, NodeIdType Id>
void node_from_json(const nlohmann::json& j, PoseNode<P, D, Id>& n, const std::string& where) {
  if (!j.is_object()) throw format_error(where + ": expected an object");
  n.id = detail::id_from_json<Id>(j.value("id", nlohmann::json()), where + ".id");
  n.position = detail::vector_from_json<P>(j.value("position", nlohmann::json()), where + ".position");
  n.heading = detail::number_from_json(j, "heading", where);
  n.stamp = detail::number_from_json(j, "stamp", where);
  detail::descriptor_from_json(j, n.descriptor, where);
}
template <class Node>
void node_from_json(const nlohmann::json& j, Node& n, const std::string& where) {
  try {
    n = j.get<Node>();
  } catch (const nlohmann::json::exception& e) {
    throw format_error(where + ": " + e.what());
  }
}

/// The graph as a "regionmem.graph/1" document.
template <GraphNode Node>
[[nodiscard]] nlohmann::json graph_to_json(const MapGraph<Node>& g) {
  nlohmann::json j;
  j["schema"] = graph_schema;
  j["dimension"] = node_position_t<Node>::RowsAtCompileTime;
  nlohmann::json nodes = nlohmann::json::array();
  for (const auto& n : g.nodes()) {
    nlohmann::json x;
    node_to_json(x, n);
    nodes.push_back(std::move(x));
  }
  j["nodes"] = std::move(nodes);
  nlohmann::json links = nlohmann::json::array();
  for (const auto& l : g.links()) links.push_back(nlohmann::json::array({l.a, l.b, std::string(to_string(l.kind))}));
  j["links"] = std::move(links);
  return j;
}

/// Throws format_error unless `j` is an object whose "schema" is `expected`.
inline void check_schema(const nlohmann::json& j, const std::string& expected) {
  if (!j.is_object()) throw format_error("document: expected a JSON object");
  auto it = j.find("schema");
  if (it == j.end() || !it->is_string())
    throw format_error("document has no \"schema\" string (expected \"" + expected + "\")");
  if (it->get<std::string>() != expected)
    throw format_error("document schema is \"" + it->get<std::string>() + "\", expected \"" + expected + "\"");
}

/// Rebuilds a graph from a "regionmem.graph/1" document. Strong guarantee (returns a new graph).
template <GraphNode Node>
[[nodiscard]] MapGraph<Node> graph_from_json(const nlohmann::json& j) {
  using Id = node_id_t<Node>;
  check_schema(j, graph_schema);
  const auto dim = j.find("dimension");
  if (dim == j.end() || !dim->is_number_integer() || dim->get<long long>() != node_position_t<Node>::RowsAtCompileTime)
    throw format_error("dimension: expected " + std::to_string(node_position_t<Node>::RowsAtCompileTime));
  const auto nodes = j.find("nodes");
  const auto links = j.find("links");
  if (nodes == j.end() || !nodes->is_array()) throw format_error("nodes: expected an array");
  if (links == j.end() || !links->is_array()) throw format_error("links: expected an array");
  MapGraph<Node> g;
  g.reserve(nodes->size());
  for (std::size_t i = 0; i < nodes->size(); ++i) {
    const std::string where = "nodes[" + std::to_string(i) + "]";
    Node n{};
    node_from_json((*nodes)[i], n, where);
    try {
      g.add_node(std::move(n));
    } catch (const error& e) {
      throw format_error(where + ": " + e.what());
    }
  }
  for (std::size_t i = 0; i < links->size(); ++i) {
    const std::string where = "links[" + std::to_string(i) + "]";
    const auto& l = (*links)[i];
    if (!l.is_array() || l.size() != 3 || !l[2].is_string()) throw format_error(where + ": expected [id, id, kind]");
    const Id a = detail::id_from_json<Id>(l[0], where + "[0]");
    const Id b = detail::id_from_json<Id>(l[1], where + "[1]");
    try {
      if (!g.add_link(a, b, link_kind_from_string(l[2].get<std::string>())))
        throw format_error(where + ": duplicate link " + std::to_string(static_cast<long long>(a)) + "-" +
                           std::to_string(static_cast<long long>(b)));
    } catch (const format_error&) {
      throw;
    } catch (const error& e) {
      throw format_error(where + ": " + e.what());
    }
  }
  return g;
}

/// Parses JSON text; throws parse_error (source and line) on malformed text, including numbers
/// outside every JSON number type.
[[nodiscard]] inline nlohmann::json parse_json(const std::string& text, const std::string& source = "<string>") {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    std::size_t line = 1;
    for (std::size_t i = 0; i < e.byte && i < text.size(); ++i) line += text[i] == '\n';
    throw parse_error(source, line, std::string("malformed JSON: ") + e.what());
  } catch (const nlohmann::json::out_of_range& e) {
    // A number too large for any JSON number type (e.g. 1e400): the message quotes the token.
    const std::string what = e.what();
    const auto q = what.find('\'');
    const auto token = q == std::string::npos ? std::string() : what.substr(q + 1, what.rfind('\'') - q - 1);
    const auto at = token.empty() ? std::string::npos : text.find(token);
    std::size_t line = 1;
    for (std::size_t i = 0; at != std::string::npos && i < at; ++i) line += text[i] == '\n';
    throw parse_error(source, line, std::string("malformed JSON: ") + what);
  }
}

/// Reads and parses a JSON file; io_error / parse_error.
[[nodiscard]] inline nlohmann::json read_json_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw io_error("cannot open '" + path + "' for reading");
  std::ostringstream s;
  s << in.rdbuf();
  if (in.bad()) throw io_error("read error in '" + path + "'");
  return parse_json(s.str(), path);
}

/// Writes a JSON document (indented) atomically.
inline void write_json_file(const std::string& path, const nlohmann::json& j, int indent = 1) {
  write_file_atomic(path, j.dump(indent) + "\n");
}

}  // namespace io
REGIONMEM_END_NAMESPACE
