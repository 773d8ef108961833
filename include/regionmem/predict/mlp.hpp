// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the paper's region-prediction head, an Eigen MLP trained in C++ (paper §4).
//
// Model: x -> [L2-normalise] -> [standardise] -> Linear(D, h1) -> ReLU -> ... -> Linear(h_k, R) -> sigmoid.
//   Default hidden sizes 1024-512-256-128 (the paper's head on a 1280-d MobileNetV2 feature).
//   One output per region seen in training (ascending id). Regions created after training are
//   unknown (score 0, see score_of()) until the next fit().
// Loss: the sigmoid focal loss of Lin et al. 2017 (γ = focal_gamma) on one-hot targets, with the
//   class-balanced weight of Cui et al. 2019 ("effective number", β = class_balance_beta) of each
//   sample's true region applied to all its R terms:
//     FL(z, y)  = −(1 − p_t)^γ · log p_t,   p_t = σ(z) if y = 1 else 1 − σ(z)      (no α term)
//     w_c       = (1 − β) / (1 − β^{n_c}), rescaled so that Σ_c w_c = R
//     L(batch)  = (1 / B) · Σ_b w_{y_b} · Σ_c FL(z_bc, [c = y_b])
//   (equal to torchvision.ops.sigmoid_focal_loss(z, onehot, alpha=-1, gamma, 'none') weighted per
//   row and summed over columns, divided by B; tests/reference/ checks this against PyTorch.)
// Training: Adam (β1 0.9, β2 0.999, ε 1e-8, PyTorch's update), mini-batches of batch_size from a
//   seeded shuffle every epoch, last partial batch kept; after `patience` epochs without a new best
//   epoch loss (one lower than best · (1 − plateau_threshold)) the lr is multiplied by lr_decay; stop when it falls below
//   min_learning_rate or after max_epochs. Optional L2 weight decay on the weight matrices (added
//   to the gradient as torch.optim.Adam does) and optional Gaussian input noise (input_noise, drawn
//   from the same engine after each batch is gathered). Initialisation as PyTorch's nn.Linear default:
//   W and b ~ U(−1/√in, 1/√in), drawn layer by layer, W row by row then b, from
//   std::mt19937_64(seed) through predict::uniform01 — bit-identical results for a seed on one
//   build; across compilers/CPUs float rounding may differ.
// Input: optionally (MlpConfig::l2_normalize, default false) x / ‖x‖ (a zero x stays 0), then
//   optionally (MlpConfig::standardize, default true) per-dimension standardisation with the mean
//   and standard deviation of the (normalised) training descriptors; a dimension with deviation
//   < 1e-6 is only centred.
//
// Complexity: predict O(Σ layer weights) flops, no allocation besides the output vector (a
//   per-thread workspace is reused); fit O(epochs · N · Σ weights) time, O(N·D + B·Σ widths) memory.
// Thread-safety: predict() is const and safe to call concurrently; fit() needs exclusive access.
// Failure modes: see each member; fit() leaves the model unchanged when it throws (also when the
//   progress callback throws).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numeric>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "regionmem/core/error.hpp"
#include "regionmem/core/random.hpp"
#include "regionmem/core/types.hpp"
#include "regionmem/predict/random.hpp"
#include "regionmem/predict/region_predictor.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace predict {

/// Training hyper-parameters of MlpRegionPredictor (defaults: the paper's, §4; docs/prediction.md).
struct MlpConfig {
  std::vector<std::size_t> hidden{1024, 512, 256, 128};  ///< hidden layer widths (may be empty)
  float learning_rate = 1e-3f;                           ///< Adam step size at the start
  std::size_t batch_size = 128;
  std::size_t max_epochs = 100;
  std::size_t patience = 5;           ///< epochs without a new best loss before the lr decays
  float lr_decay = 1.0f / 3;          ///< lr multiplier on a plateau, in (0, 1]
  float min_learning_rate = 1e-5f;    ///< stop once the lr falls below this
  float plateau_threshold = 1e-4f;    ///< a new best must beat the old by this fraction (PyTorch's
                                      ///< ReduceLROnPlateau default, relative mode)
  float focal_gamma = 2;              ///< focal exponent γ >= 0 (0 = weighted binary cross-entropy)
  float class_balance_beta = 0.999f;  ///< β in [0, 1) (0 = no class balancing)
  float weight_decay = 0;             ///< L2 coefficient on weight matrices (0 = off)
  float input_noise = 0;              ///< training-time Gaussian noise σ added to the (normalised)
                                      ///< inputs of every batch, a regulariser (0 = off)
  bool l2_normalize = false;          ///< scale every descriptor to unit length first (as cosine does)
  bool standardize = true;            ///< learn per-dimension mean / deviation from the training set
  std::uint64_t seed = 0;             ///< initialisation and shuffling
};

