# SPDX-License-Identifier: BSD-3-Clause
# Install rules (REGIONMEM_INSTALL), all in the install component `Development`: the headers, the
# CMake package (share/cmake/regionmem), the pkg-config files (share/pkgconfig) and the licence.
# Everything is architecture-independent (a header-only library, ARCH_INDEPENDENT version file), so
# it goes under the data folder, as Debian's eigen3.pc and nlohmann_json.pc do: one install serves
# every architecture and the .deb is `Architecture: all`.
#
# CMake package components: `eval` (always; same headers) and `sqlite_store` (when SQLite was found
# here). The store's target has its own export file, loaded by the config only when SQLite3 is found
# on the consumer's side: a consumer without libsqlite3-dev still finds regionmem, and only
# `find_package(regionmem COMPONENTS sqlite_store)` requires SQLite3.
#
# pkg-config: `regionmem` (core + eval: include folder, Eigen, nlohmann-json) and, with the store,
# `regionmem-sqlite-store` (adds sqlite3's flags). The files are relocatable: the prefix is computed
# from ${pcfiledir}, so a staged install or an extracted .deb works where it lies. They set no
# -std flag: exported flags must not force a standard on the consumer (a later -std=c++20 would
# downgrade a C++23 project); the consumer compiles with -std=c++20 or later, and
# regionmem/version.hpp stops a pre-C++20 compile with an error that says so.
include(CMakePackageConfigHelpers)
set(_regionmem_component Development)
set(_cfgdir ${CMAKE_INSTALL_DATADIR}/cmake/regionmem)
set(_pcdir ${CMAKE_INSTALL_DATADIR}/pkgconfig)

install(TARGETS regionmem regionmem_eval EXPORT regionmemTargets COMPONENT ${_regionmem_component})
install(EXPORT regionmemTargets NAMESPACE regionmem:: DESTINATION ${_cfgdir}
        COMPONENT ${_regionmem_component})
if(REGIONMEM_SQLITE_STORE)
  install(TARGETS regionmem_sqlite_store EXPORT regionmemSqliteStoreTargets
          COMPONENT ${_regionmem_component})
  install(EXPORT regionmemSqliteStoreTargets NAMESPACE regionmem:: DESTINATION ${_cfgdir}
          COMPONENT ${_regionmem_component})
endif()
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT ${_regionmem_component})
configure_package_config_file(cmake/regionmemConfig.cmake.in
  ${PROJECT_BINARY_DIR}/regionmemConfig.cmake INSTALL_DESTINATION ${_cfgdir})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/regionmemConfigVersion.cmake
  COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
install(FILES ${PROJECT_BINARY_DIR}/regionmemConfig.cmake
              ${PROJECT_BINARY_DIR}/regionmemConfigVersion.cmake DESTINATION ${_cfgdir}
        COMPONENT ${_regionmem_component})
install(FILES LICENSE DESTINATION ${CMAKE_INSTALL_DATADIR}/doc/regionmem COMPONENT ${_regionmem_component})

# pkg-config: prefix relative to the .pc file when both folders are relative to the prefix (the
# usual case); absolute folders give a file that names them as they are.
if(IS_ABSOLUTE "${_pcdir}" OR IS_ABSOLUTE "${CMAKE_INSTALL_INCLUDEDIR}")
  set(REGIONMEM_PC_PREFIX "${CMAKE_INSTALL_PREFIX}")
  set(REGIONMEM_PC_INCLUDEDIR "${CMAKE_INSTALL_FULL_INCLUDEDIR}")
else()
  file(RELATIVE_PATH _up "/prefix/${_pcdir}" "/prefix")
  string(REGEX REPLACE "/$" "" _up "${_up}")
  set(REGIONMEM_PC_PREFIX "\${pcfiledir}/${_up}")
  set(REGIONMEM_PC_INCLUDEDIR "\${prefix}/${CMAKE_INSTALL_INCLUDEDIR}")
