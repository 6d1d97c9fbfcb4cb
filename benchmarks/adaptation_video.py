"""The README's picture: a committed Navigation2D model before adaptation and after each step, as a GIF.

    python benchmarks/adaptation_video.py            # docs/img/navigation_adaptation.gif (+ its last frame as PNG)

It uses ``benchmarks/models/navigation/meta_trpo_seed0.zip`` (the Table 4 reproduction, see docs/results.md) and
:func:`sb3_meta.common.video.record_adaptation`, as ``python -m sb3_meta record-video`` does for a zoo run.
"""

from __future__ import annotations

import argparse
import pathlib

import torch as th
from PIL import Image

import sb3_meta
from sb3_meta import MetaTRPO
from sb3_meta.common.video import record_adaptation, save_video

ROOT = pathlib.Path(__file__).resolve().parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", default=str(ROOT / "models" / "navigation" / "meta_trpo_seed0.zip"))
    parser.add_argument("--task-index", type=int, default=1, help="which held-out goal of the seed-0 draw")
    parser.add_argument("--n-steps", type=int, default=2)
    parser.add_argument("-o", "--output", default=str(ROOT.parent / "docs" / "img" / "navigation_adaptation.gif"))
    args = parser.parse_args()
    th.set_num_threads(1)
    th.manual_seed(0)
    model = MetaTRPO.load(args.model, device="cpu")
    env = sb3_meta.Navigation2DEnv(n_envs=model.episodes_per_task, seed=1, split="test")
    task = env.sample_tasks(args.task_index + 1, seed=0)[args.task_index]
    video = record_adaptation(model, env, task, n_steps=args.n_steps, frame_skip=2, fps=15)
    print(f"{task}: returns {[round(r, 2) for r in video.returns]} after 0..{args.n_steps} steps")
    print(save_video(video, args.output))
    still = pathlib.Path(args.output).with_suffix(".png")
    Image.fromarray(video.frames[-1]).save(still)
    print(still)


if __name__ == "__main__":
    main()
