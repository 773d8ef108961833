// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: io::read_descriptors and io::read_positions (io/descriptors.hpp) on the fuzz
// input as a stream. Accepted input must give equal-length finite descriptors with one name each
// and finite positions within the readers' coordinate bound (1e9 m).
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

#include <regionmem/io/descriptors.hpp>

#include "fuzz_check.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  namespace io = regionmem::io;
  const std::string text(reinterpret_cast<const char*>(data), size);
  io::DescriptorSet d;
  if (regionmem_fuzz::accepts([&] {
        std::istringstream in(text);
        d = io::read_descriptors(in, "<fuzz>");
      })) {
    FUZZ_CHECK(!d.empty() && d.names.size() == d.size() && d.dimension() >= 1);
    for (const auto& v : d.descriptors) {
      FUZZ_CHECK(v.size() == d.dimension());
      for (float x : v) FUZZ_CHECK(std::isfinite(x));
    }
    // A declared dimension equal to the one found accepts the same input; any other refuses it.
    FUZZ_CHECK(regionmem_fuzz::accepts([&] {
      std::istringstream in(text);
      (void)io::read_descriptors(in, "<fuzz>", d.dimension());
    }));
    FUZZ_CHECK(!regionmem_fuzz::accepts([&] {
      std::istringstream in(text);
      (void)io::read_descriptors(in, "<fuzz>", d.dimension() + 1);
    }));
  }
  std::vector<Eigen::Vector2d> p;
  if (regionmem_fuzz::accepts([&] {
        std::istringstream in(text);
        p = io::read_positions(in, "<fuzz>");
      })) {
    FUZZ_CHECK(!p.empty());
    for (const auto& x : p) FUZZ_CHECK(x.allFinite() && x.cwiseAbs().maxCoeff() <= io::detail::max_abs_coordinate);
  }
  return 0;
}
