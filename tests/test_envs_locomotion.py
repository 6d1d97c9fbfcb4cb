"""Tests of the MuJoCo locomotion and goal-reaching task families (sb3_meta.envs.locomotion, sb3_meta.envs.goal_reaching)."""

from __future__ import annotations

import functools
import importlib.util
import pickle
import sys
import warnings
from collections.abc import Callable
from typing import Any

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from sb3_meta.common.tasks import (
    ContinuousTaskDistribution,
    DirectionTask,
    DynamicsTask,
    FiniteTaskDistribution,
    GoalTask,
    MetaEnv,
    VelocityTask,
    is_meta_env,
)
from sb3_meta.envs import goal_reaching, locomotion, task_families
from sb3_meta.envs.goal_reaching import FetchReachGoal, PointMazeGoal, ReacherGoal
from sb3_meta.envs.locomotion import AntDir, AntGoal, HalfCheetahDir, HalfCheetahVel, HopperParams, WalkerParams

ALL_FAMILIES = [
    HalfCheetahDir,
    HalfCheetahVel,
    AntDir,
    AntGoal,
    HopperParams,
    WalkerParams,
    ReacherGoal,
    PointMazeGoal,
    FetchReachGoal,
]
CONTINUOUS = [HalfCheetahVel, AntGoal, HopperParams, WalkerParams, ReacherGoal, FetchReachGoal]
DYNAMICS = [HopperParams, WalkerParams]
ROBOTICS = [PointMazeGoal, FetchReachGoal]

#: A task of another family, for each family.
FOREIGN_TASK: dict[type, Any] = {
    HalfCheetahDir: VelocityTask(1.0),
    HalfCheetahVel: DirectionTask(1),
    AntDir: GoalTask((1.0, 1.0)),
    AntGoal: DirectionTask(-1),
    HopperParams: GoalTask((0.0, 0.0)),
    WalkerParams: VelocityTask(2.0),
    ReacherGoal: DirectionTask(1),
    PointMazeGoal: VelocityTask(0.5),
    FetchReachGoal: DirectionTask(-1),
}


def ids(cls: type) -> str:
    return cls.__name__


@pytest.fixture(autouse=True)
def _quiet() -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def two_tasks(env: Any) -> tuple[Any, Any]:
    """Two different tasks of ``env``'s family."""
    if isinstance(env, (HalfCheetahDir, AntDir)):
        return DirectionTask(1), DirectionTask(-1)
    first, second = env.sample_tasks(2, "train", seed=1, replace=False)
    return first, second


def rollout(env: gym.Env, n_steps: int, seed: int = 0) -> tuple[float, np.ndarray, list[np.ndarray]]:
    """Return, first observation and observations of a fixed random action sequence from ``reset(seed=seed)``."""
    obs, _ = env.reset(seed=seed)
    actions = np.random.default_rng(123).uniform(
        env.action_space.low, env.action_space.high, (n_steps, *env.action_space.shape)
    )
    total, observations = 0.0, []
    for action in actions:
        obs_t, reward, terminated, truncated, _ = env.step(action.astype(env.action_space.dtype))
        total += float(reward)
        observations.append(obs_t)
        if terminated or truncated:
            break
    return total, obs, observations


# --------------------------------------------------------------------------------------------------------------------
# API conformance
# --------------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", ALL_FAMILIES, ids=ids)
def test_env_checkers(cls: type) -> None:
    env = cls()
    assert is_meta_env(env)
    env.set_task(env.sample_tasks(1, "test", seed=3)[0])
    gym_check_env(env, skip_render_check=True)
    if cls not in ROBOTICS:
        # SB3's checker treats any env whose ``unwrapped`` has ``compute_reward`` as a goal env with Dict observations,
        # which the robotics families flatten on purpose: it does not apply to them.
        sb3_check_env(env, warn=True, skip_render_check=True)


