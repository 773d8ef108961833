// SPDX-License-Identifier: BSD-3-Clause
// The one translation unit that defines Catch2's main; every test executable links it.
#define CATCH_CONFIG_MAIN
#include <catch2/catch.hpp>
