// SPDX-License-Identifier: BSD-3-Clause
// Several runs' optimised maps side by side, as one figure drawn two ways (SVG text and a Raster
// for PNG) from the same shapes, so the two pictures show the same thing.
//
// Each panel is one run: its scan cells (dark squares), its keyframe trajectory, its accepted
// closures (segments between the two keyframes' positions, in the run's colour) and, marked
// thick in magenta with a dot at each end, the reference closures the run did not recall; a
// title above and caption lines under the map. Every panel shares one world box and one scale, so
// a bend in one map is visible against the others. Heading lines on top, a legend and a footer
// under the panels. No printing; bad input throws std::invalid_argument naming the run and value.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "raster.hpp"
#include "regionmem/io/svg.hpp"

namespace mrpt_host {

/// One run's map, in world metres (y up) and keyframe ids.
struct MapRun {
  std::string title;                              ///< drawn above the panel
  std::string colour;                             ///< "#rrggbb" of its accepted closures
  double cell_m = 0.1;                            ///< side of a scan cell
  std::vector<std::array<long, 2>> cells;         ///< occupied cells: (ix, iy) -> (ix, iy) * cell_m
  std::vector<std::array<double, 2>> trajectory;  ///< keyframe positions, keyframe order
  std::vector<std::array<long, 2>> closures;      ///< accepted closures (keyframe ids)
  std::vector<std::array<long, 2>> missed;        ///< reference closures this run did not recall
  std::vector<std::string> caption;               ///< lines under the map; the first is drawn large
};

/// A shape in pixel coordinates (origin top-left, y down).
struct Shape {
  enum class Kind { rect, squares, line, polyline, disc, text } kind = Kind::rect;
  std::vector<std::array<double, 2>> points;  ///< rect: top-left and bottom-right; squares: centres;
                                              ///< line, polyline: vertices; disc: centre; text: baseline start
  double size = 1;                            ///< squares: side; line, polyline: width; disc: radius
  std::string colour = "#000000";
  double alpha = 1;
  std::string text;  ///< text only
  int scale = 2;     ///< text only: the font's pixel size (a glyph advances 6 * scale)
  bool bold = false;
};

struct Figure {
  int width = 0, height = 0;
  std::vector<Shape> shapes;
};

/// A legend entry: a swatch drawn like the thing it stands for, then the text.
struct LegendItem {
  enum class Swatch { squares, line, missed } swatch = Swatch::line;
  std::string colour, text;
};

namespace detail {
inline Shape text_shape(double x, double baseline, std::string s, int scale, std::string colour, bool bold = false) {
  Shape t;
  t.kind = Shape::Kind::text;
  t.points = {{x, baseline}};
  t.text = std::move(s);
  t.scale = scale;
  t.colour = std::move(colour);
  t.bold = bold;
  return t;
}
inline Shape line_shape(std::array<double, 2> a, std::array<double, 2> b, double width, std::string colour,
                        double alpha) {
  Shape l;
  l.kind = Shape::Kind::line;
  l.points = {a, b};
  l.size = width;
  l.colour = std::move(colour);
  l.alpha = alpha;
  return l;
}
inline Shape disc_shape(std::array<double, 2> c, double r, std::string colour) {
  Shape d;
  d.kind = Shape::Kind::disc;
  d.points = {c};
  d.size = r;
  d.colour = std::move(colour);
  return d;
}
inline Shape rect_shape(double x0, double y0, double x1, double y1, std::string colour, double alpha = 1) {
  Shape r;
  r.kind = Shape::Kind::rect;
  r.points = {{x0, y0}, {x1, y1}};
  r.colour = std::move(colour);
  r.alpha = alpha;
  return r;
}
inline void check_run(const MapRun& run) {
  (void)parse_colour(run.colour);
  if (!(run.cell_m > 0) || !std::isfinite(run.cell_m))
    throw std::invalid_argument("map '" + run.title + "': cell size " + std::to_string(run.cell_m) + " is not > 0");
  if (run.trajectory.empty()) throw std::invalid_argument("map '" + run.title + "' has no trajectory");
  for (const auto& p : run.trajectory)
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]))
      throw std::invalid_argument("map '" + run.title + "': a trajectory position is not finite");
  const auto n = static_cast<long>(run.trajectory.size());
  for (const auto* list : {&run.closures, &run.missed})
    for (const auto& c : *list)
      for (long id : c)
        if (id < 0 || id >= n)
          throw std::invalid_argument("map '" + run.title + "': closure keyframe " + std::to_string(id) +
                                      " is outside its trajectory of " + std::to_string(n) + " keyframes");
}
}  // namespace detail

