#!/usr/bin/env python3
# Copyright 2025 The skillbase authors
# SPDX-License-Identifier: Apache-2.0
"""Write tiny ROS recordings as fuzzing seeds: a few messages, several chunks, every container.

The fuzzers mutate small inputs thousands of times a second; the test recordings of
``ingest/tests/ros/make_bags.py`` are 100-250 kB each, which makes them 100x slower to fuzz.
These hold the same structures (connections, chunks in each compression, an index, ROS 1 and
ROS 2 schemas with nested types, arrays and strings) in one to three kilobytes.

Usage::

    python tiny_recordings.py OUTDIR

Writes ``tiny_{none,bz2,lz4}.bag``, ``tiny.bag.active`` (the uncompressed bag cut before its
index), ``tiny_ros2.mcap``, ``tiny_ros2_lz4.mcap`` and ``tiny_ros1.mcap``, all written by
third-party writers (rosbags, mcap-ros1-support, mcap-ros2-support). Deterministic.
"""

from __future__ import annotations

import struct
import sys
from pathlib import Path

from mcap.writer import CompressionType
from mcap_ros1.writer import Writer as McapRos1Writer
from mcap_ros2.writer import Writer as McapRos2Writer
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.typesys import Stores, get_typestore

T0 = 1_700_000_000_000_000_000
JOINTS = ["s", "l"]


def ros1_messages(ts):
    """(topic, msgtype, log_ns, message) of a tiny recording, ROS 1 types."""
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    JointState = ts.types["sensor_msgs/msg/JointState"]
    String = ts.types["std_msgs/msg/String"]
    Bool = ts.types["std_msgs/msg/Bool"]
    import numpy as np

    out = []
    for k in range(4):
        ns = T0 + k * 10_000_000
        stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        js = JointState(
            header=Header(seq=k, stamp=stamp, frame_id="base"),
            name=JOINTS,
            position=np.array([0.1 * k, -0.2], dtype=np.float64),
            velocity=np.array([], dtype=np.float64),
            effort=np.array([1.5, 2.5], dtype=np.float64),
        )
        out.append(("/arm/joint_states", "sensor_msgs/msg/JointState", ns, js))
        if k % 2 == 0:
            out.append(("/arm/classify", "std_msgs/msg/Bool", ns + 1, Bool(data=k == 0)))
    out.append(("/skillbase/note", "std_msgs/msg/String", T0 + 5, String(data="pick b1")))
    return out


def write_bag(path: Path, ts, compression: str | None) -> None:
    writer = Bag1Writer(path)
    if compression:
        writer.set_compression(Bag1Writer.CompressionFormat[compression.upper()])
    writer.chunk_threshold = 256
    conns = {}
    with writer:
        for topic, msgtype, ns, msg in ros1_messages(ts):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], ns, ts.serialize_ros1(msg, msgtype))


def cut_before_index(bag: bytes) -> bytes:
    """The bag as a recorder that died leaves it: index position 0, no index records."""
    # the bag header record starts at 13: u32 header length, then fields name=value
    (hlen,) = struct.unpack_from("<I", bag, 13)
    pos = 17
    index_pos = None
    while pos < 17 + hlen:
        (flen,) = struct.unpack_from("<I", bag, pos)
        field = bag[pos + 4 : pos + 4 + flen]
        name, _, value = field.partition(b"=")
        if name == b"index_pos":
            (index_pos,) = struct.unpack("<Q", value)
            at = pos + 4 + len(name) + 1
            bag = bag[:at] + b"\0" * 8 + bag[at + 8 :]
        pos += 4 + flen
    assert index_pos is not None
    return bag[:index_pos]


def write_mcap_ros2(path: Path, ts, compression: CompressionType) -> None:
    with path.open("wb") as f, McapRos2Writer(f, chunk_size=200, compression=compression) as w:
        schemas = {}
        for k in range(4):
            ns = T0 + k * 10_000_000
            for msgtype, msg in [
                ("sensor_msgs/msg/JointState", {
                    "header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": "base"},
                    "name": JOINTS, "position": [0.1 * k, -0.2], "velocity": [], "effort": [1.5, 2.5],
                }),
                ("std_msgs/msg/String", {"data": "x" * k}),
            ]:
                if msgtype not in schemas:
                    text, _ = ts.generate_msgdef(msgtype, ros_version=2)
                    schemas[msgtype] = w.register_msgdef(msgtype, text)
                topic = "/arm/joint_states" if "Joint" in msgtype else "/arm/note"
                w.write_message(topic, schemas[msgtype], msg, log_time=ns, publish_time=ns, sequence=k)


def write_mcap_ros1(path: Path) -> None:
    from mcap_ros1._vendor.genpy import dynamic  # type: ignore[attr-defined]

    text = "string data\nint32[] values\n"
    cls = dynamic.generate_dynamic("fuzz_msgs/Note", text)["fuzz_msgs/Note"]
    with path.open("wb") as f, McapRos1Writer(f, chunk_size=200) as w:
        for k in range(4):
            w.write_message("/arm/note", cls(data="n" * k, values=list(range(k))), log_time=T0 + k, publish_time=T0 + k, sequence=k)


def main() -> None:
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    ts1 = get_typestore(Stores.ROS1_NOETIC)
    ts2 = get_typestore(Stores.ROS2_HUMBLE)
    for c in [None, "bz2", "lz4"]:
        p = out / f"tiny_{c or 'none'}.bag"
        p.unlink(missing_ok=True)
        write_bag(p, ts1, c)
    (out / "tiny.bag.active").write_bytes(cut_before_index((out / "tiny_none.bag").read_bytes()))
    write_mcap_ros2(out / "tiny_ros2.mcap", ts2, CompressionType.ZSTD)
    write_mcap_ros2(out / "tiny_ros2_lz4.mcap", ts2, CompressionType.LZ4)
    write_mcap_ros1(out / "tiny_ros1.mcap")
    for p in sorted(out.iterdir()):
        print(f"{p.stat().st_size:8d}  {p.name}")


if __name__ == "__main__":
    main()
