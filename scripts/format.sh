#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# clang-format (.clang-format at the top level) over the library headers:
#   bash scripts/format.sh          # check: fails listing the files clang-format would change
#   bash scripts/format.sh --fix    # rewrite them in place
# Covers every header under include/ (examples/ and tests/ are not checked).
# Uses clang-format-14 (the Debian package; scripts/deps.sh installs it) or clang-format.
set -euo pipefail
cd "$(dirname "$0")/.."
fmt="$(command -v clang-format-14 || command -v clang-format || true)"
if [ -z "$fmt" ]; then echo "format.sh: clang-format-14 not found" >&2; exit 2; fi
mapfile -t files < <(git ls-files --cached --others --exclude-standard 'include/*.hpp')  # new headers too
if [ "${1:-}" = "--fix" ]; then
  "$fmt" -i "${files[@]}"
else
  "$fmt" --dry-run --Werror "${files[@]}"
  echo "format.sh: ${#files[@]} headers formatted as .clang-format says"
fi
