#!/usr/bin/env python3
"""The Python side of the decode benchmark: the `mcap` + `mcap-ros2-support` packages open
each shared bag and decode every message (iter_decoded_messages, log-time order), best of N
runs. Prints one JSON line per bag, like benches/decode.rs."""
import json
import os
import sys
import time

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

BAGS = ["aces.mcap", "fr079.mcap", "kitti_00_000000-000005.mcap", "nuscenes_one_sweep_six_cameras.mcap"]


def run(path):
    n = size = 0
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, _channel, message, _decoded in reader.iter_decoded_messages(log_time_order=True):
            n += 1
            size += len(message.data)
    return n, size


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "../../../shared/data/bags")
    runs = int(os.environ.get("BAGS_BENCH_RUNS", "3"))
    for name in BAGS:
        p = os.path.join(root, name)
        if not os.path.exists(p):
            print(f"SKIP: {p} is missing", file=sys.stderr)
            continue
        best = float("inf")
        for _ in range(runs):
            t = time.perf_counter()
            n, size = run(p)
            best = min(best, time.perf_counter() - t)
        print(json.dumps({"impl": "python-mcap-ros2", "bag": name, "messages": n, "mb": round(size / 1e6, 3),
                          "seconds": round(best, 5), "msgs_per_s": round(n / best), "mb_per_s": round(size / 1e6 / best, 1)}))


if __name__ == "__main__":
    main()
