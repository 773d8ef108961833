// SPDX-License-Identifier: BSD-3-Clause
// regionmem: streaming JSON for the whole-state documents (internal; io/json.hpp,
// io/clustering_json.hpp, io/memory_json.hpp and io/session_state.hpp use it).
//
// Why: building a nlohmann::json tree of a 10^6-node session costs about ten times the state's
// memory and most of the save / load time. The big arrays (graph nodes and links,
// clustered nodes, memory nodes) are therefore written straight into the output text and read
// straight out of the input, value by value; the small parts (predictor, EMA, parameters) still go
// through nlohmann, whose documents they are.
//
// Writing (append_double, append_integer): the same characters nlohmann's dump() writes (its own
// shortest-round-trip double formatter, nlohmann::detail::to_chars, "1.0" for integral doubles,
// "null" for a non-finite one), so a streamed document equals parse(document).dump() byte for byte
// — the tree functions (graph_to_json etc.) and the streamed savers agree, and save -> load -> save
// is the identity (tests/test_io.cpp checks both).
//
// Reading (JsonReader): a validating pull reader over a file (read in 1 MiB chunks: the text is
// never whole in memory) or a string. Loading is two passes: JsonReader::index() validates the whole
// document (every syntax error is a parse_error before any format check, as with nlohmann's parse)
// and records where the members of the top-level objects start (two levels: a session's parts and
// their fields); the loaders then seek to each member in the order the checks need (a part's
// "schema" before its arrays, the graph before the parts that refer to it), whatever order the
// keys have in the text. A repeated key: the last one counts (nlohmann's rule). Numbers get
// nlohmann's types (non-negative integer -> unsigned, negative -> integer, otherwise or beyond 64
// bits -> double; a double beyond the double range is a parse_error), so the loaders' checks and
// messages are those of the tree-based loaders they replace. Strings with escapes or non-ASCII
// bytes are decoded (and validated) by nlohmann. Nesting is handled without recursion.
// Errors: parse_error (source, line, "malformed JSON: ..."), io_error for files.
#pragma once

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <system_error>
#include <type_traits>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "regionmem/core/error.hpp"
#include "regionmem/io/atomic_file.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io::detail {

/// Where the savers write: a growing text (the tree functions parse it), or, with a sink, a buffer
/// handed to the sink whenever it passes 1 MiB (the file savers: the text is never whole in
/// memory). The loops over the big arrays call flush_if_full() once per element.
class TextOut {
 public:
  using Sink = std::function<void(const char*, std::size_t)>;
  TextOut() = default;
  explicit TextOut(Sink sink) : sink_(std::move(sink)) { text_.reserve(chunk + chunk / 4); }
  TextOut& operator+=(std::string_view s) {
    text_.append(s);
    return *this;
  }
  TextOut& operator+=(char c) {
    text_.push_back(c);
    return *this;
  }
  void append(const char* p, std::size_t n) { text_.append(p, n); }
  void flush_if_full() {
    if (sink_ && text_.size() >= chunk) flush();
  }
  /// Hands what is left to the sink (with one).
  void flush() {
    if (sink_ && !text_.empty()) sink_(text_.data(), text_.size());
    if (sink_) text_.clear();
  }
  /// The whole text (without a sink).
  [[nodiscard]] const std::string& text() const noexcept { return text_; }

 private:
  static constexpr std::size_t chunk = std::size_t{1} << 20;
  Sink sink_;
  std::string text_;
};

/// Appends `v` as nlohmann's dump() writes a double.
inline void append_double(TextOut& out, double v) {
  if (!std::isfinite(v)) {
    out += "null";
    return;
  }
  char buf[64];
  char* e = ::nlohmann::detail::to_chars(buf, buf + sizeof buf, v);
  out.append(buf, static_cast<std::size_t>(e - buf));
}

/// Appends an integer in decimal.
template <class I>
requires std::is_integral_v<I>
void append_integer(TextOut& out, I v) {
  char buf[24];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  out.append(buf, static_cast<std::size_t>(r.ptr - buf));
}

