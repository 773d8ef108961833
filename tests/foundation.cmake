# Foundation: graph, metrics, readers, JSON I/O.
regionmem_test(test_graph test_graph.cpp)
regionmem_test(test_metric test_metric.cpp)
regionmem_test(test_io test_io.cpp)

# A type that is not a GraphNode must be rejected with the concept's name in the error.
add_executable(compile_fail_graph_node EXCLUDE_FROM_ALL compile_fail/graph_node.cpp)
target_link_libraries(compile_fail_graph_node PRIVATE regionmem::regionmem)
add_test(NAME compile_fail_graph_node
         COMMAND ${CMAKE_COMMAND} --build ${CMAKE_BINARY_DIR} --target compile_fail_graph_node)
set_tests_properties(compile_fail_graph_node PROPERTIES
  PASS_REGULAR_EXPRESSION "GraphNode.*(not satisfied|constraints)|(not satisfied|constraints).*GraphNode")

# The umbrella header compiles without nlohmann-json being included (build-time check).
add_executable(umbrella_without_json umbrella_without_json.cpp)
target_link_libraries(umbrella_without_json PRIVATE regionmem::regionmem regionmem_warnings)
