"""The one episode collector: complete episodes of given tasks on a TaskVecEnv, for every meta-learner.

MAML's inner loop and meta-test, MQL's adaptation and meta-test, ML3's policy problem and
:func:`~sb3_meta.common.evaluation.evaluate_adaptation` all collect through :func:`collect_episodes`,
so that every learner is measured the same way. The MetaWorld adapter records MetaWorld's own
steps into the same :class:`Episode`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from gymnasium import spaces

from sb3_meta.common.checks import check_count
from sb3_meta.vec_env.task_vec_env import get_task_vec_env

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecEnv

__all__ = ["Actor", "ContextActor", "Episode", "PolicyActors", "collect_episodes", "collect_round_here"]


@dataclass
class Episode:
    """One complete episode of one task.

    ``observations (L, d)``, ``next_observations (L, d)`` (the true last observation at the end, not
    the auto-reset one), ``actions (L, A)`` or ``(L,)`` as the learner stores them (MAML: the sampled
    Gaussian actions; MQL: scaled to [-1, 1]), ``rewards (L,)``. ``terminated`` / ``truncated`` tell
    how the last step ended (termination vs time limit: off-policy targets bootstrap through the
    latter only); ``success`` whether ``info["success"]`` was true at any step. ``raw_return`` is
    the return the TaskVecEnv recorded, below any ``VecNormalize`` (``None``: the sum of ``rewards``).
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    success: bool
    raw_return: float | None = None
    next_observations: np.ndarray | None = None
    terminated: bool = False
    truncated: bool = False

    def __len__(self) -> int:
        return len(self.rewards)

    @property
    def dones(self) -> np.ndarray:
        """``(L,)`` 1 at the last step, 0 elsewhere."""
        dones = np.zeros(len(self), dtype=np.float32)
        dones[-1] = 1.0
        return dones


