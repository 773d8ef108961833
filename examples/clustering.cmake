# Clustering programs: regionmem-cluster (picture + report of one trajectory session) and
# regionmem-bench-cluster (insertion cost against the map size).
regionmem_example(cluster cluster.cpp)
regionmem_example(bench-cluster bench_cluster.cpp)

if(REGIONMEM_BUILD_TESTS)
  add_test(NAME example_cluster
           COMMAND regionmem-cluster --trajectory ${REGIONMEM_DATA_DIR}/kitti/poses/09.txt --format kitti
                   --mode static --cardinality 30 --shape-factor 1 --radius 40
                   --json ${CMAKE_CURRENT_BINARY_DIR}/cluster_09.json --svg ${CMAKE_CURRENT_BINARY_DIR}/cluster_09.svg)
  add_test(NAME example_cluster_dynamic_openloris
           COMMAND regionmem-cluster --trajectory ${REGIONMEM_DATA_DIR}/openloris/gt_market_1.txt --format openloris
                   --session 1 --mode dynamic --radius 5
                   --json ${CMAKE_CURRENT_BINARY_DIR}/cluster_market.json --svg ${CMAKE_CURRENT_BINARY_DIR}/cluster_market.svg)
  set_tests_properties(example_cluster PROPERTIES PASS_REGULAR_EXPRESSION "160 nodes at 1 Hz")
  add_test(NAME example_cluster_bad_flag COMMAND regionmem-cluster --no-such-flag 1)
  set_tests_properties(example_cluster_bad_flag PROPERTIES WILL_FAIL TRUE)
  add_test(NAME example_bench_cluster COMMAND regionmem-bench-cluster --quick)
endif()
if(REGIONMEM_BUILD_TESTS)
  add_test(NAME example_cluster_bad_input
           COMMAND regionmem-cluster --trajectory /nonexistent --format kitti --json x.json --svg x.svg)
  set_tests_properties(example_cluster_bad_input PROPERTIES WILL_FAIL TRUE)
  set_tests_properties(example_bench_cluster PROPERTIES PASS_REGULAR_EXPRESSION "\"impl\": \"reference\"")
endif()
if(REGIONMEM_BUILD_TESTS)
  # A TUM file whose timestamps go back on line 3: exit status exactly 1, one stderr line naming it.
  set(_hostile_tum ${CMAKE_CURRENT_BINARY_DIR}/hostile_tum.txt)
  file(WRITE ${_hostile_tum} "0 1 2 0 0 0 0 1\n2 1 3 0 0 0 0 1\n1 1 4 0 0 0 0 1\n")
  add_test(NAME example_cluster_hostile_input
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:regionmem-cluster>
                   "-DARGS=--trajectory|${_hostile_tum}|--format|tum|--json|${CMAKE_CURRENT_BINARY_DIR}/hostile.json|--svg|${CMAKE_CURRENT_BINARY_DIR}/hostile.svg"
                   "-DEXPECT=^regionmem-cluster: error: .*hostile_tum.txt:3: timestamp 1.000000 does not increase"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/support/expect_error.cmake)
endif()
