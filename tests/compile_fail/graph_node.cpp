// SPDX-License-Identifier: BSD-3-Clause
// Must NOT compile: a node type without an id/position (and no node_traits) is not a GraphNode.
#include <regionmem/graph/map_graph.hpp>

struct NotANode {
  int key;
  double x, y;
};

int main() {
  regionmem::MapGraph<NotANode> g;
  return static_cast<int>(g.size());
}
