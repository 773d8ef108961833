// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: the predictor loaders (j.get<Model>() for MlpRegionPredictor,
// CentroidRegionPredictor, KnnRegionPredictor, AdaptiveRegionPredictor, BinaryKnnRegionPredictor; io/predict_json.hpp) on the fuzz input parsed by
// io::parse_json. An accepted model must predict finite scores for a descriptor of its dimension
// and save/reload to the same document.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <type_traits>
#include <vector>

#include <regionmem/io/json.hpp>
#include <regionmem/io/predict_json.hpp>
#include <regionmem/predict/adaptive.hpp>
#include <regionmem/predict/baselines.hpp>
#include <regionmem/predict/binary.hpp>
#include <regionmem/predict/mlp.hpp>

#include "fuzz_check.hpp"

namespace {

template <class Model>
void one(const nlohmann::json& j) {
  Model m;
  if (!regionmem_fuzz::accepts([&] { m = j.get<Model>(); })) return;
  const nlohmann::json saved = m;
  Model back;
  FUZZ_CHECK(regionmem_fuzz::accepts([&] { back = regionmem::io::parse_json(saved.dump()).get<Model>(); }));
  FUZZ_CHECK(nlohmann::json(back) == saved);
  if (m.dimension() == 0 || m.dimension() > 4096) return;
  std::vector<regionmem::ScoredRegion> out;
  if constexpr (std::is_same_v<regionmem::predict::descriptor_t<Model>, regionmem::predict::BinaryDescriptor>) {
    const std::vector<std::uint64_t> w(regionmem::predict::binary_words(m.dimension()), 0);
    if (!regionmem_fuzz::accepts([&] { out = m.predict({w, m.dimension()}); })) return;
  } else {
    const std::vector<float> d(m.dimension(), 0.5f);
    if (!regionmem_fuzz::accepts([&] { out = m.predict(d); })) return;
  }
  for (const auto& s : out) FUZZ_CHECK(std::isfinite(s.score));
}

regionmem::predict::TrainingSet training_set() {
  regionmem::predict::TrainingSet s;
  for (int i = 0; i < 24; ++i) {
    const float f = static_cast<float>(i);
    const std::vector<float> d{std::sin(f), std::cos(f), 0.1f * f};
    s.add(d, static_cast<regionmem::RegionId>(i % 3));
  }
  return s;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  using namespace regionmem::predict;
  const auto s = training_set();
  MlpConfig cfg;
  cfg.hidden = {4};
  cfg.max_epochs = 3;
  cfg.batch_size = 8;
  MlpRegionPredictor mlp(cfg);
  mlp.fit(s);
  CentroidRegionPredictor centroid;
  centroid.fit(s);
  KnnRegionPredictor knn(3);
  knn.fit(s);
  regionmem_fuzz::write_seed("mlp.json", nlohmann::json(mlp).dump());
  regionmem_fuzz::write_seed("centroid.json", nlohmann::json(centroid).dump());
  regionmem_fuzz::write_seed("knn.json", nlohmann::json(knn).dump());
  AdaptiveRegionPredictor adaptive;
  adaptive.fit(s);
  adaptive.observe(s.descriptors[0]);
  regionmem_fuzz::write_seed("adaptive.json", nlohmann::json(adaptive).dump());
  BinaryTrainingSet bs;
  for (std::size_t i = 0; i < s.size(); ++i) {
    std::vector<std::uint64_t> w(1);
    binarize_above_median(s.descriptors[i], w);
    bs.add({w, 3}, s.regions[i]);
  }
  BinaryKnnRegionPredictor binary;
  binary.fit(bs);
  regionmem_fuzz::write_seed("binary_knn.json", nlohmann::json(binary).dump());
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace regionmem::predict;
  nlohmann::json j;
  if (!regionmem_fuzz::accepts([&] {
        j = regionmem::io::parse_json(std::string(reinterpret_cast<const char*>(data), size), "<fuzz>");
      }))
    return 0;
  one<MlpRegionPredictor>(j);
  one<CentroidRegionPredictor>(j);
  one<KnnRegionPredictor>(j);
  one<AdaptiveRegionPredictor>(j);
  one<BinaryKnnRegionPredictor>(j);
  return 0;
}
