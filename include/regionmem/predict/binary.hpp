// SPDX-License-Identifier: BSD-3-Clause
// regionmem: binary descriptors (packed bits compared by Hamming distance, as ORB-based and hashing
// place recognisers use) and the region predictor over them.
//
// BinaryDescriptor: a view of `bits` bits packed in 64-bit words, bit i = (words[i / 64] >> (i % 64))
//   & 1; exactly ⌈bits / 64⌉ words, the bits past `bits` in the last word zero (checked: a set
//   padding bit is refused, so two descriptors equal in their bits are equal in their words).
// BinaryTrainingSet: (descriptor, region) samples, one bit count fixed by the first add().
// BinaryKnnRegionPredictor models RegionPredictor with descriptor_type = BinaryDescriptor (the
//   facade then takes BinaryDescriptor in add_keyframe / localize); dimension() is the bit count.
//   fit(s): keeps at most `budget` samples (0: all) exactly as the default predictor does
//     (detail::budget_samples: per region at most max(k, ⌊budget / R⌋), evenly spaced in training
//     order), so its size and prediction cost are bounded by max(budget, R·k) samples.
//   predict(d): h_j = popcount(d XOR sample j); c_j = 1 − 2·h_j / bits (the cosine of the ±1
//     encodings of the two bit strings, the default predictor's similarity on such vectors);
//     s_r = mean of the k largest c_j of region r (the k smallest distances; all of them when r has
//     fewer); score_r = softmax_r(temperature · s_r), in [0, 1] — the default predictor's form.
//   Deterministic; no condition adaptation (no observe()).
// SignBitsRegionPredictor: the binary model behind float descriptors in the sign encoding
//   (d[i] > 0 is bit i), for float-table programs such as the replay (--binarize median).
// binarize_above_median(d, out): the binarisation rule of the replay's binary rows — bit i set
//   when d[i] > the lower median of d's entries (the entry of rank ⌊(D − 1) / 2⌋ in ascending
//   order), so ties at the median are 0.
// Complexity (N = kept samples, W = ⌈bits / 64⌉): fit O(M·W) for M training samples; predict
//   O(N·W + N·k + R) time, R·min(k, N) + R words of scratch (per call); memory per sample W·8 bytes plus
//   its label and region index (the float default: D·4 bytes plus the same).
// Failure modes: a descriptor whose bit count differs from the model's -> dimension_mismatch;
//   the wrong number of words, a set padding bit or 0 bits -> invalid_argument; predict before fit
//   or an empty training set -> invalid_argument; a config value outside its domain ->
//   invalid_argument. Strong guarantee: nothing changes when a member throws.
// Thread-safety: predict() is const and safe to call concurrently; fit() and set_state() need
//   exclusive access.
#pragma once

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "regionmem/core/error.hpp"
#include "regionmem/core/types.hpp"
#include "regionmem/predict/region_predictor.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace predict {

/// Words that hold `bits` packed bits.
[[nodiscard]] constexpr std::size_t binary_words(std::size_t bits) noexcept { return (bits + 63) / 64; }

/// A view of packed bits (see the file comment).
struct BinaryDescriptor {
  std::span<const std::uint64_t> words;
  std::size_t bits = 0;
};

namespace detail {
/// d is well formed: bits > 0, ⌈bits / 64⌉ words, no padding bit set; invalid_argument naming `who`.
template <class Lazy = void>  // a template: compiled only where it is used
void check_binary_words(BinaryDescriptor d, const std::string& who) {
  if (d.bits == 0) throw invalid_argument(who + ": empty binary descriptor (0 bits)");
  if (d.words.size() != binary_words(d.bits))
    throw invalid_argument(who + ": " + std::to_string(d.bits) + " bits are " + std::to_string(binary_words(d.bits)) +
                           " words, got " + std::to_string(d.words.size()));
  if (d.bits % 64 != 0 && (d.words.back() >> (d.bits % 64)) != 0)
    throw invalid_argument(who + ": bits past the bit count " + std::to_string(d.bits) + " are set");
}
/// d fits a model of `bits` bits (0: not fitted -> invalid_argument; another count -> dimension_mismatch).
template <class Lazy = void>  // a template: compiled only where it is used
void check_binary_descriptor(BinaryDescriptor d, std::size_t bits, const std::string& who) {
  if (bits == 0) throw invalid_argument(who + ": the model is not fitted");
  if (d.bits != bits) throw dimension_mismatch(who + ": bit count", bits, d.bits);
  check_binary_words(d, who);
}
}  // namespace detail

