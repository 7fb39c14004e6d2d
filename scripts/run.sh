#!/usr/bin/env bash
# The README's main job on the built-in default: set up a fresh machine, build, and run the
# demo — the simulated triage park, a basestation and four agents (spot, husky, jackal, uav)
# as separate processes over zenoh on 127.0.0.1, the paper's triage mission with the offline
# planner (an OpenAI-compatible endpoint in SPINE_LLM_BASE_URL is used instead when set).
# It ends with the mission answer, demo_out/map.png and demo_out/run.mcap (Foxglove).
# Arguments go to `basestation demo` (e.g. `scripts/run.sh --short`, or a mission text).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
. scripts/ort_env.sh
cargo build -q -p basestation -p agent --bins
./target/debug/basestation demo "$@"
