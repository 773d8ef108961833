// SPDX-License-Identifier: BSD-3-Clause
// regionmem fuzzing: the fixed map the state loaders are checked against — 80 nodes on a 40 m x
// 20 m loop (odometry links, one loop closure), clustered, with a working memory stepped over it.
#pragma once

#include <cmath>
#include <memory>

#include <regionmem/clustering/scattering_clusterer.hpp>
#include <regionmem/graph/map_graph.hpp>
#include <regionmem/memory/policies.hpp>
#include <regionmem/memory/working_memory.hpp>

namespace regionmem_fuzz {

using Graph = regionmem::MapGraph<regionmem::PoseNode2d>;
using Clusterer = regionmem::clustering::ScatteringClusterer<Graph>;
using Memory = regionmem::memory::WorkingMemory<Graph, regionmem::memory::RegionPolicy>;

struct Context {
  Graph graph;
  std::unique_ptr<Clusterer> clusterer;
  std::unique_ptr<Memory> memory;
};

inline Context& context() {
  static Context* c = [] {
    auto* x = new Context;
    const int n = 80;
    for (int i = 0; i < n; ++i) {
      const double t = 6.283185307179586 * i / n;
      regionmem::PoseNode2d p;
      p.id = 1000 + i;
      p.position = Eigen::Vector2d(20.0 * std::cos(t), 10.0 * std::sin(t));
      p.heading = std::remainder(t + 1.5707963267948966, 6.283185307179586);
      p.stamp = i;
      x->graph.add_node(p);
      if (i > 0) x->graph.add_link(999 + i, 1000 + i, regionmem::LinkKind::odometry);
    }
    x->graph.add_link(1000, 1000 + n - 1, regionmem::LinkKind::loop_closure);
    regionmem::clustering::ScatteringParams sp;
    sp.desired_cardinality = 10;
    x->clusterer = std::make_unique<Clusterer>(x->graph, sp);
    regionmem::memory::MemoryParams mp;
    mp.capacity = 12;
    mp.stm_size = 4;
    x->memory = std::make_unique<Memory>(x->graph, mp);
    for (int i = 0; i < n; ++i) {
      const auto ch = x->clusterer->add_node(1000 + i);
      regionmem::memory::StepInput<std::int64_t> in(1000 + i, ch);
      const auto wm = x->memory->candidates();
      if (i > 30 && !wm.empty()) in.with_hypothesis(wm[static_cast<std::size_t>(i * 7) % wm.size()]);
      (void)x->memory->step(in);
    }
    return x;
  }();
  return *c;
}

}  // namespace regionmem_fuzz
