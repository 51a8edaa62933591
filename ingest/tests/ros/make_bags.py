#!/usr/bin/env python3
# Copyright 2025 The skillbase authors
# SPDX-License-Identifier: Apache-2.0
"""Generate a small, deterministic "real robot cell" recording in several ROS containers.

The same recording (two Yaskawa arms, ``yk_architect`` and ``yk_destroyer``, plus the skillbase
executive's skill events) is written with independent third-party writers only:

======================== ============================================================
``cell_none.bag``        ROS 1 bag v2.0, ``rosbags.rosbag1.Writer``, chunks uncompressed
``cell_bz2.bag``         same, bz2 chunks
``cell_lz4.bag``         same, lz4 chunks
``cell_nosk.bag``        same as ``cell_none.bag`` without the ``/skillbase/*`` topics ...
``cell_nosk.skillbase.jsonl``  ... whose events are in this sidecar instead
``cell_short.bag``       same as ``cell_none.bag`` with one joint-state payload 8 bytes short
``cell.bag.active``      ``cell_none.bag`` cut as a recorder that died leaves it (see below)
``cell_rosbag2/``        rosbag2 directory, ``rosbags.rosbag2.Writer``, storage plugin mcap
``cell_ros2.mcap``       ``mcap_ros2.writer.Writer`` (CDR), zstd chunks
``cell_ros2_lz4.mcap``   same, lz4 chunks
``cell_ros1.mcap``       ``mcap_ros1.writer.Writer`` (ROS 1 serialization inside MCAP)
``expected.json``        what rosbags deserializes from ``cell_none.bag`` and ``cell_rosbag2/``
======================== ============================================================

Every message is first built once per ROS generation as a neutral tree (:class:`Msg`, field
names as in the typestore), checked field by field against the rosbags typestore, and then
converted into each writer's own message representation.  After writing, every file is read back
with rosbags and/or the mcap readers and compared bit for bit (floats by their IEEE-754 bits)
against the neutral trees.

Usage::

    python make_bags.py OUTDIR [--seconds S]

Nothing depends on the clock or on randomness: all values are functions of the sample index,
computed with IEEE-754 basic operations only (see :func:`wave`), so re-running with the same
package versions yields byte-identical files on any platform.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shutil
import struct
import sys
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap_ros1.decoder import DecoderFactory as Ros1DecoderFactory
from mcap_ros1.writer import Writer as McapRos1Writer
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory
from mcap_ros2.writer import Writer as McapRos2Writer
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Nodetype
from rosbags.rosbag1 import Reader as Bag1Reader
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.msg import denormalize_msgtype

try:  # genpy as vendored by mcap-ros1-support (a system genpy would be used by it first)
    from genpy import Duration as GenpyDuration  # type: ignore[import-not-found]
    from genpy import Time as GenpyTime  # type: ignore[import-not-found]
    from genpy import dynamic as genpy_dynamic  # type: ignore[import-not-found]
except ImportError:
    from mcap_ros1._vendor.genpy import Duration as GenpyDuration  # type: ignore[attr-defined]
    from mcap_ros1._vendor.genpy import Time as GenpyTime  # type: ignore[attr-defined]
    from mcap_ros1._vendor.genpy import dynamic as genpy_dynamic  # type: ignore[attr-defined]

# --------------------------------------------------------------------------------------------
# Constants of the cell
# --------------------------------------------------------------------------------------------

T0_NS = 1_700_000_000 * 10**9
"""Time base: every log time is T0_NS plus an offset (integer nanoseconds)."""

ROBOTS = ("yk_architect", "yk_destroyer")
JOINTS = ("joint_1_s", "joint_2_l", "joint_3_u", "joint_4_r", "joint_5_b", "joint_6_t")
RUN_ID = "cell-run-1"

ROS1_STORE = Stores.ROS1_NOETIC
ROS2_STORE = Stores.ROS2_HUMBLE

BAG1_CHUNK_BYTES = 64 * 1024
"""rosbag1 chunk threshold (uncompressed), small enough for several chunks."""
MCAP_CHUNK_BYTES = 64 * 1024
"""Chunk size handed to the mcap-python writers (their default is 1 MiB)."""

EVENT_LATENCY_NS = 150_000
"""The executive publishes an event 150 us after the time it reports in the event."""
PUBLISH_LEAD_NS = 40_000
"""In the MCAP files written with mcap-python, publish_time = log_time - 40 us."""

# industrial_msgs from ros-industrial/industrial_core (BSD), industrial_msgs/msg/*.msg at
# commit 2b7ef6505d3a4742a35a33345a30b92d5c5e9080; fields and constants unchanged, comments
# shortened and whitespace normalized.
INDUSTRIAL_MSGS = {
    "industrial_msgs/msg/TriState": """\
# The tri-state captures boolean values with the additional state of unknown
int8 val

# enumerated values

# Unknown or unavailable
int8 UNKNOWN=-1

# High state
int8 TRUE=1
int8 ON=1
int8 ENABLED=1
int8 HIGH=1
int8 CLOSED=1

# Low state
int8 FALSE=0
int8 OFF=0
int8 DISABLED=0
int8 LOW=0
int8 OPEN=0
""",
    "industrial_msgs/msg/RobotMode": """\
# The Robot mode message encapsulates the mode/teach state of the robot
# Typically this is controlled by the pendant key switch, but not always

int8 val

# enumerated values
int8 UNKNOWN=-1                 # Unknown or unavailable
int8 MANUAL=1                   # Teach OR manual mode
int8 AUTO=2                     # Automatic mode
""",
    "industrial_msgs/msg/RobotStatus": """\
# The RobotStatus message contains low level status information
# that is specific to an industrial robot controller

# The header frame ID is not used
Header header

# The robot mode captures the operating mode of the robot.  When in
# manual, remote motion is not possible.
industrial_msgs/RobotMode mode

# Estop status: True if robot is e-stopped.  The drives are disabled
# and motion is not possible.  The e-stop condition must be acknowledged
# and cleared before any motion can begin.
industrial_msgs/TriState e_stopped

# Drive power status: True if drives are powered.  Motion commands will
# automatically enable the drives if required.  Drive power is not requred
# for possible motion
industrial_msgs/TriState drives_powered

# Motion enabled: True if robot motion is possible.
industrial_msgs/TriState motion_possible

# Motion status: True if robot is in motion, otherwise false
industrial_msgs/TriState in_motion

# Error status: True if there is an error condition on the robot. Motion may
# or may not be affected (see motion_possible)
industrial_msgs/TriState in_error

