"""Checks a skillbase LeRobot export with cameras against the MCAP run logs, independently.

Usage: python lerobot_cameras.py DATASET_DIR RUNS_DIR CAMERA [MEAN_ABS_DIFF]

Opens the dataset with the real `lerobot` package (offline), iterates every frame and checks the
shape and type of `observation.images.CAMERA`. For every 5th frame it then finds, in the MCAP
file of the frame's run (read with the `mcap` package, decoded with Pillow), the latest frame of
`/camera/CAMERA/image` at or before the frame's `frame_time_ns`, and checks that lerobot's pixels
equal that PNG's: exactly, or (a lossy video feature) within MEAN_ABS_DIFF on average over the
frame's pixels (0..255), and nearer to it than to the logged frames before and after it. Prints
JSON: frames, checked, shape, worst mean absolute difference. Exits non-zero on any mismatch.
"""

import base64
import bisect
import io
import json
import pathlib
import sys

import numpy as np
import pyarrow.parquet as pq
from mcap.reader import make_reader
from PIL import Image
from lerobot.datasets.lerobot_dataset import LeRobotDataset

root, runs_dir, camera = sys.argv[1], pathlib.Path(sys.argv[2]), sys.argv[3]
tolerance = float(sys.argv[4]) if len(sys.argv) > 4 else 0.0
key = f"observation.images.{camera}"

# every run's camera frames, from the MCAP files: run id -> (log times, PNG bytes)
logged = {}
for path in sorted(runs_dir.glob("*.mcap")):
    with path.open("rb") as f:
        reader = make_reader(f)
        run_id = next(m.metadata["run_id"] for m in reader.iter_metadata() if m.name == "skillbase.run")
    with path.open("rb") as f:
        times, pngs = [], []
        for _s, _c, m in make_reader(f).iter_messages(topics=[f"/camera/{camera}/image"]):
            times.append(m.log_time)
            pngs.append(base64.b64decode(json.loads(m.data)["data"]))
    logged[run_id] = (times, pngs)

episodes = pq.read_table(pathlib.Path(root) / "meta/episodes/chunk-000/file-000.parquet").to_pydict()
run_of = dict(zip(episodes["episode_index"], episodes["run_id"]))

ds = LeRobotDataset("skillbase/export", root=root)
frames = checked = 0
shape = None
worst = 0.0


def png_pixels(data):
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB")).astype(np.int16)

for i in range(len(ds)):
    item = ds[i]
    img = item[key]
    frames += 1
    if shape is None:
        shape = list(img.shape)
    if list(img.shape) != shape or str(img.dtype) != "torch.float32" or img.shape[0] != 3:
        sys.exit(f"frame {i}: {key} is {img.dtype} {list(img.shape)}, first was {shape}")
    if i % 5:
        continue
    times, pngs = logged[run_of[int(item["episode_index"])]]
    k = bisect.bisect_right(times, int(item["frame_time_ns"])) - 1
    if k < 0:
        sys.exit(f"frame {i}: no logged frame at or before {int(item['frame_time_ns'])}")
    want = png_pixels(pngs[k])
    got = (img.numpy() * 255.0).round().astype(np.int16).transpose(1, 2, 0)
    if got.shape != want.shape:
        sys.exit(f"frame {i}: {got.shape} pixels, the logged frame has {want.shape}")
    diff = float(np.abs(got - want).mean())
    worst = max(worst, diff)
    if diff > tolerance:
        sys.exit(f"frame {i}: pixels differ from the logged frame at {times[k]} ns by {diff:.2f} on average")
    # a lossy frame must still be the right one: nearer to it than to a neighbour that differs
    # from it by more than the tolerance allows
    for j in (k - 1, k + 1):
        if tolerance and 0 <= j < len(pngs) and pngs[j] != pngs[k]:
            neighbour = png_pixels(pngs[j])
            if float(np.abs(neighbour - want).mean()) <= 2 * tolerance:
                continue
            other = float(np.abs(got - neighbour).mean())
            if other < diff:
                sys.exit(f"frame {i}: nearer to the logged frame at {times[j]} ns than to {times[k]} ns")
    checked += 1
print(json.dumps({"frames": frames, "checked": checked, "shape": shape, "worst_mean_abs_diff": worst}))
