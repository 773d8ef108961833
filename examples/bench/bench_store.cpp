// SPDX-License-Identifier: BSD-3-Clause
// regionmem-bench-store: the SQLite store (io/sqlite_store.hpp) at growing map sizes.
//
// Per size N: a lawnmower survey (rows of --row nodes 1 m apart, rows 2 m apart, a loop closure to
// the previous row with probability 1/8) is driven through RegionMemory (dynamic clustering,
// RegionPolicy WM of 50 + STM 10, a centroid predictor fitted once on the first 2,000 nodes) to N
// nodes without a store (untimed). Then a store is attached (the whole state written once: "bulk
// write") and --steps more keyframes are driven with it attached, four times, reopening the store
// each time: sync_every_step with a transaction per step (step_sync_full: synchronous=FULL, an
// fsync per commit), synchronous=NORMAL with a transaction per step (step_sync_normal: durable
// against a process kill, not a power cut), then both with --batch steps per transaction
// (step_sync_normal_batched, step_sync_full_batched). The per-step store cost is the commit alone
// (a timing wrapper around the store's commit; the facade's own work is not counted): p50 / p99 /
// max / mean over the steps — with batching, one step in --batch also commits the transaction, so
// the mean is the amortised cost and p99 the committing steps'. B/node = the database file after
// closing (WAL checkpointed) / nodes.
// Open + restore: in a new process (this program, --restore PATH), so that its RSS is its own:
// VmRSS before, then io::open_store (wall and CPU seconds), then VmHWM (peak) and VmRSS (the
// restored state) from /proc/self/status, reported as MiB above the before-value; then the first
// and the second keyframe after the open are timed. For N <= --verify-limit the parent writes its
// session document and the child checks that the restored state's equals it byte for byte (a
// mismatch fails the run).
// Whole-state JSON (rm.save / Memory::load) is measured right after the build, "session_json"
// (session_json_bench.hpp); --no-json skips it. Output: JSON report (stdout or --report). POSIX /
// Linux only.
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <iterator>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "regionmem/core/random.hpp"
#include "regionmem/io/sqlite_store.hpp"
#include "regionmem/predict/baselines.hpp"
#include "session_json_bench.hpp"

using namespace regionmem;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

constexpr const char* usage =
    "regionmem-bench-store [--nodes 10000,100000,1000000] [--steps 2000] [--batch 16] [--row 200] [--dir DIR]\n"
    "       [--verify-limit 100000] [--seed 1] [--report OUT.json] [--quick] [--no-json]";

using Id = std::int64_t;
using Memory = RegionMemory<PoseNode2d, predict::CentroidRegionPredictor, memory::RegionPolicy>;
using Store = io::SqliteStore<Memory>;
using Stored = io::StoredRegionMemory<Memory>;

struct Survey {
  std::size_t row = 200;
  std::uint64_t seed = 1;
  [[nodiscard]] PoseNode2d node(std::size_t i) const {
    const std::size_t r = i / row, c = i % row;
    const double x = static_cast<double>(r % 2 == 0 ? c : row - 1 - c);
    PoseNode2d n;
    n.id = static_cast<Id>(i);
    n.position = Eigen::Vector2d(x, 2.0 * static_cast<double>(r)) +
                 0.2 * Eigen::Vector2d(unit_interval(splitmix64(seed).at(2 * i)) - 0.5,
                                       unit_interval(splitmix64(seed).at(2 * i + 1)) - 0.5);
    n.heading = r % 2 == 0 ? 0.0 : 3.141592653589793;
    n.stamp = static_cast<double>(i);
    return n;
  }
  [[nodiscard]] static std::vector<float> descriptor(const PoseNode2d& n) {
    const double x = n.position.x(), y = n.position.y();
    return {static_cast<float>(std::cos(x / 40)), static_cast<float>(std::sin(x / 40)),
            static_cast<float>(std::cos(y / 40)), static_cast<float>(std::sin(y / 40))};
  }
  /// The node of the previous row at the same place (a loop closure candidate), if any.
  [[nodiscard]] std::optional<Id> neighbour(std::size_t i) const {
    if (i < row) return std::nullopt;
    const std::size_t c = i % row;
    return static_cast<Id>(i - 2 * c - 1);
  }
};

