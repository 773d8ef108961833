// SPDX-License-Identifier: BSD-3-Clause
// Allocation failure injection for the reliability tests: replaces the global operator new/delete
// of the test executable (include from exactly one translation unit per executable).
// ArmAllocFailure arm(k) makes the k-th allocation from now on (0-based, this thread) throw
// std::bad_alloc, once; the guard disarms on destruction.
#pragma once

#include <cstddef>
#include <cstdlib>
#include <new>

// The replacements pair malloc with free; GCC's -Wmismatched-new-delete cannot see that.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif

namespace reliability_alloc {
inline thread_local long countdown = -1;  // < 0: disarmed
}  // namespace reliability_alloc

void* operator new(std::size_t n) {
  if (reliability_alloc::countdown >= 0 && reliability_alloc::countdown-- == 0) throw std::bad_alloc();
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return ::operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

struct ArmAllocFailure {
  explicit ArmAllocFailure(long k) { reliability_alloc::countdown = k; }
  ~ArmAllocFailure() { reliability_alloc::countdown = -1; }
  ArmAllocFailure(const ArmAllocFailure&) = delete;
  ArmAllocFailure& operator=(const ArmAllocFailure&) = delete;
};
