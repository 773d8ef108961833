# SPDX-License-Identifier: BSD-3-Clause
# regionmem inside MRPT's laser graph-SLAM parts (docs/hosts.md). Added by examples/CMakeLists.txt
# only when find_package(mrpt-slam) and find_package(mrpt-graphslam) succeed (Debian:
# libmrpt-slam-dev libmrpt-graphslam-dev; scripts/deps.sh installs them).
# The host's on-disk LTM (ltm_store.hpp) needs SQLite (found by the top-level CMakeLists.txt).
if(NOT TARGET SQLite::SQLite3)
  message(STATUS "regionmem: SQLite not found; regionmem-mrpt-graphslam is not built")
  return()
endif()
regionmem_example(mrpt-graphslam mrpt_graphslam.cpp)
target_link_libraries(regionmem-mrpt-graphslam PRIVATE mrpt::slam mrpt::graphslam SQLite::SQLite3)
target_include_directories(regionmem-mrpt-graphslam PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})

# regionmem-mrpt-picture: several runs of the host compared (table, side-by-side SVG and PNG); MRPT-free,
# needs zlib for the PNG (Debian zlib1g-dev; MRPT depends on zlib).
find_package(ZLIB)
if(ZLIB_FOUND)
  regionmem_example(mrpt-picture picture.cpp)
  target_link_libraries(regionmem-mrpt-picture PRIVATE ZLIB::ZLIB)
  target_include_directories(regionmem-mrpt-picture PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
else()
  message(STATUS "regionmem: zlib not found; regionmem-mrpt-picture is not built")
endif()

if(REGIONMEM_BUILD_TESTS)
  # Smoke run on a prefix of the Intel log (the first 3000 scans, 317 keyframes, RegionPolicy at
  # N = 20; 2.1 s, 64 closures): the host loop, ICP, the optimiser and regionmem's memory step run; the run
  # must accept closures (the first 1500 scans hold none, even with unbounded memory).
  regionmem_data_test(NAME example_mrpt_graphslam_intel DATA radish/intel.rawlog
                      COMMAND regionmem-mrpt-graphslam --rawlog ${REGIONMEM_DATA_DIR}/radish/intel.rawlog
                              --policy region --capacity 20 --max-scans 3000)
  set_tests_properties(example_mrpt_graphslam_intel PROPERTIES PASS_REGULAR_EXPRESSION "\"closures_accepted\": [1-9][0-9]")
  # RTAB-Map's rehearsal weight rule runs: at a cosine >= 0.6 the weight goes to the previous keyframe
  # (Memory::rehearsalMerge), and weighted keyframes reach the working memory.
  add_test(NAME example_mrpt_graphslam_rehearsal
           COMMAND regionmem-mrpt-graphslam --rawlog ${PROJECT_SOURCE_DIR}/examples/data/intel.rawlog --policy rtabmap
                   --capacity 20 --max-scans 3000 --rehearsal)
  set_tests_properties(example_mrpt_graphslam_rehearsal PROPERTIES PASS_REGULAR_EXPRESSION "\"max_weighted_wm\": [1-9]")
  regionmem_expect_error(example_mrpt_graphslam_bad_policy regionmem-mrpt-graphslam
                         "--rawlog|/nonexistent|--policy|best" "unknown --policy")
  # The oracle row needs ground-truth poses, which the logs do not have: refused, named.
  regionmem_expect_error(example_mrpt_graphslam_oracle regionmem-mrpt-graphslam
                         "--rawlog|${PROJECT_SOURCE_DIR}/examples/data/intel.rawlog|--policy|oracle-region"
                         "'oracle-region' is an oracle")
  # An LTM file that cannot be created: refused, named.
  regionmem_expect_error(example_mrpt_graphslam_bad_ltm regionmem-mrpt-graphslam
                         "--rawlog|${PROJECT_SOURCE_DIR}/examples/data/intel.rawlog|--policy|region|--ltm-on-disk|/nonexistent/ltm.sqlite"
                         "cannot open the LTM file '/nonexistent/ltm.sqlite'")
endif()

# The step budget, the on-disk LTM and the robust check on the first 3000 scans of the shipped Intel
# log (about 0.5 s per run): RegionPolicy at N = 20 never loads more than --max-loads 2 in a step
# (uncapped it loads up to 15); RegionPolicy at N = 20 accepts the same closures with its LTM scans
# on disk.
if(REGIONMEM_BUILD_TESTS)
  set(_check ${CMAKE_CURRENT_SOURCE_DIR}/check_host.cmake)
  set(_slice "--rawlog|${PROJECT_SOURCE_DIR}/examples/data/intel.rawlog|--policy|region|--capacity|20|--max-scans|3000")
  add_test(NAME example_mrpt_graphslam_max_loads
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:regionmem-mrpt-graphslam> "-DARGS=${_slice}"
                   -DOUT=${CMAKE_CURRENT_BINARY_DIR}/check_cap -DMODE=cap -DCAP=2 -P ${_check})
  add_test(NAME example_mrpt_graphslam_ltm_on_disk
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:regionmem-mrpt-graphslam> "-DARGS=${_slice}"
                   -DOUT=${CMAKE_CURRENT_BINARY_DIR}/check_disk -DMODE=disk -P ${_check})
  # The pose hand-back's tolerance (1 mm / 0.01°) changes no closure, load or transfer against
  # tolerance 0 (every changed pose goes back), and passes fewer poses per optimisation.
  add_test(NAME example_mrpt_graphslam_pose_tolerance
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:regionmem-mrpt-graphslam> "-DARGS=${_slice}"
                   -DOUT=${CMAKE_CURRENT_BINARY_DIR}/check_tolerance -DMODE=tolerance -P ${_check})
  # Wrong closures taken back (about 3 s per run): with --robust-check the clean slice loses no
  # closure; with 10 wrong closures injected (seed 1) it takes back all 10 and keeps every closure
  # of the clean run (RegionPolicy N = 20: the removals split regions of a bounded memory).
  add_test(NAME example_mrpt_graphslam_robust_check
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:regionmem-mrpt-graphslam> "-DARGS=${_slice}"
                   -DOUT=${CMAKE_CURRENT_BINARY_DIR}/check_robust -DMODE=robust -DINJECT=10 -DSEED=1 -P ${_check})
endif()

# The demo's pipeline (scripts/demo.sh) on the first 3000 scans of the shipped log (needs no data
# folder): three policies at N = 50, then the table and the side-by-side SVG / PNG.
if(REGIONMEM_BUILD_TESTS AND TARGET regionmem-mrpt-picture)
  set(_log ${PROJECT_SOURCE_DIR}/examples/data/intel.rawlog)
  set(_o ${CMAKE_CURRENT_BINARY_DIR})
  foreach(_p unbounded rtabmap region)
    add_test(NAME example_mrpt_demo_${_p}
             COMMAND regionmem-mrpt-graphslam --rawlog ${_log} --policy ${_p} --capacity 50 --max-scans 3000
                     --out ${_o}/demo_${_p}.json --map ${_o}/demo_${_p}.map.json)
    set_tests_properties(example_mrpt_demo_${_p} PROPERTIES FIXTURES_SETUP mrpt_demo_runs)
  endforeach()
  add_test(NAME example_mrpt_picture
           COMMAND regionmem-mrpt-picture --reports ${_o}/demo_rtabmap.json,${_o}/demo_region.json,${_o}/demo_unbounded.json
                   --maps ${_o}/demo_rtabmap.map.json,${_o}/demo_region.map.json,${_o}/demo_unbounded.map.json
                   --svg ${_o}/demo.svg --png ${_o}/demo.png)
  set_tests_properties(example_mrpt_picture PROPERTIES FIXTURES_REQUIRED mrpt_demo_runs
                       PASS_REGULAR_EXPRESSION "region +50 +[0-9]+ +[0-9]+/[1-9][0-9]* = [0-9.]+ %")
  # Without the unbounded run there is no reference: refused with one line.
  regionmem_expect_error(example_mrpt_picture_no_reference regionmem-mrpt-picture
                         "--reports|${_o}/demo_region.json|--maps|${_o}/demo_region.map.json"
                         "no run with --policy unbounded")
  set_tests_properties(example_mrpt_picture_no_reference PROPERTIES FIXTURES_REQUIRED mrpt_demo_runs)
  # A map file of another kind, and one whose trajectory does not match its report: refused, named.
  file(WRITE ${_o}/not_a_map.json "{\"schema\": \"regionmem.replay/1\"}\n")
  file(WRITE ${_o}/short_map.json "{\"schema\": \"regionmem.mrpt_map/1\", \"cell_m\": 0.1, \"cells\": [], \"trajectory\": [0, 0]}\n")
  regionmem_expect_error(example_mrpt_picture_bad_map regionmem-mrpt-picture
                         "--reports|${_o}/demo_unbounded.json|--maps|${_o}/not_a_map.json"
                         "not_a_map.json' is not a regionmem.mrpt_map/1 file")
  regionmem_expect_error(example_mrpt_picture_short_map regionmem-mrpt-picture
                         "--reports|${_o}/demo_unbounded.json|--maps|${_o}/short_map.json"
                         "short_map.json' has 1 keyframes, its report '.*demo_unbounded.json' [0-9]+")
  set_tests_properties(example_mrpt_picture_bad_map example_mrpt_picture_short_map PROPERTIES FIXTURES_REQUIRED mrpt_demo_runs)
endif()
