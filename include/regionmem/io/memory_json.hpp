// SPDX-License-Identifier: BSD-3-Clause
// regionmem: JSON save/load of a working memory's state (schema io::memory_schema), so that a
// second session starts with the WM the first one ended with (RTAB-Map's default) or, after
// WorkingMemory::set_working_memory(), with a chosen set.
//
// Document:
//   {"schema": memory_schema, "capacity": 50, "stm_size": 10, "grid_cell": 10.0, "clock": 812,
//    "nodes": [[id, "stm" | "wm" | "ltm", region | null, weight], ...,    // oldest first
//              [id, "wm", region | null, weight, entered], ...],          // a WM node: + the step it entered WM
//    "stm": [id, ...],                                                    // STM order, oldest first
//    "last_loop_closure": id | null}
// Region null = not placed yet (no_region). The graph itself is saved separately (io/json.hpp).
// "max_loads" (MemoryParams::max_loads) is written only when set: absent = 0, uncapped.
// Asynchronous loads: "load_timeout" (MemoryParams::load_timeout) and "pending" ([[id, step
// retrieved], ...], oldest first: the pending loads) are written only when set / non-empty;
// absent = synchronous loads, nothing pending. A pending load must be a listed WM node, once,
// retrieved at a step < clock, and needs load_timeout >= 1.
// "clock" (steps taken) and a WM node's "entered" (the step it entered WM: RTAB-Map's age, which
// orders transfers among equal weights) are optional: documents written before they existed load
// as clock 0 with every WM node entered at step 0 (transfer order = weight, then age, as then).
//
// Loading cross-checks the document against the graph: every node must be in the graph, listed
// once, with a weight >= 0 (and, for a WM node, an entry step <= clock; other nodes have none);
// "stm" must list exactly the STM nodes, at most stm_size of them;
// "last_loop_closure" must be a listed node.
// Params on load: a memory keeps the MemoryParams it was built with. load_memory refuses a
// document whose capacity, stm_size or grid_cell differ from the memory's (format_error naming
// both sets), unless the caller passes LoadParams::adopt, which replaces the memory's params by
// the document's (as WorkingMemory::import_state does). To change only the capacity of a loaded
// memory, load, then call WorkingMemory::set_capacity().
// Failure modes: format_error naming the JSON path of the first bad value (also for wrong
// schema/version); the memory is unchanged on any throw.
// Streamed (io/detail/json_stream.hpp): save_memory_file writes the text without a nlohmann tree
// (the same bytes as memory_to_json(m).dump()); the loaders decode the node array value by value.
// Complexity: O(n log n) for n saved nodes. Thread-safety: reentrant; load mutates the memory.
#pragma once

#include <string>
#include <unordered_set>

#include <nlohmann/json.hpp>

#include "regionmem/io/json.hpp"
#include "regionmem/memory/working_memory.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io {

