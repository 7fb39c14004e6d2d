#!/usr/bin/env python3
"""Replays a ROS 2 MCAP bag on Eclipse Cyclone DDS at its recorded rate: every message of the
given topics is written as recorded (its CDR bytes, stamps unchanged) on `rt/<topic>`, paced
by the bag's log times; `/tf_static` is transient local, the rest reliable volatile.

Usage: cyclone_replay.py DOMAIN BAG TOPIC... Prints `replayed N` at the end. Loopback only:
set CYCLONEDDS_URI as the Rust test does. SPINE_REPLAY_SECONDS (default: all) replays only
the bag's first seconds, SPINE_REPLAY_RATE (default 1) that many times faster than recorded
(the stamps stay as recorded).
"""

import importlib.util
import os
import sys
import time

from cyclonedds._clayer import ddspy_write
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.topic import Topic
from mcap.reader import make_reader

# The message types of the stand-in robot (same folder).
_spec = importlib.util.spec_from_file_location(
    "cyclone_robot", os.path.join(os.path.dirname(os.path.abspath(__file__)), "cyclone_robot.py")
)
robot = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(robot)

TYPES = {
    "nav_msgs/msg/Odometry": robot.Odometry,
    "tf2_msgs/msg/TFMessage": robot.TFMessage,
    "sensor_msgs/msg/Image": robot.Image,
    "sensor_msgs/msg/CompressedImage": robot.CompressedImage,
    "sensor_msgs/msg/CameraInfo": robot.CameraInfo,
    "sensor_msgs/msg/LaserScan": robot.LaserScan,
}


def main():
    domain, path, topics = int(sys.argv[1]), sys.argv[2], sys.argv[3:]
    seconds = float(os.environ.get("SPINE_REPLAY_SECONDS", "inf"))
    rate = float(os.environ.get("SPINE_REPLAY_RATE", "1"))
    if not (seconds > 0 and rate > 0):
        raise SystemExit(f"SPINE_REPLAY_SECONDS {seconds} and SPINE_REPLAY_RATE {rate} must be > 0")
    dp = DomainParticipant(domain)
    xcdr1 = Policy.DataRepresentation(use_cdrv0_representation=True)
    reliable = Qos(Policy.Reliability.Reliable(max_blocking_time=0), Policy.History.KeepLast(10), xcdr1)
    latched = Qos(
        Policy.Reliability.Reliable(max_blocking_time=0),
        Policy.Durability.TransientLocal,
        Policy.History.KeepLast(10),
        xcdr1,
    )
    messages = []
    writers = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for channel in summary.channels.values():
            if channel.topic not in topics:
                continue
            schema = summary.schemas[channel.schema_id].name
            if schema not in TYPES:
                raise SystemExit(f"{path}: topic {channel.topic} has type {schema}, not one of {sorted(TYPES)}")
            qos = latched if channel.topic.endswith("tf_static") else reliable
            name = "rt/" + channel.topic.strip("/")
            writers[channel.topic] = DataWriter(dp, Topic(dp, name, TYPES[schema], qos=qos), qos=qos)
        missing = [t for t in topics if t not in writers]
        if missing:
            raise SystemExit(f"{path}: no topic {missing}")
        for _, channel, m in reader.iter_messages(topics=topics):
            # Samples are written padded to 4 bytes, as cyclonedds's own writer does.
            data = bytes(m.data)
            messages.append((m.log_time, channel.topic, data.ljust((len(data) + 3) & ~3, b"\0")))
    messages.sort(key=lambda m: m[0])
    messages = [m for m in messages if (m[0] - messages[0][0]) * 1e-9 <= seconds or m[1].endswith("tf_static")]
    # Let discovery match the subscriber first.
    time.sleep(2.0)
    start, first = time.monotonic(), messages[0][0]
    for log_time, topic, data in messages:
        due = start + (log_time - first) * 1e-9 / rate
        wait = due - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        ddspy_write(writers[topic]._ref, data)
    time.sleep(1.0)
    print(f"replayed {len(messages)}", flush=True)


if __name__ == "__main__":
    main()
