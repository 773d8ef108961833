// SPDX-License-Identifier: BSD-3-Clause
// Must NOT compile: a std::array position; the first error says what a position must be.
#include <array>
#include <regionmem/graph/map_graph.hpp>

struct HostNode {
  long id;
  std::array<double, 2> position;
};

int main() {
  regionmem::MapGraph<HostNode> g;
  return static_cast<int>(g.size());
}
