// SPDX-License-Identifier: BSD-3-Clause
// regionmem: an incremental, crash-safe store of a whole RegionMemory (graph, regions, working
// memory, predictor + EMA) in one SQLite database — the optional component regionmem::sqlite_store
// (CMake target; links SQLite::SQLite3; this is the one header that includes <sqlite3.h>).
//
//   auto rm = Memory::open("map.rmdb", params, predictor);  // a new store, or the exact saved state
//   ... rm.add_keyframe(...); rm.decide(...);               // each step commits what it changed
//   io::export_store_json<Memory>("map.rmdb", "map.json");  // the session_schema document
//   io::import_store_json<Memory>("map.json", "copy.rmdb");
//
// Steps. A commit writes one step (RegionMemory commits at the end of every decide() and after
// each state-changing call outside a keyframe: add_loop_closure, update_poses, flush_stm,
// set_working_memory, sync()). It writes only what changed: the rows of the new nodes and of the
// nodes whose pose, region, link count or memory place / weight / WM stamp changed
// (RegionMemory's StepJournal names the first ones; the memory's are found by comparing the WM and
// STM — at most capacity + stm_size nodes — with their rows of the last commit, since a LTM node
// changes only through a region move or a retrieval), the new links, one small "step" row
// (counts, clusterer counters, memory clock / STM / last loop closure), the EMA scores when they
// changed, and the predictor when it may have changed (a fit through the non-const
// RegionMemory::predictor() — which marks it changed even if the host only reads it: read
// through std::as_const(rm).predictor() —, a continual model's apply()).
//
// Batching and durability. StoreOptions::steps_per_transaction = B (default 1). B = 1: every
// commit is its own SQLite transaction (WAL mode, prepared statements), durable when the call
// returns. B > 1: B consecutive commits share one transaction, each in a SAVEPOINT; the
// transaction commits at the B-th step (counted from the open or the last durable point),
// at sync(), at a whole-state write (attach_store), and when the store closes (best effort:
// call sync() first to see an error). The durability window: after a crash the store reopens at
// the last committed transaction — at most B - 1 completed steps (plus the step in progress)
// behind the last step that returned, never a state between two steps. B = 16 at one keyframe a
// second loses at most the last 15 s of mapping in a crash; it cuts the per-step cost (the
// COMMIT, its WAL write and fsync, are paid once per batch; docs/performance.md).
// StoreOptions::sync_every_step (default true): synchronous=FULL, every transaction is fsynced
// and survives a power cut; false: synchronous=NORMAL — a transaction survives the process being
// killed at any point, a power cut may lose the last ones (never consistency).
//
// A failed commit (the strong guarantee, including the store). Each step is all or nothing and
// RegionMemory rebuilds itself from the store after a failure (region_memory.hpp attach_store()),
// so memory and store always agree:
//   B = 1: the transaction is rolled back — memory and store at the previous step.
//   B > 1, the step's own writes fail: the step's savepoint is undone, the batch stays open —
//     memory and store at the previous step; unless SQLite rolled the whole transaction back
//     (it may on SQLITE_FULL, I/O errors, out of memory; it does on SQLITE_FULL when a table
//     needs a new page), then both are at the last committed transaction and the io_error says
//     "the open batch of k earlier steps is rolled back too".
//   B > 1, the batch's COMMIT fails (e.g. the disk fills as the WAL grows): the batch is rolled
//     back — memory and store at the last committed transaction; the io_error says "the batch of
//     B steps is rolled back".
// The host then replays the lost steps (the graph size says where the map is).
//
// Layout (schema io::store_schema; an io::store_schema_v1 file is refused with a format_error
// naming it — export it to JSON with the regionmem that wrote it, then import):
//   nodes(gseq INTEGER PRIMARY KEY,  -- graph index (insertion order)
//         id, body BLOB,             -- the node (detail::NodeCodec: PointNode / PoseNode as
//                                    --   native-endian scalars: position, heading, stamp, a
//                                    --   float-vector descriptor; host types as JSON MessagePack)
//         cseq, region, known,       -- clusterer: order clustered, region, counted links (or NULL)
//         place, mregion, weight, entered,  -- memory (NULL: a node the memory does not know)
//         crc)                       -- checksum of the row (detail::Fnv32, 4 bytes)
//   links(seq INTEGER PRIMARY KEY, a, b, kind, crc)   -- in the order added
//   meta(key TEXT PRIMARY KEY, value, crc)            -- store (schema, dimension, node layout),
//        parameters, step, ema (bytes: alpha, then region / score pairs), predictor, condition
// A store is not portable across byte orders (the interchange format is the JSON export).
// Restoring reads the rows once (no JSON per node) and rebuilds the graph, the clusterer with
// ScatteringClusterer::from_state, the memory with import_state, and runs the session loader's
// cross-checks (io::finish_session). The graph reserves 25 % growth room.
//
// Errors (every one names the file):
//   io_error: the file cannot be created or opened (e.g. a read-only or missing directory), the
//     store is open in another connection or process (the store holds an exclusive lock while
//     open: the second opener gets "is in use", never a shared write), the disk or the store's
//     page limit is full, any other SQLite failure while writing;
//   format_error: not a SQLite database or a corrupted one (SQLite's check), a row whose checksum
//     or sequence does not match, counts that differ from the rows (a truncated file), an older
//     schema or another node type's layout, a state the session checks refuse ("clustering: ...",
//     "memory: ...").
// Not stored: prediction labelling (there is no clustering), as for RegionMemory::save().
// start_session() is stored by the next commit (sync() stores it at once); a reopened map then
// starts a new chain too (the session JSON does not keep it: a map exported and loaded links its
// next keyframe to the newest node).
// Complexity: commit O(changed rows · log n) plus O(capacity + stm_size + regions scored); open
// O(n log n).
// Thread-safety: one store per RegionMemory; not shared between threads.
#pragma once

#include <sqlite3.h>
#include <sys/stat.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <unordered_map>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "regionmem/io/region_memory_json.hpp"
#include "regionmem/io/session_state.hpp"
#include "regionmem/io/stored_region_memory.hpp"
#include "regionmem/region_memory.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io {

/// How a store opens (see the file comment).
struct StoreOptions {
  bool sync_every_step = true;  ///< fsync every commit (power-cut safe); false: process-crash safe
  /// Steps per SQLite transaction (>= 1; see "Batching" in the file comment). 1: every step is
  /// durable when the call returns.
  std::size_t steps_per_transaction = 1;
};

