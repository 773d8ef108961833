# SPDX-License-Identifier: BSD-3-Clause
# Working-memory manager: unit tests (Algorithm 1 by hand, RTAB-Map rules, JSON) and model-based tests.
regionmem_test(test_memory test_memory.cpp)
regionmem_test(test_memory_model test_memory_model.cpp)
# Conformance suite of the WMPart concept: the same laws over every shipped part and a host part.
regionmem_test(test_memory_parts test_memory_parts.cpp)

# A type that is not a WMPart must be rejected by WMPolicy with the concept's name in the error.
add_executable(compile_fail_wm_part EXCLUDE_FROM_ALL compile_fail/wm_part.cpp)
target_link_libraries(compile_fail_wm_part PRIVATE regionmem::regionmem)
add_test(NAME compile_fail_wm_part
         COMMAND ${CMAKE_COMMAND} --build ${CMAKE_BINARY_DIR} --target compile_fail_wm_part)
set_tests_properties(compile_fail_wm_part PROPERTIES PASS_REGULAR_EXPRESSION "must model WMPart")
