# SPDX-License-Identifier: BSD-3-Clause
# Continual region learning (docs/continual.md): regionmem-gp-adapt (GardensPoint day -> night).
regionmem_example(gp-adapt gp_adapt.cpp)
if(REGIONMEM_BUILD_TESTS)
  set(_gp ${REGIONMEM_DATA_DIR}/gardens_point)
  add_test(NAME example_gp_adapt
           COMMAND regionmem-gp-adapt --day ${_gp}/embeddings/day_left.txt --night ${_gp}/embeddings/night_right.txt
                   --positions ${_gp}/gp_pos.csv --epochs 3 --report ${CMAKE_CURRENT_BINARY_DIR}/gp_adapt.json)
  add_test(NAME example_gp_adapt_bad_flag COMMAND regionmem-gp-adapt --no-such-flag 1)
  set_tests_properties(example_gp_adapt_bad_flag PROPERTIES WILL_FAIL TRUE)
  add_test(NAME example_gp_adapt_bad_input
           COMMAND regionmem-gp-adapt --day ${_gp}/gp_pos.csv --night ${_gp}/embeddings/night_right.txt
                   --positions ${_gp}/gp_pos.csv)
  set_tests_properties(example_gp_adapt_bad_input PROPERTIES WILL_FAIL TRUE)
  add_test(NAME example_replay_online COMMAND regionmem-replay --protocol online --policies region --no-progress
                   --report ${CMAKE_CURRENT_BINARY_DIR}/replay_online.json)
endif()
