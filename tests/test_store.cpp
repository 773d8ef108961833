// SPDX-License-Identifier: BSD-3-Clause
// The SQLite store (io/sqlite_store.hpp): a store reopened after any number of steps holds exactly
// the in-memory state (the "regionmem.session/2" documents are compared, byte for byte), and the
// reopened map goes on deciding like one that never stopped; a failed write (SQLite's page limit:
// a full disk) leaves memory and disk at the previous step, or with several steps per
// transaction at the last committed batch when SQLite rolls the transaction back; a COMMIT that
// fails (a file size limit) leaves both at the last committed batch; export / import to and from
// the JSON session format both ways; the node bodies of the shipped node types are exact; clear
// errors for a second opener (another process), a corrupted or truncated file, an older schema,
// a read-only directory; and the kill test: a child process drives a replay writing the store
// (every step a transaction, or 8 steps per transaction) and is killed with SIGKILL at seeded
// random points, each reopened store passes PRAGMA integrity_check and equals an independently
// computed in-memory replay at the last durable point the child reported or the next one
// (committed, killed before reporting it).
#include <catch2/catch.hpp>

#include <fcntl.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "regionmem/core/random.hpp"
#include "support/ellipse_run.hpp"
#include "regionmem/io/sqlite_store.hpp"
#include "regionmem/predict/baselines.hpp"

using namespace regionmem;
namespace fs = std::filesystem;

namespace {

using Id = std::int64_t;
using Memory = RegionMemory<PoseNode2d, predict::CentroidRegionPredictor, memory::RegionPolicy>;
using Store = io::SqliteStore<Memory>;
using Stored = io::StoredRegionMemory<Memory>;
constexpr int lap = regionmem_test::ellipse_lap;
using regionmem_test::descriptor_of;
using regionmem_test::mix;
using regionmem_test::node_at;

RegionMemoryParams params() {
  RegionMemoryParams p;
  p.clustering.desired_cardinality = 12;
  p.clustering.mode = clustering::ClusteringMode::dynamic_regions;
  p.memory.capacity = 15;
  p.memory.stm_size = 5;
  p.ema_alpha = 0.6f;
  return p;
}

/// What the steps did (so that a test can check its run exercised what it is about).
struct Activity {
  std::size_t region_moves = 0, memory_moves = 0, refits = 0, pose_updates = 0;
};

/// The store at `path` (io::open_store).
Stored open_map(const std::string& path, RegionMemoryParams p = {}) { return io::open_store<Memory>(path, p); }

/// Host step i through the facade (a RegionMemory, or one kept in a store): a refit of the predictor at step 40 and every 25 steps (on the
/// clustered nodes), the keyframe, a loop closure one lap back with probability 1/4, a pose
/// correction of an older node every 37 steps, a seeded hypothesis, decide. Throws what decide()
/// throws (the store's commit).
template <class M>
void host_step(M& rm, std::uint64_t seed, int i, Activity* act = nullptr) {
  Activity ignored;
  Activity& a = act ? *act : ignored;
  const auto k = static_cast<std::uint64_t>(i);
  if (i == 40 || (i > 40 && i % 25 == 15)) {
    predict::TrainingSet t;
    for (std::size_t x = 0; x < rm.graph().size(); ++x) {
      const Id v = rm.graph().id_at(static_cast<MapGraph<PoseNode2d>::index_type>(x));
      t.add(descriptor_of(rm.graph().node(v)), rm.region_of(v));
    }
    rm.predictor().fit(t);
    ++a.refits;
  }
  const PoseNode2d n = node_at(seed, i);
  const auto kf = rm.add_keyframe(n, descriptor_of(n));
  const bool loop = i >= lap && mix(seed, 4 * k + 2) % 4 == 0;
  if (loop) (void)rm.add_loop_closure(n.id - lap, n.id);
  a.region_moves += kf.changes.moved.size();  // the keyframe's and the loop closure's
  if (i > 10 && i % 37 == 3) {
    const Id old = n.id - 7;
    const typename M::PoseUpdate u{old, rm.graph().position(old) + Eigen::Vector2d(0.25, -0.125), std::nullopt};
    rm.update_poses(std::span<const typename M::PoseUpdate>(&u, 1));
    ++a.pose_updates;
  }
  const auto wm = rm.candidates();
  const std::uint64_t h = mix(seed ^ 0x5bd1e995u, k);
  std::optional<Id> hyp;
  if (h % 3 == 0 && !wm.empty()) hyp = wm[static_cast<std::size_t>((h >> 8) % wm.size())];
  const auto d = rm.decide(hyp, loop && hyp);
  a.memory_moves += d.transferred.size() + d.retrieved.size();
}

std::string doc(const Memory& rm) { return io::region_memory_to_json(rm).dump(); }
std::string doc(const Stored& rm) { return doc(rm.region_memory()); }

/// A fresh temporary folder for one test (removed by the destructor).
struct TempDir {
  fs::path dir;
  explicit TempDir(const std::string& name)
      : dir(fs::temp_directory_path() / ("regionmem-store-" + std::to_string(::getpid()) + "-" + name)) {
    fs::remove_all(dir);
    fs::create_directories(dir);
  }
  ~TempDir() {
    std::error_code ec;
    fs::permissions(dir, fs::perms::owner_all, ec);
    fs::remove_all(dir, ec);
  }
  [[nodiscard]] std::string file(const std::string& n) const { return (dir / n).string(); }
};

/// The in-memory reference: the same replay without a store.
struct Reference {
  Memory rm{params()};
  int next = 0;
  std::uint64_t seed;
  explicit Reference(std::uint64_t s) : seed(s) {}
  const Memory& at(int steps) {
    while (next < steps) host_step(rm, seed, next++);
    return rm;
  }
};

}  // namespace

