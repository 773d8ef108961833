# SPDX-License-Identifier: BSD-3-Clause
# Command-line tools: regionmem-replay (the evaluation and the demo, docs/evaluation.md),
# regionmem-cluster (regions of one trajectory session), regionmem-trajectory (nodes and
# ground-truth events), regionmem-region-accuracy (GardensPoint top-k table, docs/prediction.md),
# regionmem-gp-adapt (continual learning day -> night, docs/continual.md).
regionmem_example(replay replay.cpp)
regionmem_example(cluster cluster.cpp)
regionmem_example(trajectory trajectory.cpp)
regionmem_example(region-accuracy region_accuracy.cpp)
regionmem_example(gp-adapt gp_adapt.cpp)

if(NOT REGIONMEM_BUILD_TESTS)
  return()
endif()
set(_out ${CMAKE_CURRENT_BINARY_DIR})
set(_gp ${REGIONMEM_DATA_DIR}/gardens_point)

# replay
add_test(NAME example_replay_town COMMAND regionmem-replay --no-progress --training-views 1 --epochs 10
         --report ${_out}/replay_town.json --svg ${_out}/replay_town.svg)
set_tests_properties(example_replay_town PROPERTIES FIXTURES_SETUP replay_town
                     PASS_REGULAR_EXPRESSION "region +[0-9]+/[0-9]+")
add_test(NAME example_replay_town_report COMMAND ${CMAKE_COMMAND} -E cat ${_out}/replay_town.json)
set_tests_properties(example_replay_town_report PROPERTIES FIXTURES_REQUIRED replay_town
                     PASS_REGULAR_EXPRESSION "\"schema\": \"regionmem.replay/1\"")
# The paper's head instead of the default model.
add_test(NAME example_replay_town_mlp COMMAND regionmem-replay --no-progress --training-views 1 --epochs 5
         --predictor mlp --policies region)
set_tests_properties(example_replay_town_mlp PROPERTIES PASS_REGULAR_EXPRESSION "predictor mlp \\(0 samples kept\\)")
add_test(NAME example_replay_bad_predictor COMMAND regionmem-replay --predictor svm)
set_tests_properties(example_replay_bad_predictor PROPERTIES WILL_FAIL TRUE)
# The protocols come from eval/protocols.hpp, every one listed with its label.
add_test(NAME example_replay_list_protocols COMMAND regionmem-replay --list-protocols)
set_tests_properties(example_replay_list_protocols PROPERTIES
                     PASS_REGULAR_EXPRESSION "paper +in-sample.*online +online.*gardens-point +out-of-sample")
add_test(NAME example_replay_appearance_profile COMMAND regionmem-replay --appearance-profile)
set_tests_properties(example_replay_appearance_profile PROPERTIES PASS_REGULAR_EXPRESSION "regionmem.appearance_profile/1")
add_test(NAME example_replay_online COMMAND regionmem-replay --protocol online --policies region --no-progress
         --report ${_out}/replay_online.json)
# KITTI 00 has one session: the sessions protocol must refuse it (exit status 1, one line).
regionmem_data_test(NAME example_replay_kitti_sessions_error DATA kitti/poses/00.txt
                    COMMAND regionmem-replay --protocol sessions --trajectory ${REGIONMEM_DATA_DIR}/kitti/poses/00.txt --format kitti)
set_tests_properties(example_replay_kitti_sessions_error PROPERTIES WILL_FAIL TRUE)
# Localization mode of the sessions protocol: OpenLORIS market's session 2 against session 1 adds no
# node and the region policy detects both events (about 1 s); refused (a usage error) with another protocol.
regionmem_data_test(NAME example_replay_market_localization DATA openloris/gt_market_1.txt
                    COMMAND regionmem-replay --trajectory ${REGIONMEM_DATA_DIR}/openloris/gt_market_1.txt --format openloris
                            --protocol sessions --sessions 1,2 --wm-size 50 --policies region --seed 1 --no-progress
                            --localization)
