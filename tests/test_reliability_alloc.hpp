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
// Every other form too: a form left to the runtime (ASan defines all of them) would allocate with
// its own allocator and be freed here with free() — an alloc-dealloc mismatch under ASan.
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  try {
    return ::operator new(n);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](std::size_t n, const std::nothrow_t& t) noexcept { return ::operator new(n, t); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void* operator new(std::size_t n, std::align_val_t a) {
  if (reliability_alloc::countdown >= 0 && reliability_alloc::countdown-- == 0) throw std::bad_alloc();
  const auto al = static_cast<std::size_t>(a);
  const std::size_t rounded = ((n ? n : 1) + al - 1) / al * al;  // aligned_alloc needs a multiple
  if (void* p = std::aligned_alloc(al, rounded)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n, std::align_val_t a) { return ::operator new(n, a); }
void* operator new(std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  try {
    return ::operator new(n, a);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](std::size_t n, std::align_val_t a, const std::nothrow_t& t) noexcept {
  return ::operator new(n, a, t);
}
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }

struct ArmAllocFailure {
  explicit ArmAllocFailure(long k) { reliability_alloc::countdown = k; }
  ~ArmAllocFailure() { reliability_alloc::countdown = -1; }
  ArmAllocFailure(const ArmAllocFailure&) = delete;
  ArmAllocFailure& operator=(const ArmAllocFailure&) = delete;
};
