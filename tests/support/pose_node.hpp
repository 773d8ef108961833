// SPDX-License-Identifier: BSD-3-Clause
// A PoseNode2d at (x, y) whose stamp is its id: the node the graph and removal tests build maps of.
#pragma once

#include <cstdint>

#include "regionmem/graph/node.hpp"

namespace regionmem_test {
inline regionmem::PoseNode2d node(std::int64_t id, double x, double y) {
  regionmem::PoseNode2d n;
  n.id = id;
  n.position = {x, y};
  n.stamp = static_cast<double>(id);
  return n;
}
}  // namespace regionmem_test
