#!/usr/bin/env bash
# UGV mapping benchmarks, side by side in one run (release build):
#  1. ground segmentation per cloud (6 KITTI scans, the nuScenes sweep) against Patchwork++
#     (PyPI pypatchworkpp, installed here), both pinned to one core: time and agreement;
#  2. whole-bag mapping of aces.mcap and fr079.mcap against the bags' real time, peak RSS,
#     and the delta stream in encoded bytes per second of bag time against the raw scans.
# Outputs go to ${UGV_BENCH_OUT:-target/ugv_bench}. Also: the whole-bag checks as tests,
#   cargo test --release -p mapping --test ugv_real -- --ignored --nocapture
set -euo pipefail
cd "$(dirname "$0")/.."
out=${UGV_BENCH_OUT:-target/ugv_bench}
data=../shared/data
mkdir -p "$out"
tgt=${CARGO_TARGET_DIR:-target}
python3 -c "import pypatchworkpp" 2>/dev/null || python3 -m pip install -q pypatchworkpp==1.4.1
one_core="taskset -c 0"
command -v taskset >/dev/null || one_core=""

cargo build --release -p mapping --bin mapping
cargo bench -p mapping --bench ugv_ground --no-run
bench_bin=$(ls -t "$tgt"/release/deps/ugv_ground-* | grep -v '\.d$' | head -1)

echo "== ground segmentation (one core) =="
"$bench_bin" --export "$out/clouds"
clouds=()
for k in 0 1 2 3 4 5; do clouds+=("$data/lidar/kitti/00000$k.bin:1.723"); done
[ -f "$out/clouds/nuscenes.bin" ] && clouds+=("$out/clouds/nuscenes.bin:1.84")
OMP_NUM_THREADS=1 UGV_REPS=${UGV_REPS:-20} $one_core python3 bench/ugv_ground.py "$out/pwpp" "${clouds[@]}"
$one_core "$bench_bin" --bench --compare "$out/pwpp" | tee "$out/ground.txt"

echo "== whole-bag mapping =="
for bag in aces fr079; do
  [ -f "$data/bags/$bag.mcap" ] || { echo "SKIP: $data/bags/$bag.mcap is missing"; continue; }
  "$tgt"/release/mapping map-bag "$data/bags/$bag.mcap" --out "$out/$bag" --profile profiles/jackal.json
done
for bag in kitti_00_000000-000005 nuscenes_one_sweep_six_cameras; do
  [ -f "$data/bags/$bag.mcap" ] || continue
  "$tgt"/release/mapping map-bag "$data/bags/$bag.mcap" --out "$out/$bag" --profile profiles/husky_outdoor.json
done
python3 - "$out" <<'PY'
import json, os, sys
out = sys.argv[1]
print(f"{'bag':<32} {'bag s':>8} {'map s':>7} {'x real':>7} {'RSS MB':>7} {'delta B/s':>9} {'scan B/s':>9} {'regions':>7} {'edges':>6} {'comp':>5}")
for bag in ["aces", "fr079", "kitti_00_000000-000005", "nuscenes_one_sweep_six_cameras"]:
    p = os.path.join(out, bag, "summary.json")
    if not os.path.exists(p):
        continue
    s = json.load(open(p)); e = s["evaluation"]
    print(f"{bag:<32} {s['bag_duration_s']:>8.1f} {s['mapping_s']:>7.2f} {s['realtime_factor']:>7.0f} "
          f"{s['peak_rss_mb']:>7.1f} {s['delta_wire_bytes_per_s']:>9.1f} {s['raw_scan_bytes_per_s']:>9.0f} "
          f"{e['regions']:>7} {e['edges']:>6} {e['components']:>5}")
PY
