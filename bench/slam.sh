#!/usr/bin/env bash
# 2D SLAM benchmark, side by side in one run: the bags' raw odometry, `map-bag` before the
# SLAM (a binary built from an earlier commit: SLAM_BEFORE_BIN, default
# target/slam_before/mapping), `map-bag` with the SLAM before unique matches and consistent
# closure sets (SLAM_PREV_BIN, default target/slam_prev/mapping: commit afa84ae),
# `map-bag --no-slam` now (the grid scan matching), `map-bag`
# now (its default SLAM) and the SLAM alone (examples/slam_relations --slam), on aces.mcap (Freiburg
# relations: the benchmark's translation/rotation error of each relative pose, mean ± std)
# and fr079.mcap (regions per visited 5 m cell, map PNGs), with wall time, real-time factor
# and peak RSS of each run, all pinned to one core.
#
# map-bag's trajectory.csv (every scan's pose) is scored where it exists; path.csv (one
# sample per 0.1 m driven) otherwise, which blurs the heading of turns on the spot.
#
# Build the "before" (and "prev") binary once, e.g.:
#   git archive <commit> | tar -x -C /tmp/before && (cd /tmp/before && \
#     CARGO_TARGET_DIR=$PWD/target cargo build --release -p mapping --bin mapping) && \
#     mkdir -p target/slam_before && cp target/release/mapping target/slam_before/mapping
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${SPINE_DATA:-../shared/data}
BEFORE=${SLAM_BEFORE_BIN:-target/slam_before/mapping}
PREV=${SLAM_PREV_BIN:-target/slam_prev/mapping}
OUT=${SLAM_BENCH_OUT:-target/slam_bench}
cargo build --release -p mapping --bin mapping --example slam_relations
NOW=target/release/mapping
SCORE=target/release/examples/slam_relations
mkdir -p "$OUT"
run() { # label binary bag [map-bag flags]
  local label=$1 bin=$2 bag=$3 dir="$OUT/$1/$3"
  shift 3
  mkdir -p "$dir"
  /usr/bin/time -f "%e s wall, %U s user, %M KB peak RSS" -o "$dir/time.txt" \
    taskset -c 0 "$bin" map-bag "$DATA/bags/$bag.mcap" --out "$dir" --profile profiles/jackal.json "$@" \
    > "$dir/stdout.txt" 2> "$dir/stderr.txt"
  echo "$label $bag: $(cat "$dir/time.txt") | $(head -1 "$dir/stdout.txt")"
  grep -E '^  slam:' "$dir/stdout.txt" || true
}
for bag in aces fr079; do
  if [ -x "$BEFORE" ]; then run before "$BEFORE" $bag; else echo "no $BEFORE: before runs skipped"; fi
  if [ -x "$PREV" ]; then run prev "$PREV" $bag; else echo "no $PREV: prev runs skipped"; fi
  run now "$NOW" $bag --no-slam
  run slam "$NOW" $bag
done
traj() { # dir: the trajectory to score
  if [ -f "$1/trajectory.csv" ]; then echo "$1/trajectory.csv"; else echo "$1/path.csv"; fi
}
echo "--- ACES relations (Kümmerle et al. 2009), mean ± std"
ARGS=(--relations "$DATA/bags/aces.relations.txt" --bag "$DATA/bags/aces.mcap" --odometry)
[ -f "$OUT/before/aces/path.csv" ] && ARGS+=("map-bag before=$(traj "$OUT/before/aces")")
[ -f "$OUT/prev/aces/path.csv" ] && ARGS+=("map-bag SLAM afa84ae=$(traj "$OUT/prev/aces")")
ARGS+=("map-bag --no-slam=$(traj "$OUT/now/aces")" "map-bag (SLAM)=$(traj "$OUT/slam/aces")")
ARGS+=(--slam "$OUT/slam_alone_aces.csv")
/usr/bin/time -f "SLAM alone: %e s wall, %M KB peak RSS (scoring included)" \
  taskset -c 0 "$SCORE" "${ARGS[@]}"
echo "--- regions per visited 5 m cell"
for bag in aces fr079; do
  D=()
  [ -f "$OUT/before/$bag/map.json" ] && D+=(--density "before $bag=$OUT/before/$bag")
  [ -f "$OUT/prev/$bag/map.json" ] && D+=(--density "SLAM afa84ae $bag=$OUT/prev/$bag")
  D+=(--density "now $bag=$OUT/now/$bag" --density "slam $bag=$OUT/slam/$bag")
  "$SCORE" "${D[@]}"
done
echo "--- loop closures (map-bag, SLAM)"
for bag in aces fr079; do
  [ -f "$OUT/prev/$bag/summary.json" ] && python3 -c "import json,sys; s=json.load(open(sys.argv[1])); print(sys.argv[2], 'afa84ae', json.dumps(s['loop_closures']), json.dumps(s['slam'].get('stats')))" "$OUT/prev/$bag/summary.json" $bag
  python3 -c "import json,sys; s=json.load(open(sys.argv[1])); print(sys.argv[2], json.dumps(s['loop_closures']), json.dumps(s['slam'].get('stats')))" "$OUT/slam/$bag/summary.json" $bag
done
echo "PNGs: $OUT/{before,prev,now,slam}/{aces,fr079}/map.png"