TEST_CASE("change log: the facade reports each change once it is made, and nothing else", "[store][changes]") {
  Memory rm(params());
  ChangeLog<Id> log;
  rm.set_listener(&log);
  const std::uint64_t seed = 11;
  int i = 0;
  for (; i < lap + 5; ++i) {
    const PoseNode2d n = node_at(seed, i);
    (void)rm.add_keyframe(n, descriptor_of(n));
    (void)rm.decide(std::nullopt, false);
  }
  // Every keyframe: the node and its odometry link to the previous one; nothing else changed.
  REQUIRE(log.nodes.size() == static_cast<std::size_t>(i));
  REQUIRE(log.links.size() == static_cast<std::size_t>(i - 1));
  for (int k = 1; k < i; ++k) {
    CHECK(log.nodes[static_cast<std::size_t>(k)] == node_at(seed, k).id);
    CHECK((log.links[static_cast<std::size_t>(k - 1)].a == node_at(seed, k - 1).id &&
           log.links[static_cast<std::size_t>(k - 1)].b == node_at(seed, k).id &&
           log.links[static_cast<std::size_t>(k - 1)].kind == LinkKind::odometry));
  }
  CHECK((!log.predictor && !log.condition && !log.full && log.removed_nodes.empty() && log.removed_links.empty()));
  // A loop closure outside a keyframe: its link and the nodes the clusterer moved (each one a node
  // whose region now differs from before).
  log.clear();
  std::vector<RegionId> before;
  for (int k = 0; k < i; ++k) before.push_back(rm.region_of(node_at(seed, k).id));
  const Id a = node_at(seed, 2).id, b = node_at(seed, i - 1).id;
  REQUIRE(rm.add_loop_closure(a, b));
  REQUIRE(log.links.size() == 1);
  CHECK((log.links[0].a == a && log.links[0].b == b && log.links[0].kind == LinkKind::loop_closure));
  CHECK(log.nodes.empty());
  int moved = 0;
  for (int k = 0; k < i; ++k) {
    const Id v = node_at(seed, k).id;
    const bool reported = std::find(log.changed.begin(), log.changed.end(), v) != log.changed.end();
    if (rm.region_of(v) == before[static_cast<std::size_t>(k)]) continue;
    CHECK(reported);
    ++moved;
  }
  CHECK(moved > 0);  // the closure did join regions
  // Nothing for a refused call; a pose update names its nodes; the non-const predictor() marks it.
  log.clear();
  CHECK(!rm.add_loop_closure(a, b));  // already linked
  CHECK_THROWS_AS(rm.add_loop_closure(a, 987654), unknown_id);
  CHECK(log.empty());
  const Memory::PoseUpdate u{a, rm.graph().position(a) + Eigen::Vector2d(0.5, 0.0), std::nullopt};
  rm.update_poses(std::span<const Memory::PoseUpdate>(&u, 1));
  CHECK(log.changed == std::vector<Id>{a});
  CHECK(!log.predictor);
  (void)std::as_const(rm).predictor();
  CHECK(!log.predictor);
  (void)rm.predictor();
  CHECK(log.predictor);
  // Detached: nothing more is recorded.
  log.clear();
  rm.set_listener(nullptr);
  const PoseNode2d n = node_at(seed, i);
  (void)rm.add_keyframe(n, descriptor_of(n));
  (void)rm.decide(std::nullopt, false);
  CHECK(log.empty());
}

TEST_CASE("store: a change log naming a removed node or link rewrites the whole state", "[store][changes]") {
  // The store holds 100 steps; a commit of the 60-step state whose log names a removal must leave
  // exactly that state (an incremental write would leave the rows of the other 40 nodes behind).
  const bool node = GENERATE(true, false);
  INFO((node ? "a removed node" : "a removed link"));
  const TempDir tmp("removal");
  const std::string path = tmp.file("map.rmdb");
  const std::uint64_t seed = 8;
  auto store = std::make_unique<Store>(path);
  Store* raw = store.get();
  Stored rm{Memory(params()), std::move(store)};
  for (int i = 0; i < 100; ++i) host_step(rm, seed, i);
  Reference smaller(seed);
  smaller.at(60);
  ChangeLog<Id> log;
  if (node)
    log.removed_nodes.push_back(node_at(seed, 99).id);
  else
    log.removed_links.push_back({node_at(seed, 98).id, node_at(seed, 99).id});
  raw->commit(smaller.rm, log);
  (void)rm.detach_store();
  REQUIRE(doc(open_map(path)) == doc(smaller.rm));
}

TEST_CASE("store: a moved StoredRegionMemory keeps committing, and release() gives the map back", "[store]") {
  const TempDir tmp("move");
  const std::string path = tmp.file("map.rmdb");
  const std::uint64_t seed = 21;
  Stored first = open_map(path, params());
  for (int i = 0; i < 30; ++i) host_step(first, seed, i);
  Stored second(std::move(first));  // move construction
  for (int i = 30; i < 60; ++i) host_step(second, seed, i);
  Stored third{Memory(params())};
  third = std::move(second);  // move assignment
  REQUIRE(third.has_store());
  for (int i = 60; i < 90; ++i) host_step(third, seed, i);
  const std::string state = doc(third);
  Memory plain = std::move(third).release();  // the store is closed, the map stays
  CHECK(plain.listener() == nullptr);
  CHECK(doc(plain) == state);
  REQUIRE(doc(open_map(path)) == doc(Reference(seed).at(90)));  // every step was committed
  REQUIRE(state == doc(Reference(seed).at(90)));
}

