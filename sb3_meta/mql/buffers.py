"""A replay buffer that rebuilds each transition's history window by gathering within its episode.

Every stored transition carries the index of its step within the episode and the id of its task,
so the window of the last ``H`` steps is gathered on sampling instead of being stored ``H`` times:
memory per transition is that of SB3's ``ReplayBuffer`` plus two integers, whatever ``H``.
"""

from __future__ import annotations

from collections import deque
from typing import Any, NamedTuple, cast

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.preprocessing import get_action_dim, get_flattened_obs_dim
from stable_baselines3.common.vec_env import VecNormalize

__all__ = ["ContextReplayBuffer", "ContextReplayBufferSamples", "history_dim"]


class ContextReplayBufferSamples(NamedTuple):
    """A batch of transitions with their history windows.

    ``histories (B, H, F)`` is the window ending at the transition's own step, ``next_histories``
    the window ending at the next step (what target networks see). ``F = action_dim + 1 + obs_dim``:
    each element is ``(previous action, previous reward, observation)``. ``histories`` and
    ``next_histories`` are ``None`` when the buffer keeps no history (``history_length=0``).
    """

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    histories: th.Tensor | None
    next_histories: th.Tensor | None
    task_ids: th.Tensor
    discounts: th.Tensor | None = None


def history_dim(observation_space: spaces.Space, action_space: spaces.Space) -> int:
    """Size ``F`` of one history element: previous action, previous reward, observation."""
    return get_action_dim(action_space) + 1 + get_flattened_obs_dim(observation_space)