@pytest.mark.parametrize("cls", ALL_FAMILIES, ids=ids)
def test_fresh_env_resets_without_set_task(cls: type) -> None:
    env = cls()
    task = env.get_task()
    assert task is not None
    assert env.task_distribution.check_task(task) is None
    obs, _ = env.reset()
    assert env.observation_space.contains(obs)
    obs, reward, *_ = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
    assert np.isfinite(reward)
    if isinstance(env.task_distribution, FiniteTaskDistribution):
        assert task in env.task_distribution.split("train")


# --------------------------------------------------------------------------------------------------------------------
# Task distributions
# --------------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", ALL_FAMILIES, ids=ids)
def test_sampling_is_seeded(cls: type) -> None:
    env = cls()
    for split in ("train", "test"):
        assert env.sample_tasks(5, split, seed=7) == env.sample_tasks(5, split, seed=7)
    if cls in CONTINUOUS:
        assert isinstance(env.task_distribution, ContinuousTaskDistribution)
        assert env.sample_tasks(5, "train", seed=7) != env.sample_tasks(5, "test", seed=7)
        assert env.sample_tasks(5, "train", seed=7) != env.sample_tasks(5, "train", seed=8)
    # a second env of the family samples the same tasks
    assert cls().sample_tasks(3, "train", seed=11) == env.sample_tasks(3, "train", seed=11)


def test_direction_families_have_plus_and_minus_one() -> None:
    for cls in (HalfCheetahDir, AntDir):
        distribution = cls().task_distribution
        assert distribution.split("train") == distribution.split("test") == [DirectionTask(1), DirectionTask(-1)]


def test_task_ranges() -> None:
    velocities = [t.velocity for t in HalfCheetahVel().sample_tasks(300, seed=0)]
    assert 0.0 <= min(velocities) < 0.2 and 2.8 < max(velocities) <= 3.0
    assert max(t.velocity for t in HalfCheetahVel(velocity_range=(0.0, 2.0)).sample_tasks(100, seed=0)) <= 2.0
    ant_goals = np.array([t.goal for t in AntGoal().sample_tasks(2000, seed=0)])
    radii = np.linalg.norm(ant_goals, axis=1)
    assert radii.max() < 3.0 and radii.max() > 2.9
    assert abs(np.mean(radii < 1.5) - 0.25) < 0.05  # uniform in the disc, not in the radius
    reacher_goals = np.array([t.goal for t in ReacherGoal().sample_tasks(500, seed=0)])
    assert np.linalg.norm(reacher_goals, axis=1).max() < 0.2
    fetch = FetchReachGoal()
    fetch_goals = np.array([t.goal for t in fetch.sample_tasks(500, seed=0)])
    center = fetch.initial_gripper_xpos
    assert np.all(np.abs(fetch_goals - center) <= 0.15 + 1e-12)
    assert np.all(np.abs(fetch_goals - center).max(axis=0) > 0.14)


@pytest.mark.parametrize("cls", DYNAMICS, ids=ids)
def test_dynamics_tasks_follow_rand_param_envs(cls: type) -> None:
    env = cls()
    model = env.model
    task = env.sample_tasks(1, seed=0)[0]
    assert len(task.body_mass) == model.nbody and len(task.body_inertia) == 3 * model.nbody
    assert len(task.geom_friction) == 3 * model.ngeom and len(task.dof_damping) == model.nv
    tasks = env.sample_tasks(50, seed=0)
    mass = np.concatenate([t.body_mass for t in tasks])
    damping = np.concatenate([t.dof_damping for t in tasks])
    assert 1.5**-3 <= mass.min() < 1.5**-2.5 and 1.5**2.5 < mass.max() <= 1.5**3
    assert damping.min() >= 1.3**-3 and damping.max() <= 1.3**3
    only_mass = cls(rand_params=("body_mass",)).sample_tasks(1, seed=0)[0]
    assert only_mass.body_inertia == only_mass.geom_friction == only_mass.dof_damping == ()
    with pytest.raises(ValueError, match="rand_params"):
        cls(rand_params=("gravity",))