/// Writes the document `append(out)` produces, then a newline, to `path` atomically
/// (write_file_atomic_streamed), 1 MiB at a time.
template <class Append>
void save_streamed(const std::string& path, Append&& append) {
  write_file_atomic_streamed(path, [&](const auto& write) {
    TextOut out([&](const char* p, std::size_t n) { write(p, n); });
    append(out);
    out += '\n';
    out.flush();
  });
}

/// The document `append(out)` produces, as a nlohmann value (the tree functions).
template <class Append>
nlohmann::json json_of(Append&& append) {
  TextOut out;
  append(out);
  return nlohmann::json::parse(out.text());
}

/// Where a value starts in the text (byte offset and line), and, for an object indexed by
/// JsonReader::index(), its members (the last of a repeated key counts).
struct JsonMember;
struct JsonPlace {
  std::uint64_t offset = 0;
  std::size_t line = 1;
  char first = 0;        ///< the value's first character: '{', '[', '"', 't', 'f', 'n', '-' or a digit
  std::size_t size = 0;  ///< an array's element count
  // A vector of a type declared below: a std::pair<std::string, JsonPlace> here would need
  // JsonPlace complete inside its own definition (clang's libstdc++ checks refuse it).
  std::vector<JsonMember> members;
  [[nodiscard]] bool is_object() const noexcept { return first == '{'; }
  [[nodiscard]] bool is_array() const noexcept { return first == '['; }
  [[nodiscard]] const JsonPlace* find(std::string_view key) const noexcept;
};
/// One member of an indexed object: its key and where its value starts.
struct JsonMember {
  std::string first;
  JsonPlace second;
};
inline const JsonPlace* JsonPlace::find(std::string_view key) const noexcept {
  for (auto it = members.rbegin(); it != members.rend(); ++it)
    if (it->first == key) return &it->second;
  return nullptr;
}

class JsonReader {
 public:
  /// Reads `text` (which must outlive the reader); `source` names it in errors.
  JsonReader(std::string_view text, std::string source)
      : source_(std::move(source)), data_(text.data()), end_(text.size()) {}

  /// Reads the file at `path` in chunks; io_error when it cannot be opened.
  explicit JsonReader(const std::string& path) : source_(path), file_(std::fopen(path.c_str(), "rb"), &std::fclose) {
    if (!file_) throw io_error("cannot open '" + path + "' for reading");
    own_.resize(chunk);
    data_ = own_.data();
  }

  [[nodiscard]] const std::string& source() const noexcept { return source_; }

  [[noreturn]] void fail(const std::string& what) const {
    throw parse_error(source_, line_, "malformed JSON: " + what);
  }

  /// Validates the whole document and indexes its objects down to `depth` levels (see the file
  /// comment). Leaves the reader at the end.
  JsonPlace index(int depth = 2) {
    seek_to(0, 1);
    JsonPlace root;
    index_value(root, depth);
    skip_ws();
    if (!at_end()) fail("unexpected '" + std::string(1, data_[pos_]) + "' after the document");
    return root;
  }

  /// Continues reading at a place index() recorded.
  void seek(const JsonPlace& p) { seek_to(p.offset, p.line); }

  /// The next non-space character (-1 at the end), not consumed.
  int peek() {
    skip_ws();
    if (pos_ == end_ && !fill()) return -1;
    return static_cast<unsigned char>(data_[pos_]);
  }
  /// Consumes `c` if it is next (after spaces).
  bool eat(char c) {
    if (peek() != static_cast<unsigned char>(c)) return false;
    ++pos_;
    return true;
  }
  void expect(char c) {
    if (!eat(c)) fail(std::string("expected '") + c + "'" + got());
  }
  /// After '[' or '{' was consumed, and after each element: true while another element follows
  /// (consuming the ','), false at the closing bracket (consumed).
  bool next(char close, bool first) {
    const int c = peek();
    if (c == static_cast<unsigned char>(close)) {
      ++pos_;
      return false;
    }
    if (!first) {
      if (c != ',') fail(std::string("expected ',' or '") + close + "'" + got());
      ++pos_;
    }
    return true;
  }

