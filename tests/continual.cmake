# SPDX-License-Identifier: BSD-3-Clause
regionmem_test(test_predict_continual test_predict_continual.cpp)
