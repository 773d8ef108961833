#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Checks of the tree itself that the test command runs (bash scripts/check_tree.sh; exit 1 on a
# finding, each listed as file:line):
#   - no merge-conflict marker (a line starting with <<<<<<<, ======= alone, |||||||, >>>>>>>) in
#     any tracked file;
#   - no development history in the code and the docs ("this round", "issue N") under include/,
#     examples/, python/, docs/ and the README: comments say what the code guarantees;
#   - no function over 80 lines in include/, python/src/ or examples/hosts/
#     (scripts/function_length.py; the ones still longer are listed in scripts/long_functions.txt
#     and may not grow).
set -euo pipefail
cd "$(dirname "$0")/.."
status=0
if git grep -n -I -E '^(<<<<<<<( |$)|=======$|\|\|\|\|\|\|\|( |$)|>>>>>>>( |$))' -- . ':!scripts/check_tree.sh'; then
  echo "check_tree.sh: merge-conflict markers above" >&2
  status=1
fi
if git grep -n -I -i -E 'this round|issue [0-9]' -- include examples python docs README.md; then
  echo "check_tree.sh: development history above (\"this round\", \"issue N\")" >&2
  status=1
fi
mapfile -t sources < <(git ls-files 'include/*.hpp' 'python/src/*.cpp' 'python/src/*.hpp' 'examples/hosts/*.cpp' \
  'examples/hosts/*.hpp')
if ! python3 scripts/function_length.py --known=scripts/long_functions.txt "${sources[@]}"; then
  echo "check_tree.sh: functions over 80 lines above (split them into named steps)" >&2
  status=1
fi
if [ "$status" -eq 0 ]; then
  echo "check_tree.sh: no conflict marker, no history in code or docs, no function over 80 lines" \
    "($(grep -c '^[^#]' scripts/long_functions.txt) listed exceptions left)"
fi
exit "$status"
