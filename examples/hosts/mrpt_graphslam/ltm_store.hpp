// SPDX-License-Identifier: BSD-3-Clause
// The MRPT host's long-term memory on disk: one SQLite row per keyframe (its scan points and its
// descriptor, both as float blobs), written when the keyframe first leaves the working memory and
// read back when the memory retrieves it. The sqlite3 C API directly; MRPT-free, host-local (the
// library's own store, regionmem/io/sqlite_store.hpp, persists the memory manager, not scans).
//
// Guarantees: get() returns exactly the floats put() was given (bit for bit); every failure (the
// file cannot be opened or written, a row is missing or damaged) is a std::runtime_error naming
// the file and the keyframe. Journal: WAL with synchronous = NORMAL (a commit does not wait for
// the disk; a crash may lose the last transactions, never corrupt the file). Not thread-safe.
#pragma once

#include <sqlite3.h>

#include <cstdint>
#include <cstring>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace mrpt_host {

/// A keyframe's row: the scan's points (x, y, z per point) and its descriptor.
struct StoredScan {
  std::vector<float> xyz;
  std::vector<float> descriptor;
};

class ScanStore {
 public:
  /// Opens or creates `path` and empties its keyframe table (a run starts with an empty LTM).
  explicit ScanStore(std::string path) : path_(std::move(path)) {
    if (sqlite3_open(path_.c_str(), &db_) != SQLITE_OK) {
      const std::string msg = db_ ? sqlite3_errmsg(db_) : "out of memory";
      sqlite3_close(db_);
      throw std::runtime_error("cannot open the LTM file '" + path_ + "': " + msg);
    }
    try {
      exec("PRAGMA journal_mode=WAL");
      exec("PRAGMA synchronous=NORMAL");
      exec("DROP TABLE IF EXISTS keyframe");
      exec("CREATE TABLE keyframe(id INTEGER PRIMARY KEY, points BLOB NOT NULL, descriptor BLOB NOT NULL)");
      prepare("INSERT OR REPLACE INTO keyframe(id, points, descriptor) VALUES(?, ?, ?)", &put_);
      prepare("SELECT points, descriptor FROM keyframe WHERE id = ?", &get_);
    } catch (...) {
      close();
      throw;
    }
  }
  ScanStore(const ScanStore&) = delete;
  ScanStore& operator=(const ScanStore&) = delete;
  ~ScanStore() { close(); }

  /// One transaction around several put() calls.
  void begin() { exec("BEGIN"); }
  void commit() { exec("COMMIT"); }

  /// Writes (or replaces) the row of keyframe `id`.
  void put(std::int64_t id, std::span<const float> xyz, std::span<const float> descriptor) {
    sqlite3_reset(put_);
    bool ok =
        sqlite3_bind_int64(put_, 1, id) == SQLITE_OK && bind_floats(put_, 2, xyz) && bind_floats(put_, 3, descriptor);
    ok = ok && sqlite3_step(put_) == SQLITE_DONE;
    sqlite3_reset(put_);
    if (!ok) fail("cannot write keyframe " + std::to_string(id));
  }

  /// The row of keyframe `id`; runtime_error when there is none or a blob is not whole floats.
  [[nodiscard]] StoredScan get(std::int64_t id) {
    sqlite3_reset(get_);
    if (sqlite3_bind_int64(get_, 1, id) != SQLITE_OK) fail("cannot read keyframe " + std::to_string(id));
    const int rc = sqlite3_step(get_);
    if (rc != SQLITE_ROW) {
      sqlite3_reset(get_);
      fail(rc == SQLITE_DONE ? "keyframe " + std::to_string(id) + " is not in the LTM file"
                             : "cannot read keyframe " + std::to_string(id));
    }
    StoredScan s;
    const bool ok = column_floats(0, s.xyz) && column_floats(1, s.descriptor);
    sqlite3_reset(get_);
    if (!ok) fail("keyframe " + std::to_string(id) + " has a damaged row");
    return s;
  }

 private:
  std::string path_;
  sqlite3* db_ = nullptr;
  sqlite3_stmt* put_ = nullptr;
  sqlite3_stmt* get_ = nullptr;

  void close() noexcept {
    sqlite3_finalize(put_);
    sqlite3_finalize(get_);
    sqlite3_close(db_);
    put_ = get_ = nullptr;
    db_ = nullptr;
  }
  [[noreturn]] void fail(const std::string& what) const {
    throw std::runtime_error("LTM file '" + path_ + "': " + what + " (" + sqlite3_errmsg(db_) + ")");
  }
  void exec(const char* sql) {
    if (sqlite3_exec(db_, sql, nullptr, nullptr, nullptr) != SQLITE_OK) fail(std::string("'") + sql + "' failed");
  }
  void prepare(const char* sql, sqlite3_stmt** st) {
    if (sqlite3_prepare_v2(db_, sql, -1, st, nullptr) != SQLITE_OK) fail(std::string("cannot prepare '") + sql + "'");
  }
  static bool bind_floats(sqlite3_stmt* st, int i, std::span<const float> v) {
    return sqlite3_bind_blob(st, i, v.empty() ? "" : static_cast<const void*>(v.data()),
                             static_cast<int>(v.size_bytes()), SQLITE_STATIC) == SQLITE_OK;
  }
  bool column_floats(int i, std::vector<float>& out) const {
    const auto bytes = static_cast<std::size_t>(sqlite3_column_bytes(get_, i));
    if (bytes % sizeof(float) != 0) return false;
    out.resize(bytes / sizeof(float));
    if (bytes > 0) std::memcpy(out.data(), sqlite3_column_blob(get_, i), bytes);
    return true;
  }
};

}  // namespace mrpt_host
