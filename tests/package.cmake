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
endif()
