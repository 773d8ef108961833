// SPDX-License-Identifier: BSD-3-Clause
// regionmem: an incremental, crash-safe store of a whole RegionMemory (graph, regions, working
// memory, predictor + EMA) in one SQLite database — the optional component regionmem::sqlite_store
// (CMake target; links SQLite::SQLite3; this header, io/sqlite/db.hpp and the tests are the only
// places that include <sqlite3.h>). The pieces: io/sqlite/db.hpp (the SQLite RAII layer),
// io/sqlite/rows.hpp (the row codecs), this file (io::SqliteStore, io::open_store).
//
//   auto rm = io::open_store<Memory>("map.rmdb", params, predictor);  // a new store, or the saved state
//   ... rm.add_keyframe(...); rm.decide(...);   // io::StoredRegionMemory: each step commits its changes
//   io::export_store_json<Memory>("map.rmdb", "map.json");  // the session_schema document
//   io::import_store_json<Memory>("map.json", "copy.rmdb");
//
// Steps. A commit writes one step (io::StoredRegionMemory commits at the end of every decide() and
// after each state-changing call outside a keyframe: add_loop_closure, update_poses, flush_stm,
// set_working_memory, sync()). It writes only what changed: the rows of the new nodes and of the
// nodes whose pose, region, link count or memory place / weight / WM stamp changed (the ChangeLog
// names the first ones, change_log.hpp; the memory's are found by comparing the WM and STM — at
// most capacity + stm_size nodes — with their rows of the last commit, since a LTM node changes
// only through a region move, a retrieval or a weight change, which the log names), the new
// links, one small "step" row (counts, clusterer counters, memory clock / STM / last loop
// closure), the EMA scores when they changed, and the predictor when it may have changed (a fit
// through the non-const predictor() — which marks it changed even if the host only reads it: read
// through std::as_const(rm).predictor() —, a continual model's apply()), or only its condition
// statistics (observe(), new_condition()), each written by the predictor's own serialiser
// (io/predict_json.hpp). A log with a removed node or link is written as the whole state.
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
// io::StoredRegionMemory rebuilds the map from the store after a failure
// (io/stored_region_memory.hpp), so memory and store always agree:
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
//         id, body BLOB,             -- the node (sqlite::NodeCodec: PointNode / PoseNode as
//                                    --   native-endian scalars: position, heading, stamp, a
//                                    --   float-vector descriptor; host types as JSON MessagePack)
//         cseq, region, known,       -- clusterer: order clustered, region, counted links (or NULL)
//         place, mregion, weight, entered,  -- memory (NULL: a node the memory does not know)
//         crc)                       -- checksum of the row (sqlite::Fnv32, 4 bytes)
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
// Complexity: commit O(changed rows · log n) plus O(capacity + stm_size + regions scored); a commit
// with a removal O(n); open O(n log n).
// Thread-safety: one store per RegionMemory; not shared between threads.
#pragma once

#include <sys/stat.h>

#include <algorithm>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "regionmem/io/predict_json.hpp"
#include "regionmem/io/region_memory_json.hpp"
#include "regionmem/io/schemas.hpp"
#include "regionmem/io/session_state.hpp"
#include "regionmem/io/sqlite/db.hpp"
#include "regionmem/io/sqlite/rows.hpp"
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

/// The SQLite store of a RegionMemory type RM (see the file comment). Opening it takes the
/// store's exclusive lock until it is destroyed.
template <class RM>
class SqliteStore final : public Store<RM> {
 public:
  using id_type = typename RM::id_type;
  using node_type = typename RM::node_type;
  using log_type = ChangeLog<id_type>;

