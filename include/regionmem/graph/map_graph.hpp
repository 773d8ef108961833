// SPDX-License-Identifier: BSD-3-Clause
// regionmem: MapGraph<Node>, the host's map as regionmem sees it.
//
// Nodes keep the order in which they were added ("age": a larger index is newer). Links are
// undirected, typed, and at most one per node pair.
//
// Removal: remove_link / remove_node take links and nodes out. A removed node leaves a tombstone:
// its index stays reserved (indices are the age rank, so a slot is never reused by a newer node)
// and its id is retired (add_node of that id throws duplicate_id); its links go at once and its
// adjacency memory is freed, its Node value stays in nodes() (flagged, see alive_at). Nothing is
// compacted in place: index_of never changes for a live node, so components indexed by graph index
// (clusterer, memory) stay valid. Saving (io/json.hpp) writes only live nodes, so a save / load
// compacts. size() is the index bound (nodes ever added, removed ones included); live_count() the
// nodes present.
//
// Complexity: add_node O(1) amortised; add_link O(deg(a) + deg(b)) (duplicate check);
// remove_link O(deg(a) + deg(b)); remove_node O(deg(v) + Σ deg(u) over its neighbours u);
// contains/node/index_of O(1) average; neighbours O(degree); neighbourhood walks O(visited nodes
// and their links), independent of the map size. No removal costs O(map).
// Memory: the nodes themselves, 16 B of adjacency per node (up to 3 links inline, 4 B per link;
// more links move to one heap block that grows by half each time: 4, 6, 9, 13, ... links) and,
// while ids are consecutive (each new id = previous + 1, the common SLAM numbering), no id index
// at all: index_of is id - first id. The first non-consecutive id builds a hash index of every id (O(n), once; about
// 40 B per node from then on). At most 2^30 - 1 nodes.
// Failure modes: add_node throws duplicate_id / non_finite_value, add_link throws unknown_id /
// invalid_argument, remove_link throws unknown_id / invalid_argument (no such link), remove_node
// throws unknown_id; all leave the graph unchanged on throw (strong guarantee).
// Thread-safety: const member functions may run concurrently; mutation needs external locking.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <iterator>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "regionmem/core/error.hpp"
#include "regionmem/graph/node.hpp"

REGIONMEM_BEGIN_NAMESPACE

/// The kinds of link SLAM needs.
enum class LinkKind : std::uint8_t {
  odometry = 0,      ///< time / odometry neighbour (consecutive nodes)
  loop_closure = 1,  ///< an accepted loop closure
  proximity = 2,     ///< a proximity (local-space) link
};

[[nodiscard]] constexpr std::string_view to_string(LinkKind k) noexcept {
  switch (k) {
    case LinkKind::odometry:
      return "odometry";
    case LinkKind::loop_closure:
      return "loop_closure";
    case LinkKind::proximity:
      return "proximity";
  }
  return "unknown";
}

/// Parses the names of to_string(LinkKind); throws invalid_argument on anything else.
[[nodiscard]] inline LinkKind link_kind_from_string(std::string_view s) {
  if (s == "odometry") return LinkKind::odometry;
  if (s == "loop_closure") return LinkKind::loop_closure;
  if (s == "proximity") return LinkKind::proximity;
  throw invalid_argument("unknown link kind '" + std::string(s) + "'");
}

/// Which link kinds a walk may follow.
enum class LinkMask : std::uint8_t {
  time_only = 1u << static_cast<unsigned>(LinkKind::odometry),
  all = 0x7,
};

[[nodiscard]] constexpr bool follows(LinkMask m, LinkKind k) noexcept {
  return (static_cast<unsigned>(m) >> static_cast<unsigned>(k)) & 1u;
}

template <class Node>  // a GraphNode; checked below so that the first error names what is missing
class MapGraph {
  static_assert(detail::diagnose_graph_node<Node>(),
                "regionmem: MapGraph needs a GraphNode (see regionmem/graph/node.hpp)");

 public:
  using node_type = Node;
  using id_type = node_id_t<Node>;
  using position_type = node_position_t<Node>;
  using index_type = std::uint32_t;  ///< insertion order; a node's "age rank"

