# SPDX-License-Identifier: BSD-3-Clause
# Working-memory manager: unit tests (Algorithm 1 by hand, RTAB-Map rules, JSON) and model-based tests.
regionmem_test(test_memory test_memory.cpp)
regionmem_test(test_memory_model test_memory_model.cpp)
