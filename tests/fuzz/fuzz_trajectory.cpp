// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: one trajectory reader (regionmem_fuzz_format() = kitti | tum | openloris) on the
// fuzz input as a stream, at full rate and at one node per second. An accepted input must give
// non-empty sessions of finite poses (coordinates within 1e9 m) with strictly increasing stamps
// and headings in [-pi, pi], and the 1 Hz read must keep a subset (the same first pose, no more
// poses).
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <numbers>
#include <sstream>
#include <string>

#include <regionmem/io/trajectory.hpp>

#include "fuzz_check.hpp"

const char* regionmem_fuzz_format();  // defined by the per-format one-line source (tests/fuzz.cmake)

namespace {

regionmem::io::Trajectory read(const std::string& text, const regionmem::io::TrajectoryReadOptions& opt) {
  std::istringstream in(text);
  return regionmem::io::read_trajectory(
      in, regionmem::io::trajectory_format_from_string(regionmem_fuzz_format()), "<fuzz>", opt);
}

void check(const regionmem::io::Trajectory& t) {
  FUZZ_CHECK(!t.sessions.empty());
  for (const auto& s : t.sessions) {
    FUZZ_CHECK(!s.poses.empty());
    for (std::size_t i = 0; i < s.poses.size(); ++i) {
      const auto& p = s.poses[i];
      FUZZ_CHECK(std::isfinite(p.stamp) && p.position.allFinite());
      FUZZ_CHECK(p.position.cwiseAbs().maxCoeff() <= regionmem::io::detail::max_abs_coordinate);
      FUZZ_CHECK(std::isfinite(p.heading) && std::abs(p.heading) <= std::numbers::pi);
      if (i > 0) FUZZ_CHECK(p.stamp > s.poses[i - 1].stamp);
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  regionmem::io::Trajectory full, sparse;
  const bool ok_full = regionmem_fuzz::accepts([&] { full = read(text, {}); });
  const bool ok_sparse = regionmem_fuzz::accepts([&] { sparse = read(text, regionmem::io::one_node_per_second()); });
  FUZZ_CHECK(ok_full == ok_sparse);  // subsampling never changes what is accepted
  if (!ok_full) return 0;
  check(full);
  check(sparse);
  FUZZ_CHECK(full.sessions.size() == sparse.sessions.size());
  for (std::size_t k = 0; k < full.sessions.size(); ++k) {
    const auto& a = full.sessions[k].poses;
    const auto& b = sparse.sessions[k].poses;
    FUZZ_CHECK(full.sessions[k].id == sparse.sessions[k].id);
    FUZZ_CHECK(b.size() <= a.size() && b.front().stamp == a.front().stamp);
  }
  return 0;
}
