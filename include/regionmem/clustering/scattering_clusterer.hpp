// SPDX-License-Identifier: BSD-3-Clause
// regionmem: ScatteringClusterer — online, connected, spatially compact regions of a map graph
// (Scucchia & Maltoni, §3, eqs. (1)–(2); docs/clustering.md).
//
// Definitions (p_v position of node v, Δ the metric, C a region, c(C) the mean of its positions):
//   K        = 3^(1/4) / sqrt(2π)                       (disk of |C| points on a hexagonal lattice)
//   gap_C(v) = Δ to the nearest other member of C at a non-zero distance; a member whose every
//              other member coincides with it (or a singleton) has gap 0
//   mesh(C)  = mean of gap_C over C when |C| > 1, else 0
//   req(C)   = K · mesh(C) · sqrt(|C|)                  (equivalent radius)
//   s(C)     = Σ_v Δ(p_v, c(C))² / (req(C) + ε)         (eq. (2), the s'' term) when |C| > 1,
//              s_default when |C| = 1
//   m_tot    = mean length (Δ) of the links the clusterer was told about (global mesh)
//   s_default= m_tot · f / (2πK);  T = s_default · n̄^1.5 / 2
// A new node v is assigned to the admissible candidate region with the smallest increase
// s(C ∪ {v}) − s(C) (ties: smaller id), admissible meaning increase ≤ T + s_default and
// Δ(p_v, c(C ∪ {v})) ≤ R_ub; otherwise it starts a new region. Candidates: static mode, the
// region of v's predecessor (its most recently clustered linked neighbour); dynamic mode, the
// regions of all of v's clustered neighbours. Dynamic mode then tries to move v and each of its
// neighbours (cascading to the neighbours a moved node leaves behind, no node moving twice per
// call) to the neighbouring region that lowers the total scattering, keeping every region
// connected through intra-region links.
//
// Region ids come from a counter (0, 1, 2, ...) and are never reused. Adding never empties a
// region (a move needs |C(x)| > 1); only removing its last node does (`removed` in RegionChanges).
//
// Removal (after the graph removed the link or node: MapGraph::remove_link / remove_node):
// m_tot drops the removed links that were counted (each at its length under the current
// positions: the length it entered with unless refresh_positions moved an end since), the region
// of a removed node loses it (gaps and centroid follow, as for a move), and a region the removal
// disconnected splits into its connected parts through intra-region links: the largest part keeps
// the id (ties: the part holding the lowest clustering slot), every other part becomes a new
// region (`created`) whose members are reported as `moved`. Dynamic mode then tries moves of the
// link's ends / the removed node's neighbours, as after add_link. A removed node's slot stays
// reserved in the per-slot arrays (never reused, not compacted: a save / load compacts).
//
// Complexity: add_node / add_link cost O(Σ over touched regions of |C|·degree) — O(|C|·degree)
// per candidate or move — plus O(|C|²) in the rare case where a leaving node was the nearest
// neighbour of many members; refresh_positions (moved nodes) O(|C| · moved members) per touched
// region; remove_link / remove_node O(|C|·degree) to find the parts of the region C they touch plus
// O(|C| · k) to move the k members of the parts that split off, plus the dynamic reassignment.
// Never grows with the map size. Queries on one region are O(|C|)
// (scattering, mesh, centroid) or O(1).
// Memory: per clustered node, its region (4 B), its nearest member (4 B; the gap is not stored,
// the metric gives it again from the two positions) and its counted links (4 B), plus its slot in
// its region's member list (4 B, grown geometrically); per region, one record (the member list and
// the position sum: 40 B for 2-D positions). Positions and ids are read from the graph. While the host clusters every node
// in the graph's order (slot = graph index), no slot <-> graph index array is kept; the first node
// out of that order builds both (8 B per node from then on). Scratch buffers are sized by the
// largest call, not by the map.
// Failure modes: add_node throws unknown_id (not in the graph) / duplicate_id (already clustered);
// add_link throws unknown_id (an end not clustered) / invalid_argument (self-link, no such link in
// the graph, link already reported). Strong guarantee: whatever throws (also the metric or an
// allocation in the middle of a commit or a reassignment cascade), the clusterer is left exactly
// as before the call — a journal of the call's changes (O(changes), buffers reused across calls)
// is undone. Queries throw
// unknown_id("node", id) / unknown_id("region", r).
// Thread-safety: const members may run concurrently; mutation needs external locking. The
// clusterer keeps a reference to the host's graph: the graph must outlive it, and only grow.
#pragma once

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <limits>
#include <numbers>
#include <numeric>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "regionmem/clustering/changes.hpp"
#include "regionmem/core/assert.hpp"
#include "regionmem/core/error.hpp"
#include "regionmem/core/types.hpp"
#include "regionmem/graph/map_graph.hpp"
#include "regionmem/metric/distance.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace clustering {

/// static_regions: a new node may only join its predecessor's region, and nodes never move.
/// dynamic_regions: a new node may join the region of any clustered neighbour, and after each
/// insertion the node and its neighbours move to a neighbouring region when that lowers the
/// scattering (docs/clustering.md, "Dynamic reassignment").
enum class ClusteringMode { static_regions, dynamic_regions };

[[nodiscard]] constexpr std::string_view to_string(ClusteringMode m) noexcept {
  return m == ClusteringMode::static_regions ? "static" : "dynamic";
}

/// "static" | "dynamic"; throws invalid_argument otherwise.
[[nodiscard]] inline ClusteringMode clustering_mode_from_string(std::string_view s) {
  if (s == "static") return ClusteringMode::static_regions;
  if (s == "dynamic") return ClusteringMode::dynamic_regions;
  throw invalid_argument("unknown clustering mode '" + std::string(s) + "' (expected static or dynamic)");
}

/// K = 3^(1/4) / sqrt(2π) ≈ 0.5250: req of |C| points on a hexagonal lattice of spacing 1.
inline constexpr double hexagonal_packing_constant = 0.525037567904332;  // 3^0.25 / sqrt(2*pi)

struct ScatteringParams {
  double desired_cardinality = 30.0;  ///< n̄ (> 0)
  double mesh_shape_factor = 1.0;     ///< f (> 0)
  double radius_upper_bound = 40.0;   ///< R_ub, metres (> 0; +inf means no bound)
  ClusteringMode mode = ClusteringMode::static_regions;
  double epsilon = 1e-9;  ///< ε in s(C) (> 0, finite)

  /// Throws invalid_argument naming the first bad field.
  void validate() const {
    auto bad = [](const char* field, double v) {
      throw invalid_argument(std::string("ScatteringParams.") + field + " = " + std::to_string(v) + " is out of range");
    };
    if (!(desired_cardinality > 0) || !std::isfinite(desired_cardinality))
      bad("desired_cardinality", desired_cardinality);
    if (!(mesh_shape_factor > 0) || !std::isfinite(mesh_shape_factor)) bad("mesh_shape_factor", mesh_shape_factor);
    if (!(radius_upper_bound > 0)) bad("radius_upper_bound", radius_upper_bound);
    if (!(epsilon > 0) || !std::isfinite(epsilon)) bad("epsilon", epsilon);
    if (mode != ClusteringMode::static_regions && mode != ClusteringMode::dynamic_regions)
      throw invalid_argument("ScatteringParams.mode is not a ClusteringMode value");
  }
  friend bool operator==(const ScatteringParams&, const ScatteringParams&) = default;
};

/// Everything needed to rebuild a clusterer over the same graph (what io/clustering_json.hpp
/// saves). Nodes in the order they were clustered.
template <class Id>
struct ScatteringState {
  struct NodeEntry {
    Id id;
    RegionId region;
    std::uint32_t known_links;  ///< links of this node the clusterer has counted in m_tot
    friend bool operator==(const NodeEntry&, const NodeEntry&) = default;
  };
  ScatteringParams params;
  RegionId next_region = 0;  ///< the id the next new region gets
  std::size_t link_count = 0;
  double link_length_sum = 0.0;
  std::vector<NodeEntry> nodes;
  /// Region ids below next_region that no longer hold a node (emptied by a removal), ascending.
  std::vector<RegionId> retired_regions;
  friend bool operator==(const ScatteringState&, const ScatteringState&) = default;
};

