// SPDX-License-Identifier: BSD-3-Clause
// Test-only: a from-scratch reference of the scattering clustering (paper §3, docs/clustering.md), written for clarity, not speed. Every
// decision recomputes every statistic from the positions: m_tot from all graph links between
// clustered nodes (O(map) per call), gaps by all pairs (O(|C|²)), connectivity by a fresh search.
// It shares no code with include/regionmem/clustering/scattering_clusterer.hpp.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <numbers>
#include <set>
#include <unordered_map>
#include <vector>

#include "regionmem/clustering/changes.hpp"
#include "regionmem/clustering/scattering_clusterer.hpp"

namespace regionmem_test {

using regionmem::RegionId;
using regionmem::clustering::ClusteringMode;
using regionmem::clustering::ScatteringParams;

/// Statistics of one set of positions, from scratch.
struct ReferenceStats {
  double mesh = 0, req = 0, scattering = 0;
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
};

template <class Graph>
class ReferenceClusterer {
 public:
  using Id = typename Graph::id_type;
  using P = typename Graph::position_type;

  ReferenceClusterer(const Graph& g, ScatteringParams p) : g_(g), p_(p) {}

  static double dist(const P& a, const P& b) { return (a - b).template cast<double>().norm(); }

  /// m_tot: mean length of every graph link whose two ends are clustered.
  [[nodiscard]] double global_mesh() const {
    double sum = 0;
    std::size_t n = 0;
    for (const auto& l : g_.links())
      if (region_.count(l.a) && region_.count(l.b)) {
        sum += dist(g_.position(l.a), g_.position(l.b));
        ++n;
      }
    return n == 0 ? 0.0 : sum / static_cast<double>(n);
  }
  [[nodiscard]] double s_default() const {
    const double K = std::pow(3.0, 0.25) / std::sqrt(2 * std::numbers::pi);
    return global_mesh() * p_.mesh_shape_factor / (2 * std::numbers::pi * K);
  }
  [[nodiscard]] double threshold() const { return s_default() * std::pow(p_.desired_cardinality, 1.5) / 2; }

  /// Stats of a set of positions with the current m_tot.
  [[nodiscard]] ReferenceStats stats(const std::vector<P>& pts) const {
    ReferenceStats st;
    const std::size_t n = pts.size();
    P c = P::Zero();
    for (const auto& q : pts) c += q;
    c /= static_cast<typename P::Scalar>(n);
    st.centroid = c.template head<2>().template cast<double>();
    if (n <= 1) {
      st.scattering = s_default();
      return st;
    }
    double gaps = 0;
    for (std::size_t i = 0; i < n; ++i) {
      double best = std::numeric_limits<double>::infinity();
      for (std::size_t j = 0; j < n; ++j) {
        const double d = dist(pts[i], pts[j]);
        if (j != i && d > 0) best = std::min(best, d);
      }
      if (std::isfinite(best)) gaps += best;
    }
    st.mesh = gaps / static_cast<double>(n);
    const double K = std::pow(3.0, 0.25) / std::sqrt(2 * std::numbers::pi);
    st.req = K * st.mesh * std::sqrt(static_cast<double>(n));
    double sq = 0;
    for (const auto& q : pts) sq += std::pow(dist(q, c), 2);
    st.scattering = sq / (st.req + p_.epsilon);
    return st;
  }

  [[nodiscard]] std::vector<P> positions(const std::vector<Id>& ids) const {
    std::vector<P> out;
    for (Id i : ids) out.push_back(g_.position(i));
    return out;
  }
  [[nodiscard]] ReferenceStats region_stats(RegionId r) const { return stats(positions(members_.at(r))); }

