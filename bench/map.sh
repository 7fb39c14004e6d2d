#!/usr/bin/env bash
# Map-contract benchmarks (criterion, release): delta ops/s, queries on 10,000 regions,
# codec time, and encoded sizes against JSON and bincode (printed first).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo bench -p mapping --bench map_bench -- "$@"