/// Concept `ClusterGraph`: what the clusterer reads from the host map (MapGraph models it).
///   Associated types: node_type (a GraphNode), id_type, position_type, index_type (unsigned,
///     insertion order).
///   Valid expressions: g.size(), g.contains(id), g.index_of(id) (throws unknown_id),
///     g.id_at(i), g.node_at(i), g.position(id), g.degree(id), g.linked(a, b),
///     g.neighbors(id) (a range of {id, kind}), g.for_each_neighbor_at(i, visit(index, kind)).
///   Invariants: index_of is dense over the nodes ever added and never changes for a node; a
///     removed node's index stays reserved (remove_node also needs g.removed_index(id), and the
///     removed node's position stays readable through g.node_at(its index)).
///   Complexity: every expression O(1) average, except neighbors / for_each_neighbor_at
///     O(degree).
template <class G>
concept ClusterGraph = requires(const G& g, typename G::id_type id, typename G::index_type i) {
  typename G::node_type;
  typename G::position_type;
  { g.size() } -> std::convertible_to<std::size_t>;
  { g.contains(id) } -> std::convertible_to<bool>;
  { g.index_of(id) } -> std::convertible_to<typename G::index_type>;
  { g.id_at(i) } -> std::convertible_to<typename G::id_type>;
  { g.node_at(i) } -> std::convertible_to<const typename G::node_type&>;
  { g.position(id) } -> std::convertible_to<const typename G::position_type&>;
  { g.degree(id) } -> std::convertible_to<std::size_t>;
  { g.linked(id, id) } -> std::convertible_to<bool>;
  g.neighbors(id);
  g.for_each_neighbor_at(i, [](typename G::index_type, LinkKind) {});
}
&&GraphNode<typename G::node_type>&& std::unsigned_integral<typename G::index_type>;

template <class Graph, class Metric = Euclidean>
requires ClusterGraph<Graph> && DistanceMetric<Metric, typename Graph::position_type>
class ScatteringClusterer {
 public:
  using graph_type = Graph;
  using id_type = typename Graph::id_type;
  using position_type = typename Graph::position_type;
  using changes_type = RegionChanges<id_type>;
  using state_type = ScatteringState<id_type>;

  /// The members of one region as ids (members()): a view of the region's slots, each mapped to
  /// its id through the graph on access. Random access, O(1) per element.
  class MemberRange {
   public:
    class iterator {
     public:
      using iterator_category = std::random_access_iterator_tag;
      using value_type = id_type;
      using difference_type = std::ptrdiff_t;
      using pointer = void;
      using reference = id_type;
      iterator() = default;
      iterator(const ScatteringClusterer* c, const std::uint32_t* s) : c_(c), s_(s) {}
      id_type operator*() const { return c_->id_of(*s_); }
      id_type operator[](difference_type k) const { return c_->id_of(s_[k]); }
      iterator& operator++() {
        ++s_;
        return *this;
      }
      iterator operator++(int) {
        auto t = *this;
        ++s_;
        return t;
      }
      iterator& operator--() {
        --s_;
        return *this;
      }
      iterator operator--(int) {
        auto t = *this;
        --s_;
        return t;
      }
      iterator& operator+=(difference_type k) {
        s_ += k;
        return *this;
      }
      iterator& operator-=(difference_type k) {
        s_ -= k;
        return *this;
      }
      friend iterator operator+(iterator i, difference_type k) { return i += k; }
      friend iterator operator+(difference_type k, iterator i) { return i += k; }
      friend iterator operator-(iterator i, difference_type k) { return i -= k; }
      friend difference_type operator-(const iterator& a, const iterator& b) { return a.s_ - b.s_; }
      friend bool operator==(const iterator& a, const iterator& b) { return a.s_ == b.s_; }
      friend auto operator<=>(const iterator& a, const iterator& b) { return a.s_ <=> b.s_; }

     private:
      const ScatteringClusterer* c_ = nullptr;
      const std::uint32_t* s_ = nullptr;
    };
    MemberRange(const ScatteringClusterer* c, std::span<const std::uint32_t> slots) : c_(c), slots_(slots) {}
    [[nodiscard]] iterator begin() const { return {c_, slots_.data()}; }
    [[nodiscard]] iterator end() const { return {c_, slots_.data() + slots_.size()}; }
    [[nodiscard]] std::size_t size() const noexcept { return slots_.size(); }
    [[nodiscard]] bool empty() const noexcept { return slots_.empty(); }
    [[nodiscard]] id_type operator[](std::size_t k) const { return c_->id_of(slots_[k]); }

   private:
    const ScatteringClusterer* c_;
    std::span<const std::uint32_t> slots_;
  };

  /// Keeps a reference to `graph` (which must outlive the clusterer). Throws invalid_argument
  /// for bad parameters.
  explicit ScatteringClusterer(const Graph& graph, ScatteringParams params = {}, Metric metric_ = {})
      : metric(std::move(metric_)), graph_(&graph), params_(params) {
    params_.validate();
  }

  /// The distance metric Δ (public and tunable; change it only before the first node).
  Metric metric;

  [[nodiscard]] const ScatteringParams& params() const noexcept { return params_; }
  [[nodiscard]] const Graph& graph() const noexcept { return *graph_; }

  /// Clusters node `id`, already in the graph with its links to earlier nodes. Its links to
  /// clustered nodes enter m_tot. Throws unknown_id / duplicate_id; unchanged on throw.
  changes_type add_node(id_type id) {
    const auto gidx = graph_->index_of(id);  // throws unknown_id("node", id)
    if (slot_of_index(gidx) != npos) throw duplicate_id("clustered node", static_cast<std::int64_t>(id));
    const position_type& p = graph_->position(id);

    std::vector<std::uint32_t> nb;  // clustered neighbours, graph order
    double len_sum = 0.0;
    for (const auto& n : graph_->neighbors(id)) {
      const std::uint32_t s = slot_of_id(n.id);
      if (s == npos) continue;
      nb.push_back(s);
      len_sum += dist(p, pos(s));
    }

    reserve_slot(gidx);  // capacity only: no observable change
    Journal txn(*this);  // from here on every change is undone if anything throws
    link_count_ += nb.size();
    link_length_sum_ += len_sum;

    RegionId best = no_region;
    {
      std::vector<RegionId> candidates;
      if (!nb.empty()) {
        if (params_.mode == ClusteringMode::static_regions) {
          candidates.push_back(region_[*std::max_element(nb.begin(), nb.end())]);
        } else {
          for (auto s : nb) candidates.push_back(region_[s]);
          std::sort(candidates.begin(), candidates.end());
          candidates.erase(std::unique(candidates.begin(), candidates.end()), candidates.end());
        }
      }
      const double limit = threshold() + default_scattering();
      double best_inc = std::numeric_limits<double>::infinity();
      for (RegionId r : candidates) {  // ascending: strict < keeps the smaller id on ties
        const Region& R = regions_[r];
        const Added a = with_added(R, p);
        const double inc = a.scattering - scattering_of(R);
        if (inc <= limit && dist(p, a.centroid) <= params_.radius_upper_bound && inc < best_inc) {
          best_inc = inc;
          best = r;
        }
      }
      if (best == no_region) {
        if (next_region_ == no_region) throw invalid_argument("ScatteringClusterer: region ids exhausted");
        if (regions_.size() == regions_.capacity()) regions_.reserve(std::max<std::size_t>(16, 2 * regions_.size()));
      }
    }

    // Commit (the journal undoes it if the metric or an allocation throws half-way).
    changes_type ch;
    const auto slot = static_cast<std::uint32_t>(region_.size());
    push_slot_index(gidx, slot);  // capacity reserved: the per-slot pushes cannot throw
    region_.push_back(no_region);
    nearest_.push_back(npos);
    known_links_.push_back(static_cast<std::uint32_t>(nb.size()));
    txn.added_slot(gidx, nb);
    for (auto s : nb) ++known_links_[s];
    if (best == no_region) {
      regions_.emplace_back();  // capacity reserved above
      best = next_region_++;
      ch.created.push_back(best);
    }
    join(best, slot);
    ch.assigned.push_back({id, best});

    if (params_.mode == ClusteringMode::dynamic_regions) {
      std::vector<std::uint32_t> work{slot};
      work.insert(work.end(), nb.begin(), nb.end());
      reassign(work, ch);
    }
    txn.commit();
    return ch;
  }