namespace detail {

/// Appends the snapshot's memory_schema document to `out` (streamed; the text is
/// memory_snapshot_to_json(s).dump()).
template <class Id>
void append_memory_snapshot(TextOut& out, const memory::MemorySnapshot<Id>& s) {
  out += "{\"capacity\":";
  append_integer(out, s.params.capacity);
  out += ",\"clock\":";
  append_integer(out, s.clock);
  out += ",\"grid_cell\":";
  append_double(out, s.params.grid_cell);
  out += ",\"last_loop_closure\":";
  if (s.last_loop_closure)
    append_integer(out, *s.last_loop_closure);
  else
    out += "null";
  if (s.params.load_timeout != memory::MemoryParams::synchronous) {  // absent = synchronous
    out += ",\"load_timeout\":";
    append_integer(out, s.params.load_timeout);
  }
  if (s.params.max_loads != memory::MemoryParams::uncapped) {  // absent = uncapped
    out += ",\"max_loads\":";
    append_integer(out, s.params.max_loads);
  }
  out += ",\"nodes\":[";
  bool first = true;
  for (const auto& n : s.nodes) {
    out.flush_if_full();
    out += first ? "[" : ",[";
    first = false;
    append_integer(out, n.id);
    out += ",\"";
    out += memory::to_string(n.place);
    out += "\",";
    if (n.region != no_region)
      append_integer(out, n.region);
    else
      out += "null";
    out += ',';
    append_integer(out, n.weight);
    if (n.place == memory::Place::wm) {
      out += ',';
      append_integer(out, n.entered);
    }
    out += ']';
  }
  out += ']';
  if (!s.pending.empty()) {  // absent = nothing pending
    out += ",\"pending\":[";
    first = true;
    for (const auto& [id, at] : s.pending) {
      out += first ? "[" : ",[";
      first = false;
      append_integer(out, id);
      out += ',';
      append_integer(out, at);
      out += ']';
    }
    out += ']';
  }
  out += ",\"schema\":\"";
  out += memory_schema;
  out += "\",\"stm\":[";
  first = true;
  for (const auto& id : s.stm) {
    if (!first) out += ',';
    first = false;
    append_integer(out, id);
  }
  out += "],\"stm_size\":";
  append_integer(out, s.params.stm_size);
  out += '}';
}

/// One row of a memory document's "nodes" ([id, place, region | null, weight(, entered)]),
/// cross-checked against `graph` and marked in `seen` (by graph index). Throws format_error.
template <class Id, class Graph, class Where>
[[nodiscard]] typename memory::MemorySnapshot<Id>::Node memory_node_row(const std::vector<nlohmann::json>& n,
                                                                        const Where& where, const Graph& graph,
                                                                        std::vector<char>& seen, std::uint64_t clock) {
  typename memory::MemorySnapshot<Id>::Node node{};
  node.id = id_at<Id>(n[0], [&] { return where() + "[0]"; });
  if (!graph.contains(node.id))
    throw format_error(where() + ": node " + std::to_string(static_cast<long long>(node.id)) + " is not in the graph");
  const auto gi = graph.index_of(node.id);
  if (seen[static_cast<std::size_t>(gi)])
    throw format_error(where() + ": node " + std::to_string(static_cast<long long>(node.id)) + " listed twice");
  seen[static_cast<std::size_t>(gi)] = 1;
  try {
    node.place = memory::place_from_string(n[1].get_ref<const std::string&>());
  } catch (const error& e) {
    throw format_error(where() + "[1]: " + e.what());
  }
  if (n[2].is_null())
    node.region = no_region;
  else if (n[2].is_number_unsigned() && n[2].get<std::uint64_t>() < no_region)
    node.region = n[2].get<RegionId>();
  else
    throw format_error(where() + "[2]: expected a region id or null");
  if (!n[3].is_number_integer() || n[3].get<long long>() < 0 || n[3].get<long long>() > std::numeric_limits<int>::max())
    throw format_error(where() + "[3]: expected a weight >= 0");
  node.weight = n[3].get<int>();
  if (n.size() == 5) {
    if (node.place != memory::Place::wm)
      throw format_error(where() + "[4]: only a WM node has an entry step (this one is in " +
                         std::string(memory::to_string(node.place)) + ")");
    if (!n[4].is_number_unsigned() || n[4].get<std::uint64_t>() > clock)
      throw format_error(where() + "[4]: expected the step the node entered WM, an unsigned integer <= clock " +
                         std::to_string(clock));
    node.entered = n[4].get<std::uint64_t>();
  }
  return node;
}

/// The optional "pending" array of a memory document into s.pending (the memory's import_state
/// checks each against the nodes). Throws format_error.
template <class Id>
void read_pending_loads(JsonReader& in, const JsonPlace& doc, memory::MemorySnapshot<Id>& s) {
  const JsonPlace* pending = doc.find("pending");
  if (!pending) return;
  if (!pending->is_array()) throw format_error("pending: expected an array");
  std::vector<nlohmann::json> n;
  in.seek(*pending);
  in.expect('[');
  for (std::size_t i = 0; in.next(']', i == 0); ++i) {
    const std::string where = "pending[" + std::to_string(i) + "]";
    if (!in.row(n) || n.size() != 2 || !n[1].is_number_unsigned())
      throw format_error(where + ": expected [id, step retrieved]");
    s.pending.emplace_back(id_from_json<Id>(n[0], where + "[0]"), n[1].get<std::uint64_t>());
  }
}

/// Reads a memory_schema document indexed at `doc`, cross-checked against `graph` (see the
/// file comment). Throws format_error; builds a new value.
template <class Graph>
[[nodiscard]] memory::MemorySnapshot<typename Graph::id_type> read_memory_snapshot(JsonReader& in, const JsonPlace& doc,
                                                                                   const Graph& graph) {
  using Id = typename Graph::id_type;
  check_schema(in, doc, "memory", {memory_schema});
  memory::MemorySnapshot<Id> s;
  auto size_field = [&](const char* key) -> std::size_t {
    const nlohmann::json v = member_value(in, doc, key);
    if (!v.is_number_unsigned()) throw format_error(std::string(key) + ": expected an unsigned integer");
    return v.get<std::size_t>();
  };
  s.params.capacity = size_field("capacity");
  s.params.stm_size = size_field("stm_size");
  {
    const nlohmann::json g = member_value(in, doc, "grid_cell");
    if (!g.is_number()) throw format_error("document.grid_cell: expected a number");
    s.params.grid_cell = real_from_json<double>(g, "document.grid_cell");
  }
  if (doc.find("max_loads")) s.params.max_loads = size_field("max_loads");           // absent: uncapped
  if (doc.find("load_timeout")) s.params.load_timeout = size_field("load_timeout");  // absent: synchronous
  try {
    s.params.validate();
  } catch (const error& e) {
    throw format_error(std::string("document: ") + e.what());
  }
  if (doc.find("clock")) {
    const nlohmann::json c = member_value(in, doc, "clock");
    if (!c.is_number_unsigned()) throw format_error("clock: expected an unsigned integer");
    s.clock = c.get<std::uint64_t>();
  }
  const JsonPlace* nodes = doc.find("nodes");
  if (!nodes || !nodes->is_array()) throw format_error("nodes: expected an array");
  std::vector<char> seen(graph.size(), 0);  // by graph index
  s.nodes.reserve(nodes->size);
  std::vector<nlohmann::json> n;
  in.seek(*nodes);
  in.expect('[');
  for (std::size_t i = 0; in.next(']', i == 0); ++i) {
    const auto where = [&] { return "nodes[" + std::to_string(i) + "]"; };
    if (!in.row(n) || n.size() < 4 || n.size() > 5 || !n[1].is_string())
      throw format_error(where() +
                         ": expected [id, place, region | null, weight] or, for a WM node, [id, \"wm\", region | null, "
                         "weight, entered]");
    s.nodes.push_back(memory_node_row<Id>(n, where, graph, seen, s.clock));
  }
  const JsonPlace* stm = doc.find("stm");
  if (!stm || !stm->is_array()) throw format_error("stm: expected an array");
  in.seek(*stm);
  in.expect('[');
  for (std::size_t i = 0; in.next(']', i == 0); ++i)
    s.stm.push_back(id_from_json<Id>(in.value(), "stm[" + std::to_string(i) + "]"));
  read_pending_loads(in, doc, s);
  if (!doc.find("last_loop_closure")) throw format_error("last_loop_closure: missing (null when none)");
  const nlohmann::json lc = member_value(in, doc, "last_loop_closure");
  if (!lc.is_null()) {
    s.last_loop_closure = id_from_json<Id>(lc, "last_loop_closure");
    if (!graph.contains(*s.last_loop_closure) || !seen[static_cast<std::size_t>(graph.index_of(*s.last_loop_closure))])
      throw format_error("last_loop_closure: node " + std::to_string(static_cast<long long>(*s.last_loop_closure)) +
                         " is not listed");
  }
  return s;
}

}  // namespace detail

