#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Runs docs/getting-started.md (ctest case package_getting_started): every fenced block of the page
# is taken from the page itself and compiled or run, so the page cannot drift from what works.
# Each block is announced by the line right above its opening fence:
#   <!-- checked: install-deb -->     run in a copy of the library's sources (CMakeLists.txt, cmake/,
#                                     include/, LICENSE); `sudo apt install X.deb` extracts X into a
#                                     temporary root instead of /usr, after checking its Depends are
#                                     installed
#   <!-- checked: install-prefix -->  run in the same copy with HOME set to a temporary folder; what it
#                                     installs must be file for file what the .deb holds (but for
#                                     Debian's copyright file)
#   <!-- checked: file NAME -->       written to the consumer folder (a fresh temporary folder,
#                                     no source tree in reach) as NAME
#   <!-- checked: run -->             run in the consumer folder against the extracted package
#                                     (CMAKE_PREFIX_PATH and PKG_CONFIG_PATH name the root's /usr,
#                                     as an install into /usr needs neither)
#   <!-- checked: output -->          every line must be a line of the output of each run block since
#                                     the previous output block
# An unannounced block, an unknown announcement or a page without blocks fails.
# Usage: getting_started.sh SOURCE_DIR PAGE
set -euo pipefail
src="$(cd "$1" && pwd)" page="$2"

fail() {
  echo "FAIL: $*" >&2
  exit 1
}

work="$(mktemp -d "${TMPDIR:-/tmp}/regionmem-getting-started.XXXXXX")"
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/blocks" "$work/source" "$work/consumer" "$work/root" "$work/home"

# Split the page into blocks: blocks/NN.tag (the announcement) and blocks/NN (the text).
awk -v dir="$work/blocks" '
  function fail(msg) { print "FAIL: " FILENAME ":" NR ": " msg > "/dev/stderr"; bad = 1; exit 1 }
  inblock && /^```/ { inblock = 0; close(out); next }
  inblock { print > out; next }
  /^```/ {
    if (tag == "") fail("a code block without a <!-- checked: ... --> line right above it")
    n++; out = sprintf("%s/%02d", dir, n)
    print tag > (out ".tag"); close(out ".tag")
    printf "" > out
    inblock = 1; tag = ""; next
  }
  /^<!-- checked: .* -->$/ { tag = $0; sub(/^<!-- checked: /, "", tag); sub(/ -->$/, "", tag); next }
  { tag = "" }
  END { if (bad) exit 1; if (inblock) fail("unterminated code block"); if (n == 0) fail("no code block") }
' "$page"

cp -r "$src/CMakeLists.txt" "$src/cmake" "$src/include" "$src/LICENSE" "$work/source/"

# What `sudo apt install ./X.deb` does here: check X's Depends are installed, extract X into the root.
cat >"$work/preamble.sh" <<'EOF'
sudo() { "$@"; }
apt() {
  [ "$1" = install ] || { echo "apt stand-in: only 'apt install FILE.deb'" >&2; return 1; }
  shift
  local deb dep
  for deb in "$@"; do
    [ -f "$deb" ] || { echo "apt stand-in: no such package file: $deb" >&2; return 1; }
    for dep in $(dpkg-deb -f "$deb" Depends | sed 's/([^)]*)//g; s/,/ /g'); do
      [ "$(dpkg-query -W -f='${Status}' "$dep" 2>/dev/null)" = "install ok installed" ] ||
        { echo "apt stand-in: dependency $dep is not installed" >&2; return 1; }
    done
    dpkg-deb -x "$deb" "$REGIONMEM_TEST_ROOT"
    echo "apt stand-in: $(dpkg-deb -f "$deb" Package) $(dpkg-deb -f "$deb" Version) extracted into $REGIONMEM_TEST_ROOT"
  done
}
EOF

export REGIONMEM_TEST_ROOT="$work/root"
blocks=0 runs=0
unchecked=()
for tagfile in "$work"/blocks/*.tag; do
  block="${tagfile%.tag}"
  tag="$(cat "$tagfile")"
  blocks=$((blocks + 1))
  echo "== block $(basename "$block"): $tag"
  case "$tag" in
  install-deb)
    (cd "$work/source" && bash -euo pipefail -c 'source "$1"; source "$2"' _ "$work/preamble.sh" "$block") ||
      fail "the install-deb block failed"
    [ -f "$work/root/usr/include/regionmem/regionmem.hpp" ] || fail "the install-deb block installed no package"
    ;;
  install-prefix)
    (cd "$work/source" && HOME="$work/home" bash -euo pipefail -c 'source "$1"' _ "$block") ||
      fail "the install-prefix block failed"
    [ -d "$work/root/usr" ] || fail "install-prefix before install-deb: nothing to compare with"
    (cd "$work/root/usr" && find . -type f | grep -vx './share/doc/libregionmem-dev/copyright' | sort) >"$work/deb.files"
    (cd "$work/home/.local" && find . -type f | sort) >"$work/prefix.files"
    diff "$work/deb.files" "$work/prefix.files" || fail "cmake --install and the .deb install different files"
    while read -r f; do
      cmp -s "$work/root/usr/$f" "$work/home/.local/$f" || fail "$f differs between cmake --install and the .deb"
    done <"$work/deb.files"
    echo "cmake --install wrote the $(wc -l <"$work/deb.files") files of the .deb (but its copyright file), byte for byte"
    ;;
  file\ *)
    name="${tag#file }"
    [ -n "$name" ] && [ "${name#*/}" = "$name" ] || fail "bad file name '$name'"
    [ ! -e "$work/consumer/$name" ] || fail "two blocks write $name"
    cp "$block" "$work/consumer/$name"
    ;;
  run)
    runs=$((runs + 1))
    (cd "$work/consumer" && CMAKE_PREFIX_PATH="$work/root/usr" PKG_CONFIG_PATH="$work/root/usr/share/pkgconfig" \
      bash -euo pipefail "$block") 2>&1 | tee "$work/output.$runs" || fail "the run block failed"
    unchecked+=("$work/output.$runs")
    ;;
  output)
    [ "${#unchecked[@]}" -gt 0 ] || fail "an output block without a run block before it"
    for out in "${unchecked[@]}"; do
      while IFS= read -r line; do
        [ -z "$line" ] || grep -qxF -- "$line" "$out" || fail "a run printed no line '$line'"
      done <"$block"
    done
    echo "the output of ${#unchecked[@]} run block(s) as the page shows it"
    unchecked=()
    ;;
  *) fail "unknown announcement '$tag'" ;;
  esac
done
[ "$runs" -gt 0 ] || fail "no run block"
[ "${#unchecked[@]}" -eq 0 ] || fail "the last run block's output is not shown (no output block after it)"
echo "getting-started: $blocks blocks checked"
