# SPDX-License-Identifier: BSD-3-Clause
# Usage examples: the README's loop, a toy SLAM host (docs/integration.md), the threading pattern
# of a real host (docs/integration.md, "Threads"), a host's own network as a RegionPredictor
# (docs/concepts.md).
regionmem_example(readme-usage readme_usage.cpp)
regionmem_example(toy-host toy_host.cpp)
regionmem_example(wrap-own-network wrap_own_network.cpp)
regionmem_example(threaded-host threaded_host.cpp)
find_package(Threads REQUIRED)
target_link_libraries(regionmem-threaded-host PRIVATE Threads::Threads)

if(REGIONMEM_BUILD_TESTS)
  add_test(NAME example_readme_usage COMMAND regionmem-readme-usage)
  set_tests_properties(example_readme_usage PROPERTIES PASS_REGULAR_EXPRESSION "readme usage: 200 nodes")
  add_test(NAME example_toy_host COMMAND regionmem-toy-host --seed 3
           --state ${CMAKE_CURRENT_BINARY_DIR}/toy_host_state.json)
  add_test(NAME example_toy_host_bad_flag COMMAND regionmem-toy-host --bogus 1)
  set_tests_properties(example_toy_host_bad_flag PROPERTIES WILL_FAIL TRUE)
  add_test(NAME example_wrap_own_network COMMAND regionmem-wrap-own-network)
  # The threaded pattern decides exactly as the single-threaded run (10^4 keyframes, asynchronous
  # loads taking 20 µs per node so that the loader really overlaps the next keyframe's
  # add_keyframe; every 7th node's load fails and goes back to LTM).
  add_test(NAME example_threaded_host COMMAND regionmem-threaded-host --keyframes 10000 --load-us 20 --fail-every 7 --compare)
  # The same under ThreadSanitizer (scripts/test.sh builds it with -fsanitize=thread): no sleeps,
  # so the threads interleave as fast as they can.
  add_test(NAME example_threaded_host_tsan COMMAND regionmem-threaded-host --keyframes 10000 --fail-every 7 --compare)
  # A usage error (exit status 2, the message and the usage text).
  add_test(NAME example_threaded_host_bad_flag COMMAND regionmem-threaded-host --compare --single-threaded)
  set_tests_properties(example_threaded_host_bad_flag PROPERTIES PASS_REGULAR_EXPRESSION "--compare runs both modes")
endif()
