"""The convenience constructors' former home: ``from sb3_meta.envs.constructors import ML10Env`` keeps working.

The constructors (``ML10Env()``, ``Navigation2DEnv(n_envs=20)``...) are made from the task-family registry
(:mod:`sb3_meta.envs.registration`) and exported by :mod:`sb3_meta.envs` and :mod:`sb3_meta`. Each returns a
:class:`~sb3_meta.vec_env.TaskVecEnv` made by :func:`~sb3_meta.vec_env.make_meta_vec_env`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sb3_meta.envs.registration import constructor_attribute, sb3_meta_constructors

if TYPE_CHECKING:
    from collections.abc import Callable

    from sb3_meta.vec_env import TaskVecEnv

__all__ = sorted(sb3_meta_constructors())


def __getattr__(name: str) -> Callable[..., TaskVecEnv]:
    return constructor_attribute(__name__, name)
