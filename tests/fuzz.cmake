# SPDX-License-Identifier: BSD-3-Clause
# libFuzzer targets (tests/fuzz/). Only with -DREGIONMEM_FUZZ=ON and clang: scripts/fuzz.sh
# configures build-fuzz that way, builds every target listed in fuzz_targets.txt and runs each.
option(REGIONMEM_FUZZ "Build the libFuzzer targets (needs clang with compiler-rt)" OFF)
if(REGIONMEM_FUZZ)
  set(REGIONMEM_FUZZ_FLAGS -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all
      -fno-omit-frame-pointer)
  set(_regionmem_fuzz_list "")
  # regionmem_fuzz(NAME SOURCE DICT [definitions...]): target NAME fuzzed with the libFuzzer
  # dictionary tests/fuzz/DICT; its seed corpus is tests/fuzz/corpus/NAME, its crash regressions
  # tests/fuzz/regressions/NAME.
  add_custom_target(regionmem_fuzz_all)
  macro(regionmem_fuzz name src dict)
    add_executable(${name} ${src})
    set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
    add_dependencies(regionmem_fuzz_all ${name})
    target_link_libraries(${name} PRIVATE regionmem::regionmem regionmem_warnings)
    target_compile_options(${name} PRIVATE ${REGIONMEM_FUZZ_FLAGS})
    target_link_options(${name} PRIVATE ${REGIONMEM_FUZZ_FLAGS})
    target_compile_definitions(${name} PRIVATE ${ARGN})
    string(APPEND _regionmem_fuzz_list "${name} ${dict}\n")
  endmacro()

  # The three trajectory readers share one compiled driver; a one-line source names the format.
  add_library(regionmem_fuzz_trajectory OBJECT fuzz/fuzz_trajectory.cpp)
  target_link_libraries(regionmem_fuzz_trajectory PRIVATE regionmem::regionmem regionmem_warnings)
  target_compile_options(regionmem_fuzz_trajectory PRIVATE ${REGIONMEM_FUZZ_FLAGS})
  foreach(_fmt kitti tum openloris)
    set(_src ${CMAKE_CURRENT_BINARY_DIR}/fuzz_format_${_fmt}.cpp)
    file(CONFIGURE OUTPUT ${_src} CONTENT "const char* regionmem_fuzz_format() { return \"${_fmt}\"; }\n")
    regionmem_fuzz(fuzz_${_fmt} ${_src} trajectory.dict)
    target_sources(fuzz_${_fmt} PRIVATE $<TARGET_OBJECTS:regionmem_fuzz_trajectory>)
  endforeach()
  regionmem_fuzz(fuzz_graph_json fuzz/fuzz_graph_json.cpp json.dict)
  regionmem_fuzz(fuzz_state_json fuzz/fuzz_state_json.cpp json.dict)
  regionmem_fuzz(fuzz_predict_json fuzz/fuzz_predict_json.cpp json.dict)
  regionmem_fuzz(fuzz_session_json fuzz/fuzz_session_json.cpp json.dict)
  regionmem_fuzz(fuzz_descriptors fuzz/fuzz_descriptors.cpp trajectory.dict)

  file(WRITE ${CMAKE_BINARY_DIR}/fuzz_targets.txt "${_regionmem_fuzz_list}")
endif()