RegionMemoryParams params() {
  RegionMemoryParams p;
  p.clustering.desired_cardinality = 30;
  p.clustering.mode = clustering::ClusteringMode::dynamic_regions;
  p.memory.capacity = 50;
  p.memory.stm_size = 10;
  return p;
}

template <class M>
void step(M& rm, const Survey& s, std::size_t i) {
  if (i == 2000) {
    predict::TrainingSet t;
    for (std::size_t k = 0; k < rm.graph().size(); ++k) {
      const Id v = rm.graph().id_at(static_cast<MapGraph<PoseNode2d>::index_type>(k));
      t.add(Survey::descriptor(rm.graph().node(v)), rm.region_of(v));
    }
    rm.predictor().fit(t);
  }
  const PoseNode2d n = s.node(i);
  (void)rm.add_keyframe(n, Survey::descriptor(n));
  const auto nb = s.neighbour(i);
  const bool loop = nb && splitmix64(s.seed ^ 0x9e3779b97f4a7c15ull).at(i) % 8 == 0;
  if (loop) (void)rm.add_loop_closure(*nb, n.id);
  std::optional<Id> hyp;
  if (loop && rm.memory().state().knows(*nb) && rm.memory().place_of(*nb) == memory::Place::wm) hyp = nb;
  (void)rm.decide(hyp, loop && hyp);
}

/// Times each commit of the wrapped store.
struct TimedStore final : io::Store<Memory> {
  std::unique_ptr<io::SqliteStore<Memory>> inner;  // (Store here would be the base, io::Store)
  std::vector<double> us;
  explicit TimedStore(std::unique_ptr<io::SqliteStore<Memory>> s) : inner(std::move(s)) {}
  void commit(const Memory& rm, const log_type& ch) override {
    const auto t0 = Clock::now();
    inner->commit(rm, ch);
    us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
  }
  [[nodiscard]] Memory restore() override { return inner->restore(); }
  void flush() override { inner->flush(); }
  void adopt(const Memory& rm) override { inner->adopt(rm); }
};

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

/// VmRSS / VmHWM in KiB from /proc/self/status.
long proc_kib(const char* key) {
  std::ifstream in("/proc/self/status");
  for (std::string l; std::getline(in, l);)
    if (l.rfind(key, 0) == 0) return std::stol(l.substr(std::strlen(key)));
  return -1;
}

