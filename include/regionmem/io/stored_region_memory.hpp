// SPDX-License-Identifier: BSD-3-Clause
// regionmem: io::StoredRegionMemory — a RegionMemory kept in a store. It owns the map and the
// store, has the facade's calls, and commits what each step changed before the step returns;
// io::Store is what it needs of a store (io/sqlite_store.hpp: io::SqliteStore, and io::open_store
// which opens one and returns this wrapper).
//
//   auto rm = io::open_store<Memory>("map.rmdb", params, predictor);  // io/sqlite_store.hpp
//   rm.add_keyframe(node, descriptor); ...; rm.decide(best, verified); // committed on return
//   rm.region_memory();                                               // the facade, read-only
//
// Commit points: the end of every decide(), and every call that changes the state outside a
// keyframe (add_loop_closure, update_poses, flush_stm, set_working_memory, remove_link,
// remove_node, merge_nodes, set_weight, add_weight, localize(), sync()). A commit
// writes what the ChangeLog (change_log.hpp; the RegionMemory's listener while a store is
// attached) recorded since the previous one. Calls that change the state without a commit of
// their own (predictor(), observe(), new_condition(), start_session()) are written by the next one.
//
// A failed commit (the strong guarantee, including the store): the RegionMemory is rebuilt from
// the store — memory and disk are both at the previous commit (a store batching steps per
// transaction: at the previous step, or at its last durable transaction when the batch itself
// failed; io/sqlite_store.hpp) — and the exception propagates (for decide(): the keyframe is gone,
// add it again). The policy's tunables are kept (they are code, not state). If that rebuild fails
// too, the store is detached (has_store() is false) and the map keeps the unsaved state.
// Without a store the wrapper is the plain facade (no commits). Asynchronous loads
// (MemoryParams::load_timeout >= 1) are not stored: attaching a store to such a map throws
// invalid_argument (the store keeps neither the pending loads nor the timeout). localize()'s
// anchor is not stored either (the next localize() without a hypothesis or pose falls back to the
// newest node).
// The wrapper sets the RegionMemory's listener while a store is attached (a host listener set on
// the map before is replaced). Thread-safety: as RegionMemory; the store is not shared.
#pragma once

#include <concepts>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "regionmem/change_log.hpp"
#include "regionmem/region_memory.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io {

/// What StoredRegionMemory needs of a store for a RegionMemory type RM: write what changed since
/// the last commit, durably and atomically (all or nothing: on throw the store is at its previous
/// commit, see flush()), and rebuild the state of the last commit.
template <class RM>
class Store {
 public:
  using log_type = ChangeLog<typename RM::id_type>;
  virtual ~Store() = default;
  /// Writes rm's state as far as `changed` says it changed since the last commit (changed.full:
  /// everything). Throws on failure, the store then at its previous commit.
  virtual void commit(const RM& rm, const log_type& changed) = 0;
  /// The state of the last commit (no listener set).
  [[nodiscard]] virtual RM restore() = 0;
  /// Takes rm as the state of its last commit (StoreSync::already_equal), after checking what it
  /// cheaply can (counts); invalid_argument otherwise.
  virtual void adopt(const RM& rm) = 0;
  /// A store that batches several commits per durable transaction makes them all durable; on
  /// throw it is at its last durable state. No-op for a store that does not batch.
  virtual void flush() {}

 protected:
  Store() = default;
};

/// How a store is attached: write the whole state first, or take it as already holding exactly
/// this state (it was just restored from it).
enum class StoreSync { write_all, already_equal };

/// A RegionMemory RM with its store (see the file comment).
template <class RM>
class StoredRegionMemory {
 public:
  using region_memory_type = RM;
  using store_type = Store<RM>;
  using node_type = typename RM::node_type;
  using id_type = typename RM::id_type;
  using graph_type = typename RM::graph_type;
  using clusterer_type = typename RM::clusterer_type;
  using memory_type = typename RM::memory_type;
  using predictor_type = typename RM::predictor_type;
  using descriptor_type = typename RM::descriptor_type;
  using policy_type = typename RM::policy_type;
  using metric_type = typename RM::metric_type;
  using decision_type = typename RM::decision_type;
  using options_type = typename RM::options_type;
  using Keyframe = typename RM::Keyframe;
  using PoseUpdate = typename RM::PoseUpdate;