  /// The next value as a nlohmann value: scalars directly, arrays and objects through nlohmann's
  /// parser (their text is captured first).
  nlohmann::json value() {
    const int c = peek();
    if (c == '"') return read_string();
    if (c == '-' || (c >= '0' && c <= '9')) return read_number();
    if (c == 't' || c == 'f' || c == 'n') return read_literal();
    if (c == '[' || c == '{') {
      std::string text;
      skip_value(&text);
      try {
        return nlohmann::json::parse(text);
      } catch (const nlohmann::json::exception& e) {
        fail(e.what());
      }
    }
    fail("expected a value" + got());
  }

  /// Reads the next value into `row` when it is an array (its elements as value() reads them) and
  /// returns true; otherwise reads it into row[0] alone and returns false.
  bool row(std::vector<nlohmann::json>& row) {
    row.clear();
    if (peek() != '[') {
      row.push_back(value());
      return false;
    }
    ++pos_;
    for (bool first = true; next(']', first); first = false) row.push_back(value());
    return true;
  }

  /// Skips the next value, validating it; appends its text to `capture` when given.
  void skip_value(std::string* capture = nullptr) {
    skip_ws();
    if (pos_ == end_ && !fill()) fail("unexpected end of input; expected a value");
    capture_ = capture;
    cap_from_ = pos_;
    std::vector<char> stack;  // the closing brackets awaited: no recursion, whatever the nesting
    for (bool done = false; !done;) {
      const int c = peek();  // a value is expected here
      if (c == '[' || c == '{') {
        ++pos_;
        const char close = c == '[' ? ']' : '}';
        if (peek() != static_cast<unsigned char>(close)) {
          stack.push_back(close);
          if (close == '}') read_key();
          continue;
        }
        ++pos_;  // empty
      } else {
        scalar_skip();
      }
      for (;;) {  // after a value: closing brackets, then a ',' or the end
        if (stack.empty()) {
          done = true;
          break;
        }
        const int d = peek();
        if (d == static_cast<unsigned char>(stack.back())) {
          ++pos_;
          stack.pop_back();
          continue;
        }
        if (d != ',') fail(std::string("expected ',' or '") + stack.back() + "'" + got());
        ++pos_;
        if (stack.back() == '}') read_key();
        break;
      }
    }
    if (capture_) capture_->append(data_ + cap_from_, pos_ - cap_from_);
    capture_ = nullptr;
  }

  /// A string value (decoded).
  std::string read_string() {
    if (peek() != '"') fail("expected a string" + got());
    std::size_t i = pos_ + 1;
    bool plain = true;
    for (;;) {
      if (i == end_) {
        const std::size_t off = i - pos_;
        if (!fill()) fail("unexpected end of input in a string");
        i = pos_ + off;
        continue;
      }
      const unsigned char c = static_cast<unsigned char>(data_[i]);
      if (c == '"') break;
      if (c == '\\') {
        plain = false;
        ++i;
        if (i == end_) {
          const std::size_t off = i - pos_;
          if (!fill()) fail("unexpected end of input in a string");
          i = pos_ + off;
        }
      } else if (c < 0x20) {
        fail("control character in a string");
      } else if (c >= 0x80) {
        plain = false;
      }
      ++i;
    }
    const std::string_view tok(data_ + pos_, i + 1 - pos_);
    pos_ = i + 1;
    if (plain) return std::string(tok.substr(1, tok.size() - 2));
    try {
      return nlohmann::json::parse(tok).get<std::string>();
    } catch (const nlohmann::json::exception& e) {
      fail(e.what());
    }
  }

  /// A number, typed as nlohmann types it.
  nlohmann::json read_number() {
    const std::string_view tok = number_token();
    const char* b = tok.data();
    const char* e = b + tok.size();
    if (!integral_) {
      double d = 0;
      const auto r = std::from_chars(b, e, d);
      if (r.ec == std::errc::result_out_of_range) {
        if (overflows(tok)) fail("number overflow parsing '" + std::string(tok) + "'");
        return nlohmann::json(tok[0] == '-' ? -0.0 : 0.0);
      }
      if (r.ec != std::errc() || r.ptr != e) fail("invalid number '" + std::string(tok) + "'");
      return nlohmann::json(d);
    }
    if (tok[0] == '-') {
      std::int64_t v = 0;
      const auto r = std::from_chars(b, e, v);
      if (r.ec == std::errc() && r.ptr == e) return nlohmann::json(v);
    } else {
      std::uint64_t v = 0;
      const auto r = std::from_chars(b, e, v);
      if (r.ec == std::errc() && r.ptr == e) return nlohmann::json(v);
    }
    double d = 0;  // an integer beyond 64 bits: a double, as nlohmann reads it
    const auto r = std::from_chars(b, e, d);
    if (r.ec != std::errc() || !std::isfinite(d)) fail("number overflow parsing '" + std::string(tok) + "'");
    return nlohmann::json(d);
  }

