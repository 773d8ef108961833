// SPDX-License-Identifier: BSD-3-Clause
// regionmem: RegionTable<V>, a deterministic open-addressing map RegionId -> V (internal to the
// memory manager: one record per region without a heap node per entry).
//
// Invariants: at most 7/8 of the slots in use; the capacity is a power of two; the key no_region
// marks a free slot and cannot be stored. Complexity O(1) expected per call. Failure modes:
// try_emplace may throw std::bad_alloc and then changes nothing; find / erase / swap never throw.
// Thread-safety: const members may run concurrently; mutation needs external locking.
#pragma once

#include <bit>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include "regionmem/core/assert.hpp"
#include "regionmem/core/types.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace memory::detail {

/// RegionId -> V in one array: open addressing with linear probing, a power-of-two capacity, load
/// at most 7/8, Fibonacci hashing (no per-process seed: deterministic) and backward-shift erase.
/// No heap node per region (a std::unordered_map pays a node and a bucket pointer per entry). The
/// key no_region cannot be stored (it marks free slots). Complexity O(1) expected per call.
/// try_emplace may allocate: a rehash fills a new array before it replaces the old one, so on
/// throw nothing changed; it invalidates pointers into the table, as erase does. find and erase
/// never allocate or throw.
template <class V>
class RegionTable {
 public:
  [[nodiscard]] std::size_t size() const noexcept { return size_; }
  [[nodiscard]] V* find(RegionId r) noexcept { return const_cast<V*>(std::as_const(*this).find(r)); }
  [[nodiscard]] const V* find(RegionId r) const noexcept {
    if (slots_.empty() || r == no_region) return nullptr;
    for (std::size_t i = home(r, shift_);; i = (i + 1) & mask()) {
      if (slots_[i].key == r) return &slots_[i].value;
      if (slots_[i].key == no_region) return nullptr;
    }
  }
  /// The entry of r, value-initialised when absent (second: it was created).
  std::pair<V*, bool> try_emplace(RegionId r) {
    REGIONMEM_ASSERT(r != no_region, "RegionTable: no_region is not a key");
    if (V* v = find(r)) return {v, false};
    if ((size_ + 1) * 8 > slots_.size() * 7) rehash(slots_.empty() ? 16 : 2 * slots_.size());
    std::size_t i = home(r, shift_);
    while (slots_[i].key != no_region) i = (i + 1) & mask();
    slots_[i].key = r;
    slots_[i].value = V{};
    ++size_;
    return {&slots_[i].value, true};
  }
  /// Removes r (no-op when absent).
  void erase(RegionId r) noexcept {
    if (slots_.empty() || r == no_region) return;
    std::size_t i = home(r, shift_);
    while (slots_[i].key != r) {
      if (slots_[i].key == no_region) return;
      i = (i + 1) & mask();
    }
    // Backward shift: pull later entries of the probe run into the hole unless their home lies
    // cyclically in (hole, position].
    for (std::size_t j = (i + 1) & mask(); slots_[j].key != no_region; j = (j + 1) & mask()) {
      const std::size_t k = home(slots_[j].key, shift_);
      const bool stays = i <= j ? (i < k && k <= j) : (i < k || k <= j);
      if (!stays) {
        slots_[i] = slots_[j];
        i = j;
      }
    }
    slots_[i] = Slot{};
    --size_;
  }
  void swap(RegionTable& o) noexcept {
    slots_.swap(o.slots_);
    std::swap(size_, o.size_);
    std::swap(shift_, o.shift_);
  }
  [[nodiscard]] std::size_t memory_bytes() const noexcept { return slots_.capacity() * sizeof(Slot); }

 private:
  struct Slot {
    RegionId key = no_region;
    V value{};
  };
  [[nodiscard]] std::size_t mask() const noexcept { return slots_.size() - 1; }
  [[nodiscard]] static std::size_t home(RegionId r, unsigned shift) noexcept {
    return static_cast<std::size_t>((std::uint64_t{r} * 0x9E3779B97F4A7C15ull) >> shift);
  }
  void rehash(std::size_t n) {
    std::vector<Slot> fresh(n);  // may throw: nothing changed yet
    const auto shift = static_cast<unsigned>(64 - std::countr_zero(n));
    for (const Slot& s : slots_) {
      if (s.key == no_region) continue;
      std::size_t i = home(s.key, shift);
      while (fresh[i].key != no_region) i = (i + 1) & (n - 1);
      fresh[i] = s;
    }
    slots_.swap(fresh);
    shift_ = shift;
  }

  std::vector<Slot> slots_;
  std::size_t size_ = 0;
  unsigned shift_ = 64;
};

}  // namespace memory::detail
REGIONMEM_END_NAMESPACE
