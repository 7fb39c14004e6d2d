#!/usr/bin/env bash
# UAV mapping benchmarks (criterion, release): time per 1300×1300 mask and per footprint.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo bench -p mapping --bench uav_bench -- "$@"
