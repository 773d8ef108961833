// SPDX-License-Identifier: BSD-3-Clause
// regionmem: JSON I/O of the map graph (schema io::graph_schema; io::graph_schema_v1 is still
// read; io/schemas.hpp), the one schema check (io::check_schema) and JSON file helpers.
//
// Document graph_schema (written; compact: the shipped node types are arrays, no key names):
//   {"dimension": 2, "fields": ["id", "x", "y", "heading", "stamp"],
//    "link_kinds": ["odometry", "loop_closure", "proximity"],
//    "links": [[a, b, kind], ...],                  // kind: an index into "link_kinds"
//    "nodes": [[7, x, y, h, t], ...], "schema": graph_schema}
// "fields" names a node array's columns: "id", "x", "y" (, "z" in 3-D), then "heading", "stamp" for a
// PoseNode and "descriptor" (an array) for a PoseNode with one. A host node type is written as its
// own nlohmann `to_json` object instead (no "fields"), and read with its `from_json` (ADL or
// adl_serializer), which must write/read "id" and "position" as in /1.
// Document graph_schema_v1 (read; written with GraphEncoding::objects):
//   {"schema": graph_schema_v1, "dimension": 2,
//    "nodes": [{"id": 7, "position": [x, y], "heading": h, "stamp": t, "descriptor": [...]}, ...],
//    "links": [[a, b, "odometry" | "loop_closure" | "proximity"], ...]}
// Nodes are listed in insertion order (so ages survive a round trip). /2 is /1 without the key
// names (81 % of a 10^6-node session was /1 graph text): 40 % fewer bytes per node.
//
// Streaming (io/detail/json_stream.hpp): the savers write the text directly (no nlohmann tree), with
// nlohmann's number formatting, so the text equals graph_to_json(g).dump() and save -> load -> save
// is the identity; load_graph reads a file in chunks (never the whole text in memory) and decodes
// the arrays value by value. The tree functions (graph_to_json / graph_from_json) go through the
// same writer and reader. The loaded graph reserves 25 % growth room (n + n / 4), so the first
// add_node after a load does not reallocate the node arrays.
//
// Failure modes: format_error naming the JSON path of the first bad value (wrong schema or
// version, wrong dimension or fields, non-numbers, duplicate ids, links to unknown ids, self-links,
// duplicate links); parse_error for text that is not JSON; io_error for files. Loading builds a new
// graph, so a failed load changes nothing. Thread-safety: reentrant.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <sstream>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include <nlohmann/json.hpp>

#include "regionmem/core/error.hpp"
#include "regionmem/graph/map_graph.hpp"
#include "regionmem/io/atomic_file.hpp"
#include "regionmem/io/detail/json_stream.hpp"
#include "regionmem/io/schemas.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io {

/// The one schema check of every reader: throws format_error unless `doc` is a JSON object whose
/// "schema" is one of `accepted` (io/schemas.hpp: the version written first, then the older ones
/// still read); returns the entry of `accepted` it matched. One message shape, naming the schema
/// found, the document kind and the schemas accepted:
///   document schema is "<found>", expected the graph schema "<graph_schema>" or "<graph_schema_v1>"
///   document has no "schema" string, expected the memory schema "<memory_schema>"
///   document: expected a JSON object of the session schema "<session_schema>" or "<session_schema_v1>"
/// Streamed documents go through detail::check_schema (the same check on the "schema" member).
inline std::string_view check_schema(const nlohmann::json& doc, std::string_view kind,
                                     std::initializer_list<std::string_view> accepted) {
  std::string want = "the " + std::string(kind) + " schema ";
  std::size_t i = 0;
  for (const std::string_view a : accepted) {
    if (i > 0) want += i + 1 == accepted.size() ? " or " : ", ";
    want += '"';
    want += a;
    want += '"';
    ++i;
  }
  if (!doc.is_object()) throw format_error("document: expected a JSON object of " + want);
  const auto it = doc.find("schema");
  if (it == doc.end()) throw format_error("document has no \"schema\" string, expected " + want);
  if (!it->is_string())
    throw format_error("document has no \"schema\" string (it is " + it->dump() + "), expected " + want);
  const auto& found = it->get_ref<const std::string&>();
  for (const std::string_view a : accepted)
    if (found == a) return a;
  throw format_error("document schema is \"" + found + "\", expected " + want);
}

/// How graph_to_json / save_graph write the nodes.
enum class GraphEncoding {
  compact,  ///< graph_schema: node arrays (the default)
  objects,  ///< graph_schema_v1: node objects with key names (for readers of /1)
};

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

