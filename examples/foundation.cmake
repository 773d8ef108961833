regionmem_example(trajectory trajectory.cpp)
if(REGIONMEM_BUILD_TESTS)
  add_test(NAME example_trajectory_synthetic
           COMMAND regionmem-trajectory --json ${CMAKE_CURRENT_BINARY_DIR}/town.json --svg ${CMAKE_CURRENT_BINARY_DIR}/town.svg)
  add_test(NAME example_trajectory_kitti
           COMMAND regionmem-trajectory --trajectory ${REGIONMEM_DATA_DIR}/kitti/poses/00.txt --format kitti
                   --json ${CMAKE_CURRENT_BINARY_DIR}/kitti00.json --svg ${CMAKE_CURRENT_BINARY_DIR}/kitti00.svg)
  set_tests_properties(example_trajectory_kitti PROPERTIES PASS_REGULAR_EXPRESSION "455 nodes")
  add_test(NAME example_trajectory_bad_input COMMAND regionmem-trajectory --trajectory /nonexistent --format kitti)
  set_tests_properties(example_trajectory_bad_input PROPERTIES WILL_FAIL TRUE)
  add_test(NAME example_trajectory_bad_flag COMMAND regionmem-trajectory --frobnicate)
  set_tests_properties(example_trajectory_bad_flag PROPERTIES WILL_FAIL TRUE)
endif()
regionmem_example(readme-usage readme_usage.cpp)
if(REGIONMEM_BUILD_TESTS)
  add_test(NAME example_readme_usage COMMAND regionmem-readme-usage)
  set_tests_properties(example_readme_usage PROPERTIES PASS_REGULAR_EXPRESSION "readme usage: 200 nodes")
endif()
if(REGIONMEM_BUILD_TESTS)
  # A malformed trajectory (NaN on line 2): exit status exactly 1 and one stderr line naming it.
  set(_hostile_kitti ${CMAKE_CURRENT_BINARY_DIR}/hostile_kitti.txt)
  file(WRITE ${_hostile_kitti} "1 0 0 5 0 1 0 0 0 0 1 3\n1 0 0 nan 0 1 0 0 0 0 1 3\n")
  add_test(NAME example_trajectory_hostile_input
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:regionmem-trajectory>
                   "-DARGS=--trajectory|${_hostile_kitti}|--format|kitti"
                   "-DEXPECT=^regionmem-trajectory: error: .*hostile_kitti.txt:2: translation 'nan' is not finite$"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/support/expect_error.cmake)
endif()
