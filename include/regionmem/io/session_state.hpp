// SPDX-License-Identifier: BSD-3-Clause
// regionmem: one saved state for a whole session — map graph, regions, predictor, EMA and working
// memory — as one versioned JSON document (schema io::session_schema; session_schema_v1 is still read), written
// atomically. The objects are one io::SessionState (io/session_parts.hpp), the aggregate
// RegionMemory::from_parts also takes.
//
// Document:
//   {"schema": session_schema,
//    "graph": <regionmem.graph/2>, "clustering": <regionmem.clustering/1>,
//    "predictor": <the predictor's own document, e.g. regionmem.mlp/1>,
//    "ema": {"alpha": 0.9, "scores": [[region, score], ...]},   // ascending region
//    "memory": <regionmem.memory/1>}
// Each part is the document of its own loader (io/json.hpp, io/clustering_json.hpp,
// io/predict_json.hpp, io/memory_json.hpp); policy tunables are code, not state, and are not saved.
// /2 differs from /1 only in its graph part (/2, node arrays, instead of /1, node objects); the
// loader takes either graph version in either session version.
//
// Streaming (io/detail/json_stream.hpp): save_session writes the document straight into
// the file, 1 MiB at a time (no nlohmann tree: the savers append the big arrays value by value and
// only the small parts, predictor and EMA, go through nlohmann), with nlohmann's number formatting,
// so the file is session_to_json(s).dump() + "\n" and save -> load -> save is the identity.
// load_session reads the file in chunks: a first pass validates the JSON and records where each
// part and each part's fields start, then the parts are decoded from the file in the order of the
// checks below, value by value. Peak memory while saving or loading is the state plus about 2 MiB
// of buffers plus the parts' intermediate states (clusterer and memory snapshots, as before);
// measured 1.25x the loaded state at 10^6 nodes (docs/performance.md, "Whole-state JSON").
//
// Loading checks the schema version, then every part with its own loader, then the references
// between parts: clustering and memory nodes exist in the graph (their loaders), every placed
// memory node has the clusterer's region for it, every EMA region is a region the map has had
// (below the clusterer's next region id; not necessarily an output of the predictor, so a save
// between a refit and the next EMA update loads), and every node descriptor has the predictor's
// dimension (when nodes carry a descriptor). A refusal is a format_error whose message starts with
// the part ("memory: nodes[3]: ..."); parse_error / io_error for files. A failed load returns
// nothing. save_session goes through io::write_file_atomic (a uniquely named temporary file,
// fsync, rename, fsync of the directory; POSIX), so a killed process, a full disk or a concurrent
// save of the same path leaves a complete document, the previous one or the new one.
// Any predictor with nlohmann to_json/from_json can be part of it (the shipped MLP, centroid and
// kNN); any Policy (RegionPolicy, RtabmapPolicy, ...): policies hold tunables only, no state.
// Complexity: O(document size + nodes log nodes). Thread-safety: reentrant; a SessionState is one
// object (const members may be read concurrently, mutation needs external locking).
#pragma once

#include <algorithm>
#include <memory>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/io/clustering_json.hpp"
#include "regionmem/io/json.hpp"
#include "regionmem/io/memory_json.hpp"
#include "regionmem/io/predict_json.hpp"
#include "regionmem/io/session_parts.hpp"
#include "regionmem/memory/working_memory.hpp"
#include "regionmem/predict/ema.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io {

namespace detail {
/// Appends the session's session_schema document to `out`, streamed: the graph, clustering
/// and memory arrays are written value by value, the small parts (predictor, EMA) through
/// nlohmann. The text is session_to_json(...).dump().
template <GraphNode Node, class Clusterer, class Predictor, class Memory>
void append_session(TextOut& out, const MapGraph<Node>& graph, const Clusterer& clusterer, const Predictor& predictor,
                    const predict::EmaFilter& ema, const Memory& memory) {
  out += "{\"clustering\":";
  append_clustering(out, clusterer);
  nlohmann::json scores = nlohmann::json::array();
  for (const auto& r : ema.scores()) scores.push_back(nlohmann::json::array({r.region, r.score}));
  out += ",\"ema\":";
  out += nlohmann::json{{"alpha", ema.alpha}, {"scores", std::move(scores)}}.dump();
  out += ",\"graph\":";
  append_graph(out, graph);
  out += ",\"memory\":";
  if constexpr (requires { memory.state(); })
    append_memory_snapshot(out, memory.state().snapshot());
  else
    append_memory_snapshot(out, memory.snapshot());
  out += ",\"predictor\":";
  out += nlohmann::json(predictor).dump();
  out += ",\"schema\":\"";
  out += session_schema;
  out += "\"}";
}
}  // namespace detail