  /// A neighbour as returned by neighbours(): its id and the kind of the connecting link.
  struct Neighbor {
    id_type id;
    LinkKind kind;
  };

  /// A node reached by a neighbourhood walk and its graph distance from the start.
  struct Reached {
    id_type id;
    std::size_t depth;
  };

  /// An undirected link as listed by links() (a is the older end).
  struct Link {
    id_type a;
    id_type b;
    LinkKind kind;
    friend bool operator==(const Link&, const Link&) = default;
  };

 private:
  /// A link end packed in 4 bytes: the neighbour's index (30 bits) and the link kind (2 bits).
  struct Edge {
    std::uint32_t bits;
    [[nodiscard]] index_type to() const noexcept { return bits >> 2; }
    [[nodiscard]] LinkKind kind() const noexcept { return static_cast<LinkKind>(bits & 3u); }
    static Edge make(index_type to, LinkKind kind) noexcept {
      return Edge{(to << 2) | static_cast<std::uint32_t>(kind)};
    }
  };
  static constexpr index_type max_nodes = (index_type{1} << 30) - 1;

  /// The links of one node: up to 3 inline, else one heap array growing geometrically. 16 bytes,
  /// 4-byte aligned (the heap pointer is kept in the bytes of the first two inline slots).
  class EdgeList {
   public:
    EdgeList() noexcept = default;
    EdgeList(const EdgeList& o) : n_(o.n_) {
      if (o.on_heap()) {
        Edge* b = new Edge[o.size()];
        std::copy_n(o.data(), o.size(), b);
        set_heap(b, o.size());
      } else {
        std::copy_n(o.w_, inline_capacity, w_);
      }
    }
    EdgeList(EdgeList&& o) noexcept : n_(o.n_) {
      std::copy_n(o.w_, inline_capacity, w_);
      o.n_ = 0;
    }
    EdgeList& operator=(const EdgeList& o) {
      EdgeList t(o);
      swap(t);
      return *this;
    }
    EdgeList& operator=(EdgeList&& o) noexcept {
      EdgeList t(std::move(o));
      swap(t);
      return *this;
    }
    ~EdgeList() {
      if (on_heap()) delete[] heap();
    }
    void swap(EdgeList& o) noexcept {
      std::swap_ranges(w_, w_ + inline_capacity, o.w_);
      std::swap(n_, o.n_);
    }
    [[nodiscard]] std::uint32_t size() const noexcept { return n_ & ~(heap_flag | removed_flag); }
    /// The tombstone flag of a removed node (kept in the size word: no memory per node).
    [[nodiscard]] bool removed() const noexcept { return (n_ & removed_flag) != 0; }
    void set_removed(bool r) noexcept { n_ = r ? (n_ | removed_flag) : (n_ & ~removed_flag); }
    /// Removes the edge at position k, keeping the order of the others. Never throws; capacity stays.
    void erase_at(std::uint32_t k) noexcept {
      Edge* d = on_heap() ? heap() : w_;
      std::copy(d + k + 1, d + size(), d + k);
      --n_;
    }
    /// Inserts e at position k (k <= size()), into capacity an erase left. Never throws.
    void insert_at(std::uint32_t k, Edge e) noexcept {
      Edge* d = on_heap() ? heap() : w_;
      std::copy_backward(d + k, d + size(), d + size() + 1);
      d[k] = e;
      ++n_;
    }
    /// Position of the edge to `to`, or size() when there is none. O(size()).
    [[nodiscard]] std::uint32_t find(index_type to) const noexcept {
      const auto e = edges();
      return static_cast<std::uint32_t>(std::find_if(e.begin(), e.end(), [&](const Edge& x) { return x.to() == to; }) -
                                        e.begin());
    }
    [[nodiscard]] const Edge* data() const noexcept { return on_heap() ? heap() : w_; }
    [[nodiscard]] std::span<const Edge> edges() const noexcept { return {data(), size()}; }
    /// Makes room for one more edge (the heap array grows by half: 4, 6, 9, 13, ... edges); may
    /// throw std::bad_alloc, and nothing changes then.
    void reserve_one_more() {
      const std::uint32_t cap = on_heap() ? w_[2].bits : inline_capacity;
      if (size() < cap) return;
      const std::uint32_t grown = std::max<std::uint32_t>(inline_capacity + 1, size() + size() / 2);
      Edge* b = new Edge[grown];
      std::copy_n(data(), size(), b);
      if (on_heap()) delete[] heap();
      set_heap(b, grown);
      n_ |= heap_flag;
    }
    /// Appends; reserve_one_more() must have run first. Never throws.
    void push_back(Edge e) noexcept {
      (on_heap() ? heap() : w_)[size()] = e;
      ++n_;
    }
    /// Removes the newest edge (size() > 0). Never throws; the capacity stays.
    void pop_back() noexcept { --n_; }
    [[nodiscard]] Edge back() const noexcept { return data()[size() - 1]; }
    [[nodiscard]] std::size_t heap_bytes() const noexcept { return on_heap() ? w_[2].bits * sizeof(Edge) : 0; }