  /// Reports a link a–b just added to the graph between two clustered nodes (a loop closure):
  /// m_tot takes it in, and dynamic mode tries moves of a and b (with cascades). Throws
  /// unknown_id (an end not clustered), invalid_argument (a == b, no link a–b in the graph, or
  /// every link of a or b already counted). Unchanged on throw.
  changes_type add_link(id_type a, id_type b) {
    const std::uint32_t sa = checked_slot(a), sb = checked_slot(b);
    if (sa == sb) throw invalid_argument("add_link: self-link on node " + std::to_string(static_cast<std::int64_t>(a)));
    if (!graph_->linked(a, b))
      throw invalid_argument("add_link: the graph has no link " + std::to_string(static_cast<std::int64_t>(a)) + "-" +
                             std::to_string(static_cast<std::int64_t>(b)));
    if (known_links_[sa] >= graph_->degree(a) || known_links_[sb] >= graph_->degree(b))
      throw invalid_argument("add_link: link " + std::to_string(static_cast<std::int64_t>(a)) + "-" +
                             std::to_string(static_cast<std::int64_t>(b)) + " was already reported");
    const double len = dist(pos(sa), pos(sb));
    changes_type ch;
    Journal txn(*this);
    ++link_count_;
    link_length_sum_ += len;
    txn.counted_link(sa, sb);
    ++known_links_[sa];
    ++known_links_[sb];
    if (params_.mode == ClusteringMode::dynamic_regions) {
      std::vector<std::uint32_t> work{sa, sb};
      reassign(work, ch);
    }
    txn.commit();
    return ch;
  }

  /// The graph just removed the link a–b between two clustered nodes (MapGraph::remove_link); the
  /// link was counted (reported by add_node or add_link). See the file comment for what follows.
  /// Throws unknown_id (an end not clustered), invalid_argument (a == b, the graph still links a–b,
  /// no counted link left at an end). Unchanged on throw. O(|C|·degree + |C|·k) for the region C of
  /// a and b (k members split off), plus the dynamic reassignment; independent of the map size.
  changes_type remove_link(id_type a, id_type b) {
    const std::uint32_t sa = checked_slot(a), sb = checked_slot(b);
    const std::string ab =
        std::to_string(static_cast<std::int64_t>(a)) + "-" + std::to_string(static_cast<std::int64_t>(b));
    if (sa == sb)
      throw invalid_argument("remove_link: self-link on node " + std::to_string(static_cast<std::int64_t>(a)));
    if (graph_->linked(a, b))
      throw invalid_argument("remove_link: the graph still has link " + ab + " (remove it there first)");
    if (known_links_[sa] == 0 || known_links_[sb] == 0)
      throw invalid_argument("remove_link: link " + ab + " was never counted");
    const double len = dist(pos(sa), pos(sb));
    changes_type ch;
    undo_known_.reserve(2);
    Journal txn(*this);
    drop_counted(sa);
    drop_counted(sb);
    uncount_links(1, len);
    if (region_[sa] == region_[sb]) {
      const std::uint32_t seeds[] = {sa, sb};
      split_disconnected(region_[sa], seeds, ch);
    }
    if (params_.mode == ClusteringMode::dynamic_regions) {
      std::vector<std::uint32_t> work{sa, sb};
      reassign(work, ch);
    }
    txn.commit();
    return ch;
  }

  /// The graph just removed node `id` (MapGraph::remove_node); `former_neighbors` are the nodes it
  /// was linked to (MapGraph::RemovedNode::links), its links to clustered ones counted. The node
  /// leaves its region (`removed` lists the region when it was its last member), the region splits
  /// if it is no longer connected, and dynamic mode tries moves of the former neighbours. Throws
  /// unknown_id (id never clustered, or a former neighbour unknown to the graph), invalid_argument
  /// (the graph still holds the node; a former neighbour listed twice or without a counted link).
  /// Unchanged on throw. O(|C|·degree + |C|·k) for its region C plus the reassignment.
  changes_type remove_node(id_type id, std::span<const id_type> former_neighbors) {
    return remove_and_link(id, former_neighbors, std::nullopt, {});
  }

  /// RTAB-Map's rehearsal merge, after the graph made it: the graph linked `into` to the nodes of
  /// `gained` (the former neighbours of `from` it was not linked to) and removed `from`, whose
  /// former neighbours are `former_neighbors`. In one call (one journal): the gained links enter
  /// m_tot as add_link counts them, then `from` goes as remove_node does; dynamic mode then tries
  /// moves of `into` and the former neighbours. Throws what add_link and remove_node throw (also
  /// invalid_argument for a gained node listed twice or equal to `from`). Unchanged on throw.
  /// O(|C|·degree + |C|·k) for the regions C involved, plus the reassignment.
  changes_type merge_nodes(id_type from, id_type into, std::span<const id_type> former_neighbors,
                           std::span<const id_type> gained) {
    return remove_and_link(from, former_neighbors, into, gained);
  }

  /// The graph moved the nodes `moved` (e.g. after pose-graph optimisation): the regions keep
  /// their members, and the statistics of every region holding a moved node (centroid, each
  /// member's nearest-member gap, hence mesh and scattering) follow the graph's current positions,
  /// exactly as a recomputation from scratch gives them. The global mesh m_tot keeps the link
  /// lengths measured when the links were added (it sets the scale of the admission threshold, not
  /// a region's shape). Unclustered ids are ignored; an id listed twice counts once. Throws
  /// unknown_id for an id not in the graph, std::bad_alloc (nothing changed either way).
  /// O(moved · log moved + Σ over touched regions C of |C| · (m_C + 1)), m_C the moved members of C:
  /// the centroid is re-summed, a moved member (or one whose nearest member moved) searches C, every
  /// other member compares its gap with the m_C moved ones. Independent of the map size.
  void refresh_positions(std::span<const id_type> moved) {
    std::vector<std::pair<RegionId, std::uint32_t>> touched;  // (region, slot)
    touched.reserve(moved.size());
    for (const id_type id : moved) {
      if (!graph_->contains(id)) throw unknown_id("node", static_cast<std::int64_t>(id));
      const std::uint32_t sl = slot_of_id(id);
      if (sl != npos) touched.emplace_back(region_[sl], sl);
    }
    std::sort(touched.begin(), touched.end());  // by region, then slot: deterministic
    touched.erase(std::unique(touched.begin(), touched.end()), touched.end());
    // The moved slots are marked for this call; no allocation after this reset.
    marks_.reset(touched.size());
    for (const auto& t : touched) marks_.insert(t.second);
    for (std::size_t b = 0; b < touched.size();) {
      std::size_t e = b + 1;
      while (e < touched.size() && touched[e].first == touched[b].first) ++e;
      Region& R = regions_[touched[b].first];
      // The centroid's pass over the members also fetches their nearest: on a large map every member
      // is a cache miss, and these loads are independent.
      position_type sum = position_type::Zero();
      for (const auto s : R.slots) {
        __builtin_prefetch(&nearest_[s]);
        sum += pos(s);
      }
      R.sum = sum;
      // A few moved members are looked up in the list (no load per member), more by their mark.
      const bool few = e - b <= 8;
      auto is_moved = [&](std::uint32_t x) {
        if (!few) return marks_.contains(x);
        for (std::size_t j = b; j < e; ++j)
          if (touched[j].second == x) return true;
        return false;
      };
      for (const auto s : R.slots) {
        const std::uint32_t ns = nearest_[s];
        if (is_moved(s) || (ns != npos && is_moved(ns))) {
          nearest_[s] = nearest_in(R, s, npos).second;
          continue;
        }
        // Its nearest member stayed: only a moved member can now be nearer.
        for (std::size_t j = b; j < e; ++j) {
          const std::uint32_t w = touched[j].second;
          const double d = dist(pos(s), pos(w));
          if (d > 0 && d < stored_gap(s)) nearest_[s] = w;
        }
      }
      b = e;
    }
  }