# Error code: Vendor specific error code (non zero indicates error)
int32 error_code
""",
}

# rosbags' ROS 1 (noetic) typestore has no tf2_msgs; this is tf2_msgs/msg/TFMessage.msg of
# ros/geometry2 (noetic-devel), registered where the typestore lacks it.
TF2_MSGS = {"tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms\n"}

TRI_UNKNOWN, TRI_FALSE, TRI_TRUE = -1, 0, 1
MODE_UNKNOWN, MODE_AUTO = -1, 2

# rosout levels: ROS 1 rosgraph_msgs/Log is a bit mask, ROS 2 rcl_interfaces/msg/Log is 10..50.
LOG_LEVELS = {
    "DEBUG": (1, 10),
    "INFO": (2, 20),
    "WARN": (4, 30),
    "ERROR": (8, 40),
    "FATAL": (16, 50),
}

# --------------------------------------------------------------------------------------------
# Neutral message trees
# --------------------------------------------------------------------------------------------


@dataclass
class Msg:
    """A message of type ``msgtype`` (``pkg/msg/Name``) with its fields by name.

    Values are Python scalars (``int``, ``float``, ``bool``, ``str``), nested :class:`Msg`, or
    lists of either.  Float32 fields hold values already representable as float32.
    """

    msgtype: str
    fields: dict[str, Any]


def wave(x: float) -> float:
    """A sine-like wave built from IEEE-754 basic operations only (Bhaskara I's approximation).

    ``math.sin`` comes from the platform's libm and may differ in the last bit between systems;
    +, -, *, / and fmod are exactly specified, so these values are bit-identical everywhere.
    The approximation error (< 0.002) is irrelevant here: only determinism matters.
    """
    x = math.fmod(x, 2.0 * math.pi)
    if x < 0.0:
        x += 2.0 * math.pi
    sign = 1.0
    if x > math.pi:
        x -= math.pi
        sign = -1.0
    p = x * (math.pi - x)
    return sign * 16.0 * p / (5.0 * math.pi * math.pi - 4.0 * p)


def wave_cos(x: float) -> float:
    return wave(x + 0.5 * math.pi)


def f32(x: float) -> float:
    """Round a float to the nearest float32, returned as the (exact) float64 of that value."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def time_msg(ns: int) -> Msg:
    """builtin_interfaces/Time (also ROS 1 ``time`` in the rosbags typestore)."""
    return Msg("builtin_interfaces/msg/Time", {"sec": ns // 10**9, "nanosec": ns % 10**9})


def duration_msg(ns: int) -> Msg:
    """builtin_interfaces/Duration (also ROS 1 ``duration``); non-negative here."""
    return Msg("builtin_interfaces/msg/Duration", {"sec": ns // 10**9, "nanosec": ns % 10**9})


def header(ros: int, seq: int, stamp_ns: int, frame_id: str) -> Msg:
    """std_msgs/Header; ROS 1 has the ``seq`` counter, ROS 2 does not."""
    fields: dict[str, Any] = {"stamp": time_msg(stamp_ns), "frame_id": frame_id}
    if ros == 1:
        fields = {"seq": seq, **fields}
    return Msg("std_msgs/msg/Header", fields)


def vec3(x: float, y: float, z: float, msgtype: str = "geometry_msgs/msg/Vector3") -> Msg:
    return Msg(msgtype, {"x": x, "y": y, "z": z})


# --------------------------------------------------------------------------------------------
# The recording
# --------------------------------------------------------------------------------------------


@dataclass
class Record:
    """One message of the recording: the same content for ROS 1 and for ROS 2."""

    log_ns: int
    topic: str
    ros1: Msg
    ros2: Msg
    callerid: str
    """ROS 1 publishing node (rosbag1 connection header ``callerid``)."""
    order: int = 0
    """Tie-breaker for messages with the same log time (stream index)."""
    seq: int = 0
    """Index of the message within its topic."""
    event: dict[str, Any] | None = None
    """The skill event (JSON object) carried by a /skillbase/* message."""

    @property
    def skillbase(self) -> bool:
        return self.topic.startswith("/skillbase/")


@dataclass
class Invocation:
    """One skill invocation of the executive."""

    invocation_id: int
    robot: str
    skill: str
    verb: str
    brick: str
    step_index: int
    layer: int
    attempt: int
    start_ns: int
    end_ns: int
    predicted_p_fail: float
    pre: list[dict[str, Any]]
    post: list[dict[str, Any]]
    outcome: str = "success"
    failure_mode: str | None = None
    detected: bool | None = None

    def info(self) -> dict[str, Any]:
        """The invocation's identity and grounding (InvocationInfo), in log-format key order."""
        return {
            "run_id": RUN_ID,
            "invocation_id": self.invocation_id,
            "parent_id": None,
            "step_index": self.step_index,
            "kind": "atomic",
            "skill": self.skill,
            "verb": self.verb,
            "meta_skill": None,
            "robots": [self.robot],
            "object": "lego_brick",
            "brick": self.brick,
            "policy": None,
            "params": {},
            "predicted_p_fail": self.predicted_p_fail,
            "context": {"layer": self.layer, "attempt": self.attempt, "brick_label": "2x4"},
        }

    def start_event(self) -> dict[str, Any]:
        """Payload of /skillbase/invocation/start (InvocationInfo is flattened into it)."""
        return {"start_ns": self.start_ns, **self.info(), "pre": self.pre}

    def end_event(self) -> dict[str, Any]:
        """Payload of /skillbase/invocation/end."""
        return {
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "duration_ns": self.end_ns - self.start_ns,
            **self.info(),
            "outcome": self.outcome,
            "failure_mode": self.failure_mode,
            "detected": self.detected,
            "pre": self.pre,
            "post": self.post,
        }


def cond(name: str, passed: bool, value: float | None) -> dict[str, Any]:
    return {"name": name, "passed": passed, "value": value}


def invocations(duration_ns: int) -> list[Invocation]:
    """Six invocations: per robot alternating Pick/Place, never overlapping on one robot.

    Windows are given in per-mille of the recording.  yk_architect picks and places b1 (step 1);
    yk_destroyer picks b2, the place fails (the brick slips, perception detects it), and it picks
    and places b2 again (step 2).  The two robots overlap in time, and there are windows where no
    invocation is active at all: [0, 50), [550, 630), [780, 840) and [960, 1000) per mille.
    """

    def at(permille: int, extra: int) -> int:
        return T0_NS + duration_ns * permille // 1000 + extra

    a, d = ROBOTS
    plan = [
        # robot, skill, verb, brick, step, layer, attempt, window (per mille), p_fail
        (a, "Pick", "pick", "b1", 1, 0, 1, (50, 220), 0.05),
        (d, "Pick", "pick", "b2", 2, 1, 1, (100, 300), 0.07),
        (a, "Place", "place", "b1", 1, 0, 1, (270, 450), 0.04),
        (d, "Place", "place", "b2", 2, 1, 1, (360, 550), 0.18),
        (d, "Pick", "pick", "b2", 2, 1, 2, (630, 780), 0.09),
        (d, "Place", "place", "b2", 2, 1, 2, (840, 960), 0.11),
    ]
    out = []
    for n, (robot, skill, verb, brick, step, layer, attempt, (w0, w1), p_fail) in enumerate(plan):
        iid = n + 1
        start = at(w0, 12_345 + 1_001 * iid)
        end = at(w1, 54_321 + 999 * iid)
        if verb == "pick":
            pre = [cond(f"Reachable({brick})", True, None)]
            post = [cond(f"Holding({brick})", True, 0.9)]
        else:
            pre = [cond(f"Holding({brick})", True, 0.9)]
            post = [cond(f"Placed({brick})", True, 0.0005)]
        inv = Invocation(iid, robot, skill, verb, brick, step, layer, attempt, start, end,
                         p_fail, pre, post)
        if iid == 4:
            inv.outcome, inv.failure_mode, inv.detected = "failure", "slip", True
            inv.post = [cond(f"Placed({brick})", False, 0.0135)]
        out.append(inv)
    return out


def run_events(duration_ns: int) -> tuple[dict[str, Any], dict[str, Any]]:
    start = {
        "event": "start",
        "run_id": RUN_ID,
        "time_ns": T0_NS + 1_234_567,
        "metadata": {"design": "tower_4", "robots": ",".join(ROBOTS)},
    }
    end = {
        "event": "end",
        "run_id": RUN_ID,
        "time_ns": T0_NS + duration_ns - 2_345_678,
        "outcome": "success",
        "survival_length": 2,
        "steps_total": 2,
        "reason": "completed",
    }
    return start, end


def event_json(event: dict[str, Any]) -> str:
    """Compact UTF-8 JSON of a skill event, keys in insertion order."""
    return json.dumps(event, separators=(",", ":"), ensure_ascii=False, allow_nan=False)


def periodic(duration_ns: int, period_ns: int, phase_ns: int,
             jitter: Callable[[int], int] = lambda i: 0) -> list[int]:
    """Log times of a periodic stream: T0 + phase + i*period + jitter(i), within the recording."""
    out = []
    i = 0
    while (t := phase_ns + i * period_ns + jitter(i)) < duration_ns:
        out.append(T0_NS + t)
        i += 1
    return out


def tri(val: int) -> Msg:
    return Msg("industrial_msgs/msg/TriState", {"val": val})


def tool_transform(ros: int, r: int, n: int, log_ns: int) -> Msg:
    """world -> R/tool0 of robot ``r`` in the n-th /tf message (a small yaw about z)."""
    qz = wave(0.05 * wave(0.25 * n + r))  # sin of half a small yaw angle
    return Msg("geometry_msgs/msg/TransformStamped", {
        "header": header(ros, 0, log_ns - 200_000, "world"),
        "child_frame_id": f"{ROBOTS[r]}/tool0",
        "transform": Msg("geometry_msgs/msg/Transform", {
            "translation": vec3(0.4 + 0.05 * wave(0.3 * n + r), (0.6, -0.6)[r],
                                0.35 + 0.02 * wave_cos(0.2 * n)),
            "rotation": Msg("geometry_msgs/msg/Quaternion", {
                "x": 0.0, "y": 0.0, "z": qz, "w": math.sqrt(1.0 - qz * qz)}),
        }),
    })


# Cameras: (topic, type, encoding, width, height, row padding bytes); each at 2 Hz.
CAMERAS = [
    ("/cell_camera/image_raw", "sensor_msgs/msg/Image", "rgb8", 8, 6, 0),
    ("/cell_camera/image_raw/compressed", "sensor_msgs/msg/CompressedImage", "png", 8, 6, 0),
    ("/wrist_camera/image_mono", "sensor_msgs/msg/Image", "mono8", 6, 4, 2),
    ("/side_camera/image_bgr", "sensor_msgs/msg/Image", "bgr8", 4, 4, 0),
]


def pixels(w: int, h: int, channels: int, n: int) -> bytes:
    """Frame n's pixels, row by row: values are functions of (x, y, channel, n)."""
    return bytes((x * 37 + y * 53 + c * 71 + n * 11) % 256
                 for y in range(h) for x in range(w) for c in range(channels))


def png_file(w: int, h: int, rgb: bytes) -> bytes:
    """An 8-bit RGB PNG written with the standard library (zlib) only."""
    raw = b"".join(b"\x00" + rgb[y * w * 3:(y + 1) * w * 3] for y in range(h))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))


def camera_msg(ros: int, n: int, t: int, cam: tuple) -> Msg:
    """Frame n of a camera of CAMERAS, stamped 2 ms before its log time."""
    _topic, msgtype, enc, w, h, pad = cam
    hdr = header(ros, n, t - 2_000_000, "camera_optical")
    if msgtype.endswith("CompressedImage"):
        return Msg(msgtype, {"header": hdr, "format": enc, "data": list(png_file(w, h, pixels(w, h, 3, n)))})
    ch = 1 if enc == "mono8" else 3
    px = pixels(w, h, ch, n)
    step = w * ch + pad
    rows = b"".join(px[y * w * ch:(y + 1) * w * ch] + bytes(pad) for y in range(h))
    return Msg(msgtype, {"header": hdr, "height": h, "width": w, "encoding": enc, "is_bigendian": 0,
                         "step": step, "data": list(rows)})


def build_recording(duration_ns: int) -> tuple[list[Record], list[Invocation]]:
    """All messages of the recording, sorted by log time (ties: stream order, then index)."""
    recs: list[Record] = []
    invs = invocations(duration_ns)
    stream = 0

    def add(topic: str, log_ns: int, ros1: Msg, ros2: Msg, callerid: str, seq: int,
            event: dict[str, Any] | None = None) -> None:
        recs.append(Record(log_ns, topic, ros1, ros2, callerid, stream, seq, event))

    def active(robot: str, t: int) -> Invocation | None:
        return next((v for v in invs if v.robot == robot and v.start_ns <= t < v.end_ns), None)

    for r, robot in enumerate(ROBOTS):
        # ---- /R/joint_states, 100 Hz, header stamp = log - 1 ms
        stream += 1
        times = periodic(duration_ns, 10_000_000, (137_001, 5_263_003)[r],
                         lambda i: ((i * 7919) % 419) * 1_000)
        for i, t in enumerate(times):
            pos = [0.3 * wave(0.07 * i + j + 0.5 * r) + 0.1 * j - 0.2 for j in range(6)]
            vel = [0.021 * wave_cos(0.07 * i + j + 0.5 * r) for j in range(6)]
            eff = [10.0 * (j + 1) * wave(0.013 * i + 0.3 * j) + 1.7 * (r - 0.5)
                   for j in range(6)]
            if r == 0 and i == 0:
                pos[5] = -0.0  # exact negative zero
            if r == 0 and i == 1:
                eff[0] = 5e-324  # smallest positive subnormal float64
            if r == 1 and i == 2:
                vel[3] = float.fromhex("-0x0.8p-1022")  # -2**-1023, a negative subnormal
            msgs = [Msg("sensor_msgs/msg/JointState", {
                "header": header(ros, i, t - 1_000_000, ""),
                "name": list(JOINTS),
                "position": pos,
                "velocity": vel,
                "effort": eff,
            }) for ros in (1, 2)]
            add(f"/{robot}/joint_states", t, msgs[0], msgs[1], f"/{robot}/motoman_driver", i)

        # ---- /R/fts, 500 Hz, header stamp = log - 0.5 ms, frame "tool0"
        stream += 1
        times = periodic(duration_ns, 2_000_000, (41_005, 1_029_007)[r],
                         lambda k: ((k * 131) % 97) * 1_000)
        for k, t in enumerate(times):
            force = [2.5 * wave(0.031 * k + r), -1.25 * wave_cos(0.017 * k + 0.5 * r),
                     -4.905 + 0.05 * wave(0.9 * k)]
            torque = [0.11 * wave(0.05 * k), 0.07 * wave_cos(0.043 * k + r),
                      0.003 * wave(0.21 * k)]
            if r == 1 and k == 0:
                torque[2] = -0.0
            msgs = [Msg("geometry_msgs/msg/WrenchStamped", {
                "header": header(ros, k, t - 500_000, "tool0"),
                "wrench": Msg("geometry_msgs/msg/Wrench", {
                    "force": vec3(*force), "torque": vec3(*torque)}),
            }) for ros in (1, 2)]
            add(f"/{robot}/fts", t, msgs[0], msgs[1], f"/{robot}/fts_driver", k)

        # ---- /R/tool_offset, 8 Hz, Float32MultiArray with 2 values, dim label "xy"
        stream += 1
        times = periodic(duration_ns, 125_000_000, (61_000_011, 93_000_013)[r],
                         lambda m: ((m * 53) % 17) * 10_000)
        for m, t in enumerate(times):
            data = [f32(0.0012 * wave(0.4 * m + r)), f32(-0.0007 * wave_cos(0.3 * m + r))]
            if r == 0 and m == 0:
                data[1] = -0.0
            if r == 1 and m == 1:
                data[0] = f32(1.401298464324817e-45)  # smallest positive subnormal float32
            msg = Msg("std_msgs/msg/Float32MultiArray", {
                "layout": Msg("std_msgs/msg/MultiArrayLayout", {
                    "dim": [Msg("std_msgs/msg/MultiArrayDimension",
                                {"label": "xy", "size": 2, "stride": 2})],
                    "data_offset": 0,
                }),
                "data": data,
            })
            add(f"/{robot}/tool_offset", t, msg, msg, f"/{robot}/tool_offset_estimator", m)

        # ---- /R/pick_place_classify, 2 Hz, std_msgs/Bool
        stream += 1
        times = periodic(duration_ns, 500_000_000, (250_007_777, 311_003_333)[r])
        for n, t in enumerate(times):
            msg = Msg("std_msgs/msg/Bool", {"data": (n + r) % 3 != 1})
            add(f"/{robot}/pick_place_classify", t, msg, msg,
                f"/{robot}/pick_place_classifier", n)

        # ---- /R/robot_status, 10 Hz, industrial_msgs/RobotStatus
        stream += 1
        times = periodic(duration_ns, 100_000_000, (20_000_017, 70_000_019)[r],
                         lambda n: ((n * 29) % 7) * 100_000)
        failed = next(v for v in invs if v.outcome == "failure")
        for n, t in enumerate(times):
            inv = active(robot, t)
            error = robot == failed.robot and failed.end_ns <= t < failed.end_ns + 150_000_000
            if n == 0:  # the driver has not heard from the controller yet
                mode, states, code = MODE_UNKNOWN, [TRI_UNKNOWN] * 5, -1
            else:
                mode = MODE_AUTO
                states = [TRI_FALSE, TRI_TRUE, TRI_TRUE,
                          TRI_TRUE if inv else TRI_FALSE, TRI_TRUE if error else TRI_FALSE]
                code = 4021 if error else 0
            msgs = [Msg("industrial_msgs/msg/RobotStatus", {
                "header": header(ros, n, t - 300_000, ""),
                "mode": Msg("industrial_msgs/msg/RobotMode", {"val": mode}),
                "e_stopped": tri(states[0]),
                "drives_powered": tri(states[1]),
                "motion_possible": tri(states[2]),
                "in_motion": tri(states[3]),
                "in_error": tri(states[4]),
                "error_code": code,
            }) for ros in (1, 2)]
            add(f"/{robot}/robot_status", t, msgs[0], msgs[1], f"/{robot}/motoman_driver", n)

        # ---- /R/joint_path_command: 3 trajectories per robot (at the first 3 motion starts)
        stream += 1
        starts = [v.start_ns + 2_000_000 for v in invs if v.robot == robot]
        if len(starts) < 3:  # yk_architect: and the move back home after its place
            starts.append(next(v.end_ns for v in reversed(invs) if v.robot == robot) + 20_000_000)
        for n, t in enumerate(starts[:3]):
            points = []
            for p in range(3):
                last = p == 2
                points.append(Msg("trajectory_msgs/msg/JointTrajectoryPoint", {
                    "positions": [0.25 * wave(0.9 * p + j + n + r) for j in range(6)],
                    "velocities": [0.0 if last else 0.05 * wave_cos(p + j) for j in range(6)],
                    "accelerations": [],
                    "effort": [],
                    "time_from_start": duration_msg(p * 1_250_000_017),
                }))
            msgs = [Msg("trajectory_msgs/msg/JointTrajectory", {
                "header": header(ros, n, t - 250_000, ""),
                "joint_names": list(JOINTS),
                "points": points,
            }) for ros in (1, 2)]
            add(f"/{robot}/joint_path_command", t, msgs[0], msgs[1], f"/{robot}/move_group", n)

    # ---- /rosout: 5 lines, one per level, from two nodes
    stream += 1
    lines = [
        ("DEBUG", 20, "/yk_architect/motoman_driver", "trajectory buffer: 3 points queued",
         "joint_trajectory_streamer.cpp", "streamingThread", 311),
        ("INFO", 210, "/skillbase_executive", "Greifer geöffnet – b1 released",
         "executive.py", "on_place_done", 88),
        ("WARN", 400, "/yk_destroyer/motoman_driver", "joint_5_b effort 42.0 N·m above soft limit",
         "robot_state_interface.cpp", "publishStatus", 1207),
        ("ERROR", 560, "/skillbase_executive", "b2 slipped during place (Δ = 13.5 mm)",
         "executive.py", "on_place_done", 97),
        ("FATAL", 930, "/yk_destroyer/motoman_driver", "controller heartbeat lost: 2 × 100 ms",
         "tcp_client.cpp", "receiveMsg", 64),
    ]
    for n, (level, permille, node, text, file, function, line) in enumerate(lines):
        t = T0_NS + duration_ns * permille // 1000 + 777_777
        ros1 = Msg("rosgraph_msgs/msg/Log", {
            "header": header(1, n, t - 300_000, ""),
            "level": LOG_LEVELS[level][0],
            "name": node,
            "msg": text,
            "file": file,
            "function": function,
            "line": line,
            "topics": ["/rosout"] + ([f"/{node.split('/')[1]}/joint_states"]
                                     if "motoman" in node else []),
        })
        ros2 = Msg("rcl_interfaces/msg/Log", {
            "stamp": time_msg(t - 300_000),
            "level": LOG_LEVELS[level][1],
            "name": node.strip("/").replace("/", "."),
            "msg": text,
            "file": file,
            "function": function,
            "line": line,
        })
        add("/rosout", t, ros1, ros2, node, n)

    # ---- /diagnostics, 1 Hz
    stream += 1
    for n, t in enumerate(periodic(duration_ns, 1_000_000_000, 300_000_123)):
        msgs = [Msg("diagnostic_msgs/msg/DiagnosticArray", {
            "header": header(ros, n, t - 100_000, ""),
            "status": [Msg("diagnostic_msgs/msg/DiagnosticStatus", {
                "level": 0,
                "name": "yk_cell: controllers",
                "message": "both controllers connected",
                "hardware_id": "yrc1000",
                "values": [
                    Msg("diagnostic_msgs/msg/KeyValue",
                        {"key": "cabinet_temperature", "value": f"{22.5 + 0.25 * n} °C"}),
                    Msg("diagnostic_msgs/msg/KeyValue", {"key": "cycle", "value": str(n)}),
                ],
            })],
        }) for ros in (1, 2)]
        add("/diagnostics", t, msgs[0], msgs[1], "/diagnostic_aggregator", n)

    # ---- /tf, 10 Hz, world -> R/tool0 for both robots
    stream += 1
    for n, t in enumerate(periodic(duration_ns, 100_000_000, 7_000_029)):
        msgs = [Msg("tf2_msgs/msg/TFMessage",
                    {"transforms": [tool_transform(ros, r, n, t) for r in range(len(ROBOTS))]})
                for ros in (1, 2)]
        add("/tf", t, msgs[0], msgs[1], "/robot_state_publisher", n)

    # ---- cameras, 2 Hz each
    for k, cam in enumerate(CAMERAS):
        stream += 1
        for n, t in enumerate(periodic(duration_ns, 500_000_000, 41_000_017 + 1_000_003 * k)):
            add(cam[0], t, camera_msg(1, n, t, cam), camera_msg(2, n, t, cam), "/camera_driver", n)

    # ---- skill events (std_msgs/String with a JSON document)
    stream += 1
    start, end = run_events(duration_ns)
    events: list[tuple[str, int, dict[str, Any]]] = [
        ("/skillbase/run", start["time_ns"], start),
        ("/skillbase/run", end["time_ns"], end),
    ]
    for inv in invs:
        events.append(("/skillbase/invocation/start", inv.start_ns, inv.start_event()))
        events.append(("/skillbase/invocation/end", inv.end_ns, inv.end_event()))
    counters: dict[str, int] = {}
    for topic, t, ev in sorted(events, key=lambda e: e[1]):
        msg = Msg("std_msgs/msg/String", {"data": event_json(ev)})
        seq = counters.get(topic, 0)
        counters[topic] = seq + 1
        add(topic, t + EVENT_LATENCY_NS, msg, msg, "/skillbase_executive", seq, ev)

    recs.sort(key=lambda x: (x.log_ns, x.order, x.seq))
    # Unique log times: every reader's time order is then the one order of the recording.
    assert len({r.log_ns for r in recs}) == len(recs), "log times collide"
    return recs, invs


# --------------------------------------------------------------------------------------------
# Typestores and conversions to each writer's message objects
# --------------------------------------------------------------------------------------------


def make_typestore(store: Stores) -> Any:
    """A rosbags typestore with industrial_msgs (and, where missing, tf2_msgs) registered."""
    ts = get_typestore(store)
    types: dict[str, Any] = {}
    for name, text in INDUSTRIAL_MSGS.items():
        types.update(get_types_from_msg(text, name))
    for name, text in TF2_MSGS.items():
        if name not in ts.fielddefs:
            types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


NUMPY_DTYPES = {
    "bool": np.bool_, "byte": np.uint8, "char": np.uint8, "int8": np.int8, "uint8": np.uint8,
    "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
    "int64": np.int64, "uint64": np.uint64, "float32": np.float32, "float64": np.float64,
}


def check_fields(ts: Any, msg: Msg) -> list[tuple[str, Any]]:
    """The typestore's field list of ``msg``'s type, after checking ``msg`` names exactly those."""
    _consts, fields = ts.fielddefs[msg.msgtype]
    names = [name for name, _ in fields]
    if list(msg.fields) != names:
        raise ValueError(f"{msg.msgtype}: fields {list(msg.fields)} != typestore {names}")
    return fields


def to_rosbags(ts: Any, msg: Msg) -> Any:
    """Neutral tree -> rosbags dataclass instance (primitive sequences as numpy arrays)."""
    out = {}
    for name, (nodetype, detail) in check_fields(ts, msg):
        value = msg.fields[name]
        if nodetype == Nodetype.BASE:
            out[name] = value
        elif nodetype == Nodetype.NAME:
            out[name] = to_rosbags(ts, value)
        else:  # ARRAY or SEQUENCE
            (elemtype, elemdetail), _size = detail
            if elemtype == Nodetype.NAME:
                out[name] = [to_rosbags(ts, v) for v in value]
            elif elemdetail[0] == "string":
                out[name] = list(value)
            else:
                out[name] = np.array(value, dtype=NUMPY_DTYPES[elemdetail[0]])
    return ts.types[msg.msgtype](**out)


def to_cdr_dict(ts: Any, msg: Msg) -> dict[str, Any]:
    """Neutral tree -> nested dicts/lists, the input mcap-ros2-support's encoder accepts."""
    out: dict[str, Any] = {}
    for name, _ in check_fields(ts, msg):
        value = msg.fields[name]
        if isinstance(value, Msg):
            out[name] = to_cdr_dict(ts, value)
        elif isinstance(value, list):
            out[name] = [to_cdr_dict(ts, v) if isinstance(v, Msg) else v for v in value]
        else:
            out[name] = value
    return out


class GenpyTypes:
    """genpy classes (as mcap-ros1-support uses them), generated from rosbags' ROS 1 definitions.

    Each top-level type gets its own generated class, whose ``_full_text`` is what
    mcap-ros1-support stores as the schema; nested types use whichever generated class came
    first (genpy serializes by attribute, so the class identity does not matter).
    """

    def __init__(self, ts: Any) -> None:
        self.ts = ts
        self.tops: dict[str, Any] = {}
        self.classes: dict[str, Any] = {}

    def top(self, msgtype: str) -> Any:
        """The class of a top-level type, generated on first use."""
        name = denormalize_msgtype(msgtype)
        if name not in self.tops:
            text, md5 = self.ts.generate_msgdef(msgtype, ros_version=1)
            generated = genpy_dynamic.generate_dynamic(name, text)
            for k, cls in generated.items():
                self.classes.setdefault(k, cls)
            cls = self.tops[name] = generated[name]
            if cls._md5sum != md5:
                raise ValueError(f"{name}: genpy md5 {cls._md5sum} != rosbags md5 {md5}")
        return self.tops[name]

    def build(self, msg: Msg, top: bool = True) -> Any:
        """Neutral tree -> genpy message instance."""
        if msg.msgtype == "builtin_interfaces/msg/Time":
            return GenpyTime(msg.fields["sec"], msg.fields["nanosec"])
        if msg.msgtype == "builtin_interfaces/msg/Duration":
            return GenpyDuration(msg.fields["sec"], msg.fields["nanosec"])
        cls = self.top(msg.msgtype) if top else self.classes[denormalize_msgtype(msg.msgtype)]
        obj = cls()
        for name, _ in check_fields(self.ts, msg):
            value = msg.fields[name]
            if isinstance(value, Msg):
                value = self.build(value, top=False)
            elif isinstance(value, list):
                value = [self.build(v, top=False) if isinstance(v, Msg) else v for v in value]
            setattr(obj, name, value)
        return obj


# --------------------------------------------------------------------------------------------
# Writers
# --------------------------------------------------------------------------------------------


def write_bag1(path: Path, recs: list[Record], ts: Any, compression: str | None,
               skillbase: bool = True, shorten: str | None = None) -> None:
    """ROS 1 bag with rosbags; one connection per (topic, callerid) as rosbag record makes.

    With `shorten`, the 10th message on that topic is written 8 bytes short of its schema (a
    damaged payload inside an intact bag).
    """
    seen = 0
    writer = Bag1Writer(path)
    if compression:
        writer.set_compression(Bag1Writer.CompressionFormat[compression.upper()])
    writer.chunk_threshold = BAG1_CHUNK_BYTES
    conns: dict[tuple[str, str], Any] = {}
    with writer:
        for rec in recs:
            if rec.skillbase and not skillbase:
                continue
            key = (rec.topic, rec.callerid)
            if key not in conns:
                conns[key] = writer.add_connection(rec.topic, rec.ros1.msgtype, typestore=ts,
                                                   callerid=rec.callerid, latching=0)
            data = ts.serialize_ros1(to_rosbags(ts, rec.ros1), rec.ros1.msgtype)
            if rec.topic == shorten:
                seen += 1
                if seen == 10:
                    data = data[:-8]
            writer.write(conns[key], rec.log_ns, data)


def write_bag2(path: Path, recs: list[Record], ts: Any) -> None:
    """rosbag2 directory (metadata.yaml + one .mcap) with rosbags."""
    conns: dict[str, Any] = {}
    with Bag2Writer(path, version=Bag2Writer.VERSION_LATEST,
                    storage_plugin=StoragePlugin.MCAP) as writer:
        for rec in recs:
            if rec.topic not in conns:
                conns[rec.topic] = writer.add_connection(rec.topic, rec.ros2.msgtype, typestore=ts)
            data = ts.serialize_cdr(to_rosbags(ts, rec.ros2), rec.ros2.msgtype)
            writer.write(conns[rec.topic], rec.log_ns, data)


def write_mcap_ros2(path: Path, recs: list[Record], ts: Any, compression: CompressionType) -> None:
    """MCAP, profile ros2, with mcap-ros2-support's own CDR encoder (schemas: rosbags text)."""
    schemas: dict[str, Any] = {}
    with path.open("wb") as f, McapRos2Writer(f, chunk_size=MCAP_CHUNK_BYTES,
                                              compression=compression) as writer:
        for rec in recs:
            msgtype = rec.ros2.msgtype
            if msgtype not in schemas:
                text, _ = ts.generate_msgdef(msgtype, ros_version=2)
                schemas[msgtype] = writer.register_msgdef(msgtype, text)
            writer.write_message(rec.topic, schemas[msgtype], to_cdr_dict(ts, rec.ros2),
                                 log_time=rec.log_ns, publish_time=rec.log_ns - PUBLISH_LEAD_NS,
                                 sequence=rec.seq + 1)


def write_mcap_ros1(path: Path, recs: list[Record], ts: Any) -> None:
    """MCAP, profile ros1, with mcap-ros1-support (genpy serialization)."""
    types = GenpyTypes(ts)
    with path.open("wb") as f, McapRos1Writer(f, chunk_size=MCAP_CHUNK_BYTES) as writer:
        for rec in recs:
            writer.write_message(rec.topic, types.build(rec.ros1), log_time=rec.log_ns,
                                 publish_time=rec.log_ns - PUBLISH_LEAD_NS, sequence=rec.seq + 1)


def write_sidecar(path: Path, recs: list[Record]) -> None:
    """The skill events as JSON lines: {"topic", "time_ns" (the log time), "data" (the event)}."""
    with path.open("w", encoding="utf-8", newline="\n") as f:
        for rec in recs:
            if rec.skillbase:
                line = {"topic": rec.topic, "time_ns": rec.log_ns, "data": rec.event}
                f.write(event_json(line) + "\n")


def bag_header_fields(data: bytes) -> dict[str, tuple[int, bytes]]:
    """Fields of the bag header record at offset 13: name -> (offset of value, value bytes)."""
    (hlen,) = struct.unpack_from("<I", data, 13)
    pos, end = 17, 17 + hlen
    fields = {}
    while pos < end:
        (flen,) = struct.unpack_from("<I", data, pos)
        name, _, value = data[pos + 4:pos + 4 + flen].partition(b"=")
        fields[name.decode()] = (pos + 4 + len(name) + 1, value)
        pos += 4 + flen
    return fields


def make_active(src: Path, dst: Path) -> dict[str, int]:
    """Simulate ``rosbag record`` killed after its last chunk was closed.

    rosbag record writes the bag header once at open (index_pos = conn_count = chunk_count = 0,
    padded to 4096 bytes) and rewrites it, after appending the index (connection records and
    chunk-info records), only on a clean close.  So: keep ``src`` up to its ``index_pos`` (the
    chunks, each with its trailing index-data records), drop everything from there, and zero
    the three header fields in place (same widths, so no other byte moves).
    """
    data = bytearray(src.read_bytes())
    fields = bag_header_fields(bytes(data))
    index_pos = struct.unpack("<Q", fields["index_pos"][1])[0]
    info = {"source_size": len(data), "index_pos": index_pos,
            "conn_count": struct.unpack("<I", fields["conn_count"][1])[0],
            "chunk_count": struct.unpack("<I", fields["chunk_count"][1])[0]}
    del data[index_pos:]
    for name, width in (("index_pos", 8), ("conn_count", 4), ("chunk_count", 4)):
        off, value = fields[name]
        assert len(value) == width
        data[off:off + width] = bytes(width)
    dst.write_bytes(bytes(data))
    return info


# --------------------------------------------------------------------------------------------
# Reading back and comparing
# --------------------------------------------------------------------------------------------


def plain(obj: Any) -> Any:
    """Any decoded message (rosbags, genpy, mcap-ros2) or neutral tree -> comparable plain data.

    Floats become ("f", IEEE-754 bits) so that -0.0 != 0.0 and NaN payloads would count; genpy's
    Time/Duration (secs, nsecs) become {"sec", "nanosec"} like the others.
    """
    if isinstance(obj, Msg):
        return {k: plain(v) for k, v in obj.fields.items()}
    if isinstance(obj, (GenpyTime, GenpyDuration)):
        return {"sec": obj.secs, "nanosec": obj.nsecs}
    if isinstance(obj, np.ndarray):
        return [plain(v) for v in obj.tolist()]
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, (bytes, bytearray)):
        return list(obj)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (float, np.floating)):
        return ("f", struct.pack("<d", float(obj)).hex())
    if isinstance(obj, (int, np.integer, str)):
        return obj if isinstance(obj, str) else int(obj)
    if dataclasses.is_dataclass(obj):
        # rosbags dataclasses also list __msgtype__ and (AnyReader's) constants as fields;
        # ROS field names start with a lower-case letter, constants are upper-case.
        return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if f.name[:1].islower()}
    if hasattr(obj, "__slots__"):
        return {k: plain(getattr(obj, k)) for k in obj.__slots__}
    raise TypeError(f"cannot compare {type(obj)}")


