// SPDX-License-Identifier: BSD-3-Clause
// regionmem: RegionMemory — the per-keyframe loop in one object. It owns the map graph, the
// scattering clusterer, the region predictor with its EMA, and the working memory, and runs them
// in the order the paper's method needs (Scucchia & Maltoni, §3–§5):
//
//   const auto& kf = rm.add_keyframe(node, descriptor);  // graph + odometry link, regions, scores
//   rm.for_each_candidate(...);                          // the host's loop search over WM only
//   if (verified) rm.add_loop_closure(best, node.id);    // link + the regions it changes
//   const auto d = rm.decide(best, verified);            // the memory step: what to load / park
//
// The four pieces stay usable one by one (graph(), clusterer(), predictor(), memory()) for hosts
// that wire them differently; RegionMemory only fixes the order and keeps them consistent.
//
// Keyframes. add_keyframe() links the new node to the previous keyframe of the session with an
// odometry link (ids need not be consecutive); start_session() starts a new chain. Between
// add_keyframe() and decide() the keyframe is pending: add_loop_closure() folds the clusterer's
// changes into the pending step; outside a keyframe they reach the memory at once.
//
// Localization mode. localize() runs one query against a fixed map (prediction, EMA, the memory
// step on an anchor node) and adds no node. Asynchronous loads (params.memory.load_timeout >= 1):
// decide() returns its loads as pending; confirm_loaded() / load_failed() report them.
//
// Region labelling. `clustering` (default): the clusterer places each node and moves nodes when a
// loop closure joins regions (paper §3). `prediction`: no clusterer runs; a node's region is the
// argmax of the smoothed prediction, or the region the host names (KeyframeOptions::region) —
// the paper's evaluation pass, whose predictor knows the regions of an earlier exploration.
//
// Predictor. Scores are predictor.predict(descriptor) smoothed by the EMA (paper §4). A predictor
// that is not ready (dimension() == 0, or size() == 0 for models with a size(), e.g. the
// continual model before its first sample) gives no scores and leaves the EMA as it was. A
// predictor with apply(const RegionChanges&) (the continual model) receives every region change.
//
// Errors (the object is unchanged — strong guarantee — unless stated):
//   add_keyframe: duplicate_id, non_finite_value (pose), dimension_mismatch / non_finite_value
//     (descriptor), invalid_argument (a keyframe is pending; a region option in clustering mode;
//     scores the EMA refuses);
//   add_loop_closure: unknown_id, invalid_argument (self-link); returns false, changing nothing,
//     when the two nodes are already linked (e.g. consecutive keyframes);
//   decide: invalid_argument (no keyframe pending; accepted without a hypothesis; a hypothesis
//     that is not a WM candidate), plus what WorkingMemory::step throws. After the memory step a
//     predictor's apply() runs; if it throws (allocation failure), the step stands.
//   remove_link / remove_node / merge_nodes: unknown_id, invalid_argument (no such link; from ==
//     into; a keyframe is pending: removals and merges happen between steps, after decide());
//   set_weight / add_weight: unknown_id (a node the memory does not track, e.g. the pending
//     keyframe), invalid_argument (a weight below 0 or past INT_MAX); allowed while pending.
// If allocation fails inside add_loop_closure (or a removal) after the clusterer changed, the link
// stays (resp. goes) and the exception propagates (the memory does not see the changes until the
// next successful call).
//
// Removal and rehearsal. remove_link takes back a link (a rejected loop closure), remove_node a
// node (a culled keyframe), merge_nodes(from, into) is RTAB-Map's rehearsal merge (into keeps its
// id, inherits from's links, weight(into) += weight(from) + 1). Each returns a Removal: the links
// and node gone, the links added, and the region changes (a region split in its connected parts,
// a region emptied), which the memory and the predictor have already filed. Ids stay stable; a
// removed node's id is retired. The listener hears link_removed / node_removed (io::
// StoredRegionMemory then rewrites its store at the commit).
//
// Complexity per keyframe: the clusterer's O(|C|·degree), the predictor, O(R) for the EMA, the
// memory step (see memory/working_memory.hpp); independent of the map size for the shipped parts.
// Thread-safety: one RegionMemory per map; const members may run concurrently.
// Saving and loading the whole state: regionmem/io/region_memory_json.hpp (save(), load()).
// Changes: every mutating call reports what it changed to the listener (set_listener,
// change_log.hpp). A store keeps itself up to date that way: io::StoredRegionMemory
// (io/stored_region_memory.hpp) owns a RegionMemory and a store, and commits at each step.
#pragma once

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "regionmem/change_log.hpp"
#include "regionmem/clustering/changes.hpp"
#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/graph/map_graph.hpp"
#include "regionmem/io/session_parts.hpp"
#include "regionmem/memory/policies.hpp"
#include "regionmem/memory/working_memory.hpp"
#include "regionmem/metric/distance.hpp"
#include "regionmem/predict/ema.hpp"
#include "regionmem/predict/region_predictor.hpp"

REGIONMEM_BEGIN_NAMESPACE

/// Who gives a new node its region (see the file comment).
enum class RegionLabelling { clustering, prediction };

