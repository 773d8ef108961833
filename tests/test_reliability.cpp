// SPDX-License-Identifier: BSD-3-Clause
// Reliability of the foundation: saves that survive SIGKILL and a full disk, hostile JSON numbers,
// and the strong guarantee of MapGraph's mutators under injected failures (allocation failure on
// the k-th allocation; a node type whose copy/move throws on the k-th call).
#include <catch2/catch.hpp>

#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <new>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "regionmem/io/json.hpp"

#include "test_reliability_alloc.hpp"

using namespace regionmem;
namespace fs = std::filesystem;

namespace {

// ---- a node whose copy / move constructor throws on the k-th call after arming ----
long copy_countdown = -1;
struct Bomb {
  Bomb() = default;
  Bomb(const Bomb&) { tick(); }
  Bomb(Bomb&&) { tick(); }  // deliberately not noexcept
  Bomb& operator=(const Bomb&) {
    tick();
    return *this;
  }
  Bomb& operator=(Bomb&&) {
    tick();
    return *this;
  }
  static void tick() {
    if (copy_countdown >= 0 && copy_countdown-- == 0) throw std::runtime_error("injected copy failure");
  }
};
struct BombNode {
  std::int64_t id = 0;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
  Bomb bomb;
};
static_assert(GraphNode<BombNode>);

/// Everything observable about a graph: nodes in order, links, and the id index.
template <class Node>
struct Snapshot {
  std::vector<std::int64_t> ids;
  std::vector<Eigen::Vector2d> positions;
  std::vector<typename MapGraph<Node>::Link> links;
  std::size_t link_count = 0;
  explicit Snapshot(const MapGraph<Node>& g) : links(g.links()), link_count(g.link_count()) {
    for (const auto& n : g.nodes()) {
      ids.push_back(static_cast<std::int64_t>(n.id));
      positions.push_back(n.position);
    }
  }
  void require_same(const MapGraph<Node>& g, std::int64_t absent_id) const {
    REQUIRE(Snapshot(g).ids == ids);
    REQUIRE(Snapshot(g).positions == positions);
    REQUIRE(g.links() == links);
    REQUIRE(g.link_count() == link_count);
    for (std::size_t i = 0; i < ids.size(); ++i) REQUIRE(g.index_of(ids[i]) == i);
    REQUIRE_FALSE(g.contains(absent_id));
  }
};

template <class Node>
MapGraph<Node> ring(int n) {
  MapGraph<Node> g;
  for (int i = 0; i < n; ++i) {
    Node x{};
    x.id = 100 + i;
    x.position = Eigen::Vector2d(i, 0.5 * i);
    g.add_node(x);
  }
  for (int i = 0; i + 1 < n; ++i) g.add_link(100 + i, 101 + i, LinkKind::odometry);
  return g;
}

/// Temporary files of saves of `path` present in its directory (io::write_file_atomic names them
/// `<path>.tmp-...`).
std::vector<std::string> temp_files_of(const std::string& path) {
  std::vector<std::string> out;
  const fs::path p(path);
  const std::string prefix = p.filename().string() + ".tmp";
  for (const auto& e : fs::directory_iterator(p.parent_path()))
    if (e.path().filename().string().rfind(prefix, 0) == 0) out.push_back(e.path().string());
  return out;
}

std::string temp_dir(const std::string& tag) {
  const fs::path p = fs::temp_directory_path() / ("regionmem-" + tag + "-" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}

/// A graph document of about `nodes` nodes whose content depends on `version`.
nlohmann::json document(int version, int nodes) {
  MapGraph<PoseNode2d> g;
  for (int i = 0; i < nodes; ++i) {
    PoseNode2d n;
    n.id = i;
    n.position = Eigen::Vector2d(version + 0.125 * i, -0.5 * i);
    n.heading = 0.001 * version;
    n.stamp = i;
    g.add_node(n);
    if (i > 0) g.add_link(i - 1, i, LinkKind::odometry);
  }
  return io::graph_to_json(g);
}

}  // namespace

TEST_CASE("killing a saving process never corrupts the saved file", "[reliability][save]") {
  const std::string dir = temp_dir("kill");
  const std::string path = dir + "/state.json";
  std::vector<nlohmann::json> docs;
  for (int v = 0; v < 4; ++v) docs.push_back(document(v, 2000 + 500 * v));  // 0.2-0.4 MB each
  io::write_json_file(path, docs[0]);
  std::mt19937 rng(20261214);
  std::uniform_int_distribution<int> delay_us(0, 30000);
  int rounds = 0, killed_mid_write = 0;
  // Go on until some kills have landed while the temporary file was open (the dangerous moment),
  // or the round budget is spent.
  while (rounds < 300 && (rounds < 40 || killed_mid_write < 5)) {
    ++rounds;
    const pid_t child = ::fork();
    REQUIRE(child >= 0);
    if (child == 0) {
      try {
        for (std::size_t i = 1;; ++i) io::write_json_file(path, docs[i % docs.size()]);
      } catch (...) {
        ::_exit(3);
      }
    }
    std::this_thread::sleep_for(std::chrono::microseconds(delay_us(rng)));
    REQUIRE(::kill(child, SIGKILL) == 0);
    int status = 0;
    REQUIRE(::waitpid(child, &status, 0) == child);
    REQUIRE(WIFSIGNALED(status));  // it was saving when killed, not failing
    REQUIRE(WTERMSIG(status) == SIGKILL);
    // A kill mid-write leaves the child's temporary file behind, as a crash would; later saves
    // must not be disturbed by it (stale files are kept until there are many).
    const auto stale = temp_files_of(path);
    if (!stale.empty()) ++killed_mid_write;
    if (stale.size() > 20)
      for (const auto& f : stale) fs::remove(f);
    const nlohmann::json back = io::read_json_file(path);
    bool one_of = false;
    for (const auto& d : docs) one_of = one_of || back == d;
    INFO("round " << rounds);
    REQUIRE(one_of);
    REQUIRE_NOTHROW(io::graph_from_json<PoseNode2d>(back));
  }
  INFO(rounds << " rounds, " << killed_mid_write << " kills while the temporary file existed");
  CHECK(killed_mid_write >= 1);
  fs::remove_all(dir);
}

TEST_CASE("two threads saving one path at once always leave one complete document", "[reliability][save]") {
  const std::string dir = temp_dir("race");
  const std::string path = dir + "/state.json";
  std::vector<std::string> texts;  // two documents per writer, 30-45 kB each
  for (int v = 0; v < 4; ++v) texts.push_back(document(v, 300 + 50 * v).dump(1) + "\n");
  io::write_file_atomic(path, texts[0]);
  auto is_one_of = [&](const std::string& t) { return std::find(texts.begin(), texts.end(), t) != texts.end(); };
  auto slurp = [](const std::string& f) {
    std::ifstream in(f, std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
  };
  std::atomic<int> writers_done{0};
  std::atomic<int> errors{0}, torn{0}, reads{0};
  auto writer = [&](int w) {
    try {
      for (int i = 0; i < 60; ++i) io::write_file_atomic(path, texts[static_cast<std::size_t>(2 * w + i % 2)]);
    } catch (const std::exception&) {
      ++errors;
    }
    ++writers_done;
  };
  std::thread a(writer, 0), b(writer, 1);
  std::thread reader([&] {  // reads while both write: never a torn or mixed file
    while (writers_done.load() < 2) {
      if (!is_one_of(slurp(path))) ++torn;
      ++reads;
    }
  });
  a.join();
  b.join();
  reader.join();
  INFO(reads.load() << " concurrent reads");
  REQUIRE(errors.load() == 0);
  REQUIRE(torn.load() == 0);
  REQUIRE(reads.load() > 0);
  REQUIRE(is_one_of(slurp(path)));
  REQUIRE(temp_files_of(path).empty());  // every temporary file was renamed or removed
  fs::remove_all(dir);
}

TEST_CASE("stale temporary files never break a later save and are left alone", "[reliability][save]") {
  const std::string dir = temp_dir("stale");
  const std::string path = dir + "/state.json";
  // What killed writers (this version with any pid and counter, or the older ".tmp" scheme)
  // may have left behind, plus a directory where a temporary file could be.
  const std::vector<std::string> stale{path + ".tmp", path + ".tmp-" + std::to_string(::getpid()) + "-0-0000000000000000",
                                       path + ".tmp-1-1-deadbeefdeadbeef"};
  for (const auto& f : stale) std::ofstream(f) << "{\"half\": [1, 2";
  fs::create_directory(path + ".tmp-" + std::to_string(::getpid()) + "-1-0000000000000000");
  for (int v = 0; v < 3; ++v) {
    const nlohmann::json d = document(v, 20);
    io::write_json_file(path, d);
    REQUIRE(io::read_json_file(path) == d);
  }
  for (const auto& f : stale) {
    std::ifstream in(f);
    std::string t;
    std::getline(in, t);
    REQUIRE(t == "{\"half\": [1, 2");  // another writer's file: never reused or clobbered
  }
  REQUIRE(temp_files_of(path).size() == stale.size() + 1);
  fs::remove_all(dir);
}

TEST_CASE("a failed save names the file and the reason and leaves the target as it was", "[reliability][save]") {
  const std::string dir = temp_dir("fail");
  REQUIRE_THROWS_AS(io::write_file_atomic(dir + "/no/such/dir/state.json", "{}"), io_error);
  REQUIRE_THROWS_WITH(io::write_file_atomic(dir + "/no/such/dir/state.json", "{}"),
                      Catch::Contains(dir + "/no/such/dir/state.json") && Catch::Contains("No such file or directory"));
  // The target is a non-empty directory: the rename fails, the directory and its content stay.
  const std::string target = dir + "/occupied";
  fs::create_directories(target + "/inside");
  REQUIRE_THROWS_WITH(io::write_file_atomic(target, "{}"), Catch::Contains("cannot rename") && Catch::Contains(target));
  REQUIRE(fs::is_directory(target + "/inside"));
  REQUIRE(temp_files_of(target).empty());
  fs::remove_all(dir);
}

TEST_CASE("a save whose allocations fail leaves the target intact and no temporary file", "[reliability][save]") {
  const std::string dir = temp_dir("alloc");
  const std::string path = dir + "/state.json";
  const std::string before = "{\"v\": 1}\n", after = document(2, 50).dump() + "\n";
  io::write_file_atomic(path, before);
  auto slurp = [&] {
    std::ifstream in(path, std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
  };
  long failures = 0;
  for (long k = 0;; ++k) {
    bool threw = false;
    {
      ArmAllocFailure arm(k);
      try {
        io::write_file_atomic(path, after);
      } catch (const std::bad_alloc&) {
        threw = true;
      }
    }
    if (!threw) break;
    ++failures;
    INFO("allocation " << k);
    REQUIRE(slurp() == before);
    REQUIRE(temp_files_of(path).empty());
  }
  REQUIRE(failures >= 2);
  REQUIRE(slurp() == after);
  REQUIRE(temp_files_of(path).empty());
  fs::remove_all(dir);
}

TEST_CASE("a save that hits a full disk leaves the previous file intact", "[reliability][save]") {
  const std::string dir = temp_dir("full");
  const std::string path = dir + "/state.json";
  const nlohmann::json before = document(1, 10);
  io::write_json_file(path, before);
  const pid_t child = ::fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    // The child's files may not exceed 4 KiB: writing the big document fails like a full disk.
    ::signal(SIGXFSZ, SIG_IGN);
    rlimit lim{4096, 4096};
    ::setrlimit(RLIMIT_FSIZE, &lim);
    try {
      io::write_json_file(path, document(2, 5000));
    } catch (const io_error&) {
      ::_exit(0);  // the expected failure
    } catch (...) {
      ::_exit(2);
    }
    ::_exit(1);  // no error reported
  }
  int status = 0;
  REQUIRE(::waitpid(child, &status, 0) == child);
  REQUIRE(WIFEXITED(status));
  REQUIRE(WEXITSTATUS(status) == 0);
  REQUIRE(io::read_json_file(path) == before);
  REQUIRE(temp_files_of(path).empty());  // the failed temporary file is removed
  fs::remove_all(dir);
}

TEST_CASE("JSON numbers beyond every number type are parse errors", "[reliability][json]") {
  REQUIRE_THROWS_AS(io::parse_json("[1e400]"), parse_error);
  REQUIRE_THROWS_AS(io::parse_json("{\"a\": 1,\n\"b\": -1e99999}"), parse_error);
  REQUIRE_THROWS_WITH(io::parse_json("{\"a\": 1,\n\"b\": -1e99999}", "f.json"), Catch::Contains("f.json:2"));
  // Integers beyond 64 bits fall back to doubles and must still be refused as ids.
  const std::string doc = R"({"schema":"regionmem.graph/1","dimension":2,"links":[],
    "nodes":[{"id":18446744073709551616,"position":[0,0],"heading":0,"stamp":0}]})";
  REQUIRE_THROWS_AS(io::graph_from_json<PoseNode2d>(io::parse_json(doc)), format_error);
}

