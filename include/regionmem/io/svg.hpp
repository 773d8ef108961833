// SPDX-License-Identifier: BSD-3-Clause
// regionmem: a small SVG canvas for pictures of maps (world coordinates in metres, y up).
//
// The canvas maps a world box onto a pixel area with equal scale on both axes (y flipped so that
// north is up), collects elements as text, and writes them to a stream or file. No printing.
// Thread-safety: one canvas per thread.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <ostream>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "regionmem/core/error.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io {

/// Escapes &, <, >, " and ' for SVG text and attributes.
[[nodiscard]] inline std::string escape_xml(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  for (char c : s) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&apos;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

/// A colour for region `index`: 12 well-separated hues, cycled with three lightness levels.
[[nodiscard]] inline std::string region_color(std::uint32_t index) {
  static constexpr const char* base[12] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
                                           "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#393b79", "#637939"};
  static constexpr const char* light[12] = {"#aec7e8", "#ffbb78", "#98df8a", "#ff9896", "#c5b0d5", "#c49c94",
                                            "#f7b6d2", "#c7c7c7", "#dbdb8d", "#9edae5", "#6b6ecf", "#b5cf6b"};
  static constexpr const char* dark[12] = {"#0b3c5d", "#a04000", "#145214", "#7b1010", "#4b2c6f", "#4d2f28",
                                           "#8e2c6e", "#3d3d3d", "#6b6b10", "#0b6470", "#1b1c44", "#334010"};
  // Permute so that consecutive region ids get distant hues.
  const std::uint32_t h = (index * 5u) % 12u;
  switch ((index / 12u) % 3u) {
    case 0:
      return base[h];
    case 1:
      return dark[h];
    default:
      return light[h];
  }
}

class SvgCanvas {
 public:
  /// width/height in pixels; `world` the box to show (grown by nothing: pass a box that contains
  /// what you draw); margin in pixels around it. Throws invalid_argument for an empty box or
  /// non-positive sizes.
  SvgCanvas(double width_px, double height_px, const Eigen::AlignedBox2d& world, double margin_px = 30.0)
      : width_(width_px), height_(height_px) {
    if (!(width_px > 0) || !(height_px > 0) || !(margin_px >= 0) || 2 * margin_px >= std::min(width_px, height_px))
      throw invalid_argument("SvgCanvas: bad size or margin");
    if (world.isEmpty() || !world.min().allFinite() || !world.max().allFinite())
      throw invalid_argument("SvgCanvas: world box is empty or not finite");
    Eigen::Vector2d size = world.sizes().cwiseMax(1e-9);
    scale_ = std::min((width_px - 2 * margin_px) / size.x(), (height_px - 2 * margin_px) / size.y());
    const Eigen::Vector2d used = size * scale_;
    offset_ = Eigen::Vector2d((width_px - used.x()) / 2, (height_px - used.y()) / 2);
    origin_ = world.min();
    world_height_ = size.y();
  }

  [[nodiscard]] Eigen::Vector2d to_px(const Eigen::Vector2d& w) const {
    return {offset_.x() + (w.x() - origin_.x()) * scale_,
            offset_.y() + (world_height_ - (w.y() - origin_.y())) * scale_};
  }
  [[nodiscard]] double scale() const noexcept { return scale_; }  ///< pixels per metre
  [[nodiscard]] double width() const noexcept { return width_; }
  [[nodiscard]] double height() const noexcept { return height_; }

  void line(const Eigen::Vector2d& a, const Eigen::Vector2d& b, std::string_view stroke, double width_px = 1.0,
            double opacity = 1.0, std::string_view dash = "") {
    const auto p = to_px(a), q = to_px(b);
    body_ << "<line x1=\"" << num(p.x()) << "\" y1=\"" << num(p.y()) << "\" x2=\"" << num(q.x()) << "\" y2=\""
          << num(q.y()) << "\" stroke=\"" << stroke << "\" stroke-width=\"" << num(width_px) << "\"";
    if (opacity < 1.0) body_ << " stroke-opacity=\"" << num(opacity) << "\"";
    if (!dash.empty()) body_ << " stroke-dasharray=\"" << dash << "\"";
    body_ << "/>\n";
  }

  void polyline(const std::vector<Eigen::Vector2d>& pts, std::string_view stroke, double width_px = 1.0,
                double opacity = 1.0) {
    if (pts.empty()) return;
    body_ << "<polyline fill=\"none\" stroke=\"" << stroke << "\" stroke-width=\"" << num(width_px) << "\"";
    if (opacity < 1.0) body_ << " stroke-opacity=\"" << num(opacity) << "\"";
    body_ << " points=\"";
    for (const auto& w : pts) {
      const auto p = to_px(w);
      body_ << num(p.x()) << ',' << num(p.y()) << ' ';
    }
    body_ << "\"/>\n";
  }

