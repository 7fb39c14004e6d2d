#!/usr/bin/env bash
# The whole onboard pipeline (mapping::pipeline) on one core, side by side with the data's
# real time: KITTI 124k-point clouds at 10 Hz + 640x480 7-Scenes RGB-D at 5 Hz, YOLOX on every
# frame due, and the Python onnxruntime YOLOX reference on the same frame and core.
# Usage: bench/onboard.sh [SECONDS_OF_DATA]   (default 20)
set -euo pipefail
cd "$(dirname "$0")/.."
export SECONDS_OF_DATA="${1:-20}"
cargo bench -p mapping --bench onboard --no-run
bin=$(ls -t target/release/deps/onboard-* | grep -v '\.d$' | head -1)
taskset -c 0 "$bin" --bench
