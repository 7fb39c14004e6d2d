#!/usr/bin/env bash
# The README's main job on a built-in default: set up, build, and inspect the paper's
# triage-mission prior map (until the mission demo lands, the main job is the map tool).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo build -q -p mapping
./target/debug/mapping map-info "${1:-maps/triage_prior.json}"