   private:
    static constexpr std::uint32_t inline_capacity = 3;
    static constexpr std::uint32_t heap_flag = 1u << 31;
    static constexpr std::uint32_t removed_flag = 1u << 30;  // degree < 2^30: at most max_nodes links
    [[nodiscard]] bool on_heap() const noexcept { return (n_ & heap_flag) != 0; }
    [[nodiscard]] Edge* heap() const noexcept {
      Edge* p;
      std::memcpy(&p, w_, sizeof p);
      return p;
    }
    void set_heap(Edge* p, std::uint32_t cap) noexcept {
      std::memcpy(w_, &p, sizeof p);
      w_[2].bits = cap;
    }
    static_assert(sizeof(Edge*) <= 2 * sizeof(Edge), "the heap pointer must fit in two inline slots");
    Edge w_[inline_capacity]{};
    std::uint32_t n_ = 0;
  };
  static_assert(sizeof(EdgeList) == 16);

 public:
  /// Range over the neighbours of one node, yielding Neighbor values. O(1) to create.
  class NeighborRange {
   public:
    class iterator {
     public:
      using iterator_category = std::forward_iterator_tag;
      using value_type = Neighbor;
      using difference_type = std::ptrdiff_t;
      using pointer = void;
      using reference = Neighbor;
      iterator() = default;
      iterator(const MapGraph* g, const Edge* e) : g_(g), e_(e) {}
      Neighbor operator*() const { return Neighbor{g_->id_at(e_->to()), e_->kind()}; }
      iterator& operator++() {
        ++e_;
        return *this;
      }
      iterator operator++(int) {
        auto t = *this;
        ++e_;
        return t;
      }
      friend bool operator==(const iterator& a, const iterator& b) { return a.e_ == b.e_; }

     private:
      const MapGraph* g_ = nullptr;
      const Edge* e_ = nullptr;
    };
    NeighborRange(const MapGraph* g, std::span<const Edge> edges) : g_(g), edges_(edges) {}
    [[nodiscard]] iterator begin() const { return {g_, edges_.data()}; }
    [[nodiscard]] iterator end() const { return {g_, edges_.data() + edges_.size()}; }
    [[nodiscard]] std::size_t size() const noexcept { return edges_.size(); }
    [[nodiscard]] bool empty() const noexcept { return edges_.empty(); }

   private:
    const MapGraph* g_;
    std::span<const Edge> edges_;
  };

  MapGraph() = default;

