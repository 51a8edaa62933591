"""Opens a skillbase LeRobot export with the real `lerobot` package (offline) and iterates it.

Usage: python lerobot_open.py DATASET_DIR
Prints JSON: frames, episodes, feature shapes (images: as decoded), next.success of each episode's last frame, and
the task of the first frame. Exits non-zero if lerobot cannot load or iterate the dataset.
"""

import json
import sys

from lerobot.datasets.lerobot_dataset import LeRobotDataset

root = sys.argv[1]
ds = LeRobotDataset("skillbase/export", root=root)
last_success = {}
frames = 0
state_shape = action_shape = None
task0 = None
image_shapes = {}
for i in range(len(ds)):
    item = ds[i]
    for k, v in item.items():
        if k.startswith("observation.images."):
            image_shapes[k] = list(v.shape)
    frames += 1
    state_shape = list(item["observation.state"].shape)
    action_shape = list(item["action"].shape)
    if task0 is None:
        task0 = item["task"]
    if bool(item["next.done"]):
        last_success[str(int(item["episode_index"]))] = bool(item["next.success"])
print(
    json.dumps(
        {
            "frames": frames,
            "episodes": ds.num_episodes,
            "meta_frames": ds.meta.total_frames,
            "state_shape": state_shape,
            "action_shape": action_shape,
            "last_success": last_success,
            "task0": task0,
            "image_shapes": image_shapes,
        }
    )
)
