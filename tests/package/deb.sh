#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The Debian package and the pkg-config files, tested the way a consumer meets them (ctest cases
# package_deb*, package_pkgconfig; tests/CMakeLists.txt). Every consumer is copied into a fresh
# folder under the system's temporary folder and sees only the installed package: the checks fail
# when a regionmem header would come from anywhere else.
#   deb.sh build CPACK_CONFIG STATE            cpack -G DEB; check the control fields and the file
#                                              list; extract the package into a temporary root; its
#                                              path is written to STATE
#   deb.sh cmake STATE CONSUMER CXX [--configure-only] [ARGS...]
#                                              configure, build and run the CMake consumer project
#                                              CONSUMER against <root>/usr (ARGS: extra -D options)
#   deb.sh cmake-fail STATE CONSUMER CXX MESSAGE [ARGS...]
#                                              the same configure must fail, printing MESSAGE
#   deb.sh pkgconfig PREFIX CONSUMER CXX       build CONSUMER/main.cpp with the flags of
#                                              `pkg-config --cflags regionmem` from PREFIX/share/pkgconfig
#                                              (PREFIX: a folder, or @STATE for <root>/usr) and run it
#   deb.sh clean STATE                         remove the temporary root
set -euo pipefail

fail() {
  echo "FAIL: $*" >&2
  exit 1
}

# root_of STATE: the extracted package's root folder.
root_of() {
  [ -s "$1" ] || fail "no extracted package ($1 missing: run package_deb first)"
  cat "$1"
}

# expect_field DEB FIELD VALUE: the control field FIELD of DEB is exactly VALUE.
expect_field() {
  local got
  got="$(dpkg-deb -f "$1" "$2")"
  [ "$got" = "$3" ] || fail "$2 is '$got', expected '$3'"
  echo "control: $2: $got"
}

