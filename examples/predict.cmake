# Region prediction programs: regionmem-region-accuracy (GardensPoint top-k table),
# regionmem-bench-predict (MLP inference vs the Eigen floor, training time) and
# regionmem-wrap-own-network (how a host plugs its own network in).
regionmem_example(bench-predict bench_predict.cpp)

if(REGIONMEM_BUILD_TESTS)
  add_test(NAME example_bench_predict COMMAND regionmem-bench-predict --quick)
  add_test(NAME example_bench_predict_bad_flag COMMAND regionmem-bench-predict --no-such-flag 1)
  set_tests_properties(example_bench_predict_bad_flag PROPERTIES WILL_FAIL TRUE)
endif()