/// Parameters of a RegionMemory: the clusterer's, the memory's, the EMA's, the labelling.
struct RegionMemoryParams {
  clustering::ScatteringParams clustering{};
  memory::MemoryParams memory{};
  float ema_alpha = 0.9f;  ///< weight of the newest prediction, in (0, 1] (paper: 0.9)
  RegionLabelling labelling = RegionLabelling::clustering;
  void validate() const {
    clustering.validate();
    memory.validate();
    if (!(ema_alpha > 0.0f && ema_alpha <= 1.0f))
      throw invalid_argument("RegionMemoryParams: ema_alpha " + std::to_string(ema_alpha) + " is outside (0, 1]");
  }
};

/// Options of one add_keyframe() call.
template <class Id>
struct KeyframeOptions {
  /// Link the node to the previous keyframe of the session with an odometry link.
  bool link_previous = true;
  /// prediction labelling only: the node's region, known to the host (e.g. a session mapped
  /// before); none = the argmax of the smoothed prediction.
  std::optional<RegionId> region{};
};

namespace detail {
template <class P>
[[nodiscard]] bool predictor_ready(const P& p) {
  if (p.dimension() == 0) return false;
  if constexpr (requires {
                  { p.size() } -> std::convertible_to<std::size_t>;
                })
    return p.size() > 0;
  return true;
}
inline void append_changes_to(auto& into, const auto& c) {
  into.created.insert(into.created.end(), c.created.begin(), c.created.end());
  into.assigned.insert(into.assigned.end(), c.assigned.begin(), c.assigned.end());
  into.moved.insert(into.moved.end(), c.moved.begin(), c.moved.end());
  into.removed.insert(into.removed.end(), c.removed.begin(), c.removed.end());
}
}  // namespace detail

template <GraphNode Node, predict::RegionPredictor Predictor, class Policy = memory::RegionPolicy,
          class Metric = Euclidean>
class RegionMemory {
 public:
  using node_type = Node;
  using id_type = node_id_t<Node>;
  using graph_type = MapGraph<Node>;
  using clusterer_type = clustering::ScatteringClusterer<graph_type, Metric>;
  using memory_type = memory::WorkingMemory<graph_type, Policy>;
  using predictor_type = Predictor;
  /// What the descriptor-taking calls take: the predictor's predict::descriptor_t (a float span
  /// unless the predictor declares a descriptor_type, e.g. packed bits).
  using descriptor_type = predict::descriptor_t<Predictor>;
  using policy_type = Policy;
  using metric_type = Metric;
  using changes_type = RegionChanges<id_type>;
  using decision_type = memory::Decision<id_type>;
  using options_type = KeyframeOptions<id_type>;

  /// What add_keyframe() produced (a view: valid until the next call that changes or moves the
  /// RegionMemory).
  struct Keyframe {
    id_type node;                          ///< the new node
    const changes_type& changes;           ///< region changes of this keyframe so far
    std::span<const ScoredRegion> scores;  ///< smoothed region scores (empty: predictor not ready)
  };

  /// An empty map. Throws invalid_argument for invalid parameters.
  explicit RegionMemory(RegionMemoryParams params = {}, Predictor predictor = Predictor(), Policy policy = Policy(),
                        Metric metric = Metric())
      : params_((params.validate(), params)),
        graph_(std::make_unique<graph_type>()),
        clusterer_(std::make_unique<clusterer_type>(*graph_, params.clustering, std::move(metric))),
        predictor_(std::move(predictor)),
        ema_(params.ema_alpha),
        next_ema_(params.ema_alpha),
        memory_(std::make_unique<memory_type>(*graph_, params.memory, std::move(policy))) {}

  /// Takes over a map built without a working memory (e.g. explored with unbounded search): every
  /// node of `graph` enters the memory in insertion order with its region in `clusterer` (which
  /// must be over `graph`) and the smoothed scores of descriptor_of(id), exactly as if it had been
  /// driven; the next keyframe links to the newest node. Clustering labelling. O(n · step).
  template <class DescriptorOf>
  [[nodiscard]] static RegionMemory adopt(RegionMemoryParams params, std::unique_ptr<graph_type> graph,
                                          std::unique_ptr<clusterer_type> clusterer, Predictor predictor,
                                          DescriptorOf&& descriptor_of, Policy policy = Policy()) {
    params.labelling = RegionLabelling::clustering;
    params.validate();
    if (!graph || !clusterer || &clusterer->graph() != graph.get())
      throw invalid_argument("RegionMemory::adopt: the clusterer must be over the given graph");
    RegionMemory rm(std::move(params), std::move(graph), std::move(clusterer), std::move(predictor), std::move(policy));
    std::vector<bool> announced;
    const graph_type& g = *rm.graph_;
    for (std::size_t i = 0; i < g.size(); ++i) {
      if (!g.alive_at(static_cast<typename graph_type::index_type>(i))) continue;
      const id_type v = g.id_at(static_cast<typename graph_type::index_type>(i));
      changes_type ch;
      const RegionId r = rm.clusterer_->region_of(v);
      if (r >= announced.size()) announced.resize(r + 1, false);
      if (!announced[r]) {
        announced[r] = true;
        ch.created.push_back(r);
      }
      ch.assigned.push_back({v, r});
      std::span<const ScoredRegion> scores;
      if (detail::predictor_ready(rm.predictor_)) scores = rm.ema_.update(rm.predictor_.predict(descriptor_of(v)));
      (void)rm.memory_->step(memory::StepInput<id_type>(v, ch).with_scores(scores));
    }
    if (g.size() > 0) rm.previous_ = g.id_at(static_cast<typename graph_type::index_type>(g.size() - 1));
    return rm;
  }

