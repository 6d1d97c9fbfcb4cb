"""``TaskVecEnv``: hands tasks to the sub-environments of any VecEnv and keeps per-task episode records."""

from __future__ import annotations

import contextlib
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecMonitor, unwrap_vec_wrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from sb3_meta.common.checks import check_count, non_finite_rows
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


def _check_hashable(task: Any) -> None:
    try:
        hash(task)
    except TypeError as error:
        raise TypeError(
            f"Task {task!r} cannot be hashed: sb3_meta groups episodes by task (episodes_by_task, MQL's replay index), "
            "so tasks must be hashable values, e.g. a frozen dataclass (sb3_meta.GoalTask, DirectionTask...) or a tuple, "
            f"not a {type(task).__name__}."
        ) from error


def get_task_vec_env(env: VecEnv | None) -> TaskVecEnv:
    """The :class:`TaskVecEnv` of ``env``: ``env`` itself, or the one below its wrappers (``VecNormalize(TaskVecEnv(...))``).

    Tasks are set and episodes recorded there; observations and rewards still go through ``env``.
    ``env=None`` (a model loaded without an env, ``model.env``) raises a ``ValueError`` saying how to give one.
    """
    if env is None:
        raise ValueError(
            "No env to run on: this model was loaded without an env. Pass env= (a task distribution such as "
            "sb3_meta.Navigation2DEnv(n_envs=400), or an env id such as 'sb3_meta/Navigation2D-v0'), or load it "
            "with one, e.g. MetaTRPO.load(path, env=...)."
        )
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

    Task scheduling is the wrapper's: with ``resample="episode"`` a sub-env gets a fresh task of
    ``split`` whenever its episode ends (MQL, PEARL), with ``resample=k`` after every ``k`` episodes on
    the same task (RL²-style trials), with ``"never"`` (the default, MAML) only through
    :meth:`set_tasks`. SB3's auto-reset has already started the next episode on the old task then, so
    ``DummyVecEnv`` / ``SubprocVecEnv`` sub-envs are reset once more on the new task (the auto-reset's
    first observation is replaced in the returned batch, before any ``VecNormalize`` above sees it);
    a VecEnv with ``applies_tasks_immediately = True`` (``Navigation2DVecEnv``) needs no reset; any
    other VecEnv starts the new task at the sub-env's next reset.

    Completed episodes are kept in :attr:`episodes` until :meth:`pop_episodes` takes them; only the
    latest ``max_episode_records`` are kept, so a long run that never pops stays bounded.

    :param venv: the VecEnv to wrap
    :param split: the split :meth:`sample_tasks` draws from by default (``"train"`` or ``"test"``)
    :param seed: seeds the task sampler (the same seed gives the same task sequence)
    :param filename: passed to ``VecMonitor`` (a CSV log of episodes), ``None`` for none
    :param info_keywords: passed to ``VecMonitor``
    :param check_finite: raise on a non-finite observation or reward (``False``: pass them through)
    :param max_episode_records: how many completed episodes :attr:`episodes` keeps at most
    :param resample: ``"never"``, ``"episode"`` or ``k``: when sub-envs get fresh tasks by themselves (see above)
    """

    #: ``remake(n)`` makes this env again with ``n`` sub-envs (same id, split, seed and env arguments). The family
    #: constructors (``Navigation2DEnv()``...) set it when their ``n_envs`` is left at its default; a meta-algorithm
    #: then widens a natively vectorized one to its meta-batch (:func:`~sb3_meta.vec_env.make.fit_to_meta_batch`).
    remake: Callable[[int], TaskVecEnv] | None = None

    def __init__(
        self,
        venv: VecEnv,
        split: str = "train",
        seed: int | None = None,
        filename: str | None = None,
        info_keywords: tuple[str, ...] = (),
        check_finite: bool = True,
        max_episode_records: int = 10_000,
        resample: str | int = "never",
    ) -> None:
        check_meta_vec_env(venv)
        super().__init__(venv, filename=filename, info_keywords=info_keywords)
        self.split = check_split(split)
        self.check_finite = check_finite
        self._task_rng = np.random.default_rng(seed)
        self._tasks: list[Any] = self.venv.env_method("get_task")
        self._episode_success = np.zeros(self.num_envs, dtype=bool)
        self._episodes_on_task = np.zeros(self.num_envs, dtype=np.int64)
        self._paused = False
        #: how many times :meth:`reset` ran (a learner that keeps episodes across calls can tell its env was reset)
        self.reset_count = 0
        self.resample = resample  # checked by the property setter
        self.episodes: deque[EpisodeRecord] = deque(maxlen=check_count("max_episode_records", max_episode_records))
        self._check_spaces()

    @property
    def resample(self) -> str | int:
        """When sub-envs get fresh tasks by themselves: ``"never"``, ``"episode"`` or every ``k`` episodes."""
        return self._resample

    @resample.setter
    def resample(self, value: str | int) -> None:
        if value in ("never", "episode"):
            self._resample_every = 1
        elif isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= 1:
            self._resample_every = int(value)
            value = "episode" if value == 1 else int(value)
        else:
            raise ValueError(
                f"resample={value!r}: accepted values are 'never', 'episode' and a number of episodes k >= 1 "
                "(RL²-style trials: the same task for k episodes, then a new one)."
            )
        self._resample = value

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
        for task in tasks:
            _check_hashable(task)
        for index, task in zip(target, tasks):
            self.venv.env_method("set_task", task, indices=index)
            self._tasks[index] = task
            self._episodes_on_task[index] = 0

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
        self.reset_count += 1
        self._episode_success[:] = False
        observations = super().reset()
        if self.check_finite:
            self._check_finite(observations, None, "reset")
        return observations

    def _check_finite(
        self, observations: VecEnvObs, rewards: np.ndarray | None, where: str, infos: Sequence[dict] | None = None
    ) -> None:
        """Raise a ``ValueError`` naming the first sub-env whose observation or reward is not finite."""
        arrays = [np.asarray(a) for a in (observations.values() if isinstance(observations, dict) else [observations])]
        checks = [("observation", a.reshape(self.num_envs, -1)) for a in arrays]
        if rewards is not None:
            checks.append(("reward", np.asarray(rewards, dtype=np.float64).reshape(self.num_envs, -1)))
        for what, values in checks:
            bad = non_finite_rows(values)  # one sum per array when all are finite
            if bad.size:
                i = int(bad[0])
                # VecMonitor has counted the step already (and zeroed the counter of an episode that just ended)
                length = int(self.episode_lengths[i]) or int(infos[i].get("episode", {}).get("l", 0)) if infos else 0
                step = "at reset" if where == "reset" else f"at step {length} of its episode"
                raise ValueError(
                    f"Sub-env {i} returned a non-finite {what} {values[i].tolist()} {step} on task {self._tasks[i]!r}. "
                    "A NaN or inf would spread to every parameter; fix the environment, or build the TaskVecEnv with "
                    "check_finite=False to let such values through."
                )

    def step_wait(self) -> VecEnvStepReturn:
        # VecMonitor's bookkeeping (episode returns, lengths, info["episode"]), then the task records.
        observations, rewards, dones, infos = super().step_wait()
        if self.check_finite:
            self._check_finite(observations, rewards, "step", infos)
        for i, info in enumerate(infos):
            if info and (info.get("success") or info.get("is_success")):
                self._episode_success[i] = True
        if not dones.any():
            return observations, rewards, dones, infos
        ended = [int(i) for i in np.flatnonzero(dones)]
        for i in ended:
            info = infos[i]
            self.episodes.append(
                EpisodeRecord(
                    env_index=i,
                    task=self._tasks[i],
                    episode_return=float(info["episode"]["r"]),
                    length=int(info["episode"]["l"]),
                    success=bool(self._episode_success[i]),
                    truncated=bool(info.get("TimeLimit.truncated", False)),
                )
            )
            self._episode_success[i] = False
            self._episodes_on_task[i] += 1
        if self.resample != "never" and not self._paused:
            due = [i for i in ended if self._episodes_on_task[i] >= self._resample_every]
            if due:
                observations = self._resample_tasks(due, observations)
        return observations, rewards, dones, infos

    def _resample_tasks(self, indices: list[int], observations: VecEnvObs) -> VecEnvObs:
        """Give the sub-envs at ``indices`` fresh tasks and start their next episode on them."""
        self.set_tasks(self.sample_tasks(len(indices)), indices=indices)
        if getattr(self.venv, "applies_tasks_immediately", False):
            return observations  # the task already holds for the episode the auto-reset started
        if not isinstance(self.venv, (DummyVecEnv, SubprocVecEnv)):
            return observations  # the new task starts at the sub-env's next reset (documented)
        observations = np.array(observations)  # a copy we write the fresh first observations into
        for i in indices:
            first, _ = self.venv.env_method("reset", indices=i)[0]
            observations[i] = first
        if self.check_finite:
            self._check_finite(observations, None, "reset")
        return observations

    @contextlib.contextmanager
    def resampling_paused(self) -> Iterator[None]:
        """Inside the ``with`` block the tasks stay as :meth:`set_tasks` leaves them (the collector uses this)."""
        paused, self._paused = self._paused, True
        try:
            yield
        finally:
            self._paused = paused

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
