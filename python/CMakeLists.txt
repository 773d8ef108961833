# SPDX-License-Identifier: BSD-3-Clause
# regionmem's Python bindings (REGIONMEM_PYTHON): the extension `regionmem._regionmem` (one
# translation unit per topic, compiled in parallel; src/bindings.hpp lists them; src/regionmem_py.cpp
# assembles the module) and the package `regionmem` (regionmem/__init__.py).
# In the build tree the package is assembled in ${CMAKE_BINARY_DIR}/python: put that folder on
# PYTHONPATH. `cmake --install` copies it into ${REGIONMEM_PYTHON_INSTALL_DIR} (relative to the
# install prefix; default lib/pythonX.Y/dist-packages on Debian, site-packages elsewhere).
set(REGIONMEM_PYTHON_PACKAGE_DIR ${CMAKE_BINARY_DIR}/python/regionmem)

# NO_EXTRAS: no LTO (its serial link cost minutes on the CI machine) and no strip.
pybind11_add_module(_regionmem MODULE NO_EXTRAS src/regionmem_py.cpp src/graph_py.cpp src/predictors_py.cpp
                    src/data_py.cpp src/region_memory_py.cpp src/replay_py.cpp src/replay_more_py.cpp)
target_link_libraries(_regionmem PRIVATE regionmem::regionmem)
if(TARGET regionmem_warnings)
  target_link_libraries(_regionmem PRIVATE regionmem_warnings)
endif()
set_target_properties(_regionmem PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${REGIONMEM_PYTHON_PACKAGE_DIR})

set(_py_files __init__.py __init__.pyi _regionmem.pyi py.typed)
foreach(_f IN LISTS _py_files)
  configure_file(regionmem/${_f} ${REGIONMEM_PYTHON_PACKAGE_DIR}/${_f} COPYONLY)
endforeach()

if(REGIONMEM_INSTALL)
  if(Python_SITEARCH MATCHES "dist-packages")
    set(_site dist-packages)
  else()
    set(_site site-packages)
  endif()
  set(REGIONMEM_PYTHON_INSTALL_DIR "${CMAKE_INSTALL_LIBDIR}/python${Python_VERSION_MAJOR}.${Python_VERSION_MINOR}/${_site}"
      CACHE STRING "Where cmake --install puts the regionmem Python package (relative to the prefix)")
  install(TARGETS _regionmem LIBRARY DESTINATION ${REGIONMEM_PYTHON_INSTALL_DIR}/regionmem)
  list(TRANSFORM _py_files PREPEND regionmem/)
  install(FILES ${_py_files} DESTINATION ${REGIONMEM_PYTHON_INSTALL_DIR}/regionmem)
endif()

if(REGIONMEM_BUILD_TESTS)
  # pytest: the cases marked `data` need REGIONMEM_DATA_DIR and form their own ctest case.
  set(_env "PYTHONPATH=${CMAKE_BINARY_DIR}/python;REGIONMEM_DATA_DIR=${REGIONMEM_DATA_DIR};PYTHONDONTWRITEBYTECODE=1")
  # A session file written by a C++ program (the toy host) must load in Python (test_session.py).
  if(TARGET regionmem-toy-host)
    list(APPEND _env "REGIONMEM_TOY_HOST=$<TARGET_FILE:regionmem-toy-host>")
  endif()
  add_test(NAME python_pytest
           COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider -m "not data" ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(python_pytest PROPERTIES ENVIRONMENT "${_env}")
  # The stubs (regionmem/_regionmem.pyi) against the built module: mypy's stubtest (Debian
  # python3-mypy), with the differences pybind11 makes listed in stubtest_allowlist.txt.
  add_test(NAME python_stubtest
           COMMAND ${Python_EXECUTABLE} -m mypy.stubtest regionmem._regionmem
                   --allowlist ${CMAKE_CURRENT_SOURCE_DIR}/stubtest_allowlist.txt)
  set_tests_properties(python_stubtest PROPERTIES ENVIRONMENT "${_env}")
  regionmem_data_test(NAME python_pytest_data DATA kitti/poses/00.txt kitti/objects/00.txt gardens_point
                      COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider -m data ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(python_pytest_data PROPERTIES ENVIRONMENT "${_env}")
endif()
