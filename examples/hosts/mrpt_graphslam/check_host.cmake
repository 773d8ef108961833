# SPDX-License-Identifier: BSD-3-Clause
# Checks of regionmem-mrpt-graphslam's JSON report, run by ctest (examples/hosts/mrpt_graphslam):
#   cmake -DPROGRAM=<host> "-DARGS=a|b|c" -DOUT=<dir> -DMODE=cap -DCAP=K -P check_host.cmake
#     one run with --max-loads K: the report's max_loads is K, no step loaded more than K
#     (loads_per_step.max <= K) and some step loaded (loads_total > 0);
#   cmake -DPROGRAM=<host> "-DARGS=a|b|c" -DOUT=<dir> -DMODE=disk -P check_host.cmake
#     the same run with every scan in RAM and with --ltm-on-disk: the same closures (every pair
#     and goodness), loads, transfers and WM size, and the on-disk run loaded scans from its file.
# ARGS separates the host's arguments with '|'.
if(NOT DEFINED PROGRAM OR NOT DEFINED OUT OR NOT DEFINED MODE)
  message(FATAL_ERROR "check_host.cmake: PROGRAM, OUT and MODE are required")
endif()
string(REPLACE "|" ";" _args "${ARGS}")
file(MAKE_DIRECTORY ${OUT})

function(host_run report)
  execute_process(COMMAND ${PROGRAM} ${_args} ${ARGN} --out ${report} RESULT_VARIABLE _rc OUTPUT_QUIET
                  ERROR_VARIABLE _err)
  if(NOT _rc STREQUAL "0")
    message(FATAL_ERROR "${PROGRAM} ${_args} ${ARGN} failed (${_rc}):\n${_err}")
  endif()
endfunction()

if(MODE STREQUAL "cap")
  host_run(${OUT}/cap.json --max-loads ${CAP})
  file(READ ${OUT}/cap.json _j)
  string(JSON _cap GET "${_j}" max_loads)
  string(JSON _max GET "${_j}" loads_per_step max)
  string(JSON _total GET "${_j}" loads_total)
  if(NOT _cap EQUAL CAP)
    message(FATAL_ERROR "the report's max_loads is ${_cap}, expected ${CAP}")
  endif()
  if(_max GREATER CAP)
    message(FATAL_ERROR "a step loaded ${_max} LTM nodes, above --max-loads ${CAP}")
  endif()
  if(NOT _total GREATER 0)
    message(FATAL_ERROR "no step loaded anything (loads_total ${_total}): the cap was not exercised")
  endif()
  message(STATUS "max_loads ${_cap}: at most ${_max} loads in a step, ${_total} in all")
elseif(MODE STREQUAL "disk")
  host_run(${OUT}/ram.json)
  file(REMOVE ${OUT}/ltm.sqlite)
  host_run(${OUT}/disk.json --ltm-on-disk ${OUT}/ltm.sqlite)
  file(READ ${OUT}/ram.json _ram)
  file(READ ${OUT}/disk.json _disk)
  foreach(_key closures closures_accepted retrieved transferred max_wm loads_total)
    string(JSON _a GET "${_ram}" ${_key})
    string(JSON _b GET "${_disk}" ${_key})
    if(NOT _a STREQUAL _b)
      message(FATAL_ERROR "'${_key}' differs with the LTM on disk:\nRAM:  ${_a}\ndisk: ${_b}")
    endif()
  endforeach()
  string(JSON _loaded GET "${_disk}" ltm_on_disk scans_loaded)
  string(JSON _written GET "${_disk}" ltm_on_disk rows_written)
  string(JSON _n GET "${_disk}" closures_accepted)
  if(NOT _loaded GREATER 0 OR NOT _written GREATER 0 OR NOT _n GREATER 0)
    message(FATAL_ERROR "the on-disk LTM was not exercised: ${_written} rows written, ${_loaded} scans loaded, ${_n} closures")
  endif()
  message(STATUS "same ${_n} closures with the LTM on disk (${_written} rows written, ${_loaded} scans loaded)")
else()
  message(FATAL_ERROR "check_host.cmake: unknown MODE '${MODE}'")
endif()
