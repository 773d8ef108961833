// SPDX-License-Identifier: BSD-3-Clause
// Must NOT compile: a policy part without a hook (reserved / retrieve / immunize / evict taking a
// StepContext and a Plan) is not a WMPart; WMPolicy's static_assert names the concept.
#include <regionmem/memory/policies.hpp>

struct NotAPart {
  int x = 0;
  void evict(int) const {}  // wrong parameters: not a hook
};

int main() {
  using Graph = regionmem::MapGraph<regionmem::PoseNode2d>;
  Graph g;
  regionmem::memory::WorkingMemory<Graph, regionmem::memory::WMPolicy<NotAPart>> m(g);
  return static_cast<int>(m.step(regionmem::memory::StepInput<std::int64_t>(0)).retrieved.size());
}
