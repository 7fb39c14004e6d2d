#!/usr/bin/env bash
# Simulator speed (release, criterion): ray-casting cost per LiDAR scan and RGB-D frame, and
# simulated seconds per wall second for one robot and for four robots at once (all sensors,
# no bag writing); then `sim record` speed with bag writing. Prints a summary table.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo bench -p sim --bench sim_bench -- --noplot "$@"
python3 - <<'PY'
import json, os
root = "target/criterion"
def mean(group, name):
    p = os.path.join(root, group, name, "new", "estimates.json")
    return json.load(open(p))["mean"]["point_estimate"] / 1e9
rows = [
    ("LiDAR scan (16x512 rays + 720-beam 2D scan)", mean("raycast", "lidar_scan_16x512_plus_2d_720"), None),
    ("RGB-D frame (80x60) + detections", mean("raycast", "rgbd_frame_80x60_and_detections"), None),
    ("1 s simulated, 1 robot (Jackal)", mean("step_1s", "1_robot_jackal"), 1.0),
    ("1 s simulated, 4 robots (Jackal, Husky, Spot, UAV)", mean("step_1s", "4_robots_jackal_husky_spot_uav"), 1.0),
    ("load triage_park world", mean("world", "load_triage_park"), None),
    ("truth map of triage_park", mean("world", "truth_map_triage_park"), None),
]
print("\n| what | wall time | simulated s / wall s |\n| --- | --- | --- |")
for what, t, sim in rows:
    rt = f"{sim / t:.0f}x" if sim else ""
    print(f"| {what} | {t*1e3:.2f} ms | {rt} |")
PY
cargo build --release -p sim -q
tmp=$(mktemp -d)
for r in jackal husky spot uav; do
  ./target/release/sim record --world triage_park --robot "$r" --duration 60 --seed 1 --out "$tmp/$r.mcap" 2>&1 >/dev/null
done
rm -rf "$tmp"
