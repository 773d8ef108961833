// SPDX-License-Identifier: BSD-3-Clause
// Must NOT compile: a string id; the first error says the id must be an integer.
#include <string>
#include <regionmem/graph/map_graph.hpp>

struct HostNode {
  std::string id;
  Eigen::Vector2d position;
};

int main() {
  regionmem::MapGraph<HostNode> g;
  return static_cast<int>(g.size());
}
