// SPDX-License-Identifier: BSD-3-Clause
// Must not compile: regionmem below C++20 (tests/CMakeLists.txt checks the error names the standard).
#include <regionmem/regionmem.hpp>

int main() { return 0; }