inline constexpr const char* missed_colour = "#e6007e";
inline constexpr const char* cell_colour = "#3a3a3a";
inline constexpr const char* trajectory_colour = "#ffae42";

namespace detail {

/// The world box every run's cells and keyframes share, 1 m of room around.
struct WorldBox {
  double x0, y0, x1, y1;
};

inline WorldBox world_box(const std::vector<MapRun>& runs) {
  double x0 = std::numeric_limits<double>::infinity(), y0 = x0, x1 = -x0, y1 = -x0;
  auto extend = [&](double x, double y) {
    x0 = std::min(x0, x);
    x1 = std::max(x1, x);
    y0 = std::min(y0, y);
    y1 = std::max(y1, y);
  };
  for (const auto& r : runs) {
    for (const auto& c : r.cells) extend(static_cast<double>(c[0]) * r.cell_m, static_cast<double>(c[1]) * r.cell_m);
    for (const auto& p : r.trajectory) extend(p[0], p[1]);
  }
  return {x0 - 1, y0 - 1, x1 + 1, y1 + 1};
}

/// The line heights of side_by_side's text (first line of a block, the others).
inline constexpr int picture_line2 = 24, picture_line3 = 34;

/// One run's panel at (left, top), pw x ph pixels, `scale` pixels per metre: title, frame, cells,
/// trajectory, closures, missed closures, caption.
inline void draw_panel(Figure& f, const MapRun& r, const WorldBox& b, double left, double top, double pw, double ph,
                       double scale) {
  // Map (x, y) -> pixel: the box centred in the panel, y flipped.
  const double ox = left + (pw - (b.x1 - b.x0) * scale) / 2, oy = top + (ph - (b.y1 - b.y0) * scale) / 2;
  auto px = [&](double wx, double wy) {
    return std::array<double, 2>{ox + (wx - b.x0) * scale, oy + (b.y1 - wy) * scale};
  };
  f.shapes.push_back(text_shape(left, top - 12, r.title, 2, "#111111", true));
  f.shapes.push_back(rect_shape(left - 1, top - 1, left + pw + 1, top + ph + 1, "#bbbbbb"));
  f.shapes.push_back(rect_shape(left, top, left + pw, top + ph, "#ffffff"));
  Shape cells;
  cells.kind = Shape::Kind::squares;
  cells.size = std::max(1.0, r.cell_m * scale);
  cells.colour = cell_colour;
  for (const auto& c : r.cells)
    cells.points.push_back(px(static_cast<double>(c[0]) * r.cell_m, static_cast<double>(c[1]) * r.cell_m));
  f.shapes.push_back(std::move(cells));
  Shape traj;
  traj.kind = Shape::Kind::polyline;
  traj.size = 1.2;
  traj.colour = trajectory_colour;
  for (const auto& p : r.trajectory) traj.points.push_back(px(p[0], p[1]));
  f.shapes.push_back(std::move(traj));
  auto at = [&](long id) {
    return px(r.trajectory[static_cast<std::size_t>(id)][0], r.trajectory[static_cast<std::size_t>(id)][1]);
  };
  for (const auto& c : r.closures) f.shapes.push_back(line_shape(at(c[0]), at(c[1]), 1.4, r.colour, 0.85));
  for (const auto& c : r.missed) f.shapes.push_back(line_shape(at(c[0]), at(c[1]), 2.6, missed_colour, 0.9));
  for (const auto& c : r.missed)
    for (long id : c) f.shapes.push_back(disc_shape(at(id), 2.6, missed_colour));
  double cy = top + ph + 8;
  for (std::size_t i = 0; i < r.caption.size(); ++i) {
    cy += i == 0 ? picture_line3 : picture_line2;
    f.shapes.push_back(text_shape(left, cy, r.caption[i], i == 0 ? 3 : 2, i == 0 ? r.colour : "#222222", i == 0));
  }
}

/// The legend's row of swatches at baseline y from x = margin; returns the x after the last item.
inline double draw_legend(Figure& f, const std::vector<LegendItem>& legend, double y, double margin) {
  double lx = margin;
  for (const auto& item : legend) {
    const double sy = y - 7;
    switch (item.swatch) {
      case LegendItem::Swatch::squares: {
        Shape s;
        s.kind = Shape::Kind::squares;
        s.size = 4;
        s.colour = item.colour;
        for (int i = 0; i < 4; ++i) s.points.push_back({lx + 4 + 7.0 * i, sy + (i % 2 ? -3.0 : 3.0)});
        f.shapes.push_back(std::move(s));
        break;
      }
      case LegendItem::Swatch::line:
        f.shapes.push_back(line_shape({lx, sy}, {lx + 28, sy}, 2.5, item.colour, 1));
        break;
      case LegendItem::Swatch::missed:
        f.shapes.push_back(line_shape({lx, sy}, {lx + 28, sy}, 2.6, item.colour, 0.9));
        f.shapes.push_back(disc_shape({lx, sy}, 2.6, item.colour));
        f.shapes.push_back(disc_shape({lx + 28, sy}, 2.6, item.colour));
        break;
    }
    f.shapes.push_back(text_shape(lx + 38, y, item.text, 2, "#222222"));
    lx += 38 + BitmapFont::text_width(item.text, 2) + 30;
  }
  return lx;
}

}  // namespace detail

