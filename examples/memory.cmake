# SPDX-License-Identifier: BSD-3-Clause
# Working-memory manager: benchmark and the toy SLAM host of docs/integration.md.
regionmem_example(bench-memory bench_memory.cpp)
if(REGIONMEM_BUILD_TESTS)
  add_test(NAME example_bench_memory COMMAND regionmem-bench-memory --quick)
endif()
