// SPDX-License-Identifier: BSD-3-Clause
// The MRPT host's picture writer (examples/hosts/mrpt_graphslam/raster.hpp, map_picture.hpp;
// MRPT-free): a valid PNG (signature, IHDR, every chunk's CRC checked by an independent CRC-32,
// IDAT inflating to the raster's rows), the raster's drawing and clipping, the side-by-side figure
// (one geometry, SVG and raster alike; missed closures marked), bad input.
#include <zlib.h>

#include <catch2/catch.hpp>

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "map_picture.hpp"

using mrpt_host::Raster;
using mrpt_host::Rgb;

namespace {

/// CRC-32 (ISO 3309, the PNG one), bit by bit: written independently of zlib's table version.
std::uint32_t crc32_bitwise(const std::uint8_t* p, std::size_t n) {
  std::uint32_t c = 0xFFFFFFFFu;
  for (std::size_t i = 0; i < n; ++i) {
    c ^= p[i];
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? (c >> 1) ^ 0xEDB88320u : c >> 1;
  }
  return c ^ 0xFFFFFFFFu;
}

std::uint32_t be32(const std::vector<std::uint8_t>& b, std::size_t at) {
  return (std::uint32_t{b.at(at)} << 24) | (std::uint32_t{b.at(at + 1)} << 16) | (std::uint32_t{b.at(at + 2)} << 8) |
         std::uint32_t{b.at(at + 3)};
}

struct Chunk {
  std::string type;
  std::vector<std::uint8_t> data;
};

/// Splits a PNG into chunks, checking the signature, every length and every CRC.
std::vector<Chunk> chunks_of(const std::vector<std::uint8_t>& png) {
  const std::vector<std::uint8_t> signature{0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  REQUIRE(png.size() >= 8);
  REQUIRE(std::vector<std::uint8_t>(png.begin(), png.begin() + 8) == signature);
  std::vector<Chunk> out;
  std::size_t at = 8;
  while (at < png.size()) {
    REQUIRE(at + 12 <= png.size());
    const std::uint32_t len = be32(png, at);
    REQUIRE(at + 12 + len <= png.size());
    Chunk c;
    c.type.assign(png.begin() + static_cast<std::ptrdiff_t>(at + 4), png.begin() + static_cast<std::ptrdiff_t>(at + 8));
    c.data.assign(png.begin() + static_cast<std::ptrdiff_t>(at + 8),
                  png.begin() + static_cast<std::ptrdiff_t>(at + 8 + len));
    CHECK(be32(png, at + 8 + len) == crc32_bitwise(png.data() + at + 4, len + 4));
    out.push_back(std::move(c));
    at += 12 + len;
  }
  return out;
}

}  // namespace

TEST_CASE("encode_png: signature, IHDR, CRCs, and IDAT inflates to the raster's rows", "[picture]") {
  Raster r(3, 2, {255, 255, 255});
  r.fill_rect(0, 0, 1, 1, {255, 0, 0});
  r.fill_rect(2, 1, 3, 2, {0, 0, 255});
  const auto png = mrpt_host::encode_png(r);
  const auto chunks = chunks_of(png);
  REQUIRE(chunks.size() == 3);
  REQUIRE(chunks[0].type == "IHDR");
  REQUIRE(chunks[0].data.size() == 13);
  CHECK(be32(chunks[0].data, 0) == 3);  // width
  CHECK(be32(chunks[0].data, 4) == 2);  // height
  CHECK(chunks[0].data[8] == 8);        // bits per channel
  CHECK(chunks[0].data[9] == 2);        // RGB
  CHECK(chunks[0].data[10] == 0);
  CHECK(chunks[0].data[11] == 0);
  CHECK(chunks[0].data[12] == 0);
  CHECK(chunks[1].type == "IDAT");
  CHECK(chunks[2].type == "IEND");
  CHECK(chunks[2].data.empty());

  std::vector<std::uint8_t> raw(2 * (1 + 3 * 3) + 16);
  uLongf n = raw.size();
  REQUIRE(uncompress(raw.data(), &n, chunks[1].data.data(), static_cast<uLong>(chunks[1].data.size())) == Z_OK);
  raw.resize(n);
  const std::vector<std::uint8_t> expected{
      0, 255, 0,   0,   255, 255, 255, 255, 255, 255,   // row 0: red, white, white
      0, 255, 255, 255, 255, 255, 255, 0,   0,   255};  // row 1: white, white, blue
  CHECK(raw == expected);
}

TEST_CASE("Raster: exact fills, blending, clipping, text inside its box, bad sizes", "[picture]") {
  Raster r(20, 12, {255, 255, 255});
  r.fill_rect(2, 2, 4, 4, {10, 20, 30});
  CHECK(r.at(2, 2) == Rgb{10, 20, 30});
  CHECK(r.at(3, 3) == Rgb{10, 20, 30});
  CHECK(r.at(4, 4) == Rgb{255, 255, 255});
  r.fill_rect(6, 2, 6.5, 3, {0, 0, 0});  // half a pixel: half the weight
  CHECK(r.at(6, 2) == Rgb{128, 128, 128});
  // Shapes partly or wholly outside are clipped, never written out of bounds.
  r.line(-50, -50, 100, 100, 3, {0, 0, 0});
  r.disc(-100, 5, 3, {0, 0, 0});
  r.fill_rect(-10, -10, 1, 1, {0, 255, 0});
  CHECK(r.at(0, 0) == Rgb{0, 255, 0});
  CHECK(r.at(10, 10).r < 60);  // on the diagonal line

  Raster t(40, 20, {255, 255, 255});
  t.text(2, 12, "Ag", 1, {0, 0, 0});  // 'A' from x = 2, rows 12 - 7 = 5 .. 11; 'g' descends to row 13
  std::size_t inked = 0;
  for (int y = 0; y < 20; ++y)
    for (int x = 0; x < 40; ++x)
      if (t.at(x, y) == Rgb{0, 0, 0}) {
        ++inked;
        CHECK(x >= 2);
        CHECK(x < 2 + 2 * 6);
        CHECK(y >= 5);
        CHECK(y <= 13);
      }
  CHECK(inked > 20);
  CHECK(t.at(2, 11) == Rgb{0, 0, 0});   // 'A': the left leg's foot on the baseline
  CHECK(t.at(10, 13) == Rgb{0, 0, 0});  // 'g': the bottom of its descender
  CHECK(mrpt_host::BitmapFont::text_width("Ag", 3) == 36);

  CHECK_THROWS_AS(Raster(0, 5), std::invalid_argument);
  CHECK_THROWS_AS(Raster(5, Raster::max_side + 1), std::invalid_argument);
  CHECK_THROWS_AS(t.text(0, 10, "x", 0, {0, 0, 0}), std::invalid_argument);
  CHECK_THROWS_AS(r.at(20, 0), std::out_of_range);
  CHECK(mrpt_host::parse_colour("#1f77B4") == Rgb{0x1f, 0x77, 0xb4});
  CHECK_THROWS_AS(mrpt_host::parse_colour("1f77b4"), std::invalid_argument);
  CHECK_THROWS_AS(mrpt_host::parse_colour("#1f77g4"), std::invalid_argument);
}

namespace {
mrpt_host::MapRun square_run(const std::string& colour) {
  mrpt_host::MapRun run;
  run.title = "run";
  run.colour = colour;
  run.cell_m = 0.5;
  for (long i = 0; i <= 20; ++i) {
    run.cells.push_back({i, 0});
    run.cells.push_back({i, 20});
  }
  run.trajectory = {{1, 1}, {9, 1}, {9, 9}, {1, 9}, {1, 1.5}};
  run.closures = {{0, 4}};
  run.caption = {"recall 1/2 = 50.0 %", "second line"};
  return run;
}
}  // namespace

TEST_CASE("side_by_side: one geometry for SVG and PNG, missed closures marked, bad input refused", "[picture]") {
  auto a = square_run("#1f77b4"), b = square_run("#d62728");
  a.missed = {{1, 3}};  // from (9, 1) to (1, 9): the panel's diagonal
  const auto fig = mrpt_host::side_by_side(
      {a, b}, {"title", "subtitle"}, {{mrpt_host::LegendItem::Swatch::missed, mrpt_host::missed_colour, "missed"}},
      "footer", 200);
  REQUIRE(fig.width > 2 * 200);
  REQUIRE(fig.height > 200);
  const auto svg = mrpt_host::to_svg(fig);
  CHECK(svg.find("<svg") == 0);
  CHECK(svg.find("recall 1/2 = 50.0 %") != std::string::npos);
  CHECK(svg.find(std::string("stroke=\"") + mrpt_host::missed_colour + "\"") != std::string::npos);

  const Raster r = mrpt_host::to_raster(fig);
  CHECK(r.width() == fig.width);
  CHECK(r.height() == fig.height);
  // The missed closure's midpoint, world (5, 5), is the centre of the first panel's world box.
  const mrpt_host::Shape* missed = nullptr;
  for (const auto& s : fig.shapes)  // the panels' shapes come before the legend's
    if (!missed && s.kind == mrpt_host::Shape::Kind::line && s.colour == mrpt_host::missed_colour) missed = &s;
  REQUIRE(missed != nullptr);
  const int mx = static_cast<int>((missed->points[0][0] + missed->points[1][0]) / 2);
  const int my = static_cast<int>((missed->points[0][1] + missed->points[1][1]) / 2);
  const Rgb m = r.at(mx, my), want = mrpt_host::parse_colour(mrpt_host::missed_colour);
  CHECK(std::abs(int{m.r} - int{want.r}) < 40);
  CHECK(std::abs(int{m.g} - int{want.g}) < 40);
  CHECK(std::abs(int{m.b} - int{want.b}) < 40);
  // The same point in the second panel (no missed closure there) is not magenta.
  const int offset = static_cast<int>(std::lround(200 + 28));
  CHECK(r.at(mx + offset, my).g > 150);

  auto bad = square_run("#000000");
  bad.closures = {{0, 5}};  // the trajectory has 5 keyframes: ids 0 .. 4
  CHECK_THROWS_WITH(mrpt_host::side_by_side({bad}, {}, {}, "", 200), Catch::Contains("closure keyframe 5"));
  auto colour = square_run("red");
  CHECK_THROWS_AS(mrpt_host::side_by_side({colour}, {}, {}, "", 200), std::invalid_argument);
  auto empty = square_run("#000000");
  empty.trajectory.clear();
  empty.closures.clear();
  CHECK_THROWS_AS(mrpt_host::side_by_side({empty}, {}, {}, "", 200), std::invalid_argument);
  CHECK_THROWS_AS(mrpt_host::side_by_side({}, {}, {}, "", 200), std::invalid_argument);
  CHECK_THROWS_AS(mrpt_host::side_by_side({a}, {}, {}, "", 50), std::invalid_argument);
}
