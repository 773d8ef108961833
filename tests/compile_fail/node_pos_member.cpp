// SPDX-License-Identifier: BSD-3-Clause
// Must NOT compile: a host node whose position member is called `pos`; the first error names `position`.
#include <regionmem/graph/map_graph.hpp>

struct HostNode {
  long id;
  Eigen::Vector2d pos;
};

int main() {
  regionmem::MapGraph<HostNode> g;
  return static_cast<int>(g.size());
}