@pytest.mark.parametrize("cls", CONTINUOUS, ids=ids)
def test_fixed_task_sets(cls: type) -> None:
    env = cls(n_train_tasks=4, n_test_tasks=2, task_seed=5)
    distribution = env.task_distribution
    assert isinstance(distribution, FiniteTaskDistribution)
    assert len(distribution.split("train")) == 4 and len(distribution.split("test")) == 2
    assert env.get_task() in distribution.split("train")
    assert cls(n_train_tasks=4, n_test_tasks=2, task_seed=5).task_distribution.tasks == distribution.tasks
    with pytest.raises(ValueError, match="n_train_tasks and n_test_tasks"):
        cls(n_train_tasks=4)


# --------------------------------------------------------------------------------------------------------------------
# Tasks change the MDP, take effect at reset, are rejected across families
# --------------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", ALL_FAMILIES, ids=ids)
def test_set_task_changes_the_mdp_but_not_the_observation(cls: type) -> None:
    env = cls()
    first, second = two_tasks(env)
    env.set_task(first)
    return_first, obs_first, _ = rollout(env, 15)
    env.set_task(second)
    assert env.get_task() == second
    return_second, obs_second, _ = rollout(env, 15)
    assert return_first != pytest.approx(return_second, rel=1e-6, abs=1e-9)
    np.testing.assert_array_equal(obs_first, obs_second)  # the task is hidden from the observation
    env.set_task(first)
    assert rollout(env, 15)[0] == pytest.approx(return_first, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize(
    "cls", [HalfCheetahDir, HalfCheetahVel, AntDir, AntGoal, ReacherGoal, PointMazeGoal, FetchReachGoal], ids=ids
)
def test_set_task_takes_effect_at_reset(cls: type) -> None:
    env = cls()
    first, second = two_tasks(env)
    env.set_task(first)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    reference = cls()
    reference.set_task(first)
    reference.reset(seed=0)
    env.set_task(second)  # mid-episode: the running episode keeps the first task
    assert env.step(action)[1] == pytest.approx(reference.step(action)[1])
    env.reset(seed=0)
    reference.set_task(second)
    reference.reset(seed=0)
    assert env.step(action)[1] == pytest.approx(reference.step(action)[1])


@pytest.mark.parametrize("cls", DYNAMICS, ids=ids)
def test_dynamics_are_written_into_the_model_and_restored_exactly(cls: type) -> None:
    env = cls()
    model = env.model
    names = ("body_mass", "body_inertia", "geom_friction", "dof_damping")
    identity = DynamicsTask(np.ones(model.nbody), np.ones(3 * model.nbody), np.ones(3 * model.ngeom), np.ones(model.nv))
    env.set_task(identity)
    original = {name: getattr(model, name).copy() for name in names}
    first, second = env.sample_tasks(2, seed=0)
    env.set_task(first)  # applied at once
    after_first = {name: getattr(model, name).copy() for name in names}
    np.testing.assert_array_equal(after_first["body_mass"], original["body_mass"] * np.array(first.body_mass))
    np.testing.assert_array_equal(
        after_first["body_inertia"], original["body_inertia"] * np.array(first.body_inertia).reshape(-1, 3)
    )
    np.testing.assert_array_equal(after_first["dof_damping"], original["dof_damping"] * np.array(first.dof_damping))
    for _ in range(3):  # no compounding
        env.set_task(second)
        assert not np.array_equal(model.body_mass, after_first["body_mass"])
        env.set_task(first)
        for name in names:
            np.testing.assert_array_equal(getattr(model, name), after_first[name])
    env.reset(seed=0)
    for name in names:  # reset does not touch the dynamics
        np.testing.assert_array_equal(getattr(model, name), after_first[name])
    env.set_task(identity)
    for name in names:
        np.testing.assert_array_equal(getattr(model, name), original[name])
    # one multiplier per body for the inertia and per geom for the friction is accepted too
    per_body = DynamicsTask(np.ones(model.nbody), 2 * np.ones(model.nbody), 3 * np.ones(model.ngeom), ())
    env.set_task(per_body)
    np.testing.assert_array_equal(model.body_inertia, 2 * original["body_inertia"])
    np.testing.assert_array_equal(model.geom_friction, 3 * original["geom_friction"])
    np.testing.assert_array_equal(model.dof_damping, original["dof_damping"])


@pytest.mark.parametrize("cls", ALL_FAMILIES, ids=ids)
def test_task_of_another_family_is_rejected(cls: type) -> None:
    env = cls()
    before = env.get_task()
    with pytest.raises(TypeError, match="not a task of this family"):
        env.set_task(FOREIGN_TASK[cls])
    assert env.get_task() == before


def test_mismatched_tasks_of_the_right_type_are_rejected() -> None:
    hopper, walker = HopperParams(), WalkerParams()
    before = walker.get_task()
    with pytest.raises(ValueError, match="entries"):
        walker.set_task(hopper.sample_tasks(1)[0])
    assert walker.get_task() == before
    for env, goal in ((AntGoal(), (1.0, 2.0, 3.0)), (ReacherGoal(), (0.1,)), (FetchReachGoal(), (1.0, 1.0))):
        with pytest.raises(ValueError, match="goal"):
            env.set_task(GoalTask(goal))
    with pytest.raises(ValueError, match="free cell"):
        PointMazeGoal().set_task(GoalTask((0.0, 0.0)))  # the wall in the middle of the U


# --------------------------------------------------------------------------------------------------------------------
# Rewards and observations
# --------------------------------------------------------------------------------------------------------------------


def test_half_cheetah_rewards() -> None:
    action = np.full(6, 0.5, dtype=np.float32)
    ctrl = 0.05 * float(np.sum(action**2))
    env = HalfCheetahDir()
    for direction in (1, -1):
        env.set_task(DirectionTask(direction))
        env.reset(seed=0)
        _, reward, _, _, info = env.step(action)
        assert info["direction"] == direction
        assert reward == pytest.approx(direction * info["forward_velocity"] - ctrl)
    env = HalfCheetahVel()
    env.set_task(VelocityTask(2.0))
    env.reset(seed=0)
    _, reward, _, _, info = env.step(action)
    assert info["target_velocity"] == 2.0
    assert reward == pytest.approx(-abs(info["forward_velocity"] - 2.0) - ctrl)


def test_ant_rewards_and_observation() -> None:
    action = np.full(8, 0.3, dtype=np.float32)
    env = AntDir()
    env.set_task(DirectionTask(-1))
    env.reset(seed=0)
    _, reward, _, _, info = env.step(action)
    assert info["reward_forward"] == pytest.approx(-info["forward_velocity"])
    assert reward == pytest.approx(-info["forward_velocity"] + 1.0 - 0.5 * np.sum(action**2) + info["reward_contact"])
    env = AntGoal()
    env.set_task(GoalTask((2.0, -1.0)))
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs[:2], env.data.qpos[:2])  # the torso x, y are observed
    obs, reward, terminated, _, info = env.step(action)
    l1 = abs(obs[0] - 2.0) + abs(obs[1] + 1.0)
    assert info["goal_distance"] == pytest.approx(l1)
    assert reward == pytest.approx(-l1 - 0.1 * np.sum(action**2) + info["reward_contact"])
    assert not terminated
    env = AntGoal(distance="l2")
    env.set_task(GoalTask((2.0, -1.0)))
    env.reset(seed=0)
    obs, _, _, _, info = env.step(action)
    assert info["goal_distance"] == pytest.approx(np.hypot(obs[0] - 2.0, obs[1] + 1.0))