TEST_CASE("store: reopened after any step it is the in-memory state, and goes on deciding the same", "[store]") {
  const TempDir tmp("reopen");
  const std::string path = tmp.file("map.rmdb");
  const std::uint64_t seed = 20261216;
  Reference ref(seed);
  std::optional<Stored> rm(open_map(path, params()));
  REQUIRE(rm->has_store());
  CHECK(doc(*rm) == doc(ref.at(0)));
  // Close and reopen at irregular points; in between the store only gets incremental commits.
  int i = 0;
  Activity act;
  for (const int stop : {1, 2, 7, 40, 41, 66, 80, 81, 115, 160, 203, 260}) {
    while (i < stop) host_step(*rm, seed, i++, &act);
    const std::string before = doc(*rm);
    REQUIRE(before == doc(ref.at(i)));  // the store attached changes nothing in the decisions
    rm.reset();                         // closes the store
    rm.emplace(open_map(path));             // params, predictor and all from the store
    INFO("after step " << i);
    REQUIRE(doc(*rm) == before);
    REQUIRE(rm->has_store());
  }
  REQUIRE(rm->previous_keyframe() == std::optional<Id>(node_at(seed, i - 1).id));  // the chain goes on
  // start_session() stored by sync(): the reopened map starts a new chain, as the reference does.
  rm->start_session();
  rm->sync();
  rm.reset();
  rm.emplace(open_map(path));
  CHECK(!rm->previous_keyframe());
  ref.at(i);
  ref.rm.start_session();
  host_step(*rm, seed, i);
  host_step(ref.rm, seed, i);
  ++i, ++ref.next;
  const Id newest = node_at(seed, i - 1).id;
  CHECK(rm->graph().degree(newest) == ref.rm.graph().degree(newest));
  CHECK(!rm->graph().linked(newest - 1, newest));  // no odometry link to the previous chain
  REQUIRE(doc(*rm) == doc(ref.rm));
  // The WM <-> LTM moves, region moves, refits and pose updates did happen in the run.
  CHECK(act.memory_moves > 0);
  CHECK(act.region_moves > 0);
  CHECK(act.refits > 3);
  CHECK(act.pose_updates > 3);
}

TEST_CASE("store: a failed write leaves memory and disk at the previous step (batched: or the last committed batch)",
          "[store][reliability]") {
  // REGIONMEM_STORE_FULL_DIR: a small file system (e.g. a 256 KiB tmpfs) to fill for real
  // (docs/reliability.md); by default SQLite's page limit stands in for it.
  // Each step in a transaction of its own, and 4 steps per transaction (the failed step's
  // savepoint is rolled back, the open batch stays at the previous step).
  const std::size_t batch = GENERATE(1u, 4u);
  INFO("steps per transaction: " << batch);
  const char* full_dir = std::getenv("REGIONMEM_STORE_FULL_DIR");
  const TempDir tmp("full");
  const std::string path = full_dir ? (fs::path(full_dir) / "map.rmdb").string() : tmp.file("map.rmdb");
  if (full_dir) fs::remove(path), fs::remove(path + "-wal"), fs::remove(path + "-shm");
  const std::uint64_t seed = 77;
  io::StoreOptions opt;
  opt.steps_per_transaction = batch;
  auto store = std::make_unique<Store>(path, opt);
  Store* raw = store.get();
  Stored rm{Memory(params()), std::move(store)};
  int i = 0;
  while (i < (full_dir ? 10 : 102)) host_step(rm, seed, i++);  // with batches of 4: 2 steps open
  // SQLite's page limit at the current size: the first step that needs a new page fails with
  // SQLITE_FULL, exactly as a full disk would.
  if (!full_dir) {
    const auto pages = raw->page_count();
    REQUIRE(raw->set_max_page_count(pages) == pages);
  }
  // Each step in its own transaction: a refused step leaves memory and disk at the previous
  // step. In a batch: SQLite either undoes the step's statement (the savepoint: the previous
  // step, the batch stays open) or rolls the whole transaction back, as it may on SQLITE_FULL;
  // then memory and disk are at the last committed batch and the message says so.
  int failures = 0, failed_step = -1, back_at = -1;
  std::string at_failure;
  for (int tries = 0; tries < 100000 && failures < 3; ++tries) {
    const std::string before = doc(rm);
    try {
      host_step(rm, seed, i);
      ++i;
    } catch (const io_error& e) {
      CHECK_THAT(e.what(), Catch::Contains("full") && Catch::Contains(path));
      if (failures == 0) WARN("step " << i << " refused: " << e.what());
      CHECK(!rm.pending());
      REQUIRE(rm.has_store());
      const int now = static_cast<int>(rm.graph().size());
      if (batch == 1) REQUIRE(now == i);
      REQUIRE(now <= i);
      REQUIRE(now > i - static_cast<int>(batch));  // at most the open batch is lost
      if (now < i) REQUIRE_THAT(e.what(), Catch::Contains("rolled back"));
      REQUIRE(doc(rm) == (now == i ? before : doc(Reference(seed).at(now))));
      if (failures++ == 0) failed_step = i;
      REQUIRE(i == failed_step);  // the same step is refused each time
      back_at = now, at_failure = doc(rm);
      i = now;  // the host replays the steps that were lost
    }
  }
  REQUIRE(failures == 3);
  (void)rm.detach_store();  // closing commits an open batch
  const Stored reopened = open_map(path);
  REQUIRE(doc(reopened) == at_failure);  // disk where memory is
  REQUIRE(doc(reopened) == doc(Reference(seed).at(back_at)));
}

