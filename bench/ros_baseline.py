"""Python baseline for `skillbase bench ingest --log-set ros1|ros2`: `rosbags` reads every message.

Usage: python ros_baseline.py PATH [PATH ...]   (ROS 1 .bag files or rosbag2 directories)

What a user writes instead of skillbase: `rosbags.highlevel.AnyReader` over the recordings and
`reader.deserialize` of every message (no tables written). Prints JSON: files, bytes, messages,
seconds.
"""
import json
import sys
import time
from pathlib import Path

from rosbags.highlevel import AnyReader


def main(paths):
    t0 = time.perf_counter()
    total, messages = 0, 0
    for p in map(Path, paths):
        total += sum(f.stat().st_size for f in ([p] if p.is_file() else p.rglob("*")) if f.is_file())
        with AnyReader([p]) as reader:
            for conn, _t, raw in reader.messages():
                reader.deserialize(raw, conn.msgtype)
                messages += 1
    print(json.dumps({"files": len(paths), "bytes": total, "messages": messages,
                      "seconds": time.perf_counter() - t0}))


if __name__ == "__main__":
    main(sys.argv[1:])
