"""MetaWorld benchmarks as sb3_meta meta-environments (``sb3_meta.envs.metaworld``)."""

from __future__ import annotations

import copy
import pickle
import sys

import numpy as np
import pytest

pytest.importorskip("metaworld")

import cloudpickle
import gymnasium as gym
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.vec_env import SubprocVecEnv

import sb3_meta
from sb3_meta.common.tasks import GoalTask, MetaEnv, is_meta_env
from sb3_meta.envs import metaworld as mw
from sb3_meta.envs.metaworld import (
    ML1,
    ML10,
    ML45,
    MT1,
    MT10,
    MetaWorldEnv,
    MetaWorldTask,
    get_benchmark,
    metaworld_task_name,
    metaworld_task_names,
)

# MetaWorld's goal entries are [0, 0] bounds in the ML benchmarks (goal hidden), which gymnasium warns about.
pytestmark = pytest.mark.filterwarnings("ignore:.*Box observation space maximum and minimum values are equal.*")


@pytest.fixture(scope="module")
def push() -> ML1:
    env = ML1("push-v3", seed=0)
    yield env
    env.close()


def _rollout(env: MetaWorldEnv, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    obs = [env.reset(seed=0)[0]]
    rewards = []
    for action in actions:
        o, r, *_ = env.step(action)
        obs.append(o)
        rewards.append(r)
    return np.array(obs), np.array(rewards)


# ---- checkers


def test_gymnasium_check_env(push: ML1) -> None:
    push.set_task(push.sample_tasks(1, "train", seed=3)[0])
    check_env(push, skip_render_check=True)
    assert is_meta_env(push)


def test_gym_make_unwrapped_is_the_meta_env(push: ML1) -> None:
    env = gym.make("sb3_meta/ML1-push-v3", seed=0)  # the push fixture's benchmark (cached)
    assert isinstance(env.unwrapped, MetaEnv) and isinstance(env.unwrapped, ML1)
    assert env.unwrapped.sample_tasks(3, "test", seed=1) == push.sample_tasks(3, "test", seed=1)


def test_the_constructor_seeds_the_benchmark(push: ML1) -> None:
    # MetaWorldEnv.constructor_seeds_tasks: make_meta_vec_env hands its seed to the benchmark, which draws the goals
    env = sb3_meta.ML1Env("push-v3", n_envs=1, seed=0, max_episode_steps=5)
    assert env.env_method("sample_tasks", 3, "test", seed=1)[0] == push.sample_tasks(3, "test", seed=1)
    assert sb3_meta.ML1Env.__code__ is sb3_meta.MT1Env.__code__  # one implementation for ML1 and MT1


def test_sb3_check_env(push: ML1) -> None:
    # SB3's checker takes any env whose *unwrapped* env has `compute_reward()` for a GoalEnv and then requires a
    # Dict observation space: MetaWorld's raw envs define `compute_reward`, so `check_env` fails on them although
    # they are plain Box-observation envs. MetaWorldEnv is not a gym.Wrapper (it is its own `unwrapped`) and does
    # not forward `compute_reward`, so SB3's checker applies to it as to any Box env.
    push.reset()
    raw = push.metaworld_env
    assert hasattr(raw.unwrapped, "compute_reward")
    assert push.unwrapped is push and not hasattr(push, "compute_reward")
    sb3_check_env(push, warn=False)


# ---- tasks and splits


def test_same_seed_same_tasks() -> None:
    built = get_benchmark("ML1", "push-v3", seed=0)
    assert get_benchmark("ML1", "push-v3", seed=0) is built  # cached
    rebuilt = mw._build_benchmark.__wrapped__("ML1", "push-v3", 0)  # bypass the cache: MetaWorld itself is seeded
    assert rebuilt.train_tasks == built.train_tasks and rebuilt.test_tasks == built.test_tasks
    other = get_benchmark("ML1", "push-v3", seed=1)
    assert {t.data for t in other.train_tasks}.isdisjoint(t.data for t in built.train_tasks)

    a, b = ML1("push-v3", seed=0), ML1("push-v3", seed=0)
    assert a.sample_tasks(5, "train", seed=7) == b.sample_tasks(5, "train", seed=7)
    assert a.sample_tasks(5, "test", seed=7) == b.sample_tasks(5, "test", seed=7)
    assert a.get_task() == b.get_task()  # the default task is fixed
    assert a.sample_tasks(5, seed=7) != a.sample_tasks(5, seed=8)


def test_train_and_test_tasks_differ(push: ML1) -> None:
    train, test = push.task_distribution.split("train"), push.task_distribution.split("test")
    assert len(train) == len(test) == 50
    assert set(train).isdisjoint(test)
    assert len({tuple(t.rand_vec) for t in train + test}) == 100
    assert all(t.split == "train" for t in train) and all(t.split == "test" for t in test)
    assert [t.index for t in train] == list(range(50))


def test_task_repr_pickle_and_metaworld_task(push: ML1) -> None:
    task = push.task_distribution.split("train")[7]
    assert repr(task) == "MetaWorldTask('push-v3', train #7)"
    assert metaworld_task_name(task) == task.env_name == "push-v3"
    for dumps, loads in ((pickle.dumps, pickle.loads), (cloudpickle.dumps, pickle.loads)):
        copy_ = loads(dumps(task))
        assert copy_ == task and hash(copy_) == hash(task) and repr(copy_) == repr(task)
    assert {task: 1}[copy.deepcopy(task)] == 1
    original = get_benchmark("ML1", "push-v3", seed=0).train_tasks[7]
    assert task.to_metaworld() == original
    assert MetaWorldTask.from_metaworld(original) == task  # split and index are labels, not identity
    assert task.partially_observable
    with pytest.raises(TypeError, match="bytes"):
        MetaWorldTask("push-v3", "not bytes")  # type: ignore[arg-type]


def test_set_task_changes_the_mdp(push: ML1) -> None:
    task_a, task_b = push.sample_tasks(2, "train", seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(30, 4)).astype(np.float32)
    push.set_task(task_a)
    obs_a, rewards_a = _rollout(push, actions)
    goal_a = push.metaworld_env._target_pos.copy()
    push.set_task(task_b)
    assert push.get_task() == task_b
    obs_b, rewards_b = _rollout(push, actions)
    goal_b = push.metaworld_env._target_pos.copy()
    assert not np.allclose(goal_a, goal_b)  # the hidden goal moved...
    assert np.all(obs_a[:, 36:39] == 0) and np.all(obs_b[:, 36:39] == 0)  # ...but is not observed
    assert not np.allclose(rewards_a, rewards_b)  # same actions, different rewards
    push.set_task(task_a)
    obs_a2, rewards_a2 = _rollout(push, actions)
    np.testing.assert_allclose(rewards_a2, rewards_a)  # and back: deterministic given the task
    np.testing.assert_allclose(obs_a2, obs_a)


def test_set_task_takes_effect_at_reset(push: ML1) -> None:
    task_a, task_b = push.sample_tasks(2, "train", seed=1)
    push.set_task(task_a)
    push.reset()
    goal_a = push.metaworld_env._target_pos.copy()
    push.set_task(task_b)
    push.step(push.action_space.sample())  # still the episode of task_a
    np.testing.assert_allclose(push.metaworld_env._target_pos, goal_a)
    push.reset()
    assert not np.allclose(push.metaworld_env._target_pos, goal_a)


def test_ml10_switches_class_with_fixed_spaces() -> None:
    ml10 = ML10(seed=0, max_episode_steps=20)  # builds metaworld.ML10 (~10 s): the only ML10 test
    train_classes, test_classes = ml10.class_names("train"), ml10.class_names("test")
    assert len(train_classes) == 10 and len(test_classes) == 5
    assert set(train_classes).isdisjoint(test_classes)
    assert {metaworld_task_name(t) for t in ml10.task_distribution.split("test")} == set(test_classes)
    observation_space, action_space = ml10.observation_space, ml10.action_space
    seen = set()
    for split, classes in (("train", train_classes[:2]), ("test", test_classes[:2])):
        for name in classes:
            task = next(t for t in ml10.sample_tasks(50, split, seed=0) if t.env_name == name)
            ml10.set_task(task)
            obs, _ = ml10.reset(seed=0)
            assert type(ml10.metaworld_env).__name__ not in seen
            seen.add(type(ml10.metaworld_env).__name__)
            assert ml10.metaworld_env is ml10._envs[name]
            assert obs in observation_space and np.all(obs[36:39] == 0)
            obs, _, _, _, info = ml10.step(action_space.sample())
            assert obs in observation_space and isinstance(info["is_success"], bool)
            assert ml10.observation_space is observation_space and ml10.action_space is action_space
    assert len(ml10._envs) == 4  # one MuJoCo env per class used, made lazily
    ml10.set_task(ml10.sample_tasks(1, "test", seed=0)[0])
    check_env(ml10, skip_render_check=True)
    ml10.close()


def test_foreign_task_is_rejected(push: ML1) -> None:
    before = push.get_task()
    with pytest.raises(TypeError, match="MetaWorldTask"):
        push.set_task(GoalTask((0.0, 0.0)))
    reach = get_benchmark("ML1", "reach-v3", seed=0).train_tasks[0]
    with pytest.raises(ValueError, match="accepted classes are push-v3"):
        push.set_task(MetaWorldTask.from_metaworld(reach))
    mt_push = get_benchmark("MT1", "push-v3", seed=0).train_tasks[0]
    with pytest.raises(ValueError, match="hides the goal"):
        push.set_task(MetaWorldTask.from_metaworld(mt_push))
    assert push.get_task() == before  # nothing half-applied


def test_mt10_no_test_split_goal_observed() -> None:
    env = MT10(seed=0, max_episode_steps=5)
    with pytest.raises(ValueError, match="no test tasks"):
        env.sample_tasks(1, "test")
    assert env.class_names("test") == ()
    assert len(env.class_names("train")) == 10
    # the goal is observed; its bounds differ per class, so the observation space is their union
    for task in env.sample_tasks(3, "train", seed=2):
        env.set_task(task)
        obs, _ = env.reset()
        obs, *_ = env.step(env.action_space.sample())
        assert np.any(obs[36:39] != 0) and obs in env.observation_space
    env.close()


# ---- episodes


def test_success_info_and_truncation() -> None:
    env = ML1("reach-v3", seed=0, max_episode_steps=10)
    env.reset(seed=0)
    for t in range(1, 11):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        assert isinstance(info["is_success"], bool) and isinstance(info["success"], float)
        assert info["is_success"] == (info["success"] > 0)
        assert not terminated and truncated == (t == 10)
    env.reset()  # the inner env is reset too: another episode runs
    assert not env.step(env.action_space.sample())[3]


def test_full_horizon_never_reaches_metaworld_error() -> None:
    env = ML1("reach-v3", seed=0)
    assert env.max_episode_steps == env.max_path_length == 500
    env.reset()
    zero = np.zeros(4, dtype=np.float32)
    for _ in range(499):
        assert not env.step(zero)[3]
    assert env.step(zero)[3]  # truncated at 500; MetaWorld would raise on a 501st step


@pytest.mark.filterwarnings("ignore:Constant.*may be too high:UserWarning")
def test_terminate_on_success() -> None:
    from metaworld.policies import SawyerReachV3Policy

    env = MT1("reach-v3", seed=0, terminate_on_success=True)  # MT: the goal is observed, as the policy needs
    policy = SawyerReachV3Policy()
    obs, _ = env.reset()
    for _ in range(500):
        obs, _, terminated, truncated, info = env.step(policy.get_action(obs))
        if terminated or truncated:
            break
    assert terminated and not truncated and info["is_success"]


def test_step_before_reset_and_reset_seed() -> None:
    env = ML1("reach-v3", seed=0, max_episode_steps=10)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(env.action_space.sample())
    first, _ = env.reset(seed=3)
    np.testing.assert_array_equal(env.reset(seed=3)[0], first)


@pytest.mark.parametrize("steps", [0, 501])
def test_bad_max_episode_steps(steps: int) -> None:
    with pytest.raises(ValueError, match="between 1 and 500"):
        ML1("reach-v3", seed=0, max_episode_steps=steps)


# ---- bad names


def test_unknown_benchmark_names_accepted_ones() -> None:
    with pytest.raises(ValueError, match=r"accepted benchmarks are ML1, ML10, .*ML45, MT1, MT10"):
        get_benchmark("ML100")
    with pytest.raises(ValueError, match="accepted benchmarks"):
        MetaWorldEnv("ml10")
    with pytest.raises(TypeError, match=r"metaworld\.Benchmark"):
        MetaWorldEnv(10)  # type: ignore[arg-type]


def test_unknown_task_name_names_accepted_ones() -> None:
    with pytest.raises(ValueError, match=r"did you mean 'push-v3'\?.*accepted names are .*reach-v3"):
        ML1("push-v2")
    with pytest.raises(ValueError, match="accepted names are"):
        MT1("pushh")
    with pytest.raises(ValueError, match="ML1 needs a task_name"):
        MetaWorldEnv("ML1")
    with pytest.raises(ValueError, match="only accepted by ML1 and MT1"):
        get_benchmark("ML10", task_name="push-v3")
    assert set(metaworld_task_names()) == set(sys.modules["metaworld"].ALL_V3_ENVIRONMENTS)


def test_missing_metaworld_gives_install_hint(monkeypatch: pytest.MonkeyPatch) -> None:
    assert mw.import_metaworld("metaworld.evaluation") is sys.modules["metaworld"]  # the one import helper
    monkeypatch.setitem(sys.modules, "metaworld", None)  # makes `import metaworld` fail
    with pytest.raises(ImportError, match=r"pip install sb3_meta\[metaworld\]"):
        MetaWorldEnv("ML1", "push-v3")
    with pytest.raises(ImportError, match=r"needed by MetaWorld's evaluation, could not be imported"):
        mw.import_metaworld("metaworld.evaluation", needed_by="MetaWorld's evaluation")


# ---- pickling and subprocesses


def test_env_pickles_without_its_mujoco_envs(push: ML1) -> None:
    push.set_task(push.sample_tasks(1, "test", seed=5)[0])
    obs, _ = push.reset(seed=0)
    for dumps in (pickle.dumps, cloudpickle.dumps):
        blob = dumps(push)
        assert len(blob) < 1_000_000  # a MetaWorld MuJoCo env alone pickles to ~40 MB
        clone = pickle.loads(blob)
        assert clone.get_task() == push.get_task()
        with pytest.raises(RuntimeError, match="reset"):
            clone.step(clone.action_space.sample())
        np.testing.assert_array_equal(clone.reset(seed=0)[0], obs)
        clone.close()


def test_benchmark_object_and_subprocess() -> None:
    benchmark = get_benchmark("ML1", "reach-v3", seed=0)
    # a prebuilt benchmark travels with the factory, so the subprocess does not rebuild it
    venv = SubprocVecEnv([lambda: MetaWorldEnv(benchmark, max_episode_steps=5)])
    try:
        local = MetaWorldEnv(benchmark)
        task = local.sample_tasks(1, "test", seed=0)[0]
        venv.env_method("set_task", task)
        assert venv.env_method("get_task") == [task]
        venv.reset()
        for _ in range(5):
            _, _, dones, infos = venv.step(np.zeros((1, 4), dtype=np.float32))
        assert dones[0] and infos[0]["TimeLimit.truncated"] and isinstance(infos[0]["is_success"], bool)
    finally:
        venv.close()
    with pytest.raises(ValueError, match="given by name"):
        MetaWorldEnv(benchmark, seed=0)


@pytest.mark.slow
def test_ml45() -> None:
    env = ML45(seed=0, max_episode_steps=5)
    assert len(env.class_names("train")) == 45 and len(env.class_names("test")) == 5
    for split in ("train", "test"):
        env.set_task(env.sample_tasks(1, split, seed=0)[0])
        obs, _ = env.reset()
        assert obs in env.observation_space and np.all(obs[36:39] == 0)
    env.close()


def test_spaces_must_agree_across_classes(monkeypatch: pytest.MonkeyPatch) -> None:
    from gymnasium import spaces

    tasks = [MetaWorldTask("a-v3", b""), MetaWorldTask("b-v3", b"")]
    box = spaces.Box(-1.0, 1.0, shape=(39,), dtype=np.float64)
    actions = {"a-v3": spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)}
    actions["b-v3"] = spaces.Box(-1.0, 1.0, shape=(5,), dtype=np.float32)
    monkeypatch.setattr(mw, "_class_spaces", lambda cls, task: (box, actions[cls], 500))
    with pytest.raises(ValueError, match="different action spaces: 'a-v3'"):
        mw._benchmark_spaces("Fake", {"a-v3": "a-v3", "b-v3": "b-v3"}, tasks)
    observations = {"a-v3": box, "b-v3": spaces.Box(-1.0, 1.0, shape=(40,), dtype=np.float64)}
    monkeypatch.setattr(mw, "_class_spaces", lambda cls, task: (observations[cls], actions["a-v3"], 500))
    with pytest.raises(ValueError, match="different observation spaces"):
        mw._benchmark_spaces("Fake", {"a-v3": "a-v3", "b-v3": "b-v3"}, tasks)
