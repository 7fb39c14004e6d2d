#!/usr/bin/env bash
# The test command of the README: every test of the workspace (debug build).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo test --workspace --all-targets
# After the build, which has fetched every dependency's manifest.
scripts/msrv.sh
