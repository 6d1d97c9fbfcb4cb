"""2D navigation: MAML's point robot (Finn et al., 2017, Sec. 5.2).

A point starts at the origin and must move to a goal that it does not observe. The goal
is the task, uniform in ``[-0.5, 0.5]^2``. The policy acts in ``[-1, 1]^2`` (SB3 recommends
normalized action spaces); the env moves the point by ``clip(0.1 * a, -0.1, 0.1)``, as MAML's
code does by wrapping the point env in rllab's ``normalize``. ``normalize_actions=False`` gives the
raw variant, whose action space is ``[-0.1, 0.1]^2`` and whose actions are the displacement itself.
An episode ends within 0.01 of the goal (both coordinates, as in the reference implementation)
or after 100 steps.

The reward is the negative distance to the goal. The MAML paper's text calls it the
"negative squared distance", but its code (rllab's ``point_env_rand_goal``) and the numbers
of its Table 4 use the plain distance: an agent that stays at the origin scores
100 * E‖g‖ ~ -38, close to the -40.41 the paper reports before adaptation, while the squared
distance would give ~ -17. ``reward="squared_distance"`` selects the paper text's reward.

:class:`Navigation2DVecEnv` simulates ``n_envs`` copies in one numpy array; it implements
SB3's ``VecEnv`` interface and the ``MetaEnv`` methods through ``env_method``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from sb3_meta.common.checks import check_count, check_number
from sb3_meta.common.io import save_figure
from sb3_meta.common.tasks import ContinuousTaskDistribution, GoalTask, MetaEnvMixin

__all__ = ["Navigation2D", "Navigation2DVecEnv", "navigation_task_distribution", "plot_navigation_trajectories"]

RewardType = Literal["distance", "squared_distance"]


def _sample_goal(rng: np.random.Generator) -> GoalTask:
    return GoalTask(tuple(rng.uniform(-0.5, 0.5, size=2)))


def _check_goal(task: GoalTask) -> np.ndarray:
    goal = np.asarray(task.goal, dtype=np.float64)
    if goal.shape != (2,):
        raise ValueError(f"{task!r} is not a 2D navigation goal: it needs 2 coordinates (x, y), got {goal.size}.")
    return goal


def navigation_task_distribution() -> ContinuousTaskDistribution:
    """Goals uniform in ``[-0.5, 0.5]^2``."""
    return ContinuousTaskDistribution(_sample_goal, GoalTask)


def _check_reward(reward: str) -> RewardType:
    if reward not in ("distance", "squared_distance"):
        raise ValueError(f"Unknown reward {reward!r}: accepted values are 'distance' and 'squared_distance'.")
    return reward  # type: ignore[return-value]


#: Largest displacement per coordinate and step.
MAX_STEP = 0.1


def _check_options(max_episode_steps: int, goal_tolerance: float) -> None:
    check_count("max_episode_steps", max_episode_steps)
    check_number("goal_tolerance", goal_tolerance, non_negative=True)


def _navigation_spaces(normalize_actions: bool) -> tuple[spaces.Box, spaces.Box, float]:
    """Observation space, action space and the factor from actions to displacements."""
    observation_space = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
    bound = 1.0 if normalize_actions else MAX_STEP
    action_space = spaces.Box(-bound, bound, shape=(2,), dtype=np.float32)
    return observation_space, action_space, MAX_STEP / bound


class Navigation2D(MetaEnvMixin, gym.Env):
    """MAML's 2D navigation task family as a single gymnasium env.

    :param max_episode_steps: horizon H (the episode is truncated after it)
    :param reward: ``"distance"`` (MAML's code, default) or ``"squared_distance"``
    :param goal_tolerance: the episode terminates when both coordinates are this close to the goal
    :param normalize_actions: ``True`` (default, MAML's code): actions in ``[-1, 1]^2``, the displacement is
        ``clip(0.1 * a, -0.1, 0.1)``; ``False``: actions are the displacement, clipped to ``[-0.1, 0.1]^2``
    """

    metadata = {"render_modes": []}

    #: The natively vectorized VecEnv of this family, which ``make_meta_vec_env`` uses when no ``vec_env_cls``
    #: is given (set below, after its class).
    native_vec_env: ClassVar[type[VecEnv]]

    def __init__(
        self,
        max_episode_steps: int = 100,
        reward: RewardType = "distance",
        goal_tolerance: float = 0.01,
        normalize_actions: bool = True,
    ) -> None:
        _check_options(max_episode_steps, goal_tolerance)
        self.observation_space, self.action_space, self.action_scale = _navigation_spaces(normalize_actions)
        self.max_episode_steps = max_episode_steps
        self.reward_type = _check_reward(reward)
        self.goal_tolerance = goal_tolerance
        self.task_distribution = navigation_task_distribution()
        self._position = np.zeros(2)
        self._goal = np.zeros(2)
        self._t = 0
        self._init_task()

    def _apply_task(self, task: GoalTask) -> None:
        self._goal = _check_goal(task)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._position = np.zeros(2)
        self._t = 0
        return self._position.astype(np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        action = np.clip(self.action_scale * np.asarray(action, dtype=np.float64), -MAX_STEP, MAX_STEP)
        self._position = self._position + action
        self._t += 1
        delta = self._position - self._goal
        squared = float(delta @ delta)
        reward = -squared if self.reward_type == "squared_distance" else -np.sqrt(squared)
        terminated = bool(np.all(np.abs(delta) < self.goal_tolerance))
        truncated = self._t >= self.max_episode_steps and not terminated
        return self._position.astype(np.float32), reward, terminated, truncated, {"success": float(terminated)}


class Navigation2DVecEnv(VecEnv):
    """``n_envs`` Navigation2D envs simulated together in numpy.

    Behaves like ``DummyVecEnv([Navigation2D] * n_envs)`` (auto-reset, ``terminal_observation``
    and ``TimeLimit.truncated`` in ``infos``), with each sub-env's task set through
    ``env_method("set_task", task, indices=i)``. ``info["success"]`` is given only at the end of an
    episode (the only step where it can be 1).

    :param n_envs: number of sub-environments
    :param max_episode_steps: horizon H
    :param reward: ``"distance"`` (default) or ``"squared_distance"``
    :param goal_tolerance: termination radius (per coordinate)
    :param normalize_actions: ``True`` (default): actions in ``[-1, 1]^2``, scaled by 0.1; ``False``: raw displacements
    """

    #: ``set_task`` takes effect at once (the auto-reset start does not depend on the goal), so a TaskVecEnv that
    #: resamples tasks at episode ends needs no extra reset.
    applies_tasks_immediately = True

    def __init__(
        self,
        n_envs: int = 1,
        max_episode_steps: int = 100,
        reward: RewardType = "distance",
        goal_tolerance: float = 0.01,
        normalize_actions: bool = True,
    ) -> None:
        check_count("n_envs", n_envs)
        _check_options(max_episode_steps, goal_tolerance)
        observation_space, action_space, self.action_scale = _navigation_spaces(normalize_actions)
        self.render_mode = None
        super().__init__(n_envs, observation_space, action_space)
        self.max_episode_steps = max_episode_steps
        self.reward_type = _check_reward(reward)
        self.goal_tolerance = goal_tolerance
        self.task_distribution = navigation_task_distribution()
        default_task = self.task_distribution.sample(1, "train", seed=0)[0]
        self._tasks: list[GoalTask] = [default_task] * n_envs
        self._goals = np.tile(np.asarray(default_task.goal), (n_envs, 1))
        self._positions = np.zeros((n_envs, 2))
        self._t = np.zeros(n_envs, dtype=np.int64)
        self._actions = np.zeros((n_envs, 2))

    # MetaEnv methods, per sub-env
    def sample_tasks(self, n: int, split: str = "train", seed: int | None = None, replace: bool | None = None) -> list[Any]:
        return self.task_distribution.sample(n, split, seed=seed, replace=replace)

    def set_task(self, task: GoalTask, index: int) -> None:
        self.task_distribution.check_task(task)
        self._goals[index] = _check_goal(task)
        self._tasks[index] = task

    def get_task(self, index: int) -> GoalTask:
        return self._tasks[index]

    # VecEnv interface
    def reset(self) -> np.ndarray:
        self._positions[:] = 0.0
        self._t[:] = 0
        self._reset_seeds()
        self._reset_options()
        return self._positions.astype(np.float32)

    def step_async(self, actions: np.ndarray) -> None:
        actions = self.action_scale * np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 2)
        self._actions = np.clip(actions, -MAX_STEP, MAX_STEP)

    def step_wait(self) -> VecEnvStepReturn:
        positions = self._positions
        positions += self._actions
        self._t += 1
        delta = positions - self._goals
        squared = np.einsum("ij,ij->i", delta, delta)
        rewards = -squared if self.reward_type == "squared_distance" else -np.sqrt(squared)
        terminated = (np.abs(delta) < self.goal_tolerance).all(axis=1)
        dones = terminated | (self._t >= self.max_episode_steps)
        observations = positions.astype(np.float32)
        # One dict per sub-env is the VecEnv contract; they stay empty but for the (rarer) ends of episodes.
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            for i in np.flatnonzero(dones):
                success = bool(terminated[i])
                infos[i] = {"success": float(success), "terminal_observation": observations[i].copy()}
                infos[i]["TimeLimit.truncated"] = not success
            positions[dones] = 0.0
            self._t[dones] = 0
            observations[dones] = 0.0
        return observations, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        pass

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        method = getattr(self, method_name)
        if method_name in ("set_task", "get_task"):
            return [method(*method_args, index=i, **method_kwargs) for i in self._indices(indices)]
        return [method(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]

    @property
    def positions(self) -> np.ndarray:
        """Current positions of all sub-envs, shape ``(n_envs, 2)`` (read-only copy)."""
        return self._positions.copy()


Navigation2D.native_vec_env = Navigation2DVecEnv


def plot_navigation_trajectories(
    model: Any,
    tasks: Sequence[Any],
    path: str,
    adapt_steps: Sequence[int] = (1, 2),
    episodes: int = 20,
    env: Any = None,
) -> str:
    """Draw, for each goal, the deterministic path of the meta-policy and of the policies adapted to it.

    :param model: a meta-trained MetaTRPO / MetaPPO model
    :param tasks: the goals (one panel each)
    :param path: the PNG to write
    :param adapt_steps: draw the path after each of these numbers of inner steps
    :param episodes: episodes per inner step
    :param env: the Navigation2D task distribution to adapt on (default: the model's env)
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def trajectory(policy: Any, task: Any) -> np.ndarray:
        env = Navigation2D()
        env.set_task(task)
        obs, _ = env.reset()
        points = [obs]
        for _ in range(env.max_episode_steps):
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, terminated, truncated, _ = env.step(action)
            points.append(obs)
            if terminated or truncated:
                break
        return np.array(points)

    colors = ["tab:blue", "tab:green", "tab:purple", "tab:orange"]
    figure, axes = plt.subplots(1, len(tasks), figsize=(3.2 * len(tasks), 3.4), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        before = trajectory(model, task)
        ax.plot(before[:, 0], before[:, 1], "-", color="tab:gray", label="before adaptation")
        for i, n_steps in enumerate(adapt_steps):
            after = trajectory(model.adapt(env, task=task, n_steps=n_steps, episodes=episodes), task)
            label = f"after {n_steps} step{'s' if n_steps > 1 else ''}"
            ax.plot(after[:, 0], after[:, 1], "-", color=colors[i % len(colors)], label=label)
        ax.plot(*task.goal, "*", color="tab:red", markersize=14, label="goal")
        ax.plot(0, 0, "o", color="black", markersize=4)
        ax.set_xlim(-0.6, 0.6)
        ax.set_ylim(-0.6, 0.6)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    figure.suptitle(f"{type(model).__name__} on 2D navigation: deterministic paths to held-out goals")
    figure.tight_layout(rect=(0, 0.07, 1, 1))
    save_figure(figure, path, dpi=110)
    plt.close(figure)
    return path
