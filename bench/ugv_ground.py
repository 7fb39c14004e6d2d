#!/usr/bin/env python3
"""Patchwork++ (PyPI pypatchworkpp) on the same clouds as the Rust ground segmentation.

usage: ugv_ground.py OUT_DIR CLOUD.bin[:SENSOR_HEIGHT] ...

Each CLOUD.bin is float32 x y z intensity. Writes OUT_DIR/<stem>.pwpp (one uint8 a point,
1 = ground) and OUT_DIR/pwpp.json (milliseconds per cloud, median of the repetitions).
Run it pinned to one core (taskset -c 0) for the one-core comparison.
"""
import json
import os
import sys
import time

import numpy as np
import pypatchworkpp


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    report = {}
    for arg in sys.argv[2:]:
        path, _, height = arg.partition(":")
        pts = np.fromfile(path, dtype=np.float32).reshape(-1, 4)
        params = pypatchworkpp.Parameters()
        params.verbose = False
        if height:
            params.sensor_height = float(height)
        pw = pypatchworkpp.patchworkpp(params)
        times = []
        for _ in range(int(os.environ.get("UGV_REPS", "20"))):
            t0 = time.perf_counter()
            pw.estimateGround(pts)
            times.append((time.perf_counter() - t0) * 1e3)
        ground = np.asarray(pw.getGroundIndices(), dtype=np.int64)
        labels = np.zeros(len(pts), dtype=np.uint8)
        labels[ground] = 1
        stem = os.path.splitext(os.path.basename(path))[0]
        labels.tofile(os.path.join(out, stem + ".pwpp"))
        report[stem] = {
            "points": int(len(pts)),
            "ground": int(labels.sum()),
            "nonground": int(len(np.asarray(pw.getNongroundIndices()))),
            "ms_median": float(np.median(times)),
            "ms_min": float(np.min(times)),
            "sensor_height": params.sensor_height,
        }
        print(f"pypatchworkpp {stem}: {len(pts)} points, {labels.sum()} ground, "
              f"{np.median(times):.2f} ms median", file=sys.stderr)
    with open(os.path.join(out, "pwpp.json"), "w") as f:
        json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
