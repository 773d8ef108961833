// SPDX-License-Identifier: BSD-3-Clause
// regionmem-wrap-own-network: how a host plugs its own network (TorchScript, ONNX Runtime,
// TensorRT, ...) into regionmem as a RegionPredictor, in a few lines.
//
//   regionmem-wrap-own-network
//
// A RegionPredictor needs two const members: dimension() and predict(span<const float>) returning
// one ScoredRegion per known region, ascending id, scores in [0, 1]. regionmem never sees the
// network itself. The "engine" below stands in for the host's runtime so the example builds
// without one; the comments show the TorchScript and ONNX Runtime calls it replaces.
#include <cmath>
#include <iostream>
#include <span>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli.hpp"

#include "regionmem/predict/predict.hpp"

using namespace regionmem;

namespace {

// Stand-in for the host's inference runtime: a fixed linear map to R logits.
struct HostEngine {
  std::size_t inputs = 4, outputs = 3;
  std::vector<float> run(std::span<const float> x) const {  // returns R logits
    std::vector<float> z(outputs, 0.0f);
    for (std::size_t r = 0; r < outputs; ++r)
      for (std::size_t j = 0; j < inputs; ++j) z[r] += (r == j ? 2.0f : -0.5f) * x[j];
    return z;
  }
};

// ---- the wrapper: this is all a host writes ----
class HostRegionHead {
 public:
  HostRegionHead(HostEngine engine, std::vector<RegionId> regions)  // regions[i] = id of output i, ascending
      : engine_(std::move(engine)), regions_(std::move(regions)) {}

  std::size_t dimension() const { return engine_.inputs; }

  std::vector<ScoredRegion> predict(std::span<const float> d) const {
    if (d.size() != dimension()) throw dimension_mismatch("HostRegionHead", dimension(), d.size());
    // TorchScript:  auto z = module_.forward({torch::from_blob((void*)d.data(), {1, (long)d.size()})})
    //                          .toTensor();                       // then z[0][i].item<float>()
    // ONNX Runtime: auto in = Ort::Value::CreateTensor<float>(mem_, (float*)d.data(), d.size(), shape, 2);
    //               auto out = session_.Run(run_opts_, in_names, &in, 1, out_names, 1);
    const std::vector<float> z = engine_.run(d);
    std::vector<ScoredRegion> out(regions_.size());
    for (std::size_t i = 0; i < regions_.size(); ++i)
      out[i] = {regions_[i], 1.0f / (1.0f + std::exp(-z[i]))};  // sigmoid; skip if the net already ends in one
    return out;
  }

 private:
  HostEngine engine_;
  std::vector<RegionId> regions_;
};
static_assert(predict::RegionPredictor<HostRegionHead>);  // readable error here if a member is missing
// ---- end of the wrapper ----

}  // namespace

int main() {
  return cli::run("regionmem-wrap-own-network", "regionmem-wrap-own-network", [] {
    HostRegionHead head(HostEngine{}, {2, 5, 7});
    predict::EmaFilter ema;  // alpha 0.9, as the paper
    const std::vector<std::vector<float>> stream{{1, 0, 0, 0}, {0.9f, 0.2f, 0, 0}, {0, 1, 0, 0}};
    nlohmann::json steps = nlohmann::json::array();
    for (const auto& d : stream) {
      const auto& p = ema.update(head.predict(d));
      nlohmann::json s = nlohmann::json::array();
      for (const auto& r : ranked(p)) s.push_back({{"region", r.region}, {"score", r.score}});
      steps.push_back(s);
    }
    std::cout << nlohmann::json{{"ranked_smoothed_scores", steps}}.dump(1) << "\n";
    return predict::top_k_hit(ema.scores(), 5, 1) ? 0 : 1;  // the last images look like region 5
  });
}
