// SPDX-License-Identifier: BSD-3-Clause
// regionmem: map-node concepts and the node types regionmem ships.
//
// Concept `Position` (a point of the map)
//   Models: fixed-size Eigen column vectors of float or double with 2 or 3 rows
//           (Eigen::Vector2d, Eigen::Vector3f, ...).
//   Valid expressions: `p - q`, `p + q`, `p * s`, `p.squaredNorm()`, `P::Zero()`, `p.allFinite()`.
//   Invariant: the map uses finite positions only; inserting a NaN or infinite one throws.
//
// Concept `NodeIdType` (the host's node id)
//   Models: built-in integers of at most 64 bits (std::int64_t is the default). Ids need not be
//   dense or ordered by time; regionmem keeps its own insertion order for "age".
//
// Concept `GraphNode` (what MapGraph stores), through `node_traits<N>`
//   Associated types: node_traits<N>::id_type (a NodeIdType), node_traits<N>::position_type (a
//                     Position).
//   Valid expressions: node_traits<N>::id(n), node_traits<N>::position(n) (const reference).
//   Optional:          node_traits<N>::has_heading / heading(n) (radians, ground plane),
//                      node_traits<N>::has_stamp / stamp(n) (seconds).
//   The primary template reads public members `id` and `position` (and `heading`, `stamp` when
//   present), so a host struct with those member names models the concept as it is. A host type
//   with other names specialises `regionmem::node_traits<T>` (the small_gicp `Traits<T>` habit);
//   it never inherits from a regionmem base class.
//   Complexity: every trait access is O(1).
#pragma once

#include <concepts>
#include <cstdint>
#include <type_traits>

#include <Eigen/Core>

#include "regionmem/version.hpp"

REGIONMEM_BEGIN_NAMESPACE

template <class P>
concept Position = std::is_base_of_v<Eigen::MatrixBase<P>, P> &&(P::ColsAtCompileTime == 1) &&
                   (P::RowsAtCompileTime == 2 || P::RowsAtCompileTime == 3) && std::floating_point<typename P::Scalar>;

template <class Id>
concept NodeIdType = std::integral<Id> && !std::same_as<Id, bool> && (sizeof(Id) <= 8);

namespace detail {
template <class N>
concept has_id_and_position_members = requires(const N& n) {
  n.id;
  n.position;
};
template <class N>
concept has_heading_member = requires(const N& n) {
  { n.heading } -> std::convertible_to<double>;
};
template <class N>
concept has_stamp_member = requires(const N& n) {
  { n.stamp } -> std::convertible_to<double>;
};
}  // namespace detail

/// Traits through which regionmem reads a node. Specialise for host types with other member names.
template <class N>
struct node_traits {};

template <detail::has_id_and_position_members N>
struct node_traits<N> {
  using id_type = std::remove_cvref_t<decltype(std::declval<const N&>().id)>;
  using position_type = std::remove_cvref_t<decltype(std::declval<const N&>().position)>;
  static constexpr bool has_heading = detail::has_heading_member<N>;
  static constexpr bool has_stamp = detail::has_stamp_member<N>;
  static id_type id(const N& n) noexcept { return n.id; }
  static const position_type& position(const N& n) noexcept { return n.position; }
  /// Optional in a host's specialisation: lets MapGraph::set_pose move the node.
  static void set_position(N& n, const position_type& p) noexcept(std::is_nothrow_copy_assignable_v<position_type>) {
    n.position = p;
  }
  static void set_heading(N& n, double h) noexcept requires detail::has_heading_member<N> {
    n.heading = static_cast<decltype(n.heading)>(h);
  }
  static double heading(const N& n) noexcept requires detail::has_heading_member<N> {
    return static_cast<double>(n.heading);
  }
  static double stamp(const N& n) noexcept requires detail::has_stamp_member<N> { return static_cast<double>(n.stamp); }
};