def expect_equal(what: str, got: list[tuple[str, int, Any]], recs: list[Record], ros: int) -> None:
    """``got`` (topic, log time, decoded message) must equal ``recs`` exactly, in order."""
    if len(got) != len(recs):
        raise AssertionError(f"{what}: {len(got)} messages, expected {len(recs)}")
    for (topic, t, msg), rec in zip(got, recs, strict=True):
        want = rec.ros1 if ros == 1 else rec.ros2
        if topic != rec.topic or t != rec.log_ns or plain(msg) != plain(want):
            raise AssertionError(f"{what}: mismatch at {rec.topic} @ {rec.log_ns}")


def read_rosbags(path: Path) -> tuple[list[tuple[str, int, Any]], dict[str, int], list[Any]]:
    """All messages via rosbags' AnyReader (types from the definitions stored in the file)."""
    out = []
    with AnyReader([path]) as reader:
        conns = list(reader.connections)
        for conn, t, raw in reader.messages():
            out.append((conn.topic, t, reader.deserialize(raw, conn.msgtype)))
    counts: dict[str, int] = {}
    for topic, _, _ in out:
        counts[topic] = counts.get(topic, 0) + 1
    return out, counts, conns


def read_mcap(path: Path, ros: int) -> tuple[list[tuple[str, int, Any]], Any]:
    """All messages in file order, decoded by mcap-ros1-support or mcap-ros2-support."""
    factory = Ros1DecoderFactory() if ros == 1 else Ros2DecoderFactory()
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[factory])
        summary = reader.get_summary()
        out = [(ch.topic, m.log_time, decoded)
               for _s, ch, m, decoded in reader.iter_decoded_messages(log_time_order=False)]
    return out, summary


