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

from typing import Any, Literal

import gymnasium as gym
import numpy as np

from sb3_meta.common.tasks import ContinuousTaskDistribution, DirectionTask, GoalTask, VelocityTask

# The shared machinery lives in mujoco_base; these names stay importable from here as before.
from sb3_meta.envs.mujoco_base import (
    DYNAMICS_PARAMETERS,
    MUJOCO_INSTALL_HINT,
    DiscGoalSampler,
    UniformVelocitySampler,
    _check_goal_dim,
    _direction_distribution,
    _DynamicsMixin,
    _MetaMujocoEnv,
    _missing_dependency_base,
    _task_distribution,
)
from sb3_meta.envs.mujoco_base import DynamicsSampler as DynamicsSampler

__all__ = [
    "DYNAMICS_PARAMETERS",
    "AntDir",
    "AntGoal",
    "HalfCheetahDir",
    "HalfCheetahVel",
    "HopperParams",
    "WalkerParams",
]

# The module that subclasses the gymnasium parents imports them: without MuJoCo they become stand-ins whose
# constructor raises a clear ImportError, and the module (hence registration) still imports.
try:
    import mujoco
    from gymnasium.envs.mujoco.ant_v5 import AntEnv
    from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
    from gymnasium.envs.mujoco.hopper_v5 import HopperEnv
    from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv
except (ImportError, gym.error.DependencyNotInstalled) as _mujoco_error:  # pragma: no cover - exercised by a test
    AntEnv = HalfCheetahEnv = HopperEnv = Walker2dEnv = _missing_dependency_base(  # type: ignore[misc,assignment]
        "mujoco", MUJOCO_INSTALL_HINT, _mujoco_error
    )


# --------------------------------------------------------------------------------------------------------------------
# HalfCheetah
# --------------------------------------------------------------------------------------------------------------------

#: The HalfCheetah variants: ``"gymnasium"`` (v5: 5 physics steps of 0.01 s per action, the root's velocity from
#: its x position) and ``"rllab"`` (MAML's code: one physics step per action, the torso subtree's centre-of-mass
#: velocity, the subtree's centre of mass in the observation, Gaussian reset noise 0.01 / 0.1).
CHEETAH_DYNAMICS = ("gymnasium", "rllab")


class _CheetahVariant(HalfCheetahEnv):
    """HalfCheetah as the meta-RL codebases simulate and observe it (mixed in after ``_MetaMujocoEnv``).

    ``dynamics="gymnasium"`` is gymnasium's v5 env unchanged (17-D observation). ``observe_torso_com=True``
    appends the torso body's position (gym's ``get_body_com("torso")``) to it, as pytorch-maml-rl's cheetahs
    (on gym's 5-step HalfCheetah) do: 20-D. ``dynamics="rllab"`` is the env of MAML's released code
    (cbfinn/maml_rl, rllab's ``MujocoEnv`` on the same ``half_cheetah.xml`` physics): one physics step per action
    (200 steps = 2 s), the forward velocity is the torso subtree's centre-of-mass velocity after the step
    (``subtree_linvel``), the observation is ``qpos[1:], qvel, subtree_com[torso]`` (20-D) and the reset adds
    Gaussian noise of scale 0.01 to the positions and 0.1 to the velocities.
    """

    def _setup_variant(self, dynamics: str, observe_torso_com: bool) -> None:
        self._dynamics = dynamics
        self._observe_torso_com = observe_torso_com or dynamics == "rllab"
        self._torso_id = self.model.body("torso").id
        if self._observe_torso_com:
            size = self.data.qpos.size - 1 + self.data.qvel.size + 3
            self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float64)

    @staticmethod
    def _variant_kwargs(dynamics: str, kwargs: dict[str, Any]) -> dict[str, Any]:
        """``kwargs`` for gymnasium's ``HalfCheetahEnv`` under ``dynamics`` (validated)."""
        if dynamics not in CHEETAH_DYNAMICS:
            raise ValueError(f"dynamics must be one of {CHEETAH_DYNAMICS}, got {dynamics!r}")
        if dynamics == "rllab":
            if kwargs.get("frame_skip", 1) != 1:
                raise ValueError(f"dynamics='rllab' steps the model once per action; got frame_skip={kwargs['frame_skip']}")
            kwargs = {**kwargs, "frame_skip": 1}
        return kwargs

    def _get_obs(self) -> np.ndarray:
        observation = super()._get_obs()
        if not self._observe_torso_com:
            return observation
        com = self.data.subtree_com[self._torso_id] if self._dynamics == "rllab" else self.data.xpos[self._torso_id]
        return np.concatenate([observation, com])

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:  # type: ignore[override]
        if self._dynamics == "gymnasium":
            return super().step(action)
        self.do_simulation(action, self.frame_skip)
        # rllab's MujocoEnv runs mj_forward after the step and reads the subtree's centre-of-mass velocity
        mujoco.mj_forward(self.model, self.data)
        mujoco.mj_subtreeVel(self.model, self.data)
        velocity = float(self.data.subtree_linvel[self._torso_id, 0])
        observation = self._get_obs()
        reward, reward_info = self._get_rew(velocity, np.clip(action, -1.0, 1.0))
        info = {"x_position": float(self.data.qpos[0]), "x_velocity": velocity, **reward_info}
        if self.render_mode == "human":
            self.render()
        return observation, reward, False, False, info

    def reset_model(self) -> np.ndarray:
        if self._dynamics == "gymnasium":
            return super().reset_model()
        qpos = self.init_qpos + 0.01 * self.np_random.standard_normal(self.model.nq)
        qvel = self.init_qvel + 0.1 * self.np_random.standard_normal(self.model.nv)
        self.set_state(qpos, qvel)
        return self._get_obs()