  /// Adds a node. Throws duplicate_id if its id is taken, non_finite_value if its position (or
  /// heading / stamp, when the type has them) is NaN or infinite. Strong guarantee.
  void add_node(Node node) {
    using T = node_traits<Node>;
    const id_type id = T::id(node);
    if (index_type i; find_slot(id, i))
      throw duplicate_id(adjacency_[i].removed() ? "removed node" : "node", static_cast<std::int64_t>(id));
    if (!T::position(node).allFinite())
      throw non_finite_value("node " + std::to_string(static_cast<std::int64_t>(id)) + ": position is not finite");
    if constexpr (node_has_heading_v<Node>) {
      if (!std::isfinite(T::heading(node)))
        throw non_finite_value("node " + std::to_string(static_cast<std::int64_t>(id)) + ": heading is not finite");
    }
    if constexpr (node_has_stamp_v<Node>) {
      if (!std::isfinite(T::stamp(node)))
        throw non_finite_value("node " + std::to_string(static_cast<std::int64_t>(id)) + ": stamp is not finite");
    }
    if (nodes_.size() >= max_nodes) throw invalid_argument("MapGraph is full (2^30 - 1 nodes)");
    const auto idx = static_cast<index_type>(nodes_.size());
    // Reserve everywhere first so that no push_back below can throw after a partial insert.
    reserve_one_more();
    if (dense_ && (nodes_.empty() || next_in_sequence(id))) {
      nodes_.push_back(std::move(node));  // capacity is there, but Node's own move/copy may throw
      if (idx == 0) first_id_ = id;
    } else if (dense_) {  // the first id out of sequence: index every id from now on
      std::unordered_map<id_type, index_type> built;
      built.reserve(nodes_.size() + 1);
      for (index_type i = 0; i < idx; ++i) built.emplace(id_at(i), i);
      built.emplace(id, idx);
      nodes_.push_back(std::move(node));
      index_ = std::move(built);  // noexcept from here on
      dense_ = false;
      sparse_from_ = idx;
    } else {
      const auto slot = index_.emplace(id, idx).first;  // may throw: nothing else changed yet
      try {
        nodes_.push_back(std::move(node));
      } catch (...) {
        index_.erase(slot);
        throw;
      }
    }
    adjacency_.emplace_back();  // capacity reserved; EdgeList() is noexcept
  }

  /// Moves node `id` to `position` (and `heading`, for node types with one), e.g. after pose-graph
  /// optimisation; links, ids and ages stay. Needs node_traits<Node>::set_position (and
  /// set_heading), which the member-based traits provide. Throws unknown_id, non_finite_value
  /// (nothing changed). Components that cache geometry are told separately
  /// (ScatteringClusterer::refresh_positions, RegionMemory::update_poses does both).
  void set_pose(id_type id, const position_type& position, std::optional<double> heading = std::nullopt) requires
      requires(Node& n, const position_type& p) {
    node_traits<Node>::set_position(n, p);
  }
  {
    const index_type i = checked_index(id);
    if (!position.allFinite())
      throw non_finite_value("node " + std::to_string(static_cast<std::int64_t>(id)) + ": position is not finite");
    if (heading) {
      if constexpr (node_has_heading_v<Node>) {
        if (!std::isfinite(*heading))
          throw non_finite_value("node " + std::to_string(static_cast<std::int64_t>(id)) + ": heading is not finite");
      } else {
        throw invalid_argument("set_pose: the node type has no heading");
      }
    }
    node_traits<Node>::set_position(nodes_[i], position);
    if constexpr (node_has_heading_v<Node>) {
      if (heading) node_traits<Node>::set_heading(nodes_[i], *heading);
    }
  }

  /// Adds an undirected link a–b. Returns false (and changes nothing) when a link between the two
  /// already exists, whatever its kind. Throws unknown_id for an unknown end, invalid_argument for
  /// a self-link. Strong guarantee.
  bool add_link(id_type a, id_type b, LinkKind kind) {
    const index_type ia = checked_index(a);
    const index_type ib = checked_index(b);
    if (ia == ib) throw invalid_argument("self-link on node " + std::to_string(static_cast<std::int64_t>(a)));
    if (has_edge(ia, ib)) return false;
    auto& ea = adjacency_[ia];
    auto& eb = adjacency_[ib];
    // Geometric growth (amortised O(1) per link); reserving both first means the push_backs below
    // cannot throw. If the second reserve throws, ea only grew capacity: unchanged observably.
    ea.reserve_one_more();
    eb.reserve_one_more();
    ea.push_back(Edge::make(ib, kind));
    eb.push_back(Edge::make(ia, kind));
    ++link_count_;
    return true;
  }

  /// What remove_link took out, enough for undo_remove_link to put it back exactly.
  struct RemovedLink {
    index_type a, b;           ///< the ends' indices
    std::uint32_t at_a, at_b;  ///< the link's position in each end's link order
    LinkKind kind;
  };