TEST_CASE("store: a batch whose COMMIT fails leaves memory and disk at the last committed batch",
          "[store][reliability]") {
  // The file size limit (RLIMIT_FSIZE, in a child) stops the WAL from growing: with 8 steps per
  // transaction the steps' own writes stay in SQLite's cache and the first write to the file is
  // the batch's COMMIT, which fails; the batch is rolled back and the map rebuilt from the store.
  const TempDir tmp("commitfail");
  const std::string path = tmp.file("map.rmdb");
  const std::uint64_t seed = 31;
  constexpr int committed = 64;  // 8 batches of 8
  const pid_t child = ::fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    // Exit codes: 0 as expected; 10 + k: check k failed; 3: an unexpected exception.
    try {
      std::signal(SIGXFSZ, SIG_IGN);  // a write past the limit then fails with EFBIG
      io::StoreOptions opt;
      opt.sync_every_step = false;
      opt.steps_per_transaction = 8;
      auto store = std::make_unique<Store>(path, opt);
      Store* raw = store.get();
      Stored rm{Memory(params()), std::move(store)};
      int i = 0;
      while (i < committed) host_step(rm, seed, i++);
      if (raw->open_batch_steps() != 0) ::_exit(10);
      const auto size = std::max(fs::file_size(path), fs::file_size(path + "-wal"));
      const rlimit lim{static_cast<rlim_t>(size), static_cast<rlim_t>(size)};
      if (::setrlimit(RLIMIT_FSIZE, &lim) != 0) ::_exit(11);
      for (; i < committed + 8; ++i) {
        try {
          host_step(rm, seed, i);
        } catch (const io_error& e) {
          const std::string m = e.what();
          if (i != committed + 7) ::_exit(12);  // the batch's last step, whose COMMIT writes
          if (m.find("rolled back") == std::string::npos || m.find(path) == std::string::npos) ::_exit(13);
          if (!rm.has_store() || rm.pending() || raw->open_batch_steps() != 0) ::_exit(14);
          if (doc(rm) != doc(Reference(seed).at(committed))) ::_exit(15);  // memory at the last batch
          ::_exit(0);
        }
      }
      ::_exit(16);  // nothing failed
    } catch (...) {
      ::_exit(3);
    }
  }
  int status = 0;
  REQUIRE(::waitpid(child, &status, 0) == child);
  REQUIRE(WIFEXITED(status));
  REQUIRE(WEXITSTATUS(status) == 0);
  const Stored reopened = open_map(path);
  REQUIRE(doc(reopened) == doc(Reference(seed).at(committed)));  // disk at the last batch too
}

TEST_CASE("store: node bodies are exact for the shipped node types, and a wrong length is refused", "[store][io]") {
  using Pose3 = PoseNode<Eigen::Vector3d, Eigen::VectorXf>;
  Pose3 a;
  a.id = -42;
  a.position = Eigen::Vector3d(1.0 / 3.0, -0.0, 1e300);
  a.heading = -3.125;
  a.stamp = 1.7e9 + 0.123456789;
  a.descriptor = Eigen::VectorXf::LinSpaced(7, -1.0f, 2.0f);
  std::string b;
  io::sqlite::NodeCodec<Pose3>::encode(a, b);
  CHECK(b.size() == 3 * 8 + 2 * 8 + 7 * 4);
  Pose3 back;
  io::sqlite::NodeCodec<Pose3>::decode(b, -42, back);
  CHECK(back.id == -42);
  CHECK(back.position == a.position);
  CHECK(std::signbit(back.position.y()));
  CHECK(back.heading == a.heading);
  CHECK(back.stamp == a.stamp);
  CHECK(back.descriptor == a.descriptor);
  CHECK_THROWS_AS(io::sqlite::NodeCodec<Pose3>::decode(b.substr(0, 30), 1, back), format_error);
  {  // an empty descriptor
    Pose3 e = a, e_back;
    e.descriptor.resize(0);
    std::string eb;
    io::sqlite::NodeCodec<Pose3>::encode(e, eb);
    CHECK(eb.size() == 40);
    e_back.descriptor = Eigen::VectorXf::Ones(3);
    io::sqlite::NodeCodec<Pose3>::decode(eb, -42, e_back);
    CHECK((e_back.descriptor.size() == 0 && e_back.position == a.position));
  }
  CHECK_THROWS_AS(io::sqlite::NodeCodec<Pose3>::decode(b.substr(0, b.size() - 1), 1, back), format_error);
  using Point = PointNode<Eigen::Vector3f, int>;
  Point p;
  p.id = 7;
  p.position = Eigen::Vector3f(0.1f, -2.5f, 3e30f);
  io::sqlite::NodeCodec<Point>::encode(p, b);
  CHECK(b.size() == 12);
  Point q;
  io::sqlite::NodeCodec<Point>::decode(b, 7, q);
  CHECK((q.id == 7 && q.position == p.position));
  CHECK_THROWS_AS(io::sqlite::NodeCodec<Point>::decode(b + "x", 7, q), format_error);
  const PoseNode2d n = node_at(1, 5);
  io::sqlite::NodeCodec<PoseNode2d>::encode(n, b);
  CHECK(b.size() == 32);
  PoseNode2d m;
  io::sqlite::NodeCodec<PoseNode2d>::decode(b, n.id, m);
  CHECK((m.id == n.id && m.position == n.position && m.heading == n.heading && m.stamp == n.stamp));
  CHECK_THROWS_AS(io::sqlite::NodeCodec<PoseNode2d>::decode(b + "x", n.id, m), format_error);
  // The layouts differ, so a store of one node type refuses to open as another.
  CHECK(io::sqlite::NodeCodec<Pose3>::layout() != io::sqlite::NodeCodec<PoseNode3d>::layout());
  CHECK(io::sqlite::NodeCodec<PoseNode2d>::layout() != io::sqlite::NodeCodec<PoseNode3d>::layout());
}