set_tests_properties(example_replay_market_localization PROPERTIES
                     PASS_REGULAR_EXPRESSION "region +2/2 .*localization mode, region: 0 nodes added")
add_test(NAME example_replay_localization_protocol COMMAND regionmem-replay --localization --protocol online)
set_tests_properties(example_replay_localization_protocol PROPERTIES
                     PASS_REGULAR_EXPRESSION "--localization needs --protocol sessions, got --protocol online")
add_test(NAME example_replay_bad_flag COMMAND regionmem-replay --no-such-flag)
set_tests_properties(example_replay_bad_flag PROPERTIES WILL_FAIL TRUE)
# Real appearance (--objects): a missing objects file, and one that covers fewer frames than the
# trajectory has poses, are refused (exit status 1, one stderr line naming the problem).
file(WRITE ${_out}/objects_poses.txt "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1 1\n1 0 0 0 0 1 0 0 0 0 1 2\n")
file(WRITE ${_out}/objects_two_frames.txt "# frame class x y z\n0 0 1 2 0\n1 2 3 4 0\n")
regionmem_expect_error(example_replay_objects_missing regionmem-replay
  "--trajectory|${_out}/objects_poses.txt|--format|kitti|--objects|${_out}/no_such_objects.txt|--no-progress"
  "^regionmem-replay: error: .*cannot open '.*no_such_objects.txt' for reading")
regionmem_expect_error(example_replay_objects_frame_mismatch regionmem-replay
  "--trajectory|${_out}/objects_poses.txt|--format|kitti|--objects|${_out}/objects_two_frames.txt|--no-progress"
  "^regionmem-replay: error: .*objects_two_frames.txt' covers 2 frames but the trajectory '.*objects_poses.txt' has 3 poses")
# Binarised objects (--binarize median): refused without --objects; on KITTI 00 the binary
# predictor runs (prefix, the region policy alone: a few seconds).
add_test(NAME example_replay_binarize_needs_objects COMMAND regionmem-replay --binarize median)
set_tests_properties(example_replay_binarize_needs_objects PROPERTIES PASS_REGULAR_EXPRESSION "--binarize needs --objects")
regionmem_data_test(NAME example_replay_objects_binary DATA kitti/poses/00.txt kitti/objects/00.txt
                    COMMAND regionmem-replay --trajectory ${REGIONMEM_DATA_DIR}/kitti/poses/00.txt --format kitti
                            --objects ${REGIONMEM_DATA_DIR}/kitti/objects/00.txt --binarize median --threshold 0.75
                            --protocol prefix --policies region --no-progress)
set_tests_properties(example_replay_objects_binary PROPERTIES
                     PASS_REGULAR_EXPRESSION "region +4/4 .*predictor binary-knn \\(628 samples kept\\)")

# cluster
regionmem_data_test(NAME example_cluster DATA kitti/poses/09.txt
                    COMMAND regionmem-cluster --trajectory ${REGIONMEM_DATA_DIR}/kitti/poses/09.txt --format kitti
                            --mode static --cardinality 30 --shape-factor 1 --radius 40
                            --json ${_out}/cluster_09.json --svg ${_out}/cluster_09.svg)
set_tests_properties(example_cluster PROPERTIES PASS_REGULAR_EXPRESSION "160 nodes at 1 Hz")
regionmem_data_test(NAME example_cluster_dynamic_openloris DATA openloris/gt_market_1.txt
                    COMMAND regionmem-cluster --trajectory ${REGIONMEM_DATA_DIR}/openloris/gt_market_1.txt --format openloris
                            --session 1 --mode dynamic --radius 5
                            --json ${_out}/cluster_market.json --svg ${_out}/cluster_market.svg)
add_test(NAME example_cluster_bad_flag COMMAND regionmem-cluster --no-such-flag 1)
set_tests_properties(example_cluster_bad_flag PROPERTIES WILL_FAIL TRUE)
add_test(NAME example_cluster_bad_input
         COMMAND regionmem-cluster --trajectory /nonexistent --format kitti --json x.json --svg x.svg)
