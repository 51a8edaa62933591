"""Baseline of `skillbase bench export`: the `lerobot` package's own writing path.

Usage: python export_lerobot_baseline.py SKILLBASE_DATASET OUT_DIR MAX_FRAMES

Reads the frames of a skillbase LeRobot export (untimed), then writes the first MAX_FRAMES of
them (whole episodes) with `LeRobotDataset.create` + `add_frame` + `save_episode` + `finalize`
(timed) — the path a user's own converter would take. Image features are decoded to arrays
(untimed) and written by lerobot as images. Prints JSON {frames, episodes, seconds}.
"""

import glob
import io
import json
import sys
import time

import numpy as np
import pyarrow.parquet as pq
from PIL import Image
from lerobot.datasets.lerobot_dataset import LeRobotDataset

src, out, max_frames = sys.argv[1], sys.argv[2], int(sys.argv[3])
info = json.load(open(f"{src}/meta/info.json"))
auto = {"timestamp", "frame_index", "episode_index", "index", "task_index"}
features = {k: dict(v, shape=tuple(v["shape"])) for k, v in info["features"].items() if k not in auto}
tasks = pq.read_table(f"{src}/meta/tasks.parquet").to_pandas()
task_of = {int(i): t for t, i in zip(tasks.index, tasks["task_index"])}

# the frames, as numpy (not timed)
episodes = []
current, current_ep = [], None
for path in sorted(glob.glob(f"{src}/data/*/*.parquet")):
    t = pq.read_table(path).to_pydict()
    for i in range(len(t["index"])):
        ep = t["episode_index"][i]
        if ep != current_ep and current:
            episodes.append(current)
            current = []
            if sum(len(e) for e in episodes) >= max_frames:
                break
        current_ep = ep
        frame = {"task": task_of[t["task_index"][i]]}
        for k, ft in features.items():
            v = t[k][i]
            if ft["dtype"] == "string":
                frame[k] = v
            elif ft["dtype"] == "image":
                frame[k] = np.asarray(Image.open(io.BytesIO(v["bytes"])).convert("RGB"))
            elif ft["shape"] == (1,):
                frame[k] = np.array([v], dtype=np.bool_ if ft["dtype"] == "bool" else ft["dtype"])
            else:
                frame[k] = np.asarray(v, dtype=ft["dtype"])
        current.append(frame)
    if sum(len(e) for e in episodes) >= max_frames:
        break
if current and sum(len(e) for e in episodes) < max_frames:
    episodes.append(current)

start = time.perf_counter()
ds = LeRobotDataset.create(
    "skillbase/baseline", fps=info["fps"], root=out, features=features, use_videos=False, robot_type=info["robot_type"]
)
for ep in episodes:
    for frame in ep:
        ds.add_frame(frame)
    ds.save_episode()
ds.finalize()
seconds = time.perf_counter() - start
print(json.dumps({"frames": sum(len(e) for e in episodes), "episodes": len(episodes), "seconds": seconds}))
