# Evaluation: the replay of real or synthetic trajectories (docs/evaluation.md).
regionmem_example(replay replay.cpp)
if(REGIONMEM_BUILD_TESTS)
  add_test(NAME example_replay_town COMMAND regionmem-replay --no-progress --training-views 1 --epochs 10
           --report ${CMAKE_CURRENT_BINARY_DIR}/replay_town.json --svg ${CMAKE_CURRENT_BINARY_DIR}/replay_town.svg)
  set_tests_properties(example_replay_town PROPERTIES FIXTURES_SETUP replay_town
                       PASS_REGULAR_EXPRESSION "region +[0-9]+/[0-9]+")
  add_test(NAME example_replay_town_report COMMAND ${CMAKE_COMMAND} -E cat ${CMAKE_CURRENT_BINARY_DIR}/replay_town.json)
  set_tests_properties(example_replay_town_report PROPERTIES FIXTURES_REQUIRED replay_town
                       PASS_REGULAR_EXPRESSION "\"schema\": \"regionmem.replay/1\"")
  add_test(NAME example_replay_appearance_profile COMMAND regionmem-replay --appearance-profile)
  set_tests_properties(example_replay_appearance_profile PROPERTIES
                       PASS_REGULAR_EXPRESSION "regionmem.appearance_profile/1")
  add_test(NAME example_replay_kitti_sessions_error COMMAND regionmem-replay --protocol sessions
           --trajectory ${REGIONMEM_DATA_DIR}/kitti/poses/00.txt --format kitti)
  set_tests_properties(example_replay_kitti_sessions_error PROPERTIES WILL_FAIL TRUE)
  add_test(NAME example_replay_bad_flag COMMAND regionmem-replay --no-such-flag)
  set_tests_properties(example_replay_bad_flag PROPERTIES WILL_FAIL TRUE)
endif()
