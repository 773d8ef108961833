# SPDX-License-Identifier: BSD-3-Clause
# Every test target of regionmem, listed here. Unit and property tests are Catch2 + RapidCheck
# executables sharing one compiled main (main.cpp); the example programs' smoke runs are registered
# next to the programs (examples/*/CMakeLists.txt).
find_package(Catch2 2.13 REQUIRED)
find_package(rapidcheck CONFIG REQUIRED)  # Debian's: no version file, targets without namespace

add_library(regionmem_test_main STATIC main.cpp)
target_link_libraries(regionmem_test_main PUBLIC Catch2::Catch2 rapidcheck rapidcheck_catch)
target_compile_features(regionmem_test_main PUBLIC cxx_std_20)


# The sanitizer pass (scripts/test.sh) compiles the tests whose run is short at -O0: under
# ASan + UBSan -O1 costs them 2.6x the compile time of -O0 (test_memory: 184 vs 72 s of CPU) for
# runs of well under a second. Tests marked RUNTIME_HEAVY (seconds under ASan -O1) keep the
# build type's optimisation.
option(REGIONMEM_LIGHT_TESTS_O0 "Compile the tests not marked RUNTIME_HEAVY at -O0 (the sanitizer pass)" OFF)

# regionmem_test(NAME src... [DATA path...] [RUNTIME_HEAVY]): one test executable. Without DATA it
# is one ctest case. With DATA its test cases tagged [data] form a second ctest case NAME_data, run only when
# every DATA path (relative to REGIONMEM_DATA_DIR) exists and reported as skipped otherwise; the
# first case then runs everything else (~[data]). The data folder reaches the executable as the
# REGIONMEM_DATA_DIR environment variable.
function(regionmem_test name)
  cmake_parse_arguments(PARSE_ARGV 1 arg "RUNTIME_HEAVY" "" "DATA")
  add_executable(${name} ${arg_UNPARSED_ARGUMENTS})
  if(REGIONMEM_LIGHT_TESTS_O0 AND NOT arg_RUNTIME_HEAVY)
    target_compile_options(${name} PRIVATE -O0)
  endif()
  target_link_libraries(${name} PRIVATE regionmem::eval regionmem_test_main regionmem_warnings)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  set(_env "REGIONMEM_DATA_DIR=${REGIONMEM_DATA_DIR};RC_PARAMS=seed=20261214 max_success=100")
  if(arg_DATA)
    add_test(NAME ${name} COMMAND ${name} "~[data]")
    regionmem_data_test(NAME ${name}_data DATA ${arg_DATA} COMMAND ${name} "[data]")
    set_tests_properties(${name}_data PROPERTIES ENVIRONMENT "${_env}")
  else()
    add_test(NAME ${name} COMMAND ${name})
  endif()
  set_tests_properties(${name} PROPERTIES ENVIRONMENT "${_env}")
endfunction()

# Foundation: graph, metrics, readers, JSON I/O.
regionmem_test(test_graph test_graph.cpp)
regionmem_test(test_metric test_metric.cpp)
regionmem_test(test_io test_io.cpp DATA kitti/poses openloris)

# Clustering: the scattering clusterer, its reference, JSON and SVG I/O.
regionmem_test(test_clustering test_clustering.cpp)
regionmem_test(test_clustering_io test_clustering_io.cpp DATA kitti/poses/09.txt)

# Region prediction: concepts, MLP (gradients vs finite differences and PyTorch), baselines, EMA,
# metrics, JSON, descriptor readers; continual learning.
regionmem_test(test_predict test_predict.cpp DATA gardens_point)
regionmem_test(test_predict_gradients test_predict_gradients.cpp)
target_compile_definitions(test_predict_gradients PRIVATE
  REGIONMEM_PREDICT_FIXTURE="${CMAKE_CURRENT_SOURCE_DIR}/reference/focal_mlp_fixture.json")
regionmem_test(test_predict_continual test_predict_continual.cpp RUNTIME_HEAVY)
regionmem_test(test_predict_adaptive test_predict_adaptive.cpp DATA gardens_point)
# Binary descriptors: the Hamming predictor, its JSON, the facade with packed bits.
regionmem_test(test_predict_binary test_predict_binary.cpp)

