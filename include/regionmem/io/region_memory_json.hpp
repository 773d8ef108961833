// SPDX-License-Identifier: BSD-3-Clause
// regionmem: saving and loading a whole RegionMemory (graph, regions, predictor + EMA, working
// memory) as one io::session_schema document (io/session_state.hpp describes it and its load
// checks). Include this header to use RegionMemory::save() and RegionMemory::load():
//
//   rm.save("map.json");                         // atomic: the old file or the new, never a mix
//   auto rm2 = Memory::load("map.json");         // the exact state; the next keyframe links to
//                                                // the newest node (start_session() for a new one)
//
// A host node type needs nlohmann to_json / from_json (io/json.hpp ships them for PoseNode2d /
// PoseNode3d / PointNode; write the pair for your own type); the predictor needs them too (the
// shipped models have them, io/predict_json.hpp). Policies hold tunables only and are not saved.
// Errors: save throws invalid_argument while a keyframe is pending or for prediction labelling
// (no clustering to save), io_error when the file cannot be written (the previous file is intact);
// load throws io_error, parse_error, or format_error naming the path and the part.
// save and load stream (io/detail/json_stream.hpp): no nlohmann tree of the whole document is built
// (the file's text is io::region_memory_to_json(rm).dump() + "\n"), and the file is read in chunks.
// io::region_memory_to_json / io::region_memory_from_json give the document as a nlohmann tree.
#pragma once

#include <string>
#include <type_traits>

#include "regionmem/io/session_state.hpp"
#include "regionmem/region_memory.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io {

namespace detail {
/// Appends rm's session document to `out` (see RegionMemory::save for the errors).
template <GraphNode Node, class Predictor, class Policy, class Metric>
void append_region_memory(TextOut& out, const RegionMemory<Node, Predictor, Policy, Metric>& rm) {
  if (rm.pending()) throw invalid_argument("RegionMemory::save: a keyframe is pending (call decide() first)");
  if (rm.params().labelling != RegionLabelling::clustering)
    throw invalid_argument("RegionMemory::save: prediction labelling has no clustering to save");
  append_session(out, rm.graph(), rm.clusterer(), rm.predictor(), rm.ema(), rm.memory());
}
}  // namespace detail

/// The session_schema document of rm (see RegionMemory::save for the errors).
template <GraphNode Node, class Predictor, class Policy, class Metric>
[[nodiscard]] nlohmann::json region_memory_to_json(const RegionMemory<Node, Predictor, Policy, Metric>& rm) {
  return detail::json_of([&](detail::TextOut& out) { detail::append_region_memory(out, rm); });
}

/// Rebuilds a RegionMemory from a session_schema or session_schema_v1 document (session_from_json's
/// checks).
template <class RM>
[[nodiscard]] RM region_memory_from_json(const nlohmann::json& j, typename RM::metric_type metric = {}) {
  return RM::from_parts(session_from_json<typename RM::node_type, typename RM::predictor_type, typename RM::policy_type,
                                          typename RM::metric_type>(j, std::move(metric)));
}

}  // namespace io

// The hooks RegionMemory::save() / load() find by argument-dependent lookup, so they live in
// RegionMemory's namespace.
template <GraphNode Node, class Predictor, class Policy, class Metric>
void region_memory_save(const RegionMemory<Node, Predictor, Policy, Metric>& rm, const std::string& path) {
  io::detail::save_streamed(path, [&](io::detail::TextOut& out) { io::detail::append_region_memory(out, rm); });
}
template <class RM>
[[nodiscard]] RM region_memory_load(const std::string& path, std::type_identity<RM>) {
  return RM::from_parts(io::load_session<typename RM::node_type, typename RM::predictor_type, typename RM::policy_type,
                                         typename RM::metric_type>(path));  // format_error names the path
}

REGIONMEM_END_NAMESPACE