def test_reacher_observation_and_reward() -> None:
    env = ReacherGoal()
    env.set_task(GoalTask((0.1, -0.05)))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (8,)
    np.testing.assert_allclose(env.data.qpos[-2:], (0.1, -0.05))  # the target sits at the task's goal
    np.testing.assert_allclose(env.get_body_com("target")[:2], (0.1, -0.05))
    np.testing.assert_allclose(obs[6:8], env.get_body_com("fingertip")[:2])
    action = np.array([0.2, -0.1], dtype=np.float32)
    obs, reward, _, _, info = env.step(action)
    distance = np.linalg.norm(env.get_body_com("fingertip") - env.get_body_com("target"))
    assert info["goal_distance"] == pytest.approx(distance)
    assert reward == pytest.approx(-distance - np.sum(action**2))


def test_point_maze_tasks_are_cells() -> None:
    env = PointMazeGoal()
    assert env.reset_cell == (1, 1)
    train, test = env.task_distribution.split("train"), env.task_distribution.split("test")
    cells = [env.task_cell(t) for t in train + test]
    assert sorted(cells) == [(1, 2), (1, 3), (2, 3), (3, 1), (3, 2), (3, 3)]
    assert not set(train) & set(test)
    assert [env.task_cell(t) for t in test] == [(2, 3), (3, 3)]
    for task in test:
        env.set_task(task)
        obs, info = env.reset(seed=1)
        assert obs.shape == (6,)
        np.testing.assert_array_equal(env.unwrapped.goal, task.goal)  # no goal noise
        assert np.all(np.abs(obs[:2] - env.unwrapped.maze.cell_rowcol_to_xy(np.array(env.reset_cell))) <= 0.25)
        np.testing.assert_array_equal(obs[:2], obs[4:6])  # achieved goal = ball position
        assert info["goal_cell"] == env.task_cell(task)
        _, reward, _, _, info = env.step(np.zeros(2, dtype=np.float32))
        assert reward == pytest.approx(np.exp(-info["goal_distance"]))
    custom = PointMazeGoal(maze_map="Open", reset_cell=(2, 3), test_cells=[(1, 1), (3, 5)])
    assert [custom.task_cell(t) for t in custom.task_distribution.split("test")] == [(1, 1), (3, 5)]
    assert custom.cell_task((1, 2)) in custom.task_distribution.split("train")
    with pytest.raises(ValueError, match="Unknown maze"):
        PointMazeGoal(maze_map="Tiny")
    with pytest.raises(ValueError, match="not a free cell"):
        PointMazeGoal(reset_cell=(0, 0))


