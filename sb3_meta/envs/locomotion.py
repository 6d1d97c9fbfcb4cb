"""MuJoCo locomotion task families (MAML, ProMP, PEARL, MQL).

Every family subclasses the matching gymnasium v5 env and :class:`~sb3_meta.common.tasks.MetaEnvMixin`.
The parent's ``step`` is reused unchanged; only its ``_get_rew`` hook is replaced where the
task changes the reward, so a meta-env steps as fast as the raw gymnasium env.

==================  ===========================  ==========================================  ==============
class               task                         reward follows                              task set
==================  ===========================  ==========================================  ==============
``HalfCheetahDir``  :class:`DirectionTask` ±1    MAML / ProMP ``half_cheetah_rand_direc``    finite [+1, -1]
``HalfCheetahVel``  :class:`VelocityTask`        MAML / ProMP / PEARL ``cheetah-vel``        U[0, 3]
``AntDir``          :class:`DirectionTask` ±1    ProMP ``ant_rand_direc`` (MAML ant)         finite [+1, -1]
``AntGoal``         :class:`GoalTask` (x, y)     PEARL ``ant-goal`` (-L1 distance)           disc of radius 3
``HopperParams``    :class:`DynamicsTask`        gymnasium Hopper (PEARL/MQL rand-params)    1.5^U[-3, 3] ...
``WalkerParams``    :class:`DynamicsTask`        gymnasium Walker2d (PEARL/MQL rand-params)  1.5^U[-3, 3] ...
==================  ===========================  ==========================================  ==============

Goal, direction and velocity tasks take effect at the next ``reset()``; dynamics tasks are
written into the MuJoCo model at once. The horizon (200 in MAML/PEARL) is not part of the
classes: it is applied at registration through ``max_episode_steps``.

The continuous families accept ``n_train_tasks``/``n_test_tasks``/``task_seed`` to turn into
the fixed task sets of PEARL and MQL (e.g. 100 train and 30 test tasks) via
:meth:`~sb3_meta.common.tasks.ContinuousTaskDistribution.to_finite`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
from gymnasium.utils import EzPickle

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
    "AntDir",
    "AntGoal",
    "HalfCheetahDir",
    "HalfCheetahVel",
    "HopperParams",
    "WalkerParams",
]

MUJOCO_INSTALL_HINT = "pip install sb3_meta[mujoco]"


def _missing_dependency_base(name: str, hint: str, error: BaseException) -> type:
    """A stand-in base class whose constructor raises a clear ``ImportError``.

    It lets this module be imported without MuJoCo (so that registration by entry point and
    ``import sb3_meta.envs`` keep working) and fails only when a family is constructed.
    """

    class _Missing(gym.Env):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            raise ImportError(
                f"{type(self).__name__} needs {name}, which could not be imported ({error}). Install it with `{hint}`."
            ) from error

    _Missing.__name__ = _Missing.__qualname__ = f"Missing{name.capitalize()}Env"
    return _Missing


try:
    from gymnasium.envs.mujoco.ant_v5 import AntEnv
    from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
    from gymnasium.envs.mujoco.hopper_v5 import HopperEnv
    from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv
except (ImportError, gym.error.DependencyNotInstalled) as _mujoco_error:  # pragma: no cover - exercised by a test
    AntEnv = HalfCheetahEnv = HopperEnv = Walker2dEnv = _missing_dependency_base(  # type: ignore[misc,assignment]
        "mujoco", MUJOCO_INSTALL_HINT, _mujoco_error
    )

#: The model fields a :class:`DynamicsTask` scales, with the base of the log-uniform multiplier (rand_param_envs).
DYNAMICS_PARAMETERS: dict[str, float] = {"body_mass": 1.5, "body_inertia": 1.5, "dof_damping": 1.3, "geom_friction": 1.5}


# --------------------------------------------------------------------------------------------------------------------
# Task samplers: module-level callables so that task distributions pickle with plain ``pickle``.
# --------------------------------------------------------------------------------------------------------------------


class UniformVelocitySampler:
    """Draws a :class:`VelocityTask` with velocity uniform in ``[low, high]``."""

    def __init__(self, low: float, high: float) -> None:
        if not low <= high:
            raise ValueError(f"The velocity range must satisfy low <= high, got ({low}, {high}).")
        self.low, self.high = float(low), float(high)

    def __call__(self, rng: np.random.Generator) -> VelocityTask:
        return VelocityTask(rng.uniform(self.low, self.high))


class DiscGoalSampler:
    """Draws a :class:`GoalTask` uniformly in a disc: ``r = radius * sqrt(U[0, 1))``, angle ``U[0, 2π)`` (PEARL)."""

    def __init__(self, radius: float, center: Sequence[float] = (0.0, 0.0)) -> None:
        if radius <= 0:
            raise ValueError(f"The goal radius must be positive, got {radius}.")
        self.radius = float(radius)
        self.center = np.asarray(center, dtype=np.float64)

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
        self.log_scale_limit = float(log_scale_limit)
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
# HalfCheetah
# --------------------------------------------------------------------------------------------------------------------


class HalfCheetahDir(_MetaMujocoEnv, HalfCheetahEnv):
    """HalfCheetah running forward (+1) or backward (-1): MAML's goal-direction cheetah (Finn et al., 2017, Sec. 5.3).

    Actions: gymnasium's v5 joint torques in [-1, 1] (the actuators' control range), passed to MuJoCo unchanged.

    Reward (MAML's rllab ``half_cheetah_env_rand_direc``, ProMP ``half_cheetah_rand_direc``):
    ``direction * v_x - 0.5 * 0.1 * |a|^2``, where ``v_x`` is the root's forward velocity,
    i.e. ``ctrl_cost_weight=0.05``. The observation is gymnasium's (root x excluded), so the
    direction is hidden. Train and test tasks are both ``[+1, -1]``.

    ``info`` carries ``forward_velocity`` and ``direction``.

    :param ctrl_cost_weight: weight of ``|a|^2`` (0.05 = MAML's 0.5 * 0.1)
    :param kwargs: forwarded to gymnasium's ``HalfCheetahEnv`` v5 (``forward_reward_weight``, ``render_mode``, ...)
    """

    def __init__(self, ctrl_cost_weight: float = 0.05, **kwargs: Any) -> None:
        HalfCheetahEnv.__init__(self, ctrl_cost_weight=ctrl_cost_weight, **kwargs)
        self._direction = 1.0
        self._setup_tasks(_direction_distribution(), dict(ctrl_cost_weight=ctrl_cost_weight, **kwargs))

    def _activate_task(self, task: DirectionTask) -> None:
        self._direction = float(task.direction)

    def _get_rew(self, x_velocity: float, action: np.ndarray) -> tuple[float, dict[str, float]]:
        forward_reward = self._forward_reward_weight * self._direction * x_velocity
        ctrl_cost = self._ctrl_cost_weight * np.sum(np.square(action))
        reward_info = {
            "reward_forward": forward_reward,
            "reward_ctrl": -ctrl_cost,
            "forward_velocity": x_velocity,
            "direction": self._direction,
        }
        return forward_reward - ctrl_cost, reward_info


class HalfCheetahVel(_MetaMujocoEnv, HalfCheetahEnv):
    """HalfCheetah tracking a target forward velocity: MAML's goal-velocity cheetah, PEARL's ``cheetah-vel``.

    Actions: gymnasium's v5 joint torques in [-1, 1] (the actuators' control range), passed to MuJoCo unchanged.

    Reward (MAML's rllab ``half_cheetah_env_rand``, ProMP ``half_cheetah_rand_vel``, PEARL):
    ``-|v_x - v_goal| - 0.5 * 0.1 * |a|^2`` (``ctrl_cost_weight=0.05``). Target velocities are
    uniform in ``[0, 3]`` as in ProMP and PEARL (the MAML paper's text says ``[0, 2]`` for the
    cheetah: pass ``velocity_range=(0.0, 2.0)``). The target is hidden from the observation.

    ``info`` carries ``forward_velocity`` and ``target_velocity``.

    :param velocity_range: ``(low, high)`` of the uniform target velocity
    :param ctrl_cost_weight: weight of ``|a|^2`` (0.05 = 0.5 * 0.1)
    :param n_train_tasks: with ``n_test_tasks``, fix a finite task set (PEARL: 100 train, 30 test)
    :param n_test_tasks: size of the fixed test set
    :param task_seed: seed that draws the fixed task set
    :param kwargs: forwarded to gymnasium's ``HalfCheetahEnv`` v5
    """

    def __init__(
        self,
        velocity_range: tuple[float, float] = (0.0, 3.0),
        ctrl_cost_weight: float = 0.05,
        n_train_tasks: int | None = None,
        n_test_tasks: int | None = None,
        task_seed: int = 0,
        **kwargs: Any,
    ) -> None:
        HalfCheetahEnv.__init__(self, ctrl_cost_weight=ctrl_cost_weight, **kwargs)
        self._goal_velocity = 0.0
        distribution = ContinuousTaskDistribution(UniformVelocitySampler(*velocity_range), VelocityTask)
        init_kwargs = dict(
            velocity_range=tuple(velocity_range),
            ctrl_cost_weight=ctrl_cost_weight,
            n_train_tasks=n_train_tasks,
            n_test_tasks=n_test_tasks,
            task_seed=task_seed,
            **kwargs,
        )
        self._setup_tasks(_task_distribution(distribution, n_train_tasks, n_test_tasks, task_seed), init_kwargs)

    def _activate_task(self, task: VelocityTask) -> None:
        self._goal_velocity = task.velocity

    def _get_rew(self, x_velocity: float, action: np.ndarray) -> tuple[float, dict[str, float]]:
        forward_reward = -self._forward_reward_weight * abs(x_velocity - self._goal_velocity)
        ctrl_cost = self._ctrl_cost_weight * np.sum(np.square(action))
        reward_info = {
            "reward_forward": forward_reward,
            "reward_ctrl": -ctrl_cost,
            "forward_velocity": x_velocity,
            "target_velocity": self._goal_velocity,
        }
        return forward_reward - ctrl_cost, reward_info


# --------------------------------------------------------------------------------------------------------------------
# Ant
# --------------------------------------------------------------------------------------------------------------------


class AntDir(_MetaMujocoEnv, AntEnv):
    """Ant running forward (+1) or backward (-1) along x: MAML's ant direction task, as in ProMP's ``ant_rand_direc``.

    Actions: gymnasium's v5 joint torques in [-1, 1] (the actuators' control range), passed to MuJoCo unchanged.

    Reward (ProMP): ``direction * v_x - 0.5 * |a|^2 - 0.5e-3 * |clip(cfrc_ext, -1, 1)|^2 + 1``
    (survive bonus 1 while healthy), the episode terminates when the torso leaves
    ``z in [0.2, 1.0]``. These are gymnasium Ant v5's defaults with ``v_x`` multiplied by the
    direction. The observation is gymnasium's (torso x, y excluded; contact forces included).

    ``info`` carries ``forward_velocity`` (``v_x``) and ``direction``.

    :param kwargs: forwarded to gymnasium's ``AntEnv`` v5 (``ctrl_cost_weight``, ``contact_cost_weight``,
        ``healthy_reward``, ``terminate_when_unhealthy``, ``render_mode``, ...)
    """

    def __init__(self, **kwargs: Any) -> None:
        AntEnv.__init__(self, **kwargs)
        self._direction = 1.0
        self._setup_tasks(_direction_distribution(), dict(kwargs))

    def _activate_task(self, task: DirectionTask) -> None:
        self._direction = float(task.direction)

    def _get_rew(self, x_velocity: float, action: np.ndarray) -> tuple[float, dict[str, float]]:
        reward, reward_info = super()._get_rew(self._direction * x_velocity, action)
        reward_info["forward_velocity"] = x_velocity
        reward_info["direction"] = self._direction
        return reward, reward_info


class AntGoal(_MetaMujocoEnv, AntEnv):
    """Ant walking to a 2D goal in a disc of radius 3: PEARL's ``ant-goal`` (Rakelly et al., 2019).

    Actions: gymnasium's v5 joint torques in [-1, 1] (the actuators' control range), passed to MuJoCo unchanged.

    Reward (PEARL, rlkit ``ant_goal``): ``-|xy_torso - goal|_1 - 0.1 * |a|^2
    - 0.5e-3 * |clip(cfrc_ext, -1, 1)|^2 + 0`` (no survive bonus) and no termination, i.e.
    ``ctrl_cost_weight=0.1, healthy_reward=0.0, terminate_when_unhealthy=False`` on top of
    gymnasium Ant v5. ``distance="l2"`` uses the Euclidean distance instead;
    ``forward_reward_weight`` scales the distance term. Goals are uniform in the disc
    (``r = 3 sqrt(U)``, angle ``U[0, 2π)``, as PEARL samples them).

    The observation keeps the torso x, y (``exclude_current_positions_from_observation=False``): its
    first two entries are the torso position, so the agent knows where it is but not where
    the goal is. (PEARL uses a low-gear-ratio ant model; this uses gymnasium's standard one.)

    ``info`` carries ``goal_distance`` (in the reward's norm) besides gymnasium's ``x_position``/``y_position``.

    :param goal_radius: radius of the goal disc
    :param distance: ``"l1"`` (PEARL) or ``"l2"``
    :param ctrl_cost_weight: weight of ``|a|^2``
    :param healthy_reward: survive bonus per step while healthy
    :param terminate_when_unhealthy: end the episode when the torso leaves the healthy z range
    :param exclude_current_positions_from_observation: drop the torso x, y from the observation
    :param n_train_tasks: with ``n_test_tasks``, fix a finite task set (PEARL: 100 train, 30 test)
    :param n_test_tasks: size of the fixed test set
    :param task_seed: seed that draws the fixed task set
    :param kwargs: forwarded to gymnasium's ``AntEnv`` v5
    """

    def __init__(
        self,
        goal_radius: float = 3.0,
        distance: Literal["l1", "l2"] = "l1",
        ctrl_cost_weight: float = 0.1,
        healthy_reward: float = 0.0,
        terminate_when_unhealthy: bool = False,
        exclude_current_positions_from_observation: bool = False,
        n_train_tasks: int | None = None,
        n_test_tasks: int | None = None,
        task_seed: int = 0,
        **kwargs: Any,
    ) -> None:
        if distance not in ("l1", "l2"):
            raise ValueError(f"Unknown distance {distance!r}: accepted values are 'l1' and 'l2'.")
        AntEnv.__init__(
            self,
            ctrl_cost_weight=ctrl_cost_weight,
            healthy_reward=healthy_reward,
            terminate_when_unhealthy=terminate_when_unhealthy,
            exclude_current_positions_from_observation=exclude_current_positions_from_observation,
            **kwargs,
        )
        self._l1 = distance == "l1"
        self._main_body_id = self.model.body(self._main_body).id
        self._goal = np.zeros(2)
        distribution = ContinuousTaskDistribution(DiscGoalSampler(goal_radius), GoalTask)
        init_kwargs = dict(
            goal_radius=goal_radius,
            distance=distance,
            ctrl_cost_weight=ctrl_cost_weight,
            healthy_reward=healthy_reward,
            terminate_when_unhealthy=terminate_when_unhealthy,
            exclude_current_positions_from_observation=exclude_current_positions_from_observation,
            n_train_tasks=n_train_tasks,
            n_test_tasks=n_test_tasks,
            task_seed=task_seed,
            **kwargs,
        )
        self._setup_tasks(_task_distribution(distribution, n_train_tasks, n_test_tasks, task_seed), init_kwargs)

    def _validate_task(self, task: GoalTask) -> None:
        _check_goal_dim(task, 2, type(self).__name__)

    def _activate_task(self, task: GoalTask) -> None:
        self._goal = np.array(task.goal, dtype=np.float64)

    def _get_rew(self, x_velocity: float, action: np.ndarray) -> tuple[float, dict[str, float]]:
        delta = self.data.xpos[self._main_body_id, :2] - self._goal
        goal_distance = float(np.abs(delta).sum()) if self._l1 else float(np.sqrt(delta @ delta))
        goal_reward = -self._forward_reward_weight * goal_distance
        healthy_reward = self.healthy_reward
        ctrl_cost = self.control_cost(action)
        contact_cost = self.contact_cost
        reward_info = {
            "reward_goal": goal_reward,
            "reward_ctrl": -ctrl_cost,
            "reward_contact": -contact_cost,
            "reward_survive": healthy_reward,
            "goal_distance": goal_distance,
        }
        return goal_reward + healthy_reward - ctrl_cost - contact_cost, reward_info


# --------------------------------------------------------------------------------------------------------------------
# Dynamics (rand-param) families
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


_DYNAMICS_DOC = """

    Actions: gymnasium's v5 joint torques in [-1, 1] (the actuators' control range), passed to MuJoCo unchanged.

    Tasks follow the rand-param envs of PEARL and MQL (``rand_param_envs/base.py``,
    ``log_scale_limit=3.0``): every entry of the model arrays gets its own multiplier
    ``base ** U[-log_scale_limit, log_scale_limit]`` with base 1.5 for ``body_mass`` (one per
    body), ``body_inertia`` (one per body and axis, ``3 * nbody``) and ``geom_friction`` (one per
    geom and friction coefficient, ``3 * ngeom``), and base 1.3 for ``dof_damping`` (one per dof).
    Multipliers scale the original values (never compounded) and are applied as soon as
    ``set_task`` is called. Derived model constants (``body_subtreemass``, ``dof_invweight0``) are
    not recomputed, as in rand_param_envs.

    :param log_scale_limit: half range of the multiplier's exponent
    :param rand_params: which of ``body_mass``, ``body_inertia``, ``dof_damping``, ``geom_friction`` to randomize
    :param n_train_tasks: with ``n_test_tasks``, fix a finite task set (PEARL: e.g. 40 train, 10 test tasks)
    :param n_test_tasks: size of the fixed test set
    :param task_seed: seed that draws the fixed task set
    :param kwargs: forwarded to the gymnasium v5 parent (``ctrl_cost_weight``, ``render_mode``, ...)
    """


class HopperParams(_DynamicsMixin, HopperEnv):
    __doc__ = (
        "Hopper with randomized dynamics (PEARL/MQL ``hopper-rand-params``); gymnasium Hopper v5's standard reward\n"
        "    ``v_x + 1 (healthy) - 1e-3 |a|^2`` and termination, which equal rand_param_envs' hopper." + _DYNAMICS_DOC
    )

    _mujoco_class = HopperEnv


class WalkerParams(_DynamicsMixin, Walker2dEnv):
    __doc__ = (
        "Walker2d with randomized dynamics (PEARL/MQL ``walker-rand-params``); gymnasium Walker2d v5's standard\n"
        "    reward ``v_x + 1 (healthy) - 1e-3 |a|^2`` and termination, which equal rand_param_envs' walker." + _DYNAMICS_DOC
    )

    _mujoco_class = Walker2dEnv