  RegionMemory(RegionMemory&&) noexcept = default;
  RegionMemory& operator=(RegionMemory&&) noexcept = default;

  /// Adds a keyframe: the node (its pose in the host's current map estimate), an odometry link to
  /// the previous keyframe of the session, its region(s) and the smoothed prediction of
  /// `descriptor`. Then search for_each_candidate() and call decide(). Errors: file comment.
  Keyframe add_keyframe(const Node& node, descriptor_type descriptor, const options_type& opt = {}) {
    const id_type id = node_traits<Node>::id(node);
    if (pending_)
      throw invalid_argument("RegionMemory::add_keyframe: keyframe " +
                             std::to_string(static_cast<long long>(*pending_)) +
                             " is still pending (call decide() first)");
    if (graph_->contains(id)) throw duplicate_id("node", static_cast<std::int64_t>(id));
    if (opt.region && params_.labelling == RegionLabelling::clustering)
      throw invalid_argument(
          "RegionMemory::add_keyframe: a region option needs prediction labelling (the clusterer places nodes)");
    if (opt.region && *opt.region == no_region)
      throw invalid_argument("RegionMemory::add_keyframe: region option is no_region");
    const bool ready = detail::predictor_ready(predictor_);
    if (ready) {
      next_ema_ = ema_;  // into existing capacity: no allocation once warm
      next_ema_.update(predictor_.predict(descriptor));
    }
    const auto& scores = ready ? next_ema_.scores() : ema_.scores();
    changes_.created.clear();
    changes_.assigned.clear();
    changes_.moved.clear();
    changes_.removed.clear();
    graph_->add_node(node);  // duplicate_id / non_finite_value: nothing changed yet
    try {
      if (opt.link_previous && previous_ && graph_->contains(*previous_))
        (void)graph_->add_link(*previous_, id, LinkKind::odometry);
      if (params_.labelling == RegionLabelling::clustering) {
        changes_ = clusterer_->add_node(id);
      } else {
        std::optional<RegionId> r = opt.region;
        if (!r && !scores.empty()) r = std::min_element(scores.begin(), scores.end(), more_likely)->region;
        if (r) {
          if (*r >= announced_.size()) announced_.resize(*r + 1, false);
          if (!announced_[*r]) changes_.created.push_back(*r);
          changes_.assigned.push_back({id, *r});
        }
      }
    } catch (...) {
      graph_->undo_add_node();
      throw;
    }
    if (ready) std::swap(ema_, next_ema_);
    pending_ = id;
    const bool linked = opt.link_previous && previous_ && graph_->contains(*previous_);
    const id_type linked_to = linked ? *previous_ : id;
    previous_ = id;
    scored_ = ready;
    if (listener_) {
      listener_->node_added(id);
      if (linked) listener_->link_added(linked_to, id, LinkKind::odometry);
      for (const auto& m : changes_.moved) listener_->node_changed(m.node);
    }
    return Keyframe{id, changes_, step_scores()};
  }
  Keyframe add_keyframe(const Node& node, const std::vector<float>& descriptor,
                        const options_type& opt = {}) requires std::same_as<descriptor_type, std::span<const float>> {
    return add_keyframe(node, std::span<const float>(descriptor), opt);
  }

  /// Calls f(id) for every loop-closure candidate (the WM), oldest first.
  template <class F>
  void for_each_candidate(F&& f) const {
    memory_->for_each_candidate(std::forward<F>(f));
  }
  [[nodiscard]] std::vector<id_type> candidates() const { return memory_->candidates(); }

  /// Adds a verified loop closure a–b (either order): a loop link, and in clustering labelling
  /// the clusterer's moves (paper §3: the revisit may join the old place's region). Returns false
  /// and changes nothing when the nodes are already linked. Errors: file comment.
  bool add_loop_closure(id_type a, id_type b) {
    if (!graph_->add_link(a, b, LinkKind::loop_closure)) return false;  // unknown_id / self-link: unchanged
    if (params_.labelling == RegionLabelling::prediction) {
      if (listener_) listener_->link_added(a, b, LinkKind::loop_closure);
      return true;
    }
    changes_type ch;
    try {
      ch = clusterer_->add_link(a, b);
    } catch (...) {
      graph_->undo_add_link(a, b);
      throw;
    }
    if (listener_) {
      listener_->link_added(a, b, LinkKind::loop_closure);
      for (const auto& m : ch.moved) listener_->node_changed(m.node);
    }
    if (pending_)
      detail::append_changes_to(changes_, ch);
    else {
      memory_->apply_region_changes(ch);
      if constexpr (requires { predictor_.apply(ch); }) {
        predictor_.apply(ch);
        if (listener_) listener_->predictor_changed();
      }
    }
    return true;
  }

