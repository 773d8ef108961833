// SPDX-License-Identifier: BSD-3-Clause
// regionmem: SVG picture of a clustered map graph — nodes coloured by region, links (odometry
// solid, loop/proximity dashed), region centroids as crosses, and a legend with the parameters.
// 3-D positions are drawn by their first two coordinates.
//
// Complexity: O(nodes + links). Failure modes: io_error when the file cannot be written;
// invalid_argument for non-positive sizes. No printing. Reentrant.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/io/svg.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io {

struct ClusteringSvgOptions {
  double width_px = 1200.0;
  double height_px = 1000.0;
  double node_radius_px = 2.5;
  bool draw_links = true;
  bool draw_centroids = true;
  bool label_regions = false;  ///< write each region id next to its centroid
  std::string title;           ///< first legend line (e.g. the trajectory name); empty: none
};

namespace detail {
inline std::string fmt_num(double v, const char* f = "%.3g") {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}
template <class P>
Eigen::Vector2d ground(const P& p) {
  return Eigen::Vector2d(static_cast<double>(p[0]), static_cast<double>(p[1]));
}
}  // namespace detail

/// The picture as SVG text.
template <class Graph, class Metric>
[[nodiscard]] std::string clustering_svg(const clustering::ScatteringClusterer<Graph, Metric>& c,
                                         const ClusteringSvgOptions& o = {}) {
  const Graph& g = c.graph();
  Eigen::AlignedBox2d box;
  for (const auto& n : g.nodes()) {
    const auto id = node_traits<typename Graph::node_type>::id(n);
    if (c.contains(id)) box.extend(detail::ground(g.position(id)));
  }
  if (box.isEmpty()) box.extend(Eigen::Vector2d(0, 0));
  const Eigen::Vector2d pad = (box.sizes() * 0.03).cwiseMax(1.0);
  box.extend(box.min() - pad);
  box.extend(box.max() + pad);
  SvgCanvas svg(o.width_px, o.height_px, box);

  if (o.draw_links) {
    for (const auto& l : g.links()) {
      if (!c.contains(l.a) || !c.contains(l.b)) continue;
      const bool same = c.region_of(l.a) == c.region_of(l.b);
      const auto a = detail::ground(g.position(l.a)), b = detail::ground(g.position(l.b));
      if (l.kind == LinkKind::odometry)
        svg.line(a, b, same ? region_color(c.region_of(l.a)) : "#999999", 1.2, same ? 0.8 : 0.6);
      else
        svg.line(a, b, "#555555", 0.7, 0.45, "3,3");
    }
  }
  for (const auto& n : g.nodes()) {
    const auto id = node_traits<typename Graph::node_type>::id(n);
    if (!c.contains(id)) continue;
    svg.circle(detail::ground(g.position(id)), o.node_radius_px, region_color(c.region_of(id)));
  }
  const auto rs = c.regions();
  std::size_t largest = 0, smallest = rs.empty() ? 0 : c.node_count();
  for (RegionId r : rs) {
    largest = std::max(largest, c.region_size(r));
    smallest = std::min(smallest, c.region_size(r));
    if (o.draw_centroids) svg.cross(detail::ground(c.centroid(r)), 4.0, "#000000", 1.5);
    if (o.label_regions) svg.text(detail::ground(c.centroid(r)), std::to_string(r), 10.0, "#000000", "start");
  }
  const auto& p = c.params();
  std::vector<SvgCanvas::LegendEntry> legend;
  if (!o.title.empty()) legend.push_back({o.title, ""});
  legend.push_back({"scattering clustering, " + std::string(clustering::to_string(p.mode)) + " mode", ""});
  legend.push_back({"n\u0304 = " + detail::fmt_num(p.desired_cardinality) +
                        ", f = " + detail::fmt_num(p.mesh_shape_factor) +
                        ", R_ub = " + detail::fmt_num(p.radius_upper_bound) + " m",
                    ""});
  legend.push_back({std::to_string(c.node_count()) + " nodes, " + std::to_string(rs.size()) + " regions (sizes " +
                        std::to_string(smallest) + "\u2013" + std::to_string(largest) + ")",
                    ""});
  legend.push_back({"m_tot = " + detail::fmt_num(c.global_mesh()) + " m, T = " + detail::fmt_num(c.threshold()), ""});
  legend.push_back({"+ centroid, dashed: loop/proximity link", ""});
  svg.legend(legend, 13.0);
  // Scale bar, bottom left.
  const double metres = std::pow(10.0, std::floor(std::log10(std::max(1.0, box.sizes().maxCoeff() / 5))));
  const double px = metres * svg.scale();
  const Eigen::Vector2d at(20, o.height_px - 20);
  svg.raw("<line x1=\"" + detail::fmt_num(at.x(), "%.1f") + "\" y1=\"" + detail::fmt_num(at.y(), "%.1f") + "\" x2=\"" +
          detail::fmt_num(at.x() + px, "%.1f") + "\" y2=\"" + detail::fmt_num(at.y(), "%.1f") +
          "\" stroke=\"#000\" stroke-width=\"2\"/>");
  svg.text_px({at.x(), at.y() - 5}, detail::fmt_num(metres, "%.0f") + " m", 12.0);
  return svg.str();
}

/// Writes the picture; io_error when it cannot.
template <class Graph, class Metric>
void write_clustering_svg(const std::string& path, const clustering::ScatteringClusterer<Graph, Metric>& c,
                          const ClusteringSvgOptions& o = {}) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) throw io_error("cannot open '" + path + "' for writing");
  f << clustering_svg(c, o);
  f.flush();
  if (!f) throw io_error("write to '" + path + "' failed");
}

}  // namespace io
REGIONMEM_END_NAMESPACE