  /// Removes the link a–b (any kind) and returns what it was. Throws unknown_id for an unknown or
  /// removed end, invalid_argument when no link a–b exists (also a == b). Strong guarantee.
  /// O(deg(a) + deg(b)). The other links of a and b keep their order.
  RemovedLink remove_link(id_type a, id_type b) {
    const index_type ia = checked_index(a);
    const index_type ib = checked_index(b);
    auto& ea = adjacency_[ia];
    auto& eb = adjacency_[ib];
    const std::uint32_t ka = ea.find(ib);
    if (ia == ib || ka == ea.size())
      throw invalid_argument("remove_link: no link " + std::to_string(static_cast<std::int64_t>(a)) + "-" +
                             std::to_string(static_cast<std::int64_t>(b)));
    const std::uint32_t kb = eb.find(ia);
    const RemovedLink r{ia, ib, ka, kb, ea.edges()[ka].kind()};
    ea.erase_at(ka);
    eb.erase_at(kb);
    --link_count_;
    return r;
  }

  /// Puts back a link remove_link took out, at its old positions. For transactional callers:
  /// precondition, the graph's links at both ends are as remove_link left them. Never throws.
  void undo_remove_link(const RemovedLink& r) noexcept {
    adjacency_[r.a].insert_at(r.at_a, Edge::make(r.b, r.kind));
    adjacency_[r.b].insert_at(r.at_b, Edge::make(r.a, r.kind));
    ++link_count_;
  }

  /// What remove_node took out: the node's links (in order) and its position in each neighbour's
  /// link order, enough for undo_remove_node to put everything back exactly.
  class RemovedNode {
   public:
    [[nodiscard]] index_type index() const noexcept { return index_; }
    /// The removed links, as neighbours of the removed node in its link order.
    [[nodiscard]] std::vector<Neighbor> links(const MapGraph& g) const {
      std::vector<Neighbor> out;
      out.reserve(edges_.size());
      for (const Edge& e : edges_.edges()) out.push_back(Neighbor{g.id_at(e.to()), e.kind()});
      return out;
    }

   private:
    friend class MapGraph;
    index_type index_{};
    EdgeList edges_;
    std::vector<std::uint32_t> at_;  // position of the back-link in each neighbour, same order
  };

  /// Removes node `id` and every link it has; its index stays reserved and its id retired (see the
  /// header comment). Throws unknown_id (unknown or already removed), std::bad_alloc (before any
  /// change). Strong guarantee. O(deg(v) + Σ deg(u) over its neighbours u).
  RemovedNode remove_node(id_type id) {
    const index_type v = checked_index(id);
    RemovedNode r;
    r.index_ = v;
    r.at_.reserve(adjacency_[v].size());  // the only allocation: nothing has changed yet
    for (const Edge& e : adjacency_[v].edges()) r.at_.push_back(adjacency_[e.to()].find(v));
    for (std::size_t k = 0; k < r.at_.size(); ++k) adjacency_[adjacency_[v].edges()[k].to()].erase_at(r.at_[k]);
    link_count_ -= r.at_.size();
    r.edges_.swap(adjacency_[v]);  // the node's own links leave with the token (freed with it)
    r.edges_.set_removed(false);
    adjacency_[v].set_removed(true);
    ++removed_count_;
    return r;
  }

  /// Puts back a node remove_node took out, with its links at their old positions. For
  /// transactional callers: precondition, nothing changed the node's neighbours' links since.
  /// Never throws.
  void undo_remove_node(RemovedNode&& r) noexcept {
    const index_type v = r.index_;
    adjacency_[v] = std::move(r.edges_);  // clears the tombstone flag with the old size word
    const auto edges = adjacency_[v].edges();
    for (std::size_t k = edges.size(); k-- > 0;)
      adjacency_[edges[k].to()].insert_at(r.at_[k], Edge::make(v, edges[k].kind()));
    link_count_ += edges.size();
    --removed_count_;
  }

