"""Checks of the zoo's input that end in one-line errors: the algorithm key, the env id, a hyperparameter block."""

from __future__ import annotations

import difflib
import inspect
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import rl_zoo3.utils

from sb3_meta.common.tasks import is_meta_env
from sb3_meta.envs.registration import register_envs
from sb3_meta.integrations.rl_zoo3.registration import is_meta_algorithm, meta_algorithms, register_algorithms

__all__ = [
    "ZOO_KEYS",
    "ZooUsageError",
    "check_algo",
    "check_env_id",
    "check_hyperparameters",
    "constructor_parameters",
]

#: Keys the zoo consumes itself (``ExperimentManager._preprocess_hyperparams`` and
#: ``_preprocess_action_noise``); every other key of a block goes to the algorithm's constructor.
ZOO_KEYS: frozenset[str] = frozenset(
    {
        "n_timesteps",
        "n_envs",
        "normalize",
        "env_kwargs",
        "env_wrapper",
        "vec_env_wrapper",
        "callback",
        "frame_stack",
        "monitor_kwargs",
        "noise_type",
        "noise_std",
    }
)
#: Constructor arguments the zoo passes from its command line: a block must not set them.
_ZOO_SUPPLIED: dict[str, str] = {
    "env": "--env",
    "seed": "--seed",
    "verbose": "--verbose",
    "device": "--device",
    "tensorboard_log": "--tensorboard-log",
}


class ZooUsageError(ValueError):
    """Bad input to the zoo command line: the message is one line naming the problem and the accepted values."""


def constructor_parameters(algo_class: type) -> set[str]:
    """The keyword arguments ``algo_class(...)`` accepts (its signature names them all: no ``**kwargs``)."""
    return {
        p.name
        for p in inspect.signature(algo_class).parameters.values()
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and not p.name.startswith("_")
    }


def check_hyperparameters(algo: str, hyperparams: Mapping[str, Any], where: str = "", n_timesteps_given: bool = False) -> None:
    """Raise :class:`ZooUsageError` if a key is neither one of the zoo's nor accepted by ``algo``'s constructor.

    :param algo: the algorithm key (``rl_zoo3.ALGOS``)
    :param hyperparams: the block, with the command line's ``-params`` applied
    :param where: names the file and block in the message
    :param n_timesteps_given: ``-n`` was given (then the block need not set ``n_timesteps``)
    """
    algo_class = meta_algorithms().get(algo) or rl_zoo3.utils.ALGOS[algo]
    accepted = constructor_parameters(algo_class) - set(_ZOO_SUPPLIED)
    prefix = f"{where}: " if where else ""
    for key in hyperparams:
        if key in _ZOO_SUPPLIED:
            raise ZooUsageError(
                f"{prefix}{key!r} is set by the zoo's command line ({_ZOO_SUPPLIED[key]}), not in a hyperparameter block."
            )
        if key not in accepted and key not in ZOO_KEYS:
            raise ZooUsageError(
                f"{prefix}{algo_class.__name__} ({algo}) does not accept {key!r}; accepted keys: "
                f"{', '.join(sorted(accepted))}; the zoo's own keys: {', '.join(sorted(ZOO_KEYS))}."
            )
    missing = [key for key in ("policy", "n_timesteps") if key not in hyperparams]
    if n_timesteps_given and "n_timesteps" in missing:
        missing.remove("n_timesteps")
    if missing:
        raise ZooUsageError(f"{prefix}the block does not set {', '.join(missing)} (every block needs policy and n_timesteps).")


def _env_ids_hint() -> str:
    ids = sorted(i for i in gym.registry if i.startswith("sb3_meta/") and not i.startswith(("sb3_meta/ML1-", "sb3_meta/MT1-")))
    return (
        ", ".join(ids) + ", and sb3_meta/ML1-<task>, sb3_meta/MT1-<task> for MetaWorld's v3 tasks (e.g. sb3_meta/ML1-push-v3)"
    )


def check_env_id(env_id: str | None, algo: str) -> str:
    """Raise :class:`ZooUsageError` unless ``env_id`` is registered (and, for sb3_meta's algorithms, a task distribution)."""
    register_envs()
    if not env_id:
        raise ZooUsageError(f"--env is required; sb3_meta's env ids: {_env_ids_hint()}.")
    if env_id not in gym.registry:
        close = difflib.get_close_matches(env_id, list(gym.registry), n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise ZooUsageError(f"unknown env id {env_id!r}{hint}; sb3_meta's env ids: {_env_ids_hint()}.")
    if is_meta_algorithm(algo) and not env_id.startswith("sb3_meta/"):
        env = gym.make(env_id)
        try:
            if not is_meta_env(env.unwrapped):
                raise ZooUsageError(
                    f"{env_id} is not a task distribution (MetaEnv: sample_tasks, set_task, get_task), which {algo} needs; "
                    f"sb3_meta's env ids: {_env_ids_hint()}."
                )
        finally:
            env.close()
    return env_id


def check_algo(algo: str | None) -> str:
    """Raise :class:`ZooUsageError` unless ``algo`` is a key of ``rl_zoo3.ALGOS`` (with sb3_meta's registered)."""
    ours = list(register_algorithms())
    if algo in rl_zoo3.utils.ALGOS:
        return algo  # type: ignore[return-value]
    zoo = [key for key in rl_zoo3.utils.ALGOS if key not in ours]
    problem = "--algo is required" if not algo else f"unknown algorithm {algo!r}"
    raise ZooUsageError(f"{problem}; sb3_meta's algorithms: {', '.join(ours)} (rl_zoo3's own: {', '.join(zoo)}).")
