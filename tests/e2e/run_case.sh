#!/usr/bin/env bash
# Runs one end-to-end case in a fresh scratch directory $WORK with the helpers
# of lib.sh loaded. Usage: run_case.sh CASE.sh
set -euo pipefail
case_script=$1
rm -rf "$WORK" && mkdir -p "$WORK" && cd "$WORK"
# shellcheck source=lib.sh
source "$(dirname "$case_script")/lib.sh"
source "$case_script"
echo "PASS $(basename "$case_script")"