set_tests_properties(example_cluster_bad_input PROPERTIES WILL_FAIL TRUE)
# A TUM file whose timestamps go back on line 3: exit status exactly 1, one stderr line naming it.
file(WRITE ${_out}/hostile_tum.txt "0 1 2 0 0 0 0 1\n2 1 3 0 0 0 0 1\n1 1 4 0 0 0 0 1\n")
regionmem_expect_error(example_cluster_hostile_input regionmem-cluster
  "--trajectory|${_out}/hostile_tum.txt|--format|tum|--json|${_out}/hostile.json|--svg|${_out}/hostile.svg"
  "^regionmem-cluster: error: .*hostile_tum.txt:3: timestamp 1.000000 does not increase")

# trajectory
add_test(NAME example_trajectory_synthetic
         COMMAND regionmem-trajectory --json ${_out}/town.json --svg ${_out}/town.svg)
regionmem_data_test(NAME example_trajectory_kitti DATA kitti/poses/00.txt
                    COMMAND regionmem-trajectory --trajectory ${REGIONMEM_DATA_DIR}/kitti/poses/00.txt --format kitti
                            --json ${_out}/kitti00.json --svg ${_out}/kitti00.svg)
set_tests_properties(example_trajectory_kitti PROPERTIES PASS_REGULAR_EXPRESSION "455 nodes")
add_test(NAME example_trajectory_bad_input COMMAND regionmem-trajectory --trajectory /nonexistent --format kitti)
set_tests_properties(example_trajectory_bad_input PROPERTIES WILL_FAIL TRUE)
add_test(NAME example_trajectory_bad_flag COMMAND regionmem-trajectory --frobnicate)
set_tests_properties(example_trajectory_bad_flag PROPERTIES WILL_FAIL TRUE)
# A malformed trajectory (NaN on line 2): exit status exactly 1 and one stderr line naming it.
file(WRITE ${_out}/hostile_kitti.txt "1 0 0 5 0 1 0 0 0 0 1 3\n1 0 0 nan 0 1 0 0 0 0 1 3\n")
regionmem_expect_error(example_trajectory_hostile_input regionmem-trajectory
  "--trajectory|${_out}/hostile_kitti.txt|--format|kitti"
  "^regionmem-trajectory: error: .*hostile_kitti.txt:2: translation 'nan' is not finite$")

# region-accuracy: smoke runs with a small head for a few epochs and with a baseline (the table's
# runs are in docs/prediction.md).
regionmem_data_test(NAME example_region_accuracy_mlp DATA gardens_point
                    COMMAND regionmem-region-accuracy --train-descriptors ${_gp}/embeddings/day_left.txt
                            --train-positions ${_gp}/gp_pos.csv --test-descriptors ${_gp}/embeddings/day_right.txt
                            --model mlp --hidden 32 --epochs 5 --cardinality 20 --radius 0.25
                            --save-model ${_out}/gp_mlp.json --report ${_out}/gp_accuracy_mlp.json)
regionmem_data_test(NAME example_region_accuracy_knn DATA gardens_point
                    COMMAND regionmem-region-accuracy --train-descriptors ${_gp}/embeddings/day_left.txt
                            --train-positions ${_gp}/gp_pos.csv --test-descriptors ${_gp}/embeddings/night_right.txt
                            --test-positions ${_gp}/gp_pos.csv --model knn --no-ema --report ${_out}/gp_accuracy_knn.json)
# The default model (adaptive, observes the test walk): acceptance half scored, 2 seeds, rank SVG.
regionmem_data_test(NAME example_region_accuracy_default DATA gardens_point
                    COMMAND regionmem-region-accuracy --train-descriptors ${_gp}/embeddings/day_left.txt
                            --train-positions ${_gp}/gp_pos.csv --test-descriptors ${_gp}/embeddings/night_right.txt
                            --test-range 100:200 --seeds 2 --svg ${_out}/gp_ranks.svg
                            --save-model ${_out}/gp_adaptive.json --report ${_out}/gp_accuracy_default.json)
