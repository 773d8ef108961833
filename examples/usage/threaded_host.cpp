// SPDX-License-Identifier: BSD-3-Clause
// regionmem-threaded-host: the threading pattern of a real SLAM host (docs/integration.md,
// "Threads"), on the toy world of toy_world.hpp, to copy:
//   - a tracking thread makes keyframes (pose + descriptor) and pushes them into a bounded queue;
//     it never touches the RegionMemory;
//   - a loop-closing thread owns the RegionMemory: it pops a keyframe, calls add_keyframe(),
//     searches the WM candidates, verifies, add_loop_closure(), decide(), and hands the decision's
//     loads (LTM -> RAM) to
//   - a loader thread, which reads the retrieved nodes' descriptors from "disk" into RAM while the
//     loop-closing thread goes on with the next keyframe's add_keyframe() (clustering and the
//     region prediction). Loads are asynchronous (MemoryParams::load_timeout = 1): decide()
//     returns them as pending loads, never candidates; before the next search the loop-closing
//     thread waits for the batch and reports it — confirm_loaded() for the nodes now in RAM,
//     load_failed() for those the loader could not read (--fail-every F: every node whose id is
//     a multiple of F), which go back to LTM. The loader never calls the RegionMemory: the
//     loop-closing thread owns the call sequence;
//   - a viewer thread reads the memory's sizes under a shared lock, as a GUI or a logger would.
// The RegionMemory is guarded by one std::shared_mutex: every mutating call under the exclusive
// lock (only the loop-closing thread takes it), const queries under the shared lock. The loop
// closer's own const calls need no lock (no other thread mutates). The host's RAM / disk tables
// have their own mutex (the loader writes them).
//
// The decisions are those of the single-threaded run (--single-threaded runs the same pipeline in
// one thread): the report's "digest" hashes every decision, candidate list and closure; --compare
// runs both and fails when they differ (a test, also under ThreadSanitizer in scripts/test.sh).
//
// Usage: regionmem-threaded-host [--keyframes K] [--capacity N] [--queue Q] [--seed S]
//                                [--load-us U] [--fail-every F] [--single-threaded | --compare]
// Output: JSON report on stdout.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <iostream>
#include <memory>
#include <mutex>
#include <optional>
#include <shared_mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "regionmem/eval/synthetic_town.hpp"
#include "regionmem/predict/baselines.hpp"
#include "regionmem/region_memory.hpp"
#include "toy_world.hpp"

using namespace regionmem;
using namespace toy_world;
using Memory = RegionMemory<PoseNode2d, predict::CentroidRegionPredictor, memory::RegionPolicy>;

namespace {

/// A blocking FIFO of at most `capacity` items; close() ends it (pop() then returns nullopt once
/// it is empty). push() waits while the queue is full (the tracking thread's back-pressure).
template <class T>
class BoundedQueue {
 public:
  explicit BoundedQueue(std::size_t capacity) : capacity_(capacity) {}
  /// Returns whether push had to wait for room.
  bool push(T v) {
    std::unique_lock lock(m_);
    const bool waited = q_.size() >= capacity_;
    not_full_.wait(lock, [&] { return q_.size() < capacity_; });
    q_.push_back(std::move(v));
    not_empty_.notify_one();
    return waited;
  }
  std::optional<T> pop() {
    std::unique_lock lock(m_);
    not_empty_.wait(lock, [&] { return !q_.empty() || closed_; });
    if (q_.empty()) return std::nullopt;
    T v = std::move(q_.front());
    q_.pop_front();
    not_full_.notify_one();
    return v;
  }
  void close() {
    std::lock_guard lock(m_);
    closed_ = true;
    not_empty_.notify_all();
  }

 private:
  std::mutex m_;
  std::condition_variable not_full_, not_empty_;
  std::deque<T> q_;
  std::size_t capacity_;
  bool closed_ = false;
};

struct Keyframe {
  PoseNode2d node;
  Descriptor descriptor;
};

struct Options {
  std::size_t keyframes = 2000, capacity = 50, queue = 8;
  std::uint64_t seed = 1;
  long long load_us = 0;
  long long fail_every = 0;  ///< the loader fails the nodes whose id is a multiple of this (0: none)
  bool single_threaded = false;
  float threshold = 0.85f;
};

/// The keyframes the tracking thread makes: laps of the built-in synthetic town, one node per
/// second, descriptors from the toy appearance with observation noise.
class Tracker {
 public:
  explicit Tracker(const Options& o)
      : poses_(eval::subsample(eval::synthetic_town(o.seed), 1.0).sessions.front().poses), look_(o.seed),
        noise_(splitmix64(o.seed * 7919 + 1)) {}
  Keyframe next(std::size_t k) {
    const auto& p = poses_[k % poses_.size()];
    Keyframe f;
    f.node.id = static_cast<Id>(k);
    f.node.position = p.position;
    f.node.heading = p.heading;
    f.node.stamp = static_cast<double>(k);
    f.descriptor = look_(p.position, p.heading, 0.15, noise_);
    return f;
  }
  [[nodiscard]] std::size_t lap() const noexcept { return poses_.size(); }

