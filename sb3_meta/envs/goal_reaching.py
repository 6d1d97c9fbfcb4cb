"""Goal-reaching task families where the goal is the hidden task (ML3's reaching experiments, Bechtle et al.).

==================  ==============================================  =====================================  ===============
class               subclass of                                     task                                   task set
==================  ==============================================  =====================================  ===============
``ReacherGoal``     gymnasium ``ReacherEnv`` v5                     :class:`GoalTask` (x, y), norm < 0.2    continuous
``PointMazeGoal``   gymnasium-robotics ``PointMazeEnv``             :class:`GoalTask` = a free cell's       finite (cells)
                                                                    center (x, y)
``FetchReachGoal``  gymnasium-robotics ``MujocoFetchReachEnv``      :class:`GoalTask` (x, y, z) in          continuous
                                                                    FetchReach's goal box
==================  ==============================================  =====================================  ===============

In each family the desired goal is removed from the observation, so it must be inferred
from rewards. The gymnasium-robotics families flatten the goal-env ``Dict`` observation to a
``Box``: ``[observation, achieved_goal]``. Tasks take effect at the next ``reset()``.
Like every family, each class subclasses the env it builds on, so ``gym.make(id).unwrapped``
is the meta-env itself. The gymnasium-robotics families need ``pip install sb3_meta[robotics]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_meta.common.checks import check_numbers
from sb3_meta.common.tasks import ContinuousTaskDistribution, FiniteTaskDistribution, GoalTask, TaskDistribution
from sb3_meta.envs.mujoco_base import (
    MUJOCO_INSTALL_HINT,
    DiscGoalSampler,
    _check_goal_dim,
    _MetaMujocoEnv,
    _missing_dependency_base,
    _task_distribution,
)

__all__ = ["BoxGoalSampler", "FetchReachGoal", "PointMazeGoal", "ReacherGoal", "import_gymnasium_robotics"]

ROBOTICS_INSTALL_HINT = "pip install sb3_meta[robotics]"

try:
    from gymnasium.envs.mujoco.reacher_v5 import ReacherEnv
except (ImportError, gym.error.DependencyNotInstalled) as _mujoco_error:  # pragma: no cover - exercised by a test
    ReacherEnv = _missing_dependency_base("mujoco", MUJOCO_INSTALL_HINT, _mujoco_error)  # type: ignore[misc,assignment]

try:
    from gymnasium_robotics.core import GoalEnv
    from gymnasium_robotics.envs.fetch.reach import MujocoFetchReachEnv
    from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv
except (ImportError, gym.error.DependencyNotInstalled) as _robotics_error:  # pragma: no cover - needs a bare install
    GoalEnv = gym.Env  # type: ignore[misc,assignment]
    PointMazeEnv = _missing_dependency_base("gymnasium-robotics", ROBOTICS_INSTALL_HINT, _robotics_error)  # type: ignore[misc,assignment]
    MujocoFetchReachEnv = _missing_dependency_base("gymnasium-robotics", ROBOTICS_INSTALL_HINT, _robotics_error)  # type: ignore[misc,assignment]


def import_gymnasium_robotics() -> Any:
    """Import gymnasium-robotics and register its envs, or raise an ``ImportError`` that says how to install it."""
    try:
        import gymnasium_robotics
    except ImportError as error:
        raise ImportError(
            f"This environment needs gymnasium-robotics, which could not be imported ({error}). "
            f"Install it with `{ROBOTICS_INSTALL_HINT}`."
        ) from error
    gym.register_envs(gymnasium_robotics)
    return gymnasium_robotics


# --------------------------------------------------------------------------------------------------------------------
# Reacher
# --------------------------------------------------------------------------------------------------------------------


class ReacherGoal(_MetaMujocoEnv, ReacherEnv):
    """Reacher with the target position as the hidden task.

    Actions: gymnasium's v5 joint torques in [-1, 1] (the actuators' control range), passed to MuJoCo unchanged.

    Goals are uniform in Reacher's disc of radius 0.2 (``r = 0.2 sqrt(U)``, angle ``U[0, 2π)``,
    the same distribution as Reacher's rejection sampling) and are placed at every reset
    instead of Reacher's random target. The arm's initial state is randomized as in Reacher.
    Reward: Reacher v5's ``-|fingertip - target| * reward_dist_weight - |a|^2 * reward_control_weight``.

    Observation (8): ``cos(q0), cos(q1), sin(q0), sin(q1), dq0, dq1, fingertip_x, fingertip_y``.
    Reacher's entries 4-5 (target x, y qpos) and 8-9 (fingertip - target, which leaks the
    target) are removed; the fingertip position is added instead.

    ``info`` carries ``goal_distance`` besides Reacher's ``reward_dist`` and ``reward_ctrl``.

    :param goal_radius: goals are drawn with norm below this radius
    :param n_train_tasks: with ``n_test_tasks``, fix a finite task set
    :param n_test_tasks: size of the fixed test set
    :param task_seed: seed that draws the fixed task set
    :param kwargs: forwarded to gymnasium's ``ReacherEnv`` v5 (``reward_dist_weight``, ``render_mode``, ...)
    """

    def __init__(
        self,
        goal_radius: float = 0.2,
        n_train_tasks: int | None = None,
        n_test_tasks: int | None = None,
        task_seed: int = 0,
        **kwargs: Any,
    ) -> None:
        ReacherEnv.__init__(self, **kwargs)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(8,), dtype=np.float64)
        self._fingertip_id = self.model.body("fingertip").id
        self._target_id = self.model.body("target").id
        self.goal = np.zeros(2)
        distribution = ContinuousTaskDistribution(DiscGoalSampler(goal_radius), GoalTask)
        init_kwargs = dict(
            goal_radius=goal_radius, n_train_tasks=n_train_tasks, n_test_tasks=n_test_tasks, task_seed=task_seed, **kwargs
        )
        self._setup_tasks(_task_distribution(distribution, n_train_tasks, n_test_tasks, task_seed), init_kwargs)

    def _validate_task(self, task: GoalTask) -> None:
        _check_goal_dim(task, 2, type(self).__name__)

    def _activate_task(self, task: GoalTask) -> None:
        self.goal = np.array(task.goal, dtype=np.float64)

    def reset_model(self) -> np.ndarray:
        self._activate_task(self._task)
        qpos = self.init_qpos + self.np_random.uniform(low=-0.1, high=0.1, size=self.model.nq)
        qpos[-2:] = self.goal
        qvel = self.init_qvel + self.np_random.uniform(low=-0.005, high=0.005, size=self.model.nv)
        qvel[-2:] = 0.0
        self.set_state(qpos, qvel)
        return self._get_obs()

    def _get_obs(self) -> np.ndarray:
        theta = self.data.qpos[:2]
        return np.concatenate((np.cos(theta), np.sin(theta), self.data.qvel[:2], self.data.xpos[self._fingertip_id, :2]))

    def _get_rew(self, action: np.ndarray) -> tuple[float, dict[str, float]]:
        delta = self.data.xpos[self._fingertip_id] - self.data.xpos[self._target_id]
        goal_distance = float(np.sqrt(delta @ delta))
        reward_dist = -goal_distance * self._reward_dist_weight
        reward_ctrl = -float(np.square(action).sum()) * self._reward_control_weight
        return reward_dist + reward_ctrl, {
            "reward_dist": reward_dist,
            "reward_ctrl": reward_ctrl,
            "goal_distance": goal_distance,
        }


# --------------------------------------------------------------------------------------------------------------------
# gymnasium-robotics families
# --------------------------------------------------------------------------------------------------------------------


class _FlatGoalEnv(GoalEnv):
    """gymnasium-robotics' ``GoalEnv`` without its ``reset`` check that the observation space is a ``Dict``.

    The families below flatten the goal-env observation to a ``Box``. Listed after the package's env class
    in their bases, this class comes between that class and ``GoalEnv`` in the method resolution order:
    the package's ``reset`` chain ends in ``gym.Env.reset`` (which seeds ``np_random``) without the check.
    """

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        return gym.Env.reset(self, seed=seed, options=options)


class _RoboticsGoalEnv(_MetaMujocoEnv):
    """Task handling and the flattened observation shared by the gymnasium-robotics families.

    The task's goal is activated at ``reset()``; pickling goes through the package's ``EzPickle`` with this
    family's constructor arguments and restores the task.
    """

    observation_space: Any
    goal: np.ndarray  # the package's desired goal
    _goal: np.ndarray
    _goal_list: list[float]

    def _setup_goal_tasks(self, task_distribution: TaskDistribution, goal_dim: int, init_kwargs: dict[str, Any]) -> None:
        inner = self.observation_space  # the package's Dict space
        obs_dim = inner["observation"].shape[0] + inner["achieved_goal"].shape[0]
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float64)
        self._goal_dim = goal_dim
        self._setup_tasks(task_distribution, init_kwargs)

    def _validate_task(self, task: GoalTask) -> None:
        _check_goal_dim(task, self._goal_dim, type(self).__name__)
        self._validate_goal(task)

    def _validate_goal(self, task: GoalTask) -> None:
        pass

    def _activate_task(self, task: GoalTask) -> None:
        self._goal = np.array(task.goal, dtype=np.float64)
        self._goal_list = list(task.goal)

    def _goal_distance(self, achieved_goal: np.ndarray) -> float:
        return math.dist(achieved_goal.tolist(), self._goal_list)


_MAZE_NAMES = {"UMaze": "U_MAZE", "Open": "OPEN", "Medium": "MEDIUM_MAZE", "Large": "LARGE_MAZE"}


class PointMazeGoal(_RoboticsGoalEnv, PointMazeEnv, _FlatGoalEnv):
    """PointMaze (gymnasium-robotics, dense reward) with the goal cell as the hidden task.

    Actions: gymnasium-robotics' force on the ball in [-1, 1]^2, passed through unchanged.

    A task is a :class:`GoalTask` holding the (x, y) center of a free maze cell; :meth:`cell_task`
    and :meth:`task_cell` convert between cells ``(row, col)`` and tasks. The goal is put
    exactly at the cell center (the package's ±0.25 goal noise would move the goal between
    episodes of one task); the ball starts in the fixed ``reset_cell`` with the package's
    position noise. The free cells other than the reset cell are the tasks: in row-major order
    every third cell (indices 2, 5, ...) is a test task, the others are train tasks, unless
    ``test_cells`` names the test cells.

    Reward: the package's dense ``exp(-|ball - goal|)``; ``continuing_task=True`` (the episode
    does not end at the goal, it is truncated by the time limit set at registration) and the
    goal never moves within an episode (``reset_target=False``).

    Observation (6): ``[x, y, vx, vy]`` (the package's ``observation``) followed by the
    ``achieved_goal`` ``[x, y]``; the ``desired_goal`` is removed. ``info`` carries ``success``
    (within 0.45 of the goal, the package's criterion), ``goal_distance`` and ``goal_cell``.

    :param maze_map: ``"UMaze"``, ``"Open"``, ``"Medium"``, ``"Large"`` or a custom map (list of rows)
    :param reset_cell: ``(row, col)`` where the ball starts; default: the first cell marked ``"r"``/``"c"``,
        else the first free cell in row-major order
    :param test_cells: the ``(row, col)`` cells of the test split; default: every third goal cell
    :param reward_type: ``"dense"`` or ``"sparse"``
    :param continuing_task: whether the episode goes on after the goal is reached
    :param kwargs: forwarded to gymnasium-robotics' ``PointMazeEnv`` (``render_mode``, ...)
    """

    def __init__(
        self,
        maze_map: str | list[list[Any]] = "UMaze",
        reset_cell: Sequence[int] | None = None,
        test_cells: Sequence[Sequence[int]] | None = None,
        reward_type: str = "dense",
        continuing_task: bool = True,
        **kwargs: Any,
    ) -> None:
        import_gymnasium_robotics()
        from gymnasium_robotics.envs.maze import maps

        init_kwargs = dict(
            maze_map=maze_map,
            reset_cell=reset_cell,
            test_cells=test_cells,
            reward_type=reward_type,
            continuing_task=continuing_task,
            **kwargs,
        )
        if isinstance(maze_map, str):
            if maze_map not in _MAZE_NAMES:
                raise ValueError(f"Unknown maze {maze_map!r}: accepted names are {list(_MAZE_NAMES)}, or pass a map.")
            maze_map = getattr(maps, _MAZE_NAMES[maze_map])
        PointMazeEnv.__init__(
            self, maze_map=maze_map, reward_type=reward_type, continuing_task=continuing_task, reset_target=False, **kwargs
        )
        rows = self.maze.maze_map
        free = [(i, j) for i, row in enumerate(rows) for j, cell in enumerate(row) if cell != 1]
        if len(free) < 2:
            raise ValueError(f"The maze needs at least two free cells (a reset cell and a goal cell), it has {len(free)}.")
        if reset_cell is None:
            marked = [c for c in free if rows[c[0]][c[1]] in (maps.RESET, maps.COMBINED)]
            reset_cell = marked[0] if marked else free[0]
        self.reset_cell = self._check_cell(reset_cell)
        goal_cells = [c for c in free if c != self.reset_cell]
        if test_cells is None:
            test = [c for k, c in enumerate(goal_cells) if k % 3 == 2]
        else:
            test = [self._check_cell(c) for c in test_cells]
            if self.reset_cell in test:
                raise ValueError(f"The reset cell {self.reset_cell} cannot be a test goal cell.")
        train = [c for c in goal_cells if c not in test]
        if not train or not test:
            raise ValueError(f"Both splits need goal cells; got train cells {train} and test cells {test}.")
        distribution = FiniteTaskDistribution([self.cell_task(c) for c in train], [self.cell_task(c) for c in test], GoalTask)
        self._setup_goal_tasks(distribution, 2, init_kwargs)

    def _check_cell(self, cell: Sequence[int]) -> tuple[int, int]:
        i, j = (int(c) for c in cell)
        rows = self.maze.maze_map
        if not (0 <= i < len(rows) and 0 <= j < len(rows[0])) or rows[i][j] == 1:
            raise ValueError(f"Cell {(i, j)} is not a free cell of the maze.")
        return i, j

    def cell_task(self, cell: Sequence[int]) -> GoalTask:
        """The task whose goal is the center of ``cell`` ``(row, col)``.

        :param cell: a free cell ``(row, col)``
        """
        return GoalTask(self.maze.cell_rowcol_to_xy(np.asarray(self._check_cell(cell))))

    def task_cell(self, task: GoalTask) -> tuple[int, int]:
        """The ``(row, col)`` cell that holds ``task``'s goal.

        :param task: a :class:`GoalTask` of this family
        """
        i, j = self.maze.cell_xy_to_rowcol(np.asarray(task.goal))
        return int(i), int(j)

    def _validate_goal(self, task: GoalTask) -> None:
        try:
            self._check_cell(self.task_cell(task))
        except ValueError as error:
            raise ValueError(f"{task!r} is not in a free cell of the maze: {error}") from None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        self._activate_task(self._task)
        goal_cell = self.task_cell(self._task)
        reset_options = {**(options or {}), "goal_cell": np.array(goal_cell), "reset_cell": np.array(self.reset_cell)}
        obs, info = super().reset(seed=seed, options=reset_options)
        self.goal = self._goal.copy()  # exactly the cell center: no goal noise within a task
        self.update_target_site_pos()
        info["goal_distance"] = self._goal_distance(obs["achieved_goal"])
        info["success"] = info["goal_distance"] <= 0.45
        info["goal_cell"] = goal_cell
        return np.concatenate((obs["observation"], obs["achieved_goal"])), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        # PointMazeEnv.step without its Dict observation (the flat one is built directly: ~10% faster)
        point_obs, _, _, _, info = self.point_env.step(action)
        achieved_goal = point_obs[:2]
        reward = self.compute_reward(achieved_goal, self.goal, info)
        terminated = self.compute_terminated(achieved_goal, self.goal, info)
        truncated = self.compute_truncated(achieved_goal, self.goal, info)
        info["goal_distance"] = distance = self._goal_distance(achieved_goal)
        info["success"] = distance <= 0.45
        self.update_goal(achieved_goal)  # a no-op: the goal never moves (reset_target=False)
        return np.concatenate((point_obs, achieved_goal)), reward, terminated, truncated, info


class FetchReachGoal(_RoboticsGoalEnv, MujocoFetchReachEnv, _FlatGoalEnv):
    """FetchReach (gymnasium-robotics v4 bindings, dense reward) with the 3D goal as the hidden task.

    Actions: gymnasium-robotics' end-effector displacement and gripper command in [-1, 1]^4, passed through unchanged.

    Goals are uniform in the box FetchReach samples from: the initial gripper position
    ``± target_range`` (0.15 m) per axis. At reset the task's goal takes the place of the goal
    FetchReach would sample. Reward: the package's dense ``-|gripper - goal|``.

    Observation (13): FetchReach's 10 ``observation`` entries (gripper position, finger
    joints, gripper and finger velocities) followed by the ``achieved_goal`` (gripper position);
    the ``desired_goal`` is removed. ``info`` carries ``success`` (within 0.05 m, FetchReach's
    ``is_success``) and ``goal_distance``.

    :param reward_type: ``"dense"`` or ``"sparse"``
    :param n_train_tasks: with ``n_test_tasks``, fix a finite task set
    :param n_test_tasks: size of the fixed test set
    :param task_seed: seed that draws the fixed task set
    :param kwargs: forwarded to gymnasium-robotics' ``MujocoFetchReachEnv`` (``render_mode``, ...)
    """

    def __init__(
        self,
        reward_type: str = "dense",
        n_train_tasks: int | None = None,
        n_test_tasks: int | None = None,
        task_seed: int = 0,
        **kwargs: Any,
    ) -> None:
        import_gymnasium_robotics()
        MujocoFetchReachEnv.__init__(self, reward_type=reward_type, **kwargs)
        center = np.array(self.initial_gripper_xpos[:3], dtype=np.float64)
        self.goal_low = center - self.target_range
        self.goal_high = center + self.target_range
        distribution = ContinuousTaskDistribution(BoxGoalSampler(self.goal_low, self.goal_high), GoalTask)
        init_kwargs = dict(
            reward_type=reward_type, n_train_tasks=n_train_tasks, n_test_tasks=n_test_tasks, task_seed=task_seed, **kwargs
        )
        self._setup_goal_tasks(_task_distribution(distribution, n_train_tasks, n_test_tasks, task_seed), 3, init_kwargs)

    def _sample_goal(self) -> np.ndarray:
        return self._goal.copy()  # the task's goal, in place of FetchReach's random one

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        self._activate_task(self._task)
        obs, info = super().reset(seed=seed, options=options)
        self._render_callback()  # moves the target site to the goal
        distance = self._goal_distance(obs["achieved_goal"])
        info["goal_distance"] = distance
        info["success"] = float(distance < self.distance_threshold)
        return np.concatenate((obs["observation"], obs["achieved_goal"])), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = super().step(action)
        info["goal_distance"] = self._goal_distance(obs["achieved_goal"])
        info["success"] = info["is_success"]
        return np.concatenate((obs["observation"], obs["achieved_goal"])), reward, terminated, truncated, info


class BoxGoalSampler:
    """Draws a :class:`GoalTask` uniformly in the box ``[low, high]``."""

    def __init__(self, low: Sequence[float] | np.ndarray, high: Sequence[float] | np.ndarray) -> None:
        self.low = np.asarray(check_numbers("the goal box's low corner", low), dtype=np.float64)
        self.high = np.asarray(check_numbers("the goal box's high corner", high), dtype=np.float64)
        if self.low.shape != self.high.shape or not (self.low <= self.high).all():
            raise ValueError(f"The goal box needs low <= high, coordinate by coordinate; got low {low!r}, high {high!r}.")

    def __call__(self, rng: np.random.Generator) -> GoalTask:
        return GoalTask(tuple(rng.uniform(self.low, self.high)))
