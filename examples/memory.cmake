# SPDX-License-Identifier: BSD-3-Clause
# Working-memory manager: benchmark and the toy SLAM host of docs/integration.md.
regionmem_example(bench-memory bench_memory.cpp)
regionmem_example(toy-host toy_host.cpp)
if(REGIONMEM_BUILD_TESTS)
  add_test(NAME example_bench_memory COMMAND regionmem-bench-memory --quick)
  add_test(NAME example_toy_host COMMAND regionmem-toy-host --seed 3
           --state ${CMAKE_CURRENT_BINARY_DIR}/toy_host_state.json)
  add_test(NAME example_toy_host_bad_flag COMMAND regionmem-toy-host --bogus 1)
  set_tests_properties(example_toy_host_bad_flag PROPERTIES WILL_FAIL TRUE)
endif()