  // ----- queries -----
  [[nodiscard]] RegionId region_of(id_type id) const { return region_[checked_slot(id)]; }
  [[nodiscard]] bool contains(id_type id) const { return graph_->contains(id) && slot_of_id(id) != npos; }
  /// Clustered nodes present (removed ones not counted).
  [[nodiscard]] std::size_t node_count() const noexcept { return region_.size() - removed_slots_; }
  /// Ids of the non-empty regions, ascending. O(regions ever created).
  [[nodiscard]] std::vector<RegionId> regions() const {
    std::vector<RegionId> out;
    out.reserve(region_count_);
    for (RegionId r = 0; r < regions_.size(); ++r)
      if (!regions_[r].slots.empty()) out.push_back(r);
    return out;
  }
  [[nodiscard]] std::size_t region_count() const noexcept { return region_count_; }
  /// Region ids below next_region() that hold no node any more (a removal emptied them),
  /// ascending. O(regions ever created); empty at once (O(1)) when no region was emptied.
  [[nodiscard]] std::vector<RegionId> retired_regions() const {
    std::vector<RegionId> out;
    if (next_region_ == region_count_) return out;
    for (RegionId r = 0; r < next_region_; ++r)
      if (regions_[r].slots.empty()) out.push_back(r);
    return out;
  }
  /// The id the next new region will get (region ids ever used are [0, next_region())).
  [[nodiscard]] RegionId next_region() const noexcept { return next_region_; }
  /// Members of region r (their ids) in the order they joined it, as a random-access range read
  /// from the graph (no copy; valid until the clusterer or the graph changes). Throws
  /// unknown_id("region", r).
  [[nodiscard]] MemberRange members(RegionId r) const { return MemberRange(this, checked_region(r).slots); }
  [[nodiscard]] std::size_t region_size(RegionId r) const { return checked_region(r).slots.size(); }
  /// c(C), the mean of the members' positions. O(1).
  [[nodiscard]] position_type centroid(RegionId r) const {
    const Region& R = checked_region(r);
    return R.sum / static_cast<scalar>(R.slots.size());
  }
  /// mesh(C): mean nearest-other-member gap (0 for a singleton). O(|C|).
  [[nodiscard]] double mesh(RegionId r) const { return mesh_of(checked_region(r)); }
  /// req(C) = K · mesh(C) · sqrt(|C|). O(|C|).
  [[nodiscard]] double equivalent_radius(RegionId r) const {
    const Region& R = checked_region(r);
    return hexagonal_packing_constant * mesh_of(R) * std::sqrt(static_cast<double>(R.slots.size()));
  }
  /// s(C) (eq. (2); s_default for a singleton). O(|C|).
  [[nodiscard]] double scattering(RegionId r) const { return scattering_of(checked_region(r)); }
  /// gap_C(v) of a clustered node within its region (0 when no other member is at a non-zero
  /// distance). Throws unknown_id.
  [[nodiscard]] double gap(id_type id) const { return gap_value(checked_slot(id)); }
  /// m_tot: mean length of the links counted so far (0 before the first).
  [[nodiscard]] double global_mesh() const noexcept {
    return link_count_ == 0 ? 0.0 : link_length_sum_ / static_cast<double>(link_count_);
  }
  [[nodiscard]] std::size_t link_count() const noexcept { return link_count_; }
  /// Sum of the lengths of the links counted so far (m_tot · link_count()).
  [[nodiscard]] double link_length_sum() const noexcept { return link_length_sum_; }
  /// How many of a clustered node's links the clusterer has counted in m_tot (state().nodes'
  /// known_links, for one node in O(1); io/sqlite_store.hpp writes it per changed node). Throws
  /// unknown_id.
  [[nodiscard]] std::uint32_t known_links(id_type id) const { return known_links_[checked_slot(id)]; }
  /// A clustered node's position in state().nodes (the order nodes were clustered). Throws
  /// unknown_id.
  [[nodiscard]] std::size_t clustered_index(id_type id) const { return checked_slot(id); }
  /// s_default = m_tot · f / (2πK).
  [[nodiscard]] double default_scattering() const noexcept {
    return global_mesh() * params_.mesh_shape_factor / (2.0 * std::numbers::pi * hexagonal_packing_constant);
  }
  /// T = s_default · n̄^1.5 / 2.
  [[nodiscard]] double threshold() const noexcept {
    return default_scattering() * std::pow(params_.desired_cardinality, 1.5) / 2.0;
  }

  /// Bytes held by the clusterer's own containers (not the graph): the sum of memory_parts().
  [[nodiscard]] std::size_t memory_bytes() const noexcept {
    std::size_t b = 0;
    memory_parts([&](std::string_view, std::size_t n) { b += n; });
    return b;
  }

  /// Calls visit(part name, bytes) for each of the clusterer's containers (by capacity); the parts
  /// add up to memory_bytes(). O(regions).
  template <class Visit>
  void memory_parts(Visit&& visit) const {
    visit("object", sizeof(*this));
    visit("slot_graph_index", gidx_.capacity() * sizeof(typename Graph::index_type));
    visit("slot_region", region_.capacity() * sizeof(RegionId));
    visit("slot_nearest", nearest_.capacity() * sizeof(std::uint32_t));
    visit("slot_known_links", known_links_.capacity() * sizeof(std::uint32_t));
    visit("scratch_marks", marks_.memory_bytes());
    visit("index_slot", slot_of_index_.capacity() * sizeof(std::uint32_t));
    visit("region_records", regions_.capacity() * sizeof(Region));
    std::size_t slots = 0;
    for (const Region& R : regions_) slots += R.slots.capacity() * sizeof(std::uint32_t);
    visit("region_slots", slots);
    visit("undo_journal", undo_slots_.capacity() * sizeof(SlotUndo) + undo_regions_.capacity() * sizeof(RegionUndo) +
                              undo_known_.capacity() * sizeof(std::pair<std::uint32_t, std::uint32_t>));
  }

  // ----- state (for io/clustering_json.hpp) -----
  [[nodiscard]] state_type state() const {
    state_type st;
    st.params = params_;
    st.next_region = next_region_;
    st.link_count = link_count_;
    st.link_length_sum = link_length_sum_;
    st.nodes.reserve(node_count());
    for (std::size_t s = 0; s < region_.size(); ++s)
      if (region_[s] != no_region) st.nodes.push_back({id_of(s), region_[s], known_links_[s]});
    st.retired_regions = retired_regions();
    return st;
  }

