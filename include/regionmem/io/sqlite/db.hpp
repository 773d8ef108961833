// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the SQLite RAII layer of the store (io/sqlite_store.hpp): one connection
// (io::sqlite::Database), prepared statements (io::sqlite::Statement), and the one mapping of
// SQLite result codes to the library's errors (io::sqlite::fail). Nothing here knows a
// RegionMemory. Part of the optional component regionmem::sqlite_store (links SQLite::SQLite3).
//
// Errors (every message names the file): io_error for a file that cannot be opened or created, a
// store in use by another connection or process (SQLITE_BUSY / SQLITE_LOCKED), a full disk or page
// limit (SQLITE_FULL), any other failure; format_error for a file that is not a database or is
// corrupted (SQLITE_NOTADB / SQLITE_CORRUPT).
// Thread-safety: a Database and its statements belong to one thread (SQLITE_OPEN_NOMUTEX).
#pragma once

#include <sqlite3.h>

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>

#include "regionmem/core/error.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io::sqlite {

/// Throws the error a SQLite result code means (see the file comment); `what` names the action.
[[noreturn]] inline void fail(sqlite3* db, int rc, const std::string& path, const std::string& what) {
  const std::string msg = db ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
  const std::string where = "store '" + path + "': " + what + ": ";
  switch (rc & 0xff) {
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
      throw io_error(where + "the store is in use by another connection or process (locked): " + msg);
    case SQLITE_NOTADB:
    case SQLITE_CORRUPT:
      throw format_error(where + "not a regionmem store, or the file is corrupted: " + msg);
    case SQLITE_FULL:
      throw io_error(where + "the disk (or the store's page limit) is full: " + msg);
    default:
      throw io_error(where + msg);
  }
}

/// A prepared statement (reset after every use). It refers to its Database's path: it must not
/// outlive the Database.
class Statement {
 public:
  Statement() = default;
  Statement(sqlite3* db, const std::string& path, const char* sql) : db_(db), path_(&path) {
    const int rc = sqlite3_prepare_v3(db, sql, -1, SQLITE_PREPARE_PERSISTENT, &s_, nullptr);
    if (rc != SQLITE_OK) fail(db, rc, path, std::string("cannot prepare \"") + sql + "\"");
  }
  Statement(Statement&& o) noexcept : db_(o.db_), path_(o.path_), s_(std::exchange(o.s_, nullptr)) {}
  Statement& operator=(Statement&& o) noexcept {
    std::swap(db_, o.db_);
    std::swap(path_, o.path_);
    std::swap(s_, o.s_);
    return *this;
  }
  ~Statement() { sqlite3_finalize(s_); }
  Statement& bind(int i, std::int64_t v) {
    check(sqlite3_bind_int64(s_, i, v));
    return *this;
  }
  Statement& bind(int i, std::optional<std::int64_t> v) {
    check(v ? sqlite3_bind_int64(s_, i, *v) : sqlite3_bind_null(s_, i));
    return *this;
  }
  Statement& bind_blob(int i, const void* p, std::size_t n) {
    check(sqlite3_bind_blob64(s_, i, p, n, SQLITE_TRANSIENT));
    return *this;
  }
  Statement& bind_text(int i, std::string_view t) {
    check(sqlite3_bind_text64(s_, i, t.data(), t.size(), SQLITE_TRANSIENT, SQLITE_UTF8));
    return *this;
  }
  /// Runs a statement that returns no rows.
  void run(const char* what) {
    const int rc = sqlite3_step(s_);
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
    if (rc != SQLITE_DONE) fail(db_, rc, *path_, what);
  }
  /// Steps a query: true while there is a row.
  bool next(const char* what) {
    const int rc = sqlite3_step(s_);
    if (rc == SQLITE_ROW) return true;
    sqlite3_reset(s_);
    if (rc != SQLITE_DONE) fail(db_, rc, *path_, what);
    return false;
  }
  [[nodiscard]] bool is_null(int c) const { return sqlite3_column_type(s_, c) == SQLITE_NULL; }
  [[nodiscard]] std::int64_t integer(int c) const { return sqlite3_column_int64(s_, c); }
  [[nodiscard]] std::optional<std::int64_t> maybe(int c) const {
    return is_null(c) ? std::nullopt : std::optional<std::int64_t>(integer(c));
  }
  [[nodiscard]] std::string_view bytes(int c) const {
    const void* p = sqlite3_column_blob(s_, c);
    return {static_cast<const char*>(p), static_cast<std::size_t>(sqlite3_column_bytes(s_, c))};
  }

 private:
  void check(int rc) const {
    if (rc != SQLITE_OK) fail(db_, rc, *path_, "bind");
  }
  sqlite3* db_ = nullptr;
  const std::string* path_ = nullptr;
  sqlite3_stmt* s_ = nullptr;
};

/// One connection, read-write, created when missing; closed by close() or the destructor. Not
/// copyable or movable (its statements refer to it).
class Database {
 public:
  /// Opens `path` (io_error naming it when it cannot be opened or created) with extended result
  /// codes.
  explicit Database(std::string path) : path_(std::move(path)) {
    const int rc =
        sqlite3_open_v2(path_.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr);
    if (rc != SQLITE_OK) {
      const std::string msg = db_ ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
      sqlite3_close(db_);
      db_ = nullptr;
      throw io_error("store '" + path_ + "': cannot open or create the file (is its directory writable?): " + msg);
    }
    sqlite3_extended_result_codes(db_, 1);
  }
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;
  ~Database() { close(); }

  [[nodiscard]] const std::string& path() const noexcept { return path_; }
  [[nodiscard]] bool is_open() const noexcept { return db_ != nullptr; }
  /// True outside a transaction (SQLite's autocommit mode).
  [[nodiscard]] bool autocommit() const noexcept { return db_ && sqlite3_get_autocommit(db_) != 0; }
  /// Runs SQL that returns no rows (errors: fail()).
  void exec(const char* sql, const char* what) {
    char* err = nullptr;
    const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &err);
    sqlite3_free(err);
    if (rc != SQLITE_OK) fail(db_, rc, path_, what);
  }
  /// Runs SQL; returns its result code instead of throwing.
  int try_exec(const char* sql) noexcept { return sqlite3_exec(db_, sql, nullptr, nullptr, nullptr); }
  /// Throws the error `rc` (from try_exec) means.
  [[noreturn]] void fail_with(int rc, const char* what) const { fail(db_, rc, path_, what); }
  /// The rows of a one-column query as text, one line each.
  [[nodiscard]] std::string query_text(const char* sql) {
    Statement q(db_, path_, sql);
    std::string out;
    while (q.next(sql)) {
      if (!out.empty()) out += '\n';
      out += std::string(q.bytes(0));
    }
    return out;
  }
  [[nodiscard]] Statement prepare(const char* sql) { return Statement(db_, path_, sql); }
  /// Closes the connection (statements must be finalized first). Idempotent.
  void close() noexcept {
    if (db_) sqlite3_close_v2(db_);
    db_ = nullptr;
  }

 private:
  std::string path_;
  sqlite3* db_ = nullptr;
};

}  // namespace io::sqlite
REGIONMEM_END_NAMESPACE
