#!/usr/bin/env bash
# Side-by-side decode benchmark in one run: Rust `bags` (release) and Python mcap + mcap-ros2-support
# on the same shared bags. The two sides alternate for BAGS_BENCH_ROUNDS rounds (default 3), each
# round taking the best of BAGS_BENCH_RUNS runs, so that load from other work on the machine hits
# both; the best time per side and bag is kept, then the speed-up is printed.
set -euo pipefail
cd "$(dirname "$0")/../.."
rounds=${BAGS_BENCH_ROUNDS:-3}
out=$(mktemp)
cargo bench -p bags --bench decode --no-run 2>/dev/null
for _ in $(seq "$rounds"); do
  cargo bench -p bags --bench decode 2>/dev/null | grep '^{' >>"$out"
  python3 bags/benches/py_decode.py ../shared/data/bags >>"$out"
done
python3 - "$out" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
best = {}
for r in rows:
    k = (r["impl"], r["bag"])
    if k not in best or r["seconds"] < best[k]["seconds"]:
        best[k] = r
for k in sorted(best):
    print(json.dumps(best[k]))
for (impl, bag), r in sorted(best.items()):
    if impl != "python-mcap-ros2" or ("rust-bags", bag) not in best:
        continue
    x = best[("rust-bags", bag)]
    print(f'{bag:40s} rust {x["msgs_per_s"]:>10,} msg/s {x["mb_per_s"]:>9} MB/s | python {r["msgs_per_s"]:>8,} msg/s {r["mb_per_s"]:>7} MB/s | speed-up {r["seconds"] / x["seconds"]:.1f}x')
PY
rm -f "$out"