  /// Rebuilds a clusterer from a saved state over `graph`. Checks the state against the graph and
  /// throws format_error naming the first inconsistency: bad parameters, unknown or repeated node,
  /// region id not below next_region, a node's known links above its degree, link counts that do
  /// not add up, a region not connected through intra-region links. O(Σ |C|² + links).
  [[nodiscard]] static ScatteringClusterer from_state(const Graph& graph, const state_type& st, Metric metric_ = {}) {
    try {
      st.params.validate();
    } catch (const invalid_argument& e) {
      throw format_error(std::string("clustering state: ") + e.what());
    }
    ScatteringClusterer c(graph, st.params, std::move(metric_));
    auto fail = [](const std::string& m) { throw format_error("clustering state: " + m); };
    auto idstr = [](id_type id) { return std::to_string(static_cast<std::int64_t>(id)); };
    if (!std::isfinite(st.link_length_sum) || st.link_length_sum < 0) fail("link_length_sum is not a finite length");
    // Every id below next_region holds a node or is listed retired: this bound also keeps a
    // hostile document from making us allocate a region table larger than the document.
    if (st.next_region == no_region || st.next_region > st.nodes.size() + st.retired_regions.size())
      fail("next_region " + std::to_string(st.next_region) + " exceeds the number of nodes (" +
           std::to_string(st.nodes.size()) + ") plus retired regions (" + std::to_string(st.retired_regions.size()) +
           ")");
    for (std::size_t k = 0; k < st.retired_regions.size(); ++k)
      if (st.retired_regions[k] >= st.next_region || (k > 0 && st.retired_regions[k] <= st.retired_regions[k - 1]))
        fail("retired_regions must be ascending ids below next_region");
    c.next_region_ = st.next_region;
    c.regions_.resize(st.next_region);
    {  // the per-slot arrays with a quarter of growth room (the next nodes do not reallocate them)
      const std::size_t room = st.nodes.size() + st.nodes.size() / 4 + 16;
      c.region_.reserve(room);
      c.nearest_.reserve(room);
      c.known_links_.reserve(room);
    }
    std::size_t known_total = 0;
    for (const auto& e : st.nodes) {
      if (!graph.contains(e.id)) fail("node " + idstr(e.id) + " is not in the graph");
      const auto gidx = graph.index_of(e.id);
      if (c.slot_of_index(gidx) != npos) fail("node " + idstr(e.id) + " is listed twice");
      if (e.region >= st.next_region)
        fail("node " + idstr(e.id) + " has region " + std::to_string(e.region) + ", not below next_region " +
             std::to_string(st.next_region));
      if (e.known_links > graph.degree(e.id))
        fail("node " + idstr(e.id) + " has more known links than links in the graph");
      known_total += e.known_links;
      c.reserve_slot(gidx);
      const auto slot = static_cast<std::uint32_t>(c.region_.size());
      c.push_slot_index(gidx, slot);
      c.region_.push_back(no_region);
      c.nearest_.push_back(npos);
      c.known_links_.push_back(e.known_links);
      c.join(e.region, slot);
    }
    if (known_total != 2 * st.link_count)
      fail("link_count " + std::to_string(st.link_count) + " does not match the nodes' known links (sum " +
           std::to_string(known_total) + ")");
    c.link_count_ = st.link_count;
    c.link_length_sum_ = st.link_length_sum;
    for (RegionId r = 0, k = 0; r < c.regions_.size(); ++r) {
      const bool retired = k < st.retired_regions.size() && st.retired_regions[k] == r;
      if (retired) ++k;
      if (retired != c.regions_[r].slots.empty())
        fail("region " + std::to_string(r) +
             (retired ? " is listed retired but holds nodes" : " holds no node and is not listed retired"));
      if (!retired && !c.connected_without(r, npos))
        fail("region " + std::to_string(r) + " is not connected through intra-region links");
    }
    return c;
  }

 private:
  using scalar = typename position_type::Scalar;
  static constexpr std::uint32_t npos = std::numeric_limits<std::uint32_t>::max();
  static constexpr double inf() noexcept { return std::numeric_limits<double>::infinity(); }

  struct Region {
    std::vector<std::uint32_t> slots;  // join order (members() maps them to ids through the graph)
    position_type sum = position_type::Zero();
    void reserve_one() {  // geometric, so that joins stay amortised O(1) in allocation
      if (slots.size() == slots.capacity()) slots.reserve(std::max<std::size_t>(4, 2 * slots.size()));
    }
  };

  /// A set of slots for one walk or refresh: open addressing, cleared in O(1) by a new stamp,
  /// sized by what the call marks (not by the map). reset(n) makes room for n marks, so that n
  /// inserts allocate nothing; more inserts grow it.
  class SlotMarks {
   public:
    void reset(std::size_t n) {
      if (++stamp_ == 0) {  // wrapped: clear every entry
        std::fill(entries_.begin(), entries_.end(), Entry{});
        stamp_ = 1;
      }
      count_ = 0;
      if (2 * n > entries_.size()) rehash(n);
    }
    /// True when s was not marked (and is now).
    bool insert(std::uint32_t s) {
      if (2 * (count_ + 1) > entries_.size()) rehash(count_ + 1);
      for (std::size_t h = hash(s) & mask();; h = (h + 1) & mask()) {
        Entry& e = entries_[h];
        if (e.stamp != stamp_) {
          e = Entry{s, stamp_};
          ++count_;
          return true;
        }
        if (e.slot == s) return false;
      }
    }
    [[nodiscard]] bool contains(std::uint32_t s) const noexcept {
      if (entries_.empty()) return false;
      for (std::size_t h = hash(s) & mask();; h = (h + 1) & mask()) {
        const Entry& e = entries_[h];
        if (e.stamp != stamp_) return false;
        if (e.slot == s) return true;
      }
    }
    [[nodiscard]] std::size_t memory_bytes() const noexcept { return entries_.capacity() * sizeof(Entry); }

   private:
    struct Entry {
      std::uint32_t slot = 0;
      std::uint32_t stamp = 0;  // marked in this call when equal to stamp_
    };
    static std::size_t hash(std::uint32_t s) noexcept { return static_cast<std::size_t>(s * 2654435761u); }
    [[nodiscard]] std::size_t mask() const noexcept { return entries_.size() - 1; }
    /// Room for at least n marks (load <= 1/2), keeping the current ones. May throw std::bad_alloc
    /// (nothing changed then).
    void rehash(std::size_t n) {
      std::size_t size = std::max<std::size_t>(16, entries_.size());
      while (size < 2 * n) size *= 2;
      if (size == entries_.size()) return;
      std::vector<Entry> old(size);
      old.swap(entries_);
      const std::uint32_t live = stamp_;
      count_ = 0;
      for (const Entry& e : old)
        if (e.stamp == live) {
          std::size_t h = hash(e.slot) & mask();
          while (entries_[h].stamp == live) h = (h + 1) & mask();
          entries_[h] = e;
          ++count_;
        }
    }
    std::vector<Entry> entries_;
    std::size_t count_ = 0;
    std::uint32_t stamp_ = 0;
  };

  struct Added {
    double scattering;
    position_type centroid;
  };

  [[nodiscard]] double dist(const position_type& a, const position_type& b) const {
    return static_cast<double>(metric.distance(a, b));
  }
  [[nodiscard]] double sqdist(const position_type& a, const position_type& b) const {
    return regionmem::squared_distance(metric, a, b);
  }

  /// The graph index of slot s: s itself while slots follow the graph's order (no array kept).
  [[nodiscard]] typename Graph::index_type graph_index(std::size_t s) const noexcept {
    return same_order_ ? static_cast<typename Graph::index_type>(s) : gidx_[s];
  }
  [[nodiscard]] const position_type& pos(std::uint32_t s) const noexcept {
    return node_traits<typename Graph::node_type>::position(graph_->node_at(graph_index(s)));
  }
  [[nodiscard]] id_type id_of(std::size_t s) const noexcept { return graph_->id_at(graph_index(s)); }

  /// The slot of a graph index, npos when that node is not clustered (never was, or removed: a
  /// removed slot has no region).
  [[nodiscard]] std::uint32_t slot_of_index(typename Graph::index_type gidx) const noexcept {
    if (same_order_) return gidx < region_.size() && region_[gidx] != no_region ? gidx : npos;
    return gidx < slot_of_index_.size() ? slot_of_index_[gidx] : npos;
  }
  /// Records that slot `slot` (the next one) holds graph index `gidx`; reserve_slot(gidx) ran
  /// first, so this never throws.
  void push_slot_index(typename Graph::index_type gidx, std::uint32_t slot) noexcept {
    if (same_order_) return;  // reserve_slot left the order only if gidx == slot
    gidx_.push_back(gidx);
    slot_of_index_[gidx] = slot;
  }
  /// Marks graph index gidx as no longer clustered (its slot's region is no_region already).
  void drop_slot_index(typename Graph::index_type gidx) noexcept {
    if (!same_order_) slot_of_index_[gidx] = npos;
  }
  [[nodiscard]] std::uint32_t slot_of_id(id_type id) const { return slot_of_index(graph_->index_of(id)); }
  [[nodiscard]] std::uint32_t checked_slot(id_type id) const {
    if (!graph_->contains(id)) throw unknown_id("node", static_cast<std::int64_t>(id));
    const std::uint32_t s = slot_of_id(id);
    if (s == npos) throw unknown_id("node", static_cast<std::int64_t>(id));
    return s;
  }
  [[nodiscard]] const Region& checked_region(RegionId r) const {
    if (r >= regions_.size() || regions_[r].slots.empty()) throw unknown_id("region", static_cast<std::int64_t>(r));
    return regions_[r];
  }

