"""MetaWorld v3 benchmarks (Yu et al., 2019) as sb3_meta meta-environments.

A MetaWorld benchmark is a fixed list of train tasks and a fixed list of test tasks, each
a ``metaworld.Task`` (an env class name and pickled parameters: the object and goal
positions, and whether the goal is observed). :class:`MetaWorldEnv` wraps one benchmark as
a single gymnasium env that switches between its tasks with ``set_task``, also between
task classes (``ML10``, ``ML45``: one lazily made MuJoCo env per class):

* ``ML1(task_name)``: 50 train and 50 test goals of one class; goal hidden.
* ``ML10()`` / ``ML45()``: 10 / 45 train classes, 5 held-out test classes, 50 goals each; goal hidden.
* ``MT1(task_name)`` / ``MT10()``: multi-task baselines, train split only; goal observed.

The observation is MetaWorld's 39-dim float64 vector (hand, gripper, objects, the previous
frame of these, goal); in the ML benchmarks the goal entries ``obs[36:39]`` are zero.
``info`` carries MetaWorld's float ``success`` and SB3's bool ``is_success``. Episodes are
truncated after ``max_episode_steps`` (MetaWorld's 500 by default: its envs raise when
stepped past it) and never terminate unless ``terminate_on_success=True``.

The tasks, the task distribution and the benchmarks live in :mod:`sb3_meta.envs.metaworld_tasks`
(re-exported here). MetaWorld is an optional dependency, imported when a benchmark is first built:
``pip install sb3_meta[metaworld]``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_meta.common.tasks import MetaEnvMixin
from sb3_meta.envs.metaworld_fast import fast_env_class, fast_path_enabled

# The task-distribution half; every name (private ones too) stays importable from this module as before.
from sb3_meta.envs.metaworld_tasks import _SINGLE_CLASS_BENCHMARKS as _SINGLE_CLASS_BENCHMARKS
from sb3_meta.envs.metaworld_tasks import (
    BENCHMARK_NAMES,
    METAWORLD_INSTALL_HINT,
    MetaWorldTask,
    MetaWorldTaskDistribution,
    get_benchmark,
    import_metaworld,
    metaworld_task_name,
    metaworld_task_names,
)
from sb3_meta.envs.metaworld_tasks import _build_benchmark as _build_benchmark
from sb3_meta.envs.metaworld_tasks import _check_task_name as _check_task_name

if TYPE_CHECKING:  # pragma: no cover
    import metaworld as metaworld_module

__all__ = [
    "BENCHMARK_NAMES",
    "METAWORLD_INSTALL_HINT",
    "ML1",
    "ML10",
    "ML45",
    "MT1",
    "MT10",
    "MetaWorldEnv",
    "MetaWorldTask",
    "MetaWorldTaskDistribution",
    "get_benchmark",
    "import_metaworld",
    "metaworld_task_name",
    "metaworld_task_names",
]

RenderMode = Literal["human", "rgb_array", "depth_array"]


# Spaces of a task class, for a hidden or observed goal: (observation space, action space, max_path_length).
_CLASS_SPACES: dict[tuple[type, bool], tuple[spaces.Box, spaces.Box, int]] = {}


def _class_spaces(env_cls: type, task: MetaWorldTask) -> tuple[spaces.Box, spaces.Box, int]:
    # The spaces depend on the class and on whether the goal is observed. The inner env's own
    # `observation_space` is fixed at construction (goal hidden) and is not updated by `set_task`;
    # MetaWorld clips observations to `sawyer_observation_space`, which is.
    key = (env_cls, task.partially_observable)
    if key not in _CLASS_SPACES:
        env = env_cls()
        try:
            env.set_task(task.to_metaworld())
            obs_space = env.sawyer_observation_space
            _CLASS_SPACES[key] = (obs_space, env.action_space, int(env.max_path_length))
        finally:
            env.close()
    return _CLASS_SPACES[key]


def _benchmark_spaces(
    benchmark_name: str, env_classes: Mapping[str, type], tasks: Sequence[MetaWorldTask]
) -> tuple[spaces.Box, spaces.Box, int]:
    """Observation space, action space and horizon shared by all task classes of a benchmark.

    Shapes, dtypes and action bounds must agree across classes. Observation bounds may differ
    only where the goal is observed (MT benchmarks: each class has its goal region); the env's
    observation space is then their union.
    """
    first_task: dict[str, MetaWorldTask] = {}
    for task in tasks:
        first_task.setdefault(task.env_name, task)
    per_class = [
        (name, *_class_spaces(env_cls, first_task[name])) for name, env_cls in env_classes.items() if name in first_task
    ]
    if not per_class:
        raise ValueError(f"{benchmark_name} has no tasks.")
    ref_name, ref_obs, ref_action, _ = per_class[0]
    for name, obs_space, action_space, _ in per_class[1:]:
        if obs_space.shape != ref_obs.shape or obs_space.dtype != ref_obs.dtype:
            raise ValueError(
                f"The task classes of {benchmark_name} have different observation spaces: {ref_name!r} has "
                f"shape {ref_obs.shape} {ref_obs.dtype}, {name!r} has {obs_space.shape} {obs_space.dtype}."
            )
        if action_space != ref_action:
            raise ValueError(
                f"The task classes of {benchmark_name} have different action spaces: {ref_name!r} has "
                f"{ref_action}, {name!r} has {action_space}."
            )
    obs_low = np.min([obs_space.low for _, obs_space, _, _ in per_class], axis=0)
    obs_high = np.max([obs_space.high for _, obs_space, _, _ in per_class], axis=0)
    horizon = min(max_path_length for *_, max_path_length in per_class)
    observation_space = spaces.Box(obs_low, obs_high, dtype=ref_obs.dtype.type)
    action_space = spaces.Box(ref_action.low.copy(), ref_action.high.copy(), dtype=ref_action.dtype.type)
    return observation_space, action_space, horizon


# --------------------------------------------------------------------------------------------------------------------
# The env


class _NotReset:
    """Stands in for the inner env until the first ``reset()`` (and after ``close()`` or unpickling)."""

    def step(self, action: Any) -> Any:
        raise RuntimeError("MetaWorldEnv.step() was called before reset(): call reset() first.")

    def render(self) -> Any:
        raise RuntimeError("MetaWorldEnv.render() was called before reset(): call reset() first.")


class MetaWorldEnv(MetaEnvMixin, gym.Env):
    """A MetaWorld benchmark as one gymnasium env that switches between its tasks.

    Actions: MetaWorld's [-1, 1]^4 (end-effector motion and gripper effort), passed through unchanged.

    ``set_task(task)`` takes effect at the next ``reset()``; a task of another class switches
    to that class's MuJoCo env, made on first use and kept. The observation and action spaces
    are the same for all classes of the benchmark (checked at construction).

    Pickling (``pickle``, ``cloudpickle``, ``copy.deepcopy``) keeps the benchmark's tasks,
    the current task and the seed, but not the MuJoCo envs nor the state of the episode:
    the copy is remade lazily and must be ``reset()`` before ``step()``.

    :param benchmark: a name of :data:`BENCHMARK_NAMES` (``"ML1"``, ``"ML10"``, ``"ML45"``, ``"MT1"``, ``"MT10"``),
        or a ``metaworld.Benchmark`` built beforehand (then ``task_name`` and ``seed`` must be ``None``)
    :param task_name: the task class of ML1 / MT1, e.g. ``"push-v3"``
    :param seed: seeds MetaWorld's goal sampling (the benchmark's tasks); see :func:`get_benchmark`
    :param max_episode_steps: the episode is truncated after this many steps (at most MetaWorld's 500)
    :param terminate_on_success: end the episode (``terminated=True``) at the first success, as MetaWorld's
        meta-test evaluation does
    :param render_mode: ``"human"``, ``"rgb_array"``, ``"depth_array"`` or ``None`` (headless rendering needs
        ``MUJOCO_GL=egl``)
    :param camera_name: MuJoCo camera to render from
    :param camera_id: MuJoCo camera id to render from
    :param width: rendered image width
    :param height: rendered image height
    :param reward_function_version: MetaWorld's reward version (``"v2"``, the default of the v3 envs, or ``"v1"``)
    :param fast: step MetaWorld's envs through :mod:`sb3_meta.envs.metaworld_fast` (the same observations,
        rewards and ``info`` as stock MetaWorld, in less time); ``None`` (default): on unless the environment
        variable ``SB3_META_METAWORLD_FAST=0``; ``False``: MetaWorld's own classes
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 80}
    task_distribution: MetaWorldTaskDistribution

    #: The constructor's ``seed`` draws the benchmark's goals (the task set), so
    #: :func:`~sb3_meta.vec_env.make_meta_vec_env` passes its own ``seed`` there (unless ``env_kwargs`` has one).
    constructor_seeds_tasks: ClassVar[bool] = True

    def __init__(
        self,
        benchmark: str | metaworld_module.Benchmark = "ML1",
        task_name: str | None = None,
        seed: int | None = None,
        max_episode_steps: int = 500,
        terminate_on_success: bool = False,
        render_mode: RenderMode | None = None,
        camera_name: str | None = None,
        camera_id: int | None = None,
        width: int = 480,
        height: int = 480,
        reward_function_version: str = "v2",
        fast: bool | None = None,
    ) -> None:
        metaworld = import_metaworld()
        if isinstance(benchmark, str):
            bench = get_benchmark(benchmark, task_name, seed)
            self.benchmark_name = benchmark if task_name is None else f"{benchmark}({task_name})"
        elif isinstance(benchmark, metaworld.Benchmark):
            if task_name is not None or seed is not None:
                raise ValueError("task_name and seed only apply when the benchmark is given by name, not as an object.")
            bench = benchmark
            self.benchmark_name = type(benchmark).__name__
        else:
            raise TypeError(
                f"benchmark must be a name ({', '.join(BENCHMARK_NAMES)}) or a metaworld.Benchmark, got {benchmark!r}."
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"Unknown render_mode {render_mode!r}: accepted modes are {', '.join(self.metadata['render_modes'])} or None."
            )

        train_tasks = [MetaWorldTask.from_metaworld(t, "train", i) for i, t in enumerate(bench.train_tasks)]
        test_tasks = [MetaWorldTask.from_metaworld(t, "test", i) for i, t in enumerate(bench.test_tasks)]
        if not train_tasks:
            raise ValueError(f"{self.benchmark_name} has no train tasks.")
        # MT benchmarks have test_classes == [] (not a dict)
        self._env_classes: dict[str, type] = {**dict(bench.train_classes), **dict(bench.test_classes or {})}
        self.task_distribution = MetaWorldTaskDistribution(
            train_tasks, test_tasks, list(self._env_classes), train_tasks[0].partially_observable, self.benchmark_name
        )
        self.observation_space, self.action_space, self.max_path_length = _benchmark_spaces(
            self.benchmark_name, self._env_classes, train_tasks + test_tasks
        )
        if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer)):
            raise TypeError(f"max_episode_steps must be an int, got {max_episode_steps!r}.")
        if not 1 <= max_episode_steps <= self.max_path_length:
            raise ValueError(
                f"max_episode_steps must be between 1 and {self.max_path_length} (MetaWorld's max_path_length: its envs "
                f"refuse to step past it), got {max_episode_steps}."
            )
        self.max_episode_steps = int(max_episode_steps)
        self.terminate_on_success = bool(terminate_on_success)
        self.render_mode = render_mode
        #: Whether the MuJoCo envs are sb3_meta's fast subclasses of MetaWorld's classes.
        self.fast = fast_path_enabled(fast)
        self._env_kwargs: dict[str, Any] = dict(
            render_mode=render_mode,
            camera_name=camera_name,
            camera_id=camera_id,
            width=width,
            height=height,
            reward_function_version=reward_function_version,
        )
        self._envs: dict[str, Any] = {}
        self._env: Any = _NotReset()
        self._pending = True  # the current task has not been given to an inner env yet
        self._seed: int | None = None
        self._t = 0
        self._init_task()

    # ---- tasks
    def _apply_task(self, task: MetaWorldTask) -> None:
        self._pending = True  # applied at the next reset()

    def class_names(self, split: str = "train") -> tuple[str, ...]:
        """The task classes of ``split`` (``ML10``: 10 train classes, 5 other test classes)."""
        return self.task_distribution.class_names(split)

    @property
    def metaworld_env(self) -> Any:
        """The MuJoCo env of the current episode's class (``None`` before the first ``reset()``)."""
        return None if isinstance(self._env, _NotReset) else self._env

    def _make_inner_env(self, env_name: str) -> Any:
        env_cls = self._env_classes[env_name]
        env = (fast_env_class(env_cls) if self.fast else env_cls)(**self._env_kwargs)
        if self._seed is not None:
            env.seed(self._seed)
        self._envs[env_name] = env
        return env

    # ---- gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode of the current task.

        :param seed: seeds this env and the MetaWorld env (whose resets are deterministic given the task)
        :param options: unused
        """
        super().reset(seed=seed)
        if seed is not None:
            self._seed = int(seed)
        if self._pending:
            task = self._task
            env = self._envs.get(task.env_name)
            if env is None:
                env = self._make_inner_env(task.env_name)
            env.set_task(task.to_metaworld())
            self._env = env
            self._pending = False
        if seed is not None:
            self._env.seed(self._seed)
        self._t = 0
        return self._env.reset()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Step the MetaWorld env; adds ``info["is_success"]`` and truncates at ``max_episode_steps``.

        :param action: 4 values in ``[-1, 1]`` (end-effector displacement, gripper)
        """
        obs, reward, terminated, truncated, info = self._env.step(action)
        self._t += 1
        info["is_success"] = success = bool(info["success"])
        if success and self.terminate_on_success:
            terminated = True
        if self._t >= self.max_episode_steps:
            truncated = True
        return obs, reward, terminated, truncated, info

    def render(self) -> Any:
        """Render the current MetaWorld env (``render_mode`` set at construction)."""
        return self._env.render()

    def close(self) -> None:
        """Close all MuJoCo envs made so far (a later ``reset()`` makes them again)."""
        envs, self._envs = self._envs, {}
        for env in envs.values():
            env.close()
        self._env = _NotReset()
        self._pending = True

    # ---- pickling: the MuJoCo envs (tens of MB each) are remade lazily
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_envs"] = {}
        state["_env"] = _NotReset()
        state["_pending"] = True
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)