  /// Opens (creating when missing) the store at `path`. Errors: file comment.
  explicit SqliteStore(std::string path, StoreOptions options = {})
      : per_transaction_(options.steps_per_transaction),
        existed_(has_bytes(checked(path, options))),
        db_(std::move(path)) {
    try {
      configure(options);
      const bool has_meta =
          db_.query_text("SELECT count(*) FROM sqlite_master WHERE type='table' AND name='meta'") != "0";
      if (!has_meta && existed_ && db_.query_text("SELECT count(*) FROM sqlite_master") != "0")
        throw format_error(where() + "a SQLite database but not a regionmem store (no meta table)");
      if (has_meta)
        prepare();
      else
        create_tables();
      fresh_ = db_.query_text("SELECT count(*) FROM meta WHERE key='step'") == "0";
    } catch (...) {
      close();
      throw;
    }
  }
  SqliteStore(const SqliteStore&) = delete;
  SqliteStore& operator=(const SqliteStore&) = delete;
  ~SqliteStore() override { close(); }

  /// True when the file had no store yet (io::open_store then starts an empty map).
  [[nodiscard]] bool fresh() const noexcept { return fresh_; }
  [[nodiscard]] const std::string& path() const noexcept { return db_.path(); }
  /// Commits so far (persisted; the crash test reads it).
  [[nodiscard]] std::int64_t steps() const noexcept { return steps_; }

  /// SQLite's PRAGMA integrity_check: "ok", or the problems found.
  [[nodiscard]] std::string integrity_check() { return db_.query_text("PRAGMA integrity_check"); }
  /// Limits the file to `pages` pages (SQLite's max_page_count; a simulated full disk). Returns
  /// the limit in force (never below the current size).
  std::int64_t set_max_page_count(std::int64_t pages) {
    return std::stoll(db_.query_text(("PRAGMA max_page_count=" + std::to_string(pages)).c_str()));
  }
  [[nodiscard]] std::int64_t page_count() { return std::stoll(db_.query_text("PRAGMA page_count")); }

  /// Writes what `ch` says changed, plus the memory rows that differ from the last commit, in one
  /// transaction (a savepoint of the open batch when batching). On throw the store is at its
  /// previous commit (see the file comment for a batch).
  void commit(const RM& rm, const log_type& ch) override {
    if (rm.params().labelling != RegionLabelling::clustering)
      throw invalid_argument(where() + "prediction labelling has no clustering to store");
    Mirror mirror = live_rows(rm.memory());  // this commit's WM + STM rows
    // A removal shifts the rows after it: the whole state is rewritten.
    const bool full = ch.full || !ch.removed_nodes.empty() || !ch.removed_links.empty();
    const std::vector<id_type> dirty = dirty_nodes(rm.graph(), ch, mirror, full);
    ema_scratch_.assign(rm.ema().scores().begin(), rm.ema().scores().end());
    Writes w{full, full || ema_scratch_ != ema_, full || ch.predictor, !(full || ch.predictor) && ch.condition};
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
      write_rows(rm, ch, dirty, w, links);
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
    if (w.ema) ema_.swap(ema_scratch_);
    links_ = links;
    ++steps_;
    fresh_ = false;
  }

  /// Ends an open batch: its steps are durable when this returns. On throw (io_error) the batch
  /// is rolled back: the store is at its last committed transaction (StoredRegionMemory::sync()
  /// then rebuilds the map from it). No-op when no batch is open.
  void flush() override {
    if (in_transaction_) end_transaction();
  }
  /// Steps committed to the open batch, not yet durable (0: none open).
  [[nodiscard]] std::size_t open_batch_steps() const noexcept { return in_transaction_ ? batch_steps_ : 0; }