  regionmem::RegionChanges<Id> add_node(Id v) {
    regionmem::RegionChanges<Id> ch;
    order_.push_back(v);
    region_[v] = regionmem::no_region;  // clustered: its links count in m_tot from now on
    std::vector<Id> nb = clustered_neighbors(v);
    std::vector<RegionId> cand;
    if (!nb.empty()) {
      if (p_.mode == ClusteringMode::static_regions) {
        Id pred = nb[0];
        for (Id u : nb)
          if (rank(u) > rank(pred)) pred = u;
        cand.push_back(region_.at(pred));
      } else {
        std::set<RegionId> s;
        for (Id u : nb) s.insert(region_.at(u));
        cand.assign(s.begin(), s.end());
      }
    }
    const P pv = g_.position(v);
    RegionId best = regionmem::no_region;
    double best_inc = 0;
    const double limit = threshold() + s_default();
    for (RegionId r : cand) {
      auto pts = positions(members_.at(r));
      const double before = stats(pts).scattering;
      pts.push_back(pv);
      const auto after = stats(pts);
      const double inc = after.scattering - before;
      if (inc <= limit && dist(pv, centroid_of(pts)) <= p_.radius_upper_bound &&
          (best == regionmem::no_region || inc < best_inc)) {
        best = r;
        best_inc = inc;
      }
    }
    if (best == regionmem::no_region) {
      best = next_++;
      ch.created.push_back(best);
    }
    region_[v] = best;
    members_[best].push_back(v);
    ch.assigned.push_back({v, best});
    if (p_.mode == ClusteringMode::dynamic_regions) {
      std::vector<Id> work{v};
      work.insert(work.end(), nb.begin(), nb.end());
      reassign(work, ch);
    }
    return ch;
  }

  regionmem::RegionChanges<Id> add_link(Id a, Id b) {
    regionmem::RegionChanges<Id> ch;
    if (p_.mode == ClusteringMode::dynamic_regions) {
      std::vector<Id> work{a, b};
      reassign(work, ch);
    }
    return ch;
  }

  [[nodiscard]] RegionId region_of(Id v) const { return region_.at(v); }
  [[nodiscard]] const std::map<RegionId, std::vector<Id>>& members() const { return members_; }

  /// Is the node set connected through graph links inside the set?
  [[nodiscard]] bool connected(const std::vector<Id>& ids) const {
    if (ids.size() <= 1) return true;
    std::set<Id> in(ids.begin(), ids.end()), seen{ids[0]};
    std::vector<Id> stack{ids[0]};
    while (!stack.empty()) {
      Id u = stack.back();
      stack.pop_back();
      for (const auto& n : g_.neighbors(u))
        if (in.count(n.id) && seen.insert(n.id).second) stack.push_back(n.id);
    }
    return seen.size() == in.size();
  }

 private:
  static P centroid_of(const std::vector<P>& pts) {
    P c = P::Zero();
    for (const auto& q : pts) c += q;
    return c / static_cast<typename P::Scalar>(pts.size());
  }
  [[nodiscard]] std::size_t rank(Id u) const {
    return static_cast<std::size_t>(std::find(order_.begin(), order_.end(), u) - order_.begin());
  }
  [[nodiscard]] std::vector<Id> clustered_neighbors(Id v) const {
    std::vector<Id> out;
    for (const auto& n : g_.neighbors(v))
      if (n.id != v && region_.count(n.id) && region_.at(n.id) != regionmem::no_region) out.push_back(n.id);
    return out;
  }

  void reassign(std::vector<Id>& work, regionmem::RegionChanges<Id>& ch) {
    std::set<Id> moved;
    for (std::size_t i = 0; i < work.size(); ++i) {
      const Id x = work[i];
      if (moved.count(x)) continue;
      const RegionId from = region_.at(x);
      auto& old = members_.at(from);
      if (old.size() <= 1) continue;
      std::set<RegionId> cand;
      for (Id u : clustered_neighbors(x))
        if (region_.at(u) != from) cand.insert(region_.at(u));
      const P px = g_.position(x);
      RegionId best = regionmem::no_region;
      double best_add = 0;
      for (RegionId r : cand) {
        auto pts = positions(members_.at(r));
        const double before = stats(pts).scattering;
        pts.push_back(px);
        if (!(dist(px, centroid_of(pts)) <= p_.radius_upper_bound)) continue;
        const double add = stats(pts).scattering - before;
        if (best == regionmem::no_region || add < best_add) {
          best = r;
          best_add = add;
        }
      }
      if (best == regionmem::no_region) continue;
      std::vector<Id> rest;
      for (Id u : old)
        if (u != x) rest.push_back(u);
      const double rem = stats(positions(rest)).scattering - stats(positions(old)).scattering;
      if (!(rem + best_add < 0) || !connected(rest)) continue;
      old = rest;
      members_[best].push_back(x);
      region_[x] = best;
      moved.insert(x);
      ch.moved.push_back({x, from, best});
      for (Id u : clustered_neighbors(x))
        if (region_.at(u) == from) work.push_back(u);
    }
  }

  const Graph& g_;
  ScatteringParams p_;
  std::unordered_map<Id, RegionId> region_;
  std::map<RegionId, std::vector<Id>> members_;
  std::vector<Id> order_;
  RegionId next_ = 0;
};

}  // namespace regionmem_test
