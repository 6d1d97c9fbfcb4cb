"""Watch a meta-learner adapt: an episode of one held-out task before adaptation and after each step, side by side.

:func:`record_adaptation` adapts with the meta-test protocol (:func:`~sb3_meta.common.meta_learner.run_meta_test`)
on an evaluation env, then plays one episode per stage on a rendering env and returns the frames:

- MuJoCo and MetaWorld families through their own renderers (``render_mode="rgb_array"``; headless machines need
  ``MUJOCO_GL=egl``);
- 2D goal tasks whose observation is the position (Navigation2D) as an animated plot of the paths, the goal a star.

:func:`save_video` writes a GIF (Pillow, a matplotlib dependency) or an MP4 (``imageio[ffmpeg]``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from sb3_meta.common.checks import check_count
from sb3_meta.common.collection import Episode, PolicyActors, collect_episodes
from sb3_meta.common.meta_learner import MetaLearner, run_meta_test
from sb3_meta.vec_env.task_vec_env import get_task_vec_env

__all__ = ["AdaptationVideo", "record_adaptation", "revealing_task", "save_video"]


@dataclass
class AdaptationVideo:
    """The frames of one task's episodes after ``0 .. n_steps`` adaptation steps, side by side.

    ``frames`` is ``(T, H, W, 3)`` uint8; ``returns[k]`` the return of the episode shown after ``k`` steps.
    """

    task: Any
    frames: np.ndarray
    returns: list[float]
    fps: int
    episodes: list[Episode] = field(default_factory=list)


def revealing_task(tasks: Sequence[Any]) -> Any:
    """The task of ``tasks`` whose adaptation a video shows best: for goal tasks (a ``goal`` attribute) the goal farthest
    from the origin, where the goal families start (a goal next to the start looks reached before adaptation); else
    the first task.

    :param tasks: candidate tasks, e.g. a few held-out draws
    """
    if not tasks:
        raise ValueError("revealing_task needs at least one task.")
    goals = [getattr(task, "goal", None) for task in tasks]
    if any(goal is None for goal in goals):
        return tasks[0]
    distances = [float(np.linalg.norm(np.asarray(goal, dtype=np.float64))) for goal in goals]
    return tasks[int(np.argmax(distances))]


def record_adaptation(
    model: MetaLearner,
    env: VecEnv,
    task: Any = None,
    n_steps: int = 1,
    render_env: VecEnv | None = None,
    episodes: int | None = None,
    inner_lr: float | Sequence[float] | None = None,
    frame_skip: int = 1,
    fps: int = 30,
) -> AdaptationVideo:
    """Adapt ``model`` to ``task`` on ``env``, then record one episode of it with each stage's policy.

    :param model: a :class:`~sb3_meta.common.meta_learner.MetaLearner` (MetaTRPO, MetaPPO, MQL...)
    :param env: the evaluation TaskVecEnv the adaptation episodes are collected on
    :param task: the task (default: :func:`revealing_task` of 8 tasks of ``env``'s split drawn with seed 0)
    :param n_steps: adaptation steps; the video shows ``n_steps + 1`` panels
    :param render_env: a one-sub-env TaskVecEnv made with ``render_mode="rgb_array"``; ``None`` draws the paths
        instead, for 2D goal tasks whose observation is the position (Navigation2D)
    :param episodes: adaptation episodes per step (default: the model's ``episodes_per_task``)
    :param inner_lr: test-time step sizes (MAML-style learners)
    :param frame_skip: keep every ``frame_skip``-th frame
    :param fps: frames per second of the video
    """
    n_steps = check_count("n_steps", n_steps, minimum=0)
    frame_skip = check_count("frame_skip", frame_skip)
    if task is None:
        task = revealing_task(get_task_vec_env(env).sample_tasks(8, seed=0))
    run = run_meta_test(model, env, [task], n_steps, episodes, inner_lr=inner_lr, collect_final=False)
    shown = render_env if render_env is not None else env
    panels, chosen = [], []
    for step, policies in enumerate(run.policies):
        grab = _FrameGrabber(render_env, frame_skip) if render_env is not None else None
        collected = collect_episodes(shown, [task], 1, PolicyActors(policies, deterministic=True), on_step=grab)
        assert collected is not None
        episode = collected[0][0][0]
        chosen.append(episode)
        title = f"after {step} step{'s' if step != 1 else ''}: return {_episode_return(episode):.1f}"
        if render_env is None:
            panels.append(_path_frames(episode, task, title, frame_skip))
        elif grab is not None and grab.frames:
            panels.append(_label(np.stack(grab.frames), title))
        else:
            raise ValueError(f"The episode after {step} steps ended before a frame was rendered.")
    return AdaptationVideo(task, _side_by_side(panels), [_episode_return(e) for e in chosen], fps, chosen)


def save_video(video: AdaptationVideo, path: str | Path) -> str:
    """Write ``video`` to ``path``: ``.gif`` (Pillow) or ``.mp4`` (``imageio`` with ffmpeg)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        from PIL import Image

        images = [Image.fromarray(frame) for frame in video.frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / video.fps), loop=0)
    elif path.suffix.lower() == ".mp4":
        try:
            import imageio.v2 as imageio
        except ImportError as error:
            message = "MP4 files need imageio with ffmpeg: pip install 'imageio[ffmpeg]' (or write a .gif)."
            raise ImportError(message) from error
        imageio.mimwrite(path, list(_macro_blocks(video.frames)), fps=video.fps)
    else:
        raise ValueError(f"save_video writes .gif or .mp4 files, got {path.name!r}.")
    return str(path)


class _FrameGrabber:
    """The collector's ``on_step``: every ``frame_skip``-th frame of a one-sub-env rendering VecEnv."""

    def __init__(self, render_env: VecEnv, frame_skip: int) -> None:
        self.render_env, self.frame_skip = render_env, frame_skip
        self.frames: list[np.ndarray] = []
        self.steps = 0

    def __call__(self, dones: np.ndarray, infos: list[dict[str, Any]]) -> bool:
        self.steps += 1
        if self.steps % self.frame_skip == 0 and not dones[0]:  # after the last step the sub-env has been reset
            frame = self.render_env.get_images()[0]
            if frame is None:
                raise ValueError("render_env returned no image: make its env with render_mode='rgb_array'.")
            self.frames.append(np.asarray(frame, dtype=np.uint8))
        return True


def _episode_return(episode: Episode) -> float:
    return float(episode.raw_return if episode.raw_return is not None else episode.rewards.sum())


def _path_frames(episode: Episode, task: Any, title: str, frame_skip: int) -> np.ndarray:
    """Frames of a 2D path growing step by step towards the goal (Navigation2D: the observation is the position)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    goal = np.asarray(getattr(task, "goal", ()), dtype=float)
    if goal.shape != (2,) or episode.observations.shape[1] != 2:
        raise ValueError(
            "Without a render_env, record_adaptation draws 2D paths, which needs a 2D goal task whose observation is "
            f"the position (Navigation2D); got task {task!r} and observations of shape {episode.observations.shape}. "
            "Pass a render_env made with render_mode='rgb_array'."
        )
    positions = episode.observations
    if episode.next_observations is not None:
        positions = np.concatenate([positions, episode.next_observations[-1:]])
    limit = max(0.6, float(np.abs(positions).max()) + 0.05, float(np.abs(goal).max()) + 0.1)
    figure = Figure(figsize=(3.2, 3.4), dpi=80)  # off-screen: the caller's pyplot backend is left alone
    canvas = FigureCanvasAgg(figure)
    ax = figure.add_subplot()
    ax.set(xlim=(-limit, limit), ylim=(-limit, limit), aspect="equal")
    ax.set_title(title, fontsize=9)
    ax.plot(*goal, "*", color="tab:red", markersize=14)
    ax.plot(0, 0, "ko", markersize=3)
    (line,) = ax.plot([], [], "-", color="tab:blue")
    (head,) = ax.plot([], [], "o", color="tab:blue", markersize=4)
    frames = []
    for end in range(1, len(positions) + 1, frame_skip):
        line.set_data(positions[:end, 0], positions[:end, 1])
        head.set_data(positions[end - 1 : end, 0], positions[end - 1 : end, 1])
        canvas.draw()
        frames.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
    return np.stack(frames)


def _label(frames: np.ndarray, title: str) -> np.ndarray:
    """A title bar above each rendered frame."""
    from PIL import Image, ImageDraw

    bar = np.full((18, frames.shape[2], 3), 255, dtype=np.uint8)
    image = Image.fromarray(bar)
    ImageDraw.Draw(image).text((4, 3), title, fill=(0, 0, 0))
    bar = np.asarray(image)
    return np.concatenate([np.broadcast_to(bar, (len(frames), *bar.shape)), frames.astype(np.uint8)], axis=1)


def _side_by_side(panels: list[np.ndarray]) -> np.ndarray:
    """Panels of possibly different lengths next to each other; a finished panel holds its last frame."""
    length, height = max(len(p) for p in panels), max(p.shape[1] for p in panels)
    padded = []
    for panel in panels:
        panel = np.concatenate([panel, np.repeat(panel[-1:], length - len(panel), axis=0)])
        pad = height - panel.shape[1]
        padded.append(np.pad(panel, ((0, 0), (0, pad), (0, 0), (0, 0)), constant_values=255))
    return np.concatenate(padded, axis=2)


def _macro_blocks(frames: np.ndarray, size: int = 16) -> np.ndarray:
    """Pad height and width to multiples of ``size`` with white (what H.264 encoders expect)."""
    pad_h, pad_w = -frames.shape[1] % size, -frames.shape[2] % size
    return np.pad(frames, ((0, 0), (0, pad_h), (0, pad_w), (0, 0)), constant_values=255)
