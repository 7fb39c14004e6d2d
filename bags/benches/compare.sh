#!/usr/bin/env bash
# Side-by-side decode benchmark in one run: Rust `bags` (release) and Python mcap + mcap-ros2-support
# on the same shared bags, then the speed-up per bag.
set -euo pipefail
cd "$(dirname "$0")/../.."
out=$(mktemp)
cargo bench -p bags --bench decode 2>/dev/null | grep '^{' >"$out"
python3 bags/benches/py_decode.py ../shared/data/bags >>"$out"
cat "$out"
python3 - "$out" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
rust = {r["bag"]: r for r in rows if r["impl"] == "rust-bags"}
for r in rows:
    if r["impl"] == "python-mcap-ros2" and r["bag"] in rust:
        x = rust[r["bag"]]
        print(f'{r["bag"]:40s} rust {x["msgs_per_s"]:>10,} msg/s {x["mb_per_s"]:>8} MB/s | python {r["msgs_per_s"]:>8,} msg/s {r["mb_per_s"]:>7} MB/s | speed-up {r["seconds"] / x["seconds"]:.1f}x')
PY
rm -f "$out"