/// One fully connected layer: y = weight · x + bias; weight is (out × in) like torch's nn.Linear.
struct MlpLayer {
  Eigen::MatrixXf weight;
  Eigen::VectorXf bias;
};

/// Summary of the last fit().
struct MlpTrainingSummary {
  std::size_t epochs = 0;
  float final_loss = 0;
  float best_loss = 0;
  float final_learning_rate = 0;
};

namespace detail {

template <class S>
using MatX = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>;
template <class S>
using VecX = Eigen::Matrix<S, Eigen::Dynamic, 1>;

template <class S>
struct Dense {
  MatX<S> weight;  // out × in
  VecX<S> bias;    // out
};

/// Class-balanced weights by effective number (Cui et al. 2019): w_c ∝ (1 − β)/(1 − β^{n_c}),
/// rescaled to sum to counts.size(). Every count must be >= 1; β in [0, 1).
template <class S>
[[nodiscard]] std::vector<S> class_balanced_weights(std::span<const std::size_t> counts, S beta) {
  std::vector<S> w(counts.size());
  S sum = 0;
  for (std::size_t c = 0; c < counts.size(); ++c) {
    const S eff = (S(1) - std::pow(beta, static_cast<S>(counts[c]))) / (S(1) - beta);  // effective number
    w[c] = S(1) / eff;
    sum += w[c];
  }
  for (auto& x : w) x *= static_cast<S>(counts.size()) / sum;
  return w;
}

/// log σ(x), stable for large |x|.
template <class S>
[[nodiscard]] S log_sigmoid(S x) noexcept {
  return x >= 0 ? -std::log1p(std::exp(-x)) : x - std::log1p(std::exp(x));
}
template <class S>
[[nodiscard]] S sigmoid(S x) noexcept {
  if (x >= 0) return S(1) / (S(1) + std::exp(-x));
  const S e = std::exp(x);
  return e / (S(1) + e);
}

/// The weighted sigmoid focal loss of a batch (see the file comment) and, when grad != nullptr,
/// its gradient with respect to the logits z (R × B; column b is sample b, target[b] its class).
template <class S>
S sigmoid_focal_loss(const MatX<S>& z, std::span<const std::size_t> target, std::span<const S> sample_weight, S gamma,
                     MatX<S>* grad) {
  const Eigen::Index rows = z.rows(), cols = z.cols();
  if (grad != nullptr) grad->resize(rows, cols);
  const S inv_b = S(1) / static_cast<S>(cols);
  S total = 0;
  for (Eigen::Index b = 0; b < cols; ++b) {
    const S wb = sample_weight[static_cast<std::size_t>(b)] * inv_b;
    const auto t = static_cast<Eigen::Index>(target[static_cast<std::size_t>(b)]);
    S row_sum = 0;
    for (Eigen::Index c = 0; c < rows; ++c) {
      const S sgn = (c == t) ? S(1) : S(-1);
      const S x = sgn * z(c, b);  // p_t = σ(x), 1 − p_t = σ(−x)
      const S log_pt = log_sigmoid(x);
      const S pt = sigmoid(x);
      const S q = sigmoid(-x);
      const S qg = (gamma == S(2)) ? q * q : std::pow(q, gamma);
      row_sum += -qg * log_pt;
      if (grad != nullptr) (*grad)(c, b) = wb * sgn * (gamma * pt * qg * log_pt - qg * q);
    }
    total += wb * row_sum;
  }
  return total;
}

/// Forward pass on a batch (columns are samples): out[l] = activation of layer l (ReLU for hidden
/// layers, raw logits for the last).
template <class S>
void forward(const std::vector<Dense<S>>& net, const MatX<S>& x, std::vector<MatX<S>>& out) {
  out.resize(net.size());
  for (std::size_t l = 0; l < net.size(); ++l) {
    const MatX<S>& in = (l == 0) ? x : out[l - 1];
    out[l].resize(net[l].weight.rows(), in.cols());
    out[l].noalias() = net[l].weight * in;
    out[l].colwise() += net[l].bias;
    if (l + 1 < net.size()) out[l] = out[l].cwiseMax(S(0));
  }
}

/// Backward pass: given dL/d(logits) in `delta` (consumed), fills grads[l] with dL/dW, dL/db.
template <class S>
void backward(const std::vector<Dense<S>>& net, const MatX<S>& x, const std::vector<MatX<S>>& act, MatX<S>& delta,
              std::vector<Dense<S>>& grads, MatX<S>& scratch) {
  grads.resize(net.size());
  for (std::size_t l = net.size(); l-- > 0;) {
    const MatX<S>& in = (l == 0) ? x : act[l - 1];
    grads[l].weight.noalias() = delta * in.transpose();
    grads[l].bias = delta.rowwise().sum();
    if (l == 0) break;
    scratch.noalias() = net[l].weight.transpose() * delta;
    delta = (act[l - 1].array() > S(0)).select(scratch, S(0));  // ReLU'(z) = [z > 0] = [act > 0]
  }
}

/// PyTorch nn.Linear default initialisation: W, b ~ U(−1/√in, 1/√in); W row by row, then b.
template <class S>
[[nodiscard]] std::vector<Dense<S>> init_network(std::span<const std::size_t> widths, Engine& rng) {
  std::vector<Dense<S>> net(widths.size() - 1);
  for (std::size_t l = 0; l + 1 < widths.size(); ++l) {
    const auto in = static_cast<Eigen::Index>(widths[l]), out = static_cast<Eigen::Index>(widths[l + 1]);
    const S bound = S(1) / std::sqrt(static_cast<S>(in));
    net[l].weight.resize(out, in);
    net[l].bias.resize(out);
    for (Eigen::Index r = 0; r < out; ++r)
      for (Eigen::Index c = 0; c < in; ++c)
        net[l].weight(r, c) = bound * (S(2) * static_cast<S>(uniform01(rng)) - S(1));
    for (Eigen::Index r = 0; r < out; ++r) net[l].bias(r) = bound * (S(2) * static_cast<S>(uniform01(rng)) - S(1));
  }
  return net;
}

/// predict()'s scratch (two activation buffers of the widest layer), one per thread. Why per thread
/// and not owned by the model: the RegionPredictor concept promises concurrent const predict() on
/// one object (docs/concepts.md), which a mutable member buffer would break without a lock; and
/// predict(d, out) promises no allocation once warm, which per-call buffers (2 · max width floats,
/// 10 KiB for the paper's head) would break. Not shared between threads, never read across calls
/// (every element read is written first in the same call), so no result depends on it. Cost: one
/// buffer per thread that ever predicted, as large as the widest model it ran; freed at thread exit.
inline std::vector<float>& inference_workspace() {
  static thread_local std::vector<float> ws;
  return ws;
}

}  // namespace detail