  /// The state of the last commit. Errors: format_error (file comment), io_error.
  [[nodiscard]] RM restore() override {
    if (fresh_) throw fail("empty (no state committed)");
    const Meta meta = read_meta();
    check_store_row(meta.part(*this, "store"));
    const auto counts = in_meta("step", [&] { return sqlite::step_counts(meta.part(*this, "step")); });
    Parts s;
    s.graph = std::make_unique<typename Parts::graph_type>();
    const auto n = static_cast<std::size_t>(counts.nodes);
    s.graph->reserve(n + n / 4 + 16);  // growth room
    cluster_state cst;
    snapshot snap;
    read_nodes(*s.graph, counts.nodes, cst, snap);
    read_links(*s.graph, counts.links);
    const bool chained = read_headers(meta, cst, snap);
    build_parts(s, meta, cst, snap);
    RM rm = RM::from_parts(std::move(s));
    if (!chained) rm.start_session();
    set_caches(rm, counts.links, counts.steps);
    return rm;
  }

  /// Takes `rm` as the state of the last commit (StoreSync::already_equal): invalid_argument
  /// unless the store's counts are rm's.
  void adopt(const RM& rm) override {
    nlohmann::json c;
    {
      auto q = db_.prepare("SELECT value FROM meta WHERE key='step'");
      if (!q.next("read meta")) throw invalid_argument(where() + "holds no state to adopt");
      c = nlohmann::json::parse(q.bytes(0));
      while (q.next("read meta")) {
      }
    }
    const auto nodes = c.at("nodes").template get<std::int64_t>(), links = c.at("links").template get<std::int64_t>();
    if (nodes != static_cast<std::int64_t>(rm.graph().live_count()) ||
        links != static_cast<std::int64_t>(rm.graph().link_count()))
      throw invalid_argument(where() + "holds " + std::to_string(nodes) + " nodes and " + std::to_string(links) +
                             " links, not this map's state");
    set_caches(rm, links, c.at("steps").template get<std::int64_t>());
  }

 private:
  using Parts = typename RM::Parts;
  using clusterer_type = typename Parts::clusterer_type;
  using cluster_state = typename clusterer_type::state_type;
  using snapshot = memory::MemorySnapshot<id_type>;
  using Mirror = std::vector<std::pair<id_type, sqlite::MemoryRow>>;  // sorted by id
  struct Writes {
    bool full, ema, predictor, condition;  // what this commit writes besides the dirty rows
  };
  // The meta rows as read: JSON rows parsed, the binary "ema" row as bytes.
  struct Meta {
    std::unordered_map<std::string, nlohmann::json> rows;
    std::optional<std::string> ema;
    const nlohmann::json& part(const SqliteStore& s, const char* key) const {
      const auto it = rows.find(key);
      if (it == rows.end()) throw s.fail(std::string("meta '") + key + "' is missing (no state committed?)");
      return it->second;
    }
  };

  // ----- opening