TEST_CASE("store: a store of the older schema regionmem.store/1 is refused with a clear error", "[store][io]") {
  const TempDir tmp("schema1");
  const std::string path = tmp.file("map.rmdb");
  {
    Stored rm = open_map(path, params());
    for (int i = 0; i < 5; ++i) host_step(rm, 2, i);
  }
  {  // the meta row rewritten as a /1 store's, with a valid checksum
    sqlite3* db = nullptr;
    REQUIRE(sqlite3_open(path.c_str(), &db) == SQLITE_OK);
    sqlite3_stmt* q = nullptr;
    REQUIRE(sqlite3_prepare_v2(db, "SELECT value FROM meta WHERE key='store'", -1, &q, nullptr) == SQLITE_OK);
    REQUIRE(sqlite3_step(q) == SQLITE_ROW);
    std::string value(reinterpret_cast<const char*>(sqlite3_column_text(q, 0)));
    sqlite3_finalize(q);
    const auto at = value.find("regionmem.store/2");
    REQUIRE(at != std::string::npos);
    value.replace(at, 17, "regionmem.store/1");
    io::sqlite::Fnv32 h;
    h.add("store", 5);
    h.add(value.data(), value.size());
    REQUIRE(sqlite3_prepare_v2(db, "UPDATE meta SET value=?1, crc=?2 WHERE key='store'", -1, &q, nullptr) == SQLITE_OK);
    sqlite3_bind_text(q, 1, value.c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_bind_int64(q, 2, h.value());
    REQUIRE(sqlite3_step(q) == SQLITE_DONE);
    sqlite3_finalize(q);
    sqlite3_close(db);
  }
  REQUIRE_THROWS_WITH(open_map(path), Catch::Contains("regionmem.store/1") && Catch::Contains("older regionmem") &&
                                              Catch::Contains(path));
}

TEST_CASE("store: export to and import from the JSON session document, both ways", "[store][io]") {
  const TempDir tmp("export");
  const std::uint64_t seed = 5;
  std::string expected;
  {
    Stored rm = open_map(tmp.file("a.rmdb"), params());
    for (int i = 0; i < 130; ++i) host_step(rm, seed, i);
    expected = doc(rm);
  }
  // store -> JSON: the file is the session document of the state (it loads with Memory::load).
  io::export_store_json<Memory>(tmp.file("a.rmdb"), tmp.file("a.json"));
  REQUIRE(doc(Memory::load(tmp.file("a.json"))) == expected);
  // JSON -> store: a file written by save() without any store, imported, opens as that state.
  {
    Reference ref(seed);
    ref.at(130);
    ref.rm.save(tmp.file("b.json"));
  }
  io::import_store_json<Memory>(tmp.file("b.json"), tmp.file("b.rmdb"));
  {
    Stored b = open_map(tmp.file("b.rmdb"));
    REQUIRE(doc(b) == expected);
    for (int i = 130; i < 170; ++i) host_step(b, seed, i);  // and goes on incrementally
  }
  REQUIRE(doc(open_map(tmp.file("b.rmdb"))) == doc(Reference(seed).at(170)));
  // Round trip: export of the imported store gives the saved document byte for byte.
  io::export_store_json<Memory>(tmp.file("a.rmdb"), tmp.file("c.json"));
  std::ifstream ia(tmp.file("a.json")), ic(tmp.file("c.json"));
  std::stringstream sa, sc;
  sa << ia.rdbuf();
  sc << ic.rdbuf();
  REQUIRE(sa.str() == sc.str());
  CHECK_THROWS_WITH(io::import_store_json<Memory>(tmp.file("b.json"), tmp.file("b.rmdb")),
                    Catch::Contains("already holds a store"));
  CHECK_THROWS_WITH(io::export_store_json<Memory>(tmp.file("none.rmdb"), tmp.file("x.json")),
                    Catch::Contains("no such file"));
  // Attaching a store as "already equal" to a map whose state it does not hold is refused.
  Stored other{Memory(params())};
  for (int i = 0; i < 20; ++i) host_step(other, seed, i);
  CHECK_THROWS_WITH(other.attach_store(std::make_unique<Store>(tmp.file("a.rmdb")), io::StoreSync::already_equal),
                    Catch::Contains("not this map's state"));
  CHECK(!other.has_store());
}

TEST_CASE("store: a second opener, in this process or another, gets a clear error", "[store][reliability]") {
  const TempDir tmp("lock");
  const std::string path = tmp.file("map.rmdb");
  Stored rm = open_map(path, params());
  for (int i = 0; i < 50; ++i) host_step(rm, 9, i);
  REQUIRE_THROWS_AS(open_map(path), io_error);
  REQUIRE_THROWS_WITH(open_map(path), Catch::Contains("in use") && Catch::Contains(path));
  // Another process: exit code 0 = refused with the "in use" error, 1 = opened, 2 = other error.
  const pid_t child = ::fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    int code = 1;
    try {
      (void)open_map(path);
    } catch (const io_error& e) {
      code = std::string(e.what()).find("in use") != std::string::npos ? 0 : 2;
    } catch (...) {
      code = 2;
    }
    ::_exit(code);
  }
  int status = 0;
  REQUIRE(::waitpid(child, &status, 0) == child);
  REQUIRE(WIFEXITED(status));
  REQUIRE(WEXITSTATUS(status) == 0);
  // The first opener was not disturbed: it goes on and its store reopens as its state.
  for (int i = 50; i < 70; ++i) host_step(rm, 9, i);
  const std::string state = doc(rm);
  (void)rm.detach_store();
  REQUIRE(doc(open_map(path)) == state);
}