def raw_payloads(path: Path) -> list[tuple[str, int, bytes]]:
    """(topic, log time, serialized bytes) of every message, in file order / time order."""
    if path.suffix == ".mcap":
        with path.open("rb") as f:
            return [(ch.topic, m.log_time, m.data)
                    for _s, ch, m in make_reader(f).iter_messages(log_time_order=False)]
    with Bag1Reader(path) as reader:
        return [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]


def json_float(x: float) -> float:
    """float64 for JSON; Python's json writes repr(), which round-trips exactly."""
    if not math.isfinite(x):
        raise ValueError("non-finite float in expected data")
    return float(x)


def stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 10**9 + int(stamp.nanosec)


def expected_entries(msgs: list[tuple[str, int, Any]], ros: int) -> dict[str, list[dict]]:
    """expected.json content for one source: the signal topics as rosbags deserialized them."""
    out: dict[str, list[dict]] = {}
    for topic, t, msg in msgs:
        kind = topic.rsplit("/", 1)[-1]
        entry: dict[str, Any] = {"log_time_ns": t}
        if kind == "joint_states":
            entry["header_stamp_ns"] = stamp_ns(msg.header.stamp)
            if ros == 1:
                entry["header_seq"] = int(msg.header.seq)
            entry["frame_id"] = msg.header.frame_id
            entry["name"] = list(msg.name)
            for f in ("position", "velocity", "effort"):
                entry[f] = [json_float(v) for v in getattr(msg, f).tolist()]
        elif kind == "fts":
            entry["header_stamp_ns"] = stamp_ns(msg.header.stamp)
            if ros == 1:
                entry["header_seq"] = int(msg.header.seq)
            entry["frame_id"] = msg.header.frame_id
            w = msg.wrench
            entry["force"] = [json_float(w.force.x), json_float(w.force.y), json_float(w.force.z)]
            entry["torque"] = [json_float(w.torque.x), json_float(w.torque.y),
                               json_float(w.torque.z)]
        elif kind == "tool_offset":
            entry["layout"] = {
                "dim": [{"label": d.label, "size": int(d.size), "stride": int(d.stride)}
                        for d in msg.layout.dim],
                "data_offset": int(msg.layout.data_offset),
            }
            assert msg.data.dtype == np.float32
            entry["data"] = [json_float(v) for v in msg.data.tolist()]  # float32 -> exact f64
        elif kind == "pick_place_classify":
            entry["data"] = bool(msg.data)
        elif topic in {c[0] for c in CAMERAS}:
            entry["header_stamp_ns"] = stamp_ns(msg.header.stamp)
            if hasattr(msg, "encoding"):
                entry.update(encoding=msg.encoding, width=int(msg.width), height=int(msg.height),
                             step=int(msg.step))
            else:
                entry["format"] = msg.format
            entry["data_hex"] = bytes(msg.data.tolist()).hex()
        else:
            continue
        out.setdefault(topic, []).append(entry)
    return dict(sorted(out.items()))


