// SPDX-License-Identifier: BSD-3-Clause
// Unit tests of the working-memory manager.
#include <catch2/catch.hpp>

#include "regionmem/memory/policies.hpp"

using namespace regionmem;
using namespace regionmem::memory;
using Graph = MapGraph<PoseNode2d>;

TEST_CASE("memory: STM pushes into WM and UnboundedPolicy keeps everything", "[memory]") {
  Graph g;
  WorkingMemory<Graph, UnboundedPolicy> m(g, MemoryParams{5, 3});
  for (std::int64_t i = 0; i < 20; ++i) {
    PoseNode2d n;
    n.id = i;
    n.position = {static_cast<double>(i), 0.0};
    g.add_node(n);
    if (i > 0) g.add_link(i - 1, i, LinkKind::odometry);
    const auto d = m.step(StepInput<std::int64_t>{i});
    CHECK(d.retrieved.empty());
    CHECK(d.transferred.empty());
    if (i >= 3) {
      REQUIRE(d.entered_wm);
      CHECK(*d.entered_wm == i - 3);
    }
  }
  CHECK(m.stm_size() == 3);
  CHECK(m.wm_size() == 17);
  CHECK(m.ltm_size() == 0);
  CHECK(m.place_of(19) == Place::stm);
  CHECK(m.place_of(16) == Place::wm);
  CHECK_THROWS_AS(m.place_of(100), unknown_id);
}
