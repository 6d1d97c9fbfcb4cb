"""``TaskVecEnv``: hands tasks to the sub-environments of any VecEnv and keeps per-task episode records."""

from __future__ import annotations

import contextlib
import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, unwrap_vec_wrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from sb3_meta.common.checks import check_count
from sb3_meta.common.tasks import check_split

__all__ = ["EpisodeRecord", "TaskVecEnv", "check_meta_vec_env", "get_task_vec_env"]

_TASK_METHODS = ("sample_tasks", "set_task", "get_task")


@dataclass(frozen=True)
class EpisodeRecord:
    """One complete episode of one sub-environment.

    :param env_index: index of the sub-environment that ran it
    :param task: the task it ran on
    :param episode_return: undiscounted return
    :param length: number of steps
    :param success: whether ``info["success"]`` (or ``info["is_success"]``) was true at any step
    :param truncated: whether it ended by the time limit rather than by termination
    """

    env_index: int
    task: Any
    episode_return: float
    length: int
    success: bool
    truncated: bool


def check_meta_vec_env(venv: VecEnv) -> None:
    """Raise a ``TypeError`` naming the ``MetaEnv`` protocol if the sub-envs of ``venv`` cannot take tasks."""
    missing = [name for name in _TASK_METHODS if not venv.has_attr(name)]
    if missing:
        env_name = type(venv.unwrapped).__name__
        with contextlib.suppress(AttributeError, IndexError):
            env_name = repr(venv.get_attr("spec", indices=0)[0].id)
        raise TypeError(
            f"The environment {env_name} is not a task distribution: its sub-environments lack "
            f"{', '.join(missing)}. sb3_meta needs envs that implement the MetaEnv protocol "
            "(sample_tasks(n, split, seed), set_task(task), get_task()), e.g. gym.make('sb3_meta/Navigation2D-v0') "
            "or sb3_meta.envs.Navigation2DEnv()."
        )


def get_task_vec_env(env: VecEnv) -> TaskVecEnv:
    """The :class:`TaskVecEnv` of ``env``: ``env`` itself, or the one below its wrappers (``VecNormalize(TaskVecEnv(...))``).

    Tasks are set and episodes recorded there; observations and rewards still go through ``env``.
    """
    found = unwrap_vec_wrapper(env, TaskVecEnv)
    if found is None:
        raise TypeError(
            f"{type(env).__name__} holds no TaskVecEnv: sb3_meta needs a task distribution, e.g. sb3_meta.Navigation2DEnv() "
            "or TaskVecEnv(venv) (wrap VecNormalize around it, not below it)."
        )
    return cast(TaskVecEnv, found)


