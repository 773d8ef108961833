# SPDX-License-Identifier: BSD-3-Clause
# regionmem_example(NAME src...): an example program, built as regionmem-NAME.
function(regionmem_example name)
  add_executable(regionmem-${name} ${ARGN})
  target_link_libraries(regionmem-${name} PRIVATE regionmem::regionmem regionmem_warnings)
  target_include_directories(regionmem-${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endfunction()

# Each area adds its programs in its own fragment: examples/<area>.cmake.
file(GLOB _regionmem_example_fragments CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cmake)
list(SORT _regionmem_example_fragments)
foreach(_f IN LISTS _regionmem_example_fragments)
  include(${_f})
endforeach()
