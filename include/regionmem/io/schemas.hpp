// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the schema name of every document regionmem writes or reads, each written once here.
// Every writer puts the constant into its document's "schema" field, every reader checks it with
// io::check_schema (io/json.hpp), and every message names it through the constant; a new version
// of a format is a new constant here (the old one stays while it is still read).
// Header-only constants: no dependency beyond <string_view>.
#pragma once

#include <string_view>

#include "regionmem/version.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io {

// The map graph (io/json.hpp).
inline constexpr std::string_view graph_schema = "regionmem.graph/2";     ///< written: node arrays
inline constexpr std::string_view graph_schema_v1 = "regionmem.graph/1";  ///< still read; node objects
// A clusterer's state (io/clustering_json.hpp).
inline constexpr std::string_view clustering_schema = "regionmem.clustering/1";
// A working memory's state (io/memory_json.hpp).
inline constexpr std::string_view memory_schema = "regionmem.memory/1";
// The predictors (io/predict_json.hpp).
inline constexpr std::string_view mlp_schema = "regionmem.mlp/1";
inline constexpr std::string_view centroid_schema = "regionmem.centroid/1";
inline constexpr std::string_view knn_schema = "regionmem.knn/1";
inline constexpr std::string_view adaptive_schema = "regionmem.adaptive/1";
inline constexpr std::string_view binary_knn_schema = "regionmem.binary-knn/1";
// A whole session: graph, clustering, predictor, EMA, memory (io/session_state.hpp).
inline constexpr std::string_view session_schema = "regionmem.session/2";     ///< written
inline constexpr std::string_view session_schema_v1 = "regionmem.session/1";  ///< still read
// The SQLite store's "store" meta row (io/sqlite_store.hpp).
inline constexpr std::string_view store_schema = "regionmem.store/2";     ///< written and read
inline constexpr std::string_view store_schema_v1 = "regionmem.store/1";  ///< refused, with a hint
// The report of a replay (eval/replay_json.hpp).
inline constexpr std::string_view replay_schema = "regionmem.replay/1";

}  // namespace io
REGIONMEM_END_NAMESPACE
