// SPDX-License-Identifier: BSD-3-Clause
// regionmem: ChangeListener — what a RegionMemory call changed, reported as it happens — and
// ChangeLog, a listener that records those reports until it is cleared (what an incremental store
// writes at its next commit; io/stored_region_memory.hpp).
//
//   ChangeLog<Id> log;
//   rm.set_listener(&log);        // from now on every mutating call reports into log
//   rm.add_keyframe(...); rm.decide(...);
//   write(log.nodes, log.links, log.changed ...); log.clear();
//
// The events, and what a listener may conclude from each (a call reports every change it makes,
// after it made it, and only once it cannot fail any more, except where stated):
//   node_added(id)            a new node (its row: pose, region, link count, memory columns);
//   link_added(a, b, kind)    a new link; a's and b's link counts changed with it;
//   node_changed(id)          an existing node's pose, region, link count or memory weight changed
//                             (a node may be reported several times);
//   node_removed(id)          a node left the map (its links are reported removed first);
//   link_removed(a, b)        a link left the map; a's and b's link counts changed with it;
//   predictor_changed()       the predictor may have changed as a whole (a fit through the
//                             non-const RegionMemory::predictor(), a continual model's apply());
//   condition_changed()       only the predictor's condition statistics changed (observe(),
//                             new_condition()).
// Not reported, because a listener can find them cheaply: the working memory's WM / STM sets,
// places and stamps (compare them with the previous ones: at most capacity + stm_size nodes; a LTM
// node changes only through a region move, a retrieval or a weight change, and those are
// reported), the EMA, the clusterer's counters, the session chain. A new mutating facade call
// reports each of its changes with these events (see the RegionMemory calls that do).
// Every method is noexcept: a listener that cannot record an event (out of memory) must remember
// that it lost one (ChangeLog sets `full`: its reader then rewrites everything).
// Thread-safety: a listener is called from the thread that calls the RegionMemory.
#pragma once

#include <vector>

#include "regionmem/graph/map_graph.hpp"

REGIONMEM_BEGIN_NAMESPACE

/// Receives what RegionMemory's mutating calls change (see the file comment). Every method does
/// nothing by default, so a listener overrides only the events it needs.
template <class Id>
class ChangeListener {
 public:
  virtual ~ChangeListener() = default;
  virtual void node_added(Id) noexcept {}
  virtual void link_added(Id, Id, LinkKind) noexcept {}
  virtual void node_changed(Id) noexcept {}
  virtual void node_removed(Id) noexcept {}
  virtual void link_removed(Id, Id) noexcept {}
  virtual void predictor_changed() noexcept {}
  virtual void condition_changed() noexcept {}

 protected:
  ChangeListener() = default;
  ChangeListener(const ChangeListener&) = default;
  ChangeListener& operator=(const ChangeListener&) = default;
};

/// A listener that records every event since the last clear() (see the file comment).
template <class Id>
struct ChangeLog final : ChangeListener<Id> {
  struct Link {
    Id a, b;
    LinkKind kind;
  };
  struct Pair {
    Id a, b;
  };
  std::vector<Id> nodes;            ///< nodes added, in order
  std::vector<Link> links;          ///< links added, in order (their endpoints' counts changed)
  std::vector<Id> changed;          ///< existing nodes whose pose, region, link count or weight changed
  std::vector<Id> removed_nodes;    ///< nodes removed, in order
  std::vector<Pair> removed_links;  ///< links removed, in order (their endpoints' counts changed)
  bool predictor = false;           ///< the predictor may have changed
  bool condition = false;           ///< only its condition statistics changed
  bool full = false;                ///< an event was lost (out of memory): rewrite everything

  void node_added(Id v) noexcept override {
    record([&] { nodes.push_back(v); });
  }
  void link_added(Id a, Id b, LinkKind k) noexcept override {
    record([&] { links.push_back({a, b, k}); });
  }
  void node_changed(Id v) noexcept override {
    record([&] { changed.push_back(v); });
  }
  void node_removed(Id v) noexcept override {
    record([&] { removed_nodes.push_back(v); });
  }
  void link_removed(Id a, Id b) noexcept override {
    record([&] { removed_links.push_back({a, b}); });
  }
  void predictor_changed() noexcept override { predictor = true; }
  void condition_changed() noexcept override { condition = true; }

  /// True when no event was recorded since the last clear().
  [[nodiscard]] bool empty() const noexcept {
    return nodes.empty() && links.empty() && changed.empty() && removed_nodes.empty() && removed_links.empty() &&
           !predictor && !condition && !full;
  }
  /// Forgets every event (keeps the capacity: no allocation once warm).
  void clear() noexcept {
    nodes.clear();
    links.clear();
    changed.clear();
    removed_nodes.clear();
    removed_links.clear();
    predictor = condition = full = false;
  }

 private:
  template <class F>
  void record(F&& f) noexcept {
    try {
      f();
    } catch (...) {
      full = true;
    }
  }
};

REGIONMEM_END_NAMESPACE