/// A snapshot as a memory_schema document.
template <class Id>
[[nodiscard]] nlohmann::json memory_snapshot_to_json(const memory::MemorySnapshot<Id>& s) {
  return detail::json_of([&](detail::TextOut& out) { detail::append_memory_snapshot(out, s); });
}

/// The memory's state as a memory_schema document.
template <class Graph>
[[nodiscard]] nlohmann::json memory_to_json(const memory::MemoryState<Graph>& m) {
  return memory_snapshot_to_json(m.snapshot());
}
/// The memory's state as a memory_schema document (memory_to_json(m.state())).
template <class Graph, class Policy>
[[nodiscard]] nlohmann::json memory_to_json(const memory::WorkingMemory<Graph, Policy>& m) {
  return memory_to_json(m.state());
}

/// Parses a memory_schema document and cross-checks it against `graph` (see the file
/// comment). Throws format_error; builds a new value.
template <class Graph>
[[nodiscard]] memory::MemorySnapshot<typename Graph::id_type> memory_snapshot_from_json(const nlohmann::json& j,
                                                                                        const Graph& graph) {
  const std::string text = j.dump();
  detail::JsonReader in(text, "<json>");
  const detail::JsonPlace doc = in.index(1);
  return detail::read_memory_snapshot(in, doc, graph);
}

