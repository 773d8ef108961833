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