 private:
  std::vector<io::StampedPose> poses_;
  ToyAppearance look_;
  HashStream noise_;
};

/// The host's storage shared by the loop-closing and the loader thread.
struct SharedStorage {
  std::mutex m;
  HostDatabase db;
};

/// FNV-1a over the values a run decides: the reproducibility check of the two modes.
struct Digest {
  std::uint64_t h = 1469598103934665603ull;
  void add(std::int64_t v) {
    for (int i = 0; i < 8; ++i) h = (h ^ ((static_cast<std::uint64_t>(v) >> (8 * i)) & 0xffu)) * 1099511628211ull;
  }
  void add(const std::vector<Id>& v) {
    add(static_cast<std::int64_t>(v.size()));
    for (Id x : v) add(x);
  }
};

struct Report {
  std::size_t keyframes = 0, closures = 0, retrieved = 0, transferred = 0, failed_loads = 0, tracking_waits = 0,
              max_wm_seen = 0;
  std::size_t viewer_reads = 0;
  Digest digest;
  double seconds = 0;
};

/// The loop-closing thread's side: everything that touches the RegionMemory.
class LoopCloser {
 public:
  LoopCloser(const Options& o, SharedStorage& storage, std::shared_mutex& rm_mutex)
      : o_(o), storage_(storage), rm_mutex_(rm_mutex), rm_(params(o)) {}

  static RegionMemoryParams params(const Options& o) {
    RegionMemoryParams p;
    p.memory.capacity = o.capacity;
    p.memory.stm_size = 10;
    p.memory.load_timeout = 1;  // asynchronous loads; each batch is reported before the next search
    return p;
  }
  [[nodiscard]] const Memory& memory() const noexcept { return rm_; }

  /// Part 1 of a keyframe, while the previous step's loads may still be running: the graph, the
  /// regions, the prediction.
  void add(const Keyframe& f) {
    std::unique_lock lock(rm_mutex_);
    (void)rm_.add_keyframe(f.node, f.descriptor);
  }

  /// Part 2, once the loads are in: the search over the WM candidates, verification, closure,
  /// the memory step. Returns the decision (its transfers already applied to the storage).
  memory::Decision<Id> search_and_decide(Keyframe f, Report& rep) {
    std::optional<Id> h;
    float best = -2.0f;
    std::vector<Id> candidates;
    {
      std::lock_guard lock(storage_.m);
      rm_.for_each_candidate([&](Id c) {  // own const call: no other thread mutates rm_
        candidates.push_back(c);
        const float s = cosine(f.descriptor, storage_.db.ram.at(c));
        if (s > best) {
          best = s;
          h = c;
        }
      });
    }
    const bool accepted = h && best >= o_.threshold && within(rm_.graph().node(*h), f.node, 8.0, 30.0);
    memory::Decision<Id> d;
    {
      std::unique_lock lock(rm_mutex_);
      if (accepted) (void)rm_.add_loop_closure(*h, f.node.id);
      d = rm_.decide(h, accepted);
    }
    {
      std::lock_guard lock(storage_.m);
      storage_.db.ram.emplace(f.node.id, std::move(f.descriptor));
      for (Id id : d.transferred) HostDatabase::move(storage_.db.ram, storage_.db.disk, id, "transferred, not in RAM");
    }
    rep.closures += accepted;
    rep.digest.add(candidates);
    rep.digest.add(accepted ? *h : -1);
    rep.digest.add(d.retrieved);
    rep.digest.add(d.transferred);
    return d;
  }

  /// Reports a finished load batch (before the next search): the nodes in RAM become candidates,
  /// the failed ones go back to LTM.
  void settle(const std::vector<Id>& ids, const std::vector<Id>& failed, Report& rep) {
    std::vector<Id> loaded;
    for (Id id : ids)
      if (std::find(failed.begin(), failed.end(), id) == failed.end()) loaded.push_back(id);
    std::unique_lock lock(rm_mutex_);
    rm_.confirm_loaded(loaded);
    rm_.load_failed(failed);
    rep.failed_loads += failed.size();
    if (!failed.empty()) rep.digest.add(failed);  // without failures: the synchronous host's digest
  }