/// The descriptor from its JSON value `x`; `where` names the value ("nodes[3].descriptor").
template <class D>
void descriptor_value_from_json(const nlohmann::json& x, D& d, const std::string& where) {
  if constexpr (is_float_vector_v<D>) {
    if (!x.is_array()) throw format_error(where + ": expected an array of numbers");
    d.resize(static_cast<decltype(d.size())>(x.size()));
    for (std::size_t i = 0; i < x.size(); ++i) {
      using Scalar = std::remove_cvref_t<decltype(d[0])>;
      d[static_cast<decltype(d.size())>(i)] = real_from_json<Scalar>(x[i], where + "[" + std::to_string(i) + "]");
    }
  } else {
    d = x.template get<D>();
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
    descriptor_value_from_json(*it, d, where + ".descriptor");
  }
}

/// Fast paths of id_from_json / real_from_json for the big arrays: the message (and `where`, a
/// callable) is built only when the value is refused.
template <class Id, class Where>
Id id_at(const nlohmann::json& x, Where&& where) {
  if (x.is_number_unsigned()) {
    const auto u = x.get<std::uint64_t>();
    if (u <= static_cast<std::uint64_t>(std::numeric_limits<Id>::max())) return static_cast<Id>(u);
  }
  return id_from_json<Id>(x, where());
}
template <class T, class Where>
T real_at(const nlohmann::json& x, Where&& where) {
  if (x.is_number_float()) {
    const double d = x.get<double>();
    if (std::fabs(d) <= static_cast<double>(std::numeric_limits<T>::max())) return static_cast<T>(d);
  }
  return real_from_json<T>(x, where());
}

/// True for the node types written as arrays in graph_schema (PointNode, PoseNode).
template <class Node>
struct compact_node : std::false_type {};
template <Position P, NodeIdType Id>
struct compact_node<PointNode<P, Id>> : std::true_type {};
template <Position P, class D, NodeIdType Id>
struct compact_node<PoseNode<P, D, Id>> : std::true_type {};

template <class Node>
struct has_descriptor : std::false_type {};
template <Position P, class D, NodeIdType Id>
struct has_descriptor<PoseNode<P, D, Id>> : std::bool_constant<!std::is_same_v<D, no_descriptor>> {};

/// The "fields" of a compact node type, as JSON text (`["id","x","y","heading","stamp"]`).
template <class Node>
std::string compact_fields() {
  constexpr int dim = node_position_t<Node>::RowsAtCompileTime;
  std::string f = dim == 3 ? "[\"id\",\"x\",\"y\",\"z\"" : "[\"id\",\"x\",\"y\"";
  if constexpr (node_has_heading_v<Node>) f += ",\"heading\",\"stamp\"";
  if constexpr (has_descriptor<Node>::value) f += ",\"descriptor\"";
  return f + "]";
}