TEST_CASE("store: corrupted, truncated and foreign files are refused, never read as a wrong state", "[store][hostile]") {
  const TempDir tmp("corrupt");
  const std::string path = tmp.file("map.rmdb");
  std::string state;
  {
    Stored rm = open_map(path, params());
    for (int i = 0; i < 200; ++i) host_step(rm, 3, i);
    state = doc(rm);
  }
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    bytes = ss.str();
  }
  REQUIRE(bytes.size() > 8192);
  auto write = [&](const std::string& name, const std::string& b) {
    std::ofstream(tmp.file(name), std::ios::binary) << b;
    return tmp.file(name);
  };
  // Not a database.
  REQUIRE_THROWS_WITH(open_map(write("text.rmdb", "{\"schema\": \"regionmem.session/1\"}\n" + std::string(5000, 'x'))),
                      Catch::Contains("not a regionmem store"));
  // Truncated: at several lengths.
  for (const double keep : {0.3, 0.5, 0.75, 0.95}) {
    const auto n = static_cast<std::size_t>(keep * static_cast<double>(bytes.size())) / 4096 * 4096;
    INFO("truncated to " << n << " of " << bytes.size() << " bytes");
    REQUIRE_THROWS_AS(open_map(write("cut.rmdb", bytes.substr(0, n))), format_error);
  }
  // Bit flips at seeded offsets past SQLite's header: each either is refused or lands in bytes
  // that carry no state (the store then opens as the exact state) — never a different state.
  std::mt19937_64 rng(20261216);
  int refused = 0, unchanged = 0;
  for (int k = 0; k < 40; ++k) {
    std::string b = bytes;
    const std::size_t at = 100 + rng() % (b.size() - 100);
    b[at] = static_cast<char>(b[at] ^ static_cast<char>(1 + rng() % 255));
    const std::string f = write("flip.rmdb", b);
    try {
      const Stored m = open_map(f);
      REQUIRE(doc(m) == state);
      ++unchanged;
    } catch (const error&) {
      ++refused;
    }
  }
  INFO(refused << " flips refused, " << unchanged << " harmless");
  REQUIRE(refused > 0);
  // A SQLite database that is not a store.
  {
    sqlite3* db = nullptr;
    REQUIRE(sqlite3_open(tmp.file("other.db").c_str(), &db) == SQLITE_OK);
    REQUIRE(sqlite3_exec(db, "CREATE TABLE t(x); INSERT INTO t VALUES (1);", nullptr, nullptr, nullptr) == SQLITE_OK);
    sqlite3_close(db);
  }
  REQUIRE_THROWS_WITH(open_map(tmp.file("other.db")), Catch::Contains("not a regionmem store"));
  // The original still opens.
  REQUIRE(doc(open_map(path)) == state);
}

TEST_CASE("store: observe() commits the condition statistics alone, and a reopened store has them exactly",
          "[store][predict]") {
  using Adaptive = RegionMemory<PoseNode2d, predict::DefaultRegionPredictor, memory::RegionPolicy>;
  const TempDir tmp("observe");
  const std::string path = tmp.file("map.rmdb");
  auto meta = [&](const char* key) {  // a meta row, read with the store closed
    sqlite3* db = nullptr;
    REQUIRE(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK);
    sqlite3_stmt* q = nullptr;
    REQUIRE(sqlite3_prepare_v2(db, "SELECT value FROM meta WHERE key = ?1", -1, &q, nullptr) == SQLITE_OK);
    sqlite3_bind_text(q, 1, key, -1, SQLITE_STATIC);
    REQUIRE(sqlite3_step(q) == SQLITE_ROW);
    nlohmann::json j = nlohmann::json::parse(reinterpret_cast<const char*>(sqlite3_column_text(q, 0)));
    sqlite3_finalize(q);
    sqlite3_close(db);
    return j;
  };
  std::string state;
  {
    auto rm = io::open_store<Adaptive>(path, params());
    const auto& model = std::as_const(rm).predictor();  // reading through predictor() would mark it changed
    rm.observe(descriptor_of(node_at(3, 0)));           // not fitted yet: nothing to adapt, a no-op
    CHECK(model.condition().count == 0);
    predict::TrainingSet t;
    for (int i = 0; i < 30; ++i) {
      const PoseNode2d n = node_at(3, i);
      (void)rm.add_keyframe(n, descriptor_of(n));
      (void)rm.decide(std::nullopt, false);
      t.add(descriptor_of(n), rm.region_of(n.id));
    }
    rm.predictor().fit(t);
    rm.sync();  // the fitted model is written once
    CHECK_THROWS_AS(rm.observe(std::vector<float>{1.0f, 2.0f}), dimension_mismatch);
    CHECK(model.condition().count == 0);
    for (int i = 30; i < 45; ++i) {
      const PoseNode2d n = node_at(3, i);
      std::vector<float> night = descriptor_of(n);
      for (float& x : night) x = 2.0f * x + 0.5f;  // another condition
      rm.observe(night);
      (void)rm.add_keyframe(n, night);
      (void)rm.decide(std::nullopt, false);
    }
    REQUIRE(model.condition().count == 15);
    state = io::region_memory_to_json(rm.region_memory()).dump();
  }
  CHECK(meta("predictor")["condition"]["count"] == 0);  // not rewritten by the observations
  CHECK(meta("condition")["count"] == 15);
  const auto back = io::open_store<Adaptive>(path, params());
  CHECK(back.predictor().condition().count == 15);
  CHECK(io::region_memory_to_json(back.region_memory()).dump() == state);
}

