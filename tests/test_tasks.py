import ast
import inspect
import pathlib
import pickle

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_meta
import sb3_meta.envs
import sb3_meta.vec_env
from sb3_meta.common.tasks import (
    ContinuousTaskDistribution,
    DirectionTask,
    DynamicsTask,
    FiniteTaskDistribution,
    GoalTask,
    VelocityTask,
    check_split,
    is_meta_env,
)
from sb3_meta.envs import constructors as legacy_constructors
from sb3_meta.envs import register_task_family
from sb3_meta.envs.navigation import Navigation2D, navigation_task_distribution
from sb3_meta.envs.registration import constructor, constructors, task_families
from sb3_meta.vec_env import make_meta_vec_env
from sb3_meta.vec_env.make import _EnvFactory


@pytest.mark.parametrize(
    "task",
    [
        GoalTask((0.1, -0.2)),
        DirectionTask(-1),
        VelocityTask(1.5),
        DynamicsTask((1.0, 2.0), (0.5,), (1.0,), (1.3, 0.7)),
    ],
)
def test_tasks_are_picklable_hashable_values(task):
    clone = pickle.loads(pickle.dumps(task))
    assert clone == task
    assert hash(clone) == hash(task)
    assert {task: 1}[clone] == 1
    assert type(task).__name__ in repr(task)


def test_goal_task_normalises_arrays():
    assert GoalTask(np.array([0.5, 0.25])) == GoalTask((0.5, 0.25))
    assert isinstance(GoalTask(np.array([0.5, 0.25])).goal[0], float)


def test_direction_must_be_signed_unit():
    with pytest.raises(ValueError, match="must be \\+1 or -1"):
        DirectionTask(0)


NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: GoalTask((NAN, 0.2)), r"GoalTask.goal must hold finite numbers, got nan at index 0 of 2"),
        (lambda: GoalTask(np.array([0.1, -INF])), r"GoalTask.goal must hold finite numbers, got -inf at index 1 of 2"),
        (lambda: GoalTask(()), r"GoalTask.goal must have at least one coordinate, got \(\)"),
        (lambda: GoalTask(("north", 1.0)), r"GoalTask.goal must be a sequence of finite numbers, got \('north', 1.0\)"),
        (lambda: VelocityTask(NAN), r"VelocityTask.velocity must be a finite number, got nan"),
        (lambda: VelocityTask(INF), r"VelocityTask.velocity must be a finite number, got inf"),
        (lambda: VelocityTask("fast"), r"VelocityTask.velocity must be a finite number, got 'fast'"),
        (lambda: DirectionTask(True), r"DirectionTask.direction must be \+1 or -1, got True"),
        (lambda: DirectionTask(NAN), r"DirectionTask.direction must be \+1 or -1, got nan"),
        (
            lambda: DynamicsTask((1.0, -0.5), (), (), ()),
            r"DynamicsTask.body_mass must hold finite positive .* -0.5 at index 1",
        ),
        (lambda: DynamicsTask((), (0.0,), (), ()), r"DynamicsTask.body_inertia must hold finite positive .* 0.0 at index 0"),
        (lambda: DynamicsTask((), (), (1.0, NAN), ()), r"DynamicsTask.geom_friction must hold finite positive .* nan at"),
        (lambda: DynamicsTask((), (), (), (INF,)), r"DynamicsTask.dof_damping must hold finite positive .* inf at index 0"),
    ],
)
def test_bad_task_values_are_refused_at_creation(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_metaworld_task_labels_are_checked():
    from sb3_meta.envs.metaworld_tasks import MetaWorldTask

    assert MetaWorldTask("push-v3", b"", "test", np.int64(3)).index == 3
    for kwargs, message in [
        ({"env_name": ""}, "MetaWorldTask.env_name must name a MetaWorld task class"),
        ({"split": "val"}, "MetaWorldTask.split must be 'train', 'test' or '' .*, got 'val'"),
        ({"index": -2}, r"MetaWorldTask.index must be an integer >= 0, or -1 \(unknown\), got -2"),
        ({"index": 1.5}, "MetaWorldTask.index must be an integer .* got 1.5"),
    ]:
        with pytest.raises(ValueError, match=message):
            MetaWorldTask(**{"env_name": "push-v3", "data": b"", **kwargs})


def test_task_values_are_normalised():
    assert DirectionTask(np.int64(-1)) == DirectionTask(-1) and type(DirectionTask(np.int64(-1)).direction) is int
    assert VelocityTask(np.float32(1.5)).velocity == 1.5 and type(VelocityTask(np.float32(1.5)).velocity) is float
    assert DynamicsTask(np.ones((2, 3)), (), (), ()).body_mass == (1.0,) * 6


def test_bad_sampler_ranges_are_refused():
    from sb3_meta.envs.goal_reaching import BoxGoalSampler
    from sb3_meta.envs.mujoco_base import DiscGoalSampler, DynamicsSampler, UniformVelocitySampler

    with pytest.raises(ValueError, match="velocity_range's high must be a finite number, got inf"):
        UniformVelocitySampler(0.0, INF)
    with pytest.raises(ValueError, match="velocity_range's low must be a finite number, got nan"):
        UniformVelocitySampler(NAN, 1.0)
    with pytest.raises(ValueError, match="goal_radius must be a finite number > 0, got nan"):
        DiscGoalSampler(NAN)
    with pytest.raises(ValueError, match="goal_radius must be a finite number > 0, got -1"):
        DiscGoalSampler(-1.0)
    with pytest.raises(ValueError, match="the goal disc's center must hold finite numbers, got nan"):
        DiscGoalSampler(1.0, center=(NAN, 0.0))
    with pytest.raises(ValueError, match="log_scale_limit must be a finite number >= 0, got inf"):
        DynamicsSampler({"body_mass": 2}, INF, ["body_mass"])
    with pytest.raises(ValueError, match="the goal box's low corner must hold finite numbers, got nan at index 1"):
        BoxGoalSampler((0.0, NAN), (1.0, 1.0))
    with pytest.raises(ValueError, match="The goal box needs low <= high"):
        BoxGoalSampler((0.0, 2.0), (1.0, 1.0))
    assert all(np.isfinite(task.goal).all() for task in map(BoxGoalSampler((0, 0), (1, 2)), [np.random.default_rng(0)] * 3))


def test_unknown_split():
    with pytest.raises(ValueError, match="accepted splits are 'train', 'test'"):
        check_split("validation")


def test_continuous_distribution_is_seeded_and_splits_differ():
    distribution = navigation_task_distribution()
    assert distribution.sample(5, "train", seed=3) == distribution.sample(5, "train", seed=3)
    assert distribution.sample(5, "train", seed=3) != distribution.sample(5, "train", seed=4)
    assert set(distribution.sample(5, "train", seed=3)).isdisjoint(distribution.sample(5, "test", seed=3))
    goals = np.array([t.goal for t in distribution.sample(500, seed=0)])
    assert goals.min() >= -0.5 and goals.max() <= 0.5
    assert abs(goals.mean()) < 0.05


@pytest.mark.parametrize("n", [0, -1, 1.5, True])
def test_bad_number_of_tasks(n):
    with pytest.raises(ValueError, match="positive integer"):
        navigation_task_distribution().sample(n)


def test_finite_distribution_without_replacement():
    distribution = FiniteTaskDistribution([DirectionTask(1), DirectionTask(-1)], [], DirectionTask)
    assert sorted(t.direction for t in distribution.sample(2, seed=0)) == [-1, 1]
    assert len(distribution.sample(5, seed=0)) == 5  # falls back to replacement
    with pytest.raises(ValueError, match="without replacement"):
        distribution.sample(3, replace=False)
    with pytest.raises(ValueError, match="'test' split of this task family has no tasks"):
        distribution.sample(1, "test")


def test_to_finite_fixes_a_task_set():
    finite = ContinuousTaskDistribution(lambda rng: VelocityTask(rng.uniform(0, 3)), VelocityTask).to_finite(10, 4, seed=1)
    assert len(finite.split("train")) == 10 and len(finite.split("test")) == 4
    assert set(finite.sample(20, seed=0)) <= set(finite.split("train"))


def test_wrong_family_is_rejected():
    env = Navigation2D()
    with pytest.raises(TypeError, match="expected a GoalTask, got DirectionTask"):
        env.set_task(DirectionTask(1))


def test_protocol():
    assert is_meta_env(Navigation2D())
    assert not is_meta_env(object())


# --------------------------------------------------------------------------------------------------------------------
# The task-family registry and the constructors made from it
# --------------------------------------------------------------------------------------------------------------------


def test_every_registered_family_has_an_exported_documented_constructor():
    made = constructors()
    assert set(made) == {family.constructor_name for family in task_families()}
    assert {"Navigation2DEnv", "HalfCheetahDirEnv", "PointMazeGoalEnv", "ML1Env", "MT1Env", "ML10Env"} <= set(made)
    for family in task_families():
        if not family.env_id.startswith("sb3_meta/"):
            continue  # a family another test registered
        name = family.constructor_name
        assert name in sb3_meta.__all__ and name in sb3_meta.envs.__all__ and name in dir(sb3_meta)
        assert getattr(sb3_meta, name) is getattr(sb3_meta.envs, name) is getattr(legacy_constructors, name) is made[name]
        assert all(env_id in gym.registry for env_id in family.env_ids())
        documented = family.env_id.replace("{task_name}", "<task_name>")
        assert made[name].__name__ == name and documented in made[name].__doc__
        parameters = list(inspect.signature(made[name]).parameters.values())
        names = [p.name for p in parameters]
        assert names == (["task_name"] if family.task_names else []) + ["split", "n_envs", "seed", "vec_env_cls", "kwargs"]
        defaults = [p.default for p in parameters if p.name in ("split", "n_envs", "seed", "vec_env_cls")]
        assert defaults == ["train", None, None, None]  # n_envs: 1, or a meta-batch for a natively vectorized family
        assert pickle.loads(pickle.dumps(made[name])) is made[name]
    # ML1Env and MT1Env are one implementation
    assert sb3_meta.ML1Env.__code__ is sb3_meta.MT1Env.__code__
    with pytest.raises(AttributeError, match="no attribute 'NoSuchEnv'"):
        sb3_meta.NoSuchEnv  # noqa: B018


def test_register_task_family_names_and_bad_input():
    made = register_task_family("test_registry/Point-v3", Navigation2D, max_episode_steps=7)
    assert made.__name__ == "PointEnv" and constructor("PointEnv") is made
    assert not hasattr(sb3_meta, "PointEnv") and "PointEnv" not in sb3_meta.envs.__all__  # sb3_meta exports its own
    assert gym.spec("test_registry/Point-v3").entry_point is Navigation2D
    env = made(n_envs=2, seed=0, vec_env_cls=None)
    assert env.num_envs == 2  # Navigation2D's native VecEnv, found through the class
    entry_point = "sb3_meta.envs.navigation:Navigation2D"
    named = register_task_family("test_registry/Named-{task_name}", entry_point, task_names=("a", "b"), task_label="toy task")
    assert named.__name__ == "NamedEnv"
    with pytest.raises(ValueError, match="Unknown toy task 'c': accepted names are a, b"):
        named("c")
    with pytest.raises(ValueError, match="task_names"):
        register_task_family("test_registry/Broken-{task_name}", Navigation2D)
    with pytest.raises(ValueError, match="taken by 'test_registry/Point-v3'"):
        register_task_family("test_registry_other/Point-v0", Navigation2D)
    with pytest.raises(ValueError, match="valid constructor name"):
        register_task_family("test_registry/my-point-v0", Navigation2D)
    with pytest.raises(KeyError, match="known ones are"):
        constructor("NoSuchEnv")


def test_sub_envs_are_made_from_the_spec_without_the_registry():
    register_task_family("test_registry/Unregistered-v0", "sb3_meta.envs.navigation:Navigation2D")
    env = make_meta_vec_env("test_registry/Unregistered-v0", n_envs=1, vec_env_cls=DummyVecEnv)
    assert isinstance(env.venv, DummyVecEnv) and isinstance(env.venv.envs[0].unwrapped, Navigation2D)
    blob = pickle.dumps(_EnvFactory(gym.spec("test_registry/Unregistered-v0"), {"max_episode_steps": 5}))
    del gym.registry["test_registry/Unregistered-v0"]  # a bare SubprocVecEnv worker knows no sb3_meta id
    made = pickle.loads(blob)()
    assert made.unwrapped.max_episode_steps == 5 and is_meta_env(made.unwrapped)


def test_the_vec_env_layer_imports_no_task_family():
    for path in pathlib.Path(sb3_meta.vec_env.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            elif isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            else:
                continue
            assert not any(name.startswith("sb3_meta.envs") for name in names), f"{path.name} imports {names}"