class HalfCheetahDir(_MetaMujocoEnv, _CheetahVariant):
    """HalfCheetah running forward (+1) or backward (-1): MAML's goal-direction cheetah (Finn et al., 2017, Sec. 5.3).

    Actions: gymnasium's v5 joint torques in [-1, 1] (the actuators' control range), passed to MuJoCo unchanged.

    Reward (MAML's rllab ``half_cheetah_env_rand_direc``, ProMP ``half_cheetah_rand_direc``):
    ``direction * v_x - 0.5 * 0.1 * |a|^2``, where ``v_x`` is the root's forward velocity,
    i.e. ``ctrl_cost_weight=0.05``. The observation is gymnasium's (root x excluded), so the
    direction is hidden. Train and test tasks are both ``[+1, -1]``.

    ``info`` carries ``forward_velocity`` and ``direction``.

    :param ctrl_cost_weight: weight of ``|a|^2`` (0.05 = MAML's 0.5 * 0.1)
    :param dynamics: ``"gymnasium"`` (v5, 5 physics steps per action) or ``"rllab"`` (MAML's released code: one
        physics step per action, the torso's centre-of-mass velocity, 20-D observation; see ``_CheetahVariant``)
    :param observe_torso_com: append the torso's position to the observation (pytorch-maml-rl's 20-D cheetah;
        always on under ``dynamics="rllab"``)
    :param kwargs: forwarded to gymnasium's ``HalfCheetahEnv`` v5 (``forward_reward_weight``, ``render_mode``, ...)
    """

    def __init__(
        self, ctrl_cost_weight: float = 0.05, dynamics: str = "gymnasium", observe_torso_com: bool = False, **kwargs: Any
    ) -> None:
        HalfCheetahEnv.__init__(self, ctrl_cost_weight=ctrl_cost_weight, **self._variant_kwargs(dynamics, kwargs))
        self._setup_variant(dynamics, observe_torso_com)
        self._direction = 1.0
        init_kwargs = dict(ctrl_cost_weight=ctrl_cost_weight, dynamics=dynamics, observe_torso_com=observe_torso_com)
        self._setup_tasks(_direction_distribution(), {**init_kwargs, **kwargs})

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


class HalfCheetahVel(_MetaMujocoEnv, _CheetahVariant):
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
    :param dynamics: ``"gymnasium"`` or ``"rllab"`` (MAML's released code), as for :class:`HalfCheetahDir`
    :param observe_torso_com: append the torso's position to the observation, as for :class:`HalfCheetahDir`
    :param kwargs: forwarded to gymnasium's ``HalfCheetahEnv`` v5
    """

    def __init__(
        self,
        velocity_range: tuple[float, float] = (0.0, 3.0),
        ctrl_cost_weight: float = 0.05,
        n_train_tasks: int | None = None,
        n_test_tasks: int | None = None,
        task_seed: int = 0,
        dynamics: str = "gymnasium",
        observe_torso_com: bool = False,
        **kwargs: Any,
    ) -> None:
        HalfCheetahEnv.__init__(self, ctrl_cost_weight=ctrl_cost_weight, **self._variant_kwargs(dynamics, kwargs))
        self._setup_variant(dynamics, observe_torso_com)
        self._goal_velocity = 0.0
        distribution = ContinuousTaskDistribution(UniformVelocitySampler(*velocity_range), VelocityTask)
        init_kwargs = dict(
            velocity_range=tuple(velocity_range),
            ctrl_cost_weight=ctrl_cost_weight,
            n_train_tasks=n_train_tasks,
            n_test_tasks=n_test_tasks,
            task_seed=task_seed,
            dynamics=dynamics,
            observe_torso_com=observe_torso_com,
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