/// A class template only so that its member functions are compiled where they are used: a
/// translation unit that includes the umbrella header without using this model does not pay for
/// them (they instantiate Eigen's products; measured in docs/performance.md, "Compile time").
/// Use the alias below; the parameter has no other meaning.
template <class Lazy = void>
class BasicMlpRegionPredictor {
 public:
  explicit BasicMlpRegionPredictor(MlpConfig config_ = {}) : config(std::move(config_)) {}

  /// Trains a fresh network on `s` with `config` (previous weights are discarded). Throws
  /// invalid_argument for an empty/inconsistent set or a config value outside its domain;
  /// strong guarantee. Calls `progress` after every epoch.
  void fit(const TrainingSet& s, const ProgressCallback& progress = {}) {
    detail::check_training_set(s, "MlpRegionPredictor::fit");
    check_config(config);
    Prepared data = prepare(s);
    std::vector<std::size_t> widths;
    widths.push_back(s.dimension());
    for (std::size_t h : config.hidden) widths.push_back(h);
    widths.push_back(data.regions.size());
    Engine rng(config.seed);
    std::vector<detail::Dense<float>> net = detail::init_network<float>(widths, rng);
    const MlpTrainingSummary summary = train(net, data, rng, progress);

    std::vector<MlpLayer> layers(net.size());
    for (std::size_t l = 0; l < net.size(); ++l) {
      layers[l].weight = std::move(net[l].weight);
      layers[l].bias = std::move(net[l].bias);
    }
    // Commit (no-throw from here).
    regions_ = std::move(data.regions);
    layers_ = std::move(layers);
    mean_ = std::move(data.mean);
    scale_ = std::move(data.scale);
    l2_normalize_ = config.l2_normalize;
    dimension_ = s.dimension();
    summary_ = summary;
    update_width();
  }