/// The parts of a session as a session_schema document (the clusterer and the memory over
/// `graph`).
template <GraphNode Node, class Clusterer, class Predictor, class Memory>
[[nodiscard]] nlohmann::json session_to_json(const MapGraph<Node>& graph, const Clusterer& clusterer,
                                             const Predictor& predictor, const predict::EmaFilter& ema,
                                             const Memory& memory) {
  return detail::json_of(
      [&](detail::TextOut& out) { detail::append_session(out, graph, clusterer, predictor, ema, memory); });
}

/// The session as a session_schema document.
template <GraphNode Node, class Predictor, class Policy, class Metric>
[[nodiscard]] nlohmann::json session_to_json(const SessionState<Node, Predictor, Policy, Metric>& s) {
  return session_to_json(*s.graph, *s.clusterer, s.predictor, s.ema, *s.memory);
}

namespace detail {
template <class F>
auto in_part(const char* part, F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const nlohmann::json::exception& e) {
    throw format_error(std::string(part) + ": " + e.what());
  } catch (const parse_error&) {
    throw;
  } catch (const error& e) {
    throw format_error(std::string(part) + ": " + e.what());
  }
}
inline const nlohmann::json& part_of(const nlohmann::json& j, const char* key) {
  const auto it = j.find(key);
  if (it == j.end()) throw format_error(std::string(key) + ": missing");
  return *it;
}
inline const JsonPlace& part_at(const JsonPlace& doc, const char* key) {
  const JsonPlace* p = doc.find(key);
  if (!p) throw format_error(std::string(key) + ": missing");
  return *p;
}
}  // namespace detail

/// An EMA filter whose state is exactly `scores` (ascending regions, scores in [0, 1]) with weight
/// `alpha`. Throws format_error for alpha outside (0, 1], invalid_argument for a bad score.
[[nodiscard]] inline predict::EmaFilter ema_from_state(float alpha, const std::vector<ScoredRegion>& scores) {
  if (!(alpha > 0.0f && alpha <= 1.0f)) throw format_error("alpha " + std::to_string(alpha) + " is outside (0, 1]");
  predict::EmaFilter f(1.0f);  // with alpha 1 one update sets the state to exactly these scores
  f.update(scores);            // invalid_argument for a score outside [0, 1]
  f.alpha = alpha;
  return f;
}

/// The checks between the parts of a session whose graph, clusterer, predictor and EMA are loaded,
/// then the memory built from `snap` over the graph (see the file comment): EMA regions are
/// regions of the map, descriptors have the predictor's dimension, placed memory nodes have the
/// clusterer's region. Shared by session_from_json and the SQLite store (io/sqlite_store.hpp).
/// Throws format_error naming the part; `s` may be partly filled then (the caller discards it).
template <GraphNode Node, class Predictor, class Policy, class Metric>
void finish_session(SessionState<Node, Predictor, Policy, Metric>& s,
                    const memory::MemorySnapshot<node_id_t<Node>>& snap) {
  using S = SessionState<Node, Predictor, Policy, Metric>;
  using Id = node_id_t<Node>;
  const auto& g = *s.graph;
  // EMA regions must be regions the map has had (ids below the clusterer's next id). They need not
  // be outputs of the predictor: a host may save between a refit and the next EMA update.
  for (const auto& r : s.ema.scores())
    if (r.region >= s.clusterer->next_region())
      throw format_error("ema: region " + std::to_string(r.region) + " is not a region of the map (region ids end at " +
                         std::to_string(s.clusterer->next_region()) + ")");
  if constexpr (requires(const Node& n) { n.descriptor.size(); }) {
    const std::size_t dim = s.predictor.dimension();
    for (const auto& n : g.nodes())
      if (dim != 0 && n.descriptor.size() != 0 && static_cast<std::size_t>(n.descriptor.size()) != dim)
        throw format_error("graph: node " + std::to_string(static_cast<long long>(n.id)) +
                           " has a descriptor of dimension " + std::to_string(n.descriptor.size()) +
                           ", the predictor takes " + std::to_string(dim));
  }
  for (std::size_t i = 0; i < snap.nodes.size(); ++i) {
    const auto& n = snap.nodes[i];
    if (n.region == no_region) continue;
    const Id id = n.id;
    const RegionId cr = s.clusterer->contains(id) ? s.clusterer->region_of(id) : no_region;
    if (cr == no_region || cr != n.region)
      throw format_error("memory: nodes[" + std::to_string(i) + "]: node " +
                         std::to_string(static_cast<long long>(n.id)) + " is in region " + std::to_string(n.region) +
                         " but the clustering has it " +
                         (cr == no_region ? std::string("unclustered") : "in region " + std::to_string(cr)));
  }
  s.memory = detail::in_part("memory", [&] {
    auto m = std::make_unique<typename S::memory_type>(g, snap.params);
    m->import_state(snap);
    return m;
  });
}