  void circle(const Eigen::Vector2d& c, double r_px, std::string_view fill, std::string_view stroke = "none",
              double stroke_px = 1.0, double opacity = 1.0) {
    const auto p = to_px(c);
    body_ << "<circle cx=\"" << num(p.x()) << "\" cy=\"" << num(p.y()) << "\" r=\"" << num(r_px) << "\" fill=\"" << fill
          << "\"";
    if (stroke != "none") body_ << " stroke=\"" << stroke << "\" stroke-width=\"" << num(stroke_px) << "\"";
    if (opacity < 1.0) body_ << " fill-opacity=\"" << num(opacity) << "\"";
    body_ << "/>\n";
  }

  /// A cross marker of half-size r_px (centroids, events).
  void cross(const Eigen::Vector2d& c, double r_px, std::string_view stroke, double width_px = 1.5) {
    const auto p = to_px(c);
    body_ << "<path d=\"M" << num(p.x() - r_px) << ',' << num(p.y() - r_px) << " L" << num(p.x() + r_px) << ','
          << num(p.y() + r_px) << " M" << num(p.x() - r_px) << ',' << num(p.y() + r_px) << " L" << num(p.x() + r_px)
          << ',' << num(p.y() - r_px) << "\" stroke=\"" << stroke << "\" stroke-width=\"" << num(width_px)
          << "\" fill=\"none\"/>\n";
  }

  /// Text at a pixel position (legends, titles).
  void text_px(const Eigen::Vector2d& px, std::string_view text, double size_px = 12.0, std::string_view fill = "#222",
               std::string_view anchor = "start") {
    body_ << "<text x=\"" << num(px.x()) << "\" y=\"" << num(px.y()) << "\" font-family=\"sans-serif\" font-size=\""
          << num(size_px) << "\" fill=\"" << fill << "\" text-anchor=\"" << anchor << "\">" << escape_xml(text)
          << "</text>\n";
  }

  /// Text at a world position.
  void text(const Eigen::Vector2d& w, std::string_view s, double size_px = 10.0, std::string_view fill = "#222",
            std::string_view anchor = "middle") {
    text_px(to_px(w), s, size_px, fill, anchor);
  }

  void rect_px(const Eigen::Vector2d& top_left, const Eigen::Vector2d& size, std::string_view fill,
               std::string_view stroke = "none", double opacity = 1.0) {
    body_ << "<rect x=\"" << num(top_left.x()) << "\" y=\"" << num(top_left.y()) << "\" width=\"" << num(size.x())
          << "\" height=\"" << num(size.y()) << "\" fill=\"" << fill << "\"";
    if (stroke != "none") body_ << " stroke=\"" << stroke << "\"";
    if (opacity < 1.0) body_ << " fill-opacity=\"" << num(opacity) << "\"";
    body_ << "/>\n";
  }

  /// A legend box at the top-left corner: one line per entry, with an optional colour swatch.
  struct LegendEntry {
    std::string text;
    std::string color;  // empty: no swatch
  };
  void legend(const std::vector<LegendEntry>& entries, double size_px = 12.0) {
    if (entries.empty()) return;
    std::size_t longest = 0;
    for (const auto& e : entries) longest = std::max(longest, e.text.size());
    const double w = 24 + 0.6 * size_px * static_cast<double>(longest),
                 h = (size_px + 4) * static_cast<double>(entries.size()) + 8;
    rect_px({8, 8}, {w, h}, "#ffffff", "#999999", 0.85);
    double y = 8 + size_px + 2;
    for (const auto& e : entries) {
      if (!e.color.empty()) rect_px({14, y - size_px + 2}, {size_px - 2, size_px - 2}, e.color);
      text_px({14 + (e.color.empty() ? 0 : size_px + 2), y}, e.text, size_px);
      y += size_px + 4;
    }
  }

  /// Inserts a raw SVG element (caller's responsibility to be valid).
  void raw(std::string_view element) { body_ << element << '\n'; }

  [[nodiscard]] std::string str() const {
    std::ostringstream o;
    o << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << num(width_)
      << "\" height=\"" << num(height_) << "\" viewBox=\"0 0 " << num(width_) << ' ' << num(height_) << "\">\n"
      << "<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n"
      << body_.str() << "</svg>\n";
    return o.str();
  }

  void write(std::ostream& out) const { out << str(); }

  /// Writes the picture to a file; throws io_error when it cannot.
  void write_file(const std::string& path) const {
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    if (!f) throw io_error("cannot open '" + path + "' for writing");
    f << str();
    f.flush();
    if (!f) throw io_error("write to '" + path + "' failed");
  }

 private:
  static std::string num(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.2f", v);
    return buf;
  }
  double width_, height_, scale_ = 1.0, world_height_ = 1.0;
  Eigen::Vector2d offset_{0, 0}, origin_{0, 0};
  std::ostringstream body_;
};

}  // namespace io
REGIONMEM_END_NAMESPACE
