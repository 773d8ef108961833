// SPDX-License-Identifier: BSD-3-Clause
// regionmem: atomic, durable file writes (io::write_file_atomic) — the one header of the library
// that includes POSIX headers (<fcntl.h>, <unistd.h>); built and tested on Linux / Debian only.
// Used by every saver (io/json.hpp write_json_file, io/predict_json.hpp, io/region_memory_json.hpp).
// No process-wide state: the temporary file's name is drawn per call (see below).
#pragma once

#include <fcntl.h>
#include <sys/types.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <random>
#include <string>
#include <system_error>

#include "regionmem/core/error.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io {

/// Writes `text` to `path` atomically and durably (POSIX; built and tested on Linux / Debian only).
/// Steps: create a temporary file beside `path` with a name no other writer uses
/// (`<path>.tmp-<pid>-<attempt>-<random>`: 64 bits drawn per attempt from a std::random_device
/// local to the call — no process-wide counter or salt — opened with O_CREAT | O_EXCL, so it never
/// reuses or clobbers another writer's or a dead process's temporary file; a new name on EEXIST),
/// write all of `text`, fsync it, close it, rename it over `path`, then fsync the directory so the
/// rename itself survives a power cut. The file is written with write(2) (no user-space buffer to
/// flush). Permissions: 0666 & ~umask (a new file, not those of the file it replaces); a symlink
/// at `path` is replaced, not followed.
/// Guarantee: `path` always holds a complete document — the previous one, or `text` — whether the
/// process is killed at any point, the disk fills, or several threads / processes save the same
/// path at once (the last rename wins). Failure: io_error naming the file and the errno text; the
/// temporary file is removed and `path` is untouched. Only a failed directory fsync happens after
/// the rename: it throws io_error too, and `path` then already holds the new document.
/// Complexity: O(|text|) plus two fsyncs (milliseconds on a disk). Thread-safety: may be called
/// concurrently, also for the same path.
/// write_file_atomic with the content produced in pieces (the whole-state JSON savers: the text is
/// never whole in memory): `produce(write)` calls `write(const char* data, std::size_t size)` as
/// often as it likes, in order; everything above holds (an exception from `produce` removes the
/// temporary file and leaves `path` untouched, as a failed write does).
template <class Produce>
void write_file_atomic_streamed(const std::string& path, Produce&& produce) {
  auto fail = [](const std::string& what, int err) {
    throw io_error(what + ": " + std::system_category().message(err));
  };
  std::random_device rd;  // per call: no process-wide state (the kernel's entropy, getrandom(2) on Linux)
  const auto slash = path.find_last_of('/');
  const std::string dir = slash == std::string::npos ? std::string(".")
                          : slash == 0               ? std::string("/")
                                                     : path.substr(0, slash);
  // Closes the temporary file and removes it on every way out (error or exception) but success.
  struct Temporary {
    std::string name;
    int fd = -1;
    bool keep = false;
    ~Temporary() {
      if (fd >= 0) ::close(fd);
      if (fd >= 0 || !keep) ::unlink(name.c_str());
    }
  } tmp;
  for (int attempt = 0;; ++attempt) {
    const std::uint64_t r = (static_cast<std::uint64_t>(rd()) << 32) ^ static_cast<std::uint64_t>(rd());
    char rnd[17];
    std::snprintf(rnd, sizeof rnd, "%016llx", static_cast<unsigned long long>(r));
    std::string name =
        path + ".tmp-" + std::to_string(static_cast<long long>(::getpid())) + "-" + std::to_string(attempt) + "-" + rnd;
    const int fd = ::open(name.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    const int err = errno;  // before anything else can touch errno
    if (fd >= 0) {
      tmp.name = std::move(name);  // no-throw (moved into an empty string)
      tmp.fd = fd;
      break;
    }
    if (err != EEXIST || attempt >= 100) {
      tmp.keep = true;  // nothing was created
      fail("cannot create '" + name + "' for writing '" + path + "'", err);
    }
  }
  const auto write = [&](const char* p, std::size_t left) {
    while (left > 0) {
      const ::ssize_t w = ::write(tmp.fd, p, left);
      if (w < 0) {
        const int err = errno;
        if (err == EINTR) continue;
        fail("write to '" + tmp.name + "' (saving '" + path + "') failed", err);
      }
      p += w;
      left -= static_cast<std::size_t>(w);
    }
  };
  produce(write);
  if (::fsync(tmp.fd) != 0) {
    const int err = errno;
    fail("fsync of '" + tmp.name + "' (saving '" + path + "') failed", err);
  }
  const int closed = ::close(tmp.fd);
  const int close_err = errno;
  tmp.fd = -1;
  if (closed != 0) fail("close of '" + tmp.name + "' (saving '" + path + "') failed", close_err);
  if (::rename(tmp.name.c_str(), path.c_str()) != 0) {
    const int err = errno;
    fail("cannot rename '" + tmp.name + "' to '" + path + "'", err);
  }
  tmp.keep = true;  // renamed: it is the target now (nothing below allocates unless it fails)
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd < 0) {
    const int err = errno;
    fail("saved '" + path + "' but cannot open its directory '" + dir + "' to fsync it", err);
  }
  const int synced = ::fsync(dfd);
  const int err = errno;
  ::close(dfd);
  if (synced != 0 && err != EINVAL)  // EINVAL: the file system cannot sync directories
    fail("saved '" + path + "' but fsync of its directory '" + dir + "' failed", err);
}

inline void write_file_atomic(const std::string& path, const std::string& text) {
  write_file_atomic_streamed(path, [&](const auto& write) { write(text.data(), text.size()); });
}

}  // namespace io
REGIONMEM_END_NAMESPACE
