# SPDX-License-Identifier: BSD-3-Clause
# Runs a program that must refuse its input: exit status exactly 1 (not 0, not a usage error 2,
# not a signal or a sanitizer abort), and exactly one line on stderr matching EXPECT.
# Usage (from add_test): cmake -DPROGRAM=<exe> "-DARGS=a|b|c" "-DEXPECT=<regex>" -P expect_error.cmake
# ARGS separates the program's arguments with '|'.
if(NOT DEFINED PROGRAM OR NOT DEFINED EXPECT)
  message(FATAL_ERROR "expect_error.cmake: PROGRAM and EXPECT are required")
endif()
string(REPLACE "|" ";" _args "${ARGS}")
execute_process(COMMAND ${PROGRAM} ${_args} RESULT_VARIABLE _rc OUTPUT_VARIABLE _out ERROR_VARIABLE _err)
if(NOT _rc STREQUAL "1")
  message(FATAL_ERROR "expected exit status 1, got '${_rc}'; stderr:\n${_err}")
endif()
string(REGEX REPLACE "\n$" "" _line "${_err}")
if(_line STREQUAL "" OR _line MATCHES "\n")
  message(FATAL_ERROR "expected exactly one line on stderr, got:\n${_err}")
endif()
if(NOT _line MATCHES "${EXPECT}")
  message(FATAL_ERROR "stderr line does not match '${EXPECT}':\n${_line}")
endif()
message(STATUS "exit status 1, stderr: ${_line}")
