"""Convenience constructors that read like the README: ``ML10Env()``, ``Navigation2DEnv(n_envs=20)``...

Each returns a :class:`~sb3_meta.vec_env.TaskVecEnv` made by
:func:`~sb3_meta.vec_env.make_meta_vec_env` and takes its ``split``, ``n_envs``, ``seed``,
``vec_env_cls`` (and ``env_kwargs``, ``vec_env_kwargs``); extra keyword arguments go to the
env's constructor.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from stable_baselines3.common.vec_env import VecEnv

from sb3_meta.vec_env import TaskVecEnv, make_meta_vec_env

__all__ = [
    "AntDirEnv",
    "AntGoalEnv",
    "FetchReachGoalEnv",
    "HalfCheetahDirEnv",
    "HalfCheetahVelEnv",
    "HopperParamsEnv",
    "ML1Env",
    "ML10Env",
    "ML45Env",
    "MT1Env",
    "MT10Env",
    "Navigation2DEnv",
    "PointMazeGoalEnv",
    "ReacherGoalEnv",
    "WalkerParamsEnv",
]


def _make(
    env_id: str, split: str, n_envs: int, seed: int | None, vec_env_cls: type[VecEnv] | None, **kwargs: Any
) -> TaskVecEnv:
    vec_env_kwargs = kwargs.pop("vec_env_kwargs", None)
    check_finite = kwargs.pop("check_finite", True)
    env_kwargs = {**kwargs.pop("env_kwargs", {}), **kwargs}
    return make_meta_vec_env(env_id, n_envs, split, seed, vec_env_cls, env_kwargs, vec_env_kwargs, check_finite=check_finite)


def _constructor(env_id: str, name: str) -> Callable[..., TaskVecEnv]:
    def constructor(
        split: str = "train", n_envs: int = 1, seed: int | None = None, vec_env_cls: type[VecEnv] | None = None, **kwargs: Any
    ) -> TaskVecEnv:
        return _make(env_id, split, n_envs, seed, vec_env_cls, **kwargs)

    constructor.__name__ = constructor.__qualname__ = name
    constructor.__doc__ = f"""A :class:`TaskVecEnv` of ``{env_id}``.

    :param split: the split tasks are sampled from (``"train"`` or ``"test"``)
    :param n_envs: number of sub-environments
    :param seed: seeds task sampling and resets
    :param vec_env_cls: VecEnv class (default: the family's native one, else ``DummyVecEnv``)
    :param kwargs: the env's constructor arguments (and ``env_kwargs``, ``vec_env_kwargs``, ``check_finite``: see
        :func:`~sb3_meta.vec_env.make_meta_vec_env`)
    """
    return constructor


Navigation2DEnv = _constructor("sb3_meta/Navigation2D-v0", "Navigation2DEnv")
HalfCheetahDirEnv = _constructor("sb3_meta/HalfCheetahDir-v0", "HalfCheetahDirEnv")
HalfCheetahVelEnv = _constructor("sb3_meta/HalfCheetahVel-v0", "HalfCheetahVelEnv")
AntDirEnv = _constructor("sb3_meta/AntDir-v0", "AntDirEnv")
AntGoalEnv = _constructor("sb3_meta/AntGoal-v0", "AntGoalEnv")
HopperParamsEnv = _constructor("sb3_meta/HopperParams-v0", "HopperParamsEnv")
WalkerParamsEnv = _constructor("sb3_meta/WalkerParams-v0", "WalkerParamsEnv")
ReacherGoalEnv = _constructor("sb3_meta/ReacherGoal-v0", "ReacherGoalEnv")
PointMazeGoalEnv = _constructor("sb3_meta/PointMazeGoal-v0", "PointMazeGoalEnv")
FetchReachGoalEnv = _constructor("sb3_meta/FetchReachGoal-v0", "FetchReachGoalEnv")
ML10Env = _constructor("sb3_meta/ML10-v0", "ML10Env")
ML45Env = _constructor("sb3_meta/ML45-v0", "ML45Env")
MT10Env = _constructor("sb3_meta/MT10-v0", "MT10Env")


def ML1Env(
    task_name: str,
    split: str = "train",
    n_envs: int = 1,
    seed: int | None = None,
    vec_env_cls: type[VecEnv] | None = None,
    **kwargs: Any,
) -> TaskVecEnv:
    """A :class:`TaskVecEnv` of MetaWorld ML1 ``task_name`` (e.g. ``"push-v3"``): 50 train and 50 test goals.

    :param task_name: a MetaWorld v3 task name
    :param split: ``"train"`` or ``"test"``
    :param n_envs: number of sub-environments
    :param seed: seeds task sampling and resets
    :param vec_env_cls: VecEnv class (default ``DummyVecEnv``)
    :param kwargs: the env's constructor arguments (``max_episode_steps``...)
    """
    return _make(_metaworld_id("ML1", task_name), split, n_envs, seed, vec_env_cls, **kwargs)


def MT1Env(
    task_name: str,
    split: str = "train",
    n_envs: int = 1,
    seed: int | None = None,
    vec_env_cls: type[VecEnv] | None = None,
    **kwargs: Any,
) -> TaskVecEnv:
    """A :class:`TaskVecEnv` of MetaWorld MT1 ``task_name`` (multi-task baseline: train split only).

    :param task_name: a MetaWorld v3 task name
    :param split: ``"train"`` (MT benchmarks have no test split)
    :param n_envs: number of sub-environments
    :param seed: seeds task sampling and resets
    :param vec_env_cls: VecEnv class (default ``DummyVecEnv``)
    :param kwargs: the env's constructor arguments
    """
    return _make(_metaworld_id("MT1", task_name), split, n_envs, seed, vec_env_cls, **kwargs)


def _metaworld_id(benchmark: str, task_name: str) -> str:
    from sb3_meta.envs.registration import METAWORLD_TASK_NAMES

    if task_name not in METAWORLD_TASK_NAMES:
        raise ValueError(f"Unknown MetaWorld task {task_name!r}: accepted names are {', '.join(METAWORLD_TASK_NAMES)}.")
    return f"sb3_meta/{benchmark}-{task_name}"
