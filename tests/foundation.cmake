# Foundation: graph, metrics, readers, JSON I/O.
regionmem_test(test_graph test_graph.cpp)
