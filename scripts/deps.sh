#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Installs the Debian packages regionmem's build, tests and demo need, when any is missing.
# Usage: bash scripts/deps.sh [--core] [extra-package ...]
#   --core: only what the library and its C++ programs need (the demo); without it also the optional
#   components' packages the test command builds and tests (SQLite, Python + torch, MRPT).
# libmrpt-slam-dev + libmrpt-graphslam-dev (MRPT 2.5) are the host of examples/hosts/mrpt_graphslam
# (optional for the library; the build skips the host without them). On a fresh Debian 12 they are
# 221 packages, 102 MB of archives, 384 MB installed; the install took 51 s here with 77 MB of
# them already in the apt cache (docs/hosts.md).
set -euo pipefail
# The Python bindings (REGIONMEM_PYTHON) and their tests: pybind11, the interpreter's headers, numpy,
# pytest, matplotlib (examples/python), torch (the PyTorch round trip) and mypy (stubtest checks the
# type stubs against the module); about 122 MB of archives, mypy 7.4 MB more (with --no-install-recommends).
# pkg-config: the pkg-config consumer tests (libeigen3-dev depends on it on Debian 12; named here
# because the tests call it). cmake brings cpack, dpkg brings dpkg-deb (the .deb tests).
core=(g++ cmake make pkg-config libeigen3-dev nlohmann-json3-dev catch2 librapidcheck-dev clang-format-14)
if [ "${1:-}" = "--core" ]; then
  shift
  packages=("${core[@]}" "$@")
else
  packages=("${core[@]}" libsqlite3-dev
    pybind11-dev python3-dev python3-numpy python3-pytest python3-matplotlib python3-torch python3-mypy
    libmrpt-slam-dev libmrpt-graphslam-dev "$@")
fi
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "regionmem: installing missing packages: ${missing[*]}" >&2
  sudo_cmd=()
  if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