namespace detail {

/// The row checksum (catches bit rot SQLite itself does not check): FNV-1a's step over 32-bit
/// words instead of bytes (4x fewer multiplications; each step is a bijection of the hash, so
/// any change confined to one word always changes the result).
class Fnv32 {
 public:
  void add(const void* p, std::size_t n) noexcept {
    const auto* b = static_cast<const unsigned char*>(p);
    std::size_t i = 0;
    for (; i + 4 <= n; i += 4) {
      std::uint32_t w;
      std::memcpy(&w, b + i, 4);
      h_ = (h_ ^ w) * 16777619u;
    }
    for (; i < n; ++i) h_ = (h_ ^ b[i]) * 16777619u;
  }
  void add(std::int64_t v) noexcept {
    const auto u = static_cast<std::uint64_t>(v);
    h_ = (h_ ^ static_cast<std::uint32_t>(u)) * 16777619u;
    h_ = (h_ ^ static_cast<std::uint32_t>(u >> 32)) * 16777619u;
  }
  /// As a signed 32-bit value (SQLite stores it in 4 bytes, an unsigned one would take 6).
  [[nodiscard]] std::int64_t value() const noexcept { return static_cast<std::int32_t>(h_); }

 private:
  std::uint32_t h_ = 2166136261u;
};

/// Throws the error a SQLite result code means for a store (see the file comment).
[[noreturn]] inline void sqlite_fail(sqlite3* db, int rc, const std::string& path, const std::string& what) {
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

/// A prepared statement (reset after every use).
class Statement {
 public:
  Statement() = default;
  Statement(sqlite3* db, const std::string& path, const char* sql) : db_(db), path_(&path) {
    const int rc = sqlite3_prepare_v3(db, sql, -1, SQLITE_PREPARE_PERSISTENT, &s_, nullptr);
    if (rc != SQLITE_OK) sqlite_fail(db, rc, path, std::string("cannot prepare \"") + sql + "\"");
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
  Statement& bind_text(int i, const std::string& t) {
    check(sqlite3_bind_text64(s_, i, t.data(), t.size(), SQLITE_TRANSIENT, SQLITE_UTF8));
    return *this;
  }
  /// Runs a statement that returns no rows.
  void run(const char* what) {
    const int rc = sqlite3_step(s_);
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
    if (rc != SQLITE_DONE) sqlite_fail(db_, rc, *path_, what);
  }
  /// Steps a query: true while there is a row.
  bool next(const char* what) {
    const int rc = sqlite3_step(s_);
    if (rc == SQLITE_ROW) return true;
    sqlite3_reset(s_);
    if (rc != SQLITE_DONE) sqlite_fail(db_, rc, *path_, what);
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
    if (rc != SQLITE_OK) sqlite_fail(db_, rc, *path_, "bind");
  }
  sqlite3* db_ = nullptr;
  const std::string* path_ = nullptr;
  sqlite3_stmt* s_ = nullptr;
};

/// One node's memory columns (place -1: the memory does not know it).
struct MemoryRow {
  int place = -1;
  RegionId region = no_region;
  int weight = 0;
  std::uint64_t entered = 0;
  friend bool operator==(const MemoryRow&, const MemoryRow&) = default;
};

[[nodiscard]] inline std::optional<std::int64_t> region_column(RegionId r) {
  return r == no_region ? std::nullopt : std::optional<std::int64_t>(static_cast<std::int64_t>(r));
}

/// A node's row body: the shipped node types as fixed-layout native-endian bytes (PointNode: the
/// position's scalars; PoseNode: position, heading, stamp, then a float-vector descriptor's
/// scalars, or a host descriptor's JSON as MessagePack); a host node type as its JSON (its own
/// to_json) in MessagePack. The id is the row's id column (host types: also in the body).
template <class N>
struct NodeCodec {
  static std::string layout() { return "host-json-msgpack"; }
  static void encode(const N& n, std::string& out) {
    nlohmann::json j;
    node_to_json(j, n);
    out.clear();
    nlohmann::json::to_msgpack(j, nlohmann::detail::output_adapter<char>(out));
  }
  /// Decodes into n; throws format_error (what without the row's name) or a json exception.
  static void decode(std::string_view b, std::int64_t, N& n) {
    node_from_json(nlohmann::json::from_msgpack(b.begin(), b.end()), n, "body");
  }
};
template <class P>
constexpr std::size_t position_bytes = sizeof(typename P::Scalar) * static_cast<std::size_t>(P::RowsAtCompileTime);
template <class P>
std::string position_layout() {
  return std::to_string(P::RowsAtCompileTime) + "x" + (std::is_same_v<typename P::Scalar, float> ? "f32" : "f64");
}
template <class T>
inline void put_raw(std::string& out, const T& v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof v);
}
template <Position P, NodeIdType Id>
struct NodeCodec<PointNode<P, Id>> {
  using N = PointNode<P, Id>;
  static std::string layout() { return "point:" + position_layout<P>(); }
  static void encode(const N& n, std::string& out) {
    out.assign(reinterpret_cast<const char*>(n.position.data()), position_bytes<P>);
  }
  static void decode(std::string_view b, std::int64_t id, N& n) {
    if (b.size() != position_bytes<P>)
      throw format_error("body: " + std::to_string(b.size()) + " bytes, expected " + std::to_string(position_bytes<P>));
    n.id = static_cast<Id>(id);
    std::memcpy(n.position.data(), b.data(), position_bytes<P>);
  }
};
template <Position P, class D, NodeIdType Id>
struct NodeCodec<PoseNode<P, D, Id>> {
  using N = PoseNode<P, D, Id>;
  static constexpr std::size_t fixed = position_bytes<P> + 2 * sizeof(double);
  static std::string layout() {
    std::string d = "none";
    if constexpr (io::detail::is_float_vector_v<D>)
      d = sizeof(std::remove_cvref_t<decltype(std::declval<const D&>()[0])>) == 4 ? "f32" : "f64";
    else if constexpr (!std::is_same_v<D, no_descriptor>)
      d = "json-msgpack";
    return "pose:" + position_layout<P>() + "+heading+stamp,descriptor:" + d;
  }
  static void encode(const N& n, std::string& out) {
    out.assign(reinterpret_cast<const char*>(n.position.data()), position_bytes<P>);
    put_raw(out, n.heading);
    put_raw(out, n.stamp);
    if constexpr (io::detail::is_float_vector_v<D>) {
      using S = std::remove_cvref_t<decltype(n.descriptor[0])>;
      if (n.descriptor.size() > 0)
        out.append(reinterpret_cast<const char*>(n.descriptor.data()),
                   sizeof(S) * static_cast<std::size_t>(n.descriptor.size()));
    } else if constexpr (!std::is_same_v<D, no_descriptor>) {
      nlohmann::json::to_msgpack(nlohmann::json(n.descriptor), nlohmann::detail::output_adapter<char>(out));
    }
  }
  static void decode(std::string_view b, std::int64_t id, N& n) {
    if (b.size() < fixed || (std::is_same_v<D, no_descriptor> && b.size() != fixed))
      throw format_error("body: " + std::to_string(b.size()) + " bytes, expected " +
                         (std::is_same_v<D, no_descriptor> ? "" : "at least ") + std::to_string(fixed));
    n.id = static_cast<Id>(id);
    std::memcpy(n.position.data(), b.data(), position_bytes<P>);
    std::memcpy(&n.heading, b.data() + position_bytes<P>, sizeof(double));
    std::memcpy(&n.stamp, b.data() + position_bytes<P> + sizeof(double), sizeof(double));
    const std::string_view rest = b.substr(fixed);
    if constexpr (io::detail::is_float_vector_v<D>) {
      using S = std::remove_cvref_t<decltype(n.descriptor[0])>;
      if (rest.size() % sizeof(S) != 0) throw format_error("body: the descriptor is not a whole number of scalars");
      n.descriptor.resize(static_cast<decltype(n.descriptor.size())>(rest.size() / sizeof(S)));
      if (!rest.empty()) std::memcpy(n.descriptor.data(), rest.data(), rest.size());
    } else if constexpr (!std::is_same_v<D, no_descriptor>) {
      n.descriptor = nlohmann::json::from_msgpack(rest.begin(), rest.end()).template get<D>();
    }
  }
};

}  // namespace detail

/// The SQLite store of a RegionMemory type RM (see the file comment). Opening it takes the
/// store's exclusive lock until it is destroyed.
template <class RM>
class SqliteStore final : public Store<RM> {
 public:
  using id_type = typename RM::id_type;
  using node_type = typename RM::node_type;
  using journal_type = ChangeLog<id_type>;

