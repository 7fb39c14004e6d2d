#!/usr/bin/env python3
"""A stand-in ROS 2 robot on Eclipse Cyclone DDS (the `cyclonedds` package from PyPI, the
default RMW of several ROS 2 releases), for the agent's interoperability test.

It speaks ROS 2's DDS mapping itself: topic names `rt/<namespace>/<topic>`, type names
`<pkg>::msg::dds_::<Type>_`, XCDR1 (plain CDR) as rmw_cyclonedds does. A unicycle integrates
`cmd_vel` (geometry_msgs/Twist) and publishes odometry (nav_msgs/Odometry in `map`), laser
scans of a square room (sensor_msgs/LaserScan), TF (`map -> base_link` on /tf, `base_link ->
camera` and `base_link -> laser` on /tf_static, transient local), and a colour camera with depth and CameraInfo.

With a 7-Scenes RGB-D bag (BAG, `../shared/data/bags/7scenes_redkitchen_200.mcap`) the camera is
the real one: its JPEG colour frames (`camera/color/image_raw/compressed`,
sensor_msgs/CompressedImage), 16UC1 depth (`camera/depth/image_raw`) and both CameraInfos are
published at the recorded rate (10 Hz, looped), their CDR bytes as recorded with the stamp set
to now, and the camera's recorded pose rides on /tf as `map -> kitchen_base` with the recorded
mount `kitchen_base -> camera_color_optical_frame` on /tf_static (the kitchen's floor is the
room's, z = 0). Without BAG, a synthetic 64x48 camera (a grey ramp, a flat 32FC1 depth).

Usage: cyclone_robot.py DOMAIN NAMESPACE SECONDS [BAG]. Prints `pose X Y YAW` lines (about
5 Hz), `camera N` (frames published) and `cmd_vel N` (the number of velocity commands taken)
at the end. Loopback only: set CYCLONEDDS_URI to a config with NetworkInterface 127.0.0.1,
AllowMulticast false and Peer 127.0.0.1 (the Rust test does).
"""

import math
import struct
import sys
import time
from dataclasses import dataclass, field

from cyclonedds._clayer import ddspy_write
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float32, float64, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
class LaserScan(IdlStruct, typename="sensor_msgs::msg::dds_::LaserScan_"):
    header: Header = field(default_factory=Header)
    angle_min: float32 = 0.0
    angle_max: float32 = 0.0
    angle_increment: float32 = 0.0
    time_increment: float32 = 0.0
    scan_time: float32 = 0.0
    range_min: float32 = 0.0
    range_max: float32 = 0.0
    ranges: sequence[float32] = field(default_factory=list)
    intensities: sequence[float32] = field(default_factory=list)


@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3 = field(default_factory=Vector3)
    rotation: Quaternion = field(default_factory=Quaternion)


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    transform: Transform = field(default_factory=Transform)


@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    transforms: sequence[TransformStamped] = field(default_factory=list)


@dataclass
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    encoding: str = ""
    is_bigendian: uint8 = 0
    step: uint32 = 0
    data: sequence[uint8] = field(default_factory=list)


@dataclass
class RegionOfInterest(IdlStruct, typename="sensor_msgs::msg::dds_::RegionOfInterest_"):
    x_offset: uint32 = 0
    y_offset: uint32 = 0
    height: uint32 = 0
    width: uint32 = 0
    do_rectify: bool = False


@dataclass
class CameraInfo(IdlStruct, typename="sensor_msgs::msg::dds_::CameraInfo_"):
    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    distortion_model: str = ""
    d: sequence[float64] = field(default_factory=list)
    k: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    r: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    p: array[float64, 12] = field(default_factory=lambda: [0.0] * 12)
    binning_x: uint32 = 0
    binning_y: uint32 = 0
    roi: RegionOfInterest = field(default_factory=RegionOfInterest)


@dataclass
class CompressedImage(IdlStruct, typename="sensor_msgs::msg::dds_::CompressedImage_"):
    header: Header = field(default_factory=Header)
    format: str = ""
    data: sequence[uint8] = field(default_factory=list)


ROOM = 12.0  # half side of the square room around the origin, metres
W, H = 64, 48  # camera image size
F = 50.0  # focal length, pixels


def stamp(t):
    return Time(sec=int(t), nanosec=int((t - int(t)) * 1e9))