# Working-memory manager: unit tests (Algorithm 1 by hand, RTAB-Map rules, JSON) and model-based tests.
regionmem_test(test_memory test_memory.cpp)
regionmem_test(test_memory_model test_memory_model.cpp RUNTIME_HEAVY)
# Conformance suite of the WMPart concept: the same laws over every shipped part and a host part.
regionmem_test(test_memory_parts test_memory_parts.cpp RUNTIME_HEAVY)
regionmem_test(test_registry test_registry.cpp)
# The per-step LTM load budget over every shipped policy; the region order under it (no LTM scan).
regionmem_test(test_memory_budget test_memory_budget.cpp)
# A type that is not a WMPart must be rejected by WMPolicy with the concept's name in the error.
add_executable(compile_fail_wm_part EXCLUDE_FROM_ALL compile_fail/wm_part.cpp)
target_link_libraries(compile_fail_wm_part PRIVATE regionmem::regionmem)
add_test(NAME compile_fail_wm_part
         COMMAND ${CMAKE_COMMAND} --build ${CMAKE_BINARY_DIR} --target compile_fail_wm_part)
set_tests_properties(compile_fail_wm_part PROPERTIES PASS_REGULAR_EXPRESSION "must model WMPart")

# The per-keyframe facade: same decisions as the pieces by hand, misuse, save / load, adopt.
regionmem_test(test_region_memory test_region_memory.cpp)
# Removal and merging through graph, clusterer, memory and facade, against flat reference models.
regionmem_test(test_removal test_removal.cpp)
# The threading contract (concurrent const members; a shared_mutex host): also built and run under
# ThreadSanitizer by scripts/test.sh.
regionmem_test(test_threads test_threads.cpp)
find_package(Threads REQUIRED)
target_link_libraries(test_threads PRIVATE Threads::Threads)
# Asynchronous loads (pending / confirm_loaded / load_failed / timeout): also run under
# ThreadSanitizer by scripts/test.sh.
regionmem_test(test_async_loads test_async_loads.cpp)
# The MRPT host's scan descriptor (MRPT-free, so it is tested whether or not MRPT is installed).
regionmem_test(test_scan_descriptor test_scan_descriptor.cpp)
target_include_directories(test_scan_descriptor PRIVATE ${PROJECT_SOURCE_DIR}/examples/hosts/mrpt_graphslam)
# The MRPT host's picture writer: PNG encoder, raster, side-by-side figure (MRPT-free; needs zlib).
find_package(ZLIB)
if(ZLIB_FOUND)
  regionmem_test(test_map_picture test_map_picture.cpp)
  target_include_directories(test_map_picture PRIVATE ${PROJECT_SOURCE_DIR}/examples/hosts/mrpt_graphslam)
  target_link_libraries(test_map_picture PRIVATE ZLIB::ZLIB)
endif()

# Evaluation: ground-truth loop events, synthetic appearance model, replay harness, large world.
regionmem_test(test_eval_ground_truth test_eval_ground_truth.cpp DATA kitti/poses)
regionmem_test(test_eval_appearance test_eval_appearance.cpp RUNTIME_HEAVY)
regionmem_test(test_eval_replay test_eval_replay.cpp RUNTIME_HEAVY)
regionmem_test(test_eval_large_world test_eval_large_world.cpp)
regionmem_test(test_eval_lidar test_eval_lidar.cpp DATA kitti/objects/00.txt kitti/poses/00.txt RUNTIME_HEAVY)
regionmem_test(test_eval_object_replay test_eval_object_replay.cpp DATA kitti/objects/00.txt kitti/poses/00.txt RUNTIME_HEAVY)

# Reliability: kill-during-save, full-disk save, failure injection (allocations, node copies),
# hostile inputs for every reader and loader, strong guarantee of every predictor's fit().
regionmem_test(test_reliability test_reliability.cpp RUNTIME_HEAVY)
regionmem_test(test_reliability_parts test_reliability_parts.cpp RUNTIME_HEAVY)
regionmem_test(test_reliability_session test_reliability_session.cpp RUNTIME_HEAVY)
regionmem_test(test_hostile_inputs test_hostile_inputs.cpp)
regionmem_test(test_reliability_fit test_reliability_fit.cpp)
# The SQLite store: reopen = the state, failed writes, export / import, locks, damaged files,
# the SIGKILL test (30 kills; REGIONMEM_STORE_KILLS for more).
if(REGIONMEM_SQLITE_STORE)
  regionmem_test(test_store test_store.cpp RUNTIME_HEAVY)
  target_link_libraries(test_store PRIVATE regionmem::sqlite_store)
endif()

