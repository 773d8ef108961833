# SPDX-License-Identifier: BSD-3-Clause
# Reliability: kill-during-save, full-disk save, failure injection (allocations, node copies).
regionmem_test(test_reliability test_reliability.cpp)
regionmem_test(test_reliability_parts test_reliability_parts.cpp)
regionmem_test(test_reliability_session test_reliability_session.cpp)
# Hostile inputs for every reader and loader (tables of truncated, garbage, huge, NaN, ... inputs).
regionmem_test(test_hostile_inputs test_hostile_inputs.cpp)
# Strong guarantee of every shipped predictor's fit() (invalid sets, throwing callbacks, allocation failure).
regionmem_test(test_reliability_fit test_reliability_fit.cpp)
