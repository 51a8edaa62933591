"""Log sets for `skillbase bench ingest --log-set ros1|ros2`, written by `rosbags`.

Usage: python ros_logs.py OUT_DIR {ros1,ros2} SIZE_MIB [FILE_MIB]

Two arms (`yk_architect`, `yk_destroyer`), each with `sensor_msgs/JointState` (6 joints) at
100 Hz and `geometry_msgs/WrenchStamped` at 500 Hz, plus the skill events of one Pick/Place every
2 s on `/skillbase/*`: what a real cell records, minus cameras. Files of FILE_MIB (default 128)
until SIZE_MIB is reached: `cell-NNN.bag` (ROS 1, uncompressed chunks) or `cell-NNN/` (rosbag2
directories with one MCAP each). Values are functions of the sample index: the same arguments give
the same files. Prints JSON: files, bytes, messages.
"""
import json
import math
import sys
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer as Bag1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Bag2
from rosbags.typesys import Stores, get_typestore

T0 = 1_700_000_000 * 10**9
ROBOTS = ("yk_architect", "yk_destroyer")
JOINTS = ["joint_1_s", "joint_2_l", "joint_3_u", "joint_4_r", "joint_5_b", "joint_6_t"]


def stamp(ts, ros1, ns):
    if ros1:
        return ts.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    return ts.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def header(ts, ros1, seq, ns, frame):
    H = ts.types["std_msgs/msg/Header"]
    if ros1:
        return H(seq=seq, stamp=stamp(ts, ros1, ns), frame_id=frame)
    return H(stamp=stamp(ts, ros1, ns), frame_id=frame)


class Events:
    """Skill events: one Pick then one Place per arm every 2 s, ids counting up per file."""

    def __init__(self, run_id):
        self.run_id, self.next = run_id, 1

    def at(self, k, t_ns):
        """The events of 2-second slot k (start at its first sample)."""
        out, base = [], T0 + k * 2 * 10**9
        for r, robot in enumerate(ROBOTS):
            for j, (skill, verb) in enumerate((("Pick", "pick"), ("Place", "place"))):
                s = base + r * 100_000_000 + j * 900_000_000
                e = s + 800_000_000
                info = {"run_id": self.run_id, "invocation_id": self.next, "parent_id": None, "step_index": k + 1,
                        "kind": "atomic", "skill": skill, "verb": verb, "meta_skill": None, "robots": [robot],
                        "object": "lego_brick", "brick": f"b{k}", "policy": None, "params": {},
                        "predicted_p_fail": 0.05, "context": {}}
                self.next += 1
                out.append((s, "/skillbase/invocation/start", {"start_ns": s, **info, "pre": []}))
                out.append((e, "/skillbase/invocation/end", {"start_ns": s, "end_ns": e, "duration_ns": e - s, **info,
                            "outcome": "success", "failure_mode": None, "detected": None, "pre": [], "post": []}))
        return out


def write_file(path, kind, ts, first_sample, file_bytes):
    """One file from sample `first_sample` (1 ms steps) until about `file_bytes`; returns (samples, messages)."""
    ros1 = kind == "ros1"
    JS, WS = ts.types["sensor_msgs/msg/JointState"], ts.types["geometry_msgs/msg/WrenchStamped"]
    W, V3, S = ts.types["geometry_msgs/msg/Wrench"], ts.types["geometry_msgs/msg/Vector3"], ts.types["std_msgs/msg/String"]
    ser = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    names = {"js": "sensor_msgs/msg/JointState", "w": "geometry_msgs/msg/WrenchStamped", "s": "std_msgs/msg/String"}
    if ros1:
        w = Bag1(path)
    else:
        w = Bag2(path, version=9, storage_plugin=StoragePlugin.MCAP)
    written, messages, i = 0, 0, first_sample
    events = Events(f"bench-{path.name}")
    with w:
        conns = {}
        for robot in ROBOTS:
            conns[(robot, "js")] = w.add_connection(f"/{robot}/joint_states", names["js"], typestore=ts)
            conns[(robot, "w")] = w.add_connection(f"/{robot}/fts", names["w"], typestore=ts)
        for t in ("run", "invocation/start", "invocation/end"):
            conns[t] = w.add_connection(f"/skillbase/{t}", names["s"], typestore=ts)

        def put(conn, ns, msg, typename):
            nonlocal written, messages
            data = ser(msg, typename)
            w.write(conn, ns, data)
            written += len(data)
            messages += 1

        run = {"event": "start", "run_id": events.run_id, "time_ns": T0 + i * 10**6, "metadata": {"design": "bench"}}
        put(conns["run"], T0 + i * 10**6, S(data=json.dumps(run)), names["s"])
        pending = []
        while written < file_bytes:
            ns = T0 + i * 10**6
            if i % 2000 == 0:
                pending = sorted(pending + events.at(i // 2000, ns), key=lambda e: e[0])
            while pending and pending[0][0] <= ns:
                t, topic, ev = pending.pop(0)
                put(conns[topic.removeprefix("/skillbase/")], t, S(data=json.dumps(ev)), names["s"])
            for r, robot in enumerate(ROBOTS):
                x = 0.001 * i + r
                if i % 10 == 0:
                    q = np.array([math.sin(x + j) for j in range(6)], dtype=np.float64)
                    msg = JS(header=header(ts, ros1, i // 10, ns - 10**6, ""), name=JOINTS, position=q,
                             velocity=q * 0.5, effort=q * 3.0)
                    put(conns[(robot, "js")], ns, msg, names["js"])
                if i % 2 == 0:
                    f = V3(x=math.cos(x), y=math.sin(x), z=-9.81 + 0.1 * math.sin(3 * x))
                    tq = V3(x=0.01 * math.sin(x), y=0.02, z=-0.03)
                    msg = WS(header=header(ts, ros1, i // 2, ns - 500_000, "tool0"), wrench=W(force=f, torque=tq))
                    put(conns[(robot, "w")], ns, msg, names["w"])
            i += 1
    return i - first_sample, messages


def main(out, kind, size_mib, file_mib=128):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ts = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)
    total, files, messages, sample, n = 0, 0, 0, 0, 0
    while total < size_mib << 20:
        path = out / (f"cell-{n:03}.bag" if kind == "ros1" else f"cell-{n:03}")
        samples, m = write_file(path, kind, ts, sample, min(file_mib, size_mib) << 20)
        sample += samples
        messages += m
        files += 1
        n += 1
        total += sum(p.stat().st_size for p in ([path] if path.is_file() else path.rglob("*")) if p.is_file())
        print(f"{path}: {total >> 20} MiB so far", file=sys.stderr)
    print(json.dumps({"files": files, "bytes": total, "messages": messages}))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), *(int(a) for a in sys.argv[4:5]))
