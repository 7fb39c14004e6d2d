#!/usr/bin/env bash
# Map-contract benchmarks (criterion, release): delta ops/s, queries on 10,000 regions,
# codec time, and encoded sizes (postcard against JSON, printed first).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo bench -p semantic-map --bench map_bench -- "$@"
