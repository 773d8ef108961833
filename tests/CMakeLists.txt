# SPDX-License-Identifier: BSD-3-Clause
find_package(Catch2 2.13 REQUIRED)
find_package(rapidcheck CONFIG REQUIRED)  # Debian's: no version file, targets without namespace

add_library(regionmem_test_main STATIC main.cpp)
target_link_libraries(regionmem_test_main PUBLIC Catch2::Catch2 rapidcheck rapidcheck_catch)
target_compile_features(regionmem_test_main PUBLIC cxx_std_20)

# regionmem_test(NAME src...): one test executable, registered as one ctest case. The data folder
# reaches it as the REGIONMEM_DATA_DIR environment variable.
function(regionmem_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE regionmem::regionmem regionmem_test_main regionmem_warnings)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES ENVIRONMENT
    "REGIONMEM_DATA_DIR=${REGIONMEM_DATA_DIR};RC_PARAMS=seed=20261214 max_success=100")
endfunction()

# Each area of the library adds its tests in its own fragment: tests/<area>.cmake.
file(GLOB _regionmem_test_fragments CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cmake)
list(SORT _regionmem_test_fragments)
foreach(_f IN LISTS _regionmem_test_fragments)
  include(${_f})
endforeach()

# Every public header compiles on its own: one generated translation unit per header.
option(REGIONMEM_HEADER_CHECK "Compile every public header on its own" ON)
option(REGIONMEM_SANITIZED "The build is instrumented with sanitizers (tests may scale down)" OFF)
if(REGIONMEM_HEADER_CHECK)
file(GLOB_RECURSE _regionmem_headers CONFIGURE_DEPENDS RELATIVE ${PROJECT_SOURCE_DIR}/include
     ${PROJECT_SOURCE_DIR}/include/regionmem/*.hpp)
set(_selfcontained_sources "")
foreach(_h IN LISTS _regionmem_headers)
  string(MAKE_C_IDENTIFIER "${_h}" _id)
  set(_tu ${CMAKE_CURRENT_BINARY_DIR}/selfcontained/${_id}.cpp)
  file(CONFIGURE OUTPUT ${_tu} CONTENT "#include <${_h}>\n#include <${_h}>\nint ${_id}_probe() { return 0; }\n")
  list(APPEND _selfcontained_sources ${_tu})
endforeach()
add_library(regionmem_header_selfcontained OBJECT ${_selfcontained_sources})
target_link_libraries(regionmem_header_selfcontained PRIVATE regionmem::regionmem regionmem_warnings)
endif()