def dump_expected(path: Path, doc: dict[str, Any]) -> None:
    """expected.json with one message per line (diff-friendly), otherwise plain JSON."""
    lines = ["{"]
    lines.append(f'  "about": {json.dumps(doc["about"], ensure_ascii=False)},')
    lines.append('  "sources": {')
    srcs = list(doc["sources"].items())
    for si, (src, topics) in enumerate(srcs):
        lines.append(f"    {json.dumps(src)}: {{")
        items = list(topics.items())
        for ti, (topic, entries) in enumerate(items):
            lines.append(f"      {json.dumps(topic)}: [")
            for ei, e in enumerate(entries):
                comma = "," if ei + 1 < len(entries) else ""
                lines.append("        " + json.dumps(e, ensure_ascii=False,
                                                     allow_nan=False) + comma)
            lines.append("      ]" + ("," if ti + 1 < len(items) else ""))
        lines.append("    }" + ("," if si + 1 < len(srcs) else ""))
    lines.append("  }")
    lines.append("}")
    text = "\n".join(lines) + "\n"
    assert json.loads(text) == doc
    path.write_text(text, encoding="utf-8")


# --------------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------------

OUTPUTS = ("cell_none.bag", "cell_bz2.bag", "cell_lz4.bag", "cell_nosk.bag", "cell_short.bag",
           "cell_nosk.skillbase.jsonl", "cell.bag.active", "cell_rosbag2", "cell_ros2.mcap",
           "cell_ros2_lz4.mcap", "cell_ros1.mcap", "expected.json")