  /// The map without a store (attach_store() adds one).
  explicit StoredRegionMemory(RM&& rm) : log_(std::make_unique<ChangeLog<id_type>>()), rm_(std::move(rm)) {
    rm_.set_listener(nullptr);
  }
  /// The map with `store` attached (attach_store()). If writing or adopting the state throws,
  /// nothing is constructed and `rm` is not moved from.
  StoredRegionMemory(RM&& rm, std::unique_ptr<store_type> store, StoreSync sync = StoreSync::write_all)
      : store_(first_commit(rm, std::move(store), sync)),
        log_(std::make_unique<ChangeLog<id_type>>()),
        rm_(std::move(rm)) {
    rm_.set_listener(log_.get());
  }
  StoredRegionMemory(StoredRegionMemory&&) noexcept = default;
  StoredRegionMemory& operator=(StoredRegionMemory&&) noexcept = default;

  /// Attaches a store (replacing one attached before): from now on every step commits. With
  /// write_all it writes the whole state first; with already_equal the store checks it holds
  /// it. Throws invalid_argument (no store; a keyframe is pending; already_equal refused) or
  /// what the write throws; nothing is attached then.
  void attach_store(std::unique_ptr<store_type> store, StoreSync sync = StoreSync::write_all) {
    store = first_commit(rm_, std::move(store), sync);
    log_->clear();
    store_ = std::move(store);
    rm_.set_listener(log_.get());
  }
  /// Detaches the store (the caller may close it: an open batch is committed then, best effort;
  /// sync() first to see an error); the map stays.
  std::unique_ptr<store_type> detach_store() noexcept {
    rm_.set_listener(nullptr);
    log_->clear();
    return std::move(store_);
  }
  [[nodiscard]] bool has_store() const noexcept { return store_ != nullptr; }
  /// The attached store (null: none).
  [[nodiscard]] store_type* store() noexcept { return store_.get(); }
  /// Commits what changed since the last commit (e.g. after a fit through predictor()) and makes
  /// every commit durable (a store that batches steps ends its batch). Errors and guarantee: the
  /// file comment (a failed batch: memory and store at the store's last durable state). No-op
  /// without a store or while a keyframe is pending.
  void sync() {
    if (!rm_.pending()) commit(true);
  }
  /// The map, detached from its store (closed first: see detach_store()).
  [[nodiscard]] RM release() && {
    (void)detach_store();
    return std::move(rm_);
  }
  /// The facade, for every query (const: changes go through the calls below).
  [[nodiscard]] const RM& region_memory() const noexcept { return rm_; }

  // ----- the facade's calls (RegionMemory documents each), committing where the file comment says

  Keyframe add_keyframe(const node_type& node, descriptor_type descriptor, const options_type& opt = {}) {
    return rm_.add_keyframe(node, descriptor, opt);
  }
  Keyframe add_keyframe(const node_type& node, const std::vector<float>& descriptor,
                        const options_type& opt = {}) requires std::same_as<descriptor_type, std::span<const float>> {
    return rm_.add_keyframe(node, descriptor, opt);
  }
  bool add_loop_closure(id_type a, id_type b) {
    const bool added = rm_.add_loop_closure(a, b);
    if (added && !rm_.pending()) commit();
    return added;
  }
  /// The memory step, then the commit. If the step stood and a later part threw (a predictor's
  /// apply()), the step is committed before the exception propagates.
  decision_type decide(std::optional<id_type> highest_hypothesis, bool loop_closure_accepted) {
    const bool was_pending = rm_.pending();
    decision_type d = [&] {
      try {
        return rm_.decide(highest_hypothesis, loop_closure_accepted);
      } catch (...) {
        if (was_pending && !rm_.pending()) commit();
        throw;
      }
    }();
    commit();
    return d;
  }
  void update_poses(std::span<const PoseUpdate> updates) {
    rm_.update_poses(updates);
    if (!rm_.pending()) commit();
  }
  std::vector<id_type> flush_stm() {
    auto moved = rm_.flush_stm();
    commit();
    return moved;
  }
  void set_working_memory(std::span<const id_type> wm) {
    rm_.set_working_memory(wm);
    commit();
  }
  using Removal = typename RM::Removal;
  /// Removals and merges happen between steps (the facade refuses them while a keyframe is
  /// pending): each commits, rewriting the store (a removal shifts its rows).
  Removal remove_link(id_type a, id_type b) {
    auto r = rm_.remove_link(a, b);
    commit();
    return r;
  }
  Removal remove_node(id_type id) {
    auto r = rm_.remove_node(id);
    commit();
    return r;
  }
  Removal merge_nodes(id_type from, id_type into) {
    auto r = rm_.merge_nodes(from, into);
    commit();
    return r;
  }
  /// Weights may change while a keyframe is pending (committed with the step then).
  void set_weight(id_type id, int w) {
    rm_.set_weight(id, w);
    if (!rm_.pending()) commit();
  }
  void add_weight(id_type id, int dw) {
    rm_.add_weight(id, dw);
    if (!rm_.pending()) commit();
  }
  /// Localization mode: the memory step against the fixed map, then the commit (WM, STM, EMA).
  using Localization = typename RM::Localization;
  Localization localize(descriptor_type descriptor,
                        std::optional<typename graph_type::position_type> pose_estimate = std::nullopt,
                        std::optional<id_type> hypothesis = std::nullopt) {
    auto out = rm_.localize(descriptor, pose_estimate, hypothesis);
    commit();
    return out;
  }
  /// Written by the next commit (sync() writes it at once).
  void start_session() noexcept { rm_.start_session(); }
  /// The predictor, e.g. to fit() it; written again by the next commit (read through
  /// std::as_const(rm).predictor() when only reading).
  [[nodiscard]] predictor_type& predictor() noexcept { return rm_.predictor(); }
  [[nodiscard]] const predictor_type& predictor() const noexcept { return rm_.predictor(); }
  void observe(descriptor_type d) { rm_.observe(d); }
  void new_condition() { rm_.new_condition(); }
  /// The policy's tunables (code, not state: not stored).
  [[nodiscard]] policy_type& policy() noexcept { return rm_.policy(); }

