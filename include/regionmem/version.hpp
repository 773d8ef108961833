// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the one place the library version lives.
#pragma once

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