  void reserve_slot(typename Graph::index_type gidx) {
    auto grow = [](auto& v) {
      if (v.size() == v.capacity()) v.reserve(std::max<std::size_t>(16, 2 * v.size()));
    };
    if (same_order_ && gidx != region_.size()) {  // the slots leave the graph's order: index them
      std::vector<typename Graph::index_type> to_index(region_.size());
      std::iota(to_index.begin(), to_index.end(), typename Graph::index_type{0});
      std::vector<std::uint32_t> to_slot(region_.size(), npos);
      for (std::uint32_t k = 0; k < region_.size(); ++k)
        if (region_[k] != no_region) to_slot[k] = k;
      gidx_ = std::move(to_index);  // noexcept from here on
      slot_of_index_ = std::move(to_slot);
      same_order_ = false;
    }
    grow(region_);
    grow(nearest_);
    grow(known_links_);
    if (same_order_) return;
    grow(gidx_);
    if (gidx >= slot_of_index_.size()) {
      const std::size_t want = std::max<std::size_t>(static_cast<std::size_t>(gidx) + 1, graph_->size());
      // want + want / 4: the first call after a load sizes it for the whole graph; growth room
      // there keeps the next node from reallocating it.
      if (want > slot_of_index_.capacity())
        slot_of_index_.reserve(std::max(want + want / 4, 2 * slot_of_index_.capacity()));
      slot_of_index_.resize(want, npos);
    }
  }

  /// gap_C(s): the distance to its nearest non-coincident member (nearest_[s]), inf when it has
  /// none. Not stored: the metric gives it again from the two positions (distance is symmetric),
  /// which is the value the nearest member was chosen by.
  [[nodiscard]] double stored_gap(std::uint32_t s) const {
    const std::uint32_t n = nearest_[s];
    return n == npos ? inf() : dist(pos(s), pos(n));
  }
  [[nodiscard]] double gap_value(std::uint32_t s) const {
    const std::uint32_t n = nearest_[s];
    return n == npos ? 0.0 : dist(pos(s), pos(n));
  }

  [[nodiscard]] double scattering_from(std::size_t n, double sq, double mesh_sum) const {
    if (n <= 1) return default_scattering();
    const double nd = static_cast<double>(n);
    const double req = hexagonal_packing_constant * (mesh_sum / nd) * std::sqrt(nd);
    return sq / (req + params_.epsilon);
  }

  [[nodiscard]] double mesh_of(const Region& R) const {
    if (R.slots.size() <= 1) return 0.0;
    double m = 0.0;
    for (auto s : R.slots) m += gap_value(s);
    return m / static_cast<double>(R.slots.size());
  }

  [[nodiscard]] double scattering_of(const Region& R) const {
    const std::size_t n = R.slots.size();
    if (n <= 1) return default_scattering();
    const position_type c = R.sum / static_cast<scalar>(n);
    double sq = 0.0, m = 0.0;
    for (auto s : R.slots) {
      sq += sqdist(pos(s), c);
      m += gap_value(s);
    }
    return scattering_from(n, sq, m);
  }

  /// s(C ∪ {p}) and c(C ∪ {p}) without changing anything. O(|C|).
  [[nodiscard]] Added with_added(const Region& R, const position_type& p) const {
    const std::size_t n = R.slots.size() + 1;
    const position_type c = (R.sum + p) / static_cast<scalar>(n);
    double sq = sqdist(p, c), m = 0.0, gp = inf();
    for (auto s : R.slots) {
      const double d = dist(pos(s), p);
      double g = stored_gap(s);
      if (d > 0) {
        g = std::min(g, d);
        gp = std::min(gp, d);
      }
      m += std::isinf(g) ? 0.0 : g;
      sq += sqdist(pos(s), c);
    }
    m += std::isinf(gp) ? 0.0 : gp;
    return {scattering_from(n, sq, m), c};
  }

  /// Nearest non-coincident member of R other than `self` and `skip`; {inf, npos} when none.
  [[nodiscard]] std::pair<double, std::uint32_t> nearest_in(const Region& R, std::uint32_t self,
                                                            std::uint32_t skip) const {
    std::pair<double, std::uint32_t> best{inf(), npos};
    for (auto w : R.slots) {
      if (w == self || w == skip) continue;
      const double d = dist(pos(self), pos(w));
      if (d > 0 && d < best.first) best = {d, w};
    }
    return best;
  }

  /// s(C \ {x}) without changing anything. O(|C| + |C|·#members whose nearest is x).
  [[nodiscard]] double without(const Region& R, std::uint32_t x) const {
    const std::size_t n = R.slots.size() - 1;
    if (n <= 1) return default_scattering();
    const position_type c = (R.sum - pos(x)) / static_cast<scalar>(n);
    double sq = 0.0, m = 0.0;
    for (auto s : R.slots) {
      if (s == x) continue;
      const double g = nearest_[s] == x ? nearest_in(R, s, x).first : stored_gap(s);
      m += std::isinf(g) ? 0.0 : g;
      sq += sqdist(pos(s), c);
    }
    return scattering_from(n, sq, m);
  }

  void recompute_sum(Region& R) {
    position_type sum = position_type::Zero();
    for (auto s : R.slots) sum += pos(s);
    R.sum = sum;
  }

  /// Adds slot v to region r. Journaled (see Journal).
  void join(RegionId r, std::uint32_t v) {
    Region& R = regions_[r];
    R.reserve_one();  // so that the pushes below cannot throw after the log entry
    double gv = inf();
    std::uint32_t nv = npos;
    for (auto s : R.slots) {
      const double d = dist(pos(s), pos(v));
      if (!(d > 0)) continue;
      if (d < stored_gap(s)) {
        log_slot(s);
        nearest_[s] = v;
      }
      if (d < gv) {
        gv = d;
        nv = s;
      }
    }
    log_slot(v);
    log_region(r, v, 0, true);
    nearest_[v] = nv;
    if (R.slots.empty()) ++region_count_;
    R.slots.push_back(v);
    region_[v] = r;
    recompute_sum(R);
  }

  void leave(RegionId r, std::uint32_t x) {
    Region& R = regions_[r];
    const auto it = std::find(R.slots.begin(), R.slots.end(), x);
    REGIONMEM_ASSERT(it != R.slots.end(), "leave: node not in its region");
    const auto k = it - R.slots.begin();
    log_slot(x);
    log_region(r, x, static_cast<std::size_t>(k), false);
    R.slots.erase(it);
    for (auto s : R.slots)
      if (nearest_[s] == x) {
        const std::uint32_t nb = nearest_in(R, s, npos).second;
        log_slot(s);
        nearest_[s] = nb;
      }
    nearest_[x] = npos;
    region_[x] = no_region;
    if (R.slots.empty()) --region_count_;
    recompute_sum(R);
  }

  template <class F>
  void for_each_clustered_neighbor(std::uint32_t s, F&& f) const {
    graph_->for_each_neighbor_at(graph_index(s), [&](typename Graph::index_type gi, LinkKind) {
      const std::uint32_t t = slot_of_index(gi);
      if (t != npos) f(t);
    });
  }