 private:
  static constexpr std::size_t chunk = std::size_t{1} << 20;

  [[nodiscard]] bool at_end() {
    if (pos_ < end_) return false;
    return !fill();
  }

  std::string got() {
    if (pos_ == end_ && !fill()) return " at the end of input";
    return std::string(", got '") + data_[pos_] + "'";
  }

  void seek_to(std::uint64_t offset, std::size_t line) {
    line_ = line;
    if (!file_) {
      pos_ = static_cast<std::size_t>(offset);
      return;
    }
    if (offset >= base_ && offset <= base_ + end_) {  // still in the buffer
      pos_ = static_cast<std::size_t>(offset - base_);
      return;
    }
    if (std::fseek(file_.get(), static_cast<long>(offset), SEEK_SET) != 0)
      throw io_error("cannot seek in '" + source_ + "'");
    base_ = offset;
    pos_ = end_ = 0;
  }

  /// Reads more of the file; keeps the unread part (and the captured part) in the buffer. False at
  /// the end of the input.
  bool fill() {
    if (!file_) return false;
    std::size_t keep_from = pos_;
    if (capture_) {
      capture_->append(data_ + cap_from_, pos_ - cap_from_);
      cap_from_ = 0;
    }
    const std::size_t kept = end_ - keep_from;
    if (keep_from > 0) std::memmove(own_.data(), own_.data() + keep_from, kept);
    base_ += keep_from;
    pos_ = 0;
    end_ = kept;
    if (own_.size() - end_ < chunk / 2) own_.resize(own_.size() * 2);  // a token longer than the buffer
    data_ = own_.data();
    const std::size_t got = std::fread(own_.data() + end_, 1, own_.size() - end_, file_.get());
    if (got == 0 && std::ferror(file_.get())) throw io_error("read error in '" + source_ + "'");
    end_ += got;
    return got > 0;
  }

  void skip_ws() {
    for (;;) {
      while (pos_ < end_) {
        const char c = data_[pos_];
        if (c == ' ' || c == '\t' || c == '\r') {
          ++pos_;
        } else if (c == '\n') {
          ++line_;
          ++pos_;
        } else {
          return;
        }
      }
      if (!fill()) return;
    }
  }

  void read_key() {
    if (peek() != '"') fail("expected a member name" + got());
    (void)read_string();
    expect(':');
  }

  nlohmann::json read_literal() {
    auto word = [&](std::string_view w) {
      for (std::size_t k = 0; k < w.size(); ++k) {
        if (pos_ == end_ && !fill()) fail("invalid literal");
        if (data_[pos_] != w[k]) fail("invalid literal");
        ++pos_;
      }
    };
    const int c = peek();
    if (c == 't') {
      word("true");
      return true;
    }
    if (c == 'f') {
      word("false");
      return false;
    }
    word("null");
    return nullptr;
  }

  void scalar_skip() {
    const int c = peek();
    if (c == '"') {
      (void)read_string();
    } else if (c == '-' || (c >= '0' && c <= '9')) {
      const std::string_view tok = number_token();
      // Only a number with an exponent or of more than 300 characters can exceed the double range
      // (an integer beyond 64 bits is a double too, as nlohmann reads it).
      if (exponent_ || tok.size() > 300) (void)reread(tok);
    } else if (c == 't' || c == 'f' || c == 'n') {
      (void)read_literal();
    } else {
      fail("expected a value" + got());
    }
  }

  /// The overflow check of a number already scanned.
  double reread(std::string_view tok) {
    double d = 0;
    const auto r = std::from_chars(tok.data(), tok.data() + tok.size(), d);
    if (r.ec == std::errc::result_out_of_range && overflows(tok))
      fail("number overflow parsing '" + std::string(tok) + "'");
    return d;
  }

