// SPDX-License-Identifier: BSD-3-Clause
// regionmem: readers for image-descriptor files and x,y position files.
//
// Descriptor file: one line per image, `NAME v1 v2 ... vD`, whitespace-separated (the format of
//   GardensPoint's embeddings/WALK.txt). Every line has the same D >= 1; every value a finite
//   number that fits a float. No blank lines, no header.
// Position file: one line per image, `x,y` (finite numbers, |x|, |y| <= 1e9; spaces allowed), no
//   header, no blank lines (the format of gp_pos.csv).
// Failure modes: unreadable file -> io_error; any malformed line -> parse_error naming the source
//   and the 1-based line; a dimension other than the expected one -> parse_error on that line.
// Complexity: O(file size). Thread-safety: reentrant.
#pragma once

#include <cmath>
#include <cstddef>
#include <istream>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "regionmem/core/error.hpp"
#include "regionmem/io/detail/text.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io {

/// Named descriptors in file order.
struct DescriptorSet {
  std::vector<std::string> names;
  std::vector<std::vector<float>> descriptors;
  [[nodiscard]] std::size_t size() const noexcept { return descriptors.size(); }
  [[nodiscard]] bool empty() const noexcept { return descriptors.empty(); }
  /// Common dimension D (0 when empty).
  [[nodiscard]] std::size_t dimension() const noexcept { return descriptors.empty() ? 0 : descriptors.front().size(); }
  [[nodiscard]] std::span<const float> operator[](std::size_t i) const noexcept { return descriptors[i]; }
};

/// Reads a descriptor stream. expected_dimension 0 = take D from the first line. An empty
/// stream gives an empty set unless require_nonempty.
[[nodiscard]] inline DescriptorSet read_descriptors(std::istream& in, const std::string& source,
                                                    std::size_t expected_dimension = 0, bool require_nonempty = true) {
  DescriptorSet out;
  std::string line;
  std::vector<std::string_view> tok;
  std::size_t lineno = 0, dim = expected_dimension;
  while (detail::get_line(in, line)) {
    ++lineno;
    detail::split(line, ' ', tok);
    if (tok.empty()) throw parse_error(source, lineno, "blank line");
    if (tok.size() < 2) throw parse_error(source, lineno, "a name but no numbers");
    const std::size_t d = tok.size() - 1;
    if (dim == 0) dim = d;
    if (d != dim)
      throw parse_error(source, lineno,
                        "descriptor has " + std::to_string(d) + " numbers, expected " + std::to_string(dim));
    std::vector<float> v(d);
    for (std::size_t j = 0; j < d; ++j) {
      const double x = detail::parse_finite(tok[j + 1], source, lineno, "value " + std::to_string(j + 1));
      if (std::abs(x) > static_cast<double>(std::numeric_limits<float>::max()))
        throw parse_error(source, lineno,
                          "value " + std::to_string(j + 1) + " '" + std::string(tok[j + 1]) + "' overflows float");
      v[j] = static_cast<float>(x);
    }
    out.names.emplace_back(tok[0]);
    out.descriptors.push_back(std::move(v));
  }
  if (in.bad()) throw io_error("read error in '" + source + "'");
  if (require_nonempty && out.empty()) throw parse_error(source, 1, "no descriptors");
  return out;
}

/// Reads a descriptor file (see read_descriptors(std::istream&, ...)).
[[nodiscard]] inline DescriptorSet read_descriptor_file(const std::string& path, std::size_t expected_dimension = 0) {
  std::ifstream in = detail::open_input(path);
  return read_descriptors(in, path, expected_dimension);
}

/// Reads `x,y` lines.
[[nodiscard]] inline std::vector<Eigen::Vector2d> read_positions(std::istream& in, const std::string& source,
                                                                 bool require_nonempty = true) {
  std::vector<Eigen::Vector2d> out;
  std::string line;
  std::vector<std::string_view> tok;
  std::size_t lineno = 0;
  while (detail::get_line(in, line)) {
    ++lineno;
    if (detail::trim(line).empty()) throw parse_error(source, lineno, "blank line");
    detail::split(line, ',', tok);
    if (tok.size() != 2)
      throw parse_error(source, lineno, "expected 'x,y', got " + std::to_string(tok.size()) + " fields");
    out.emplace_back(detail::parse_coordinate(tok[0], source, lineno, "x"),
                     detail::parse_coordinate(tok[1], source, lineno, "y"));
  }
  if (in.bad()) throw io_error("read error in '" + source + "'");
  if (require_nonempty && out.empty()) throw parse_error(source, 1, "no positions");
  return out;
}

/// Reads a position file (see read_positions(std::istream&, ...)).
[[nodiscard]] inline std::vector<Eigen::Vector2d> read_position_file(const std::string& path) {
  std::ifstream in = detail::open_input(path);
  return read_positions(in, path);
}

}  // namespace io
REGIONMEM_END_NAMESPACE
