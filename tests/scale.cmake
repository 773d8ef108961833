# SPDX-License-Identifier: BSD-3-Clause
# Large maps (issue #7): the streamed large-world generator and its on-line ground truth.
regionmem_test(test_eval_large_world test_eval_large_world.cpp)