  /// Opens (creating when missing) the store at `path`. Errors: file comment.
  explicit SqliteStore(std::string path, StoreOptions options = {})
      : path_(std::move(path)), per_transaction_(options.steps_per_transaction) {
    if (per_transaction_ == 0) throw invalid_argument("store '" + path_ + "': steps_per_transaction is 0");
    struct stat st {};
    const bool existed = ::stat(path_.c_str(), &st) == 0 && st.st_size > 0;
    const int rc =
        sqlite3_open_v2(path_.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr);
    if (rc != SQLITE_OK) {
      const std::string msg = db_ ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
      sqlite3_close(db_);
      db_ = nullptr;
      throw io_error("store '" + path_ + "': cannot open or create the file (is its directory writable?): " + msg);
    }
    try {
      sqlite3_extended_result_codes(db_, 1);
      exec("PRAGMA locking_mode=EXCLUSIVE", "set exclusive locking");
      // Take the lock now: a second opener fails here, before reading or writing anything.
      exec("BEGIN EXCLUSIVE", "lock the store");
      exec("COMMIT", "lock the store");
      if (query_text("PRAGMA journal_mode=WAL") != "wal")
        throw io_error("store '" + path_ + "': cannot switch to WAL mode");
      exec(options.sync_every_step ? "PRAGMA synchronous=FULL" : "PRAGMA synchronous=NORMAL", "set synchronous");
      const bool has_meta = query_text("SELECT count(*) FROM sqlite_master WHERE type='table' AND name='meta'") != "0";
      if (!has_meta && existed && query_text("SELECT count(*) FROM sqlite_master") != "0")
        throw format_error("store '" + path_ + "': a SQLite database but not a regionmem store (no meta table)");
      if (!has_meta) {
        // Tables and schema in one transaction; the first commit (RegionMemory::attach_store) then
        // writes the state. A file killed in between opens as a fresh store.
        exec("BEGIN", "create the tables");
        exec("CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL, crc INTEGER NOT NULL) WITHOUT ROWID",
             "create table meta");
        exec(
            "CREATE TABLE nodes(gseq INTEGER PRIMARY KEY, id INTEGER NOT NULL, body BLOB NOT NULL, cseq INTEGER, "
            "region INTEGER, known INTEGER, place INTEGER, mregion INTEGER, weight INTEGER, entered INTEGER, "
            "crc INTEGER NOT NULL)",
            "create table nodes");
        exec(
            "CREATE TABLE links(seq INTEGER PRIMARY KEY, a INTEGER NOT NULL, b INTEGER NOT NULL, kind INTEGER NOT "
            "NULL, crc INTEGER NOT NULL)",
            "create table links");
        prepare();
        put_meta("store", nlohmann::json{{"schema", store_schema},
                                         {"dimension", node_position_t<node_type>::RowsAtCompileTime},
                                         {"node_layout", detail::NodeCodec<node_type>::layout()}}
                              .dump());
        exec("COMMIT", "create the tables");
      } else {
        prepare();
      }
      fresh_ = query_text("SELECT count(*) FROM meta WHERE key='step'") == "0";
    } catch (...) {
      close();
      throw;
    }
  }
  SqliteStore(const SqliteStore&) = delete;
  SqliteStore& operator=(const SqliteStore&) = delete;
  ~SqliteStore() override { close(); }

  /// True when the file had no store yet (RegionMemory::open then starts an empty map).
  [[nodiscard]] bool fresh() const noexcept { return fresh_; }
  [[nodiscard]] const std::string& path() const noexcept { return path_; }
  /// Commits so far (persisted; the crash test reads it).
  [[nodiscard]] std::int64_t steps() const noexcept { return steps_; }

  /// SQLite's PRAGMA integrity_check: "ok", or the problems found.
  [[nodiscard]] std::string integrity_check() { return query_text("PRAGMA integrity_check"); }
  /// Limits the file to `pages` pages (SQLite's max_page_count; a simulated full disk). Returns
  /// the limit in force (never below the current size).
  std::int64_t set_max_page_count(std::int64_t pages) {
    return std::stoll(query_text(("PRAGMA max_page_count=" + std::to_string(pages)).c_str()));
  }
  [[nodiscard]] std::int64_t page_count() { return std::stoll(query_text("PRAGMA page_count")); }