  /// Undoes the newest add_link(a, b) that returned true, for callers that make several changes
  /// as one transaction (RegionMemory). Precondition: no link was added to a or b since. Never
  /// throws; capacity stays.
  void undo_add_link(id_type a, id_type b) noexcept {
    index_type ia, ib;
    if (!find_index(a, ia) || !find_index(b, ib)) return;
    auto& ea = adjacency_[ia];
    auto& eb = adjacency_[ib];
    if (ea.size() == 0 || eb.size() == 0 || ea.back().to() != ib || eb.back().to() != ia) return;
    ea.pop_back();
    eb.pop_back();
    --link_count_;
  }

  /// Undoes the newest add_node() and the links added to that node since (each must still be the
  /// newest link of its other end). For transactional callers (RegionMemory). Never throws.
  void undo_add_node() noexcept {
    if (nodes_.empty()) return;
    const auto idx = static_cast<index_type>(nodes_.size() - 1);
    for (const Edge& e : adjacency_[idx].edges()) {
      auto& other = adjacency_[e.to()];
      if (other.size() > 0 && other.back().to() == idx) other.pop_back();
      --link_count_;
    }
    if (!dense_) {
      index_.erase(id_at(idx));
      if (idx == sparse_from_) {  // this node ended the consecutive ids: they are again
        index_.clear();
        dense_ = true;
      }
    }
    adjacency_.pop_back();
    nodes_.pop_back();
  }

  /// The index bound: nodes ever added, removed ones included (indices are [0, size())).
  [[nodiscard]] std::size_t size() const noexcept { return nodes_.size(); }
  /// Nodes present (size() minus the removed ones).
  [[nodiscard]] std::size_t live_count() const noexcept { return nodes_.size() - removed_count_; }
  /// Nodes removed so far (their indices stay reserved).
  [[nodiscard]] std::size_t removed_count() const noexcept { return removed_count_; }
  /// The index a removed node had; none for a live or unknown id. O(1) average.
  [[nodiscard]] std::optional<index_type> removed_index(id_type id) const noexcept {
    index_type i;
    if (find_slot(id, i) && adjacency_[i].removed()) return i;
    return std::nullopt;
  }
  /// False for the index of a removed node. Precondition: index < size().
  [[nodiscard]] bool alive_at(index_type index) const noexcept { return !adjacency_[index].removed(); }
  [[nodiscard]] bool empty() const noexcept { return nodes_.empty(); }
  [[nodiscard]] std::size_t link_count() const noexcept { return link_count_; }
  [[nodiscard]] bool contains(id_type id) const noexcept {
    index_type i;
    return find_index(id, i);
  }

  /// The node with this id; throws unknown_id.
  [[nodiscard]] const Node& node(id_type id) const { return nodes_[checked_index(id)]; }
  /// Insertion index ("age rank": larger is newer) of a node; throws unknown_id.
  [[nodiscard]] index_type index_of(id_type id) const { return checked_index(id); }
  /// The node added index-th. Precondition: index < size().
  [[nodiscard]] const Node& node_at(index_type index) const { return nodes_[index]; }
  /// The id of the node added index-th (while ids are consecutive: arithmetic, no memory read of the
  /// node). Precondition: index < size().
  [[nodiscard]] id_type id_at(index_type index) const {
    if (dense_) return static_cast<id_type>(static_cast<std::uint64_t>(first_id_) + index);
    return node_traits<Node>::id(nodes_[index]);
  }
  [[nodiscard]] const position_type& position(id_type id) const { return node_traits<Node>::position(node(id)); }
  /// All nodes in insertion order, removed ones included (check alive_at(index)).
  [[nodiscard]] std::span<const Node> nodes() const noexcept { return nodes_; }

  /// Neighbours of a node in the order their links were added; throws unknown_id. O(1) + O(degree)
  /// to iterate.
  [[nodiscard]] NeighborRange neighbors(id_type id) const {
    return NeighborRange(this, adjacency_[checked_index(id)].edges());
  }
  [[nodiscard]] std::size_t degree(id_type id) const { return adjacency_[checked_index(id)].size(); }
  /// Calls visit(neighbour index, link kind) for each link of the node at `index`, in link order,
  /// without any id lookup. Precondition: index < size(). O(degree).
  template <class Visit>
  void for_each_neighbor_at(index_type index, Visit&& visit) const {
    for (const Edge& e : adjacency_[index].edges()) visit(e.to(), e.kind());
  }