/// The runs left to right, each map panel `panel_px` wide (its height follows the shared world
/// box's aspect, at most 1.5 x the width). Throws std::invalid_argument for no run, a panel
/// narrower than 100 px, a bad colour, an empty or non-finite trajectory, a closure id outside a
/// trajectory.
inline Figure side_by_side(const std::vector<MapRun>& runs, const std::vector<std::string>& heading,
                           const std::vector<LegendItem>& legend, const std::string& footer, int panel_px = 620) {
  using detail::picture_line2;
  using detail::picture_line3;
  using detail::text_shape;
  if (runs.empty()) throw std::invalid_argument("side_by_side: no map to draw");
  if (panel_px < 100 || panel_px > 4000)
    throw std::invalid_argument("side_by_side: panel width " + std::to_string(panel_px) + " is outside 100 .. 4000");
  for (const auto& r : runs) detail::check_run(r);
  const detail::WorldBox b = detail::world_box(runs);
  const double pw = panel_px, ph = std::min(1.5 * pw, pw * (b.y1 - b.y0) / (b.x1 - b.x0));
  const double scale = std::min(pw / (b.x1 - b.x0), ph / (b.y1 - b.y0));

  const int margin = 24, gap = 28;
  Figure f;
  double y = margin;
  for (std::size_t i = 0; i < heading.size(); ++i) {
    y += i == 0 ? picture_line3 : picture_line2;
    f.shapes.push_back(text_shape(margin, y, heading[i], i == 0 ? 3 : 2, "#111111", i == 0));
  }
  const double panel_top = y + 20 + picture_line2;  // room for the panel titles
  std::size_t caption_lines = 0;
  for (const auto& r : runs) caption_lines = std::max(caption_lines, r.caption.size());
  for (std::size_t k = 0; k < runs.size(); ++k)
    detail::draw_panel(f, runs[k], b, margin + static_cast<double>(k) * (pw + gap), panel_top, pw, ph, scale);
  y = panel_top + ph + 8 +
      (caption_lines ? picture_line3 + static_cast<double>(caption_lines - 1) * picture_line2 : 0) + 16;
  y += picture_line2;
  const double lx = detail::draw_legend(f, legend, y, margin);
  if (!footer.empty()) {
    y += picture_line2 + 6;
    f.shapes.push_back(text_shape(margin, y, footer, 2, "#555555"));
  }
  const double right_legend = std::max(lx, margin + static_cast<double>(BitmapFont::text_width(footer, 2)));
  double right = margin + static_cast<double>(runs.size()) * (pw + gap) - gap;
  for (const auto& h : heading) right = std::max(right, margin + static_cast<double>(BitmapFont::text_width(h, 3)));
  f.width = static_cast<int>(std::ceil(std::max(right, right_legend) + margin));
  f.height = static_cast<int>(std::ceil(y + margin));
  return f;
}

