# Region prediction programs: regionmem-region-accuracy (GardensPoint top-k table),
# regionmem-bench-predict (MLP inference vs the Eigen floor, training time) and
# regionmem-wrap-own-network (how a host plugs its own network in).
regionmem_example(bench-predict bench_predict.cpp)

if(REGIONMEM_BUILD_TESTS)
  add_test(NAME example_bench_predict COMMAND regionmem-bench-predict --quick)
  add_test(NAME example_bench_predict_bad_flag COMMAND regionmem-bench-predict --no-such-flag 1)
  set_tests_properties(example_bench_predict_bad_flag PROPERTIES WILL_FAIL TRUE)
endif()

regionmem_example(region-accuracy region_accuracy.cpp)
if(REGIONMEM_BUILD_TESTS)
  set(_gp ${REGIONMEM_DATA_DIR}/gardens_point)
  # Smoke runs: a small head for a few epochs, and a baseline (the table's runs are in docs/prediction.md).
  add_test(NAME example_region_accuracy_mlp
           COMMAND regionmem-region-accuracy --train-descriptors ${_gp}/embeddings/day_left.txt
                   --train-positions ${_gp}/gp_pos.csv --test-descriptors ${_gp}/embeddings/day_right.txt
                   --model mlp --hidden 32 --epochs 5 --cardinality 20 --radius 0.25
                   --save-model ${CMAKE_CURRENT_BINARY_DIR}/gp_mlp.json
                   --report ${CMAKE_CURRENT_BINARY_DIR}/gp_accuracy_mlp.json)
  add_test(NAME example_region_accuracy_knn
           COMMAND regionmem-region-accuracy --train-descriptors ${_gp}/embeddings/day_left.txt
                   --train-positions ${_gp}/gp_pos.csv --test-descriptors ${_gp}/embeddings/night_right.txt
                   --test-positions ${_gp}/gp_pos.csv --model knn --no-ema
                   --report ${CMAKE_CURRENT_BINARY_DIR}/gp_accuracy_knn.json)
  add_test(NAME example_region_accuracy_bad_flag COMMAND regionmem-region-accuracy --no-such-flag 1)
  set_tests_properties(example_region_accuracy_bad_flag PROPERTIES WILL_FAIL TRUE)
  add_test(NAME example_region_accuracy_bad_input
           COMMAND regionmem-region-accuracy --train-descriptors ${_gp}/gp_pos.csv
                   --train-positions ${_gp}/gp_pos.csv --test-descriptors ${_gp}/gp_pos.csv
                   --report ${CMAKE_CURRENT_BINARY_DIR}/bad.json)
  set_tests_properties(example_region_accuracy_bad_input PROPERTIES WILL_FAIL TRUE)
endif()

regionmem_example(wrap-own-network wrap_own_network.cpp)
if(REGIONMEM_BUILD_TESTS)
  add_test(NAME example_wrap_own_network COMMAND regionmem-wrap-own-network)
endif()
if(REGIONMEM_BUILD_TESTS)
  # Descriptors with a value beyond float on line 2 and with a short line 3; positions beyond 1e9 m.
  set(_hostile_desc ${CMAKE_CURRENT_BINARY_DIR}/hostile_descriptors.txt)
  set(_hostile_short ${CMAKE_CURRENT_BINARY_DIR}/hostile_short.txt)
  set(_hostile_pos ${CMAKE_CURRENT_BINARY_DIR}/hostile_positions.csv)
  set(_ok_pos ${CMAKE_CURRENT_BINARY_DIR}/ok_positions.csv)
  set(_ok_desc ${CMAKE_CURRENT_BINARY_DIR}/ok_descriptors.txt)
  file(WRITE ${_hostile_desc} "a 1 2 3\nb 1 1e39 3\nc 0 0 1\n")
  file(WRITE ${_hostile_short} "a 1 2 3\nb 1 2 3\nc 0 1\n")
  file(WRITE ${_hostile_pos} "0,0\n1,1e300\n2,2\n")
  file(WRITE ${_ok_pos} "0,0\n1,1\n2,2\n")
  file(WRITE ${_ok_desc} "a 1 2 3\nb 1 2 3\nc 0 0 1\n")
  add_test(NAME example_region_accuracy_hostile_input
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:regionmem-region-accuracy>
                   "-DARGS=--train-descriptors|${_hostile_desc}|--train-positions|${_ok_pos}|--test-descriptors|${_hostile_desc}|--report|${CMAKE_CURRENT_BINARY_DIR}/hostile.json"
                   "-DEXPECT=^regionmem-region-accuracy: .*hostile_descriptors.txt:2: value 2 '1e39' overflows float$"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/support/expect_error.cmake)
  add_test(NAME example_region_accuracy_hostile_dimension
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:regionmem-region-accuracy>
                   "-DARGS=--train-descriptors|${_hostile_short}|--train-positions|${_ok_pos}|--test-descriptors|${_hostile_short}|--report|${CMAKE_CURRENT_BINARY_DIR}/hostile.json"
                   "-DEXPECT=^regionmem-region-accuracy: .*hostile_short.txt:3: descriptor has 2 numbers, expected 3$"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/support/expect_error.cmake)
  add_test(NAME example_region_accuracy_hostile_positions
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:regionmem-region-accuracy>
                   "-DARGS=--train-descriptors|${_ok_desc}|--train-positions|${_hostile_pos}|--test-descriptors|${_ok_desc}|--report|${CMAKE_CURRENT_BINARY_DIR}/hostile.json"
                   "-DEXPECT=^regionmem-region-accuracy: .*hostile_positions.csv:2: y '1e300' is out of range"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/support/expect_error.cmake)
endif()