  /// True when a link a–b exists (any kind); throws unknown_id.
  [[nodiscard]] bool linked(id_type a, id_type b) const { return has_edge(checked_index(a), checked_index(b)); }

  /// Every link once, ordered by (older end, order of insertion at that end). O(n + links).
  [[nodiscard]] std::vector<Link> links() const {
    std::vector<Link> out;
    out.reserve(link_count_);
    for (index_type i = 0; i < nodes_.size(); ++i)
      for (const Edge& e : adjacency_[i].edges())
        if (i < e.to()) out.push_back(Link{id_at(i), id_at(e.to()), e.kind()});
    return out;
  }

  /// Breadth-first walk from `start` over links allowed by `mask`, visiting every node at graph
  /// distance 1..max_depth (the start itself is not visited) in order of distance, then newest
  /// first. `visit(id, depth)` returns true to go on, false to stop the walk. Throws unknown_id.
  /// Cost: O(nodes and links within max_depth) — the walk stops as soon as visit returns false.
  template <class Visit>
  void walk_neighborhood(id_type start, std::size_t max_depth, LinkMask mask, Visit&& visit) const {
    const index_type s = checked_index(start);
    VisitedSet seen;
    seen.insert(s);
    std::vector<index_type> frontier{s};
    std::vector<index_type> next;
    for (std::size_t depth = 1; depth <= max_depth && !frontier.empty(); ++depth) {
      next.clear();
      for (index_type u : frontier)
        for (const Edge& e : adjacency_[u].edges())
          if (follows(mask, e.kind()) && seen.insert(e.to())) next.push_back(e.to());
      std::sort(next.begin(), next.end(), [](index_type a, index_type b) { return a > b; });
      // The next level reads these nodes' links: start those independent loads now, while the
      // visitor looks at the nodes (on a large map most of them miss the cache).
#if defined(__GNUC__) || defined(__clang__)
      for (index_type v : next) __builtin_prefetch(&adjacency_[v]);
#endif
      for (index_type v : next)
        if (!visit(id_at(v), depth)) return;
      frontier.swap(next);
    }
  }

  /// The nodes walk_neighborhood() visits, up to max_count of them.
  [[nodiscard]] std::vector<Reached> neighborhood(
      id_type start, std::size_t max_depth, LinkMask mask,
      std::size_t max_count = std::numeric_limits<std::size_t>::max()) const {
    std::vector<Reached> out;
    if (max_count == 0) {
      (void)checked_index(start);
      return out;
    }
    walk_neighborhood(start, max_depth, mask, [&](id_type id, std::size_t d) {
      out.push_back(Reached{id, d});
      return out.size() < max_count;
    });
    return out;
  }

  /// Bytes held by the graph's own containers (nodes, id index, adjacency), for budgets: the sum
  /// of memory_parts().
  [[nodiscard]] std::size_t memory_bytes() const noexcept {
    std::size_t b = 0;
    memory_parts([&](std::string_view, std::size_t n) { b += n; });
    return b;
  }

  /// Calls visit(part name, bytes) for each container of the graph (vectors by capacity, the id
  /// index as one heap node per element plus its buckets); the parts add up to memory_bytes(). O(n).
  template <class Visit>
  void memory_parts(Visit&& visit) const {
    visit("object", sizeof(*this));
    visit("nodes", nodes_.capacity() * sizeof(Node));
    visit("adjacency", adjacency_.capacity() * sizeof(EdgeList));
    std::size_t heap = 0;
    for (const auto& a : adjacency_) heap += a.heap_bytes();
    visit("adjacency_heap", heap);
    // unordered_map: one heap node per element (value + next pointer + cached hash) + buckets.
    visit("id_index", index_.size() * (sizeof(std::pair<const id_type, index_type>) + 2 * sizeof(void*)) +
                          index_.bucket_count() * sizeof(void*));
  }

