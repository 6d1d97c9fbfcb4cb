"""The VecEnv an sb3_meta algorithm trains on under the zoo, and the atomic ``VecNormalize`` save."""

from __future__ import annotations

import pickle
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

from sb3_meta.common.io import atomic_open
from sb3_meta.vec_env.make import make_meta_vec_env

__all__ = ["make_zoo_meta_env", "save_vec_normalize"]


def make_zoo_meta_env(
    env_id: str,
    n_envs: int,
    split: str = "train",
    seed: int | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    vec_env_class: type[VecEnv] = DummyVecEnv,
    vec_env_kwargs: Mapping[str, Any] | None = None,
    env_wrapper: Callable[[gym.Env], gym.Env] | None = None,
    vec_env_wrapper: Callable[[VecEnv], VecEnv] | None = None,
    monitor_filename: str | None = None,
) -> VecEnv:
    """Sub-envs (the YAML's ``env_wrapper`` around each) -> :class:`~sb3_meta.vec_env.TaskVecEnv` -> ``vec_env_wrapper``.

    The zoo's order, with the TaskVecEnv in the place of the zoo's per-sub-env ``Monitor``: it assigns the
    tasks and records the episodes (``monitor.csv``). ``VecNormalize`` and frame stacking go on top
    (``ExperimentManager._maybe_normalize``, as the zoo does).

    :param env_id: a registered task-family id
    :param n_envs: sub-environments
    :param split: the split the TaskVecEnv samples from
    :param seed: seeds the sub-envs' resets and the task sampler
    :param env_kwargs: the env's constructor arguments
    :param vec_env_class: ``DummyVecEnv`` (then the family's native VecEnv when it declares one and there is no
        ``env_wrapper``) or ``SubprocVecEnv``; either way the seed and horizon reach the env as
        :func:`~sb3_meta.vec_env.make_meta_vec_env` passes them
    :param vec_env_kwargs: passed to ``vec_env_class``
    :param env_wrapper: wraps each sub-env (the YAML's ``env_wrapper``)
    :param vec_env_wrapper: wraps the TaskVecEnv (the YAML's ``vec_env_wrapper``)
    :param monitor_filename: the TaskVecEnv's ``VecMonitor`` CSV (a folder gets ``monitor.csv``), ``None`` for none
    """
    env: VecEnv = make_meta_vec_env(
        env_id,
        n_envs,
        split=split,
        seed=seed,
        vec_env_cls=None if vec_env_class is DummyVecEnv else vec_env_class,  # None: the native VecEnv, if any
        env_kwargs=dict(env_kwargs or {}),
        vec_env_kwargs=dict(vec_env_kwargs or {}),
        monitor_filename=monitor_filename,
        wrapper_class=env_wrapper,
    )
    return vec_env_wrapper(env) if vec_env_wrapper is not None else env


def save_vec_normalize(vec_normalize: VecNormalize, path: str) -> None:
    """``VecNormalize.save`` (a pickle ``VecNormalize.load`` reads), written atomically."""
    with atomic_open(path) as file:
        pickle.dump(vec_normalize, file)
