// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the exception family for errors a caller can cause.
//
// Every mutating call that throws one of these leaves its object as it was (strong guarantee)
// unless its own documentation says otherwise. Messages name the offending value.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>

#include "regionmem/version.hpp"

REGIONMEM_BEGIN_NAMESPACE

/// Base of every exception regionmem throws on purpose.
class error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A parameter outside its documented domain (negative capacity, NaN threshold, ...).
class invalid_argument : public error {
 public:
  using error::error;
};

/// A non-finite value (NaN or infinity) where a finite one is required.
class non_finite_value : public invalid_argument {
 public:
  using invalid_argument::invalid_argument;
};

/// A descriptor or vector whose dimension differs from the one the object was built for.
class dimension_mismatch : public invalid_argument {
 public:
  dimension_mismatch(const std::string& what_for, std::size_t expected, std::size_t got)
      : invalid_argument(what_for + ": expected dimension " + std::to_string(expected) + ", got " +
                         std::to_string(got)),
        expected_(expected),
        got_(got) {}
  [[nodiscard]] std::size_t expected() const noexcept { return expected_; }
  [[nodiscard]] std::size_t got() const noexcept { return got_; }

 private:
  std::size_t expected_;
  std::size_t got_;
};

/// An id the object does not know.
class unknown_id : public error {
 public:
  unknown_id(const std::string& what_kind, std::int64_t id)
      : error("unknown " + what_kind + " id " + std::to_string(id)), id_(id) {}
  [[nodiscard]] std::int64_t id() const noexcept { return id_; }

 private:
  std::int64_t id_;
};

/// An id that is already taken.
class duplicate_id : public error {
 public:
  duplicate_id(const std::string& what_kind, std::int64_t id)
      : error("duplicate " + what_kind + " id " + std::to_string(id)), id_(id) {}
  [[nodiscard]] std::int64_t id() const noexcept { return id_; }

 private:
  std::int64_t id_;
};

/// Malformed input text: names the source (file name or "<stream>") and the 1-based line.
class parse_error : public error {
 public:
  parse_error(const std::string& source, std::size_t line, const std::string& message)
      : error(source + ":" + std::to_string(line) + ": " + message), source_(source), line_(line) {}
  [[nodiscard]] const std::string& source() const noexcept { return source_; }
  [[nodiscard]] std::size_t line() const noexcept { return line_; }

 private:
  std::string source_;
  std::size_t line_;
};

/// A serialised document that is well-formed but inconsistent, of another schema or version.
class format_error : public error {
 public:
  using error::error;
};

/// A file that cannot be opened, read or written.
class io_error : public error {
 public:
  using error::error;
};

REGIONMEM_END_NAMESPACE