class TaskVecEnv(VecMonitor):
    """A VecEnv wrapper that assigns tasks to sub-environments and records which episodes ran on which task.

    Works over any VecEnv whose sub-envs implement :class:`~sb3_meta.common.tasks.MetaEnv`
    (``DummyVecEnv``, ``SubprocVecEnv``, the native ``Navigation2DVecEnv``): tasks travel
    through ``env_method``. It is a ``VecMonitor`` too, so SB3 logs episode returns as usual.

    A task set with :meth:`set_tasks` takes effect at the sub-env's next reset; call
    :meth:`reset` after it to start fresh episodes on the new tasks. :meth:`reset` drops the
    partial episodes of the old ones.

    Like SB3's ``VecCheckNan`` (on by default here), a non-finite observation or reward stops
    everything with a ``ValueError`` that names the sub-env, its task and the step, before a NaN
    can reach a network or a checkpoint.

    Completed episodes are kept in :attr:`episodes` until :meth:`pop_episodes` takes them; only the
    latest ``max_episode_records`` are kept, so a long run that never pops stays bounded.

    :param venv: the VecEnv to wrap
    :param split: the split :meth:`sample_tasks` draws from by default (``"train"`` or ``"test"``)
    :param seed: seeds the task sampler (the same seed gives the same task sequence)
    :param filename: passed to ``VecMonitor`` (a CSV log of episodes), ``None`` for none
    :param info_keywords: passed to ``VecMonitor``
    :param check_finite: raise on a non-finite observation or reward (``False``: pass them through)
    :param max_episode_records: how many completed episodes :attr:`episodes` keeps at most
    """

    def __init__(
        self,
        venv: VecEnv,
        split: str = "train",
        seed: int | None = None,
        filename: str | None = None,
        info_keywords: tuple[str, ...] = (),
        check_finite: bool = True,
        max_episode_records: int = 10_000,
    ) -> None:
        check_meta_vec_env(venv)
        super().__init__(venv, filename=filename, info_keywords=info_keywords)
        self.split = check_split(split)
        self.check_finite = check_finite
        self._task_rng = np.random.default_rng(seed)
        self._tasks: list[Any] = self.venv.env_method("get_task")
        self._episode_success = np.zeros(self.num_envs, dtype=bool)
        self.episodes: deque[EpisodeRecord] = deque(maxlen=check_count("max_episode_records", max_episode_records))
        self._check_spaces()

    def _check_spaces(self) -> None:
        for name in ("observation_space", "action_space"):
            spaces = self.venv.get_attr(name)
            if any(space != spaces[0] for space in spaces[1:]):
                raise ValueError(f"The sub-environments' {name}s differ: {spaces}. All tasks must share one {name}.")

    # Tasks
    def sample_tasks(
        self, n: int, split: str | None = None, seed: int | None = None, replace: bool | None = None
    ) -> list[Any]:
        """Sample ``n`` tasks from ``split`` (default: this env's split).

        Without ``seed``, a seed is drawn from this wrapper's own generator, so successive calls
        give different tasks and the whole sequence is reproducible from the constructor's seed.
        """
        split = check_split(split if split is not None else self.split)
        if seed is None:
            seed = int(self._task_rng.integers(2**31 - 1))
        kwargs = {} if replace is None else {"replace": replace}
        return self.venv.env_method("sample_tasks", n, split, seed, indices=0, **kwargs)[0]

    def set_tasks(self, tasks: Sequence[Any] | Any, indices: VecEnvIndices = None) -> None:
        """Assign ``tasks`` (one task, or one per index) to the sub-envs at ``indices`` (default: all).

        The tasks take effect at each sub-env's next reset.
        """
        target = list(self._get_indices(indices))
        if not isinstance(tasks, (list, tuple)):
            tasks = [tasks] * len(target)
        if len(tasks) != len(target):
            raise ValueError(f"Got {len(tasks)} tasks for {len(target)} sub-environments: give one task per index.")
        for index, task in zip(target, tasks):
            self.venv.env_method("set_task", task, indices=index)
            self._tasks[index] = task

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the task sampler and the sub-envs (a model's ``seed`` reaches the task draw this way, as in SB3)."""
        if seed is not None:
            self._task_rng = np.random.default_rng(seed)
        return super().seed(seed)

    def get_tasks(self) -> list[Any]:
        """The current task of every sub-env."""
        return list(self._tasks)

    # Episodes
    def reset(self) -> VecEnvObs:
        self._episode_success[:] = False
        observations = super().reset()
        if self.check_finite:
            self._check_finite(observations, None, "reset")
        return observations

    def _check_finite(self, observations: VecEnvObs, rewards: np.ndarray | None, where: str) -> None:
        """Raise a ``ValueError`` naming the first sub-env whose observation or reward is not finite."""
        arrays = [np.asarray(a) for a in (observations.values() if isinstance(observations, dict) else [observations])]
        arrays = [a for a in arrays if a.dtype.kind == "f"]
        # Fast path, a few microseconds a step: a sum is finite when every term is (a finite overflow to inf only
        # sends us to the exact check below, which then finds nothing).
        total = sum(float(a.sum()) for a in arrays) + (0.0 if rewards is None else float(np.sum(rewards)))
        if math.isfinite(total):
            return
        checks = [("observation", a.reshape(self.num_envs, -1)) for a in arrays]
        if rewards is not None:
            checks.append(("reward", np.asarray(rewards, dtype=np.float64).reshape(self.num_envs, -1)))
        for what, values in checks:
            finite = np.isfinite(values).all(axis=1)
            if not finite.all():
                i = int(np.flatnonzero(~finite)[0])
                step = "at reset" if where == "reset" else f"at step {int(self.episode_lengths[i]) + 1} of its episode"
                raise ValueError(
                    f"Sub-env {i} returned a non-finite {what} {values[i].tolist()} {step} on task {self._tasks[i]!r}. "
                    "A NaN or inf would spread to every parameter; fix the environment, or build the TaskVecEnv with "
                    "check_finite=False to let such values through."
                )

    def step_wait(self) -> VecEnvStepReturn:
        # VecMonitor's bookkeeping, done in numpy with a Python loop over the finished episodes only.
        observations, rewards, dones, infos = self.venv.step_wait()
        if self.check_finite:
            self._check_finite(observations, rewards, "step")
        self.episode_returns += rewards
        self.episode_lengths += 1
        for i, info in enumerate(infos):
            if info and (info.get("success") or info.get("is_success")):
                self._episode_success[i] = True
        if not dones.any():
            return observations, rewards, dones, infos
        infos = list(infos)
        for i in map(int, np.flatnonzero(dones)):
            info = infos[i].copy()
            episode_info = {
                "r": self.episode_returns[i],
                "l": self.episode_lengths[i],
                "t": round(time.time() - self.t_start, 6),
            }
            for key in self.info_keywords:
                episode_info[key] = info[key]
            info["episode"] = episode_info
            infos[i] = info
            self.episode_count += 1
            if self.results_writer:
                self.results_writer.write_row(episode_info)
            self.episodes.append(
                EpisodeRecord(
                    env_index=i,
                    task=self._tasks[i],
                    episode_return=float(episode_info["r"]),
                    length=int(episode_info["l"]),
                    success=bool(self._episode_success[i]),
                    truncated=bool(info.get("TimeLimit.truncated", False)),
                )
            )
            self.episode_returns[i] = 0
            self.episode_lengths[i] = 0
            self._episode_success[i] = False
        return observations, rewards, dones, infos

    def pop_episodes(self) -> list[EpisodeRecord]:
        """Return the episodes completed since the last call (at most ``max_episode_records``) and forget them."""
        episodes = list(self.episodes)
        self.episodes.clear()
        return episodes

    def episodes_by_task(self, episodes: Sequence[EpisodeRecord] | None = None) -> dict[Any, list[EpisodeRecord]]:
        """Group ``episodes`` (default: the recorded ones) by task, in order of first appearance."""
        grouped: dict[Any, list[EpisodeRecord]] = {}
        for episode in self.episodes if episodes is None else episodes:
            grouped.setdefault(episode.task, []).append(episode)
        return grouped