  /// After the first lap: the predictor learns the regions it has seen (as the toy host does).
  void fit_after_first_lap(const std::vector<std::pair<Id, Descriptor>>& seen) {
    predict::TrainingSet s;
    for (const auto& [id, d] : seen) s.add(d, rm_.region_of(id));
    std::unique_lock lock(rm_mutex_);
    rm_.predictor().fit(s);
  }

 private:
  const Options& o_;
  SharedStorage& storage_;
  std::shared_mutex& rm_mutex_;
  Memory rm_;
};

/// Moves `ids` from "disk" to RAM (the loader's work), taking load_us per node; returns the ones
/// it fails (ids that are multiples of fail_every), which stay on disk.
std::vector<Id> load(SharedStorage& storage, const std::vector<Id>& ids, const Options& o) {
  std::vector<Id> failed;
  for (Id id : ids) {
    if (o.load_us > 0) std::this_thread::sleep_for(std::chrono::microseconds(o.load_us));
    if (o.fail_every > 0 && id % o.fail_every == 0) {
      failed.push_back(id);
      continue;
    }
    std::lock_guard lock(storage.m);
    HostDatabase::move(storage.db.disk, storage.db.ram, id, "retrieved, not on disk");
  }
  return failed;
}

/// A pending load batch: the loader sets done when the batch is in RAM.
struct LoadBatch {
  std::vector<Id> ids;
  std::vector<Id> failed;  ///< set by the loader
  std::mutex m;
  std::condition_variable cv;
  bool done = false;
  void finish() {
    std::lock_guard lock(m);
    done = true;
    cv.notify_all();
  }
  void wait() {
    std::unique_lock lock(m);
    cv.wait(lock, [&] { return done; });
  }
};

Report run(const Options& o) {
  const auto t0 = std::chrono::steady_clock::now();
  Report rep;
  SharedStorage storage;
  std::shared_mutex rm_mutex;
  LoopCloser closer(o, storage, rm_mutex);
  Tracker tracker(o);
  std::vector<std::pair<Id, Descriptor>> first_lap;
  auto after_step = [&](const Keyframe& f) {
    if (f.node.id < static_cast<Id>(tracker.lap())) first_lap.emplace_back(f.node.id, f.descriptor);
    if (f.node.id + 1 == static_cast<Id>(tracker.lap())) closer.fit_after_first_lap(first_lap);
  };

  if (o.single_threaded) {
    for (std::size_t k = 0; k < o.keyframes; ++k) {
      Keyframe f = tracker.next(k);
      closer.add(f);
      const Keyframe copy = f;
      const auto d = closer.search_and_decide(std::move(f), rep);
      closer.settle(d.retrieved, load(storage, d.retrieved, o), rep);
      rep.retrieved += d.retrieved.size();
      rep.transferred += d.transferred.size();
      after_step(copy);
    }
  } else {
    BoundedQueue<Keyframe> keyframes(o.queue);
    BoundedQueue<std::shared_ptr<LoadBatch>> loads(4);
    std::atomic<bool> stop_viewer{false};
    std::atomic<std::size_t> waits{0}, viewer_reads{0}, max_wm{0};
    std::thread tracking([&] {
      for (std::size_t k = 0; k < o.keyframes; ++k) waits += keyframes.push(tracker.next(k));
      keyframes.close();
    });
    std::thread loader([&] {
      while (auto b = loads.pop()) {
        (*b)->failed = load(storage, (*b)->ids, o);
        (*b)->finish();
      }
    });
    std::thread viewer([&] {
      while (!stop_viewer) {
        {
          std::shared_lock lock(rm_mutex);  // const queries, concurrent with each other only
          max_wm = std::max<std::size_t>(max_wm.load(), closer.memory().memory().wm_size());
          (void)closer.memory().clusterer().region_count();
        }
        ++viewer_reads;
        std::this_thread::sleep_for(std::chrono::microseconds(200));
      }
    });
    std::shared_ptr<LoadBatch> pending;
    while (auto f = keyframes.pop()) {
      closer.add(*f);            // overlaps the loader's work on the previous step's loads
      if (pending) {  // the previous step's loads: reported before the search
        pending->wait();
        closer.settle(pending->ids, pending->failed, rep);
      }
      const Keyframe copy = *f;
      const auto d = closer.search_and_decide(std::move(*f), rep);
      pending = std::make_shared<LoadBatch>();
      pending->ids = d.retrieved;
      loads.push(pending);
      rep.retrieved += d.retrieved.size();
      rep.transferred += d.transferred.size();
      after_step(copy);
    }
    if (pending) {
      pending->wait();
      closer.settle(pending->ids, pending->failed, rep);
    }
    loads.close();
    stop_viewer = true;
    tracking.join();
    loader.join();
    viewer.join();
    rep.tracking_waits = waits;
    rep.viewer_reads = viewer_reads;
    rep.max_wm_seen = max_wm;
  }
  rep.keyframes = o.keyframes;
  const auto& m = closer.memory().memory();
  if (storage.db.ram.size() != m.wm_size() + m.stm_size() || storage.db.disk.size() != m.ltm_size())
    throw std::logic_error("host storage and memory disagree at the end");
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return rep;
}

nlohmann::json report_json(const Report& r, const Options& o) {
  return {{"mode", o.single_threaded ? "single-threaded" : "threaded"},
          {"keyframes", r.keyframes},
          {"capacity", o.capacity},
          {"closures_accepted", r.closures},
          {"retrieved", r.retrieved},
          {"transferred", r.transferred},
          {"failed_loads", r.failed_loads},
          {"digest", std::to_string(r.digest.h)},
          {"tracking_waits_for_room", r.tracking_waits},
          {"viewer_reads", r.viewer_reads},
          {"viewer_max_wm", r.max_wm_seen},
          {"seconds", r.seconds}};
}

constexpr const char* usage_text =
    "regionmem-threaded-host [--keyframes K] [--capacity N] [--queue Q] [--seed S] [--load-us U]\n"
    "  [--fail-every F] [--single-threaded | --compare]\n"
    "  a tracking, a loop-closing, a loader and a viewer thread around one RegionMemory; JSON report on stdout";

int body(int argc, char** argv) {
  const cli::Args args(argc, argv, {"--keyframes", "--capacity", "--queue", "--seed", "--load-us", "--fail-every"},
                       {"--single-threaded", "--compare"});
  if (args.help()) {
    std::cout << "usage: " << usage_text << "\n";
    return 0;
  }
  Options o;
  const long long k = args.integer("--keyframes", 2000), n = args.integer("--capacity", 50),
                  q = args.integer("--queue", 8), seed = args.integer("--seed", 1);
  o.load_us = args.integer("--load-us", 0);
  o.fail_every = args.integer("--fail-every", 0);
  if (o.fail_every < 0) throw cli::Args::usage_error("--fail-every must be >= 0");
  if (k < 1 || k > 10000000) throw cli::Args::usage_error("--keyframes must be in [1, 1e7]");
  if (n < 1 || n > 1000000) throw cli::Args::usage_error("--capacity must be in [1, 1e6]");
  if (q < 1 || q > 100000) throw cli::Args::usage_error("--queue must be in [1, 1e5]");
  if (seed < 0) throw cli::Args::usage_error("--seed must be >= 0");
  if (o.load_us < 0 || o.load_us > 1000000) throw cli::Args::usage_error("--load-us must be in [0, 1e6]");
  o.keyframes = static_cast<std::size_t>(k);
  o.capacity = static_cast<std::size_t>(n);
  o.queue = static_cast<std::size_t>(q);
  o.seed = static_cast<std::uint64_t>(seed);
  o.single_threaded = args.has("--single-threaded");
  if (o.single_threaded && args.has("--compare"))
    throw cli::Args::usage_error("--compare runs both modes: drop --single-threaded");
  nlohmann::json out = nlohmann::json::array();
  std::vector<Report> reports;
  for (const bool single : args.has("--compare") ? std::vector<bool>{true, false} : std::vector<bool>{o.single_threaded}) {
    o.single_threaded = single;
    reports.push_back(run(o));
    out.push_back(report_json(reports.back(), o));
  }
  std::cout << (out.size() == 1 ? out[0] : out).dump(1) << "\n";
  for (const auto& r : reports)
    if (r.closures == 0) throw std::runtime_error("no loop closure accepted: the run is not a meaningful check");
  if (reports.size() == 2 && reports[0].digest.h != reports[1].digest.h)
    throw std::runtime_error("the threaded run decided differently from the single-threaded one");
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return cli::run("regionmem-threaded-host", usage_text, [&] { return body(argc, argv); });
}
