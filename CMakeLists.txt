# SPDX-License-Identifier: BSD-3-Clause
cmake_minimum_required(VERSION 3.21)

file(READ "${CMAKE_CURRENT_SOURCE_DIR}/include/regionmem/version.hpp" _regionmem_version_hpp)
string(REGEX MATCH "REGIONMEM_VERSION_STRING \"([0-9]+\\.[0-9]+\\.[0-9]+)\"" _ "${_regionmem_version_hpp}")
project(regionmem VERSION ${CMAKE_MATCH_1} LANGUAGES CXX
        DESCRIPTION "Region-based working-memory management for graph SLAM (header-only)")
include(GNUInstallDirs)

option(REGIONMEM_BUILD_TESTS "Build regionmem's tests" ${PROJECT_IS_TOP_LEVEL})
option(REGIONMEM_BUILD_EXAMPLES "Build regionmem's example programs" ${PROJECT_IS_TOP_LEVEL})
option(REGIONMEM_INSTALL "Generate regionmem's install rules" ${PROJECT_IS_TOP_LEVEL})
# AUTO for the top-level project; a project that consumes regionmem (add_subdirectory, FetchContent)
# gets no bindings unless it asks for them.
if(PROJECT_IS_TOP_LEVEL)
  set(_regionmem_python_default AUTO)
else()
  set(_regionmem_python_default OFF)
endif()
set(REGIONMEM_PYTHON ${_regionmem_python_default} CACHE STRING
    "Python bindings (pybind11): ON, OFF, or AUTO = on when pybind11 and the Python headers are found")
set_property(CACHE REGIONMEM_PYTHON PROPERTY STRINGS AUTO ON OFF)
option(REGIONMEM_PACKAGE_TESTS "Test packaging with consumer projects (needs REGIONMEM_BUILD_TESTS)" ON)
set(REGIONMEM_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH
    "Evaluation data folder (KITTI, OpenLORIS, GardensPoint); tests that need it skip when absent")

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.11 REQUIRED)

add_library(regionmem INTERFACE)
add_library(regionmem::regionmem ALIAS regionmem)
target_compile_features(regionmem INTERFACE cxx_std_20)
target_include_directories(regionmem INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(regionmem INTERFACE Eigen3::Eigen nlohmann_json::nlohmann_json)
# The evaluation component (regionmem/eval/eval.hpp): same headers, its own target so that a host
# says what it uses.
add_library(regionmem_eval INTERFACE)
add_library(regionmem::eval ALIAS regionmem_eval)
set_target_properties(regionmem_eval PROPERTIES EXPORT_NAME eval)
target_link_libraries(regionmem_eval INTERFACE regionmem)

# The SQLite store (regionmem/io/sqlite_store.hpp): optional, on when SQLite is found.
find_package(SQLite3 QUIET)
set(REGIONMEM_SQLITE_STORE ${SQLite3_FOUND})
if(REGIONMEM_SQLITE_STORE)
  add_library(regionmem_sqlite_store INTERFACE)
  add_library(regionmem::sqlite_store ALIAS regionmem_sqlite_store)
  set_target_properties(regionmem_sqlite_store PROPERTIES EXPORT_NAME sqlite_store)
  target_link_libraries(regionmem_sqlite_store INTERFACE regionmem SQLite::SQLite3)
else()
  message(STATUS "regionmem: SQLite not found, regionmem::sqlite_store is off")
endif()

if(REGIONMEM_INSTALL)
  include(cmake/regionmem_install.cmake)
endif()

if(REGIONMEM_BUILD_TESTS OR REGIONMEM_BUILD_EXAMPLES)
  # Warnings for our own targets only (never exported): regionmem_warnings.
  add_library(regionmem_warnings INTERFACE)
  target_compile_options(regionmem_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion
    -Wno-sign-conversion)
endif()

if(REGIONMEM_BUILD_TESTS)
  enable_testing()
  include(cmake/regionmem_testing.cmake)
endif()

if(REGIONMEM_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()

if(NOT REGIONMEM_PYTHON STREQUAL "OFF")
  if(REGIONMEM_PYTHON STREQUAL "ON")
    set(_py_required REQUIRED)
  endif()
  find_package(Python 3.9 COMPONENTS Interpreter Development.Module ${_py_required})
  if(Python_FOUND)
    find_package(pybind11 2.10 CONFIG ${_py_required})
  endif()
  if(Python_FOUND AND pybind11_FOUND)
    message(STATUS "regionmem: Python bindings for ${Python_EXECUTABLE} (pybind11 ${pybind11_VERSION})")
    add_subdirectory(python)
  else()
    message(STATUS "regionmem: Python bindings off (pybind11 or the Python headers not found)")
  endif()
endif()

if(REGIONMEM_BUILD_TESTS)
  add_subdirectory(tests)
endif()
