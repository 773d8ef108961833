#!/bin/sh
# SPDX-License-Identifier: BSD-3-Clause
# ctest wrapper of a data-backed case: `if_data.sh PATH... -- PROGRAM ARGS...` runs the program
# when every PATH exists, and otherwise prints which is missing and exits 77, which the case's
# SKIP_RETURN_CODE turns into "skipped" (never "passed").
while [ "$#" -gt 0 ] && [ "$1" != "--" ]; do
  if [ ! -e "$1" ]; then
    echo "skipped: data not found: $1 (set REGIONMEM_DATA_DIR)"
    exit 77
  fi
  shift
done
[ "$#" -gt 0 ] && shift
exec "$@"