  /// Scores of every known region (ascending id). Throws dimension_mismatch, non_finite_value,
  /// invalid_argument (not fitted). O(Σ weights); one allocation (the result).
  [[nodiscard]] std::vector<ScoredRegion> predict(std::span<const float> d) const {
    std::vector<ScoredRegion> out;
    predict(d, out);
    return out;
  }

  /// As predict(d), writing into `out` (resized to R; no allocation when its capacity suffices).
  void predict(std::span<const float> d, std::vector<ScoredRegion>& out) const {
    detail::check_descriptor(d, dimension_, "MlpRegionPredictor::predict");
    std::vector<float>& ws = detail::inference_workspace();
    if (ws.size() < 2 * max_width_) ws.resize(2 * max_width_);
    float* buf[2] = {ws.data(), ws.data() + max_width_};
    const auto dim = static_cast<Eigen::Index>(dimension_);
    Eigen::Map<const Eigen::VectorXf> x(d.data(), dim);
    const float* in = d.data();
    if (l2_normalize_) {
      const float nrm = x.norm();
      Eigen::Map<Eigen::VectorXf> xs(buf[1], dim);
      xs = x * (nrm > 0.0f ? 1.0f / nrm : 0.0f);
      if (mean_.size() > 0) xs = (xs - mean_).cwiseQuotient(scale_);
      in = buf[1];
    } else if (mean_.size() > 0) {
      Eigen::Map<Eigen::VectorXf> xs(buf[1], dim);
      xs = (x - mean_).cwiseQuotient(scale_);
      in = buf[1];
    }
    for (std::size_t l = 0; l < layers_.size(); ++l) {
      const MlpLayer& L = layers_[l];
      Eigen::Map<const Eigen::VectorXf> a(in, L.weight.cols());
      Eigen::Map<Eigen::VectorXf> z(buf[l % 2], L.weight.rows());
      z.noalias() = L.weight * a;
      z += L.bias;
      if (l + 1 < layers_.size()) z = z.cwiseMax(0.0f);
      in = buf[l % 2];
    }
    out.resize(regions_.size());
    for (std::size_t r = 0; r < regions_.size(); ++r) out[r] = {regions_[r], detail::sigmoid(in[r])};
  }

  /// Descriptor dimension (0 before the first fit/set_parameters).
  [[nodiscard]] std::size_t dimension() const noexcept { return dimension_; }
  /// Regions of the outputs, ascending.
  [[nodiscard]] const std::vector<RegionId>& regions() const noexcept { return regions_; }
  [[nodiscard]] bool knows(RegionId r) const noexcept {
    return std::binary_search(regions_.begin(), regions_.end(), r);
  }
  [[nodiscard]] const std::vector<MlpLayer>& layers() const noexcept { return layers_; }
  /// Whether inputs are scaled to unit length before standardisation.
  [[nodiscard]] bool input_l2_normalized() const noexcept { return l2_normalize_; }
  /// Standardisation: x' = (x − input_mean) / input_scale; both empty when off.
  [[nodiscard]] const Eigen::VectorXf& input_mean() const noexcept { return mean_; }
  [[nodiscard]] const Eigen::VectorXf& input_scale() const noexcept { return scale_; }
  [[nodiscard]] const MlpTrainingSummary& training_summary() const noexcept { return summary_; }

