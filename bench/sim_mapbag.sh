#!/usr/bin/env bash
# The simulator's bags, checked end to end (release builds):
#  1. records a bag of each platform on a built-in world (default triage_park, 180 s, seed 1),
#  2. opens every bag with the Python mcap + mcap-ros2-support readers (decoding all messages),
#  3. runs `mapping map-bag` on the Jackal's and the Husky's bags and checks the region graph
#     against the truth (`sim check-map`: regions off traversable terrain, route coverage),
#  4. records one bag twice with the same seed and compares the bytes.
# Usage: bench/sim_mapbag.sh [WORLD] [SECONDS] [SEED]
set -euo pipefail
cd "$(dirname "$0")/.."
world=${1:-triage_park}
secs=${2:-180}
seed=${3:-1}
out=${SIM_OUT:-$(mktemp -d)}
mkdir -p "$out"
cargo build --release -q -p sim -p mapping
sim=./target/release/sim
mapping=./target/release/mapping
echo "== recording $world for $secs s (seed $seed) into $out"
for r in jackal husky spot uav; do
  $sim record --world "$world" --robot "$r" --duration "$secs" --seed "$seed" --out "$out/$r.mcap" >"$out/$r.record.json"
done
$sim truth --world "$world" --out "$out/truth.json"
echo "== Python mcap + mcap-ros2-support"
if python3 -c "import mcap, mcap_ros2.decoder" 2>/dev/null || python3 -m pip install -q mcap==1.6.0 mcap-ros2-support==0.6.0; then
  python3 sim/tests/read_bags.py --summary "$out"/{jackal,husky,spot,uav}.mcap
else
  echo "SKIPPED: python3 mcap + mcap-ros2-support not installable"
fi
echo "== mapping map-bag + check against the truth"
for r in jackal husky; do
  rm -rf "$out/map_$r"
  $mapping map-bag "$out/$r.mcap" --out "$out/map_$r" --scan-topic /lidar/points --odom-topic /odom 2>&1 | grep -E "map-bag|map:|checks:" || true
  $sim check-map --world "$world" --map "$out/map_$r/map.json" --bag "$out/$r.mcap" --robot "$r" >"$out/check_$r.json"
  python3 - "$out/check_$r.json" "$r" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
print(f"{sys.argv[2]}: {d['regions']} regions {d['by_terrain']}; {len(d['off_ground'])} on building/water/object/outside, "
      f"{len(d['off_platform'])} on terrain the {sys.argv[2]} cannot drive; route {d['route_length']:.0f} m, "
      f"{d['route_covered']}/{d['route_samples']} samples within {d['radius']} m of a region "
      f"(coverage {100*d['coverage']:.1f} %, worst gap {d['worst_gap']:.2f} m)")
for v in d["off_ground"][:10] + d["off_platform"][:10]:
    print("   violation:", v)
PY
done
echo "== determinism"
$sim record --world "$world" --robot jackal --duration 30 --seed 7 --out "$out/a.mcap" >/dev/null 2>&1
$sim record --world "$world" --robot jackal --duration 30 --seed 7 --out "$out/b.mcap" >/dev/null 2>&1
$sim record --world "$world" --robot jackal --duration 30 --seed 8 --out "$out/c.mcap" >/dev/null 2>&1
if cmp -s "$out/a.mcap" "$out/b.mcap"; then echo "seed 7 twice: byte-identical ($(stat -c %s "$out/a.mcap") bytes, sha256 $(sha256sum "$out/a.mcap" | cut -c1-16))"; else echo "seed 7 twice: DIFFERENT"; exit 1; fi
if cmp -s "$out/a.mcap" "$out/c.mcap"; then echo "seed 8: identical to seed 7 (unexpected)"; exit 1; else echo "seed 8: different bytes, as it should"; fi
[ -n "${SIM_OUT:-}" ] || rm -rf "$out"