/// The figure as an SVG document (text in a monospace font sized like the bitmap font).
inline std::string to_svg(const Figure& f) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(1);
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << f.width << "\" height=\"" << f.height
    << "\" viewBox=\"0 0 " << f.width << ' ' << f.height
    << "\">\n<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n";
  for (const auto& sh : f.shapes) {
    const auto& p = sh.points;
    switch (sh.kind) {
      case Shape::Kind::rect:
        s << "<rect x=\"" << p[0][0] << "\" y=\"" << p[0][1] << "\" width=\"" << p[1][0] - p[0][0] << "\" height=\""
          << p[1][1] - p[0][1] << "\" fill=\"" << sh.colour << "\" fill-opacity=\"" << sh.alpha << "\"/>\n";
        break;
      case Shape::Kind::squares: {
        if (p.empty()) break;
        s << "<path fill=\"" << sh.colour << "\" fill-opacity=\"" << sh.alpha << "\" d=\"";
        for (const auto& c : p)
          s << 'M' << c[0] - sh.size / 2 << ' ' << c[1] - sh.size / 2 << 'h' << sh.size << 'v' << sh.size << 'h'
            << -sh.size << 'z';
        s << "\"/>\n";
        break;
      }
      case Shape::Kind::line:
        s << "<line x1=\"" << p[0][0] << "\" y1=\"" << p[0][1] << "\" x2=\"" << p[1][0] << "\" y2=\"" << p[1][1]
          << "\" stroke=\"" << sh.colour << "\" stroke-width=\"" << sh.size << "\" stroke-opacity=\"" << sh.alpha
          << "\" stroke-linecap=\"round\"/>\n";
        break;
      case Shape::Kind::polyline:
        s << "<polyline fill=\"none\" stroke=\"" << sh.colour << "\" stroke-width=\"" << sh.size
          << "\" stroke-opacity=\"" << sh.alpha << "\" stroke-linejoin=\"round\" points=\"";
        for (const auto& c : p) s << c[0] << ',' << c[1] << ' ';
        s << "\"/>\n";
        break;
      case Shape::Kind::disc:
        s << "<circle cx=\"" << p[0][0] << "\" cy=\"" << p[0][1] << "\" r=\"" << sh.size << "\" fill=\"" << sh.colour
          << "\" fill-opacity=\"" << sh.alpha << "\"/>\n";
        break;
      case Shape::Kind::text:
        s << "<text x=\"" << p[0][0] << "\" y=\"" << p[0][1]
          << "\" font-family=\"DejaVu Sans Mono, monospace\" font-size=\"" << 10 * sh.scale << "\" fill=\"" << sh.colour
          << "\"" << (sh.bold ? " font-weight=\"bold\"" : "") << ">" << regionmem::io::escape_xml(sh.text)
          << "</text>\n";
        break;
    }
  }
  s << "</svg>\n";
  return s.str();
}

/// The figure rasterised (white background).
inline Raster to_raster(const Figure& f) {
  Raster r(f.width, f.height);
  for (const auto& sh : f.shapes) {
    const Rgb c = parse_colour(sh.colour);
    const auto& p = sh.points;
    switch (sh.kind) {
      case Shape::Kind::rect:
        r.fill_rect(p[0][0], p[0][1], p[1][0], p[1][1], c, sh.alpha);
        break;
      case Shape::Kind::squares: {
        // Whole pixels (no soft edge): thousands of small squares stay a few shades, which keeps
        // the PNG small.
        const double side = std::max(1.0, std::round(sh.size));
        for (const auto& q : p) {
          const double x = std::round(q[0] - side / 2), y = std::round(q[1] - side / 2);
          r.fill_rect(x, y, x + side, y + side, c, sh.alpha);
        }
        break;
      }
      case Shape::Kind::line:
        r.line(p[0][0], p[0][1], p[1][0], p[1][1], sh.size, c, sh.alpha);
        break;
      case Shape::Kind::polyline:
        for (std::size_t i = 1; i < p.size(); ++i)
          r.line(p[i - 1][0], p[i - 1][1], p[i][0], p[i][1], sh.size, c, sh.alpha);
        break;
      case Shape::Kind::disc:
        r.disc(p[0][0], p[0][1], sh.size, c, sh.alpha);
        break;
      case Shape::Kind::text:
        r.text(p[0][0], p[0][1], sh.text, sh.scale, c);
        if (sh.bold) r.text(p[0][0] + 1, p[0][1], sh.text, sh.scale, c);
        break;
    }
  }
  return r;
}

}  // namespace mrpt_host
