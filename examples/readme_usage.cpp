// SPDX-License-Identifier: BSD-3-Clause
// The README's usage example, compiled (and run on a few synthetic nodes) so that it stays true.
#include <regionmem/regionmem.hpp>

#include <cstdio>
#include <optional>
#include <set>

using namespace regionmem;
using Graph = MapGraph<PoseNode2d>;  // or your own node type (see below)

namespace {
std::set<std::int64_t> in_ram;  // stand-ins for the host's database and verification
struct Db {
  void load(std::int64_t id) { in_ram.insert(id); }
  void park(std::int64_t id) { in_ram.erase(id); }
} your_db;
bool your_verification(std::int64_t, std::int64_t) { return false; }
}  // namespace

// ---- README excerpt starts ----
Graph graph;
clustering::ScatteringClusterer<Graph> clusterer(graph, {.desired_cardinality = 30, .radius_upper_bound = 40});
memory::WorkingMemory<Graph, memory::RegionPolicy> wm(graph, {.capacity = 50, .stm_size = 10});
predict::MlpRegionPredictor head;  // trained on (descriptor, region) pairs: head.fit(set)
predict::EmaFilter ema(0.9f);

void on_new_keyframe(const PoseNode2d& node, std::span<const float> descriptor) {
  graph.add_node(node);  // throws duplicate_id / non_finite_value
  if (node.id > 0) graph.add_link(node.id - 1, node.id, LinkKind::odometry);
  const auto changes = clusterer.add_node(node.id);  // regions: what changed
  const auto& scores = ema.update(head.predict(descriptor));
  std::optional<std::int64_t> h;  // your loop search, over WM candidates only
  wm.for_each_candidate([&](std::int64_t c) { h = c; /* keep the most similar as h */ });
  const bool accepted = h && your_verification(node.id, *h);
  if (accepted) graph.add_link(*h, node.id, LinkKind::loop_closure);
  const auto d = wm.step(memory::StepInput<std::int64_t>(node.id, changes)
                             .with_hypothesis(h).with_scores(scores).with_loop_closure(accepted));
  for (auto id : d.retrieved) your_db.load(id);  // apply the same decision to your storage
  for (auto id : d.transferred) your_db.park(id);
}
// ---- README excerpt ends ----

int main() {
  predict::TrainingSet set;
  std::vector<float> desc(8, 0.0f);
  for (std::int64_t i = 0; i < 200; ++i) {
    desc.assign(8, 0.0f);
    desc[static_cast<std::size_t>(i / 25)] = 1.0f;
    set.add(desc, static_cast<RegionId>(i / 25));
  }
  predict::MlpConfig cfg;
  cfg.hidden = {16};
  cfg.max_epochs = 5;
  head = predict::MlpRegionPredictor(cfg);
  head.fit(set);
  for (std::int64_t i = 0; i < 200; ++i) {
    PoseNode2d n;
    n.id = i;
    n.position = {10.0 * static_cast<double>(i), 0.0};
    n.stamp = static_cast<double>(i);
    desc.assign(8, 0.0f);
    desc[static_cast<std::size_t>(i / 25)] = 1.0f;
    on_new_keyframe(n, desc);
  }
  std::printf("readme usage: %zu nodes, %zu regions, %zu WM candidates\n", graph.size(), clusterer.region_count(),
              wm.wm_size());
  return wm.wm_size() <= 50 ? 0 : 1;
}
