// SPDX-License-Identifier: BSD-3-Clause
// regionmem fuzzing: shared helpers of the libFuzzer targets (tests/fuzz/*.cpp).
//
// A target feeds the fuzz input to one reader or loader. regionmem::error is the expected way to
// refuse an input; any other exception, a failed FUZZ_CHECK on the result, or a sanitizer report is
// a finding (libFuzzer stores the input under build-fuzz/artifacts/).
#pragma once

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <string>

#include <regionmem/core/error.hpp>

#define FUZZ_CHECK(cond)                                                                  \
  do {                                                                                    \
    if (!(cond)) {                                                                        \
      std::fprintf(stderr, "FUZZ_CHECK failed: %s (%s:%d)\n", #cond, __FILE__, __LINE__); \
      std::abort();                                                                       \
    }                                                                                     \
  } while (0)

namespace regionmem_fuzz {

/// Runs f(); returns true when it completed, false when it threw regionmem::error. Any other
/// exception aborts with its message (a reader must not leak std::/nlohmann exceptions).
template <class F>
bool accepts(F&& f) {
  try {
    f();
    return true;
  } catch (const regionmem::error&) {
    return false;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "non-regionmem exception escaped: %s\n", e.what());
    std::abort();
  }
}

/// Writes a seed document as REGIONMEM_FUZZ_SEED_DIR/name when that variable is set (scripts/fuzz.sh
/// asks every target for seeds written by the current savers, so seeds follow the schemas).
inline void write_seed(const std::string& name, const std::string& text) {
  const char* dir = std::getenv("REGIONMEM_FUZZ_SEED_DIR");
  if (dir == nullptr || *dir == 0) return;
  std::ofstream(std::string(dir) + "/" + name, std::ios::binary) << text;
}

}  // namespace regionmem_fuzz