template <class N>
concept GraphNode = requires(const N& n) {
  typename node_traits<N>::id_type;
  typename node_traits<N>::position_type;
  { node_traits<N>::id(n) } -> std::same_as<typename node_traits<N>::id_type>;
  { node_traits<N>::position(n) } -> std::convertible_to<const typename node_traits<N>::position_type&>;
}
&&NodeIdType<typename node_traits<N>::id_type>&& Position<typename node_traits<N>::position_type>;

namespace detail {
/// Names what a non-model of GraphNode lacks, in the first line of the compiler's error (the
/// concept's own notes do not name the member). Used by MapGraph; true for every GraphNode.
template <class N>
constexpr bool diagnose_graph_node() {
  if constexpr (requires {
                  typename node_traits<N>::id_type;
                  typename node_traits<N>::position_type;
                }) {
    static_assert(
        NodeIdType<typename node_traits<N>::id_type>,
        "regionmem: the node's `id` must be an integer type (not bool, at most 64 bits); see regionmem/graph/node.hpp");
    static_assert(Position<typename node_traits<N>::position_type>,
                  "regionmem: the node's `position` must be a fixed-size 2-D or 3-D Eigen vector of double "
                  "(Eigen::Vector2d / Eigen::Vector3d); see regionmem/graph/node.hpp");
    static_assert(GraphNode<N>,
                  "regionmem: node_traits<N> must provide static id(n) and position(n); see regionmem/graph/node.hpp");
  } else {
    static_assert(
        requires(const N& n) { n.id; },
        "regionmem: the node type has no public member `id` and no node_traits<N> specialisation; "
        "see regionmem/graph/node.hpp");
    static_assert(
        requires(const N& n) { n.position; },
        "regionmem: the node type has no public member `position` and no node_traits<N> specialisation; "
        "see regionmem/graph/node.hpp");
  }
  return GraphNode<N>;
}
}  // namespace detail

template <GraphNode N>
using node_id_t = typename node_traits<N>::id_type;
template <GraphNode N>
using node_position_t = typename node_traits<N>::position_type;

/// True when the node type carries a heading (radians in the ground plane).
template <GraphNode N>
inline constexpr bool node_has_heading_v = [] {
  if constexpr (requires { node_traits<N>::has_heading; })
    return bool(node_traits<N>::has_heading);
  else
    return false;
}();
/// True when the node type carries a timestamp (seconds).
template <GraphNode N>
inline constexpr bool node_has_stamp_v = [] {
  if constexpr (requires { node_traits<N>::has_stamp; })
    return bool(node_traits<N>::has_stamp);
  else
    return false;
}();

/// Marker for "this node carries no descriptor".
struct no_descriptor {
  friend bool operator==(no_descriptor, no_descriptor) = default;
};

/// A node with an id and a position only.
template <Position P, NodeIdType Id = std::int64_t>
struct PointNode {
  Id id{};
  P position{P::Zero()};
};

/// A pose node: id, position, ground-plane heading (radians), timestamp (seconds) and an optional
/// descriptor of the host's type (e.g. Eigen::VectorXf). regionmem never reads the descriptor; it is
/// there so a host can keep one node type.
template <Position P, class Descriptor = no_descriptor, NodeIdType Id = std::int64_t>
struct PoseNode {
  Id id{};
  P position{P::Zero()};
  double heading{0.0};
  double stamp{0.0};
  [[no_unique_address]] Descriptor descriptor{};
};

using PoseNode2d = PoseNode<Eigen::Vector2d>;
using PoseNode3d = PoseNode<Eigen::Vector3d>;

static_assert(Position<Eigen::Vector2d> && Position<Eigen::Vector3f>);
static_assert(!Position<Eigen::VectorXd> && !Position<Eigen::Vector4d> && !Position<Eigen::Vector2i>);
static_assert(GraphNode<PointNode<Eigen::Vector2d>> && GraphNode<PointNode<Eigen::Vector3f, int>>);
static_assert(GraphNode<PoseNode2d> && GraphNode<PoseNode3d>);
static_assert(node_has_heading_v<PoseNode2d> && !node_has_heading_v<PointNode<Eigen::Vector2d>>);

REGIONMEM_END_NAMESPACE