  /// Writes what `ch` says changed, plus the memory rows that differ from the last commit, in one
  /// transaction. On throw the store is at its previous commit (transaction rolled back).
  void commit(const RM& rm, const journal_type& ch) override {
    if (rm.params().labelling != RegionLabelling::clustering)
      throw invalid_argument("store '" + path_ + "': prediction labelling has no clustering to store");
    const auto& g = rm.graph();
    Mirror mirror = live_rows(rm.memory());  // this commit's WM + STM rows
    // A removal shifts the rows after it: the whole state is rewritten.
    const bool full = ch.full || !ch.removed_nodes.empty() || !ch.removed_links.empty();
    const std::vector<id_type> dirty = dirty_nodes(g, ch, mirror, full);
    ema_scratch_.assign(rm.ema().scores().begin(), rm.ema().scores().end());
    std::vector<ScoredRegion>& ema = ema_scratch_;
    const bool write_ema = full || ema != ema_;
    const bool write_predictor = full || ch.predictor;
    const bool write_condition = !write_predictor && ch.condition;
    std::int64_t links = links_;
    // A batch (steps_per_transaction > 1) keeps one transaction open over several steps, each
    // step in a savepoint; a full rewrite always ends the batch.
    const bool batched = per_transaction_ > 1 && !full;
    if (!in_transaction_) {
      begin_.run("begin a step");
      in_transaction_ = true;
      batch_steps_ = 0;
    }
    if (batched) savepoint_.run("begin a step");
    try {
      if (full) {
        exec("DELETE FROM nodes", "clear the nodes");
        exec("DELETE FROM links", "clear the links");
        links = 0;
        for (const auto& l : g.links()) write_link(links++, l.a, l.b, l.kind);
      } else {
        for (const auto& l : ch.links) write_link(links++, l.a, l.b, l.kind);
      }
      for (const id_type v : dirty) write_node(rm, v);
      if (full) write_parameters(rm);
      write_step(rm, links);
      if (write_ema) write_ema_row(rm.ema().alpha, ema);
      if (write_predictor) {
        put_meta("predictor", nlohmann::json(rm.predictor()).dump());
        put_meta("condition", "null");  // the predictor's document holds its condition
      } else if (write_condition) {
        put_meta("condition", condition_json(rm.predictor()).dump());
      }
      if (batched) release_.run("end a step");
    } catch (const io_error& e) {
      undo_step(batched);
      throw io_error(std::string(e.what()) + lost_note());
    } catch (const format_error& e) {
      undo_step(batched);
      throw format_error(std::string(e.what()) + lost_note());
    } catch (...) {
      undo_step(batched);
      throw;
    }
    if (!batched || ++batch_steps_ >= per_transaction_) end_transaction();
    // Committed: the caches follow (no throw from here).
    mirror_.swap(mirror);
    if (write_ema) ema_.swap(ema);
    links_ = links;
    ++steps_;
    fresh_ = false;
  }

  /// Ends an open batch: its steps are durable when this returns. On throw (io_error) the batch
  /// is rolled back: the store is at its last committed transaction (RegionMemory::sync()
  /// then rebuilds the map from it). No-op when no batch is open.
  void flush() override {
    if (in_transaction_) end_transaction();
  }
  /// Steps committed to the open batch, not yet durable (0: none open).
  [[nodiscard]] std::size_t open_batch_steps() const noexcept { return in_transaction_ ? batch_steps_ : 0; }