@runtime_checkable
class Actor(Protocol):
    """What :func:`collect_episodes` acts with: ``actor(observations (n_envs, ...)) -> actions (n_envs, ...)``.

    The actions are returned as they are stored in the episodes; the collector maps them to the env's
    actions with ``to_env_actions`` (default: clipped to a Box action space).
    """

    def __call__(self, observations: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class ContextActor(Actor, Protocol):
    """An actor with a per-sub-env state that depends on rewards (MQL's history window, an RL² hidden state).

    ``observe`` is called after every step with the stored actions, the rewards, the new observations
    (auto-reset ones where an episode ended) and the done flags; the actor resets the state of the
    sub-envs whose episode ended.
    """

    def observe(self, actions: np.ndarray, rewards: np.ndarray, observations: np.ndarray, dones: np.ndarray) -> None: ...


def collect_episodes(
    env: VecEnv,
    tasks: Sequence[Any],
    n_episodes: int | None,
    make_actor: Callable[[np.ndarray], Actor],
    on_step: Callable[[np.ndarray, list[dict[str, Any]]], bool] | None = None,
    batch_timesteps: int | None = None,
    to_env_actions: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[list[list[Episode]], float] | None:
    """Collect complete episodes of every task on a :class:`~sb3_meta.vec_env.TaskVecEnv`.

    Sub-envs are shared out among the tasks in rounds (all tasks in one round when ``env`` has at
    least one sub-env per task). Two ways to say how much to collect:

    - ``n_episodes`` complete episodes per task: a task with ``k`` sub-envs takes the first
      ``ceil(n_episodes / k)`` episodes of each, in sub-env order, so that short episodes are not
      over-represented;
    - ``batch_timesteps`` per task (MAML's sampler, Table 4 of its paper): each of a task's ``k``
      sub-envs runs ``ceil(batch_timesteps / k)`` steps; every episode completed within them is
      kept, the unfinished tail is dropped. Short (successful) episodes count more often, as in
      MAML's evaluation.

    The TaskVecEnv's own task resampling is paused while collecting: every episode runs on the task
    it is collected for.

    :param env: the TaskVecEnv (or a wrapper of one, e.g. ``VecNormalize``)
    :param tasks: the tasks
    :param n_episodes: complete episodes per task (``None`` with ``batch_timesteps``)
    :param make_actor: ``make_actor(assignment)`` is called once per round, ``assignment[j]`` being the index
        of the task sub-env ``j`` runs; it returns an :class:`Actor` (a :class:`ContextActor` is told every step)
    :param on_step: ``on_step(dones, infos)`` after every env step; returning False stops collection
    :param batch_timesteps: timesteps per task instead of ``n_episodes``
    :param to_env_actions: maps stored actions to the env's (default: clip to a Box action space)
    :return: ``episodes[task][episode]`` and the seconds spent in ``env.step``; ``None`` if ``on_step`` stopped
    """
    if (n_episodes is None) == (batch_timesteps is None):
        raise ValueError("collect_episodes takes either n_episodes or batch_timesteps.")
    if n_episodes is not None:
        check_count("n_episodes", n_episodes)
    if batch_timesteps is not None:
        check_count("batch_timesteps", batch_timesteps)
    if len(tasks) == 0:
        raise ValueError("collect_episodes needs at least one task.")
    task_env = get_task_vec_env(env)  # env itself, or the TaskVecEnv below a VecNormalize
    if to_env_actions is None:
        space = env.action_space
        to_env_actions = (lambda a: np.clip(a, space.low, space.high)) if isinstance(space, spaces.Box) else (lambda a: a)
    workers = getattr(task_env.venv, "collect_round_on_workers", None) if env is task_env else None
    portable = None
    if workers is not None and isinstance(make_actor, PolicyActors):
        portable = make_actor.portable()  # None: these policies cannot travel (then the env steps in lockstep)
    episodes: list[list[Episode]] = [[] for _ in tasks]
    env_time = 0.0
    with task_env.resampling_paused():
        for first in range(0, len(tasks), env.num_envs):
            round_tasks = list(range(first, min(first + env.num_envs, len(tasks))))
            assignment, quota, budget = _plan_round(env.num_envs, round_tasks, n_episodes, batch_timesteps)
            if portable is not None:
                assert workers is not None
                task_env.set_tasks([tasks[i] for i in assignment])  # the driver's task records follow the workers'
                per_env, round_time, records = workers(tasks, assignment, quota, budget, portable, to_env_actions)
                if on_step is not None and not on_step(*_round_as_steps(records)):
                    return None
            else:
                collected = _collect_round(
                    env, task_env, tasks, assignment, quota, budget, make_actor, on_step, to_env_actions
                )
                if collected is None:
                    return None
                per_env, round_time = collected
            env_time += round_time
            for i in round_tasks:
                episodes[i] = _task_episodes(per_env, np.flatnonzero(assignment == i), n_episodes, batch_timesteps, tasks[i])
    return episodes, env_time


@dataclass
class PolicyActors:
    """``make_actor`` of :func:`collect_episodes` for :class:`~sb3_meta.common.meta_learner.TaskPolicies`.

    A ``RayVecEnv`` collects whole rounds on its workers when the policies can travel (``policies.portable()``
    gives a picklable copy, parameters sent once per round); otherwise the env steps in lockstep.
    """

    policies: Any
    deterministic: bool

    def __call__(self, assignment: np.ndarray) -> Actor:
        return self.policies.actor(assignment, self.deterministic)

    def portable(self) -> PolicyActors | None:
        make_portable = getattr(self.policies, "portable", None)
        copy = make_portable() if make_portable is not None else None
        return None if copy is None else PolicyActors(copy, self.deterministic)


def _plan_round(
    n_envs: int, round_tasks: list[int], n_episodes: int | None, batch_timesteps: int | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sub-env ``j`` runs task ``assignment[j]``, for ``quota[j]`` episodes or ``budget[j]`` steps."""
    assignment = np.array([round_tasks[j % len(round_tasks)] for j in range(n_envs)])
    quota = np.full(n_envs, np.iinfo(np.int64).max, dtype=np.int64)
    budget = np.full(n_envs, np.iinfo(np.int64).max, dtype=np.int64)
    for i in round_tasks:
        envs = np.flatnonzero(assignment == i)
        if n_episodes is not None:
            quota[envs] = -(-n_episodes // len(envs))
        else:
            budget[envs] = -(-int(batch_timesteps) // len(envs))  # type: ignore[arg-type]
    return assignment, quota, budget


def _task_episodes(
    per_env: list[list[Episode]], envs: np.ndarray, n_episodes: int | None, batch_timesteps: int | None, task: Any
) -> list[Episode]:
    """A task's episodes from its sub-envs, interleaved in sub-env order (the first of each, then the second...)."""
    rounds = max(len(per_env[j]) for j in envs)
    ordered = [per_env[j][r] for r in range(rounds) for j in envs if r < len(per_env[j])]
    if not ordered:
        raise ValueError(
            f"batch_timesteps={batch_timesteps} is too small: no episode of task {task!r} ended within the steps of "
            f"its {len(envs)} sub-envs. Give at least one horizon per sub-env."
        )
    return ordered if n_episodes is None else ordered[:n_episodes]


def _round_as_steps(records: tuple[int, list[tuple[float, int]]]) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """A round collected elsewhere as ``on_step``'s arguments: one entry per env step, the ended episodes first."""
    n_steps, ended = records
    dones = np.zeros(n_steps, dtype=bool)
    dones[: len(ended)] = True
    infos: list[dict[str, Any]] = [{"episode": {"r": r, "l": length}} for r, length in ended]
    return dones, infos + [{} for _ in range(n_steps - len(ended))]


def _collect_round(
    env: VecEnv,
    task_env: Any,
    tasks: Sequence[Any],
    assignment: np.ndarray,
    quota: np.ndarray,
    budget: np.ndarray,
    make_actor: Callable[[np.ndarray], Actor],
    on_step: Callable[[np.ndarray, list[dict[str, Any]]], bool] | None,
    to_env_actions: Callable[[np.ndarray], np.ndarray],
) -> tuple[list[list[Episode]], float] | None:
    """Step ``env`` until every sub-env ran its quota of episodes or its budget of steps; the episodes of each sub-env."""
    n_envs = env.num_envs
    task_env.set_tasks([tasks[i] for i in assignment])
    obs = env.reset()
    task_env.pop_episodes()
    act = make_actor(assignment)
    observe = act.observe if isinstance(act, ContextActor) else None
    step_obs: list[np.ndarray] = []
    step_next: list[np.ndarray] = []
    step_actions: list[np.ndarray] = []
    step_rewards: list[np.ndarray] = []
    terminal: dict[tuple[int, int], np.ndarray] = {}  # (t, j) -> the true last observation of an episode
    ended: list[list[tuple[int, int, Any]]] = [[] for _ in range(n_envs)]  # per sub-env: (start, end, record)
    episode_start = np.zeros(n_envs, dtype=np.int64)
    finished = np.zeros(n_envs, dtype=bool)
    env_time, t = 0.0, 0
    while not finished.all():
        actions = act(obs)  # type: ignore[arg-type]
        start_time = time.perf_counter()
        new_obs, rewards, dones, infos = env.step(to_env_actions(actions))
        env_time += time.perf_counter() - start_time
        step_obs.append(obs)  # type: ignore[arg-type]
        step_next.append(new_obs)  # type: ignore[arg-type]
        step_actions.append(actions)
        step_rewards.append(rewards)
        t += 1
        if observe is not None:
            observe(actions, rewards, new_obs, dones)  # type: ignore[arg-type]
        if on_step is not None and not on_step(dones, infos):
            return None
        for record in task_env.pop_episodes():  # the TaskVecEnv's records of the episodes that just ended
            j = record.env_index
            if not finished[j]:
                ended[j].append((int(episode_start[j]), t, record))
                finished[j] = len(ended[j]) >= quota[j]
                if "terminal_observation" in infos[j]:
                    terminal[(t - 1, j)] = infos[j]["terminal_observation"]
            episode_start[j] = t
        finished |= t >= budget
        obs = new_obs
    # One stack per round, then every episode is a slice (faster than stacking per episode).
    all_obs, all_next = np.stack(step_obs), np.stack(step_next)
    all_actions, all_rewards = np.stack(step_actions), np.stack(step_rewards).astype(np.float32)
    per_env: list[list[Episode]] = [[] for _ in range(n_envs)]
    for j in range(n_envs):
        for start, end, record in ended[j][: quota[j]]:
            next_obs = all_next[start:end, j].copy()
            if (end - 1, j) in terminal:
                next_obs[-1] = terminal[(end - 1, j)]
            per_env[j].append(
                Episode(
                    all_obs[start:end, j],
                    all_actions[start:end, j],
                    all_rewards[start:end, j],
                    record.success,
                    record.episode_return,
                    next_obs,
                    terminated=not record.truncated,
                    truncated=record.truncated,
                )
            )
    return per_env, env_time


def collect_round_here(
    task_env: Any,
    tasks: Sequence[Any],
    assignment: np.ndarray,
    quota: np.ndarray,
    budget: np.ndarray,
    make_actor: Callable[[np.ndarray], Actor],
    to_env_actions: Callable[[np.ndarray], np.ndarray],
) -> tuple[list[list[Episode]], float, tuple[int, list[tuple[float, int]]]]:
    """One round of :func:`collect_episodes` on ``task_env`` (a worker's block of sub-envs, e.g. in a ``RayVecEnv``).

    :return: the episodes of each sub-env, the seconds in ``env.step``, and ``(env steps, [(return, length)] of the
        episodes that ended)`` for the caller's step counting and episode statistics
    """
    steps = [0]
    ended: list[tuple[float, int]] = []

    def count(dones: np.ndarray, infos: list[dict[str, Any]]) -> bool:
        steps[0] += len(dones)
        ended.extend((float(info["episode"]["r"]), int(info["episode"]["l"])) for info in infos if "episode" in info)
        return True

    with task_env.resampling_paused():
        collected = _collect_round(task_env, task_env, tasks, assignment, quota, budget, make_actor, count, to_env_actions)
    assert collected is not None
    per_env, env_time = collected
    return per_env, env_time, (steps[0], ended)