/// What load_memory does with the document's MemoryParams (see the file comment).
enum class LoadParams {
  keep,   ///< the memory's params stay; a document with different params is refused
  adopt,  ///< the document's params replace the memory's
};

/// "capacity 50, stm_size 10, grid_cell 10.000000": the params as a load error names them.
[[nodiscard]] inline std::string describe_params(const memory::MemoryParams& p) {
  return "capacity " + std::to_string(p.capacity) + ", stm_size " + std::to_string(p.stm_size) + ", grid_cell " +
         std::to_string(p.grid_cell) + (p.max_loads ? ", max_loads " + std::to_string(p.max_loads) : std::string()) +
         (p.load_timeout ? ", load_timeout " + std::to_string(p.load_timeout) : std::string());
}

/// Replaces the memory's state by the document's (cross-checked against the memory's graph).
/// With LoadParams::keep (the default) the document's params must equal the memory's, else
/// format_error naming both; LoadParams::adopt takes the document's. Throws format_error; the
/// memory is unchanged on throw.
template <class Graph, class Policy>
void load_memory(const nlohmann::json& j, memory::WorkingMemory<Graph, Policy>& m,
                 LoadParams params = LoadParams::keep) {
  const auto s = memory_snapshot_from_json(j, m.graph());
  if (params == LoadParams::keep && s.params != m.params())
    throw format_error("memory state: the document's params (" + describe_params(s.params) +
                       ") differ from the memory's (" + describe_params(m.params()) +
                       "); load with io::LoadParams::adopt to take the document's");
  try {
    m.import_state(s);
  } catch (const format_error&) {
    throw;
  } catch (const error& e) {
    throw format_error(std::string("memory state: ") + e.what());
  }
}

/// Saves / loads through a file (atomic write; io_error, parse_error, format_error).
template <class Graph>
void save_memory_file(const std::string& path, const memory::MemoryState<Graph>& m) {
  const auto s = m.snapshot();
  detail::save_streamed(path, [&](detail::TextOut& out) { detail::append_memory_snapshot(out, s); });
}
template <class Graph, class Policy>
void save_memory_file(const std::string& path, const memory::WorkingMemory<Graph, Policy>& m) {
  save_memory_file(path, m.state());
}
template <class Graph, class Policy>
void load_memory_file(const std::string& path, memory::WorkingMemory<Graph, Policy>& m,
                      LoadParams params = LoadParams::keep) {
  load_memory(read_json_file(path), m, params);
}

}  // namespace io
REGIONMEM_END_NAMESPACE