endif()
configure_file(cmake/regionmem.pc.in ${PROJECT_BINARY_DIR}/pkgconfig/regionmem.pc @ONLY)
set(_pcfiles ${PROJECT_BINARY_DIR}/pkgconfig/regionmem.pc)
if(REGIONMEM_SQLITE_STORE)
  configure_file(cmake/regionmem-sqlite-store.pc.in ${PROJECT_BINARY_DIR}/pkgconfig/regionmem-sqlite-store.pc @ONLY)
  list(APPEND _pcfiles ${PROJECT_BINARY_DIR}/pkgconfig/regionmem-sqlite-store.pc)
endif()
install(FILES ${_pcfiles} DESTINATION ${_pcdir} COMPONENT ${_regionmem_component})

# The Debian package libregionmem-dev (cpack -G DEB, or the `package` target): the Development
# component and the Debian copyright file (never the Python module), installed under /usr. Only
# for the top-level project: a project that vendors regionmem keeps its own CPack settings.
if(PROJECT_IS_TOP_LEVEL)
  # cpack (and the install target) do not build `all` first: the package holds no compiled file, so
  # `cpack -G DEB` in a configured build folder takes seconds, tests and examples left unbuilt.
  # `cmake --install` never builds either; build before installing the Python module.
  if(NOT DEFINED CMAKE_SKIP_INSTALL_ALL_DEPENDENCY)
    set(CMAKE_SKIP_INSTALL_ALL_DEPENDENCY ON)
  endif()
  set(REGIONMEM_PACKAGE_MAINTAINER "the regionmem authors <maintainers@users.noreply.regionmem.example>"
      CACHE STRING "Maintainer field of the Debian package")
  set(CPACK_GENERATOR DEB)
  set(CPACK_PACKAGE_NAME libregionmem-dev)
  set(CPACK_PACKAGE_VENDOR "the regionmem authors")
  set(CPACK_PACKAGE_CONTACT "${REGIONMEM_PACKAGE_MAINTAINER}")
  set(CPACK_PACKAGE_VERSION "${PROJECT_VERSION}")
  set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "${PROJECT_DESCRIPTION}")
  # Debian's long description: lines of at most 80 characters (cpack indents each by one space).
  string(JOIN "\n" CPACK_PACKAGE_DESCRIPTION
    "regionmem clusters a graph-SLAM map online into compact, connected regions,"
    "predicts from the current image descriptor which regions the robot is in,"
    "and keeps those regions' nodes in the bounded working memory that the"
    "loop-closure search compares (after Scucchia & Maltoni)."
    "."
    "This package holds the C++20 headers, the CMake package (find_package"
    "(regionmem): regionmem::regionmem, regionmem::eval, regionmem::sqlite_store)"
    "and the pkg-config modules regionmem and regionmem-sqlite-store.")
  set(CPACK_RESOURCE_FILE_LICENSE "${PROJECT_SOURCE_DIR}/LICENSE")
  # Debian's copyright file (/usr/share/doc/<package>/copyright): in the .deb only, not in a plain
  # cmake --install (EXCLUDE_FROM_ALL; cpack installs the component by name).
  install(FILES LICENSE DESTINATION ${CMAKE_INSTALL_DATADIR}/doc/libregionmem-dev RENAME copyright
          COMPONENT Debian EXCLUDE_FROM_ALL)
  set(CPACK_INSTALL_CMAKE_PROJECTS "${PROJECT_BINARY_DIR};${PROJECT_NAME};${_regionmem_component};/"
                                   "${PROJECT_BINARY_DIR};${PROJECT_NAME};Debian;/")
  set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
  set(CPACK_DEBIAN_PACKAGE_NAME libregionmem-dev)
  set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
  set(CPACK_DEBIAN_PACKAGE_RELEASE 1)
  set(CPACK_DEBIAN_PACKAGE_ARCHITECTURE all)
  set(CPACK_DEBIAN_PACKAGE_SECTION libdevel)
  set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
  set(CPACK_DEBIAN_PACKAGE_MAINTAINER "${REGIONMEM_PACKAGE_MAINTAINER}")
  set(CPACK_DEBIAN_PACKAGE_DEPENDS "libeigen3-dev (>= 3.4), nlohmann-json3-dev (>= 3.11)")
  # The SQLite store component and regionmem-sqlite-store.pc need SQLite's headers and .pc file.
  set(CPACK_DEBIAN_PACKAGE_SUGGESTS "libsqlite3-dev")
  include(CPack)
endif()