/// The replay's binarisation rule (file comment): out (⌈D / 64⌉ words) gets bit i = d[i] > lower
/// median of d. Throws invalid_argument (empty d, wrong out size), non_finite_value; out is
/// unchanged then. O(D).
template <class Lazy = void>  // a template: compiled only where it is used
void binarize_above_median(std::span<const float> d, std::span<std::uint64_t> out) {
  if (d.empty()) throw invalid_argument("binarize_above_median: empty descriptor");
  if (out.size() != binary_words(d.size()))
    throw invalid_argument("binarize_above_median: " + std::to_string(d.size()) + " entries need " +
                           std::to_string(binary_words(d.size())) + " words, got " + std::to_string(out.size()));
  for (float v : d)
    if (!std::isfinite(v)) throw non_finite_value("binarize_above_median: descriptor entry is not finite");
  std::vector<float> sorted(d.begin(), d.end());
  const auto mid = sorted.begin() + static_cast<std::ptrdiff_t>((sorted.size() - 1) / 2);
  std::nth_element(sorted.begin(), mid, sorted.end());
  const float median = *mid;
  std::fill(out.begin(), out.end(), std::uint64_t{0});
  for (std::size_t i = 0; i < d.size(); ++i)
    if (d[i] > median) out[i / 64] |= std::uint64_t{1} << (i % 64);
}

/// (binary descriptor, region) samples for BinaryKnnRegionPredictor::fit; the bit count is fixed
/// by the first add().
struct BinaryTrainingSet {
  std::size_t bits = 0;              ///< 0 while empty
  std::vector<std::uint64_t> words;  ///< sample i: words [i·W, (i + 1)·W), W = binary_words(bits)
  std::vector<RegionId> regions;

  /// Appends one sample. Throws invalid_argument (malformed descriptor, region == no_region),
  /// dimension_mismatch (bit count differs from the first sample's); unchanged then. Amortised O(W).
  void add(BinaryDescriptor d, RegionId region) {
    detail::check_binary_words(d, "BinaryTrainingSet::add");
    if (!regions.empty() && d.bits != bits) throw dimension_mismatch("BinaryTrainingSet::add: bit count", bits, d.bits);
    if (region == no_region) throw invalid_argument("BinaryTrainingSet::add: region is no_region");
    const std::size_t before = words.size();
    words.insert(words.end(), d.words.begin(), d.words.end());
    try {
      regions.push_back(region);
    } catch (...) {
      words.resize(before);
      throw;
    }
    bits = d.bits;
  }
  [[nodiscard]] std::size_t size() const noexcept { return regions.size(); }
  [[nodiscard]] bool empty() const noexcept { return regions.empty(); }
  /// The bit count (0 while empty).
  [[nodiscard]] std::size_t dimension() const noexcept { return empty() ? 0 : bits; }
  /// Sample i (i < size()).
  [[nodiscard]] BinaryDescriptor descriptor(std::size_t i) const noexcept {
    const std::size_t w = binary_words(bits);
    return {std::span<const std::uint64_t>(words).subspan(i * w, w), bits};
  }
  void clear() noexcept {
    words.clear();
    regions.clear();
    bits = 0;
  }
};

/// Tunables of BinaryKnnRegionPredictor (the default predictor's values).
struct BinaryKnnConfig {
  std::size_t k = 3;          ///< neighbours per region averaged into s_r (>= 1)
  float temperature = 20.0f;  ///< softmax sharpness on the similarity 1 − 2h / bits (finite, > 0)
  std::size_t budget = 1024;  ///< samples kept by fit() in all (0: every one); each region keeps >= k
  /// Throws invalid_argument naming the first value outside its domain.
  void validate() const {
    if (k == 0) throw invalid_argument("BinaryKnnConfig: k must be >= 1");
    if (!(temperature > 0.0f) || !std::isfinite(temperature))
      throw invalid_argument("BinaryKnnConfig: temperature must be finite and > 0, got " + std::to_string(temperature));
  }
  friend bool operator==(const BinaryKnnConfig&, const BinaryKnnConfig&) = default;
};

/// A class template only so that its members are compiled where they are used. Use the alias below.
template <class Lazy = void>
class BasicBinaryKnnRegionPredictor {
 public:
  using descriptor_type = BinaryDescriptor;

  explicit BasicBinaryKnnRegionPredictor(BinaryKnnConfig config = {}) : config_(config) { config_.validate(); }