class ContextReplayBuffer(ReplayBuffer):
    """SB3's ``ReplayBuffer`` whose samples also carry each transition's history window and task id.

    The element of the window at step ``i`` of an episode is ``(a_{i-1}, r_{i-1}, s_i)``; steps before the
    episode's start are zeros (and ``a_{-1} = 0, r_{-1} = 0``). The window of the transition at step
    ``t`` covers steps ``t-H+1 .. t``; the next window covers ``t-H+2 .. t+1`` and ends with
    ``(a_t, r_t, s_{t+1})``, all of which the transition itself holds. Windows never cross episodes:
    the step index stored with each transition bounds the gather. Once the buffer wraps around, a
    window whose oldest steps were overwritten is cut (zero-padded) where the overwritten data began.

    The task of each added transition is ``current_task_ids[env]`` (set by the algorithm when it hands a
    sub-env a new task). For the propensity classifier the buffer also keeps, per task, the indices of the
    ``recent_size`` most recent transitions (indices only, not copies). Every ``buffer_size // 4`` additions
    the indices of overwritten transitions are dropped, and so are the tasks left without any: the index
    never holds more than ``1.25 * buffer_size * n_envs`` entries, however many tasks went through.

    :param buffer_size: max number of transitions
    :param observation_space: observation space (flat ``Box``)
    :param action_space: action space
    :param device: torch device
    :param n_envs: number of parallel environments
    :param optimize_memory_usage: not supported (must be ``False``)
    :param handle_timeout_termination: as in SB3 (time-limit ends do not cut the bootstrap)
    :param history_length: window length ``H`` (0: keep no history, as for plain TD3)
    :param recent_size: transitions kept per task for :meth:`sample_recent_indices`
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        history_length: int = 20,
        recent_size: int = 10_000,
    ) -> None:
        if optimize_memory_usage:
            raise ValueError("ContextReplayBuffer does not support optimize_memory_usage=True: pass False.")
        if history_length < 0:
            raise ValueError(f"history_length must be non-negative, got {history_length}.")
        super().__init__(buffer_size, observation_space, action_space, device, n_envs, False, handle_timeout_termination)
        self.history_length = int(history_length)
        self.recent_size = int(recent_size)
        self.episode_steps = np.zeros((self.buffer_size, self.n_envs), dtype=np.int32)
        self.task_ids = np.full((self.buffer_size, self.n_envs), -1, dtype=np.int32)
        self.current_task_ids = np.full(self.n_envs, -1, dtype=np.int64)
        self.n_added = 0
        self._next_step = np.zeros(self.n_envs, dtype=np.int64)
        self._recent: dict[int, deque[int]] = {}
        self._prune_every = max(1, self.buffer_size // 4)
        #: how many times the per-task index was pruned (the algorithm then forgets tasks without transitions)
        self.n_prunes = 0

    def start_episodes(self, indices: Any = None) -> None:
        """Declare that the next transitions of the sub-envs at ``indices`` (default all) start new episodes."""
        self._next_step[slice(None) if indices is None else indices] = 0

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        pos, serial = self.pos, self.n_added
        self.episode_steps[pos] = self._next_step
        self.task_ids[pos] = self.current_task_ids
        super().add(obs, next_obs, action, reward, done, infos)
        self.n_added += 1
        self._next_step = np.where(np.asarray(done, dtype=bool).reshape(-1), 0, self._next_step + 1)
        for env_index, task_id in enumerate(self.current_task_ids.tolist()):
            recent = self._recent.get(task_id)
            if recent is None:
                recent = self._recent[task_id] = deque(maxlen=self.recent_size)
            recent.append(serial * self.n_envs + env_index)
        if self.n_added % self._prune_every == 0:
            self._prune()

    def _prune(self) -> None:
        """Drop the indices of overwritten transitions, and the tasks that have none left."""
        oldest_live = self.n_added - self.buffer_size  # serials below this were overwritten
        for task_id in list(self._recent):
            recent = self._recent[task_id]
            while recent and recent[0] // self.n_envs < oldest_live:
                recent.popleft()
            if not recent:
                del self._recent[task_id]
        self.n_prunes += 1

    def live_task_ids(self) -> set[int]:
        """The ids of the tasks that still have transitions in the per-task index."""
        return set(self._recent)

    # Sampling
    def _get_samples(  # type: ignore[override]
        self, batch_inds: np.ndarray, env: VecNormalize | None = None
    ) -> ContextReplayBufferSamples:
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        return self.samples_at(batch_inds, env_indices, env)

    def samples_at(
        self, batch_inds: np.ndarray, env_indices: np.ndarray, env: VecNormalize | None = None
    ) -> ContextReplayBufferSamples:
        """The transitions at buffer positions ``batch_inds`` of sub-envs ``env_indices``, with their windows."""
        histories = next_histories = None
        if self.history_length > 0:
            histories, next_histories = self.histories(batch_inds, env_indices, env)
        data = (
            self._normalize_obs(self.observations[batch_inds, env_indices, :], env),
            self.actions[batch_inds, env_indices, :],
            self._normalize_obs(self.next_observations[batch_inds, env_indices, :], env),
            (self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(-1, 1),
            self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env),
        )
        observations, actions, next_observations, dones, rewards = (self.to_torch(np.asarray(d, np.float32)) for d in data)
        return ContextReplayBufferSamples(
            observations,
            actions,
            next_observations,
            dones,
            rewards,
            histories=None if histories is None else self.to_torch(histories),
            next_histories=None if next_histories is None else self.to_torch(next_histories),
            task_ids=th.as_tensor(self.task_ids[batch_inds, env_indices], device=self.device),
        )

    def histories(
        self, batch_inds: np.ndarray, env_indices: np.ndarray, env: VecNormalize | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """History windows ``(B, H, F)`` ending at each transition's step and at the step after it.

        Both are views of one ``(B, H + 1, F)`` array (the next window is the window shifted by one step);
        rows are gathered with ``np.take`` on the flattened ``(position, env)`` axis.
        """
        size, length, n_envs = self.buffer_size, self.history_length, self.n_envs
        batch_inds, env_indices = np.asarray(batch_inds, dtype=np.int64), np.asarray(env_indices, dtype=np.int64)
        steps = self.episode_steps[batch_inds, env_indices].astype(np.int64)
        if self.full:  # the oldest part of a window may have been overwritten: cut it there
            age = (self.pos - 1 - batch_inds) % size
            steps = np.minimum(steps, size - 1 - age)
        back = np.arange(length - 1, -1, -1)[None, :]  # element j looks back H-1-j steps
        rows = ((batch_inds[:, None] - back) % size) * n_envs + env_indices[:, None]
        previous = ((batch_inds[:, None] - back - 1) % size) * n_envs + env_indices[:, None]
        last = batch_inds * n_envs + env_indices
        observations = self.observations.reshape(size * n_envs, -1)
        actions = self.actions.reshape(size * n_envs, -1)
        rewards = self.rewards.reshape(size * n_envs)
        action_dim = actions.shape[1]
        # elements 0..H-1 are the window, element H is (a_t, r_t, s_{t+1}): the next window is elements 1..H
        out = np.empty((len(batch_inds), length + 1, action_dim + 1 + observations.shape[1]), dtype=np.float32)
        window = out[:, :length]
        window[..., :action_dim] = np.take(actions, previous, axis=0)
        window[..., action_dim] = self._normalize_reward(np.take(rewards, previous), env)
        window[..., action_dim + 1 :] = cast(np.ndarray, self._normalize_obs(np.take(observations, rows, axis=0), env))
        window[..., : action_dim + 1][back >= steps[:, None]] = 0.0  # no previous step in the episode
        window[..., action_dim + 1 :][back > steps[:, None]] = 0.0  # before the episode's start
        out[:, length, :action_dim] = np.take(actions, last, axis=0)
        out[:, length, action_dim] = self._normalize_reward(np.take(rewards, last), env)
        next_observations = self.next_observations.reshape(size * n_envs, -1)
        out[:, length, action_dim + 1 :] = cast(np.ndarray, self._normalize_obs(np.take(next_observations, last, axis=0), env))
        return window, out[:, 1:]

    def sample_recent_indices(self, n: int, task_ids: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """``n`` (position, env) indices drawn from the per-task recent transitions, tasks weighted equally.

        :param n: how many
        :param task_ids: restrict to these task ids (default: every task with data)
        """
        chosen = [t for t in self._recent if task_ids is None or t in set(task_ids)]
        pools = []
        for task_id in chosen:
            codes = np.fromiter(self._recent[task_id], dtype=np.int64)
            serials = codes // self.n_envs
            codes = codes[self.n_added - serials <= self.buffer_size]  # drop overwritten entries
            if codes.size:
                pools.append(codes)
        if not pools:
            raise ValueError("The replay buffer holds no transitions to sample from.")
        task_choice = np.random.randint(len(pools), size=n)
        codes = np.array([pools[k][np.random.randint(len(pools[k]))] for k in task_choice], dtype=np.int64)
        return (codes // self.n_envs) % self.buffer_size, codes % self.n_envs
