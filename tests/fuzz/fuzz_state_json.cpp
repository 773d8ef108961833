// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: the state loaders that are checked against a map — clustering_from_json
// ("regionmem.clustering/1") and load_memory ("regionmem.memory/1") — on the fuzz input parsed
// by io::parse_json, against the fixed map of fuzz_context.hpp. An accepted document must save
// and reload to the same state; a refused one must leave the memory exactly as it was.
#include <cstddef>
#include <cstdint>
#include <string>

#include <regionmem/io/clustering_json.hpp>
#include <regionmem/io/memory_json.hpp>

#include "fuzz_check.hpp"
#include "fuzz_context.hpp"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  auto& c = regionmem_fuzz::context();
  regionmem_fuzz::write_seed("clustering.json", regionmem::io::clustering_to_json(*c.clusterer).dump(1));
  regionmem_fuzz::write_seed("memory.json", regionmem::io::memory_to_json(*c.memory).dump(1));
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  namespace io = regionmem::io;
  using namespace regionmem_fuzz;
  auto& c = context();
  const std::string text(reinterpret_cast<const char*>(data), size);
  nlohmann::json j;
  if (!accepts([&] { j = io::parse_json(text, "<fuzz>"); })) return 0;

  std::unique_ptr<Clusterer> k;
  if (accepts([&] { k = std::make_unique<Clusterer>(io::clustering_from_json<Graph>(j, c.graph)); })) {
    const auto st = k->state();
    std::unique_ptr<Clusterer> back;
    FUZZ_CHECK(accepts([&] {
      back = std::make_unique<Clusterer>(io::clustering_from_json<Graph>(io::parse_json(io::clustering_to_json(*k).dump()), c.graph));
    }));
    FUZZ_CHECK(back->state() == st);
    for (auto r : k->regions()) FUZZ_CHECK(std::isfinite(k->equivalent_radius(r)) && k->centroid(r).allFinite());
  }

  Memory m(*c.memory);
  const auto before = m.snapshot();
  if (accepts([&] { io::load_memory(j, m); })) {
    const auto loaded = m.snapshot();
    Memory again(*c.memory);
    FUZZ_CHECK(accepts([&] { io::load_memory(io::parse_json(io::memory_to_json(m).dump()), again); }));
    FUZZ_CHECK(again.snapshot() == loaded);
    FUZZ_CHECK(m.wm_size() + m.stm_size() + m.ltm_size() == loaded.nodes.size());
  } else {
    FUZZ_CHECK(m.snapshot() == before);  // strong guarantee of a refused load
  }
  return 0;
}