  /// The state of the last commit. Errors: format_error (file comment), io_error.
  [[nodiscard]] RM restore() override {
    using S = SessionState<node_type, typename RM::predictor_type, typename RM::policy_type, typename RM::metric_type>;
    using C = typename S::clusterer_type;
    if (fresh_) throw format_error("store '" + path_ + "': empty (no state committed)");
    const auto fail = [&](const std::string& what) -> format_error {
      return format_error("store '" + path_ + "': " + what);
    };
    std::unordered_map<std::string, nlohmann::json> meta;
    std::string ema_bytes;
    bool has_ema = false;
    for (detail::Statement q(db_, path_, "SELECT key, value, crc FROM meta"); q.next("read meta");) {
      const auto key = std::string(q.bytes(0));
      const auto value = q.bytes(1);
      if (meta_crc(key, value) != q.integer(2)) throw fail("meta '" + key + "': checksum mismatch (corrupted)");
      if (key == "ema") {  // binary (write_ema_row)
        ema_bytes.assign(value.data(), value.size());
        has_ema = true;
        continue;
      }
      try {
        meta[key] = nlohmann::json::parse(value);
      } catch (const nlohmann::json::exception& e) {
        throw fail("meta '" + key + "': " + e.what());
      }
    }
    const auto part = [&](const char* key) -> const nlohmann::json& {
      const auto it = meta.find(key);
      if (it == meta.end()) throw fail(std::string("meta '") + key + "' is missing (no state committed?)");
      return it->second;
    };
    try {
      const auto& st = part("store");
      try {
        check_schema(st, "store", {store_schema});
      } catch (const format_error& e) {
        const auto s = st.find("schema");
        throw fail(std::string(e.what()) +
                   (s != st.end() && *s == std::string(store_schema_v1)
                        ? " (a store of an older regionmem: export it to JSON with that version, then import)"
                        : ""));
      }
      if (st.at("dimension").template get<int>() != node_position_t<node_type>::RowsAtCompileTime)
        throw fail("the store's nodes have dimension " + st.at("dimension").dump());
      const auto layout = st.at("node_layout").template get<std::string>();
      if (layout != detail::NodeCodec<node_type>::layout())
        throw fail("the store's nodes are \"" + layout + "\", this map's node type is \"" +
                   detail::NodeCodec<node_type>::layout() + "\"");
    } catch (const nlohmann::json::exception& e) {
      throw fail(std::string("meta 'store': ") + e.what());
    }
    std::int64_t n_nodes = 0, n_links = 0, n_steps = 0;
    try {
      const auto& c = part("step");
      n_nodes = c.at("nodes").template get<std::int64_t>();
      n_links = c.at("links").template get<std::int64_t>();
      n_steps = c.at("steps").template get<std::int64_t>();
    } catch (const nlohmann::json::exception& e) {
      throw fail(std::string("meta 'step': ") + e.what());
    }
    S s;
    s.graph = std::make_unique<typename S::graph_type>();
    auto& g = *s.graph;
    g.reserve(static_cast<std::size_t>(n_nodes) + static_cast<std::size_t>(n_nodes) / 4 + 16);  // growth room
    typename C::state_type cst;
    using Entry = typename decltype(cst.nodes)::value_type;
    std::vector<Entry> clustered;
    std::vector<std::int64_t> cseqs;
    memory::MemorySnapshot<id_type> snap;
    if (n_nodes < 0) throw fail("meta 'step': negative node count");
    clustered.reserve(static_cast<std::size_t>(n_nodes));  // exactly: no regrowth peak
    cseqs.reserve(static_cast<std::size_t>(n_nodes));
    snap.nodes.reserve(static_cast<std::size_t>(n_nodes));
    std::int64_t node_rows = 0;
    for (detail::Statement q(
             db_, path_,
             "SELECT gseq, id, body, cseq, region, known, place, mregion, weight, entered, crc FROM nodes "
             "ORDER BY gseq");
         q.next("read the nodes");) {
      const std::int64_t gseq = q.integer(0);
      const auto where = [gseq] { return "nodes[" + std::to_string(gseq) + "]"; };  // built on errors only
      ++node_rows;  // ascending gseq (the key); removed nodes' indices have no row; the count is checked below
      RowValues r{gseq, q.integer(1), q.bytes(2), {}};  // each column read once
      for (int c = 0; c < 7; ++c) r.col[c] = q.maybe(3 + c);
      if (row_crc(r) != q.integer(10)) throw fail(where() + ": checksum mismatch (corrupted)");
      node_type n{};
      try {
        detail::NodeCodec<node_type>::decode(r.body, r.id, n);
      } catch (const nlohmann::json::exception& e) {
        throw fail(where() + ": " + e.what());
      } catch (const format_error& e) {
        throw fail(where() + "." + e.what());
      }
      const id_type id = node_traits<node_type>::id(n);
      if (static_cast<std::int64_t>(id) != r.id) throw fail(where() + ": the body's id differs from the row's");
      try {
        g.add_node(std::move(n));
      } catch (const error& e) {
        throw fail(where() + ": " + e.what());
      }
      if (const auto cs = r.col[0]) {
        const auto cr = r.col[1], k = r.col[2];
        if (!cr || !k || *cr < 0 || *cr >= no_region || *k < 0 || *k > std::numeric_limits<std::uint32_t>::max())
          throw fail(where() + ": bad clustering columns");
        cseqs.push_back(*cs);
        clustered.push_back({id, static_cast<RegionId>(*cr), static_cast<std::uint32_t>(*k)});
      }
      if (const auto p = r.col[3]) {
        typename memory::MemorySnapshot<id_type>::Node m{};
        m.id = id;
        if (*p < 0 || *p > 2) throw fail(where() + ": bad memory place " + std::to_string(*p));
        m.place = static_cast<memory::Place>(*p);
        const auto mr = r.col[4];
        if (mr && (*mr < 0 || *mr >= no_region)) throw fail(where() + ": bad memory region");
        m.region = mr ? static_cast<RegionId>(*mr) : no_region;
        if (!r.col[5]) throw fail(where() + ": no weight");
        const auto w = *r.col[5];
        if (w < 0 || w > std::numeric_limits<int>::max()) throw fail(where() + ": bad weight");
        m.weight = static_cast<int>(w);
        const auto e = r.col[6];
        if (e.has_value() != (m.place == memory::Place::wm) || (e && *e < 0))
          throw fail(where() + ": a WM node has an entry step, other nodes have none");
        m.entered = e ? static_cast<std::uint64_t>(*e) : 0;
        snap.nodes.push_back(m);
      }
    }
    if (node_rows != n_nodes)
      throw fail(std::to_string(node_rows) + " node rows, the last commit wrote " + std::to_string(n_nodes) +
                 " (truncated or damaged file)");
    std::int64_t next_seq = 0;
    for (detail::Statement q(db_, path_, "SELECT seq, a, b, kind, crc FROM links ORDER BY seq");
         q.next("read the links");) {
      const auto where = [&q] { return "links[" + std::to_string(q.integer(0)) + "]"; };
      if (q.integer(0) != next_seq)
        throw fail(where() + ": expected row " + std::to_string(next_seq) + " (rows missing)");
      ++next_seq;
      if (link_crc(q.integer(0), q.integer(1), q.integer(2), q.integer(3)) != q.integer(4))
        throw fail(where() + ": checksum mismatch (corrupted)");
      const auto kind = q.integer(3);
      if (kind < 0 || kind > static_cast<std::int64_t>(LinkKind::loop_closure)) throw fail(where() + ": bad kind");
      try {
        if (!g.add_link(static_cast<id_type>(q.integer(1)), static_cast<id_type>(q.integer(2)),
                        static_cast<LinkKind>(kind)))
          throw fail(where() + ": duplicate link");
      } catch (const format_error&) {
        throw;
      } catch (const error& e) {
        throw fail(where() + ": " + e.what());
      }
    }
    if (next_seq != n_links)
      throw fail(std::to_string(next_seq) + " link rows, the last commit wrote " + std::to_string(n_links) +
                 " (truncated or damaged file)");
    // Clustering: the rows in the order the nodes were clustered.
    {
      std::vector<std::size_t> order(clustered.size());
      for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
      if (!std::is_sorted(cseqs.begin(), cseqs.end()))
        std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return cseqs[a] < cseqs[b]; });
      cst.nodes.reserve(clustered.size());
      for (std::size_t k = 0; k < order.size(); ++k) {
        if (k > 0 && cseqs[order[k]] == cseqs[order[k - 1]]) throw fail("clustering: an order place twice");
        cst.nodes.push_back(clustered[order[k]]);
      }
      std::vector<std::int64_t>().swap(cseqs);
      std::vector<Entry>().swap(clustered);
    }
    try {
      const auto& prm = part("parameters");
      const auto& c = part("step");
      cst.params = scattering_params_from_json(prm.at("clustering"));
      cst.next_region = c.at("next_region").template get<RegionId>();
      cst.link_count = c.at("link_count").template get<std::size_t>();
      cst.retired_regions = c.value("retired_regions", std::vector<RegionId>{});  // regions a removal emptied
      const auto bits = c.at("link_length_sum_bits").template get<std::int64_t>();
      std::memcpy(&cst.link_length_sum, &bits, sizeof bits);
      const auto& mp = prm.at("memory");
      snap.params.capacity = mp.at("capacity").template get<std::size_t>();
      snap.params.stm_size = mp.at("stm_size").template get<std::size_t>();
      snap.params.grid_cell = mp.at("grid_cell").template get<double>();
      if (mp.contains("max_loads")) {  // absent: uncapped
        if (!mp.at("max_loads").is_number_unsigned())
          throw format_error("parameters.memory.max_loads: expected an unsigned integer");
        snap.params.max_loads = mp.at("max_loads").template get<std::size_t>();
      }
      snap.params.validate();
      const auto& m = c;
      snap.clock = m.at("clock").template get<std::uint64_t>();
      snap.stm = m.at("stm").template get<std::vector<id_type>>();
      if (!m.at("last_loop_closure").is_null())
        snap.last_loop_closure = m.at("last_loop_closure").template get<id_type>();
      for (const auto& x : snap.nodes)
        if (x.entered > snap.clock) throw fail("memory: a WM node entered after the clock");
    } catch (const nlohmann::json::exception& e) {
      throw fail(std::string("meta: ") + e.what());
    } catch (const format_error&) {
      throw;
    } catch (const error& e) {
      throw fail(std::string("meta: ") + e.what());
    }
    try {
      s.clusterer = io::detail::in_part("clustering", [&] { return std::make_unique<C>(C::from_state(g, cst)); });
      io::detail::in_part("predictor", [&] {
        s.predictor = part("predictor").template get<typename RM::predictor_type>();
        if (const auto c = meta.find("condition"); c != meta.end() && !c->second.is_null())
          apply_condition(s.predictor, c->second);
      });
      io::detail::in_part("ema", [&] {
        if (!has_ema) throw fail("meta 'ema' is missing (no state committed?)");
        if (ema_bytes.size() < sizeof(float) || (ema_bytes.size() - sizeof(float)) % 8 != 0)
          throw format_error("meta 'ema': " + std::to_string(ema_bytes.size()) + " bytes (damaged)");
        float alpha = 0;
        std::memcpy(&alpha, ema_bytes.data(), sizeof alpha);
        std::vector<ScoredRegion> v((ema_bytes.size() - sizeof(float)) / 8);
        for (std::size_t k = 0; k < v.size(); ++k) {
          std::uint32_t r = 0;
          std::memcpy(&r, ema_bytes.data() + sizeof(float) + 8 * k, 4);
          std::memcpy(&v[k].score, ema_bytes.data() + sizeof(float) + 8 * k + 4, 4);
          v[k].region = static_cast<RegionId>(r);
        }
        s.ema = ema_from_state(alpha, v);
      });
      finish_session(s, snap);
    } catch (const format_error& e) {
      throw fail(e.what());
    }
    RM rm = RM::from_parts(std::move(s));
    try {
      if (part("step").at("chained").template get<int>() == 0) rm.start_session();
    } catch (const nlohmann::json::exception& e) {
      throw fail(std::string("meta 'step': ") + e.what());
    }
    set_caches(rm, n_links, n_steps);
    return rm;
  }

  /// Takes `rm` as the state of the last commit (RegionMemory::attach_store with already_equal):
  /// invalid_argument unless the store's counts are rm's.
  void adopt(const RM& rm) override {
    nlohmann::json c;
    {
      detail::Statement q(db_, path_, "SELECT value FROM meta WHERE key='step'");
      if (!q.next("read meta")) throw invalid_argument("store '" + path_ + "': holds no state to adopt");
      c = nlohmann::json::parse(q.bytes(0));
      while (q.next("read meta")) {
      }
    }
    const auto nodes = c.at("nodes").template get<std::int64_t>(), links = c.at("links").template get<std::int64_t>();
    if (nodes != static_cast<std::int64_t>(rm.graph().live_count()) ||
        links != static_cast<std::int64_t>(rm.graph().link_count()))
      throw invalid_argument("store '" + path_ + "': holds " + std::to_string(nodes) + " nodes and " +
                             std::to_string(links) + " links, not this map's state");
    set_caches(rm, links, c.at("steps").template get<std::int64_t>());
  }

 private:
  using Mirror = std::vector<std::pair<id_type, detail::MemoryRow>>;  // sorted by id
  // The nodes whose rows this commit writes, sorted: every node for a full rewrite; otherwise the
  // new ones, the changed ones, the links' endpoints, and the WM / STM rows that differ from the
  // last commit's (both sorted by id: a node new in WM / STM, changed there, or gone from there).
  std::vector<id_type> dirty_nodes(const typename RM::graph_type& g, const journal_type& ch, const Mirror& mirror,
                                   bool full) const {
    std::vector<id_type> dirty;
    if (full) {
      dirty.reserve(g.size());
      for (std::size_t i = 0; i < g.size(); ++i)
        if (g.alive_at(static_cast<typename RM::graph_type::index_type>(i)))  // removed nodes have no row
          dirty.push_back(g.id_at(static_cast<typename RM::graph_type::index_type>(i)));
      return dirty;
    }
    dirty = ch.nodes;
    dirty.insert(dirty.end(), ch.changed.begin(), ch.changed.end());
    for (const auto& l : ch.links) dirty.push_back(l.a), dirty.push_back(l.b);
    auto a = mirror.begin(), b = mirror_.begin();
    while (a != mirror.end() || b != mirror_.end()) {
      if (b == mirror_.end() || (a != mirror.end() && a->first < b->first)) {
        dirty.push_back((a++)->first);
      } else if (a == mirror.end() || b->first < a->first) {
        dirty.push_back((b++)->first);
      } else {
        if (!(a->second == b->second)) dirty.push_back(a->first);
        ++a, ++b;
      }
    }
    std::sort(dirty.begin(), dirty.end());
    dirty.erase(std::unique(dirty.begin(), dirty.end()), dirty.end());
    return dirty;
  }
  void set_caches(const RM& rm, std::int64_t links, std::int64_t steps) {
    Mirror mirror = live_rows(rm.memory());
    std::vector<ScoredRegion> ema(rm.ema().scores().begin(), rm.ema().scores().end());
    mirror_.swap(mirror);
    ema_.swap(ema);
    links_ = links;
    steps_ = steps;
    fresh_ = false;
  }
  // COMMIT of the open transaction; on failure rolled back (the store at its last committed one).
  void end_transaction() {
    const std::size_t steps = batch_steps_;
    in_transaction_ = false;
    batch_steps_ = 0;
    const int rc = sqlite3_exec(db_, "COMMIT", nullptr, nullptr, nullptr);
    if (rc == SQLITE_OK) return;
    if (!sqlite3_get_autocommit(db_)) (void)sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    try {
      detail::sqlite_fail(db_, rc, path_, "commit");
    } catch (const io_error& e) {
      throw io_error(std::string(e.what()) + (steps > 1 ? " (the batch of " + std::to_string(steps) +
                                                              " steps is rolled back: the store is at its last "
                                                              "committed transaction)"
                                                        : ""));
    }
  }
  // Undoes a failed step: back to its savepoint when SQLite kept the batch open, otherwise (a
  // step of its own, or SQLite rolled the whole transaction back) to the last committed one.
  void undo_step(bool batched) noexcept {
    lost_ = 0;
    if (batched && !sqlite3_get_autocommit(db_) &&
        sqlite3_exec(db_, "ROLLBACK TO step", nullptr, nullptr, nullptr) == SQLITE_OK &&
        sqlite3_exec(db_, "RELEASE step", nullptr, nullptr, nullptr) == SQLITE_OK)
      return;  // the open batch stays, at the previous step
    if (!sqlite3_get_autocommit(db_)) (void)sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    lost_ = in_transaction_ ? batch_steps_ : 0;
    in_transaction_ = false;
    batch_steps_ = 0;
  }
  [[nodiscard]] std::string lost_note() const {
    return lost_ > 0 ? " (the open batch of " + std::to_string(lost_) +
                           " earlier steps is rolled back too: the store is at its last committed transaction)"
                     : "";
  }
  void close() noexcept {
    // An open batch is committed (best effort: RegionMemory::sync() first reports its errors).
    if (db_ && in_transaction_ && sqlite3_exec(db_, "COMMIT", nullptr, nullptr, nullptr) != SQLITE_OK &&
        !sqlite3_get_autocommit(db_))
      (void)sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    in_transaction_ = false;
    upsert_node_ = {};
    insert_link_ = {};
    put_meta_ = {};
    begin_ = {};
    savepoint_ = {};
    release_ = {};
    if (db_) sqlite3_close_v2(db_);
    db_ = nullptr;
  }
  void exec(const char* sql, const char* what) {
    char* err = nullptr;
    const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &err);
    sqlite3_free(err);
    if (rc != SQLITE_OK) detail::sqlite_fail(db_, rc, path_, what);
  }
  std::string query_text(const char* sql) {
    detail::Statement q(db_, path_, sql);
    std::string out;
    while (q.next(sql)) {
      if (!out.empty()) out += '\n';
      out += std::string(q.bytes(0));
    }
    return out;
  }
  void prepare() {
    upsert_node_ =
        detail::Statement(db_, path_, "INSERT OR REPLACE INTO nodes VALUES (?1,?2,?3,?4,?5,?6,?7,?8,?9,?10,?11)");
    insert_link_ = detail::Statement(db_, path_, "INSERT INTO links VALUES (?1,?2,?3,?4,?5)");
    begin_ = detail::Statement(db_, path_, "BEGIN IMMEDIATE");
    savepoint_ = detail::Statement(db_, path_, "SAVEPOINT step");
    release_ = detail::Statement(db_, path_, "RELEASE step");
    put_meta_ = detail::Statement(db_, path_, "INSERT OR REPLACE INTO meta VALUES (?1,?2,?3)");
  }
  static std::int64_t meta_crc(std::string_view key, std::string_view value) {
    detail::Fnv32 h;
    h.add(key.data(), key.size());
    h.add(value.data(), value.size());
    return h.value();
  }
  // The condition statistics of a predictor that adapts to the condition (AdaptiveRegionPredictor),
  // written alone when only they changed (RegionMemory::observe); null for other predictors.
  template <class P>
  static nlohmann::json condition_json(const P& p) {
    if constexpr (requires { p.condition().sum; }) {
      const auto& c = p.condition();
      return {{"count", c.count},
              {"sum", std::vector<double>(c.sum.data(), c.sum.data() + c.sum.size())},
              {"sum_squares", std::vector<double>(c.sum_squares.data(), c.sum_squares.data() + c.sum_squares.size())}};
    } else {
      return nullptr;
    }
  }
  template <class P>
  static void apply_condition(P& p, const nlohmann::json& j) {
    if constexpr (requires { p.condition().sum; }) {
      predict::ConditionStatistics c;
      c.count = j.at("count").template get<std::uint64_t>();
      const auto sum = j.at("sum").template get<std::vector<double>>();
      const auto sq = j.at("sum_squares").template get<std::vector<double>>();
      c.sum = Eigen::Map<const Eigen::VectorXd>(sum.data(), static_cast<Eigen::Index>(sum.size()));
      c.sum_squares = Eigen::Map<const Eigen::VectorXd>(sq.data(), static_cast<Eigen::Index>(sq.size()));
      p.set_state(p.labels(), p.samples(), p.training_mean(), p.training_scale(), std::move(c));
    } else {
      throw format_error("meta 'condition': condition statistics for a predictor without them");
    }
  }

  void put_meta(const std::string& key, const std::string& value) { put_meta_bytes(key, value, false); }
  void put_meta_bytes(const std::string& key, const std::string& value, bool blob) {
    put_meta_.bind_text(1, key);
    if (blob)
      put_meta_.bind_blob(2, value.data(), value.size());
    else
      put_meta_.bind_text(2, value);
    put_meta_.bind(3, meta_crc(key, value)).run("write meta");
  }
  static std::int64_t link_crc(std::int64_t seq, std::int64_t a, std::int64_t b, std::int64_t kind) {
    detail::Fnv32 h;
    h.add(seq);
    h.add(a);
    h.add(b);
    h.add(kind);
    return h.value();
  }
  void write_link(std::int64_t seq, id_type a, id_type b, LinkKind kind) {
    const auto ia = static_cast<std::int64_t>(a), ib = static_cast<std::int64_t>(b),
               k = static_cast<std::int64_t>(kind);
    insert_link_.bind(1, seq).bind(2, ia).bind(3, ib).bind(4, k).bind(5, link_crc(seq, ia, ib, k)).run("write a link");
  }
  static detail::MemoryRow memory_row(const typename RM::memory_type& mem, id_type v) {
    detail::MemoryRow r;
    if (!mem.state().knows(v)) return r;
    const auto p = mem.place_of(v);
    r.place = static_cast<int>(p);
    r.region = mem.region_of(v);
    r.weight = mem.weight_of(v);
    if (p == memory::Place::wm) r.entered = mem.state().entered_wm_at(v);
    return r;
  }
  // The row checksum over the columns as stored (NULL hashed as a marker).
  template <class Q>
  static std::int64_t row_crc(const Q& q) {
    detail::Fnv32 h;
    h.add(q.integer(0));
    h.add(q.integer(1));
    const auto body = q.bytes(2);
    h.add(body.data(), body.size());
    for (int c = 3; c <= 9; ++c) {
      if (q.is_null(c))
        h.add("N", 1);
      else
        h.add(q.integer(c));
    }
    return h.value();
  }
  struct RowValues {
    std::int64_t gseq, id;
    std::string_view body;
    std::optional<std::int64_t> col[7];
    [[nodiscard]] bool is_null(int c) const { return !col[c - 3].has_value(); }
    [[nodiscard]] std::int64_t integer(int c) const { return c == 0 ? gseq : c == 1 ? id : *col[c - 3]; }
    [[nodiscard]] std::string_view bytes(int) const { return body; }
  };
  void write_node(const RM& rm, id_type v) {
    const auto& g = rm.graph();
    const auto& c = rm.clusterer();
    const auto& mem = rm.memory();
    RowValues r;
    r.gseq = static_cast<std::int64_t>(g.index_of(v));
    r.id = static_cast<std::int64_t>(v);
    detail::NodeCodec<node_type>::encode(g.node(v), body_);
    r.body = body_;
    if (c.contains(v)) {
      r.col[0] = static_cast<std::int64_t>(c.clustered_index(v));
      r.col[1] = static_cast<std::int64_t>(c.region_of(v));
      r.col[2] = static_cast<std::int64_t>(c.known_links(v));
    }
    const auto m = memory_row(mem, v);
    if (m.place >= 0) {
      r.col[3] = m.place;
      r.col[4] = detail::region_column(m.region);
      r.col[5] = m.weight;
      if (m.place == static_cast<int>(memory::Place::wm)) r.col[6] = static_cast<std::int64_t>(m.entered);
    }
    upsert_node_.bind(1, r.gseq).bind(2, r.id).bind_blob(3, r.body.data(), r.body.size());
    for (int k = 0; k < 7; ++k) upsert_node_.bind(4 + k, r.col[k]);
    upsert_node_.bind(11, row_crc(r)).run("write a node");
  }
  // The parts that do not change after construction (written with the whole state).
  void write_parameters(const RM& rm) {
    const auto& m = rm.memory().params();
    nlohmann::json j{{"clustering", scattering_params_to_json(rm.clusterer().params())},
                     {"memory", {{"capacity", m.capacity}, {"stm_size", m.stm_size}, {"grid_cell", m.grid_cell}}}};
    if (m.max_loads != memory::MemoryParams::uncapped) j["memory"]["max_loads"] = m.max_loads;  // absent: uncapped
    put_meta("parameters", j.dump());
  }
  // The small per-step header: counts, clusterer counters, memory clock / STM / last closure (a
  // compact JSON object written by hand: it is rewritten every step; the double as its bits).
  void write_step(const RM& rm, std::int64_t links) {
    const auto& c = rm.clusterer();
    const auto& st = rm.memory().state();
    const double sum = c.link_length_sum();
    std::int64_t bits = 0;
    std::memcpy(&bits, &sum, sizeof bits);
    std::string& t = text_;
    t.clear();
    auto field = [&t](const char* key, auto v) {
      t += t.empty() ? "{\"" : ",\"";
      t += key;
      t += "\":";
      t += std::to_string(v);
    };
    field("nodes", rm.graph().live_count());
    field("links", links);
    field("steps", steps_ + 1);
    field("next_region", c.next_region());
    field("link_count", c.link_count());
    field("link_length_sum_bits", bits);
    field("clock", st.clock());
    field("chained", rm.previous_keyframe() ? 1 : 0);  // 0: start_session() since the last keyframe
    if (c.next_region() > c.region_count()) {          // regions a removal emptied (none without removals)
      const auto retired = c.retired_regions();
      t += ",\"retired_regions\":[";
      for (std::size_t k = 0; k < retired.size(); ++k) t += (k > 0 ? "," : "") + std::to_string(retired[k]);
      t += ']';
    }
    t += ",\"stm\":[";
    bool first = true;
    for (const id_type v : rm.memory().stm_nodes()) {
      if (!first) t += ',';
      first = false;
      t += std::to_string(v);
    }
    t += "],\"last_loop_closure\":";
    const auto llc = st.last_loop_closure();
    t += llc ? std::to_string(*llc) : std::string("null");
    t += '}';
    put_meta_bytes("step", t, false);
  }
  // The EMA as bytes: alpha (float), then (region uint32, score float) pairs; rewritten each step.
  void write_ema_row(float alpha, const std::vector<ScoredRegion>& scores) {
    std::string& t = text_;
    t.clear();
    detail::put_raw(t, alpha);
    for (const auto& r : scores) {
      detail::put_raw(t, static_cast<std::uint32_t>(r.region));
      detail::put_raw(t, r.score);
    }
    put_meta_bytes("ema", t, true);
  }
  static Mirror live_rows(const typename RM::memory_type& mem) {
    Mirror m;
    m.reserve(mem.wm_size() + mem.stm_size());
    mem.for_each_candidate([&](id_type v) { m.emplace_back(v, memory_row(mem, v)); });
    for (const id_type v : mem.stm_nodes()) m.emplace_back(v, memory_row(mem, v));
    std::sort(m.begin(), m.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    return m;
  }

  std::string path_;
  std::string body_;  // a node's encoded body (reused)
  sqlite3* db_ = nullptr;
  bool fresh_ = false;
  detail::Statement upsert_node_, insert_link_, put_meta_, begin_, savepoint_, release_;
  Mirror mirror_;                                // WM + STM rows of the last commit, by id
  std::vector<ScoredRegion> ema_, ema_scratch_;  // EMA scores of the last commit; this commit's
  std::string text_;                             // a meta row being written (reused)
  std::int64_t links_ = 0, steps_ = 0;
  std::size_t per_transaction_ = 1;  // StoreOptions::steps_per_transaction
  bool in_transaction_ = false;      // a batch is open
  std::size_t batch_steps_ = 0;      // steps in the open batch
  std::size_t lost_ = 0;             // steps of a batch the last failed step rolled back
};

