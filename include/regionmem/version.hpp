// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the one place the library version lives.
#pragma once

// Every header that declares regionmem names includes this one: a compile below C++20 stops here
// with one readable error (CMake's regionmem::regionmem asks for C++20; pkg-config's flags set
// no standard).
#if (defined(_MSVC_LANG) && _MSVC_LANG < 202002L) || (!defined(_MSVC_LANG) && __cplusplus < 202002L)
#error "regionmem needs C++20: compile with -std=c++20 or later"
#endif

#define REGIONMEM_VERSION_MAJOR 0
#define REGIONMEM_VERSION_MINOR 1
#define REGIONMEM_VERSION_PATCH 0
#define REGIONMEM_VERSION_STRING "0.1.0"

// All public names live in `regionmem::inline v0`, so two consumers built against
// different major versions cannot silently mix their types (the nlohmann/fmt habit).
#define REGIONMEM_BEGIN_NAMESPACE \
  namespace regionmem {           \
  inline namespace v0 {
#define REGIONMEM_END_NAMESPACE \
  }                             \
  }

REGIONMEM_BEGIN_NAMESPACE
/// Library version as {major, minor, patch}.
struct version_info {
  int major;
  int minor;
  int patch;
};
inline constexpr version_info version{REGIONMEM_VERSION_MAJOR, REGIONMEM_VERSION_MINOR, REGIONMEM_VERSION_PATCH};
REGIONMEM_END_NAMESPACE
