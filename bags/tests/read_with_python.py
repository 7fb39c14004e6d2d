#!/usr/bin/env python3
"""Reads an MCAP written by the `bags` crate with the Python `mcap` + `mcap-ros2-support`
packages (an independent implementation, the one Foxglove/ROS 2 tooling uses) and prints one JSON
object of decoded values for the Rust round-trip test to check."""
import json
import math
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def num(x):
    return "inf" if isinstance(x, float) and math.isinf(x) else x


def main(path):
    out = {"messages": 0, "decoded": 0, "odom_x": []}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        out["profile"] = reader.get_header().profile
        for schema, channel, message, m in reader.iter_decoded_messages(log_time_order=True):
            out["messages"] += 1
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            t = channel.topic
            if t == "/scan" and "scan_ranges" not in out:
                out["scan_ranges"] = [num(r) for r in m.ranges]
            elif t == "/points" and "cloud" not in out:
                out["cloud"] = {"width": m.width, "height": m.height, "point_step": m.point_step,
                                "fields": [fl.name for fl in m.fields], "bytes": len(m.data)}
            elif t == "/odom":
                out["odom_x"].append(round(m.pose.pose.position.x, 10))
            elif t == "/camera_info":
                out["camera_k0"] = m.k[0]
            elif t == "/fix":
                out["fix"] = [m.latitude, m.longitude, m.altitude, m.status.status, m.status.service]
            elif t == "/markers":
                out["marker_text"] = m.markers[1].text
            elif t == "/tf":
                out["tf_child"] = m.transforms[0].child_frame_id
            elif t == "/imu":
                out["imu_az"] = m.linear_acceleration.z
            elif t == "/goal":
                out["goal_x"] = m.pose.position.x
            elif t == "/image":
                out["image"] = [m.encoding, m.step, len(m.data)]
            out["decoded"] += 1
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1])
