// SPDX-License-Identifier: BSD-3-Clause
// regionmem: strict text parsing helpers shared by the readers (internal).
#pragma once

#include <charconv>
#include <cmath>
#include <cstddef>
#include <fstream>
#include <istream>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "regionmem/core/error.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io::detail {

/// Reads one line, stripping a trailing '\r' (CRLF files). Returns false at end of input.
inline bool get_line(std::istream& in, std::string& line) {
  if (!std::getline(in, line)) return false;
  if (!line.empty() && line.back() == '\r') line.pop_back();
  return true;
}

[[nodiscard]] inline bool is_space(char c) noexcept {
  return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f';
}

[[nodiscard]] inline std::string_view trim(std::string_view s) noexcept {
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

/// Splits on runs of whitespace when sep == ' ', else on every `sep` (fields trimmed).
inline void split(std::string_view s, char sep, std::vector<std::string_view>& out) {
  out.clear();
  if (sep == ' ') {
    std::size_t i = 0;
    while (i < s.size()) {
      while (i < s.size() && is_space(s[i])) ++i;
      std::size_t j = i;
      while (j < s.size() && !is_space(s[j])) ++j;
      if (j > i) out.push_back(s.substr(i, j - i));
      i = j;
    }
  } else {
    std::size_t start = 0;
    for (std::size_t i = 0; i <= s.size(); ++i) {
      if (i == s.size() || s[i] == sep) {
        out.push_back(trim(s.substr(start, i - start)));
        start = i + 1;
      }
    }
  }
}

/// Parses a finite double occupying the whole token; throws parse_error naming source and line.
[[nodiscard]] inline double parse_finite(std::string_view tok, const std::string& source, std::size_t line,
                                         std::string_view what) {
  double v = 0.0;
  const char* b = tok.data();
  const char* e = tok.data() + tok.size();
  if (b != e && *b == '+') ++b;
  auto [p, ec] = std::from_chars(b, e, v);
  if (ec == std::errc::result_out_of_range)
    throw parse_error(source, line, std::string(what) + " '" + std::string(tok) + "' is out of range");
  if (ec != std::errc() || p != e || tok.empty())
    throw parse_error(source, line, std::string(what) + " '" + std::string(tok) + "' is not a number");
  if (!std::isfinite(v))
    throw parse_error(source, line, std::string(what) + " '" + std::string(tok) + "' is not finite");
  return v;
}

/// Largest accepted magnitude of a map coordinate in metres (the readers refuse larger ones: such a
/// coordinate is no place on a map, and spatial hashes cannot bucket it).
inline constexpr double max_abs_coordinate = 1e9;

/// parse_finite for a map coordinate: also refuses |value| > max_abs_coordinate.
[[nodiscard]] inline double parse_coordinate(std::string_view tok, const std::string& source, std::size_t line,
                                             std::string_view what) {
  const double v = parse_finite(tok, source, line, what);
  if (std::abs(v) > max_abs_coordinate)
    throw parse_error(source, line,
                      std::string(what) + " '" + std::string(tok) + "' is out of range (|coordinate| > 1e9 m)");
  return v;
}

/// Parses a whole-token integer; throws parse_error on garbage or overflow.
template <class Int>
[[nodiscard]] Int parse_integer(std::string_view tok, const std::string& source, std::size_t line,
                                std::string_view what) {
  Int v{};
  auto [p, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), v);
  if (ec == std::errc::result_out_of_range)
    throw parse_error(source, line, std::string(what) + " '" + std::string(tok) + "' overflows");
  if (ec != std::errc() || p != tok.data() + tok.size() || tok.empty())
    throw parse_error(source, line, std::string(what) + " '" + std::string(tok) + "' is not an integer");
  return v;
}

/// Opens a file for reading or throws io_error naming it.
[[nodiscard]] inline std::ifstream open_input(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw io_error("cannot open '" + path + "' for reading");
  return in;
}

}  // namespace io::detail
REGIONMEM_END_NAMESPACE
