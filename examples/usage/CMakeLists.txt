# SPDX-License-Identifier: BSD-3-Clause
# Usage examples: the README's loop, a toy SLAM host (docs/integration.md), a host's own network
# as a RegionPredictor (docs/concepts.md).
regionmem_example(readme-usage readme_usage.cpp)
regionmem_example(toy-host toy_host.cpp)
regionmem_example(wrap-own-network wrap_own_network.cpp)

if(REGIONMEM_BUILD_TESTS)
  add_test(NAME example_readme_usage COMMAND regionmem-readme-usage)
  set_tests_properties(example_readme_usage PROPERTIES PASS_REGULAR_EXPRESSION "readme usage: 200 nodes")
  add_test(NAME example_toy_host COMMAND regionmem-toy-host --seed 3
           --state ${CMAKE_CURRENT_BINARY_DIR}/toy_host_state.json)
  add_test(NAME example_toy_host_bad_flag COMMAND regionmem-toy-host --bogus 1)
  set_tests_properties(example_toy_host_bad_flag PROPERTIES WILL_FAIL TRUE)
  add_test(NAME example_wrap_own_network COMMAND regionmem-wrap-own-network)
endif()