/// User + system CPU seconds of this process (the machine is shared: wall time includes waits).
double cpu_seconds() {
  rusage u{};
  ::getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

nlohmann::json timing(const std::vector<double>& us) {
  double sum = 0;
  for (const double x : us) sum += x;
  return {{"steps", us.size()},
          {"p50_us", quantile(us, 0.5)},
          {"p99_us", quantile(us, 0.99)},
          {"max_us", quantile(us, 1.0)},
          {"mean_us", us.empty() ? 0.0 : sum / static_cast<double>(us.size())}};
}

/// --steps keyframes with the store at `path` (holding rm's state) attached with `o`.
nlohmann::json attached_steps(Memory& rm, const std::string& path, io::StoreOptions o, const Survey& s,
                              std::size_t steps) {
  auto timed = std::make_unique<TimedStore>(std::make_unique<Store>(path, o));
  TimedStore* t = timed.get();
  Stored sm(std::move(rm), std::move(timed), io::StoreSync::already_equal);  // the file holds this state
  const std::size_t first = sm.graph().size();
  for (std::size_t i = first; i < first + steps; ++i) step(sm, s, i);
  if (t->inner->open_batch_steps() != 0) throw io_error("the batch did not end with the run");  // steps % batch
  auto out = timing(t->us);
  out["steps_per_transaction"] = o.steps_per_transaction;
  rm = std::move(sm).release();
  return out;
}

nlohmann::json run(std::size_t n, std::size_t steps, std::size_t batch, const Survey& s, const fs::path& dir,
                   std::size_t verify_limit, bool json) {
  const std::string path = (dir / ("bench-" + std::to_string(n) + ".rmdb")).string();
  fs::remove(path);
  fs::remove(path + "-wal");
  nlohmann::json out;
  out["nodes"] = n;
  Memory rm(params());
  cli::Progress prog("build " + std::to_string(n), n);
  const auto tb = Clock::now();
  for (std::size_t i = 0; i < n; ++i) {
    step(rm, s, i);
    if (i % 4096 == 0) prog.update(i);
  }
  prog.finish();
  out["build_s"] = std::chrono::duration<double>(Clock::now() - tb).count();
  if (json) out["session_json"] = session_json_bench::measure(rm, dir, n, fs::read_symlink("/proc/self/exe").string());
  // Bulk write: the whole state into a new store.
  {
    io::StoreOptions o;
    o.sync_every_step = true;
    auto timed = std::make_unique<TimedStore>(std::make_unique<Store>(path, o));
    TimedStore* t = timed.get();
    const auto t0 = Clock::now();
    Stored sm(std::move(rm), std::move(timed));
    out["bulk_write_s"] = std::chrono::duration<double>(Clock::now() - t0).count();
    t->us.clear();
    for (std::size_t i = n; i < n + steps; ++i) step(sm, s, i);
    out["step_sync_full"] = timing(t->us);
    rm = std::move(sm).release();
  }
  io::StoreOptions o;
  o.sync_every_step = false;
  out["step_sync_normal"] = attached_steps(rm, path, o, s, steps);
  o.steps_per_transaction = batch;
  out["step_sync_normal_batched"] = attached_steps(rm, path, o, s, steps);
  o.sync_every_step = true;
  out["step_sync_full_batched"] = attached_steps(rm, path, o, s, steps);
  const std::size_t total = rm.graph().size();
  out["nodes_at_end"] = total;
  out["file_bytes"] = fs::file_size(path);
  out["bytes_per_node"] = static_cast<double>(fs::file_size(path)) / static_cast<double>(total);
  const bool verify = total <= verify_limit;
  const std::string expect = path + ".expected.json";
  if (verify) std::ofstream(expect) << io::region_memory_to_json(rm).dump();
  // Open + restore in a new process (this program with --restore): its RSS is its own.
  char exe[4096];
  const auto len = ::readlink("/proc/self/exe", exe, sizeof exe - 1);
  if (len <= 0) throw io_error("cannot find this program (/proc/self/exe)");
  exe[len] = '\0';
  const std::string cmd = std::string(exe) + " --restore '" + path + "'" + (verify ? " --expect '" + expect + "'" : "");
  FILE* f = ::popen(cmd.c_str(), "r");
  if (!f) throw io_error("cannot run " + cmd);
  std::string text;
  char buf[4096];
  for (std::size_t got; (got = std::fread(buf, 1, sizeof buf, f)) > 0;) text.append(buf, got);
  if (::pclose(f) != 0) throw io_error("the restore run failed: " + cmd);
  out["restore"] = nlohmann::json::parse(text);
  fs::remove(expect);
  return out;
}

/// --restore PATH [--expect DOC]: opens the store, reports time and RSS (and checks the state's
/// session document against DOC), then times one more keyframe.
int restore_only(const std::string& path, const std::string& expect, const Survey& s) {
  nlohmann::json r;
  const long before = proc_kib("VmRSS:");
  const double cpu0 = cpu_seconds();
  const auto t0 = Clock::now();
  Stored opened = io::open_store<Memory>(path);
  const double open_s = std::chrono::duration<double>(Clock::now() - t0).count();
  r["open_restore_cpu_s"] = cpu_seconds() - cpu0;
  const long hwm = proc_kib("VmHWM:"), rss = proc_kib("VmRSS:");
  r["open_restore_s"] = open_s;
  r["rss_before_mib"] = static_cast<double>(before) / 1024.0;
  r["peak_rss_restoring_mib"] = static_cast<double>(hwm - before) / 1024.0;
  r["state_rss_mib"] = static_cast<double>(rss - before) / 1024.0;
  r["peak_over_state"] = static_cast<double>(hwm - before) / static_cast<double>(std::max(1L, rss - before));
  if (!expect.empty()) {
    std::ifstream in(expect);
    const std::string want((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (io::region_memory_to_json(opened.region_memory()).dump() != want)
      throw format_error("the restored state differs from the saved one");
    r["verified_equal"] = true;
  }
  Memory back = std::move(opened).release();  // the extra step below is timed without a commit, then discarded
  const auto t1 = Clock::now();
  step(back, s, back.graph().size());
  r["first_step_after_open_us"] = std::chrono::duration<double, std::micro>(Clock::now() - t1).count();
  const auto t2 = Clock::now();
  step(back, s, back.graph().size());
  r["second_step_after_open_us"] = std::chrono::duration<double, std::micro>(Clock::now() - t2).count();
  std::cout << r.dump() << "\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return cli::run("regionmem-bench-store", usage, [&] {
    cli::Args a(argc, argv,
                {"--nodes", "--steps", "--batch", "--row", "--dir", "--verify-limit", "--seed", "--report", "--restore",
                 "--expect", "--json-load"},
                {"--quick", "--no-json"});
    if (a.help()) {
      std::cout << usage << "\n";
      return 0;
    }
    std::vector<std::size_t> sizes{10000, 100000, 1000000};
    if (a.has("--nodes")) {
      sizes.clear();
      std::string v = a.get("--nodes");
      for (std::size_t p = 0; p <= v.size();) {
        const auto q = std::min(v.find(',', p), v.size());
        sizes.push_back(static_cast<std::size_t>(std::stoull(v.substr(p, q - p))));
        p = q + 1;
      }
    }
    std::size_t steps = static_cast<std::size_t>(a.integer("--steps", 2000));
    const auto batch = static_cast<std::size_t>(a.integer("--batch", 16));
    if (a.has("--quick")) sizes = {3000}, steps = 192;
    Survey s;
    s.row = static_cast<std::size_t>(a.integer("--row", 200));
    s.seed = static_cast<std::uint64_t>(a.integer("--seed", 1));
    const fs::path dir = a.get("--dir", fs::temp_directory_path().string());
    const auto verify = static_cast<std::size_t>(a.integer("--verify-limit", 100000));
    if (a.has("--restore")) return restore_only(a.get("--restore"), a.get("--expect"), s);
    if (a.has("--json-load"))
      return session_json_bench::child<Memory>(a.get("--json-load"), [&](Memory& m) { step(m, s, m.graph().size()); });
    if (steps == 0 || s.row < 2 || batch == 0 || steps % batch != 0)
      throw cli::Args::usage_error("--steps, --batch and --row must be positive (row >= 2), --steps a multiple of --batch");
    nlohmann::json report;
    report["program"] = "regionmem-bench-store";
    report["commit_cost"] = "the store's commit alone, per step (decide() and friends excluded)";
    report["runs"] = nlohmann::json::array();
    for (const std::size_t n : sizes) {
      report["runs"].push_back(run(n, steps, batch, s, dir, verify, !a.has("--no-json")));
      std::cerr << report["runs"].back().dump() << "\n";
    }
    const std::string text = report.dump(2);
    if (a.has("--report")) std::ofstream(a.get("--report")) << text << "\n";
    else std::cout << text << "\n";
    return 0;
  });
}
