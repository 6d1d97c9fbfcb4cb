"""Complete episodes per task: collected on a TaskVecEnv, and batched (padded to ``(T, E, H)``) for the MAML losses."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_meta.common.checks import check_count
from sb3_meta.common.maml.baselines import discounted_returns, fit_linear_baseline, gae_advantages
from sb3_meta.vec_env.task_vec_env import get_task_vec_env

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecEnv

__all__ = ["Episode", "EpisodeBatch", "collect_episodes"]


@dataclass
class Episode:
    """One complete episode: ``observations (L, d)``, ``actions (L, A)`` or ``(L,)``, ``rewards (L,)``, ``success``.

    ``raw_return`` is the episode's return as the TaskVecEnv recorded it, below any ``VecNormalize``
    (``None``: the sum of ``rewards``).
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    success: bool
    raw_return: float | None = None

    def __len__(self) -> int:
        return len(self.rewards)


@dataclass
class EpisodeBatch:
    """Episodes of T tasks, up to E per task, padded to the longest length H.

    ``observations (T, E, H, d)``, ``actions (T, E, H, A)`` (``(T, E, H)`` for Discrete),
    ``rewards``, ``mask`` (1 on real steps), ``advantages`` and ``returns`` ``(T, E, H)``;
    ``success``, ``episode_mask`` (1 for real episodes) and ``raw_returns`` (the returns before any
    reward normalization) ``(T, E)``. Tasks with fewer than E episodes (MAML's fixed-timestep
    batches) are padded with empty episodes.
    """

    observations: th.Tensor
    actions: th.Tensor
    rewards: th.Tensor
    mask: th.Tensor
    success: th.Tensor
    episode_mask: th.Tensor
    raw_returns: th.Tensor
    advantages: th.Tensor | None = None
    returns: th.Tensor | None = None
    baseline_explained_variance: float = float("nan")

    @classmethod
    def from_episodes(cls, episodes: Sequence[Sequence[Episode]], device: th.device | str = "cpu") -> EpisodeBatch:
        """Pack ``episodes[task][episode]`` (every task with at least one episode)."""
        if not episodes or any(len(task_episodes) == 0 for task_episodes in episodes):
            raise ValueError("Every task must have at least one episode.")
        n_tasks, n_episodes = len(episodes), max(len(task_episodes) for task_episodes in episodes)
        horizon = max(len(e) for task_episodes in episodes for e in task_episodes)
        first = episodes[0][0]
        obs = np.zeros((n_tasks, n_episodes, horizon, *first.observations.shape[1:]), dtype=np.float32)
        actions = np.zeros((n_tasks, n_episodes, horizon, *first.actions.shape[1:]), dtype=first.actions.dtype)
        rewards = np.zeros((n_tasks, n_episodes, horizon), dtype=np.float32)
        mask = np.zeros((n_tasks, n_episodes, horizon), dtype=np.float32)
        success = np.zeros((n_tasks, n_episodes), dtype=np.float32)
        episode_mask = np.zeros((n_tasks, n_episodes), dtype=np.float32)
        raw_returns = np.zeros((n_tasks, n_episodes), dtype=np.float32)
        for i, task_episodes in enumerate(episodes):
            for j, episode in enumerate(task_episodes):
                length = len(episode)
                obs[i, j, :length] = episode.observations
                actions[i, j, :length] = episode.actions
                rewards[i, j, :length] = episode.rewards
                mask[i, j, :length] = 1.0
                success[i, j] = episode.success
                episode_mask[i, j] = 1.0
                raw_returns[i, j] = episode.rewards.sum() if episode.raw_return is None else episode.raw_return
        arrays = (obs, actions, rewards, mask, success, episode_mask, raw_returns)
        obs_t, actions_t, rewards_t, mask_t, success_t, episode_mask_t, raw_returns_t = (
            th.as_tensor(array, device=device) for array in arrays
        )
        return cls(obs_t, actions_t, rewards_t, mask_t, success_t, episode_mask_t, raw_returns_t)

    def select_tasks(self, indices: th.Tensor) -> EpisodeBatch:
        """The batch of the tasks at ``indices`` only (a view, advantages included)."""

        def pick(values: th.Tensor | None) -> th.Tensor | None:
            return None if values is None else values[indices]

        return EpisodeBatch(
            self.observations[indices],
            self.actions[indices],
            self.rewards[indices],
            self.mask[indices],
            self.success[indices],
            self.episode_mask[indices],
            self.raw_returns[indices],
            pick(self.advantages),
            pick(self.returns),
            self.baseline_explained_variance,
        )

    @property
    def n_tasks(self) -> int:
        return self.rewards.shape[0]

    def flat_observations(self) -> th.Tensor:
        """Observations as ``(T, E*H, d)``."""
        return self.observations.reshape(self.n_tasks, -1, *self.observations.shape[3:])

    def flat_actions(self) -> th.Tensor:
        """Actions as ``(T, E*H, A)`` (``(T, E*H)`` for Discrete)."""
        return self.actions.reshape(self.n_tasks, -1, *self.actions.shape[3:])

    def flat(self, values: th.Tensor) -> th.Tensor:
        """A ``(T, E, H)`` tensor as ``(T, E*H)``."""
        return values.reshape(self.n_tasks, -1)

    def episode_returns(self) -> th.Tensor:
        """Undiscounted return of every episode, ``(T, E)`` (0 for padding episodes), before any reward normalization."""
        return self.raw_returns * self.episode_mask

    def episodes_per_task(self) -> th.Tensor:
        """Number of real episodes of every task, ``(T,)``."""
        return self.episode_mask.sum(1)

    def task_returns(self) -> th.Tensor:
        """Mean return over each task's episodes, ``(T,)``."""
        return self.episode_returns().sum(1) / self.episodes_per_task()

    def task_success(self) -> th.Tensor:
        """Success rate over each task's episodes, ``(T,)``."""
        return (self.success * self.episode_mask).sum(1) / self.episodes_per_task()

    def compute_advantages(
        self, gamma: float, gae_lambda: float, normalize: bool = True, reg_coeff: float = 1e-5
    ) -> EpisodeBatch:
        """Fit each task's linear baseline on this batch and fill ``returns`` and ``advantages``.

        With ``normalize``, advantages are standardised per task over its real steps.
        """
        self.returns = discounted_returns(self.rewards, self.mask, gamma)
        values = fit_linear_baseline(self.observations, self.returns, self.mask, reg_coeff)
        advantages = gae_advantages(self.rewards, values, self.mask, gamma, gae_lambda)
        n_real = self.mask.sum()
        residual_var = (((self.returns - values) * self.mask).pow(2).sum() / n_real).item()
        mean_return = (self.returns * self.mask).sum() / n_real
        return_var = (((self.returns - mean_return) * self.mask).pow(2).sum() / n_real).item()
        self.baseline_explained_variance = 1.0 - residual_var / return_var if return_var > 0 else float("nan")
        if normalize:
            counts = self.mask.sum((1, 2), keepdim=True).clamp(min=1.0)
            mean = (advantages * self.mask).sum((1, 2), keepdim=True) / counts
            std = ((((advantages - mean) * self.mask).pow(2)).sum((1, 2), keepdim=True) / counts).sqrt()
            advantages = (advantages - mean) / (std + 1e-8) * self.mask
        self.advantages = advantages
        return self


