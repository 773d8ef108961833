# Evaluation: ground-truth loop events, synthetic appearance model, replay harness.
regionmem_test(test_eval_ground_truth test_eval_ground_truth.cpp)
regionmem_test(test_eval_appearance test_eval_appearance.cpp)
regionmem_test(test_eval_replay test_eval_replay.cpp)
