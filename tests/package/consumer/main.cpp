// SPDX-License-Identifier: BSD-3-Clause
// A tiny consumer of the installed / vendored / fetched regionmem package.
#include <regionmem/regionmem.hpp>
#include <regionmem/io/json.hpp>

#include <cstdio>

int main() {
  regionmem::MapGraph<regionmem::PoseNode2d> g;
  regionmem::PoseNode2d a, b;
  a.id = 1;
  b.id = 2;
  b.position = {3.0, 4.0};
  g.add_node(a);
  g.add_node(b);
  g.add_link(1, 2, regionmem::LinkKind::odometry);
  const auto j = regionmem::io::graph_to_json(g);
  const auto h = regionmem::io::graph_from_json<regionmem::PoseNode2d>(j);
  const double d = regionmem::Euclidean{}.distance(h.position(1), h.position(2));
  std::printf("regionmem %s consumer: %zu nodes, distance %.1f\n", REGIONMEM_VERSION_STRING, h.size(), d);
  return (h.size() == 2 && d == 5.0) ? 0 : 1;
}