def test_fetch_reach_goal_is_placed() -> None:
    env = FetchReachGoal()
    task = env.sample_tasks(1, "test", seed=0)[0]
    env.set_task(task)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (13,)
    np.testing.assert_array_equal(env.unwrapped.goal, task.goal)
    np.testing.assert_array_equal(obs[:3], obs[10:13])  # achieved goal = gripper position
    obs, reward, _, _, info = env.step(np.zeros(4, dtype=np.float32))
    assert reward == pytest.approx(-np.linalg.norm(obs[10:13] - np.array(task.goal)))
    assert info["goal_distance"] == pytest.approx(-reward)
    assert "success" in info


# --------------------------------------------------------------------------------------------------------------------
# Pickling
# --------------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", ALL_FAMILIES, ids=ids)
def test_pickling(cls: type) -> None:
    env = cls()
    task = two_tasks(env)[1]
    assert pickle.loads(pickle.dumps(task)) == task
    env.set_task(task)
    expected = rollout(env, 5)[0]
    for dumps, loads in ((pickle.dumps, pickle.loads), (cloudpickle.dumps, cloudpickle.loads)):
        copy = loads(dumps(env))
        assert type(copy) is cls and copy.get_task() == task
        assert rollout(copy, 5)[0] == pytest.approx(expected, rel=1e-12, abs=1e-12)
    constructor: Callable[[], gym.Env] = cloudpickle.loads(cloudpickle.dumps(functools.partial(cls)))
    assert type(constructor()) is cls


def test_constructor_kwargs_survive_pickling() -> None:
    env = HalfCheetahDir(ctrl_cost_weight=0.3, reset_noise_scale=0.0)
    copy = pickle.loads(pickle.dumps(env))
    assert copy._ctrl_cost_weight == 0.3 and copy._reset_noise_scale == 0.0
    env = HopperParams(log_scale_limit=1.0, n_train_tasks=3, n_test_tasks=2)
    copy = pickle.loads(pickle.dumps(env))
    assert copy.task_distribution.tasks == env.task_distribution.tasks


