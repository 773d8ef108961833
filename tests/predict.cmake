# Region prediction: concepts, MLP (gradients vs finite differences and PyTorch), baselines, EMA,
# metrics, JSON, descriptor readers.
regionmem_test(test_predict test_predict.cpp)
regionmem_test(test_predict_gradients test_predict_gradients.cpp)
target_compile_definitions(test_predict_gradients PRIVATE
  REGIONMEM_PREDICT_FIXTURE="${CMAKE_CURRENT_SOURCE_DIR}/reference/focal_mlp_fixture.json")