  /// remove_node / merge_nodes: count the links into–gained, then take out node `id`.
  changes_type remove_and_link(id_type id, std::span<const id_type> former_neighbors, std::optional<id_type> into,
                               std::span<const id_type> gained) {
    auto name = [](id_type v) { return std::to_string(static_cast<std::int64_t>(v)); };
    if (graph_->contains(id))
      throw invalid_argument("remove_node: the graph still has node " + name(id) + " (remove it there first)");
    const auto gidx = graph_->removed_index(id);
    const std::uint32_t s = gidx ? slot_of_index(*gidx) : npos;
    if (s == npos) throw unknown_id("clustered node", static_cast<std::int64_t>(id));
    // The removed links: one per clustered former neighbour, each counted.
    std::vector<std::uint32_t> nb;
    double len = 0.0;
    for (const id_type n : former_neighbors) {
      const std::uint32_t t = slot_of_id(n);  // unknown_id
      if (t == npos) continue;
      if (known_links_[t] == 0 || std::find(nb.begin(), nb.end(), t) != nb.end())
        throw invalid_argument("remove_node: former neighbour " + name(n) + " is listed twice or has no counted link");
      nb.push_back(t);
      len += dist(pos(s), pos(t));
    }
    if (nb.size() != known_links_[s])
      throw invalid_argument("remove_node: node " + name(id) + " has " + std::to_string(known_links_[s]) +
                             " counted links but " + std::to_string(nb.size()) + " clustered former neighbours");
    // The gained links: into and each gained node clustered, linked in the graph, not yet counted
    // (a former neighbour's count still holds its link to the removed node, which the graph lost).
    auto in_nb = [&](std::uint32_t t) -> std::uint32_t {
      return std::find(nb.begin(), nb.end(), t) != nb.end() ? 1 : 0;
    };
    std::vector<std::uint32_t> gain;
    double gain_len = 0.0;
    const std::uint32_t si = into ? checked_slot(*into) : npos;
    for (const id_type u : gained) {
      const std::uint32_t t = checked_slot(u);
      if (t == si || std::find(gain.begin(), gain.end(), t) != gain.end())
        throw invalid_argument("merge_nodes: gained node " + name(u) + " is listed twice or is the kept node");
      if (!graph_->linked(*into, u))
        throw invalid_argument("merge_nodes: the graph has no link " + name(*into) + "-" + name(u));
      if (known_links_[t] - in_nb(t) >= graph_->degree(u))
        throw invalid_argument("merge_nodes: link " + name(*into) + "-" + name(u) + " was already reported");
      gain.push_back(t);
      gain_len += dist(pos(si), pos(t));
    }
    if (si != npos && known_links_[si] - in_nb(si) + gain.size() > graph_->degree(*into))
      throw invalid_argument("merge_nodes: node " + name(*into) + " has fewer new links than gained nodes");
    changes_type ch;
    undo_known_.reserve(nb.size() + 2 * gain.size() + 1);
    Journal txn(*this);
    for (const auto t : gain) {
      count_one(si);
      count_one(t);
    }
    link_count_ += gain.size();
    link_length_sum_ += gain_len;
    for (const auto t : nb) drop_counted(t);
    drop_all_counted(s);
    uncount_links(nb.size(), len);
    const RegionId r = region_[s];
    leave(r, s);
    txn.removed_slot(*gidx, s);
    drop_slot_index(*gidx);
    ++removed_slots_;
    if (regions_[r].slots.empty()) {
      ch.removed.push_back(r);
    } else {
      nb.erase(std::remove_if(nb.begin(), nb.end(), [&](std::uint32_t t) { return region_[t] != r; }), nb.end());
      split_disconnected(r, nb, ch);
    }
    if (params_.mode == ClusteringMode::dynamic_regions) {
      std::vector<std::uint32_t> work;
      if (si != npos) work.push_back(si);
      for (const id_type n : former_neighbors)
        if (const std::uint32_t t = slot_of_id(n); t != npos && t != si) work.push_back(t);
      reassign(work, ch);
    }
    txn.commit();
    return ch;
  }

  // ----- removal steps (journaled) -----
  void count_one(std::uint32_t s) {
    undo_known_.push_back({s, known_links_[s]});  // within the reserve made before the journal
    ++known_links_[s];
  }
  void drop_counted(std::uint32_t s) {
    undo_known_.push_back({s, known_links_[s]});  // within the reserve made before the journal
    --known_links_[s];
  }
  void drop_all_counted(std::uint32_t s) {
    undo_known_.push_back({s, known_links_[s]});
    known_links_[s] = 0;
  }
  /// m_tot without n counted links of total length len (the sum is clamped at 0 against rounding).
  void uncount_links(std::size_t n, double len) noexcept {
    link_count_ -= n;
    link_length_sum_ = link_count_ == 0 ? 0.0 : std::max(0.0, link_length_sum_ - len);
  }

  /// Splits region r into its connected parts through intra-region links. Precondition: r was
  /// connected before one removal, so every part holds one of `seeds` (the members next to the
  /// removed link or node). The largest part keeps r (ties: the lowest slot); every other part,
  /// its members in slot order, joins a new region. O(|C|·degree + |C|·k), k members moved.
  void split_disconnected(RegionId r, std::span<const std::uint32_t> seeds, changes_type& ch) {
    std::vector<std::vector<std::uint32_t>> parts;
    marks_.reset(regions_[r].slots.size());
    // Seeds still to reach from the first one: when the first search meets them all, r is still
    // connected (every part holds a seed) and the search stops there, usually well before |C|.
    std::size_t unmet = 0;
    for (const std::uint32_t seed : seeds) unmet += region_[seed] == r ? 1 : 0;
    auto is_seed = [&](std::uint32_t t) { return std::find(seeds.begin(), seeds.end(), t) != seeds.end(); };
    for (const std::uint32_t seed : seeds) {
      if (region_[seed] != r || marks_.contains(seed)) continue;
      auto& part = parts.emplace_back(std::vector<std::uint32_t>{seed});
      marks_.insert(seed);
      if (parts.size() == 1 && --unmet == 0) return;
      for (std::size_t i = 0; i < part.size(); ++i) {
        bool met_all = false;
        for_each_clustered_neighbor(part[i], [&](std::uint32_t t) {
          if (met_all || region_[t] != r || !marks_.insert(t)) return;
          part.push_back(t);
          if (parts.size() == 1 && is_seed(t) && --unmet == 0) met_all = true;
        });
        if (met_all) return;  // still connected
      }
    }
    if (parts.size() <= 1) return;
    for (auto& part : parts) std::sort(part.begin(), part.end());
    std::size_t keep = 0;
    for (std::size_t k = 1; k < parts.size(); ++k)
      if (parts[k].size() > parts[keep].size() ||
          (parts[k].size() == parts[keep].size() && parts[k][0] < parts[keep][0]))
        keep = k;
    if (static_cast<std::size_t>(no_region - next_region_) < parts.size())
      throw invalid_argument("ScatteringClusterer: region ids exhausted");
    regions_.reserve(regions_.size() + parts.size() - 1);
    for (std::size_t k = 0; k < parts.size(); ++k) {
      if (k == keep) continue;
      regions_.emplace_back();  // capacity reserved above; the journal pops it on undo
      const RegionId to = next_region_++;
      ch.created.push_back(to);
      regions_[to].slots.reserve(parts[k].size());
      for (const std::uint32_t x : parts[k]) {
        leave(r, x);
        join(to, x);
        ch.moved.push_back({id_of(x), r, to});
      }
    }
  }

  /// True when region r minus slot x (npos: nothing removed) is connected through links inside r.
  /// O(|C|·degree).
  [[nodiscard]] bool connected_without(RegionId r, std::uint32_t x) {
    const Region& R = regions_[r];
    const std::size_t target = R.slots.size() - (x == npos ? 0 : 1);
    if (target <= 1) return true;
    marks_.reset(R.slots.size());
    std::uint32_t start = R.slots[0] == x ? R.slots[1] : R.slots[0];
    std::vector<std::uint32_t> stack{start};
    marks_.insert(start);
    std::size_t reached = 1;
    while (!stack.empty()) {
      const auto u = stack.back();
      stack.pop_back();
      for_each_clustered_neighbor(u, [&](std::uint32_t t) {
        if (t == x || region_[t] != r || !marks_.insert(t)) return;
        ++reached;
        stack.push_back(t);
      });
    }
    return reached == target;
  }

