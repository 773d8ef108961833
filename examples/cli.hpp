// SPDX-License-Identifier: BSD-3-Clause
// Shared command-line helpers for the example programs (not part of the library).
#pragma once

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <exception>
#include <functional>
#include <iostream>
#include <map>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "regionmem/core/error.hpp"

namespace cli {

/// Strict `--flag value` / `--switch` parser: unknown flags, missing values and repeated flags are
/// usage errors.
class Args {
 public:
  Args(int argc, char** argv, std::set<std::string> valued, std::set<std::string> switches = {}) {
    for (int i = 1; i < argc; ++i) {
      std::string a = argv[i];
      if (a == "--help" || a == "-h") {
        help_ = true;
        continue;
      }
      if (valued.count(a)) {
        if (i + 1 >= argc) throw usage_error("flag " + a + " needs a value");
        if (values_.count(a)) throw usage_error("flag " + a + " given twice");
        values_[a] = argv[++i];
      } else if (switches.count(a)) {
        switches_.insert(a);
      } else {
        throw usage_error("unknown argument '" + a + "'");
      }
    }
  }
  struct usage_error : std::runtime_error {
    using std::runtime_error::runtime_error;
  };
  [[nodiscard]] bool help() const { return help_; }
  [[nodiscard]] bool has(const std::string& k) const { return values_.count(k) || switches_.count(k); }
  [[nodiscard]] std::string get(const std::string& k, const std::string& def = "") const {
    auto it = values_.find(k);
    return it == values_.end() ? def : it->second;
  }
  [[nodiscard]] std::string required(const std::string& k) const {
    auto it = values_.find(k);
    if (it == values_.end()) throw usage_error("missing required flag " + k);
    return it->second;
  }
  [[nodiscard]] double number(const std::string& k, double def) const {
    auto it = values_.find(k);
    if (it == values_.end()) return def;
    std::size_t used = 0;
    double v = 0;
    try {
      v = std::stod(it->second, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != it->second.size() || !std::isfinite(v))
      throw usage_error("flag " + k + " expects a number, got '" + it->second + "'");
    return v;
  }
  [[nodiscard]] long long integer(const std::string& k, long long def) const {
    auto it = values_.find(k);
    if (it == values_.end()) return def;
    std::size_t used = 0;
    long long v = 0;
    try {
      v = std::stoll(it->second, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != it->second.size()) throw usage_error("flag " + k + " expects an integer, got '" + it->second + "'");
    return v;
  }

 private:
  bool help_ = false;
  std::map<std::string, std::string> values_;
  std::set<std::string> switches_;
};

/// Runs `body`; usage errors print the usage and exit 2, every other error prints one line on
/// stderr and exits 1. Never lets an exception escape main.
inline int run(const char* program, const char* usage, const std::function<int()>& body) {
  try {
    return body();
  } catch (const Args::usage_error& e) {
    std::cerr << program << ": " << e.what() << "\nusage: " << usage << "\n";
    return 2;
  } catch (const regionmem::error& e) {
    std::cerr << program << ": error: " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << program << ": error: " << e.what() << "\n";
    return 1;
  }
}

/// The examples' one progress bar, on stderr, drawn only when stderr is a terminal (and `on`):
/// "stage [#####.....] done/total suffix", redrawn when the stage or the filled width changes and
/// at the end (done == total), which ends the line. end() ends a line a stage left unfinished.
class ProgressBar {
 public:
  explicit ProgressBar(bool on = true) : on_(on && ::isatty(2) != 0) {}
  void operator()(std::string_view stage, std::size_t done, std::size_t total, const std::string& suffix = {}) {
    if (!on_ || total == 0) return;
    const std::size_t width = 30, filled = std::min(done, total) * width / total;
    if (stage == last_ && filled == last_filled_ && done != total) return;
    last_ = std::string(stage);
    last_filled_ = filled;
    std::fprintf(stderr, "\r%-10s [%s%s] %zu/%zu%s%s", last_.c_str(), std::string(filled, '#').c_str(),
                 std::string(width - filled, '.').c_str(), done, total, suffix.empty() ? "" : " ", suffix.c_str());
    open_ = done != total;
    if (!open_) std::fprintf(stderr, "\n");
    std::fflush(stderr);
  }
  void end() {
    if (!open_) return;
    std::fprintf(stderr, "\n");
    open_ = false;
  }

 private:
  bool on_;
  bool open_ = false;
  std::string last_;
  std::size_t last_filled_ = 0;
};

/// A bar of one stage with a fixed total (ProgressBar).
class Progress {
 public:
  Progress(std::string label, std::size_t total) : label_(std::move(label)), total_(total) {}
  void update(std::size_t done) { bar_(label_, done, total_); }
  void finish() { update(total_); }

 private:
  std::string label_;
  std::size_t total_;
  ProgressBar bar_;
};

}  // namespace cli
