"""Decodes every message of sim bags with the Python mcap + mcap-ros2-support readers and
prints one JSON line per bag (a readable line with --summary): topics with counts and types, and decoding checks."""
import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

summary = "--summary" in sys.argv
for path in [a for a in sys.argv[1:] if a != "--summary"]:
    counts, types, checks = {}, {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, msg in reader.iter_decoded_messages():
            t = channel.topic
            counts[t] = counts.get(t, 0) + 1
            types[t] = schema.name
            if t.endswith("lidar/points") and "cloud_points" not in checks:
                checks["cloud_points"] = msg.width
                checks["cloud_fields"] = [fl.name for fl in msg.fields]
            if t.endswith("camera/detections"):
                d = json.loads(msg.data)
                checks["detections"] = checks.get("detections", 0) + len(d["detections"])
            if t.endswith("overhead/labels") and "labels" not in checks:
                checks["labels"] = sorted(set(bytes(msg.data)))
            if t.endswith("gps/fix") and "lat" not in checks:
                checks["lat"] = msg.latitude
            if t.endswith("depth/image_rect") and "depth_encoding" not in checks:
                checks["depth_encoding"] = msg.encoding
    if summary:
        n = sum(counts.values())
        print(f"{path}: {n} messages on {len(counts)} topics decoded; checks {checks}")
    else:
        print(json.dumps({"bag": path, "counts": counts, "types": types, "checks": checks}))