  static const std::string& checked(const std::string& path, const StoreOptions& o) {
    if (o.steps_per_transaction == 0) throw invalid_argument("store '" + path + "': steps_per_transaction is 0");
    return path;
  }
  static bool has_bytes(const std::string& path) {
    struct stat st {};
    return ::stat(path.c_str(), &st) == 0 && st.st_size > 0;
  }
  // The lock (taken now: a second opener fails here, before reading or writing anything), WAL
  // mode, the synchronous level.
  void configure(const StoreOptions& options) {
    db_.exec("PRAGMA locking_mode=EXCLUSIVE", "set exclusive locking");
    db_.exec("BEGIN EXCLUSIVE", "lock the store");
    db_.exec("COMMIT", "lock the store");
    if (db_.query_text("PRAGMA journal_mode=WAL") != "wal") throw io_error(where() + "cannot switch to WAL mode");
    db_.exec(options.sync_every_step ? "PRAGMA synchronous=FULL" : "PRAGMA synchronous=NORMAL", "set synchronous");
  }
  // Tables and schema in one transaction; the first commit (attaching the store) then writes the
  // state. A file killed in between opens as a fresh store.
  void create_tables() {
    db_.exec("BEGIN", "create the tables");
    db_.exec("CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL, crc INTEGER NOT NULL) WITHOUT ROWID",
             "create table meta");
    db_.exec(
        "CREATE TABLE nodes(gseq INTEGER PRIMARY KEY, id INTEGER NOT NULL, body BLOB NOT NULL, cseq INTEGER, "
        "region INTEGER, known INTEGER, place INTEGER, mregion INTEGER, weight INTEGER, entered INTEGER, "
        "crc INTEGER NOT NULL)",
        "create table nodes");
    db_.exec(
        "CREATE TABLE links(seq INTEGER PRIMARY KEY, a INTEGER NOT NULL, b INTEGER NOT NULL, kind INTEGER NOT "
        "NULL, crc INTEGER NOT NULL)",
        "create table links");
    prepare();
    put_meta("store", nlohmann::json{{"schema", store_schema},
                                     {"dimension", node_position_t<node_type>::RowsAtCompileTime},
                                     {"node_layout", sqlite::NodeCodec<node_type>::layout()}}
                          .dump());
    db_.exec("COMMIT", "create the tables");
  }
  void prepare() {
    upsert_node_ = db_.prepare("INSERT OR REPLACE INTO nodes VALUES (?1,?2,?3,?4,?5,?6,?7,?8,?9,?10,?11)");
    insert_link_ = db_.prepare("INSERT INTO links VALUES (?1,?2,?3,?4,?5)");
    begin_ = db_.prepare("BEGIN IMMEDIATE");
    savepoint_ = db_.prepare("SAVEPOINT step");
    release_ = db_.prepare("RELEASE step");
    put_meta_ = db_.prepare("INSERT OR REPLACE INTO meta VALUES (?1,?2,?3)");
  }
  void close() noexcept {
    // An open batch is committed (best effort: StoredRegionMemory::sync() first reports its errors).
    if (db_.is_open() && in_transaction_ && db_.try_exec("COMMIT") != SQLITE_OK && !db_.autocommit())
      (void)db_.try_exec("ROLLBACK");
    in_transaction_ = false;
    upsert_node_ = {};
    insert_link_ = {};
    put_meta_ = {};
    begin_ = {};
    savepoint_ = {};
    release_ = {};
    db_.close();
  }

  // ----- committing

