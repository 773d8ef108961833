// SPDX-License-Identifier: BSD-3-Clause
// Test-only reference model of the working-memory manager: every query and every policy rule of
// the working-memory update (paper §4.1, Algorithms 1–2; docs/integration.md) written the obvious
// way (flat vectors, full scans, a breadth-first walk over a link list), with no index to keep
// consistent. The model-based tests compare WorkingMemory against it.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <vector>

#include <Eigen/Core>

#include "regionmem/clustering/changes.hpp"
#include "regionmem/core/types.hpp"
#include "regionmem/graph/map_graph.hpp"
#include "regionmem/memory/working_memory.hpp"

namespace regionmem_test {

using regionmem::LinkKind;
using regionmem::no_region;
using regionmem::RegionId;
using regionmem::ScoredRegion;
using regionmem::memory::Place;

enum class RefPolicy { region, rtabmap, unbounded };

struct RefNode {
  std::int64_t id;
  Eigen::Vector2d pos;
  bool tracked = false;
  Place place = Place::stm;
  RegionId region = no_region;
  int weight = 0;
  std::uint64_t entered = 0;  // WM: the step it entered WM
};

struct RefLink {
  std::size_t a, b;  // ages
  LinkKind kind;
};

struct RefDecision {
  std::vector<std::int64_t> retrieved, transferred, immune;
  std::optional<std::int64_t> entered_wm;
};

struct RefMemory {
  RefPolicy policy = RefPolicy::region;
  std::size_t capacity = 50;
  std::size_t stm_size = 10;
  std::vector<RefNode> nodes;  // index = age
  std::vector<RefLink> links;
  std::optional<std::size_t> last_lc;  // age
  std::uint64_t clock = 0;             // steps taken

  // ---- plain queries ----
  [[nodiscard]] std::size_t age_of(std::int64_t id) const {
    for (std::size_t i = 0; i < nodes.size(); ++i)
      if (nodes[i].id == id) return i;
    throw std::logic_error("reference: unknown id");
  }
  [[nodiscard]] std::size_t count(Place p) const {
    std::size_t n = 0;
    for (const auto& v : nodes) n += (v.tracked && v.place == p) ? 1 : 0;
    return n;
  }
  [[nodiscard]] std::vector<std::int64_t> in_place(Place p) const {  // oldest first
    std::vector<std::int64_t> out;
    for (const auto& v : nodes)
      if (v.tracked && v.place == p) out.push_back(v.id);
    return out;
  }
  [[nodiscard]] std::vector<std::int64_t> in_region(RegionId r, Place p) const {
    std::vector<std::int64_t> out;
    for (const auto& v : nodes)
      if (v.tracked && v.place == p && v.region == r) out.push_back(v.id);
    return out;
  }
  [[nodiscard]] std::set<RegionId> regions() const {
    std::set<RegionId> out;
    for (const auto& v : nodes)
      if (v.tracked) out.insert(v.region);
    return out;
  }

  /// Breadth-first walk: nodes at distance 1..depth from `start` along allowed links, by distance
  /// then newest first.
  [[nodiscard]] std::vector<std::size_t> walk(std::size_t start, std::size_t depth, bool time_only) const {
    std::vector<std::size_t> order;
    std::vector<bool> seen(nodes.size(), false);
    seen[start] = true;
    std::vector<std::size_t> frontier{start};
    for (std::size_t d = 1; d <= depth && !frontier.empty(); ++d) {
      std::vector<std::size_t> next;
      for (std::size_t u : frontier)
        for (const RefLink& l : links) {
          if (time_only && l.kind != LinkKind::odometry) continue;
          std::size_t w = nodes.size();
          if (l.a == u) w = l.b;
          else if (l.b == u) w = l.a;
          if (w == nodes.size() || seen[w]) continue;
          seen[w] = true;
          next.push_back(w);
        }
      std::sort(next.begin(), next.end(), std::greater<>());
      order.insert(order.end(), next.begin(), next.end());
      frontier = next;
    }
    return order;
  }