template <class D>
void append_descriptor(TextOut& out, const D& d) {
  if constexpr (is_float_vector_v<D>) {
    out += '[';
    for (std::size_t i = 0; i < static_cast<std::size_t>(d.size()); ++i) {
      if (i > 0) out += ',';
      append_double(out, static_cast<double>(d[static_cast<decltype(d.size())>(i)]));
    }
    out += ']';
  } else {
    out += nlohmann::json(d).dump();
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

namespace detail {

/// Appends the graph's document (see the file comment) to `out`, keys in nlohmann's (sorted) order.
template <GraphNode Node>
void append_graph(TextOut& out, const MapGraph<Node>& g, GraphEncoding encoding = GraphEncoding::compact) {
  constexpr int dim = node_position_t<Node>::RowsAtCompileTime;
  const bool compact = encoding == GraphEncoding::compact;
  out += "{\"dimension\":";
  append_integer(out, dim);
  if (compact && compact_node<Node>::value) out += ",\"fields\":" + compact_fields<Node>();
  if (compact) out += ",\"link_kinds\":[\"odometry\",\"loop_closure\",\"proximity\"]";
  out += ",\"links\":[";
  bool first = true;
  using Index = typename MapGraph<Node>::index_type;
  // g.links()'s order, without its copy of every link.
  for (Index i = 0; i < static_cast<Index>(g.size()); ++i) {
    g.for_each_neighbor_at(i, [&](Index to, LinkKind kind) {
      if (!(i < to)) return;
      out.flush_if_full();
      out += first ? "[" : ",[";
      first = false;
      append_integer(out, g.id_at(i));
      out += ',';
      append_integer(out, g.id_at(to));
      if (compact) {
        out += ',';
        append_integer(out, static_cast<int>(kind));
        out += ']';
      } else {
        out += ",\"";
        out += to_string(kind);
        out += "\"]";
      }
    });
  }
  out += "],\"nodes\":[";
  first = true;
  const auto all = g.nodes();
  for (Index i = 0; i < static_cast<Index>(all.size()); ++i) {
    if (!g.alive_at(i)) continue;  // a removed node is not saved: loading compacts the indices
    const auto& n = all[i];
    out.flush_if_full();
    if (!first) out += ',';
    first = false;
    if constexpr (compact_node<Node>::value) {
      if (compact) {
        out += '[';
        append_integer(out, n.id);
        for (int k = 0; k < dim; ++k) {
          out += ',';
          append_double(out, static_cast<double>(n.position[k]));
        }
        if constexpr (node_has_heading_v<Node>) {
          out += ',';
          append_double(out, n.heading);
          out += ',';
          append_double(out, n.stamp);
        }
        if constexpr (has_descriptor<Node>::value) {
          out += ',';
          append_descriptor(out, n.descriptor);
        }
        out += ']';
        continue;
      }
    }
    nlohmann::json x;
    node_to_json(x, n);
    out += x.dump();
  }
  out += "],\"schema\":\"";
  out += compact ? graph_schema : graph_schema_v1;
  out += "\"}";
}

/// check_schema on a streamed document: the object at `doc` and its "schema" member (the reader is
/// left anywhere).
inline std::string_view check_schema(JsonReader& in, const JsonPlace& doc, std::string_view kind,
                                     std::initializer_list<std::string_view> accepted) {
  nlohmann::json head;  // null: not an object; else {"schema": value} or {}
  if (doc.is_object()) {
    head = nlohmann::json::object();
    if (const JsonPlace* s = doc.find("schema")) {
      in.seek(*s);
      head["schema"] = in.value();
    }
  }
  return io::check_schema(head, kind, accepted);
}

/// The value of member `key` of the object at `doc` (null when absent): for the small fields.
inline nlohmann::json member_value(JsonReader& in, const JsonPlace& doc, const char* key) {
  const JsonPlace* p = doc.find(key);
  if (!p) return nlohmann::json();
  in.seek(*p);
  return in.value();
}

/// Reads a graph document (graph_schema or graph_schema_v1) indexed at `doc`. Strong guarantee.
template <GraphNode Node>
[[nodiscard]] MapGraph<Node> read_graph(JsonReader& in, const JsonPlace& doc) {
  using Id = node_id_t<Node>;
  constexpr int dim = node_position_t<Node>::RowsAtCompileTime;
  const bool v2 = check_schema(in, doc, "graph", {graph_schema, graph_schema_v1}) == graph_schema;
  const nlohmann::json d = member_value(in, doc, "dimension");
  if (!d.is_number_integer() || d.get<long long>() != dim)
    throw format_error("dimension: expected " + std::to_string(dim));
  const JsonPlace* nodes = doc.find("nodes");
  const JsonPlace* links = doc.find("links");
  if (!nodes || !nodes->is_array()) throw format_error("nodes: expected an array");
  if (!links || !links->is_array()) throw format_error("links: expected an array");
  std::vector<LinkKind> kinds{LinkKind::odometry, LinkKind::loop_closure, LinkKind::proximity};
  bool arrays = false;  // compact node rows
  if (v2) {
    const nlohmann::json f = member_value(in, doc, "fields");
    if constexpr (compact_node<Node>::value) {
      const nlohmann::json want = nlohmann::json::parse(compact_fields<Node>());
      if (f != want) throw format_error("fields: expected " + want.dump() + " for this node type, got " + f.dump());
      arrays = true;
    } else {
      if (!f.is_null())
        throw format_error("fields: this node type is written as objects (its own to_json), the document has " +
                           f.dump());
    }
    const nlohmann::json k = member_value(in, doc, "link_kinds");
    if (!k.is_array()) throw format_error("link_kinds: expected an array of link kind names");
    kinds.clear();
    for (std::size_t i = 0; i < k.size(); ++i) {
      if (!k[i].is_string()) throw format_error("link_kinds[" + std::to_string(i) + "]: expected a link kind name");
      try {
        kinds.push_back(link_kind_from_string(k[i].get<std::string>()));
      } catch (const error& e) {
        throw format_error("link_kinds[" + std::to_string(i) + "]: " + e.what());
      }
    }
  }
  MapGraph<Node> g;
  g.reserve(nodes->size + nodes->size / 4);  // growth room: the next add_node does not reallocate
  std::vector<nlohmann::json> row;
  in.seek(*nodes);
  in.expect('[');
  const std::size_t width =
      static_cast<std::size_t>(1 + dim) + (node_has_heading_v<Node> ? 2 : 0) + (has_descriptor<Node>::value ? 1 : 0);
  for (std::size_t i = 0; in.next(']', i == 0); ++i) {
    const auto where = [&] { return "nodes[" + std::to_string(i) + "]"; };
    Node n{};
    if (arrays) {
      if constexpr (compact_node<Node>::value) {
        if (!in.row(row) || row.size() != width)
          throw format_error(where() + ": expected " + compact_fields<Node>() + " (see \"fields\")");
        n.id = id_at<Id>(row[0], [&] { return where() + "[0] (id)"; });
        for (int k = 0; k < dim; ++k)
          n.position[k] = real_at<typename node_position_t<Node>::Scalar>(row[static_cast<std::size_t>(1 + k)], [&] {
            return where() + "[" + std::to_string(1 + k) + "] (" + "xyz"[k] + ")";
          });
        if constexpr (node_has_heading_v<Node>) {
          n.heading = real_at<double>(row[static_cast<std::size_t>(1 + dim)],
                                      [&] { return where() + "[" + std::to_string(1 + dim) + "] (heading)"; });
          n.stamp = real_at<double>(row[static_cast<std::size_t>(2 + dim)],
                                    [&] { return where() + "[" + std::to_string(2 + dim) + "] (stamp)"; });
        }
        if constexpr (has_descriptor<Node>::value)
          descriptor_value_from_json(row[width - 1], n.descriptor,
                                     where() + "[" + std::to_string(width - 1) + "] (descriptor)");
      }
    } else {
      node_from_json(in.value(), n, where());
    }
    try {
      g.add_node(std::move(n));
    } catch (const error& e) {
      throw format_error(where() + ": " + e.what());
    }
  }
  in.seek(*links);
  in.expect('[');
  for (std::size_t i = 0; in.next(']', i == 0); ++i) {
    const auto where = [&] { return "links[" + std::to_string(i) + "]"; };
    const bool is_row = in.row(row);
    LinkKind kind = LinkKind::odometry;
    if (v2) {
      if (!is_row || row.size() != 3) throw format_error(where() + ": expected [id, id, kind]");
      const auto code = row[2].is_number_unsigned() ? row[2].get<std::uint64_t>() : kinds.size();
      if (code >= kinds.size())
        throw format_error(where() + "[2]: expected a link kind, an index into link_kinds (0.." +
                           std::to_string(kinds.size()) + "), got " + row[2].dump());
      kind = kinds[static_cast<std::size_t>(code)];
    } else {
      if (!is_row || row.size() != 3 || !row[2].is_string()) throw format_error(where() + ": expected [id, id, kind]");
    }
    const Id a = id_at<Id>(row[0], [&] { return where() + "[0]"; });
    const Id b = id_at<Id>(row[1], [&] { return where() + "[1]"; });
    try {
      if (!v2) kind = link_kind_from_string(row[2].get<std::string>());
      if (!g.add_link(a, b, kind))
        throw format_error(where() + ": duplicate link " + std::to_string(static_cast<long long>(a)) + "-" +
                           std::to_string(static_cast<long long>(b)));
    } catch (const format_error&) {
      throw;
    } catch (const error& e) {
      throw format_error(where() + ": " + e.what());
    }
  }
  return g;
}

}  // namespace detail

/// The graph as a graph_schema document (GraphEncoding::objects: graph_schema_v1). Its
/// dump() is the text save_graph writes.
template <GraphNode Node>
[[nodiscard]] nlohmann::json graph_to_json(const MapGraph<Node>& g, GraphEncoding encoding = GraphEncoding::compact) {
  return detail::json_of([&](detail::TextOut& out) { detail::append_graph(out, g, encoding); });
}

/// Rebuilds a graph from a graph_schema or graph_schema_v1 document. Strong guarantee (returns a new
/// graph).
template <GraphNode Node>
[[nodiscard]] MapGraph<Node> graph_from_json(const nlohmann::json& j) {
  const std::string text = j.dump();
  detail::JsonReader in(text, "<json>");
  const detail::JsonPlace doc = in.index(1);
  return detail::read_graph<Node>(in, doc);
}

/// Saves a graph document atomically (io_error; the previous file is intact on failure).
template <GraphNode Node>
void save_graph(const std::string& path, const MapGraph<Node>& g, GraphEncoding encoding = GraphEncoding::compact) {
  detail::save_streamed(path, [&](detail::TextOut& out) { detail::append_graph(out, g, encoding); });
}

/// Loads a graph file (/2 or /1), streaming: io_error, parse_error, or format_error prefixed with
/// the path.
template <GraphNode Node>
[[nodiscard]] MapGraph<Node> load_graph(const std::string& path) {
  detail::JsonReader in(path);
  const detail::JsonPlace doc = in.index(1);
  try {
    return detail::read_graph<Node>(in, doc);
  } catch (const format_error& e) {
    throw format_error(path + ": " + e.what());
  }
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
