// SPDX-License-Identifier: BSD-3-Clause
// The whole-state JSON part of regionmem-bench-store: RegionMemory::save / load of the
// "regionmem.session" document at the bench's map sizes.
//
// measure(): in the bench's process, times rm.save(PATH) (the whole document, atomic write with its
// fsyncs) and reports the file's size; then runs this program again with --json-load PATH, whose
// figures are its own process's:
//   VmRSS before; Memory::load(PATH) timed; VmHWM (peak), then malloc_trim(0) (glibc: the heap the
//   loader freed goes back to the kernel) and VmRSS (the loaded state), as MiB above the
//   before-value; then the peak is reset (/proc/self/clear_refs, "5") and the loaded state is
//   saved again to PATH.again, timed, with its peak above the before-value; the two files must be
//   equal byte for byte (a difference fails the run: save -> load -> save is the identity); then
//   one more keyframe is timed (the first add_node after a load).
// Linux only (/proc). Prints nothing itself; the caller puts the figures in its report.
#pragma once

#include <malloc.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <string>

#include <nlohmann/json.hpp>

#include "regionmem/io/region_memory_json.hpp"

namespace session_json_bench {

/// A field of /proc/self/status in KiB ("VmRSS:", "VmHWM:"), -1 when absent.
inline long status_kib(const char* key) {
  std::ifstream in("/proc/self/status");
  for (std::string l; std::getline(in, l);)
    if (l.rfind(key, 0) == 0) return std::stol(l.substr(std::strlen(key)));
  return -1;
}

/// Resets VmHWM to the current RSS (Linux >= 4.0); false when the kernel refuses.
inline bool reset_peak() {
  std::ofstream f("/proc/self/clear_refs");
  f << "5";
  f.flush();
  return static_cast<bool>(f);
}

inline std::string file_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

inline double mib(long kib) { return static_cast<double>(kib) / 1024.0; }

/// The child's side (--json-load PATH): see the file comment. `step(rm)` adds one keyframe.
template <class Memory, class Step>
int child(const std::string& path, Step&& step) {
  using Clock = std::chrono::steady_clock;
  nlohmann::json r;
  const long before = status_kib("VmRSS:");
  auto t0 = Clock::now();
  Memory back = Memory::load(path);
  r["load_s"] = std::chrono::duration<double>(Clock::now() - t0).count();
  const long hwm = status_kib("VmHWM:");
  ::malloc_trim(0);  // the loader's freed memory back to the kernel: VmRSS is then the state's
  const long rss = status_kib("VmRSS:");
  const double state = mib(rss - before);
  r["state_rss_mib"] = state;
  r["peak_rss_loading_mib"] = mib(hwm - before);
  r["load_peak_over_state"] = mib(hwm - before) / state;
  r["peak_reset"] = reset_peak();
  const std::string again = path + ".again";
  t0 = Clock::now();
  back.save(again);
  r["save_s"] = std::chrono::duration<double>(Clock::now() - t0).count();
  const long hwm2 = status_kib("VmHWM:");
  r["peak_rss_saving_mib"] = mib(hwm2 - before);
  r["save_peak_over_state"] = mib(hwm2 - before) / state;
  const bool same = file_text(path) == file_text(again);
  std::filesystem::remove(again);
  if (!same) throw std::runtime_error("save -> load -> save changed the document: " + path);
  r["round_trip_identical"] = true;
  t0 = Clock::now();
  step(back);
  r["first_keyframe_after_load_us"] = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
  std::cout << r.dump() << "\n";
  return 0;
}

/// The bench's side: saves `rm` under `dir`, runs `exe --json-load` on it, returns the figures.
template <class Memory>
nlohmann::json measure(const Memory& rm, const std::filesystem::path& dir, std::size_t n, const std::string& exe) {
  using Clock = std::chrono::steady_clock;
  const std::string path = (dir / ("bench-" + std::to_string(n) + ".session.json")).string();
  nlohmann::json out;
  const auto t0 = Clock::now();
  rm.save(path);
  out["save_s"] = std::chrono::duration<double>(Clock::now() - t0).count();
  out["file_bytes"] = std::filesystem::file_size(path);
  out["nodes"] = rm.graph().size();
  const std::string cmd = exe + " --json-load '" + path + "'";
  FILE* f = ::popen(cmd.c_str(), "r");
  if (!f) throw std::runtime_error("cannot run " + cmd);
  std::string text;
  char buf[4096];
  for (std::size_t got; (got = std::fread(buf, 1, sizeof buf, f)) > 0;) text.append(buf, got);
  if (::pclose(f) != 0) throw std::runtime_error("the JSON load run failed: " + cmd);
  out["child"] = nlohmann::json::parse(text);
  std::filesystem::remove(path);
  return out;
}

}  // namespace session_json_bench