  // ---- the step ----
  struct Plan {
    const RefMemory* m;
    std::vector<std::size_t> retrieved, immune, transferred;
    [[nodiscard]] bool has(const std::vector<std::size_t>& v, std::size_t a) const {
      return std::find(v.begin(), v.end(), a) != v.end();
    }
    bool retrieve(std::size_t a) {
      if (m->nodes[a].place != Place::ltm || has(retrieved, a)) return false;
      retrieved.push_back(a);
      return true;
    }
    bool immunize(std::size_t a) {
      const bool ok = m->nodes[a].place == Place::wm || has(retrieved, a);
      if (!ok || has(immune, a)) return false;
      immune.push_back(a);
      return true;
    }
    bool transfer(std::size_t a) {
      if (has(immune, a) || has(retrieved, a) || has(transferred, a) || m->nodes[a].place != Place::wm) return false;
      transferred.push_back(a);
      return true;
    }
    [[nodiscard]] std::size_t wm_after() const { return m->count(Place::wm) + retrieved.size() - transferred.size(); }
  };

  static std::size_t share(double ratio, std::size_t n) {
    return std::min(n, static_cast<std::size_t>(std::floor(ratio * static_cast<double>(n))));
  }

  [[nodiscard]] float score(const std::vector<ScoredRegion>& s, RegionId r) const {
    for (const auto& x : s)
      if (x.region == r) return x.score;
    return 0.0f;
  }

