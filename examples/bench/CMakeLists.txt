# SPDX-License-Identifier: BSD-3-Clause
# Benchmarks (docs/performance.md, docs/clustering.md, docs/prediction.md): clustering insertion
# cost, MLP inference against its Eigen floor, the memory step, and the end-to-end large-map run.
# Each prints figures and writes a JSON report; the ctest cases are quick smoke runs.
regionmem_example(bench-cluster bench_cluster.cpp)
regionmem_example(bench-predict bench_predict.cpp)
regionmem_example(bench-memory bench_memory.cpp)
regionmem_example(bench-scale bench_scale.cpp)
regionmem_example(bench-removal bench_removal.cpp)
if(REGIONMEM_SQLITE_STORE)
  regionmem_example(bench-store bench_store.cpp)
  target_link_libraries(regionmem-bench-store PRIVATE regionmem::sqlite_store)
endif()

if(NOT REGIONMEM_BUILD_TESTS)
  return()
endif()
add_test(NAME example_bench_cluster COMMAND regionmem-bench-cluster --quick)
set_tests_properties(example_bench_cluster PROPERTIES PASS_REGULAR_EXPRESSION "\"impl\": \"reference\"")
add_test(NAME example_bench_predict COMMAND regionmem-bench-predict --quick)
add_test(NAME example_bench_predict_bad_flag COMMAND regionmem-bench-predict --no-such-flag 1)
set_tests_properties(example_bench_predict_bad_flag PROPERTIES WILL_FAIL TRUE)
add_test(NAME example_bench_memory COMMAND regionmem-bench-memory --quick)
add_test(NAME example_bench_removal COMMAND regionmem-bench-removal --quick)
set_tests_properties(example_bench_removal PROPERTIES PASS_REGULAR_EXPRESSION "\"ratio_largest_over_smallest\"")
# Two passes: the second must reproduce the first's decisions (the program fails otherwise).
add_test(NAME example_bench_scale COMMAND regionmem-bench-scale --quick --repeat 2
         --report ${CMAKE_CURRENT_BINARY_DIR}/bench_scale_quick.json --plot-dir ${CMAKE_CURRENT_BINARY_DIR})
if(REGIONMEM_SQLITE_STORE)
  add_test(NAME example_bench_store COMMAND regionmem-bench-store --quick --dir ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(example_bench_store PROPERTIES PASS_REGULAR_EXPRESSION "\"verified_equal\": true")
endif()
add_test(NAME example_bench_scale_update_poses COMMAND regionmem-bench-scale --quick --policies region --update-poses)
set_tests_properties(example_bench_scale_update_poses PROPERTIES PASS_REGULAR_EXPRESSION "\"us_per_call\": [0-9]")
# The default predictor is predict::DefaultRegionPredictor; the centroid baseline stays an option.
add_test(NAME example_bench_scale_centroid_predictor COMMAND regionmem-bench-scale --quick --predictor centroid)
set_tests_properties(example_bench_scale_centroid_predictor PROPERTIES PASS_REGULAR_EXPRESSION "\"predictor\": \"centroid")
add_test(NAME example_bench_scale_bad_predictor COMMAND regionmem-bench-scale --quick --predictor mlp)
set_tests_properties(example_bench_scale_bad_predictor PROPERTIES WILL_FAIL TRUE)
add_test(NAME example_bench_scale_bad_flag COMMAND regionmem-bench-scale --no-such-flag)
add_test(NAME example_bench_scale_bad_repeat COMMAND regionmem-bench-scale --quick --repeat 0)
set_tests_properties(example_bench_scale_bad_flag example_bench_scale_bad_repeat PROPERTIES WILL_FAIL TRUE)