def size_of(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("outdir", type=Path)
    parser.add_argument("--seconds", type=int, default=2, help="recording length (default 2)")
    parser.add_argument("--run-id", default=RUN_ID, help=f"the run id of the skill events (default {RUN_ID})")
    args = parser.parse_args(argv)
    globals()["RUN_ID"] = args.run_id  # read by the event builders
    if args.seconds < 1:
        parser.error("--seconds must be at least 1")
    out: Path = args.outdir
    out.mkdir(parents=True, exist_ok=True)
    for name in OUTPUTS:  # the writers refuse to overwrite; remove only our own outputs
        p = out / name
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()

    duration_ns = args.seconds * 10**9
    recs, invs = build_recording(duration_ns)
    ts1, ts2 = make_typestore(ROS1_STORE), make_typestore(ROS2_STORE)
    for rec in recs:  # every neutral tree matches the typestore (no field silently defaulted)
        to_rosbags(ts1, rec.ros1)
        to_rosbags(ts2, rec.ros2)

    for comp in (None, "bz2", "lz4"):
        write_bag1(out / f"cell_{comp or 'none'}.bag", recs, ts1, comp)
    write_bag1(out / "cell_nosk.bag", recs, ts1, None, skillbase=False)
    write_bag1(out / "cell_short.bag", recs, ts1, None, shorten="/yk_architect/joint_states")
    write_sidecar(out / "cell_nosk.skillbase.jsonl", recs)
    active = make_active(out / "cell_none.bag", out / "cell.bag.active")
    write_bag2(out / "cell_rosbag2", recs, ts2)
    write_mcap_ros2(out / "cell_ros2.mcap", recs, ts2, CompressionType.ZSTD)
    write_mcap_ros2(out / "cell_ros2_lz4.mcap", recs, ts2, CompressionType.LZ4)
    write_mcap_ros1(out / "cell_ros1.mcap", recs, ts1)

    # ---- read everything back
    nosk = [r for r in recs if not r.skillbase]
    report: list[tuple[str, dict[str, int], str]] = []
    expected_sources: dict[str, Any] = {}
    for name, ros, want in (("cell_none.bag", 1, recs), ("cell_bz2.bag", 1, recs),
                            ("cell_lz4.bag", 1, recs), ("cell_nosk.bag", 1, nosk),
                            ("cell_rosbag2", 2, recs)):
        msgs, counts, _ = read_rosbags(out / name)
        expect_equal(f"rosbags {name}", msgs, want, ros)
        report.append((name, counts, "rosbags"))
        if name in ("cell_none.bag", "cell_rosbag2"):
            expected_sources[name] = expected_entries(msgs, ros)

    for name, ros in (("cell_ros2.mcap", 2), ("cell_ros2_lz4.mcap", 2), ("cell_ros1.mcap", 1),
                      ("cell_rosbag2/cell_rosbag2.mcap", 2)):
        msgs, summary = read_mcap(out / name, ros)
        expect_equal(f"mcap {name}", msgs, recs, ros)
        counts = {summary.channels[c].topic: n
                  for c, n in summary.statistics.channel_message_counts.items()}
        comps = sorted({ci.compression or '""' for ci in summary.chunk_indexes})
        report.append((name, dict(sorted(counts.items())),
                       f"mcap ({len(summary.chunk_indexes)} chunks, compression {comps})"))

    # The independent encoders agree byte for byte: mcap-ros2-support's CDR with rosbags' CDR,
    # genpy's ROS 1 serialization with rosbags' ROS 1 serialization.
    cdr = raw_payloads(out / "cell_rosbag2" / "cell_rosbag2.mcap")
    assert raw_payloads(out / "cell_ros2.mcap") == cdr
    assert raw_payloads(out / "cell_ros2_lz4.mcap") == cdr
    assert raw_payloads(out / "cell_ros1.mcap") == raw_payloads(out / "cell_none.bag")

    # rosbags reads a single ROS 2 .mcap file too (not the ROS 1 one: it decodes CDR only).
    for name in ("cell_ros2.mcap", "cell_ros2_lz4.mcap"):
        msgs, counts, _ = read_rosbags(out / name)
        expect_equal(f"rosbags {name}", msgs, recs, 2)
        report.append((name, counts, "rosbags"))

    # The .active bag: byte-identical prefix of cell_none.bag except the zeroed header fields;
    # rosbags refuses it ("Bag is not indexed, reindex before reading.").
    act = (out / "cell.bag.active").read_bytes()
    src = (out / "cell_none.bag").read_bytes()
    assert len(act) == active["index_pos"] and act[4096 + 13:] == src[4096 + 13:active["index_pos"]]
    assert all(struct.unpack("<Q" if n == "index_pos" else "<I", v)[0] == 0
               for n, (_, v) in bag_header_fields(act).items() if n != "op")
    try:
        with Bag1Reader(out / "cell.bag.active"):
            pass
        raise AssertionError("rosbags opened cell.bag.active")
    except Exception as err:  # noqa: BLE001 - any refusal is the expected outcome
        if isinstance(err, AssertionError):
            raise
        active_msg = f"{type(err).__name__}: {err}"

    # Sidecar: one line per skill event, equal to the in-bag events.
    sidecar = (out / "cell_nosk.skillbase.jsonl").read_text("utf-8")
    side = [json.loads(line) for line in sidecar.splitlines()]
    inbag = [r for r in recs if r.skillbase]
    assert [(s["topic"], s["time_ns"], s["data"]) for s in side] == \
           [(r.topic, r.log_ns, json.loads(r.ros1.fields["data"])) for r in inbag]

    about = {
        "generator": "make_bags.py",
        "seconds": args.seconds,
        "t0_ns": T0_NS,
        "typestores": {"ros1": ROS1_STORE.value, "ros2": ROS2_STORE.value},
        "note": "values as rosbags deserializes them; float64 exact (repr), float32 widened "
                "exactly to float64; header_seq only in the ROS 1 source",
    }
    dump_expected(out / "expected.json", {"about": about, "sources": expected_sources})

    # ---- report
    print(f"recording: {args.seconds} s, {len(recs)} messages, {len(invs)} invocations")
    for inv in invs:
        print(f"  invocation {inv.invocation_id}: {inv.robot:12s} {inv.skill:5s} {inv.brick} "
              f"[{(inv.start_ns - T0_NS) / 1e9:.6f}, {(inv.end_ns - T0_NS) / 1e9:.6f}) s "
              f"{inv.outcome}" + (f" ({inv.failure_mode})" if inv.failure_mode else ""))
    print("\nmessages per topic as read back (all compared bit-exact with the source trees):")
    for i, (name, _counts, how) in enumerate(report):
        print(f"  [{i}] {name}: {how}")
    topics = sorted({t for _n, counts, _h in report for t in counts})
    print("  " + " " * 34 + "".join(f"{f'[{i}]':>6s}" for i in range(len(report))))
    for topic in topics:
        print(f"  {topic:34s}" + "".join(f"{counts.get(topic, 0):6d}" for _n, counts, _h in report))
    print(f"\ncell.bag.active: cut at index_pos={active['index_pos']} of "
          f"{active['source_size']} bytes (was conn_count={active['conn_count']}, "
          f"chunk_count={active['chunk_count']}); rosbags: {active_msg}")
    print("\nsizes (bytes):")
    for name in OUTPUTS:
        print(f"  {size_of(out / name):9d}  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