  /// Applies one step; the node (with its links) must already be appended to nodes/links.
  RefDecision step(std::int64_t id, std::optional<std::int64_t> h_id, const std::vector<ScoredRegion>& scores,
                   const regionmem::RegionChanges<std::int64_t>* ch, bool lc) {
    const std::size_t v = age_of(id);
    nodes[v].tracked = true;
    nodes[v].place = Place::stm;
    nodes[v].region = no_region;
    nodes[v].weight = 0;
    if (ch) apply_changes(*ch);
    RefDecision d;
    if (count(Place::stm) > stm_size) {
      const std::size_t oldest = age_of(in_place(Place::stm).front());
      nodes[oldest].place = Place::wm;
      nodes[oldest].entered = clock;
      d.entered_wm = nodes[oldest].id;
    }
    Plan p{this, {}, {}, {}};
    std::optional<std::size_t> h;
    if (h_id) h = age_of(*h_id);
    const std::size_t n = capacity;
    const std::size_t wm_now = count(Place::wm);
    if (policy != RefPolicy::unbounded) {
      // U1: up to 2 LTM nodes around h, time links first then all, depth 17; immune.
      if (h) {
        std::size_t got = 0;
        for (bool time_only : {true, false}) {
          if (got >= 2) break;
          for (std::size_t a : walk(*h, 17, time_only)) {
            if (!nodes[a].tracked) continue;
            if (nodes[a].place == Place::ltm && p.retrieve(a)) {
              ++got;
              p.immunize(a);
            }
            if (got >= 2) break;
          }
        }
      }
    }
    if (policy == RefPolicy::region) {
      const std::size_t k2 = share(0.25, n);
      const std::size_t reserved = 2 + k2;
      std::size_t got = 0;
      if (k2 > 0)
        for (std::size_t a : walk(v, stm_size + k2 + 1, false)) {
          if (nodes[a].tracked && nodes[a].place == Place::wm) {
            p.immunize(a);
            ++got;
          }
          if (got >= k2) break;
        }
      // U3
      const std::size_t k3 = n > reserved ? n - reserved : 0;
      std::vector<ScoredRegion> ranked = scores;
      std::sort(ranked.begin(), ranked.end(), regionmem::more_likely);
      std::size_t counted = 0;
      for (const auto& s : ranked) {
        if (counted >= k3) break;
        counted += std::min(in_region(s.region, Place::wm).size(), k3 - counted);
        for (std::int64_t x : in_region(s.region, Place::ltm)) {
          if (counted >= k3) break;
          p.retrieve(age_of(x));
          ++counted;
        }
      }
      // eviction
      std::vector<RegionId> rs;
      for (RegionId r : regions())
        if (!in_region(r, Place::wm).empty()) rs.push_back(r);
      std::sort(rs.begin(), rs.end(), [&](RegionId a, RegionId b) {
        const float sa = score(scores, a), sb = score(scores, b);
        if (sa != sb) return sa < sb;
        return a > b;
      });
      for (RegionId r : rs)
        for (std::int64_t x : in_region(r, Place::wm)) {
          if (p.wm_after() <= n) break;
          p.transfer(age_of(x));
        }
    } else if (policy == RefPolicy::rtabmap) {
      const Eigen::Vector2d here = nodes[v].pos;
      auto near = [&](Place pl, bool skip_retrieved) {
        std::vector<std::pair<double, std::size_t>> out;
        for (std::size_t a = 0; a < nodes.size(); ++a) {
          if (!nodes[a].tracked || nodes[a].place != pl || (skip_retrieved && p.has(p.retrieved, a))) continue;
          const double d2 = (nodes[a].pos - here).squaredNorm();
          if (d2 <= 100.0) out.emplace_back(d2, a);
        }
        std::sort(out.begin(), out.end(), [](const auto& x, const auto& y) {
          return x.first != y.first ? x.first < y.first : x.second > y.second;
        });
        return out;
      };
      // local retrieval: 2 LTM nodes within 10 m, immune
      auto lr = near(Place::ltm, true);
      for (std::size_t i = 0; i < lr.size() && i < 2; ++i) {
        p.retrieve(lr[i].second);
        p.immunize(lr[i].second);
      }
      // h and its time neighbours (depth 17)
      if (h) {
        p.immunize(*h);
        for (std::size_t a : walk(*h, 17, true))
          if (nodes[a].tracked) p.immunize(a);
      }
      // local immunity: WM within 10 m, nearest first, up to 25 % of WM
      auto li = near(Place::wm, false);
      const std::size_t cap = share(0.25, wm_now);
      for (std::size_t i = 0; i < li.size() && i < cap; ++i) p.immunize(li[i].second);
      // recent WM after the last loop closure, while fewer than 20 % of WM
      if (last_lc) {
        std::vector<std::size_t> recent;
        for (std::size_t a = *last_lc; a < nodes.size(); ++a)
          if (nodes[a].tracked && nodes[a].place == Place::wm) recent.push_back(a);
        if (!recent.empty() && static_cast<double>(recent.size()) < 0.2 * static_cast<double>(wm_now))
          for (std::size_t a : recent) p.immunize(a);
      }
      // transfer (new + retrieved) + 1 by (weight, step it entered WM, age)
      if (p.wm_after() > n) {
        std::size_t k = (d.entered_wm ? 1u : 0u) + p.retrieved.size() + 1;
        std::vector<std::size_t> order;
        for (std::size_t a = 0; a < nodes.size(); ++a)
          if (nodes[a].tracked && nodes[a].place == Place::wm) order.push_back(a);
        std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
          return nodes[a].weight != nodes[b].weight ? nodes[a].weight < nodes[b].weight
                                                    : nodes[a].entered < nodes[b].entered;
        });
        for (std::size_t a : order) {
          if (k == 0) break;
          if (p.transfer(a)) --k;
        }
      }
    }
    for (std::size_t a : p.retrieved) {
      nodes[a].place = Place::wm;
      nodes[a].entered = clock;
      d.retrieved.push_back(nodes[a].id);
    }
    for (std::size_t a : p.transferred) {
      nodes[a].place = Place::ltm;
      d.transferred.push_back(nodes[a].id);
    }
    for (std::size_t a : p.immune) d.immune.push_back(nodes[a].id);
    if (lc) last_lc = v;
    ++clock;
    return d;
  }

  void apply_changes(const regionmem::RegionChanges<std::int64_t>& ch) {
    for (const auto& a : ch.assigned) nodes[age_of(a.node)].region = a.region;
    for (const auto& mv : ch.moved) nodes[age_of(mv.node)].region = mv.to;
  }
};

}  // namespace regionmem_test
