"""MetaWorld's own env ids as task distributions: ``gym.make_vec("Meta-World/ML1-train", ...)`` into a TaskVecEnv.

MetaWorld 3 registers its benchmarks with gymnasium: ``Meta-World/ML1-train`` / ``-test`` (with ``env_name=``),
``Meta-World/ML10-``, ``ML25-``, ``ML45-train`` / ``-test``, ``Meta-World/MT1`` (with ``env_name=``), ``MT10``,
``MT25``, ``MT50``. Their envs pick a task of the split themselves at every reset, and ``gym.make_vec`` gives a
gymnasium ``VectorEnv``, which is not an SB3 ``VecEnv``. :func:`metaworld_task_vec_env` reads what the env was made
of (its spec: the benchmark, ``env_name``, ``seed``, ``max_episode_steps``, ``terminate_on_success``, rendering)
and builds the same benchmark as sb3_meta's :class:`~sb3_meta.envs.metaworld.MetaWorldEnv` sub-envs inside a
:class:`~sb3_meta.vec_env.TaskVecEnv`, one sub-env per sub-env of the given env: its train split is the
benchmark's train tasks, its test split the benchmark's test tasks (MT benchmarks have none), and the
``TaskVecEnv`` draws from the split the id names (``-test``: the test split). The given env is not used further
(close it, or keep using it for MetaWorld's own tools).

Every sb3_meta algorithm and evaluator accepts these envs directly (through
:func:`~sb3_meta.vec_env.as_task_vec_env`, where this module registers :func:`metaworld_task_vec_env`)::

    env = gym.make_vec("Meta-World/ML1-train", env_name="push-v3", meta_batch_size=20, vector_strategy="sync", seed=0)
    model = MetaTRPO("MlpPolicy", env, meta_batch_size=20, episodes_per_task=10)
    evaluate_adaptation(model, split="test")  # the benchmark's 50 test goals

The splits follow the ids' names: MetaWorld 3.1.1's own ``Meta-World/ML1-train`` env holds the benchmark's test
goals and ends episodes at success, as its ``-test`` env does (its registration binds the split late), while
this adapter's TaskVecEnv for it draws the benchmark's train goals.

Pass ``seed=`` to ``gym.make_vec``: without one MetaWorld draws the goals from numpy's global generator and they
cannot be drawn again, so the adapter draws the benchmark anew (with a warning).
"""

from __future__ import annotations

import functools
import warnings
from typing import Any

from gymnasium.envs.registration import EnvSpec
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_meta.common.checks import check_count
from sb3_meta.vec_env.make import FOREIGN_TASK_ENVS
from sb3_meta.vec_env.task_vec_env import TaskVecEnv

__all__ = ["METAWORLD_NAMESPACE", "is_metaworld_env", "metaworld_task_vec_env"]

#: The gymnasium namespace of MetaWorld's own env ids.
METAWORLD_NAMESPACE = "Meta-World"

#: ``spec.kwargs`` of MetaWorld's ids that the sub-envs are made with (the others select or vectorize).
_ENV_KWARGS = ("max_episode_steps", "terminate_on_success", "reward_function_version", "render_mode", "camera_name",
               "camera_id", "width", "height")  # fmt: skip
#: ``spec.kwargs`` that only say how MetaWorld vectorizes or picks tasks, which the TaskVecEnv does instead.
_SCHEDULING_KWARGS = ("env_name", "seed", "meta_batch_size", "vector_strategy", "autoreset_mode", "vectorization_mode",
                      "num_envs", "task_select")  # fmt: skip


def _metaworld_spec(env: Any) -> EnvSpec | None:
    """The spec of a MetaWorld id that ``env`` was made from (a gymnasium env or VectorEnv, or a VecEnv of envs)."""
    spec = getattr(env, "spec", None)
    if isinstance(env, VecEnv):
        try:
            spec = env.get_attr("spec", indices=0)[0]
        except (AttributeError, IndexError):
            return None
    if isinstance(spec, EnvSpec) and spec.namespace == METAWORLD_NAMESPACE:
        return spec
    return None


def is_metaworld_env(env: Any) -> bool:
    """Whether ``env`` was made from one of MetaWorld's own ids (``gym.make_vec("Meta-World/ML1-train", ...)``,
    ``gym.make("Meta-World/MT1", ...)``, or an SB3 VecEnv of such envs)."""
    return _metaworld_spec(env) is not None


