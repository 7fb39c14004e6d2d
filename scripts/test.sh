#!/usr/bin/env bash
# The test command of the README: every test of the workspace (debug build).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
. scripts/ort_env.sh
# Where the real data is laid out (CI, the developers' machines), a test that cannot find it
# fails instead of skipping.
if [ -d ../shared/data ]; then
  export SPINE_REQUIRE_DATA=1
fi
cargo test --workspace --all-targets
# After the build, which has fetched every dependency's manifest.
scripts/msrv.sh