  /// Closes the pending keyframe: the memory step with the host's highest hypothesis (the most
  /// similar WM candidate, even below the acceptance threshold) and whether a closure was accepted.
  /// Returns what to load from and park in the host's storage. Errors: file comment.
  decision_type decide(std::optional<id_type> highest_hypothesis, bool loop_closure_accepted) {
    if (!pending_) throw invalid_argument("RegionMemory::decide: no keyframe is pending (call add_keyframe first)");
    if (loop_closure_accepted && !highest_hypothesis)
      throw invalid_argument("RegionMemory::decide: a loop closure was accepted but no hypothesis is given");
    decision_type d = memory_->step(memory::StepInput<id_type>(*pending_, changes_)
                                        .with_hypothesis(highest_hypothesis)
                                        .with_scores(step_scores())
                                        .with_loop_closure(loop_closure_accepted));
    pending_.reset();
    for (RegionId r : changes_.created) {
      if (r >= announced_.size()) announced_.resize(r + 1, false);
      announced_[r] = true;
    }
    if constexpr (requires { predictor_.apply(changes_); }) {
      if (params_.labelling == RegionLabelling::clustering) {
        if (listener_) listener_->predictor_changed();  // before apply(): if apply throws, the step stands
        predictor_.apply(changes_);
      }
    }
    return d;
  }

  // ---- localization mode (a fixed map: RTAB-Map's Mem/IncrementalMemory=false) ----

  /// What localize() produced.
  struct Localization {
    decision_type decision;                ///< the memory step's moves (nothing enters WM from STM)
    std::vector<id_type> candidates;       ///< WM after the step, pending loads excluded: search these
    std::span<const ScoredRegion> scores;  ///< the smoothed prediction (valid until the next call)
    id_type anchor;                        ///< the node the step stood on
  };
  /// One query against the fixed map, adding no node: predicts and smooths the descriptor's region
  /// scores (as add_keyframe does), then runs the memory step (WorkingMemory::localize_step) on an
  /// anchor — `hypothesis` when given (the host's best match of the previous query: its feedback
  /// drives hypothesis retrieval, and it is the step's highest hypothesis), else the map node
  /// nearest `pose_estimate` (a scan of the map, O(n), made only without a hypothesis), else the
  /// previous anchor, else the newest
  /// node — and returns the candidates for this query's search: the loads of this step are among
  /// them when loads are synchronous. Errors, nothing changed: invalid_argument (a keyframe is
  /// pending; the memory knows no node; a hypothesis that is not a candidate), unknown_id,
  /// dimension_mismatch / non_finite_value (descriptor), non_finite_value (pose estimate), what the
  /// memory step throws.
  Localization localize(descriptor_type descriptor,
                        std::optional<typename graph_type::position_type> pose_estimate = std::nullopt,
                        std::optional<id_type> hypothesis = std::nullopt) {
    if (pending_) throw invalid_argument("RegionMemory::localize: a keyframe is pending (call decide() first)");
    if (memory_->size() == 0) throw invalid_argument("RegionMemory::localize: the map is empty");
    const id_type anchor = localization_anchor(pose_estimate, hypothesis);
    const bool ready = detail::predictor_ready(predictor_);
    if (ready) {
      next_ema_ = ema_;
      next_ema_.update(predictor_.predict(descriptor));
    }
    const auto& scores = ready ? next_ema_.scores() : ema_.scores();
    Localization out{memory_->localize_step(memory::StepInput<id_type>(anchor)
                                                .with_hypothesis(hypothesis)
                                                .with_scores(ready ? std::span<const ScoredRegion>(scores)
                                                                   : std::span<const ScoredRegion>())),
                     {},
                     {},
                     anchor};
    if (ready) std::swap(ema_, next_ema_);
    anchor_ = anchor;
    out.candidates = memory_->candidates();
    out.scores = ready ? std::span<const ScoredRegion>(ema_.scores()) : std::span<const ScoredRegion>();
    return out;
  }
  Localization localize(
      const std::vector<float>& descriptor,
      std::optional<typename graph_type::position_type> pose_estimate = std::nullopt,
      std::optional<id_type> hypothesis = std::nullopt) requires std::same_as<descriptor_type, std::span<const float>> {
    return localize(std::span<const float>(descriptor), pose_estimate, hypothesis);
  }

  // ---- asynchronous loads (params.memory.load_timeout >= 1; memory/params.hpp) ----
  // decide() returns the nodes to load (Decision::retrieved) as pending loads: in WM, never
  // candidates, until the host reports each outcome here (any time its call sequence allows, also
  // between add_keyframe() and decide()). Decision::expired lists the loads that timed out.

  /// The pending loads, oldest first.
  [[nodiscard]] std::vector<id_type> pending_loads() const { return memory_->pending_loads(); }
  /// True when the node is a pending load (false for any other id: never throws).
  [[nodiscard]] bool is_pending_load(id_type id) const noexcept { return memory_->is_pending(id); }
  /// The host loaded these pending nodes: they are candidates from now on. Throws, changing
  /// nothing: invalid_argument with synchronous loads, for an id that is not a pending load or is
  /// listed twice; unknown_id for an id the memory does not know.
  void confirm_loaded(std::span<const id_type> ids) { memory_->confirm_loaded(ids); }
  /// The host could not load these pending nodes: they go back to LTM. Throws as confirm_loaded.
  void load_failed(std::span<const id_type> ids) { memory_->load_failed(ids); }