# Node types that are not GraphNodes must be rejected, and the first error must name what is
# missing (a member, or what the id / position type must be).
foreach(_case IN ITEMS "graph_node|no public member `id`" "node_pos_member|no public member `position`"
                       "node_array_position|`position` must be a fixed-size 2-D or 3-D Eigen vector"
                       "node_string_id|`id` must be an integer type")
  string(REPLACE "|" ";" _case "${_case}")
  list(GET _case 0 _name)
  list(GET _case 1 _expect)
  add_executable(compile_fail_${_name} EXCLUDE_FROM_ALL compile_fail/${_name}.cpp)
  target_link_libraries(compile_fail_${_name} PRIVATE regionmem::regionmem)
  add_test(NAME compile_fail_${_name}
           COMMAND ${CMAKE_COMMAND} --build ${CMAKE_BINARY_DIR} --target compile_fail_${_name})
  set_tests_properties(compile_fail_${_name} PROPERTIES PASS_REGULAR_EXPRESSION "error: static assertion failed: regionmem: [^\n]*${_expect}")
endforeach()

# Below C++20 the compile stops with an error that names the standard regionmem needs (pkg-config's
# flags set none).
add_executable(compile_fail_cxx17 EXCLUDE_FROM_ALL compile_fail/cxx17.cpp)
target_include_directories(compile_fail_cxx17 PRIVATE ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(compile_fail_cxx17 PRIVATE Eigen3::Eigen)
set_target_properties(compile_fail_cxx17 PROPERTIES CXX_STANDARD 17 CXX_EXTENSIONS OFF)
add_test(NAME compile_fail_cxx17 COMMAND ${CMAKE_COMMAND} --build ${CMAKE_BINARY_DIR} --target compile_fail_cxx17)
set_tests_properties(compile_fail_cxx17 PROPERTIES
                     PASS_REGULAR_EXPRESSION "error: (#error )?\"regionmem needs C\\+\\+20: compile with -std=c\\+\\+20 or later\"")

# The umbrella header compiles without nlohmann-json being included (build-time check).
add_executable(umbrella_without_json umbrella_without_json.cpp)
target_link_libraries(umbrella_without_json PRIVATE regionmem::regionmem regionmem_warnings)

# Packaging: consumer projects use regionmem via find_package on a staged install, via
# add_subdirectory and via FetchContent from a local path; each builds and runs a program.
if(REGIONMEM_PACKAGE_TESTS)
  set(_stage ${CMAKE_CURRENT_BINARY_DIR}/package/stage)
  add_test(NAME package_install
           COMMAND ${CMAKE_COMMAND} --install ${PROJECT_BINARY_DIR} --prefix ${_stage})
  set_tests_properties(package_install PROPERTIES FIXTURES_SETUP regionmem_staged)
  foreach(_mode find_package subdirectory fetchcontent)
    set(_bin ${CMAKE_CURRENT_BINARY_DIR}/package/${_mode})
    add_test(NAME package_${_mode}
             COMMAND ${CMAKE_CTEST_COMMAND} --build-and-test ${CMAKE_CURRENT_SOURCE_DIR}/package/consumer ${_bin}
                     --build-generator ${CMAKE_GENERATOR}
                     --build-options -DREGIONMEM_CONSUME=${_mode} -DREGIONMEM_SOURCE_DIR=${PROJECT_SOURCE_DIR}
                                     -DCMAKE_PREFIX_PATH=${_stage} -DCMAKE_BUILD_TYPE=Release
                                     -DCMAKE_CXX_COMPILER=${CMAKE_CXX_COMPILER}
                     --test-command ${_bin}/consumer)
    set_tests_properties(package_${_mode} PROPERTIES PASS_REGULAR_EXPRESSION "consumer: 2 nodes, distance 5.0")
  endforeach()
  set_tests_properties(package_find_package PROPERTIES FIXTURES_REQUIRED regionmem_staged)

  # pkg-config on the staged install: the .pc file finds its prefix from its own location.
  # tests/package/deb.sh makes every check itself (exit status; no output pattern).
  set(_deb_sh ${CMAKE_CURRENT_SOURCE_DIR}/package/deb.sh)
  set(_consumer ${CMAKE_CURRENT_SOURCE_DIR}/package/consumer)
  add_test(NAME package_pkgconfig COMMAND bash ${_deb_sh} pkgconfig ${_stage} ${_consumer} ${CMAKE_CXX_COMPILER})
  set_tests_properties(package_pkgconfig PROPERTIES FIXTURES_REQUIRED regionmem_staged)

  # The Debian package (cpack -G DEB), extracted into a temporary root; consumers built against it
  # with CMake and with pkg-config, each in a fresh temporary folder. Without SQLite3 on the
  # consumer's side regionmem is still found, without regionmem::sqlite_store, unless the component
  # is asked for (SQLite is hidden from the consumer's find_path / find_library by CMAKE_IGNORE_PATH).
  set(_deb_state ${CMAKE_CURRENT_BINARY_DIR}/package/deb_root.txt)
  add_test(NAME package_deb COMMAND bash ${_deb_sh} build ${PROJECT_BINARY_DIR}/CPackConfig.cmake ${_deb_state})
  set_tests_properties(package_deb PROPERTIES FIXTURES_SETUP regionmem_deb)
  add_test(NAME package_deb_clean COMMAND bash ${_deb_sh} clean ${_deb_state})
  set_tests_properties(package_deb_clean PROPERTIES FIXTURES_CLEANUP regionmem_deb)
  add_test(NAME package_deb_cmake COMMAND bash ${_deb_sh} cmake ${_deb_state} ${_consumer} ${CMAKE_CXX_COMPILER}
                                          -DREGIONMEM_EXPECT_STORE=${REGIONMEM_SQLITE_STORE})
  add_test(NAME package_deb_pkgconfig COMMAND bash ${_deb_sh} pkgconfig @${_deb_state} ${_consumer} ${CMAKE_CXX_COMPILER})
  set(_deb_consumers package_deb_cmake package_deb_pkgconfig)
  if(REGIONMEM_SQLITE_STORE)
    get_filename_component(_sqlite_inc "${SQLite3_INCLUDE_DIRS}" REALPATH)
    get_filename_component(_sqlite_lib "${SQLite3_LIBRARIES}" DIRECTORY)
    set(_hide_sqlite "-DCMAKE_IGNORE_PATH=${_sqlite_inc}\\;${_sqlite_lib}")
    add_test(NAME package_deb_cmake_without_sqlite
             COMMAND bash ${_deb_sh} cmake ${_deb_state} ${_consumer} ${CMAKE_CXX_COMPILER} --configure-only
                     ${_hide_sqlite} -DREGIONMEM_EXPECT_STORE=OFF)
    add_test(NAME package_deb_cmake_store_required_without_sqlite
             COMMAND bash ${_deb_sh} cmake-fail ${_deb_state} ${_consumer} ${CMAKE_CXX_COMPILER}
                     "Could NOT find SQLite3"
                     ${_hide_sqlite} -DREGIONMEM_COMPONENTS=sqlite_store)
    list(APPEND _deb_consumers package_deb_cmake_without_sqlite package_deb_cmake_store_required_without_sqlite)
  endif()
  set_tests_properties(${_deb_consumers} PROPERTIES FIXTURES_REQUIRED regionmem_deb)

  # docs/getting-started.md, run block by block: the .deb and cmake --install from a copy of the
  # sources, the page's program built with CMake and with pkg-config against the extracted package.
  add_test(NAME package_getting_started
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/package/getting_started.sh ${PROJECT_SOURCE_DIR}
                   ${PROJECT_SOURCE_DIR}/docs/getting-started.md)
endif()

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

# Every public header compiles on its own: one generated translation unit per header.
option(REGIONMEM_HEADER_CHECK "Compile every public header on its own" ON)
if(REGIONMEM_HEADER_CHECK)
file(GLOB_RECURSE _regionmem_headers CONFIGURE_DEPENDS RELATIVE ${PROJECT_SOURCE_DIR}/include
     ${PROJECT_SOURCE_DIR}/include/regionmem/*.hpp)
if(NOT REGIONMEM_SQLITE_STORE)
  list(REMOVE_ITEM _regionmem_headers regionmem/io/sqlite_store.hpp regionmem/io/sqlite/db.hpp)
endif()
set(_selfcontained_sources "")
foreach(_h IN LISTS _regionmem_headers)
  string(MAKE_C_IDENTIFIER "${_h}" _id)
  set(_tu ${CMAKE_CURRENT_BINARY_DIR}/selfcontained/${_id}.cpp)
  file(CONFIGURE OUTPUT ${_tu} CONTENT "#include <${_h}>\n#include <${_h}>\nint ${_id}_probe() { return 0; }\n")
  list(APPEND _selfcontained_sources ${_tu})
endforeach()
add_library(regionmem_header_selfcontained OBJECT ${_selfcontained_sources})
target_link_libraries(regionmem_header_selfcontained PRIVATE regionmem::regionmem regionmem_warnings)
if(REGIONMEM_SQLITE_STORE)
  target_link_libraries(regionmem_header_selfcontained PRIVATE regionmem::sqlite_store)
endif()
endif()
