// SPDX-License-Identifier: BSD-3-Clause
// regionmem: internal invariant checks the host can route (the SOPHUS_ENSURE pattern).
//
// REGIONMEM_ASSERT(cond, msg) checks an internal invariant, never a caller error (those throw
// regionmem::error). By default a failed assertion calls std::abort() after nothing else; define
// REGIONMEM_ASSERT_HANDLER(expr, msg, file, line) before including any regionmem header to route
// it (log, throw, break into a debugger). Define REGIONMEM_DISABLE_ASSERTS to compile them out.
#pragma once

#include <cstdlib>

#if defined(REGIONMEM_DISABLE_ASSERTS)
#define REGIONMEM_ASSERT(cond, msg) ((void)0)
#else
#if defined(REGIONMEM_ASSERT_HANDLER)
#define REGIONMEM_ASSERT(cond, msg) \
  ((cond) ? (void)0 : (void)(REGIONMEM_ASSERT_HANDLER(#cond, msg, __FILE__, __LINE__)))
#else
#define REGIONMEM_ASSERT(cond, msg) ((cond) ? (void)0 : std::abort())
#endif
#endif