  /// A node's new pose in the host's map estimate (after pose-graph optimisation).
  struct PoseUpdate {
    id_type id;
    typename graph_type::position_type position;
    std::optional<double> heading{};  ///< for node types with a heading
  };
  /// Gives regionmem the host's optimised poses: the graph moves the nodes, the regions keep their
  /// members while their statistics follow the new positions (ScatteringClusterer::
  /// refresh_positions), and the memory's position-based parts see the new poses (its spatial
  /// index is re-filed). Allowed while a keyframe is pending (a host may optimise right after a
  /// closure), the pending node included (the memory files it at decide()). Errors, nothing changed: unknown_id, non_finite_value, invalid_argument (an id
  /// twice, a heading for a node type without one). O(k log k + Σ over touched regions C of
  /// |C| · (m_C + 1)) for k updates, m_C of them in C (ScatteringClusterer::refresh_positions),
  /// plus the memory's grid cells for a policy with a spatial index; never O(map). A host passes
  /// only the poses that moved (e.g. by more than its own precision): a pose passed unchanged costs
  /// as much as a moved one.
  void update_poses(std::span<const PoseUpdate> updates) {
    using P = typename graph_type::position_type;
    std::vector<std::pair<id_type, P>> old;
    std::vector<id_type> ids;
    old.reserve(updates.size());
    ids.reserve(updates.size());
    for (const auto& u : updates) {
      const auto& n = graph_->node(u.id);  // unknown_id
      if (!u.position.allFinite())
        throw non_finite_value("RegionMemory::update_poses: node " + std::to_string(static_cast<long long>(u.id)) +
                               ": position is not finite");
      if (u.heading && !std::isfinite(*u.heading))
        throw non_finite_value("RegionMemory::update_poses: node " + std::to_string(static_cast<long long>(u.id)) +
                               ": heading is not finite");
      if (u.heading && !node_has_heading_v<Node>)
        throw invalid_argument("RegionMemory::update_poses: the node type has no heading");
      old.emplace_back(u.id, node_traits<Node>::position(n));
      ids.push_back(u.id);
    }
    {
      auto sorted = ids;
      std::sort(sorted.begin(), sorted.end());
      if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end())
        throw invalid_argument("RegionMemory::update_poses: a node is updated twice");
    }
    std::vector<std::optional<double>> old_heading(updates.size());
    if constexpr (node_has_heading_v<Node>)
      for (std::size_t i = 0; i < updates.size(); ++i)
        old_heading[i] = node_traits<Node>::heading(graph_->node(updates[i].id));
    auto revert_graph = [&] {
      for (std::size_t i = 0; i < updates.size(); ++i) graph_->set_pose(old[i].first, old[i].second, old_heading[i]);
    };
    // The pending keyframe is in the graph and the clusterer but enters the memory only at
    // decide(), which files it at its graph position then: the memory refreshes the others.
    std::vector<std::pair<id_type, P>> old_in_memory, now_in_memory;
    old_in_memory.reserve(updates.size());
    now_in_memory.reserve(updates.size());
    for (std::size_t i = 0; i < updates.size(); ++i) {
      if (pending_ && updates[i].id == *pending_) continue;
      old_in_memory.push_back(old[i]);
      now_in_memory.emplace_back(updates[i].id, updates[i].position);
    }
    for (const auto& u : updates) graph_->set_pose(u.id, u.position, u.heading);  // validated: cannot throw
    try {
      memory_->refresh_positions(old_in_memory);  // strong guarantee of its own
    } catch (...) {
      revert_graph();
      throw;
    }
    try {
      clusterer_->refresh_positions(ids);  // throws only before changing anything
    } catch (...) {
      revert_graph();
      memory_->refresh_positions(now_in_memory);  // files the nodes back at their old positions
      throw;
    }
    if (listener_)
      for (const id_type v : ids) listener_->node_changed(v);
  }

  /// What remove_link / remove_node / merge_nodes did, for the host to apply to its own storage.
  struct Removal {
    std::vector<typename graph_type::Link> removed_links;  ///< links gone (their kind as they were)
    std::vector<typename graph_type::Link> added_links;    ///< merge_nodes: links `into` inherited
    std::optional<id_type> removed_node;                   ///< the node gone (remove_node; merge_nodes' `from`)
    changes_type changes;  ///< region changes (splits, an emptied region), already applied to the memory
  };

  /// Takes back the link a–b (e.g. a loop closure a robust back-end rejected): the graph drops it,
  /// the clusterer drops it from m_tot and splits a region it held together (Removal::changes),
  /// the memory files the changes. Refused while a keyframe is pending (call it after decide()).
  /// Errors, nothing changed: unknown_id, invalid_argument (no link a–b; a keyframe pending).
  /// O(deg(a) + deg(b)) plus the clusterer's O(|C|·degree + |C|·k) for the region C of a and b.
  Removal remove_link(id_type a, id_type b) {
    refuse_pending("remove_link");
    Removal out;
    out.removed_links.reserve(1);
    const auto token = graph_->remove_link(a, b);  // unknown_id / invalid_argument: unchanged
    out.removed_links.push_back({a, b, token.kind});
    if (params_.labelling == RegionLabelling::clustering) {
      try {
        out.changes = clusterer_->remove_link(a, b);
      } catch (...) {
        graph_->undo_remove_link(token);
        throw;
      }
    }
    if (listener_) listener_->link_removed(a, b);
    file_removal(out.changes);
    return out;
  }

  /// Removes node `id` (e.g. a culled keyframe) and its links: it leaves its place in the memory (a
  /// WM node frees its slot), its region (a region it held together splits; a region it was the
  /// last of is removed), and the graph keeps its index reserved (its id is retired). When it was
  /// the previous keyframe, the next keyframe links to the newest node left (as after a load).
  /// Refused while a
  /// keyframe is pending. Errors, nothing changed: unknown_id, invalid_argument (pending).
  /// O(Σ degrees of it and its neighbours) plus the clusterer's cost for its region and the
  /// memory's O(|STM|) / O(log W).
  Removal remove_node(id_type id) {
    refuse_pending("remove_node");
    Removal out;
    return remove_with(id, std::nullopt, out);
  }

  /// RTAB-Map's rehearsal merge: node `from` (e.g. a new keyframe similar enough to the previous
  /// one) goes into `into`, which keeps its id, inherits every link of `from` it did not have
  /// (same kind) and gains weight(from) + 1; `from` is then removed as remove_node does (when it
  /// was the previous keyframe, the next links to the newest node left: `into` for a rehearsal of
  /// the newest keyframe into the one before). Refused while a keyframe is
  /// pending (merge after decide()). Errors, nothing changed: unknown_id, invalid_argument (from ==
  /// into, pending, a weight that would overflow). Cost: remove_node's plus O(deg(from) ·
  /// deg(into)) to inherit the links.
  Removal merge_nodes(id_type from, id_type into) {
    refuse_pending("merge_nodes");
    if (from == into)
      throw invalid_argument("RegionMemory::merge_nodes: node " + std::to_string(static_cast<long long>(from)) +
                             " merged into itself");
    if (!graph_->contains(from)) throw unknown_id("node", static_cast<std::int64_t>(from));
    if (!graph_->contains(into)) throw unknown_id("node", static_cast<std::int64_t>(into));
    Removal out;
    return remove_with(from, into, out);
  }

  /// Sets a node's rehearsal weight (RTAB-Map's transfer order: lower weight leaves WM first).
  /// Errors, nothing changed: unknown_id (the memory does not track it, e.g. the pending keyframe),
  /// invalid_argument (w < 0). O(log W).
  void set_weight(id_type id, int w) {
    memory_->set_weight(id, w);
    if (listener_) listener_->node_changed(id);
  }
  /// Adds dw to a node's weight; errors as set_weight (and a weight leaving [0, INT_MAX]).
  void add_weight(id_type id, int dw) {
    memory_->add_weight(id, dw);
    if (listener_) listener_->node_changed(id);
  }

  /// The next keyframe starts a new odometry chain (a new session, or tracking was lost).
  void start_session() noexcept { previous_.reset(); }
  /// The keyframe the next one links to (none: a new chain starts).
  [[nodiscard]] std::optional<id_type> previous_keyframe() const noexcept { return previous_; }
  /// Moves every STM node into WM (e.g. when a mapped session ends). Returns them, oldest first.
  std::vector<id_type> flush_stm() {
    if (pending_) throw invalid_argument("RegionMemory::flush_stm: a keyframe is pending (call decide() first)");
    return memory_->flush_stm();
  }
  /// Makes WM exactly `wm` (WorkingMemory::set_working_memory: every other WM node goes to LTM,
  /// listed LTM nodes come to WM), e.g. to start a session with the previous one's last N nodes.
  /// Throws invalid_argument while a keyframe is pending or for an STM node, unknown_id for a node
  /// the memory does not track; strong guarantee.
  void set_working_memory(std::span<const id_type> wm) {
    if (pending_)
      throw invalid_argument("RegionMemory::set_working_memory: a keyframe is pending (call decide() first)");
    memory_->set_working_memory(wm);
  }

  [[nodiscard]] bool pending() const noexcept { return pending_.has_value(); }
  [[nodiscard]] const RegionMemoryParams& params() const noexcept { return params_; }
  [[nodiscard]] const graph_type& graph() const noexcept { return *graph_; }
  [[nodiscard]] const clusterer_type& clusterer() const noexcept { return *clusterer_; }
  [[nodiscard]] const memory_type& memory() const noexcept { return *memory_; }
  /// The memory's policy: its parts are public tunables (memory.policy.part<...>()).
  [[nodiscard]] Policy& policy() noexcept { return memory_->policy; }
  [[nodiscard]] const Predictor& predictor() const noexcept { return predictor_; }
  /// The predictor, e.g. to fit() it after exploring or to add() samples to a continual model.
  /// A refit may change the regions it scores; the EMA keeps its state (regions the new model
  /// does not score leave the EMA at the next keyframe).
  /// Reports predictor_changed() to the listener (a store writes the predictor again at its next
  /// commit): read through std::as_const(rm).predictor() when only reading.
  [[nodiscard]] Predictor& predictor() noexcept {
    if (listener_) listener_->predictor_changed();
    return predictor_;
  }
  /// Feeds a predictor that adapts to the condition (predict::DefaultRegionPredictor::observe) an
  /// unlabelled descriptor of the current condition; a no-op for a predictor without observe(),
  /// and before the predictor is fitted (fit() starts from the training condition anyway). Prefer
  /// it to predictor().observe(d): it reports condition_changed(), so a store writes the
  /// condition's statistics (O(D)) instead of the whole model. Errors and guarantee: the
  /// predictor's observe() (dimension_mismatch, non_finite_value).
  void observe(descriptor_type d) {
    if constexpr (requires { predictor_.observe(d); }) {
      if (!detail::predictor_ready(predictor_)) return;
      predictor_.observe(d);
      if (listener_) listener_->condition_changed();
    }
  }
  /// Starts a new condition (predictor.new_condition(): a new session, night falls); no-op for a
  /// predictor without it. Written like observe().
  void new_condition() {
    if constexpr (requires { predictor_.new_condition(); }) {
      predictor_.new_condition();
      if (listener_) listener_->condition_changed();
    }
  }
  [[nodiscard]] const predict::EmaFilter& ema() const noexcept { return ema_; }
  /// The region of a node: the clusterer's, or in prediction labelling the memory's.
  [[nodiscard]] RegionId region_of(id_type id) const {
    return params_.labelling == RegionLabelling::clustering ? clusterer_->region_of(id) : memory_->region_of(id);
  }

  /// Saves the whole state atomically as one io::session_schema document (io/region_memory_json.hpp; /1 documents still load). Needs
  /// regionmem/io/region_memory_json.hpp (nlohmann-json); errors are listed there.
  void save(const std::string& path) const { region_memory_save(*this, path); }
  /// Loads a state written by save(); needs regionmem/io/region_memory_json.hpp.
  [[nodiscard]] static RegionMemory load(const std::string& path) {
    return region_memory_load(path, std::type_identity<RegionMemory>{});
  }

  /// The listener that receives what every mutating call changes (change_log.hpp; null: none).
  /// The RegionMemory does not own it; it stays set across moves. io::StoredRegionMemory sets its
  /// own to keep a store up to date.
  void set_listener(ChangeListener<id_type>* l) noexcept { listener_ = l; }
  [[nodiscard]] ChangeListener<id_type>* listener() const noexcept { return listener_; }

  /// The whole state as loaded (io/session_parts.hpp: the one session aggregate, which the session
  /// loaders and the store build).
  using Parts = io::SessionState<Node, Predictor, Policy, Metric>;
  /// Rebuilds a RegionMemory from loaded parts (clustering labelling; the next keyframe links to
  /// the newest node). The parts must refer to each other (the loader checks it).
  [[nodiscard]] static RegionMemory from_parts(Parts p) {
    RegionMemoryParams prm;
    prm.clustering = p.clusterer->params();
    prm.memory = p.memory->params();
    prm.ema_alpha = p.ema.alpha;
    RegionMemory rm(prm, std::move(p.graph), std::move(p.clusterer), std::move(p.predictor), Policy{});
    rm.ema_ = std::move(p.ema);
    rm.next_ema_ = predict::EmaFilter(prm.ema_alpha);
    rm.memory_ = std::move(p.memory);
    const graph_type& g = *rm.graph_;
    if (g.size() > 0) rm.previous_ = g.id_at(static_cast<typename graph_type::index_type>(g.size() - 1));
    return rm;
  }

 private:
  RegionMemory(RegionMemoryParams params, std::unique_ptr<graph_type> g, std::unique_ptr<clusterer_type> c,
               Predictor predictor, Policy policy)
      : params_(std::move(params)),
        graph_(std::move(g)),
        clusterer_(std::move(c)),
        predictor_(std::move(predictor)),
        ema_(params_.ema_alpha),
        next_ema_(params_.ema_alpha),
        memory_(std::make_unique<memory_type>(*graph_, params_.memory, std::move(policy))) {}

  /// The newest node still in the graph (what a loaded map links its next keyframe to). O(1) plus
  /// the removed nodes at the end of the insertion order.
  [[nodiscard]] std::optional<id_type> newest_live() const noexcept {
    for (std::size_t i = graph_->size(); i-- > 0;)
      if (graph_->alive_at(static_cast<typename graph_type::index_type>(i)))
        return graph_->id_at(static_cast<typename graph_type::index_type>(i));
    return std::nullopt;
  }

  void refuse_pending(const char* what) const {
    if (pending_)
      throw invalid_argument(std::string("RegionMemory::") + what + ": keyframe " +
                             std::to_string(static_cast<long long>(*pending_)) + " is pending (call decide() first)");
  }

  /// remove_node, and merge_nodes when `into` is given: graph, clusterer and memory in one step.
  /// Everything the input can get wrong is checked before the first change; the graph's changes
  /// are undone if the clusterer throws.
  Removal remove_with(id_type id, std::optional<id_type> into, Removal& out) {
    const graph_type& g = *graph_;
    const auto index = g.index_of(id);  // unknown_id
    const auto position = g.position(id);
    std::vector<id_type> gained;
    for (const auto& nb : g.neighbors(id)) {
      out.removed_links.push_back({id, nb.id, nb.kind});
      if (into && nb.id != *into && !g.linked(*into, nb.id)) {
        gained.push_back(nb.id);
        out.added_links.push_back({*into, nb.id, nb.kind});
      }
    }
    const bool tracked = memory_->state().knows(id);
    if (into) {
      const long long w = static_cast<long long>(memory_->state().knows(*into) ? memory_->weight_of(*into) : 0) +
                          (tracked ? memory_->weight_of(id) : 0) + 1;
      if (w > std::numeric_limits<int>::max() || !memory_->state().knows(*into))
        throw invalid_argument(
            "RegionMemory::merge_nodes: node " + std::to_string(static_cast<long long>(*into)) +
            (w > std::numeric_limits<int>::max() ? "'s weight would overflow" : " is not in the memory"));
    }
    std::vector<id_type> former;
    former.reserve(out.removed_links.size());
    for (const auto& l : out.removed_links) former.push_back(l.b);
    out.removed_node = id;
    // The weight first (it may allocate the memory's weights; setting it back never does), then
    // the graph: the inherited links (undone newest first) and the removal.
    const int old_weight = into ? memory_->weight_of(*into) : 0;
    if (into) memory_->add_weight(*into, (tracked ? memory_->weight_of(id) : 0) + 1);
    std::size_t added = 0;
    auto undo_links = [&] {
      while (added > 0) {
        --added;
        graph_->undo_add_link(*into, out.added_links[added].b);
      }
      if (into) memory_->set_weight(*into, old_weight);
    };
    try {
      for (; added < out.added_links.size(); ++added)
        (void)graph_->add_link(*into, out.added_links[added].b, out.added_links[added].kind);
    } catch (...) {
      undo_links();
      throw;
    }
    std::optional<typename graph_type::RemovedNode> token;
    try {
      token.emplace(graph_->remove_node(id));
      if (params_.labelling == RegionLabelling::clustering)
        out.changes = into ? clusterer_->merge_nodes(id, *into, former, gained) : clusterer_->remove_node(id, former);
    } catch (...) {
      if (token) graph_->undo_remove_node(std::move(*token));
      undo_links();
      throw;
    }
    if (tracked) memory_->remove_node_at(index, position);  // never throws for a tracked index
    if (previous_ == id) previous_ = newest_live();
    if (listener_) {
      for (const auto& l : out.added_links) listener_->link_added(l.a, l.b, l.kind);
      for (const auto& l : out.removed_links) listener_->link_removed(l.a, l.b);
      listener_->node_removed(id);
      if (into) listener_->node_changed(*into);  // its weight
    }
    file_removal(out.changes);
    return out;
  }

  /// Files a removal's region changes in the memory and the predictor, and reports the moved
  /// nodes. If an allocation fails here the graph and clusterer changes stand (as for
  /// add_loop_closure).
  void file_removal(const changes_type& ch) {
    memory_->apply_region_changes(ch);
    if (listener_)
      for (const auto& m : ch.moved) listener_->node_changed(m.node);
    if constexpr (requires { predictor_.apply(ch); }) {
      if (params_.labelling == RegionLabelling::clustering) {
        if (listener_) listener_->predictor_changed();
        predictor_.apply(ch);
      }
    }
  }

  /// localize()'s anchor (see there). Throws non_finite_value for a non-finite pose estimate,
  /// unknown_id for an untracked hypothesis.
  [[nodiscard]] id_type localization_anchor(const std::optional<typename graph_type::position_type>& pose,
                                            std::optional<id_type> hypothesis) const {
    if (hypothesis) {
      (void)memory_->place_of(*hypothesis);  // unknown_id
      return *hypothesis;
    }
    if (pose) {
      for (std::size_t c = 0; c < static_cast<std::size_t>(pose->size()); ++c)
        if (!std::isfinite(static_cast<double>((*pose)[c])))
          throw non_finite_value("RegionMemory::localize: pose estimate is not finite");
      std::optional<id_type> best;
      double best_d = 0;
      for (std::size_t k = 0; k < graph_->size(); ++k) {
        const id_type id = graph_->id_at(static_cast<typename graph_type::index_type>(k));
        if (!memory_->knows(id)) continue;
        const double d = squared_distance(Metric{}, *pose, graph_->position(id));
        if (!best || d < best_d) {
          best = id;
          best_d = d;
        }
      }
      return *best;
    }
    if (anchor_ && memory_->knows(*anchor_)) return *anchor_;
    for (std::size_t k = graph_->size(); k-- > 0;) {
      const id_type id = graph_->id_at(static_cast<typename graph_type::index_type>(k));
      if (memory_->knows(id)) return id;
    }
    throw invalid_argument("RegionMemory::localize: the map is empty");
  }

  [[nodiscard]] std::span<const ScoredRegion> step_scores() const noexcept {
    return scored_ ? std::span<const ScoredRegion>(ema_.scores()) : std::span<const ScoredRegion>();
  }

  RegionMemoryParams params_;
  std::unique_ptr<graph_type> graph_;          // on the heap: the pieces refer to it across moves
  std::unique_ptr<clusterer_type> clusterer_;  // over *graph_
  Predictor predictor_;
  predict::EmaFilter ema_, next_ema_;
  std::unique_ptr<memory_type> memory_;  // over *graph_
  std::optional<id_type> pending_, previous_;
  std::optional<id_type> anchor_;  // localize(): the previous query's anchor
  changes_type changes_;
  bool scored_ = false;                          // the pending keyframe has scores (the predictor was ready)
  std::vector<bool> announced_;                  // prediction labelling: regions the memory has been told of
  ChangeListener<id_type>* listener_ = nullptr;  // told what each call changes (not owned)
};

REGIONMEM_END_NAMESPACE
