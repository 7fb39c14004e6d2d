#!/usr/bin/env bash
# Agent CPU / memory (idle and while mapping) and delta latency on loopback.
# Usage: bench/agent_bench.sh [seconds per phase, default 20]
set -euo pipefail
cd "$(dirname "$0")/.."
export AGENT_BENCH_SECONDS="${1:-20}"
cargo build --release -p agent --bin agent
cargo bench -p agent --bench agent_bench