mode="$1"
shift
case "$mode" in
build)
  config="$1" state="$2"
  bash "$0" clean "$state"  # a root left by an earlier run that was not cleaned up
  out="$(dirname "$state")/deb"
  rm -rf "$out"
  mkdir -p "$out"
  cpack --config "$config" -G DEB -B "$out" >"$out/cpack.log" 2>&1 || { cat "$out/cpack.log"; fail "cpack -G DEB"; }
  debs=("$out"/*.deb)
  [ "${#debs[@]}" -eq 1 ] && [ -f "${debs[0]}" ] || fail "expected one .deb in $out, found: ${debs[*]}"
  deb="${debs[0]}"
  version="$(sed -n 's/^#define REGIONMEM_VERSION_STRING "\(.*\)"$/\1/p' "$(dirname "$0")/../../include/regionmem/version.hpp")"
  [ "$(basename "$deb")" = "libregionmem-dev_${version}-1_all.deb" ] || fail "package file name $(basename "$deb")"
  echo "package: $(basename "$deb"), $(stat -c %s "$deb") bytes"
  expect_field "$deb" Package libregionmem-dev
  expect_field "$deb" Version "${version}-1"
  expect_field "$deb" Architecture all
  expect_field "$deb" Section libdevel
  expect_field "$deb" Depends "libeigen3-dev (>= 3.4), nlohmann-json3-dev (>= 3.11)"
  [ -n "$(dpkg-deb -f "$deb" Maintainer)" ] || fail "no Maintainer"
  [ -n "$(dpkg-deb -f "$deb" Description)" ] || fail "no Description"
  # dpkg-deb -I prints the same fields (the command a packager runs).
  info="$(dpkg-deb -I "$deb")"
  grep -qx " Depends: libeigen3-dev (>= 3.4), nlohmann-json3-dev (>= 3.11)" <<<"$info" || fail "dpkg-deb -I shows no such Depends"
  # Contents: every public header, the CMake package, the pkg-config file; nothing compiled.
  dpkg-deb -c "$deb" | awk '{print $NF}' | sed 's|^\./|/|' >"$out/contents.txt"
  for f in /usr/include/regionmem/regionmem.hpp /usr/include/regionmem/version.hpp \
    /usr/share/cmake/regionmem/regionmemConfig.cmake /usr/share/cmake/regionmem/regionmemConfigVersion.cmake \
    /usr/share/cmake/regionmem/regionmemTargets.cmake /usr/share/pkgconfig/regionmem.pc \
    /usr/share/doc/libregionmem-dev/copyright; do
    grep -qx "$f" "$out/contents.txt" || fail "$f is not in the package"
  done
  headers_in_tree="$(cd "$(dirname "$0")/../../include" && find regionmem -name '*.hpp' | wc -l)"
  headers_in_deb="$(grep -c '^/usr/include/regionmem/.*\.hpp$' "$out/contents.txt")"
  [ "$headers_in_deb" -eq "$headers_in_tree" ] || fail "$headers_in_deb headers in the package, $headers_in_tree in include/"
  if grep -E '\.(so|a|o|py)$|/lib/|/bin/' "$out/contents.txt"; then fail "compiled or Python files in the package (above)"; fi
  echo "contents: $(grep -vc '/$' "$out/contents.txt") files, $headers_in_deb headers"
  root="$(mktemp -d "${TMPDIR:-/tmp}/regionmem-deb-root.XXXXXX")"
  dpkg-deb -x "$deb" "$root"
  echo "$root" >"$state"
  echo "extracted into $root"
  ;;
cmake)
  state="$1" consumer="$2" cxx="$3"
  shift 3
  build=1
  if [ "${1:-}" = "--configure-only" ]; then
    build=0
    shift
  fi
  root="$(root_of "$state")"
  work="$(mktemp -d "${TMPDIR:-/tmp}/regionmem-consumer.XXXXXX")"
  trap 'rm -rf "$work"' EXIT
  cp -r "$consumer" "$work/src"
  cmake -S "$work/src" -B "$work/build" -DCMAKE_CXX_COMPILER="$cxx" -DREGIONMEM_CONSUME=find_package \
    -DCMAKE_PREFIX_PATH="$root/usr" -DREGIONMEM_EXPECT_PREFIX="$root/usr" "$@"
  if [ "$build" -eq 1 ]; then
    cmake --build "$work/build"
    "$work/build/consumer"
  fi
  ;;
cmake-fail)
  state="$1" consumer="$2" cxx="$3" expect="$4"
  shift 4
  root="$(root_of "$state")"
  work="$(mktemp -d "${TMPDIR:-/tmp}/regionmem-consumer.XXXXXX")"
  trap 'rm -rf "$work"' EXIT
  cp -r "$consumer" "$work/src"
  if cmake -S "$work/src" -B "$work/build" -DCMAKE_CXX_COMPILER="$cxx" -DREGIONMEM_CONSUME=find_package \
    -DCMAKE_PREFIX_PATH="$root/usr" "$@" >"$work/log" 2>&1; then
    cat "$work/log"
    fail "the consumer's configure succeeded"
  fi
  cat "$work/log"
  grep -qF "$expect" "$work/log" || fail "configure failed without '$expect'"
  echo "configure failed as expected: $expect"
  ;;
pkgconfig)
  prefix="$1" consumer="$2" cxx="$3"
  case "$prefix" in @*) prefix="$(root_of "${prefix#@}")/usr" ;; esac
  work="$(mktemp -d "${TMPDIR:-/tmp}/regionmem-consumer.XXXXXX")"
  trap 'rm -rf "$work"' EXIT
  cp "$consumer/main.cpp" "$work/"
  export PKG_CONFIG_PATH="$prefix/share/pkgconfig"
  pkg-config --exists --print-errors regionmem || fail "pkg-config does not find regionmem in $PKG_CONFIG_PATH"
  [ "$(pkg-config --modversion regionmem)" = "$(sed -n 's/^Version: //p' "$prefix/share/pkgconfig/regionmem.pc")" ] ||
    fail "pkg-config --modversion regionmem"
  read -ra cflags <<<"$(pkg-config --cflags regionmem)"
  echo "pkg-config --cflags regionmem: ${cflags[*]}"
  # The include folder is the prefix's (relocated through ${pcfiledir}), Eigen's comes from eigen3.pc.
  inc="$(cd "$prefix/include" && pwd -P)"
  found=0
  for f in "${cflags[@]}"; do
    case "$f" in -I*) [ "$(cd "${f#-I}" 2>/dev/null && pwd -P)" = "$inc" ] && found=1 ;; esac
    case "$f" in -std=*) fail "the exported flags force a standard: $f" ;; esac
  done
  [ "$found" -eq 1 ] || fail "no -I for $inc in the flags"
  case " ${cflags[*]} " in *" -I/usr/include/eigen3 "*) ;; *) fail "no Eigen include folder (Requires: eigen3)" ;; esac
  cd "$work"
  # Every regionmem header the program includes must come from the prefix.
  "$cxx" -std=c++20 "${cflags[@]}" -M -MF deps.txt -MT main.o main.cpp
  tr ' \\' '\n\n' <deps.txt | grep '/regionmem/' | sort -u >regionmem_headers.txt
  [ -s regionmem_headers.txt ] || fail "the program includes no regionmem header?"
  while read -r h; do
    [ -f "$h" ] || continue
    case "$(cd "$(dirname "$h")" && pwd -P)/" in "$inc"/*) ;; *) fail "header outside the prefix: $h" ;; esac
  done <regionmem_headers.txt
  echo "$(wc -l <regionmem_headers.txt) regionmem headers, all under $inc"
  "$cxx" -std=c++20 "${cflags[@]}" main.cpp -o consumer
  ./consumer
  # The store's module, when installed: regionmem's flags plus SQLite's; its header resolves and a
  # program links with them (preprocessing and one tiny link: no instantiation).
  if [ -f "$prefix/share/pkgconfig/regionmem-sqlite-store.pc" ]; then
    read -ra store <<<"$(pkg-config --cflags --libs regionmem-sqlite-store)"
    echo "pkg-config --cflags --libs regionmem-sqlite-store: ${store[*]}"
    case " ${store[*]} " in *" -lsqlite3 "*) ;; *) fail "regionmem-sqlite-store does not link SQLite" ;; esac
    printf '#include <regionmem/io/sqlite_store.hpp>\n' >store_header.cpp
    "$cxx" -std=c++20 "${store[@]}" -E store_header.cpp -o /dev/null
    printf '#include <sqlite3.h>\nint main() { return sqlite3_libversion_number() > 0 ? 0 : 1; }\n' >store_link.cpp
    "$cxx" store_link.cpp "${store[@]}" -o store_link
    ./store_link
    echo "regionmem-sqlite-store: header found, SQLite linked"
  fi
  ;;
clean)
  state="$1"
  if [ -s "$state" ]; then
    root="$(cat "$state")"
    case "$root" in */regionmem-deb-root.*) rm -rf "$root" ;; esac
    rm -f "$state"
  fi
  ;;
*) fail "unknown mode $mode" ;;
esac