class ML1(MetaWorldEnv):
    """MetaWorld ML1: 50 train and 50 test goals of one task class, goal hidden.

    :param task_name: the task class, e.g. ``"push-v3"``, ``"reach-v3"``
    :param kwargs: :class:`MetaWorldEnv` arguments (``seed``, ``max_episode_steps``...)
    """

    def __init__(self, task_name: str, **kwargs: Any) -> None:
        super().__init__("ML1", task_name, **kwargs)


class ML10(MetaWorldEnv):
    """MetaWorld ML10: 10 train classes, 5 held-out test classes, 50 goals each, goal hidden.

    :param kwargs: :class:`MetaWorldEnv` arguments (``seed``, ``max_episode_steps``...)
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("ML10", **kwargs)


class ML45(MetaWorldEnv):
    """MetaWorld ML45: 45 train classes, 5 held-out test classes, 50 goals each, goal hidden.

    :param kwargs: :class:`MetaWorldEnv` arguments (``seed``, ``max_episode_steps``...)
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("ML45", **kwargs)


class MT1(MetaWorldEnv):
    """MetaWorld MT1: 50 goals of one task class, goal observed, no test split.

    :param task_name: the task class, e.g. ``"push-v3"``
    :param kwargs: :class:`MetaWorldEnv` arguments (``seed``, ``max_episode_steps``...)
    """

    def __init__(self, task_name: str, **kwargs: Any) -> None:
        super().__init__("MT1", task_name, **kwargs)


class MT10(MetaWorldEnv):
    """MetaWorld MT10: 10 task classes, 50 goals each, goal observed, no test split.

    :param kwargs: :class:`MetaWorldEnv` arguments (``seed``, ``max_episode_steps``...)
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("MT10", **kwargs)
