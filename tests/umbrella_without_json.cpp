// SPDX-License-Identifier: BSD-3-Clause
// The umbrella header must not pull in nlohmann-json (JSON I/O lives in io/*_json.hpp).
#include <regionmem/regionmem.hpp>
#ifdef NLOHMANN_JSON_VERSION_MAJOR
#error "umbrella pulled in nlohmann"
#endif
int main(){}