  /// Replaces the model by one fitted to `s`. Throws invalid_argument for an empty or inconsistent
  /// set; strong guarantee.
  void fit(const BinaryTrainingSet& s) {
    const std::string who = "BinaryKnnRegionPredictor::fit";
    if (s.empty()) throw invalid_argument(who + ": empty training set");
    if (s.bits == 0 || s.words.size() != s.size() * binary_words(s.bits))
      throw invalid_argument(who + ": " + std::to_string(s.words.size()) + " words for " + std::to_string(s.size()) +
                             " samples of " + std::to_string(s.bits) + " bits");
    const std::vector<std::size_t> kept = detail::budget_samples(s.regions, config_.k, config_.budget);
    const std::size_t w = binary_words(s.bits);
    std::vector<RegionId> labels(kept.size());
    std::vector<std::uint64_t> words(kept.size() * w);
    for (std::size_t j = 0; j < kept.size(); ++j) {
      labels[j] = s.regions[kept[j]];
      std::copy_n(s.words.begin() + static_cast<std::ptrdiff_t>(kept[j] * w), w,
                  words.begin() + static_cast<std::ptrdiff_t>(j * w));
    }
    BasicBinaryKnnRegionPredictor fitted(config_);
    fitted.install(std::move(labels), s.bits, std::move(words), who);
    *this = std::move(fitted);
  }

  /// Scores of every known region (ascending id), softmax in [0, 1]. Errors: file comment.
  [[nodiscard]] std::vector<ScoredRegion> predict(BinaryDescriptor d) const {
    detail::check_binary_descriptor(d, bits_, "BinaryKnnRegionPredictor::predict");
    // A region holds at most size() samples: k past that changes nothing and must not size the scratch.
    const std::size_t w = binary_words(bits_), r = regions_.size(), k = std::min(config_.k, labels_.size());
    std::vector<std::uint32_t> top(r * k, std::numeric_limits<std::uint32_t>::max());  // per region, ascending
    std::vector<std::uint32_t> filled(r, 0);
    const std::uint64_t* q = d.words.data();
    for (std::size_t i = 0; i < labels_.size(); ++i) {
      const std::uint64_t* x = words_.data() + i * w;
      std::uint32_t h = 0;
      for (std::size_t j = 0; j < w; ++j) h += static_cast<std::uint32_t>(std::popcount(q[j] ^ x[j]));
      const std::size_t c = label_index_[i];
      std::uint32_t* t = top.data() + c * k;
      if (filled[c] < k)
        ++filled[c];
      else if (!(h < t[k - 1]))
        continue;
      std::size_t p = filled[c] - 1;  // insertion into the sorted k smallest distances of region c
      while (p > 0 && t[p - 1] > h) {
        t[p] = t[p - 1];
        --p;
      }
      t[p] = h;
    }
    std::vector<ScoredRegion> out(r);
    float best = -std::numeric_limits<float>::infinity();
    const double scale = 2.0 / static_cast<double>(bits_);
    for (std::size_t c = 0; c < r; ++c) {
      double sum = 0;
      for (std::size_t j = 0; j < filled[c]; ++j) sum += top[c * k + j];
      out[c] = {regions_[c], static_cast<float>(1.0 - scale * sum / static_cast<double>(filled[c]))};
      best = std::max(best, out[c].score);
    }
    detail::softmax_scores(out, best, config_.temperature);
    return out;
  }

  /// The bit count (0: not fitted).
  [[nodiscard]] std::size_t dimension() const noexcept { return bits_; }
  [[nodiscard]] std::size_t size() const noexcept { return labels_.size(); }
  [[nodiscard]] const std::vector<RegionId>& regions() const noexcept { return regions_; }
  [[nodiscard]] const std::vector<RegionId>& labels() const noexcept { return labels_; }
  /// The kept samples' words, sample i at [i·W, (i + 1)·W).
  [[nodiscard]] const std::vector<std::uint64_t>& words() const noexcept { return words_; }
  [[nodiscard]] BinaryDescriptor sample(std::size_t i) const noexcept {
    const std::size_t w = binary_words(bits_);
    return {std::span<const std::uint64_t>(words_).subspan(i * w, w), bits_};
  }
  [[nodiscard]] const BinaryKnnConfig& config() const noexcept { return config_; }
  /// Replaces the tunables (validated; throws invalid_argument, unchanged then). A new k or
  /// temperature applies at once; a new budget at the next fit().
  void set_config(const BinaryKnnConfig& c) {
    c.validate();
    config_ = c;
  }

  /// Installs a model (deserialisation): one label per sample (no no_region), bits > 0, labels.size()
  /// · ⌈bits / 64⌉ words with no padding bit set. Throws invalid_argument; unchanged then.
  void set_state(std::vector<RegionId> labels, std::size_t bits, std::vector<std::uint64_t> words) {
    BasicBinaryKnnRegionPredictor fresh(config_);
    fresh.install(std::move(labels), bits, std::move(words), "BinaryKnnRegionPredictor::set_state");
    *this = std::move(fresh);
  }