def test_bad_task_ranges_are_refused_by_the_families() -> None:
    with pytest.raises(ValueError, match="velocity_range's high must be a finite number, got nan"):
        HalfCheetahVel(velocity_range=(0.0, float("nan")))
    with pytest.raises(ValueError, match="goal_radius must be a finite number > 0, got inf"):
        AntGoal(goal_radius=float("inf"))
    with pytest.raises(ValueError, match="log_scale_limit must be a finite number >= 0, got -1"):
        HopperParams(log_scale_limit=-1.0)
    env = WalkerParams()
    nbody = env.unwrapped.model.nbody
    with pytest.raises(ValueError, match=r"DynamicsTask.body_mass must hold finite positive numbers, got -1.0 at index 0"):
        env.set_task(DynamicsTask(-np.ones(nbody), (), (), ()))  # a negative mass never reaches the simulator


# --------------------------------------------------------------------------------------------------------------------
# Missing optional dependencies
# --------------------------------------------------------------------------------------------------------------------


def test_missing_mujoco_gives_a_clear_import_error(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in list(sys.modules):
        if name == "mujoco" or name.startswith(("mujoco.", "gymnasium.envs.mujoco")):
            monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.setitem(sys.modules, "mujoco", None)
    spec = importlib.util.spec_from_file_location("_locomotion_without_mujoco", locomotion.__file__)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # importing works
    with pytest.raises(ImportError, match=r"pip install sb3_meta\[mujoco\]"):
        module.HalfCheetahDir()


def test_missing_robotics_gives_a_clear_import_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "gymnasium_robotics", None)
    for cls in (PointMazeGoal, FetchReachGoal):
        with pytest.raises(ImportError, match=r"pip install sb3_meta\[robotics\]"):
            cls()
    with pytest.raises(ImportError, match="robotics"):
        goal_reaching.import_gymnasium_robotics()
    for name in list(sys.modules):
        if name.startswith("gymnasium_robotics."):
            monkeypatch.setitem(sys.modules, name, None)
    spec = importlib.util.spec_from_file_location("_goal_reaching_without_robotics", goal_reaching.__file__)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # importing works: the robotics parents become stand-ins
    module.ReacherGoal()
    for cls in (module.PointMazeGoal, module.FetchReachGoal):
        with pytest.raises(ImportError, match=r"pip install sb3_meta\[robotics\]"):
            cls()


@pytest.mark.parametrize(
    "env_id",
    [
        "sb3_meta/Navigation2D-v0",
        "sb3_meta/HalfCheetahDir-v0",
        "sb3_meta/HalfCheetahVel-v0",
        "sb3_meta/AntDir-v0",
        "sb3_meta/AntGoal-v0",
        "sb3_meta/HopperParams-v0",
        "sb3_meta/WalkerParams-v0",
        "sb3_meta/ReacherGoal-v0",
        "sb3_meta/PointMazeGoal-v0",
        "sb3_meta/FetchReachGoal-v0",
    ],
)
def test_every_family_acts_in_minus_one_one(env_id: str) -> None:
    # SB3 recommends normalized action spaces; MAML's navigation scales them by 0.1 itself
    space = gym.make(env_id).action_space
    assert isinstance(space, gym.spaces.Box)
    np.testing.assert_array_equal(space.low, -1.0)
    np.testing.assert_array_equal(space.high, 1.0)


#: Every registered sb3_meta id but MetaWorld's (tests/test_envs_metaworld.py checks those; building them is slow).
NON_METAWORLD_IDS = [
    env_id
    for family in task_families()
    if family.env_id.startswith("sb3_meta/") and not str(family.entry_point).startswith("sb3_meta.envs.metaworld:")
    for env_id in family.env_ids()
]