def yaw_quaternion(yaw):
    return Quaternion(z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def room_range(x, y, bearing):
    """Distance from (x, y) along `bearing` to the walls of the room."""
    c, s = math.cos(bearing), math.sin(bearing)
    best = 100.0
    for d, lim in ((c, ROOM - x), (-c, ROOM + x), (s, ROOM - y), (-s, ROOM + y)):
        if d > 1e-9:
            best = min(best, lim / d)
    return best


class Kitchen:
    """The 7-Scenes camera: every recorded frame's colour, depth, CameraInfos and pose, as CDR
    bytes (XCDR1, as recorded) whose header stamp is rewritten when sent."""

    TOPICS = {
        "/camera/color/image_raw/compressed": "color",
        "/camera/depth/image_raw": "depth",
        "/camera/color/camera_info": "color_info",
        "/camera/depth/camera_info": "depth_info",
    }

    def __init__(self, path):
        from mcap.reader import make_reader

        self.frames = {}  # log time -> {role: bytes, "pose": (translation, rotation)}
        self.mount = None
        with open(path, "rb") as f:
            for _, channel, m in make_reader(f).iter_messages():
                frame = self.frames.setdefault(m.log_time, {})
                if channel.topic in self.TOPICS:
                    frame[self.TOPICS[channel.topic]] = bytearray(m.data)
                elif channel.topic == "/tf":
                    t = TFMessage.deserialize(m.data).transforms[0].transform
                    frame["pose"] = t
                elif channel.topic == "/tf_static":
                    self.mount = TFMessage.deserialize(m.data).transforms[0].transform
        self.order = [
            t for t in sorted(self.frames) if {"color", "depth", "color_info", "depth_info", "pose"} <= set(self.frames[t])
        ]
        if not self.order or self.mount is None:
            raise SystemExit(f"{path}: no complete RGB-D frames with /tf poses and a /tf_static mount")
        self.period = (self.order[-1] - self.order[0]) / max(1, len(self.order) - 1) * 1e-9

    @staticmethod
    def stamped(cdr, t):
        # After the 4-byte encapsulation header: builtin_interfaces/Time (int32 sec, uint32 nanosec).
        struct.pack_into("<iI", cdr, 4, int(t), int((t - int(t)) * 1e9))
        # Padded to 4 bytes, as cyclonedds's own writer does.
        return bytes(cdr).ljust((len(cdr) + 3) & ~3, b"\0")


def main():
    domain, ns, seconds = int(sys.argv[1]), sys.argv[2].strip("/"), float(sys.argv[3])
    kitchen = Kitchen(sys.argv[4]) if len(sys.argv) > 4 else None
    dp = DomainParticipant(domain)
    xcdr1 = Policy.DataRepresentation(use_cdrv0_representation=True)
    reliable = Qos(Policy.Reliability.Reliable(max_blocking_time=0), Policy.History.KeepLast(10), xcdr1)
    latched = Qos(
        Policy.Reliability.Reliable(max_blocking_time=0),
        Policy.Durability.TransientLocal,
        Policy.History.KeepLast(10),
        xcdr1,
    )

    def writer(name, ty, qos=reliable):
        return DataWriter(dp, Topic(dp, name, ty, qos=qos), qos=qos)

    odom = writer(f"rt/{ns}/odom", Odometry)
    scan = writer(f"rt/{ns}/scan", LaserScan)
    tf = writer("rt/tf", TFMessage)
    tf_static = writer("rt/tf_static", TFMessage, latched)
    color = writer(f"rt/{ns}/camera/color/image_raw", Image)
    color_info = writer(f"rt/{ns}/camera/color/camera_info", CameraInfo)
    depth = writer(f"rt/{ns}/camera/depth/image_raw", Image)
    compressed = writer(f"rt/{ns}/camera/color/image_raw/compressed", CompressedImage)
    depth_info = writer(f"rt/{ns}/camera/depth/camera_info", CameraInfo)
    cmd_qos = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(10), xcdr1)
    cmd = DataReader(dp, Topic(dp, f"rt/{ns}/cmd_vel", Twist, qos=cmd_qos), qos=cmd_qos)

    camera = TransformStamped(
        header=Header(frame_id="base_link"),
        child_frame_id="camera",
        transform=Transform(
            translation=Vector3(x=0.2, z=0.5),
            # optical frame: z forward, x right, y down
            rotation=Quaternion(x=-0.5, y=0.5, z=-0.5, w=0.5),
        ),
    )
    laser = TransformStamped(
        header=Header(frame_id="base_link"),
        child_frame_id="laser",
        transform=Transform(translation=Vector3(z=0.3)),
    )
    mounts = [camera, laser]
    if kitchen is not None:
        mounts.append(
            TransformStamped(
                header=Header(frame_id="kitchen_base"),
                child_frame_id="camera_color_optical_frame",
                transform=kitchen.mount,
            )
        )
    tf_static.write(TFMessage(transforms=mounts))
    frames = 0
    next_frame = time.monotonic()

    x = y = yaw = 0.0
    v = w = 0.0
    commands = 0
    dt = 0.02
    start = time.monotonic()
    tick = 0
    while time.monotonic() - start < seconds:
        for t in cmd.take(N=100):
            if isinstance(t, Twist):
                v, w = t.linear.x, t.angular.z
                commands += 1
        yaw += w * dt
        x += v * dt * math.cos(yaw)
        y += v * dt * math.sin(yaw)
        now = time.time()
        if tick % 2 == 0:
            pose = Pose(position=Point(x=x, y=y), orientation=yaw_quaternion(yaw))
            odom.write(
                Odometry(
                    header=Header(stamp=stamp(now), frame_id="map"),
                    child_frame_id="base_link",
                    pose=PoseWithCovariance(pose=pose),
                )
            )
            base = TransformStamped(
                header=Header(stamp=stamp(now), frame_id="map"),
                child_frame_id="base_link",
                transform=Transform(
                    translation=Vector3(x=x, y=y), rotation=yaw_quaternion(yaw)
                ),
            )
            tf.write(TFMessage(transforms=[base]))
        if tick % 10 == 0:
            n = 180
            inc = 2 * math.pi / n
            ranges = [room_range(x, y, yaw - math.pi + i * inc) for i in range(n)]
            scan.write(
                LaserScan(
                    header=Header(stamp=stamp(now), frame_id="laser"),
                    angle_min=-math.pi,
                    angle_max=math.pi - inc,
                    angle_increment=inc,
                    range_min=0.1,
                    range_max=20.0,
                    ranges=ranges,
                )
            )
        if kitchen is not None and time.monotonic() >= next_frame:
            next_frame += kitchen.period
            f = kitchen.frames[kitchen.order[frames % len(kitchen.order)]]
            tf.write(
                TFMessage(
                    transforms=[
                        TransformStamped(
                            header=Header(stamp=stamp(now), frame_id="map"),
                            child_frame_id="kitchen_base",
                            transform=f["pose"],
                        )
                    ]
                )
            )
            for out, role in (
                (color_info, "color_info"),
                (depth_info, "depth_info"),
                (compressed, "color"),
                (depth, "depth"),
            ):
                ddspy_write(out._ref, Kitchen.stamped(f[role], now))
            frames += 1
        elif kitchen is None and tick % 25 == 0:
            frames += 1
            header = Header(stamp=stamp(now), frame_id="camera")
            k = [F, 0.0, W / 2, 0.0, F, H / 2, 0.0, 0.0, 1.0]
            color_info.write(
                CameraInfo(
                    header=header,
                    height=H,
                    width=W,
                    distortion_model="plumb_bob",
                    d=[0.0] * 5,
                    k=k,
                    r=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
                    p=[F, 0.0, W / 2, 0.0, 0.0, F, H / 2, 0.0, 0.0, 0.0, 1.0, 0.0],
                )
            )
            depth_info.write(
                CameraInfo(header=header, height=H, width=W, distortion_model="plumb_bob", d=[0.0] * 5, k=k)
            )
            pixels = [(u * 4) % 256 for _ in range(H) for u in range(W) for _ in range(3)]
            color.write(
                Image(header=header, height=H, width=W, encoding="rgb8", step=3 * W, data=pixels)
            )
            ahead = room_range(x, y, yaw)
            metres = list(struct.pack(f"<{W * H}f", *([ahead] * (W * H))))
            depth.write(
                Image(header=header, height=H, width=W, encoding="32FC1", step=4 * W, data=metres)
            )
        if tick % 10 == 0:
            print(f"pose {x:.3f} {y:.3f} {yaw:.3f}", flush=True)
        tick += 1
        time.sleep(dt)
    print(f"camera {frames}", flush=True)
    print(f"cmd_vel {commands}", flush=True)


if __name__ == "__main__":
    main()