  /// Installs trained parameters (deserialisation, or a head trained elsewhere, e.g. PyTorch).
  /// layers[0].weight is (h1 × D), ..., the last (R × h_k); biases match the rows; regions
  /// strictly ascending, one per output; mean/scale both empty or both of size D, scale > 0;
  /// l2_normalize: scale inputs to unit length before standardising.
  /// Throws invalid_argument / dimension_mismatch / non_finite_value; unchanged then.
  void set_parameters(std::vector<RegionId> regions, std::vector<MlpLayer> layers, Eigen::VectorXf mean = {},
                      Eigen::VectorXf scale = {}, bool l2_normalize = false) {
    const std::string who = "MlpRegionPredictor::set_parameters";
    if (layers.empty()) throw invalid_argument(who + ": no layers");
    detail::check_region_list(regions, who);
    const auto d = layers.front().weight.cols();
    if (d == 0) throw invalid_argument(who + ": input dimension 0");
    for (std::size_t l = 0; l < layers.size(); ++l) {
      const auto& L = layers[l];
      if (L.weight.rows() == 0) throw invalid_argument(who + ": layer " + std::to_string(l) + " has no outputs");
      if (l > 0 && L.weight.cols() != layers[l - 1].weight.rows())
        throw dimension_mismatch(who + ": layer " + std::to_string(l) + " input",
                                 static_cast<std::size_t>(layers[l - 1].weight.rows()),
                                 static_cast<std::size_t>(L.weight.cols()));
      if (L.bias.size() != L.weight.rows())
        throw dimension_mismatch(who + ": layer " + std::to_string(l) + " bias",
                                 static_cast<std::size_t>(L.weight.rows()), static_cast<std::size_t>(L.bias.size()));
      if (!L.weight.allFinite() || !L.bias.allFinite())
        throw non_finite_value(who + ": layer " + std::to_string(l) + " has a non-finite parameter");
    }
    if (static_cast<std::size_t>(layers.back().weight.rows()) != regions.size())
      throw dimension_mismatch(who + ": outputs vs regions", regions.size(),
                               static_cast<std::size_t>(layers.back().weight.rows()));
    if (mean.size() != scale.size()) throw invalid_argument(who + ": mean and scale differ in size");
    if (mean.size() != 0) {
      if (mean.size() != d)
        throw dimension_mismatch(who + ": standardisation", static_cast<std::size_t>(d),
                                 static_cast<std::size_t>(mean.size()));
      if (!mean.allFinite() || !scale.allFinite()) throw non_finite_value(who + ": non-finite standardisation");
      if ((scale.array() <= 0.0f).any()) throw invalid_argument(who + ": standardisation scale <= 0");
    }
    regions_ = std::move(regions);
    layers_ = std::move(layers);
    mean_ = std::move(mean);
    scale_ = std::move(scale);
    l2_normalize_ = l2_normalize;
    dimension_ = static_cast<std::size_t>(d);
    summary_ = {};
    update_width();
  }

  /// Throws invalid_argument naming the first config value outside its domain.
  static void check_config(const MlpConfig& c) {
    auto bad = [](const std::string& what) { throw invalid_argument("MlpConfig: " + what); };
    for (std::size_t h : c.hidden)
      if (h == 0) bad("hidden width 0");
    if (!(c.learning_rate > 0.0f) || !std::isfinite(c.learning_rate))
      bad("learning_rate " + std::to_string(c.learning_rate));
    if (c.batch_size == 0) bad("batch_size 0");
    if (c.max_epochs == 0) bad("max_epochs 0");
    if (c.patience == 0) bad("patience 0");
    if (!(c.lr_decay > 0.0f && c.lr_decay <= 1.0f)) bad("lr_decay " + std::to_string(c.lr_decay) + " outside (0, 1]");
    if (!(c.min_learning_rate >= 0.0f && c.min_learning_rate <= c.learning_rate))
      bad("min_learning_rate " + std::to_string(c.min_learning_rate) + " outside [0, learning_rate]");
    if (!(c.plateau_threshold >= 0.0f && c.plateau_threshold < 1.0f))
      bad("plateau_threshold " + std::to_string(c.plateau_threshold) + " outside [0, 1)");
    if (!(c.focal_gamma >= 0.0f) || !std::isfinite(c.focal_gamma)) bad("focal_gamma " + std::to_string(c.focal_gamma));
    if (!(c.class_balance_beta >= 0.0f && c.class_balance_beta < 1.0f))
      bad("class_balance_beta " + std::to_string(c.class_balance_beta) + " outside [0, 1)");
    if (!(c.weight_decay >= 0.0f) || !std::isfinite(c.weight_decay))
      bad("weight_decay " + std::to_string(c.weight_decay));
    if (!(c.input_noise >= 0.0f) || !std::isfinite(c.input_noise)) bad("input_noise " + std::to_string(c.input_noise));
  }

  MlpConfig config;  ///< public tunable: used by the next fit()