  /// True when an out-of-range number is too large (not too small) for a double.
  static bool overflows(std::string_view tok) {
    std::size_t i = tok[0] == '-' ? 1 : 0;
    long long lead = 0;  // decimal exponent of the first non-zero digit, before the 'e' part
    std::size_t int_digits = 0;
    bool seen = false;
    while (i < tok.size() && tok[i] >= '0' && tok[i] <= '9') {
      if (tok[i] != '0' || seen) {
        seen = true;
        ++int_digits;
      }
      ++i;
    }
    if (seen) lead = static_cast<long long>(int_digits) - 1;
    if (i < tok.size() && tok[i] == '.') {
      ++i;
      long long k = -1;
      while (i < tok.size() && tok[i] >= '0' && tok[i] <= '9') {
        if (!seen && tok[i] != '0') {
          seen = true;
          lead = k;
        }
        --k;
        ++i;
      }
    }
    long long ex = 0;
    if (i < tok.size() && (tok[i] == 'e' || tok[i] == 'E')) {
      ++i;
      const bool neg = i < tok.size() && tok[i] == '-';
      if (i < tok.size() && (tok[i] == '-' || tok[i] == '+')) ++i;
      while (i < tok.size() && ex < 100000000) ex = ex * 10 + (tok[i++] - '0');
      if (neg) ex = -ex;
    }
    return seen && lead + ex > 0;
  }

  /// Scans a number by the JSON grammar; sets integral_ (no fraction, no exponent).
  std::string_view number_token() {
    std::size_t i = pos_;
    auto at = [&](std::size_t k) -> int {
      while (k >= end_) {
        const std::size_t off = i - pos_, koff = k - pos_;
        if (!fill()) return -1;
        i = pos_ + off;
        k = pos_ + koff;
      }
      return static_cast<unsigned char>(data_[k]);
    };
    auto digits = [&]() {
      std::size_t n = 0;
      for (int c = at(i); c >= '0' && c <= '9'; c = at(i)) ++i, ++n;
      return n;
    };
    integral_ = true;
    if (at(i) == '-') ++i;
    const int d0 = at(i);
    if (d0 == '0') {
      ++i;
    } else if (d0 >= '1' && d0 <= '9') {
      (void)digits();
    } else {
      fail("invalid number");
    }
    if (at(i) == '.') {
      ++i;
      integral_ = false;
      if (digits() == 0) fail("invalid number: expected a digit after '.'");
    }
    exponent_ = false;
    const int e = at(i);
    if (e == 'e' || e == 'E') {
      ++i;
      integral_ = false;
      exponent_ = true;
      const int s = at(i);
      if (s == '+' || s == '-') ++i;
      if (digits() == 0) fail("invalid number: expected a digit in the exponent");
    }
    const std::string_view tok(data_ + pos_, i - pos_);
    pos_ = i;
    return tok;
  }

  void index_value(JsonPlace& p, int depth) {
    skip_ws();
    if (pos_ == end_ && !fill()) fail("unexpected end of input; expected a value");
    p.offset = base_ + pos_;
    p.line = line_;
    p.first = data_[pos_];
    if (p.first == '[') {  // counted, so that a loader can reserve
      ++pos_;
      for (bool first = true; next(']', first); first = false) {
        skip_value();
        ++p.size;
      }
      return;
    }
    if (p.first != '{' || depth <= 0) {
      skip_value();
      return;
    }
    ++pos_;
    for (bool first = true; next('}', first); first = false) {
      if (peek() != '"') fail("expected a member name" + got());
      std::string key = read_string();
      expect(':');
      JsonPlace child;
      index_value(child, depth - 1);
      p.members.push_back(JsonMember{std::move(key), std::move(child)});
    }
  }

  std::string source_;
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> file_{nullptr, &std::fclose};
  std::string own_;
  const char* data_ = nullptr;
  std::size_t pos_ = 0, end_ = 0;
  std::uint64_t base_ = 0;  ///< file offset of data_[0]
  std::size_t line_ = 1;
  std::string* capture_ = nullptr;
  std::size_t cap_from_ = 0;
  bool integral_ = true;
  bool exponent_ = false;
};

}  // namespace io::detail
REGIONMEM_END_NAMESPACE