TEST_CASE("store: a read-only directory is a clear error", "[store][hostile]") {
  const TempDir tmp("readonly");
  const fs::path ro = tmp.dir / "ro";
  fs::create_directories(ro);
  fs::permissions(ro, fs::perms::owner_read | fs::perms::owner_exec | fs::perms::group_read |
                          fs::perms::group_exec | fs::perms::others_read | fs::perms::others_exec);
  const std::string path = (ro / "map.rmdb").string();
  auto refused = [&] {
    try {
      (void)open_map(path, params());
    } catch (const std::exception& e) {
      const std::string m = e.what();
      return m.find("cannot open or create") != std::string::npos && m.find("map.rmdb") != std::string::npos;
    }
    return false;
  };
  if (::geteuid() != 0) {
    CHECK(refused());
    return;
  }
  // Permission bits do not bind root (CI runs as root): the attempt runs in a child that gave up
  // root for the unprivileged user nobody (65534), for whom the 0555 directory is read-only.
  const pid_t child = ::fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    if (::setgid(65534) != 0 || ::setuid(65534) != 0) ::_exit(3);
    ::_exit(refused() ? 0 : 1);
  }
  int status = 0;
  REQUIRE(::waitpid(child, &status, 0) == child);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 0);  // 1: not refused with a clear message; 3: could not drop root
  CHECK(!fs::exists(path));
}