namespace detail {
/// Reads a session document (session_schema or session_schema_v1) indexed at `doc` (two levels), part by
/// part in the order of the checks (see the file comment).
template <GraphNode Node, class Predictor, class Policy, class Metric = Euclidean>
[[nodiscard]] SessionState<Node, Predictor, Policy, Metric> read_session(JsonReader& in, const JsonPlace& doc,
                                                                         Metric metric = {}) {
  using S = SessionState<Node, Predictor, Policy, Metric>;
  check_schema(in, doc, "session", {session_schema, session_schema_v1});
  S s;
  s.graph = in_part(
      "graph", [&] { return std::make_unique<typename S::graph_type>(read_graph<Node>(in, part_at(doc, "graph"))); });
  const auto& g = *s.graph;
  s.clusterer = in_part("clustering", [&] {
    auto st = read_clustering_state<typename S::clusterer_type>(in, part_at(doc, "clustering"));
    return std::make_unique<typename S::clusterer_type>(S::clusterer_type::from_state(g, st, std::move(metric)));
  });
  in_part("predictor", [&] {
    in.seek(part_at(doc, "predictor"));
    s.predictor = in.value().template get<Predictor>();
  });
  in_part("ema", [&] {
    in.seek(part_at(doc, "ema"));
    const nlohmann::json e = in.value();
    if (!e.is_object()) throw format_error("expected an object");
    const float alpha = static_cast<float>(number_from_json(e, "alpha", "ema"));
    const auto& sc = part_of(e, "scores");
    if (!sc.is_array()) throw format_error("scores: expected an array");
    std::vector<ScoredRegion> v;
    for (std::size_t i = 0; i < sc.size(); ++i) {
      const auto& x = sc[i];
      const std::string where = "scores[" + std::to_string(i) + "]";
      if (!x.is_array() || x.size() != 2) throw format_error(where + ": expected [region, score]");
      const auto r = unsigned_from_json(x[0]);
      if (!r || *r >= no_region) throw format_error(where + "[0]: expected a region id");
      if (i > 0 && static_cast<RegionId>(*r) <= v.back().region) throw format_error(where + ": regions must ascend");
      v.push_back({static_cast<RegionId>(*r), real_from_json<float>(x[1], where + "[1]")});
    }
    s.ema = ema_from_state(alpha, v);
  });
  auto snap = in_part("memory", [&] { return read_memory_snapshot(in, part_at(doc, "memory"), g); });
  finish_session(s, snap);
  return s;
}
}  // namespace detail

/// Rebuilds a session from a session_schema or session_schema_v1 document (see the file comment for the
/// checks).
template <GraphNode Node, class Predictor, class Policy, class Metric = Euclidean>
[[nodiscard]] SessionState<Node, Predictor, Policy, Metric> session_from_json(const nlohmann::json& j,
                                                                              Metric metric = {}) {
  const std::string text = j.dump();
  detail::JsonReader in(text, "<json>");
  const detail::JsonPlace doc = in.index(2);
  return detail::read_session<Node, Predictor, Policy, Metric>(in, doc, std::move(metric));
}

/// Saves atomically (io_error; the previous file is intact on failure). Streamed: no nlohmann tree.
template <GraphNode Node, class Predictor, class Policy, class Metric>
void save_session(const std::string& path, const SessionState<Node, Predictor, Policy, Metric>& s) {
  detail::save_streamed(path, [&](detail::TextOut& out) {
    detail::append_session(out, *s.graph, *s.clusterer, s.predictor, s.ema, *s.memory);
  });
}

/// Loads a session file, streaming (the text is read in chunks, never whole): io_error,
/// parse_error, or format_error prefixed with the path.
template <GraphNode Node, class Predictor, class Policy, class Metric = Euclidean>
[[nodiscard]] SessionState<Node, Predictor, Policy, Metric> load_session(const std::string& path, Metric metric = {}) {
  detail::JsonReader in(path);
  const detail::JsonPlace doc = in.index(2);
  try {
    return detail::read_session<Node, Predictor, Policy, Metric>(in, doc, std::move(metric));
  } catch (const format_error& e) {
    throw format_error(path + ": " + e.what());
  }
}

}  // namespace io
REGIONMEM_END_NAMESPACE