@pytest.mark.parametrize("env_id", NON_METAWORLD_IDS)
def test_gym_make_unwrapped_is_the_meta_env(env_id: str) -> None:
    # every family subclasses the env it builds on: no wrapper stands between gym.make's wrappers and the MetaEnv
    env = gym.make(env_id)
    base = env.unwrapped
    assert isinstance(base, MetaEnv) and isinstance(base, gym.Env) and not isinstance(base, gym.Wrapper)
    task = base.sample_tasks(2, "test", seed=0)[1]
    base.set_task(task)
    assert base.get_task() == task
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


def _subtree_com_velocity(model: Any, data: Any, root: int) -> np.ndarray:
    """The centre-of-mass velocity of ``root``'s subtree as rllab's mujoco_py computed it: each body's velocity at its
    centre of mass (``mj_objectVelocity``, world frame), weighted by its mass, summed over the subtree."""
    import mujoco

    momentum, mass = np.zeros(3), 0.0
    for body in range(model.nbody):
        ancestor = body
        while ancestor not in (0, root):
            ancestor = model.body_parentid[ancestor]
        if ancestor != root:
            continue
        velocity = np.zeros(6)
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, body, velocity, 0)
        momentum += model.body_mass[body] * velocity[3:]
        mass += model.body_mass[body]
    return momentum / mass


@pytest.mark.parametrize("direction", [1, -1])
def test_half_cheetah_rllab_dynamics_against_a_hand_computed_step(direction: int) -> None:
    import mujoco

    env = HalfCheetahDir(dynamics="rllab")
    env.set_task(DirectionTask(direction))
    obs, _ = env.reset(seed=3)
    assert obs.shape == (20,) and env.observation_space.shape == (20,) and env.frame_skip == 1
    assert env.dt == pytest.approx(0.01)
    # by hand: one mj_step of a copy from the same state, then mj_forward (rllab's forward_dynamics)
    model, data = env.model, mujoco.MjData(env.model)
    data.qpos[:], data.qvel[:] = env.data.qpos, env.data.qvel
    mujoco.mj_forward(model, data)
    torso = model.body("torso").id
    np.testing.assert_allclose(obs, np.concatenate([data.qpos[1:], data.qvel, data.subtree_com[torso]]))
    action = np.array([1.5, -0.3, 0.2, 0.9, -1.2, 0.4])  # out of range: clipped in the cost, clamped by MuJoCo
    data.ctrl[:] = action
    mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    velocity = _subtree_com_velocity(model, data, torso)[0]
    expected_reward = direction * velocity - 0.05 * np.sum(np.clip(action, -1, 1) ** 2)
    obs, reward, terminated, truncated, info = env.step(action)
    np.testing.assert_allclose(obs, np.concatenate([data.qpos[1:], data.qvel, data.subtree_com[torso]]), atol=1e-12)
    assert reward == pytest.approx(expected_reward, abs=1e-9)
    assert info["forward_velocity"] == pytest.approx(velocity, abs=1e-9)
    assert not terminated and not truncated


def test_half_cheetah_variants() -> None:
    # pytorch-maml-rl's cheetah: gymnasium's 5-step dynamics and reward, the torso's position appended (20-D)
    env = HalfCheetahVel(observe_torso_com=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (20,) and env.frame_skip == 5
    np.testing.assert_allclose(obs[-3:], env.data.body("torso").xpos)
    plain = HalfCheetahVel()
    plain.reset(seed=0)
    action = np.full(6, 0.5)
    assert env.step(action)[1] == pytest.approx(plain.step(action)[1])
    # the rllab reset: Gaussian noise of 0.01 on positions (gymnasium: uniform 0.1)
    positions = np.array([HalfCheetahVel(dynamics="rllab").reset(seed=s)[0][:8] for s in range(50)])
    assert 0.005 < positions.std() < 0.02
    assert pickle.loads(pickle.dumps(HalfCheetahDir(dynamics="rllab"))).observation_space.shape == (20,)
    with pytest.raises(ValueError, match="dynamics must be one of"):
        HalfCheetahDir(dynamics="mujoco-py")
    with pytest.raises(ValueError, match="frame_skip=5"):
        HalfCheetahDir(dynamics="rllab", frame_skip=5)