 private:
  // Checks and installs; called on a fresh object only (the callers move it in after).
  void install(std::vector<RegionId> labels, std::size_t bits, std::vector<std::uint64_t> words,
               const std::string& who) {
    if (labels.empty()) throw invalid_argument(who + ": no samples");
    if (bits == 0) throw invalid_argument(who + ": 0 bits");
    if (bits > std::numeric_limits<std::uint32_t>::max()) throw invalid_argument(who + ": more than 2^32 - 1 bits");
    const std::size_t w = binary_words(bits);
    if (words.size() / w != labels.size() || words.size() % w != 0)
      throw invalid_argument(who + ": " + std::to_string(words.size()) + " words for " + std::to_string(labels.size()) +
                             " samples of " + std::to_string(bits) + " bits");
    for (std::size_t i = 0; i < labels.size(); ++i) {
      if (labels[i] == no_region) throw invalid_argument(who + ": label no_region");
      detail::check_binary_words({std::span<const std::uint64_t>(words).subspan(i * w, w), bits},
                                 who + ": sample " + std::to_string(i));
    }
    std::vector<RegionId> regions(labels);
    std::sort(regions.begin(), regions.end());
    regions.erase(std::unique(regions.begin(), regions.end()), regions.end());
    label_index_.resize(labels.size());
    for (std::size_t i = 0; i < labels.size(); ++i)
      label_index_[i] =
          static_cast<std::size_t>(std::lower_bound(regions.begin(), regions.end(), labels[i]) - regions.begin());
    regions_ = std::move(regions);
    labels_ = std::move(labels);
    words_ = std::move(words);
    bits_ = bits;
  }

  BinaryKnnConfig config_;
  std::size_t bits_ = 0;
  std::vector<RegionId> regions_, labels_;
  std::vector<std::size_t> label_index_;
  std::vector<std::uint64_t> words_;
};

using BinaryKnnRegionPredictor = BasicBinaryKnnRegionPredictor<>;
static_assert(RegionPredictor<BinaryKnnRegionPredictor>);

/// Packs the signs of d: bit i = d[i] > 0 (out: ⌈D / 64⌉ words, padding zero). O(D); no checks.
template <class Lazy = void>  // a template: compiled only where it is used
void pack_signs(std::span<const float> d, std::span<std::uint64_t> out) noexcept {
  std::fill(out.begin(), out.end(), std::uint64_t{0});
  for (std::size_t i = 0; i < d.size(); ++i)
    if (d[i] > 0.0f) out[i / 64] |= std::uint64_t{1} << (i % 64);
}

/// BinaryKnnRegionPredictor behind float descriptors in the sign encoding (bit i = d[i] > 0, what
/// eval::binarize_appearance writes): for programs whose descriptors are float tables (the
/// replay). predict(d) packs d's signs (dimension() = D floats = bits) and returns the binary
/// model's scores; fit(s) packs every training descriptor the same way. Models
/// TrainableRegionPredictor. A host with packed bits uses BinaryKnnRegionPredictor directly.
/// Errors: those of the float predictors (dimension_mismatch, non_finite_value, invalid_argument
/// before fit or for an empty set); strong guarantee. Cost: the binary model's plus O(D) to pack.
template <class Lazy = void>
class BasicSignBitsRegionPredictor {
 public:
  explicit BasicSignBitsRegionPredictor(BinaryKnnConfig config = {}) : model_(config) {}

  void fit(const TrainingSet& s, const ProgressCallback& progress = {}) {
    detail::check_training_set(s, "SignBitsRegionPredictor::fit");
    const std::size_t d = s.dimension();
    BinaryTrainingSet b;
    b.words.reserve(s.size() * binary_words(d));
    b.regions.reserve(s.size());
    std::vector<std::uint64_t> w(binary_words(d));
    for (std::size_t i = 0; i < s.size(); ++i) {
      pack_signs(s.descriptors[i], w);
      b.add({w, d}, s.regions[i]);
    }
    BasicBinaryKnnRegionPredictor<Lazy> fitted(model_.config());
    fitted.fit(b);
    if (progress) progress({1, 1, 0.0f, 0.0f, 0.0f});  // before the commit: a throwing callback changes nothing
    model_ = std::move(fitted);
  }

  [[nodiscard]] std::vector<ScoredRegion> predict(std::span<const float> d) const {
    detail::check_descriptor(d, dimension(), "SignBitsRegionPredictor::predict");
    std::vector<std::uint64_t> w(binary_words(d.size()));
    pack_signs(d, w);
    return model_.predict({w, d.size()});
  }

  [[nodiscard]] std::size_t dimension() const noexcept { return model_.dimension(); }
  [[nodiscard]] std::size_t size() const noexcept { return model_.size(); }
  [[nodiscard]] const BasicBinaryKnnRegionPredictor<Lazy>& model() const noexcept { return model_; }

 private:
  BasicBinaryKnnRegionPredictor<Lazy> model_;
};

using SignBitsRegionPredictor = BasicSignBitsRegionPredictor<>;
static_assert(TrainableRegionPredictor<SignBitsRegionPredictor>);

}  // namespace predict
REGIONMEM_END_NAMESPACE