def _benchmark_of(spec: EnvSpec) -> tuple[str, str | None, str]:
    """``(benchmark, task_name, split)`` of a MetaWorld spec, or a ``ValueError`` for an id that is not a benchmark."""
    from sb3_meta.envs.metaworld_tasks import _SINGLE_CLASS_BENCHMARKS, BENCHMARK_NAMES

    name, _, split = spec.name.partition("-")
    if name not in BENCHMARK_NAMES or split not in (("train", "test") if name.startswith("ML") else ("",)):
        ids = [f"{n}-train / -test" if n.startswith("ML") else n for n in BENCHMARK_NAMES]
        benchmarks = ", ".join(f"{METAWORLD_NAMESPACE}/{entry}" for entry in ids)
        raise ValueError(
            f"{spec.id} is not one of MetaWorld's benchmarks that sb3_meta can take as a task distribution "
            f"(accepted: {benchmarks}); for custom sets of classes build sb3_meta.envs.MetaWorldEnv(benchmark) "
            "from a metaworld.Benchmark."
        )
    task_name = spec.kwargs.get("env_name") if name in _SINGLE_CLASS_BENCHMARKS else None
    if name in _SINGLE_CLASS_BENCHMARKS and task_name is None:
        raise ValueError(f"{spec.id} needs env_name= (a MetaWorld task class such as 'push-v3').")
    return name, task_name, split or "train"


def metaworld_task_vec_env(env: Any, n_envs: int | None = None, seed: int | None = None) -> TaskVecEnv:
    """A :class:`TaskVecEnv` of the MetaWorld benchmark ``env`` was made from (see the module docstring).

    :param env: an env of MetaWorld's own ids: ``gym.make_vec("Meta-World/ML10-train", ...)`` (a gymnasium
        ``VectorEnv``), ``gym.make("Meta-World/MT1", env_name=...)``, or an SB3 VecEnv of such envs
    :param n_envs: sub-envs (default: as many as ``env`` has)
    :param seed: seeds the sub-envs' resets and the task sampler (default: the ``seed`` ``env`` was made with)
    :return: the TaskVecEnv, its tasks assigned and reset, drawing from the split the id names
    :raises ValueError: an id that is not a benchmark, or options the adapter cannot reproduce (``use_one_hot``,
        reward or observation normalization, ``total_tasks_per_cls``...)
    """
    from sb3_meta.envs.metaworld import MetaWorldEnv

    spec = _metaworld_spec(env)
    if spec is None:
        raise TypeError(f"{env!r} was not made from one of MetaWorld's env ids ({METAWORLD_NAMESPACE}/...).")
    benchmark, task_name, split = _benchmark_of(spec)
    kwargs = dict(spec.kwargs)
    unsupported = sorted(key for key in kwargs if key not in _ENV_KWARGS + _SCHEDULING_KWARGS)
    if unsupported:
        raise ValueError(
            f"{spec.id} was made with {', '.join(f'{key}={kwargs[key]!r}' for key in unsupported)}, which sb3_meta's "
            f"MetaWorld envs do not reproduce; make it without them (sb3_meta accepts {', '.join(_ENV_KWARGS)}; "
            "normalize with SB3's VecNormalize around the model's env)."
        )
    benchmark_seed = kwargs.get("seed")
    if benchmark_seed is None:
        warnings.warn(
            f"{spec.id} was made without seed=: MetaWorld drew its goals from numpy's global generator, which cannot "
            "be drawn again with the other split, so sb3_meta draws the benchmark anew (other goals). Pass seed=N "
            "to gym.make_vec / gym.make for MetaWorld's goals of that seed.",
            stacklevel=3,
        )
    if n_envs is None:
        n_envs = int(getattr(env, "num_envs", 1))
    n_envs = check_count("n_envs", n_envs)
    env_kwargs = {key: kwargs[key] for key in _ENV_KWARGS if kwargs.get(key) is not None}
    # MetaWorld's test split ends an episode at the first success (metaworld.make_ml_envs_test), its train split not.
    env_kwargs.setdefault("terminate_on_success", benchmark.startswith("ML") and split == "test")
    factory = functools.partial(MetaWorldEnv, benchmark, task_name, seed=benchmark_seed, **env_kwargs)
    venv = DummyVecEnv([factory] * n_envs)
    seed = benchmark_seed if seed is None else seed
    if seed is not None:
        venv.seed(seed)
    task_env = TaskVecEnv(venv, split=split, seed=seed)
    task_env.set_tasks(task_env.sample_tasks(n_envs))
    task_env.reset()
    return task_env


FOREIGN_TASK_ENVS.append((is_metaworld_env, metaworld_task_vec_env))
