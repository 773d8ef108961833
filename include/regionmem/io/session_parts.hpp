// SPDX-License-Identifier: BSD-3-Clause
// regionmem: io::SessionState — the objects of one whole session (map graph, clusterer, predictor,
// EMA, working memory) as one aggregate, without JSON. It is what the session loaders build
// (io/session_state.hpp, the SQLite store) and what RegionMemory::from_parts takes
// (RegionMemory::Parts is this type), so a session's parts are listed once.
// Invariant (the loaders establish it, RegionMemory::from_parts relies on it): every pointer is set,
// and the clusterer and the memory are over *graph. The graph lives on the heap so that they stay
// valid when the SessionState moves. Thread-safety: one object (const members may be read
// concurrently, mutation needs external locking).
#pragma once

#include <memory>

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/graph/map_graph.hpp"
#include "regionmem/memory/working_memory.hpp"
#include "regionmem/metric/distance.hpp"
#include "regionmem/predict/ema.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io {

/// The objects of one session (see the file comment).
template <GraphNode Node, class Predictor, class Policy, class Metric = Euclidean>
struct SessionState {
  using graph_type = MapGraph<Node>;
  using clusterer_type = clustering::ScatteringClusterer<graph_type, Metric>;
  using memory_type = memory::WorkingMemory<graph_type, Policy>;
  std::unique_ptr<graph_type> graph;
  std::unique_ptr<clusterer_type> clusterer;  ///< over *graph
  Predictor predictor;
  predict::EmaFilter ema;
  std::unique_ptr<memory_type> memory;  ///< over *graph
};

}  // namespace io
REGIONMEM_END_NAMESPACE
