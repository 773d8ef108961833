# SPDX-License-Identifier: BSD-3-Clause
# regionmem_data_test(NAME name DATA path... COMMAND program args...): a ctest case that needs the
# evaluation data. It runs when every DATA path (relative to REGIONMEM_DATA_DIR) exists and is
# reported as skipped otherwise (tests/support/if_data.sh exits 77). PROGRAM may be a target name.
# Other test properties can be set on NAME as usual.
function(regionmem_data_test)
  cmake_parse_arguments(PARSE_ARGV 0 arg "" "NAME" "DATA;COMMAND")
  if(NOT arg_NAME OR NOT arg_DATA OR NOT arg_COMMAND)
    message(FATAL_ERROR "regionmem_data_test: NAME, DATA and COMMAND are required")
  endif()
  list(POP_FRONT arg_COMMAND _program)
  if(TARGET ${_program})
    set(_program $<TARGET_FILE:${_program}>)
  endif()
  set(_paths "")
  foreach(_d IN LISTS arg_DATA)
    list(APPEND _paths ${REGIONMEM_DATA_DIR}/${_d})
  endforeach()
  add_test(NAME ${arg_NAME}
           COMMAND sh ${PROJECT_SOURCE_DIR}/tests/support/if_data.sh ${_paths} -- ${_program} ${arg_COMMAND})
  set_tests_properties(${arg_NAME} PROPERTIES SKIP_RETURN_CODE 77)
endfunction()