/// Opens the store at `path` (creating it when missing): an existing store restores its state
/// exactly (params, predictor and all; `params` and `predictor` are then unused), a missing file
/// becomes a new store of an empty map with them. The policy's tunables are code, not state: pass
/// them again. Errors: the file comment; invalid_argument for prediction labelling.
template <class RM>
[[nodiscard]] StoredRegionMemory<RM> open_store(const std::string& path, RegionMemoryParams params = {},
                                                typename RM::predictor_type predictor = typename RM::predictor_type(),
                                                typename RM::policy_type policy = typename RM::policy_type(),
                                                StoreOptions options = {}) {
  auto store = std::make_unique<SqliteStore<RM>>(path, options);
  if (store->fresh()) {
    if (params.labelling != RegionLabelling::clustering)
      throw invalid_argument("store '" + path + "': prediction labelling has no clustering to store");
    return StoredRegionMemory<RM>(RM(std::move(params), std::move(predictor), std::move(policy)), std::move(store));
  }
  RM rm = store->restore();
  rm.policy() = std::move(policy);
  return StoredRegionMemory<RM>(std::move(rm), std::move(store), StoreSync::already_equal);
}

/// Opens an existing store only (io_error when `path` does not exist).
template <class RM>
[[nodiscard]] StoredRegionMemory<RM> open_existing_store(const std::string& path,
                                                         typename RM::policy_type policy = typename RM::policy_type(),
                                                         StoreOptions options = {}) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) throw io_error("store '" + path + "': no such file");
  return open_store<RM>(path, {}, typename RM::predictor_type(), std::move(policy), options);
}

/// Writes the state of the store at `store_path` as a session_schema document (atomic).
template <class RM>
void export_store_json(const std::string& store_path, const std::string& json_path) {
  const auto rm = open_existing_store<RM>(store_path);
  rm.save(json_path);
}

/// Creates a new store at `store_path` from a session_schema (or /1) document. Refuses (io_error)
/// when `store_path` already holds a store.
template <class RM>
void import_store_json(const std::string& json_path, const std::string& store_path, StoreOptions options = {}) {
  RM rm = RM::load(json_path);
  auto store = std::make_unique<SqliteStore<RM>>(store_path, options);
  if (!store->fresh()) throw io_error("store '" + store_path + "': already holds a store (import needs a new file)");
  (void)StoredRegionMemory<RM>(std::move(rm), std::move(store));
}

}  // namespace io

REGIONMEM_END_NAMESPACE