TEST_CASE("store: killed with SIGKILL at random points, it reopens as a committed step, never a mix",
          "[store][reliability][crash]") {
  // 30 kills here; the benchmark run sets REGIONMEM_STORE_KILLS (docs/reliability.md).
  const int kills = [] {
    const char* e = std::getenv("REGIONMEM_STORE_KILLS");
    return e ? std::atoi(e) : 30;
  }();
  REQUIRE(kills > 0);
  const TempDir tmp("crash");
  const std::string path = tmp.file("map.rmdb"), side = tmp.file("committed.txt");
  const std::uint64_t seed = 424242;
  constexpr int last_step = 20000;
  std::mt19937_64 rng(20261216);  // the kill points
  Reference ref(seed);
  const auto lines_in = [](const std::string& f) {  // the side file's complete lines
    std::ifstream in(f);
    std::size_t n = 0;
    for (std::string l; std::getline(in, l);) n += !l.empty();
    return n;
  };
  int restored = 0, at_reported = 0, one_after = 0, done = 0, batched_kills = 0;
  for (int k = 0; k < kills; ++k) {
    // Odd kills: the child batches 8 steps per transaction (its durable points are every 8th
    // step after its open); even kills: every step is a transaction.
    io::StoreOptions opt;
    opt.sync_every_step = false;  // synchronous=NORMAL: the mode whose promise is "survives a kill"
    opt.steps_per_transaction = k % 2 == 1 ? 8 : 1;
    const int batch = static_cast<int>(opt.steps_per_transaction);
    batched_kills += batch > 1;
    const std::size_t lines_before = lines_in(side);
    const pid_t child = ::fork();
    REQUIRE(child >= 0);
    if (child == 0) {
      // The child opens (restores) the store and goes on with the replay (one commit per step).
      // After each durable commit (every `batch` steps after the open) it appends the step count
      // to the side file, so the store may be one transaction ahead of it.
      int code = 0;
      try {
        Stored rm = io::open_store<Memory>(path, params(), {}, {}, opt);
        const int fd = ::open(side.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
        if (fd < 0) ::_exit(4);
        const int opened_at = static_cast<int>(rm.graph().size());
        auto report = [&](int steps) {  // the state it opened is durable too; with its batch size
          const std::string line = std::to_string(steps) + " " + std::to_string(batch) + "\n";
          if (::write(fd, line.data(), line.size()) != static_cast<::ssize_t>(line.size())) ::_exit(5);
        };
        report(opened_at);
        for (int i = opened_at; i < last_step; ++i) {
          host_step(rm, seed, i);
          if ((i + 1 - opened_at) % batch == 0) report(i + 1);
        }
      } catch (...) {
        code = 3;
      }
      ::_exit(code);
    }
    // Four kills in five wait until the child has made a durable commit of this round (its open
    // report plus one more line in the side file), then a random time: on a loaded machine (an
    // ASan build next to other builds) a child can take longer than the whole random window to
    // open, and a run of kills during the open would test nothing else. Every fifth kill keeps the
    // plain random time, so kills during the open and the first commit stay covered.
    int status = 0;
    bool reaped = false;  // the child ended by itself while the parent waited
    if (k % 5 != 4) {
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
      while (lines_in(side) < lines_before + 2 && std::chrono::steady_clock::now() < deadline) {
        const pid_t w = ::waitpid(child, &status, WNOHANG);
        REQUIRE(w >= 0);
        if (w == child) {
          reaped = true;
          break;
        }
        std::this_thread::sleep_for(std::chrono::microseconds(200));
      }
    }
    if (!reaped) {
      std::this_thread::sleep_for(std::chrono::microseconds(1000 + rng() % 30000));
      ::kill(child, SIGKILL);
      REQUIRE(::waitpid(child, &status, 0) == child);
    }
    if (!WIFSIGNALED(status)) {
      INFO("child exit status " << status);
      REQUIRE((WIFEXITED(status) && WEXITSTATUS(status) == 0));  // finished the replay
    }
    int reported = 0, reporter_batch = 1;  // the last durable point reported, by a child batching this many
    {
      std::ifstream in(side);
      for (std::string l; std::getline(in, l);)
        if (!l.empty()) std::istringstream(l) >> reported >> reporter_batch;
    }
    Store store(path, opt);
    REQUIRE(store.integrity_check() == "ok");
    if (store.fresh()) {  // killed before the first commit
      REQUIRE(reported == 0);
      REQUIRE(restored == 0);
      ++at_reported;
      continue;
    }
    const Memory back = store.restore();
    const int n = static_cast<int>(back.graph().size());
    INFO("kill " << k << ": store at step " << n << ", child reported " << reported << " (" << reporter_batch
                  << " steps per transaction)");
    REQUIRE(n >= restored);  // nothing committed is ever lost
    // The last reported durable point, or the next one (committed, killed before reporting it);
    // a child that finished committed its last batch when it closed the store.
    REQUIRE((n == reported || n == reported + reporter_batch || n == last_step));
    REQUIRE(doc(back) == doc(ref.at(n)));  // exactly that step's state, never a mix
    (n == reported ? at_reported : one_after) += 1;
    restored = n;
    if (n >= last_step) ++done;
  }
  INFO(at_reported << " kills at the reported step, " << one_after << " one after; reached step " << restored);
  CHECK(restored > kills);  // the replay did advance across the kills
  WARN("kill test: " << kills << " kills (" << batched_kills << " with 8 steps per transaction), " << at_reported
                     << " at the reported step, " << one_after << " one transaction ahead, reached step "
                     << restored);
}

TEST_CASE("store: removals, a merge and weights are committed, and a reopened store decides the same", "[store]") {
  const TempDir tmp("removal");
  const std::string path = tmp.file("map.rmdb");
  const std::uint64_t seed = 20261222;
  Reference ref(seed);
  std::optional<Stored> rm(open_map(path, params()));
  int i = 0;
  while (i < 2 * lap + 5) host_step(*rm, seed, i++);
  ref.at(i);
  // A loop closure taken back, an old node culled, the newest keyframe rehearsed into the one
  // before, an LTM node's weight: the same calls on the stored map and on the plain one.
  std::optional<std::pair<Id, Id>> closure;
  for (const auto& l : ref.rm.graph().links())
    if (l.kind == LinkKind::loop_closure) closure = std::pair{l.a, l.b};
  REQUIRE(closure);
  const Id culled = node_at(seed, 3).id;
  const Id newest = node_at(seed, i - 1).id, before_newest = node_at(seed, i - 2).id;
  auto same = [&](auto&& call) {
    const auto a = call(*rm);
    const auto b = call(ref.rm);
    CHECK(a.removed_links.size() == b.removed_links.size());
    CHECK(a.changes == b.changes);
  };
  same([&](auto& m) { return m.remove_link(closure->first, closure->second); });
  same([&](auto& m) { return m.remove_node(culled); });
  same([&](auto& m) { return m.merge_nodes(newest, before_newest); });
  const auto ltm = ref.rm.memory().state().snapshot().nodes.front().id;
  rm->set_weight(ltm, 3);
  ref.rm.set_weight(ltm, 3);
  rm->add_weight(before_newest, 2);
  ref.rm.add_weight(before_newest, 2);
  REQUIRE(doc(*rm) == doc(ref.rm));
  rm.reset();
  rm.emplace(open_map(path));
  REQUIRE(doc(*rm) == doc(ref.rm));
  CHECK_FALSE(rm->graph().contains(culled));
  CHECK(rm->region_memory().memory().weight_of(ltm) == 3);
  // Both go on deciding the same.
  for (int k = 0; k < 5; ++k, ++i) {
    const PoseNode2d n = node_at(seed, i);
    (void)rm->add_keyframe(n, descriptor_of(n));
    (void)ref.rm.add_keyframe(n, descriptor_of(n));
    CHECK(rm->decide(std::nullopt, false) == ref.rm.decide(std::nullopt, false));
  }
  REQUIRE(doc(*rm) == doc(ref.rm));
}

TEST_CASE("store: a map with asynchronous loads is refused (the store keeps no pending loads)", "[store][hostile]") {
  const TempDir tmp("async");
  RegionMemoryParams p = params();
  p.memory.load_timeout = 1;
  try {
    (void)open_map(tmp.file("map.rmdb"), p);
    FAIL("an asynchronous map was stored");
  } catch (const invalid_argument& e) {
    CHECK(std::string(e.what()).find("asynchronous loads cannot be stored") != std::string::npos);
  }
  Memory rm(p);
  const auto n = node_at(1, 0);
  (void)rm.add_keyframe(n, descriptor_of(n));
  (void)rm.decide(std::nullopt, false);
  auto store = std::make_unique<Store>(tmp.file("other.rmdb"));
  CHECK_THROWS_AS(Stored(std::move(rm), std::move(store)), invalid_argument);
}

TEST_CASE("store: localize() commits its memory step, and a reopened store holds it", "[store]") {
  const TempDir tmp("localize");
  const std::string path = tmp.file("map.rmdb");
  std::vector<Id> wm_after;
  {
    Stored rm = open_map(path, params());
    for (int i = 0; i < 60; ++i) {
      const auto n = node_at(3, i);
      (void)rm.add_keyframe(n, descriptor_of(n));
      (void)rm.decide(std::nullopt, false);
    }
    const auto q = node_at(3, 5);
    const std::vector<Id> before = rm.region_memory().memory().candidates();
    REQUIRE_FALSE(before.empty());
    // The oldest candidate as the hypothesis fed back: its graph neighbours come back from LTM.
    const auto loc = rm.localize(descriptor_of(q), q.position, before.front());
    CHECK(rm.region_memory().graph().size() == 60);  // localization adds no node
    wm_after = rm.region_memory().memory().candidates();
    CHECK(loc.candidates == wm_after);
    CHECK(wm_after != before);  // the step moved nodes: the reopen below checks they were committed
  }
  const Stored back = open_map(path, params());
  CHECK(back.region_memory().memory().candidates() == wm_after);
}