TEST_CASE("MapGraph::add_node / add_link keep the graph unchanged when an allocation fails",
          "[reliability][graph]") {
  auto g = ring<PoseNode2d>(20);  // capacity 32 after growth: add 13 more to force a regrowth too
  int failures_seen = 0;
  for (int extra = 0; extra < 14; ++extra) {
    const Snapshot<PoseNode2d> before(g);
    PoseNode2d n;
    n.id = 500 + extra;
    n.position = Eigen::Vector2d(1, 2);
    for (long k = 0;; ++k) {
      bool threw = false;
      {
        ArmAllocFailure arm(k);
        try {
          g.add_node(n);
        } catch (const std::bad_alloc&) {
          threw = true;
        }
      }
      if (!threw) break;
      ++failures_seen;
      before.require_same(g, n.id);
    }
    REQUIRE(g.contains(n.id));
    const Snapshot<PoseNode2d> linked_before(g);
    for (long k = 0;; ++k) {
      bool threw = false, added = false;
      {
        ArmAllocFailure arm(k);
        try {
          added = g.add_link(n.id, 100 + extra, LinkKind::loop_closure);
        } catch (const std::bad_alloc&) {
          threw = true;
        }
      }
      if (!threw) {
        REQUIRE(added);
        break;
      }
      ++failures_seen;
      linked_before.require_same(g, -1);
    }
  }
  REQUIRE(failures_seen > 14);  // the injection did reach the mutators
}

TEST_CASE("MapGraph::add_node keeps the graph unchanged when the node's copy or move throws",
          "[reliability][graph]") {
  auto g = ring<BombNode>(15);  // the 17th node forces a regrowth (copies, since moves may throw)
  int failures_seen = 0;
  for (int extra = 0; extra < 4; ++extra) {
    const Snapshot<BombNode> before(g);
    BombNode n;
    n.id = 900 + extra;
    for (long k = 0;; ++k) {
      bool threw = false;
      copy_countdown = k;
      try {
        g.add_node(n);
      } catch (const std::runtime_error&) {
        threw = true;
      }
      copy_countdown = -1;
      if (!threw) break;
      ++failures_seen;
      before.require_same(g, n.id);
    }
    REQUIRE(g.contains(n.id));
  }
  REQUIRE(failures_seen > 4);
}