set_tests_properties(example_region_accuracy_default PROPERTIES
                     PASS_REGULAR_EXPRESSION "adaptive \\+EMA, test images 100\\.\\.199, 2 seed\\(s\\): top1 mean")
add_test(NAME example_region_accuracy_bad_range COMMAND regionmem-region-accuracy --test-range 5:5 --report x.json)
set_tests_properties(example_region_accuracy_bad_range PROPERTIES WILL_FAIL TRUE)
add_test(NAME example_region_accuracy_bad_flag COMMAND regionmem-region-accuracy --no-such-flag 1)
set_tests_properties(example_region_accuracy_bad_flag PROPERTIES WILL_FAIL TRUE)
# Positions given as descriptors: refused (exit status 1, one line naming the file).
file(WRITE ${_out}/positions_as_descriptors.csv "0,0\n1,1\n2,2\n")
regionmem_expect_error(example_region_accuracy_bad_input regionmem-region-accuracy
  "--train-descriptors|${_out}/positions_as_descriptors.csv|--train-positions|${_out}/positions_as_descriptors.csv|--test-descriptors|${_out}/positions_as_descriptors.csv|--report|${_out}/bad.json"
  "^regionmem-region-accuracy: .*positions_as_descriptors.csv:1: ")
# Descriptors with a value beyond float on line 2 and with a short line 3; positions beyond 1e9 m.
file(WRITE ${_out}/hostile_descriptors.txt "a 1 2 3\nb 1 1e39 3\nc 0 0 1\n")
file(WRITE ${_out}/hostile_short.txt "a 1 2 3\nb 1 2 3\nc 0 1\n")
file(WRITE ${_out}/hostile_positions.csv "0,0\n1,1e300\n2,2\n")
file(WRITE ${_out}/ok_positions.csv "0,0\n1,1\n2,2\n")
file(WRITE ${_out}/ok_descriptors.txt "a 1 2 3\nb 1 2 3\nc 0 0 1\n")
regionmem_expect_error(example_region_accuracy_hostile_input regionmem-region-accuracy
  "--train-descriptors|${_out}/hostile_descriptors.txt|--train-positions|${_out}/ok_positions.csv|--test-descriptors|${_out}/hostile_descriptors.txt|--report|${_out}/hostile.json"
  "^regionmem-region-accuracy: .*hostile_descriptors.txt:2: value 2 '1e39' overflows float$")
regionmem_expect_error(example_region_accuracy_hostile_dimension regionmem-region-accuracy
  "--train-descriptors|${_out}/hostile_short.txt|--train-positions|${_out}/ok_positions.csv|--test-descriptors|${_out}/hostile_short.txt|--report|${_out}/hostile.json"
  "^regionmem-region-accuracy: .*hostile_short.txt:3: descriptor has 2 numbers, expected 3$")
regionmem_expect_error(example_region_accuracy_hostile_positions regionmem-region-accuracy
  "--train-descriptors|${_out}/ok_descriptors.txt|--train-positions|${_out}/hostile_positions.csv|--test-descriptors|${_out}/ok_descriptors.txt|--report|${_out}/hostile.json"
  "^regionmem-region-accuracy: .*hostile_positions.csv:2: y '1e300' is out of range")

# gp-adapt
regionmem_data_test(NAME example_gp_adapt DATA gardens_point
                    COMMAND regionmem-gp-adapt --day ${_gp}/embeddings/day_left.txt --night ${_gp}/embeddings/night_right.txt
                            --positions ${_gp}/gp_pos.csv --epochs 3 --report ${_out}/gp_adapt.json)
add_test(NAME example_gp_adapt_bad_flag COMMAND regionmem-gp-adapt --no-such-flag 1)
set_tests_properties(example_gp_adapt_bad_flag PROPERTIES WILL_FAIL TRUE)
regionmem_expect_error(example_gp_adapt_bad_input regionmem-gp-adapt
  "--day|${_out}/positions_as_descriptors.csv|--night|${_out}/ok_descriptors.txt|--positions|${_out}/ok_positions.csv"
  "^regionmem-gp-adapt: .*positions_as_descriptors.csv:1: ")
