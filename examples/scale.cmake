# SPDX-License-Identifier: BSD-3-Clause
# Large maps (issue #7): the end-to-end scale benchmark (docs/performance.md).
regionmem_example(bench-scale bench_scale.cpp)
if(REGIONMEM_BUILD_TESTS)
  # Two passes: the second must reproduce the first's decisions (the program fails otherwise).
  add_test(NAME example_bench_scale COMMAND regionmem-bench-scale --quick --repeat 2
           --report ${CMAKE_CURRENT_BINARY_DIR}/bench_scale_quick.json --plot-dir ${CMAKE_CURRENT_BINARY_DIR})
  add_test(NAME example_bench_scale_bad_flag COMMAND regionmem-bench-scale --no-such-flag)
  add_test(NAME example_bench_scale_bad_repeat COMMAND regionmem-bench-scale --quick --repeat 0)
  set_tests_properties(example_bench_scale_bad_flag example_bench_scale_bad_repeat PROPERTIES WILL_FAIL TRUE)
endif()
