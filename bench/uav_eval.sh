#!/usr/bin/env bash
# UAV road graph on the real SpaceNet Las Vegas scene, both variants (release):
# writes OUT/{paper,skeleton}/{map.json,overlay.png,deltas.json,metrics.json} and prints
# the figures; then runs the ignored full-evaluation test. OUT defaults to target/uav_eval.
set -euo pipefail
cd "$(dirname "$0")/.."
D=../shared/data/aerial
OUT=${1:-target/uav_eval}
for f in spacenet_vegas_pan.tif spacenet_vegas_road_mask.tif spacenet_vegas_roads.geojson; do
  [ -e "$D/$f" ] || { echo "uav_eval: $D/$f is absent; nothing to evaluate" >&2; exit 0; }
done
cargo build --release -p mapping --bin mapping
for v in skeleton paper; do
  echo "== $v"
  target/release/mapping uav-fly --image "$D/spacenet_vegas_pan.tif" --mask "$D/spacenet_vegas_road_mask.tif" \
    --gsd 0.3 --altitude 120 --variant "$v" --truth "$D/spacenet_vegas_roads.geojson" --out "$OUT/$v"
done
cargo test --release -p mapping --test uav_real -- --ignored --nocapture
