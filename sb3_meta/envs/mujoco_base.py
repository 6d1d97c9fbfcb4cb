"""Shared machinery of the MuJoCo task families (:mod:`sb3_meta.envs.locomotion`, :mod:`sb3_meta.envs.goal_reaching`).

* task samplers: module-level callables, so that task distributions pickle with plain ``pickle``;
* ``_MetaMujocoEnv``: the task handling mixed in before a gymnasium MuJoCo env class (a task is validated by
  ``set_task`` and activated at the next reset; pickling through ``EzPickle`` keeps the task);
* ``_DynamicsMixin``: scales a MuJoCo model's masses, inertias, damping and friction by a :class:`DynamicsTask`;
* ``_missing_dependency_base``: a stand-in base class, so that a family's module imports without its
  simulator and the family fails with a clear ``ImportError`` only when it is constructed.

Nothing here imports MuJoCo: the families' modules import their gymnasium parents themselves.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.utils import EzPickle

from sb3_meta.common.checks import check_number, check_numbers
from sb3_meta.common.tasks import (
    ContinuousTaskDistribution,
    DirectionTask,
    DynamicsTask,
    FiniteTaskDistribution,
    GoalTask,
    MetaEnvMixin,
    TaskDistribution,
    VelocityTask,
)

__all__ = [
    "DYNAMICS_PARAMETERS",
    "MUJOCO_INSTALL_HINT",
    "DiscGoalSampler",
    "DynamicsSampler",
    "UniformVelocitySampler",
]

MUJOCO_INSTALL_HINT = "pip install sb3_meta[mujoco]"


def _missing_dependency_base(name: str, hint: str, error: BaseException) -> type:
    """A stand-in base class whose constructor raises a clear ``ImportError``.

    It lets a family's module be imported without its simulator (so that registration by entry point and
    ``import sb3_meta.envs`` keep working) and fails only when a family is constructed.
    """

    class _Missing(gym.Env):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            raise ImportError(
                f"{type(self).__name__} needs {name}, which could not be imported ({error}). Install it with `{hint}`."
            ) from error

    _Missing.__name__ = _Missing.__qualname__ = f"Missing{name.title().replace('-', '')}Env"
    return _Missing


#: The model fields a :class:`DynamicsTask` scales, with the base of the log-uniform multiplier (rand_param_envs).
DYNAMICS_PARAMETERS: dict[str, float] = {"body_mass": 1.5, "body_inertia": 1.5, "dof_damping": 1.3, "geom_friction": 1.5}


# --------------------------------------------------------------------------------------------------------------------
# Task samplers: module-level callables so that task distributions pickle with plain ``pickle``.
# --------------------------------------------------------------------------------------------------------------------


class UniformVelocitySampler:
    """Draws a :class:`VelocityTask` with velocity uniform in ``[low, high]``."""

    def __init__(self, low: float, high: float) -> None:
        low, high = check_number("velocity_range's low", low), check_number("velocity_range's high", high)
        if not low <= high:
            raise ValueError(f"The velocity range must satisfy low <= high, got ({low}, {high}).")
        self.low, self.high = low, high

    def __call__(self, rng: np.random.Generator) -> VelocityTask:
        return VelocityTask(rng.uniform(self.low, self.high))


class DiscGoalSampler:
    """Draws a :class:`GoalTask` uniformly in a disc: ``r = radius * sqrt(U[0, 1))``, angle ``U[0, 2π)`` (PEARL)."""

    def __init__(self, radius: float, center: Sequence[float] = (0.0, 0.0)) -> None:
        self.radius = check_number("goal_radius", radius, positive=True)
        self.center = np.asarray(check_numbers("the goal disc's center", center), dtype=np.float64)

    def __call__(self, rng: np.random.Generator) -> GoalTask:
        angle = rng.uniform(0.0, 2.0 * np.pi)
        r = self.radius * np.sqrt(rng.uniform())
        return GoalTask(tuple(self.center + r * np.array([np.cos(angle), np.sin(angle)])))


class DynamicsSampler:
    """Draws :class:`DynamicsTask` multipliers ``base ** U[-log_scale_limit, log_scale_limit]``, one per model entry.

    :param sizes: number of entries per parameter name (e.g. ``{"body_mass": nbody, "body_inertia": 3 * nbody}``)
    :param log_scale_limit: the exponent's half range (3.0 in PEARL/MQL)
    :param rand_params: which parameters to randomize; the others get no entries (left unchanged)
    """

    def __init__(self, sizes: dict[str, int], log_scale_limit: float, rand_params: Sequence[str]) -> None:
        self.sizes = dict(sizes)
        self.log_scale_limit = check_number("log_scale_limit", log_scale_limit, non_negative=True)
        self.rand_params = tuple(rand_params)

    def __call__(self, rng: np.random.Generator) -> DynamicsTask:
        limit = self.log_scale_limit
        fields: dict[str, Any] = {}
        for name in ("body_mass", "body_inertia", "dof_damping", "geom_friction"):  # rand_param_envs' order
            if name in self.rand_params:
                fields[name] = DYNAMICS_PARAMETERS[name] ** rng.uniform(-limit, limit, size=self.sizes[name])
            else:
                fields[name] = np.zeros(0)
        return DynamicsTask(**fields)


def _task_distribution(
    distribution: ContinuousTaskDistribution, n_train_tasks: int | None, n_test_tasks: int | None, task_seed: int
) -> TaskDistribution:
    """``distribution`` itself, or its fixed PEARL/MQL-style task set when both task counts are given."""
    if n_train_tasks is None and n_test_tasks is None:
        return distribution
    if n_train_tasks is None or n_test_tasks is None:
        raise ValueError(
            "Pass both n_train_tasks and n_test_tasks to fix a task set (e.g. n_train_tasks=100, n_test_tasks=30), "
            f"or neither to sample tasks freely; got n_train_tasks={n_train_tasks!r}, n_test_tasks={n_test_tasks!r}."
        )
    return distribution.to_finite(n_train_tasks, n_test_tasks, seed=task_seed)


def _direction_distribution() -> FiniteTaskDistribution:
    tasks = [DirectionTask(1), DirectionTask(-1)]
    return FiniteTaskDistribution(tasks, tasks, DirectionTask)


def _check_goal_dim(task: GoalTask, dim: int, family: str) -> None:
    if len(task.goal) != dim:
        raise ValueError(f"{family} needs a {dim}D goal, got {task!r} with {len(task.goal)} coordinates.")


# --------------------------------------------------------------------------------------------------------------------
# Shared machinery
# --------------------------------------------------------------------------------------------------------------------


class _MetaMujocoEnv(MetaEnvMixin):
    """Task handling shared by the MuJoCo families (mixed in before the gymnasium env class).

    ``set_task`` validates and stores the task; ``reset_model`` activates it, so that a new
    task takes effect at the next ``reset()``. Pickling goes through the gymnasium env's
    ``EzPickle`` (a fresh env is built from the constructor arguments) and restores the task.
    """

    def _setup_tasks(self, task_distribution: TaskDistribution, init_kwargs: dict[str, Any]) -> None:
        """Install the task distribution and the default train task; record the constructor arguments for pickling."""
        EzPickle.__init__(self, **init_kwargs)  # type: ignore[arg-type]
        self.task_distribution = task_distribution
        self._init_task()
        self._activate_task(self._task)

    def set_task(self, task: Any) -> None:
        """Switch to ``task`` (a task of this family); it takes effect from the next ``reset()``.

        :param task: a task, e.g. one of :meth:`sample_tasks`
        """
        self.task_distribution.check_task(task)
        self._validate_task(task)
        super().set_task(task)

    def _validate_task(self, task: Any) -> None:
        """Raise a ``ValueError`` if ``task`` has the right type but does not fit this env."""

    def _apply_task(self, task: Any) -> None:
        pass  # activated by reset_model

    def _activate_task(self, task: Any) -> None:
        raise NotImplementedError

    def reset_model(self) -> np.ndarray:
        self._activate_task(self._task)
        return super().reset_model()  # type: ignore[misc]

    def __getstate__(self) -> dict[str, Any]:
        state: dict[str, Any] = super().__getstate__()  # type: ignore[misc,assignment]
        return {**state, "_meta_task": self._task}

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        task = state.pop("_meta_task", None)
        super().__setstate__(state)  # type: ignore[misc]
        if task is not None:
            self.set_task(task)
            self._activate_task(task)


# --------------------------------------------------------------------------------------------------------------------
# Dynamics (rand-param) families: HopperParams, WalkerParams
# --------------------------------------------------------------------------------------------------------------------


class _DynamicsMixin(_MetaMujocoEnv):
    """Scales the model's body masses, inertias, dof damping and geom friction by a :class:`DynamicsTask`.

    Multipliers always apply to the ORIGINAL model values stored at construction (never
    compounded), so going back to a task restores the model exactly. An empty field leaves
    that parameter at its original value.
    """

    model: Any

    #: The gymnasium v5 env class the family randomizes (set by each subclass).
    _mujoco_class: ClassVar[type]

    def __init__(
        self,
        log_scale_limit: float = 3.0,
        rand_params: Sequence[str] = tuple(DYNAMICS_PARAMETERS),
        n_train_tasks: int | None = None,
        n_test_tasks: int | None = None,
        task_seed: int = 0,
        **kwargs: Any,
    ) -> None:
        self._mujoco_class.__init__(self, **kwargs)  # type: ignore[misc]
        init_kwargs = dict(
            log_scale_limit=log_scale_limit,
            rand_params=tuple(rand_params),
            n_train_tasks=n_train_tasks,
            n_test_tasks=n_test_tasks,
            task_seed=task_seed,
            **kwargs,
        )
        unknown = [name for name in rand_params if name not in DYNAMICS_PARAMETERS]
        if unknown:
            raise ValueError(f"Unknown rand_params {unknown}: accepted names are {list(DYNAMICS_PARAMETERS)}.")
        model = self.model
        self._original_params = {name: np.array(getattr(model, name), copy=True) for name in DYNAMICS_PARAMETERS}
        sizes = {name: value.size for name, value in self._original_params.items()}
        distribution = ContinuousTaskDistribution(DynamicsSampler(sizes, log_scale_limit, rand_params), DynamicsTask)
        self._setup_tasks(_task_distribution(distribution, n_train_tasks, n_test_tasks, task_seed), init_kwargs)

    def _multipliers(self, task: DynamicsTask) -> dict[str, np.ndarray | None]:
        """Per-field multipliers shaped like the model arrays; ``None`` for an empty field.

        ``body_inertia`` takes ``3 * nbody`` entries (one per body and axis, as rand_param_envs)
        or ``nbody`` (one per body); ``geom_friction`` takes ``3 * ngeom`` entries (sliding,
        torsional, rolling per geom) or ``ngeom``.
        """
        multipliers: dict[str, np.ndarray | None] = {}
        for name, original in self._original_params.items():
            values = np.asarray(getattr(task, name), dtype=np.float64)
            if values.size == 0:
                multipliers[name] = None
            elif values.size == original.size:
                multipliers[name] = values.reshape(original.shape)
            elif original.ndim == 2 and values.size == original.shape[0]:
                multipliers[name] = values.reshape(-1, 1)
            else:
                accepted = f"{original.size}" + (f" or {original.shape[0]}" if original.ndim == 2 else "")
                raise ValueError(
                    f"{type(self).__name__}: DynamicsTask.{name} has {values.size} entries, this model needs {accepted} "
                    "(or none to keep the original values). Was the task sampled from another family?"
                )
        return multipliers

    def _validate_task(self, task: DynamicsTask) -> None:
        self._multipliers(task)

    def _apply_task(self, task: DynamicsTask) -> None:
        self._activate_task(task)  # dynamics apply at once

    def _activate_task(self, task: DynamicsTask) -> None:
        for name, multiplier in self._multipliers(task).items():
            original = self._original_params[name]
            getattr(self.model, name)[:] = original if multiplier is None else original * multiplier

    def reset_model(self) -> np.ndarray:
        return super(_MetaMujocoEnv, self).reset_model()  # type: ignore[misc]  # already applied in set_task