  /// True while every id so far followed the previous one by 1 (no id index is kept then).
  [[nodiscard]] bool consecutive_ids() const noexcept { return dense_; }

  void reserve(std::size_t n) {
    nodes_.reserve(n);
    adjacency_.reserve(n);
    if (!dense_) index_.reserve(n);
  }

 private:
  void reserve_one_more() {
    if (nodes_.size() == nodes_.capacity()) nodes_.reserve(std::max<std::size_t>(16, 2 * nodes_.size()));
    if (adjacency_.size() == adjacency_.capacity())
      adjacency_.reserve(std::max<std::size_t>(16, 2 * adjacency_.size()));
  }

  /// The nodes a walk has reached: open addressing on node indices (one allocation per doubling,
  /// none per insert), sized by the walk, not by the map.
  class VisitedSet {
   public:
    /// True when i was not in the set (and is now).
    bool insert(index_type i) {
      if (2 * (count_ + 1) > slots_.size()) grow();
      const std::size_t mask = slots_.size() - 1;
      for (std::size_t h = hash(i) & mask;; h = (h + 1) & mask) {
        if (slots_[h] == i) return false;
        if (slots_[h] == empty) {
          slots_[h] = i;
          ++count_;
          return true;
        }
      }
    }

   private:
    static constexpr index_type empty = std::numeric_limits<index_type>::max();  // > max_nodes
    static std::size_t hash(index_type i) noexcept { return static_cast<std::size_t>(i * 2654435761u); }
    void grow() {
      std::vector<index_type> old(std::max<std::size_t>(64, 2 * slots_.size()), empty);
      old.swap(slots_);
      count_ = 0;
      const std::size_t mask = slots_.size() - 1;
      for (const index_type i : old) {
        if (i == empty) continue;
        std::size_t h = hash(i) & mask;
        while (slots_[h] != empty) h = (h + 1) & mask;
        slots_[h] = i;
        ++count_;
      }
    }
    std::vector<index_type> slots_;
    std::size_t count_ = 0;
  };

  /// id == (id of the last node) + 1, without overflow. Precondition: !nodes_.empty().
  [[nodiscard]] bool next_in_sequence(id_type id) const noexcept {
    return id > first_id_ && static_cast<std::uint64_t>(id) - static_cast<std::uint64_t>(first_id_) == nodes_.size();
  }

  /// The index of a live node.
  [[nodiscard]] bool find_index(id_type id, index_type& out) const noexcept {
    return find_slot(id, out) && !adjacency_[out].removed();
  }

  /// The index an id was given, removed or not.
  [[nodiscard]] bool find_slot(id_type id, index_type& out) const noexcept {
    if (dense_) {
      if (nodes_.empty() || id < first_id_) return false;
      const std::uint64_t off = static_cast<std::uint64_t>(id) - static_cast<std::uint64_t>(first_id_);
      if (off >= nodes_.size()) return false;
      out = static_cast<index_type>(off);
      return true;
    }
    const auto it = index_.find(id);
    if (it == index_.end()) return false;
    out = it->second;
    return true;
  }

  [[nodiscard]] index_type checked_index(id_type id) const {
    index_type i;
    if (!find_index(id, i)) throw unknown_id("node", static_cast<std::int64_t>(id));
    return i;
  }

  [[nodiscard]] bool has_edge(index_type a, index_type b) const noexcept {
    const auto ea = adjacency_[a].edges();
    const auto eb = adjacency_[b].edges();
    const auto shorter = ea.size() <= eb.size() ? ea : eb;
    const index_type other = ea.size() <= eb.size() ? b : a;
    return std::any_of(shorter.begin(), shorter.end(), [&](const Edge& e) { return e.to() == other; });
  }

  std::vector<Node> nodes_;
  std::vector<EdgeList> adjacency_;
  std::unordered_map<id_type, index_type> index_;  // only once ids stopped being consecutive
  id_type first_id_{};
  bool dense_ = true;
  index_type sparse_from_ = 0;  // index of the node whose id ended the consecutive run
  std::size_t link_count_ = 0;
  std::size_t removed_count_ = 0;
};

REGIONMEM_END_NAMESPACE