 private:
  /// What fit() trains on: the distinct regions (ascending), each sample's target index and its
  /// class-balanced weight, the data matrix (D x N) after the optional L2 normalisation and
  /// standardisation, and the standardisation's mean / scale (empty without it).
  struct Prepared {
    std::vector<RegionId> regions;
    std::vector<std::size_t> target;
    std::vector<float> class_weight;
    Eigen::MatrixXf x;
    Eigen::VectorXf mean, scale;
  };

  [[nodiscard]] Prepared prepare(const TrainingSet& s) const {
    Prepared p;
    const std::size_t n = s.size(), d = s.dimension();
    p.regions = s.distinct_regions();
    std::vector<std::size_t> counts(p.regions.size(), 0);
    p.target.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      p.target[i] = static_cast<std::size_t>(std::lower_bound(p.regions.begin(), p.regions.end(), s.regions[i]) -
                                             p.regions.begin());
      ++counts[p.target[i]];
    }
    p.class_weight = detail::class_balanced_weights<float>(counts, config.class_balance_beta);
    p.x.resize(static_cast<Eigen::Index>(d), static_cast<Eigen::Index>(n));
    for (std::size_t i = 0; i < n; ++i)
      p.x.col(static_cast<Eigen::Index>(i)) =
          Eigen::Map<const Eigen::VectorXf>(s.descriptors[i].data(), static_cast<Eigen::Index>(d));
    if (config.l2_normalize)
      for (Eigen::Index i = 0; i < p.x.cols(); ++i) {
        const float nrm = p.x.col(i).norm();
        if (nrm > 0.0f) p.x.col(i) /= nrm;
      }
    if (config.standardize) standardize(p);
    return p;
  }

  static void standardize(Prepared& p) {
    Eigen::MatrixXf& x = p.x;  // a non-dependent name for the member templates below
    const Eigen::VectorXd m = x.cast<double>().rowwise().mean();
    const Eigen::VectorXd var = (x.cast<double>().colwise() - m).array().square().rowwise().mean();
    p.mean = m.cast<float>();
    p.scale.resize(x.rows());
    for (Eigen::Index j = 0; j < p.scale.size(); ++j) {
      const double sd = std::sqrt(var(j));
      p.scale(j) = sd < 1e-6 ? 1.0f : static_cast<float>(sd);
    }
    x = (x.colwise() - p.mean).array().colwise() / p.scale.array();
  }

  /// Adam's moment estimates, one pair per layer, and the step count.
  struct AdamState {
    std::vector<detail::Dense<float>> m1, m2;
    std::uint64_t step = 0;
    explicit AdamState(const std::vector<detail::Dense<float>>& net) : m1(net.size()), m2(net.size()) {
      for (std::size_t l = 0; l < net.size(); ++l) {
        m1[l].weight = Eigen::MatrixXf::Zero(net[l].weight.rows(), net[l].weight.cols());
        m1[l].bias = Eigen::VectorXf::Zero(net[l].bias.size());
        m2[l] = m1[l];
      }
    }
  };

  /// Buffers reused by every batch of a fit.
  struct BatchScratch {
    std::vector<Eigen::MatrixXf> act;
    Eigen::MatrixXf xb, delta, scratch;
    std::vector<std::size_t> tb;
    std::vector<float> wb;
    std::vector<detail::Dense<float>> grads;
  };

  /// The epoch loop: shuffled batches, Adam, plateau decay of the learning rate, the stop rules
  /// (config.max_epochs, config.min_learning_rate). invalid_argument when the loss diverges.
  MlpTrainingSummary train(std::vector<detail::Dense<float>>& net, const Prepared& data, Engine& rng,
                           const ProgressCallback& progress) const {
    const std::size_t n = static_cast<std::size_t>(data.x.cols());
    AdamState adam_state(net);
    BatchScratch b;
    std::vector<std::size_t> order(n);
    std::iota(order.begin(), order.end(), std::size_t{0});
    float lr = config.learning_rate;
    float best = std::numeric_limits<float>::infinity(), last = 0;
    std::size_t bad = 0, epoch = 0;
    while (epoch < config.max_epochs && lr >= config.min_learning_rate) {
      ++epoch;
      shuffle(order, rng);
      double epoch_loss = 0;
      for (std::size_t start = 0; start < n; start += config.batch_size)
        epoch_loss += train_batch(net, data, order, start, lr, rng, adam_state, b);
      last = static_cast<float>(epoch_loss / static_cast<double>(n));
      if (!std::isfinite(last))
        throw invalid_argument("MlpRegionPredictor::fit: the loss diverged at epoch " + std::to_string(epoch) +
                               " (learning rate " + std::to_string(lr) + ")");
      if (last < best * (1.0f - config.plateau_threshold)) {
        best = last;
        bad = 0;
      } else if (++bad >= config.patience) {
        lr *= config.lr_decay;
        bad = 0;
      }
      if (progress) progress({epoch, config.max_epochs, last, best, lr});
    }
    return {epoch, last, best, lr};
  }

  /// One batch (samples order[start, start + batch_size)): forward, focal loss, backward, an Adam
  /// step; returns the batch's loss times its size.
  double train_batch(std::vector<detail::Dense<float>>& net, const Prepared& data,
                     const std::vector<std::size_t>& order, std::size_t start, float lr, Engine& rng, AdamState& st,
                     BatchScratch& b) const {
    const float beta1 = 0.9f, beta2 = 0.999f, eps = 1e-8f;
    const std::size_t n = order.size(), d = static_cast<std::size_t>(data.x.rows());
    const std::size_t bsz = std::min(config.batch_size, n - start);
    b.xb.resize(static_cast<Eigen::Index>(d), static_cast<Eigen::Index>(bsz));
    b.tb.resize(bsz);
    b.wb.resize(bsz);
    for (std::size_t k = 0; k < bsz; ++k) {
      const std::size_t i = order[start + k];
      b.xb.col(static_cast<Eigen::Index>(k)) = data.x.col(static_cast<Eigen::Index>(i));
      b.tb[k] = data.target[i];
      b.wb[k] = data.class_weight[data.target[i]];
    }
    if (config.input_noise > 0)
      for (Eigen::Index e = 0; e < b.xb.size(); ++e) b.xb.data()[e] += config.input_noise * gaussian(rng);
    detail::forward(net, b.xb, b.act);
    const float loss = detail::sigmoid_focal_loss<float>(b.act.back(), b.tb, b.wb, config.focal_gamma, &b.delta);
    detail::backward(net, b.xb, b.act, b.delta, b.grads, b.scratch);
    ++st.step;
    const float c1 = 1.0f - std::pow(beta1, static_cast<float>(st.step));
    const float c2 = 1.0f - std::pow(beta2, static_cast<float>(st.step));
    const float step_size = lr / c1, sqrt_c2 = std::sqrt(c2);
    for (std::size_t l = 0; l < net.size(); ++l) {
      if (config.weight_decay > 0) b.grads[l].weight += config.weight_decay * net[l].weight;
      adam(net[l].weight, b.grads[l].weight, st.m1[l].weight, st.m2[l].weight, beta1, beta2, eps, step_size, sqrt_c2);
      adam(net[l].bias, b.grads[l].bias, st.m1[l].bias, st.m2[l].bias, beta1, beta2, eps, step_size, sqrt_c2);
    }
    return static_cast<double>(loss) * static_cast<double>(bsz);
  }

  // Standard normal by Box-Muller from two of our uniforms (portable across standard libraries).
  static float gaussian(Engine& rng) {
    const double u1 = 1.0 - uniform01d(rng), u2 = uniform01d(rng);
    return static_cast<float>(box_muller(u1, u2));
  }
  template <class M>
  static void adam(M& p, const M& g, M& m, M& v, float b1, float b2, float eps, float step_size, float sqrt_c2) {
    m = b1 * m + (1.0f - b1) * g;
    v = b2 * v + (1.0f - b2) * g.cwiseAbs2();
    p.array() -= step_size * m.array() / (v.array().sqrt() / sqrt_c2 + eps);
  }
  void update_width() noexcept {
    max_width_ = dimension_;
    for (const auto& L : layers_) max_width_ = std::max(max_width_, static_cast<std::size_t>(L.weight.rows()));
  }

  std::vector<RegionId> regions_;
  std::vector<MlpLayer> layers_;
  Eigen::VectorXf mean_, scale_;
  std::size_t dimension_ = 0;
  std::size_t max_width_ = 0;
  bool l2_normalize_ = false;
  MlpTrainingSummary summary_;
};

using MlpRegionPredictor = BasicMlpRegionPredictor<>;
static_assert(TrainableRegionPredictor<MlpRegionPredictor>);

}  // namespace predict
REGIONMEM_END_NAMESPACE