  /// Dynamic reassignment: try each slot of `work` in order, appending the old-region neighbours
  /// of every node that moves; a node moves at most once.
  void reassign(std::vector<std::uint32_t>& work, changes_type& ch) {
    std::vector<std::uint32_t> moved;
    for (std::size_t i = 0; i < work.size(); ++i) {
      const std::uint32_t x = work[i];
      if (std::find(moved.begin(), moved.end(), x) != moved.end()) continue;
      const RegionId from = region_[x];
      const RegionId to = best_move(x);
      if (to == no_region) continue;
      regions_[to].reserve_one();
      leave(from, x);
      join(to, x);
      moved.push_back(x);
      ch.moved.push_back({id_of(x), from, to});
      for_each_clustered_neighbor(x, [&](std::uint32_t t) {
        if (region_[t] == from) work.push_back(t);
      });
    }
  }

  /// The region x should move to, or no_region.
  [[nodiscard]] RegionId best_move(std::uint32_t x) {
    const RegionId from = region_[x];
    const Region& C = regions_[from];
    if (C.slots.size() <= 1) return no_region;
    std::vector<RegionId> cand;
    for_each_clustered_neighbor(x, [&](std::uint32_t t) {
      if (region_[t] != from) cand.push_back(region_[t]);
    });
    if (cand.empty()) return no_region;
    std::sort(cand.begin(), cand.end());
    cand.erase(std::unique(cand.begin(), cand.end()), cand.end());
    RegionId best = no_region;
    double best_add = inf();
    for (RegionId r : cand) {
      const Region& R = regions_[r];
      const Added a = with_added(R, pos(x));
      if (!(dist(pos(x), a.centroid) <= params_.radius_upper_bound)) continue;
      const double add = a.scattering - scattering_of(R);
      if (add < best_add) {
        best_add = add;
        best = r;
      }
    }
    if (best == no_region) return no_region;
    const double rem = without(C, x) - scattering_of(C);
    if (!(rem + best_add < 0)) return no_region;
    if (!connected_without(from, x)) return no_region;
    return best;
  }

  // ----- the undo journal of one mutating call (strong guarantee) -----
  struct SlotUndo {  // a slot's per-node values before the call changed them
    std::uint32_t slot;
    std::uint32_t nearest;
    RegionId region;
  };
  struct RegionUndo {  // one join (undo: pop the last member) or leave (undo: re-insert at pos)
    RegionId region;
    std::uint32_t slot;
    std::uint32_t pos;  // leave only
    bool joined;
    position_type sum;  // the region's sum before
  };

  /// Records changes while a mutating call runs; undoes them unless commit() was called. Logging
  /// happens before each change, so a log allocation that fails leaves nothing unrecorded.
  class Journal {
   public:
    explicit Journal(ScatteringClusterer& c) noexcept
        : c_(c),
          link_count_(c.link_count_),
          link_length_sum_(c.link_length_sum_),
          next_region_(c.next_region_),
          region_count_(c.region_count_),
          regions_(c.regions_.size()) {
      c.undo_slots_.clear();
      c.undo_regions_.clear();
      c.undo_known_.clear();
      c.journal_ = true;
    }
    Journal(const Journal&) = delete;
    Journal& operator=(const Journal&) = delete;
    void added_slot(typename Graph::index_type gidx, std::span<const std::uint32_t> nb) noexcept {
      gidx_ = gidx;
      nb_ = nb;
      added_ = true;
    }
    void removed_slot(typename Graph::index_type gidx, std::uint32_t s) noexcept {
      removed_gidx_ = gidx;
      removed_slot_ = s;
    }
    void counted_link(std::uint32_t a, std::uint32_t b) noexcept {
      link_a_ = a;
      link_b_ = b;
    }
    void commit() noexcept { committed_ = true; }
    ~Journal() {
      c_.journal_ = false;
      if (committed_) return;
      c_.undo();  // noexcept: assignments, pops and inserts into reserved capacity
      for (auto it = c_.undo_known_.rbegin(); it != c_.undo_known_.rend(); ++it)
        c_.known_links_[it->first] = it->second;
      if (removed_slot_ != npos) {
        if (!c_.same_order_) c_.slot_of_index_[removed_gidx_] = removed_slot_;
        --c_.removed_slots_;
      }
      if (link_a_ != npos) {
        --c_.known_links_[link_a_];
        --c_.known_links_[link_b_];
      }
      if (added_) {
        for (auto s : nb_) --c_.known_links_[s];
        if (!c_.same_order_) {
          c_.slot_of_index_[gidx_] = npos;
          c_.gidx_.pop_back();
        }
        c_.region_.pop_back();
        c_.nearest_.pop_back();
        c_.known_links_.pop_back();
      }
      while (c_.regions_.size() > regions_) c_.regions_.pop_back();
      c_.link_count_ = link_count_;
      c_.link_length_sum_ = link_length_sum_;
      c_.next_region_ = next_region_;
      c_.region_count_ = region_count_;
    }

   private:
    ScatteringClusterer& c_;
    std::size_t link_count_;
    double link_length_sum_;
    RegionId next_region_;
    std::size_t region_count_;
    std::size_t regions_;
    typename Graph::index_type gidx_{};
    std::span<const std::uint32_t> nb_;
    std::uint32_t link_a_ = npos, link_b_ = npos;
    typename Graph::index_type removed_gidx_{};
    std::uint32_t removed_slot_ = npos;
    bool added_ = false;
    bool committed_ = false;
  };

  void log_slot(std::uint32_t s) {
    if (journal_) undo_slots_.push_back({s, nearest_[s], region_[s]});
  }
  void log_region(RegionId r, std::uint32_t s, std::size_t pos, bool joined) {
    if (journal_) undo_regions_.push_back({r, s, static_cast<std::uint32_t>(pos), joined, regions_[r].sum});
  }
  void undo() noexcept {
    for (auto it = undo_regions_.rbegin(); it != undo_regions_.rend(); ++it) {
      Region& R = regions_[it->region];
      if (it->joined) {
        R.slots.pop_back();
      } else {  // erase kept the capacity, so these inserts do not allocate
        R.slots.insert(R.slots.begin() + it->pos, it->slot);
      }
      R.sum = it->sum;
    }
    for (auto it = undo_slots_.rbegin(); it != undo_slots_.rend(); ++it) {
      nearest_[it->slot] = it->nearest;
      region_[it->slot] = it->region;
    }
    undo_slots_.clear();
    undo_regions_.clear();
  }

  const Graph* graph_;
  ScatteringParams params_;
  // Per clustered node, indexed by "slot" (clustering order).
  // While same_order_ (every slot s so far holds graph index s: the host clusters each node as it
  // adds it), gidx_ and slot_of_index_ stay empty; the first node out of that order builds them.
  bool same_order_ = true;
  std::vector<typename Graph::index_type> gidx_;  // the node's graph index (position and id live in the graph)
  std::vector<RegionId> region_;
  std::vector<std::uint32_t> nearest_;  // slot of the nearest non-coincident member (the gap), npos if none
  std::vector<std::uint32_t> known_links_;
  SlotMarks marks_;                           // the slots a walk or refresh has marked
  std::vector<std::uint32_t> slot_of_index_;  // graph index -> slot
  std::vector<Region> regions_;               // indexed by RegionId
  RegionId next_region_ = 0;
  std::size_t region_count_ = 0;
  std::size_t link_count_ = 0;
  double link_length_sum_ = 0.0;
  // Undo journal (scratch of the running call; capacity reused).
  std::vector<SlotUndo> undo_slots_;
  std::vector<RegionUndo> undo_regions_;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> undo_known_;  // (slot, known links before)
  std::size_t removed_slots_ = 0;                                    // slots of removed nodes
  bool journal_ = false;
};

static_assert(DistanceMetric<Euclidean, Eigen::Vector2d>);
static_assert(ClusterGraph<MapGraph<PoseNode2d>> && ClusterGraph<MapGraph<PointNode<Eigen::Vector3d>>>);

}  // namespace clustering
REGIONMEM_END_NAMESPACE