  template <class F>
  void for_each_candidate(F&& f) const {
    rm_.for_each_candidate(std::forward<F>(f));
  }
  [[nodiscard]] std::vector<id_type> candidates() const { return rm_.candidates(); }
  [[nodiscard]] std::optional<id_type> previous_keyframe() const noexcept { return rm_.previous_keyframe(); }
  [[nodiscard]] bool pending() const noexcept { return rm_.pending(); }
  [[nodiscard]] const RegionMemoryParams& params() const noexcept { return rm_.params(); }
  [[nodiscard]] const graph_type& graph() const noexcept { return rm_.graph(); }
  [[nodiscard]] const clusterer_type& clusterer() const noexcept { return rm_.clusterer(); }
  [[nodiscard]] const memory_type& memory() const noexcept { return rm_.memory(); }
  [[nodiscard]] const predict::EmaFilter& ema() const noexcept { return rm_.ema(); }
  [[nodiscard]] RegionId region_of(id_type id) const { return rm_.region_of(id); }
  /// RegionMemory::save (the JSON session document; needs io/region_memory_json.hpp).
  void save(const std::string& path) const { rm_.save(path); }

 private:
  static std::unique_ptr<store_type> first_commit(const RM& rm, std::unique_ptr<store_type> store, StoreSync sync) {
    if (!store) throw invalid_argument("StoredRegionMemory::attach_store: no store");
    if (rm.pending())
      throw invalid_argument("StoredRegionMemory::attach_store: a keyframe is pending (call decide() first)");
    if (rm.params().memory.load_timeout != memory::MemoryParams::synchronous)
      throw invalid_argument(
          "StoredRegionMemory::attach_store: the store keeps no pending loads (memory load_timeout " +
          std::to_string(rm.params().memory.load_timeout) + "): asynchronous loads cannot be stored");
    if (sync == StoreSync::write_all) {
      ChangeLog<id_type> all;
      all.full = true;
      store->commit(rm, all);
    } else {
      store->adopt(rm);
    }
    return store;
  }
  void commit(bool durable = false) {
    if (!store_) return;
    try {
      store_->commit(rm_, *log_);
      if (durable) store_->flush();
    } catch (...) {
      rebuild();
      throw;
    }
    log_->clear();
  }
  // After a failed commit: the map becomes the store's last commit; if that fails too, the store
  // is detached and the unsaved state stays.
  void rebuild() noexcept {
    try {
      RM previous = store_->restore();
      previous.policy() = std::move(rm_.policy());
      rm_ = std::move(previous);
      rm_.set_listener(log_.get());
    } catch (...) {
      store_.reset();
      rm_.set_listener(nullptr);
    }
    log_->clear();
  }

  std::unique_ptr<store_type> store_;        // null: none attached
  std::unique_ptr<ChangeLog<id_type>> log_;  // on the heap: rm_ points to it across moves
  RM rm_;                                    // its listener is *log_ while store_ is set
};

}  // namespace io
REGIONMEM_END_NAMESPACE