Actor = Callable[[np.ndarray], np.ndarray]


def collect_episodes(
    env: VecEnv,
    tasks: Sequence[Any],
    n_episodes: int | None,
    make_actor: Callable[[np.ndarray], Actor],
    on_step: Callable[[np.ndarray, list[dict[str, Any]]], bool] | None = None,
    batch_timesteps: int | None = None,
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

    :param env: the TaskVecEnv (or a wrapper of one, e.g. ``VecNormalize``)
    :param tasks: the tasks
    :param n_episodes: complete episodes per task (``None`` with ``batch_timesteps``)
    :param make_actor: ``make_actor(assignment)`` is called once per round, ``assignment[j]`` being the index
        of the task sub-env ``j`` runs; it returns ``act(observations (n_envs, d)) -> actions (n_envs, ...)``,
        the actions as they are stored (Box actions are clipped to the action space for the env only)
    :param on_step: ``on_step(dones, infos)`` after every env step; returning False stops collection
    :param batch_timesteps: timesteps per task instead of ``n_episodes``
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
    n_envs = env.num_envs
    space = env.action_space
    bounds = (space.low, space.high) if isinstance(space, spaces.Box) else None
    episodes: list[list[Episode]] = [[] for _ in tasks]
    env_time = 0.0
    for first in range(0, len(tasks), n_envs):
        round_tasks = list(range(first, min(first + n_envs, len(tasks))))
        assignment = np.array([round_tasks[j % len(round_tasks)] for j in range(n_envs)])
        envs_of = {i: np.flatnonzero(assignment == i) for i in round_tasks}
        # quota: episodes per sub-env; budget: steps per sub-env (MAML's fixed-timestep batches)
        quota = np.full(n_envs, np.iinfo(np.int64).max, dtype=np.int64)
        budget = np.full(n_envs, np.iinfo(np.int64).max, dtype=np.int64)
        for envs in envs_of.values():
            if n_episodes is not None:
                quota[envs] = -(-n_episodes // len(envs))
            else:
                budget[envs] = -(-int(batch_timesteps) // len(envs))  # type: ignore[arg-type]
        task_env.set_tasks([tasks[i] for i in assignment])
        obs = env.reset()
        task_env.pop_episodes()
        act = make_actor(assignment)
        per_env: list[list[Episode]] = [[] for _ in range(n_envs)]
        step_obs: list[np.ndarray] = []
        step_actions: list[np.ndarray] = []
        step_rewards: list[np.ndarray] = []
        episode_start = np.zeros(n_envs, dtype=np.int64)
        finished = np.zeros(n_envs, dtype=bool)
        t = 0
        while not finished.all():
            actions = act(obs)  # type: ignore[arg-type]
            start_time = time.perf_counter()
            new_obs, rewards, dones, infos = env.step(actions if bounds is None else np.clip(actions, *bounds))
            env_time += time.perf_counter() - start_time
            step_obs.append(obs)  # type: ignore[arg-type]
            step_actions.append(actions)
            step_rewards.append(rewards)
            t += 1
            if on_step is not None and not on_step(dones, infos):
                return None
            for record in task_env.pop_episodes():  # the TaskVecEnv's records of the episodes that just ended
                j = record.env_index
                if not finished[j]:
                    start = episode_start[j]
                    per_env[j].append(
                        Episode(
                            np.stack([o[j] for o in step_obs[start:t]]),
                            np.stack([a[j] for a in step_actions[start:t]]),
                            np.array([r[j] for r in step_rewards[start:t]], dtype=np.float32),
                            record.success,
                            record.episode_return,
                        )
                    )
                    finished[j] = len(per_env[j]) >= quota[j]
                episode_start[j] = t
            finished |= t >= budget
            obs = new_obs
        for i, envs in envs_of.items():
            rounds = max(len(per_env[j]) for j in envs)
            ordered = [per_env[j][r] for r in range(rounds) for j in envs if r < len(per_env[j])]
            episodes[i] = ordered if n_episodes is None else ordered[:n_episodes]
            if not episodes[i]:
                raise ValueError(
                    f"batch_timesteps={batch_timesteps} is too small: no episode of task {tasks[i]!r} ended within "
                    f"{budget[envs[0]]} steps on each of its {len(envs)} sub-envs. Give at least one horizon per sub-env."
                )
    return episodes, env_time
