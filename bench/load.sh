#!/usr/bin/env bash
# Load: 50 simulated agents (real agent::Agent + SimRobot + LiDAR mapper,
# each its own zenoh session, in one process) stream deltas to one real `basestation run`
# process (release build) for 10 minutes of sim time; the basestation's --lag-log gives the
# creation-to-application lag of every batch, printed as p50/p99 per sim minute.
# Usage: bench/load.sh [open|secure]   (env LOAD_AGENTS, LOAD_SIM_SECONDS, LOAD_RATIO,
#        LOAD_THREADS, LOAD_JSON, LOAD_MAP_EVERY override the defaults 50, 600, 2, 2, -, 30)
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-open}" in
  open) export LOAD_SECURE=0 ;;
  secure) export LOAD_SECURE=1 ;;
  *) echo "usage: bench/load.sh [open|secure]" >&2; exit 2 ;;
esac
cargo bench -p integration-tests --bench load