  // The nodes whose rows this commit writes, sorted: every node for a full rewrite; otherwise the
  // new ones, the changed ones, the links' endpoints, and the WM / STM rows that differ from the
  // last commit's (both sorted by id: a node new in WM / STM, changed there, or gone from there).
  std::vector<id_type> dirty_nodes(const typename RM::graph_type& g, const log_type& ch, const Mirror& mirror,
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
  // The step's writes, inside its transaction; `links` becomes the link count after them.
  void write_rows(const RM& rm, const log_type& ch, const std::vector<id_type>& dirty, const Writes& w,
                  std::int64_t& links) {
    if (w.full) {
      db_.exec("DELETE FROM nodes", "clear the nodes");
      db_.exec("DELETE FROM links", "clear the links");
      links = 0;
      for (const auto& l : rm.graph().links()) write_link(links++, l.a, l.b, l.kind);
    } else {
      for (const auto& l : ch.links) write_link(links++, l.a, l.b, l.kind);
    }
    for (const id_type v : dirty) write_node(rm, v);
    if (w.full)
      put_meta("parameters", sqlite::parameters_to_json(rm.clusterer().params(), rm.memory().params()).dump());
    sqlite::step_to_text(rm, links, steps_ + 1, text_);
    put_meta("step", text_);
    if (w.ema) {
      sqlite::ema_to_bytes(rm.ema().alpha, ema_scratch_, text_);
      put_meta("ema", text_, true);
    }
    if (w.predictor) {
      put_meta("predictor", nlohmann::json(rm.predictor()).dump());
      put_meta("condition", "null");  // the predictor's document holds its condition
    } else if (w.condition) {
      put_meta("condition", condition_to_json(rm.predictor()).dump());
    }
  }
  void write_node(const RM& rm, id_type v) {
    const auto r = sqlite::NodeRow::of(rm, v, body_);
    upsert_node_.bind(1, r.gseq).bind(2, r.id).bind_blob(3, r.body.data(), r.body.size());
    for (int k = 0; k < 7; ++k) upsert_node_.bind(4 + k, r.col[k]);
    upsert_node_.bind(11, r.crc()).run("write a node");
  }
  void write_link(std::int64_t seq, id_type a, id_type b, LinkKind kind) {
    const auto ia = static_cast<std::int64_t>(a), ib = static_cast<std::int64_t>(b),
               k = static_cast<std::int64_t>(kind);
    insert_link_.bind(1, seq).bind(2, ia).bind(3, ib).bind(4, k).bind(5, sqlite::link_crc(seq, ia, ib, k));
    insert_link_.run("write a link");
  }
  void put_meta(const std::string& key, const std::string& value, bool blob = false) {
    put_meta_.bind_text(1, key);
    if (blob)
      put_meta_.bind_blob(2, value.data(), value.size());
    else
      put_meta_.bind_text(2, value);
    put_meta_.bind(3, sqlite::meta_crc(key, value)).run("write meta");
  }
  static Mirror live_rows(const typename RM::memory_type& mem) {
    Mirror m;
    m.reserve(mem.wm_size() + mem.stm_size());
    mem.for_each_candidate([&](id_type v) { m.emplace_back(v, sqlite::memory_row(mem, v)); });
    for (const id_type v : mem.stm_nodes()) m.emplace_back(v, sqlite::memory_row(mem, v));
    std::sort(m.begin(), m.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    return m;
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

  // ----- transactions

  // COMMIT of the open transaction; on failure rolled back (the store at its last committed one).
  void end_transaction() {
    const std::size_t steps = batch_steps_;
    in_transaction_ = false;
    batch_steps_ = 0;
    const int rc = db_.try_exec("COMMIT");
    if (rc == SQLITE_OK) return;
    if (!db_.autocommit()) (void)db_.try_exec("ROLLBACK");
    try {
      db_.fail_with(rc, "commit");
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
    if (batched && !db_.autocommit() && db_.try_exec("ROLLBACK TO step") == SQLITE_OK &&
        db_.try_exec("RELEASE step") == SQLITE_OK)
      return;  // the open batch stays, at the previous step
    if (!db_.autocommit()) (void)db_.try_exec("ROLLBACK");
    lost_ = in_transaction_ ? batch_steps_ : 0;
    in_transaction_ = false;
    batch_steps_ = 0;
  }
  [[nodiscard]] std::string lost_note() const {
    return lost_ > 0 ? " (the open batch of " + std::to_string(lost_) +
                           " earlier steps is rolled back too: the store is at its last committed transaction)"
                     : "";
  }

  // ----- restoring (each step throws format_error naming the file and the row or part)

  [[nodiscard]] std::string where() const { return "store '" + db_.path() + "': "; }
  [[nodiscard]] format_error fail(const std::string& what) const { return format_error(where() + what); }
  template <class F>
  auto in_meta(const char* key, F&& f) const -> decltype(f()) {
    try {
      return f();
    } catch (const nlohmann::json::exception& e) {
      throw fail(std::string("meta '") + key + "': " + e.what());
    } catch (const format_error& e) {
      const std::string w = e.what();
      if (w.rfind(where(), 0) == 0) throw;  // already names the file
      throw fail(std::string("meta '") + key + "': " + w);
    }
  }
  Meta read_meta() {
    Meta meta;
    for (auto q = db_.prepare("SELECT key, value, crc FROM meta"); q.next("read meta");) {
      const auto key = std::string(q.bytes(0));
      const auto value = q.bytes(1);
      if (sqlite::meta_crc(key, value) != q.integer(2)) throw fail("meta '" + key + "': checksum mismatch (corrupted)");
      if (key == "ema") {  // binary (sqlite::ema_to_bytes)
        meta.ema.emplace(value);
        continue;
      }
      in_meta(key.c_str(), [&] { meta.rows[key] = nlohmann::json::parse(value); });
    }
    return meta;
  }
  // The "store" row: the schema, the dimension and the node layout must be this map type's.
  void check_store_row(const nlohmann::json& st) const {
    in_meta("store", [&] {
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
      if (layout != sqlite::NodeCodec<node_type>::layout())
        throw fail("the store's nodes are \"" + layout + "\", this map's node type is \"" +
                   sqlite::NodeCodec<node_type>::layout() + "\"");
    });
  }
  // The node rows, in graph order, into the graph, the clusterer's state and the memory snapshot.
  void read_nodes(typename Parts::graph_type& g, std::int64_t n, cluster_state& cst, snapshot& snap) {
    std::vector<std::pair<std::int64_t, typename cluster_state::NodeEntry>> clustered;  // (cseq, entry)
    clustered.reserve(static_cast<std::size_t>(n));                                     // exactly: no regrowth peak
    snap.nodes.reserve(static_cast<std::size_t>(n));
    std::int64_t next = 0;
    for (auto q =
             db_.prepare("SELECT gseq, id, body, cseq, region, known, place, mregion, weight, entered, crc FROM nodes "
                         "ORDER BY gseq");
         q.next("read the nodes");) {
      sqlite::NodeRow r;  // each column read once
      r.gseq = q.integer(0);
      r.id = q.integer(1);
      r.body = q.bytes(2);
      for (int c = 0; c < 7; ++c) r.col[c] = q.maybe(3 + c);
      const auto at = [&r] { return "nodes[" + std::to_string(r.gseq) + "]"; };  // built on errors only
      ++next;  // rows in gseq (key) order; a removed node's index has no row: the count is checked below
      if (r.crc() != q.integer(10)) throw fail(at() + ": checksum mismatch (corrupted)");
      const id_type id = add_node(g, r, at);
      try {
        if (auto c = r.clustering(id)) clustered.push_back(*c);
        if (auto m = r.memory(id)) snap.nodes.push_back(*m);
      } catch (const format_error& e) {
        throw fail(at() + ": " + e.what());
      }
    }
    if (next != n)
      throw fail(std::to_string(next) + " node rows, the last commit wrote " + std::to_string(n) +
                 " (truncated or damaged file)");
    order_clustering(clustered, cst);
  }
  template <class At>
  id_type add_node(typename Parts::graph_type& g, const sqlite::NodeRow& r, const At& at) {
    node_type n{};
    try {
      sqlite::NodeCodec<node_type>::decode(r.body, r.id, n);
    } catch (const nlohmann::json::exception& e) {
      throw fail(at() + ": " + e.what());
    } catch (const format_error& e) {
      throw fail(at() + "." + e.what());
    }
    const id_type id = node_traits<node_type>::id(n);
    if (static_cast<std::int64_t>(id) != r.id) throw fail(at() + ": the body's id differs from the row's");
    try {
      g.add_node(std::move(n));
    } catch (const error& e) {
      throw fail(at() + ": " + e.what());
    }
    return id;
  }
  // The clusterer's entries in the order the nodes were clustered (cseq ascending; a removed node
  // leaves a gap; a place twice is refused).
  void order_clustering(std::vector<std::pair<std::int64_t, typename cluster_state::NodeEntry>>& clustered,
                        cluster_state& cst) const {
    const auto by_seq = [](const auto& a, const auto& b) { return a.first < b.first; };
    if (!std::is_sorted(clustered.begin(), clustered.end(), by_seq))
      std::sort(clustered.begin(), clustered.end(), by_seq);
    cst.nodes.reserve(clustered.size());
    for (std::size_t k = 0; k < clustered.size(); ++k) {
      if (k > 0 && clustered[k].first == clustered[k - 1].first) throw fail("clustering: an order place twice");
      cst.nodes.push_back(clustered[k].second);
    }
  }
  void read_links(typename Parts::graph_type& g, std::int64_t n) {
    std::int64_t next = 0;
    for (auto q = db_.prepare("SELECT seq, a, b, kind, crc FROM links ORDER BY seq"); q.next("read the links");) {
      const auto at = [&q] { return "links[" + std::to_string(q.integer(0)) + "]"; };
      if (q.integer(0) != next) throw fail(at() + ": expected row " + std::to_string(next) + " (rows missing)");
      ++next;
      if (sqlite::link_crc(q.integer(0), q.integer(1), q.integer(2), q.integer(3)) != q.integer(4))
        throw fail(at() + ": checksum mismatch (corrupted)");
      const auto kind = q.integer(3);
      if (kind < 0 || kind > static_cast<std::int64_t>(LinkKind::loop_closure)) throw fail(at() + ": bad kind");
      bool added = false;
      try {
        added = g.add_link(static_cast<id_type>(q.integer(1)), static_cast<id_type>(q.integer(2)),
                           static_cast<LinkKind>(kind));
      } catch (const error& e) {
        throw fail(at() + ": " + e.what());
      }
      if (!added) throw fail(at() + ": duplicate link");
    }
    if (next != n)
      throw fail(std::to_string(next) + " link rows, the last commit wrote " + std::to_string(n) +
                 " (truncated or damaged file)");
  }
  // "parameters" and "step" into the clusterer's state and the memory snapshot; whether the next
  // keyframe continues the chain.
  bool read_headers(const Meta& meta, cluster_state& cst, snapshot& snap) const {
    in_meta("parameters",
            [&] { sqlite::parameters_from_json(meta.part(*this, "parameters"), cst.params, snap.params); });
    const bool chained = in_meta("step", [&] { return sqlite::step_from_json(meta.part(*this, "step"), cst, snap); });
    for (const auto& x : snap.nodes)
      if (x.entered > snap.clock) throw fail("memory: a WM node entered after the clock");
    return chained;
  }
  // The clusterer, the predictor (its condition row applied), the EMA, then the session checks.
  void build_parts(Parts& s, const Meta& meta, const cluster_state& cst, const snapshot& snap) const {
    try {
      s.clusterer = io::detail::in_part(
          "clustering", [&] { return std::make_unique<clusterer_type>(clusterer_type::from_state(*s.graph, cst)); });
      io::detail::in_part("predictor", [&] {
        s.predictor = meta.part(*this, "predictor").template get<typename RM::predictor_type>();
        if (const auto c = meta.rows.find("condition"); c != meta.rows.end() && !c->second.is_null())
          condition_from_json(s.predictor, c->second);
      });
      io::detail::in_part("ema", [&] {
        if (!meta.ema) throw fail("meta 'ema' is missing (no state committed?)");
        s.ema = sqlite::ema_from_bytes(*meta.ema);
      });
      finish_session(s, snap);
    } catch (const format_error& e) {
      throw fail(e.what());
    }
  }

  std::size_t per_transaction_ = 1;  // StoreOptions::steps_per_transaction
  bool existed_ = false;             // the file had bytes before the open
  sqlite::Database db_;              // before the statements: they are finalized first
  sqlite::Statement upsert_node_, insert_link_, put_meta_, begin_, savepoint_, release_;
  bool fresh_ = false;
  std::string body_;                             // a node's encoded body (reused)
  Mirror mirror_;                                // WM + STM rows of the last commit, by id
  std::vector<ScoredRegion> ema_, ema_scratch_;  // EMA scores of the last commit; this commit's
  std::string text_;                             // a meta row being written (reused)
  std::int64_t links_ = 0, steps_ = 0;
  bool in_transaction_ = false;  // a batch is open
  std::size_t batch_steps_ = 0;  // steps in the open batch
  std::size_t lost_ = 0;         // steps of a batch the last failed step rolled back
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
