import pickle
import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_meta  # registers the ids
from sb3_meta.common.tasks import GoalTask
from sb3_meta.envs.navigation import Navigation2D, Navigation2DVecEnv


def rollout_return(env, actions, seed=0):
    env.reset(seed=seed)
    total = 0.0
    for action in actions:
        _, reward, terminated, truncated, _ = env.step(action)
        total += reward
        if terminated or truncated:
            break
    return total


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_check_env():
    env = gym.make("sb3_meta/Navigation2D-v0")
    env.unwrapped.set_task(GoalTask((0.3, -0.2)))
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(Navigation2D(), warn=False)


def test_fresh_env_resets():
    obs, _ = gym.make("sb3_meta/Navigation2D-v0").reset()
    np.testing.assert_array_equal(obs, [0.0, 0.0])


@pytest.mark.parametrize("normalize_actions", [True, False])
def test_dynamics_reward_and_termination(normalize_actions):
    # MAML's code: the policy acts in [-1, 1], the point moves by clip(0.1 a); the raw variant moves by clip(a)
    scale = 10.0 if normalize_actions else 1.0
    env = Navigation2D(normalize_actions=normalize_actions)
    assert env.action_space.high[0] == pytest.approx(0.1 * scale)
    env.set_task(GoalTask((0.25, 0.0)))
    env.reset()
    obs, reward, terminated, _truncated, info = env.step(np.array([0.5, 0.0]) * scale)  # clipped to 0.1
    np.testing.assert_allclose(obs, [0.1, 0.0])
    assert reward == pytest.approx(-0.15)
    env.step(np.array([0.1, 0.0]) * scale)
    _, reward, terminated, _, info = env.step(np.array([0.05, 0.0]) * scale)
    assert terminated and info["success"] == 1.0 and reward == pytest.approx(0.0, abs=1e-6)
    squared = Navigation2D(reward="squared_distance", normalize_actions=normalize_actions)
    squared.set_task(GoalTask((0.25, 0.0)))
    squared.reset()
    assert squared.step(np.array([0.1, 0.0]) * scale)[1] == pytest.approx(-(0.15**2))
    with pytest.raises(ValueError, match="accepted values"):
        Navigation2D(reward="manhattan")


def test_horizon():
    env = Navigation2D(max_episode_steps=7)
    env.reset()
    for _t in range(7):
        _, _, terminated, truncated, _ = env.step(np.zeros(2))
    assert truncated and not terminated


def test_set_task_changes_mdp():
    env = Navigation2D()
    actions = [np.array([1.0, 1.0])] * 10
    env.set_task(GoalTask((0.4, 0.4)))
    near = rollout_return(env, actions)
    env.set_task(GoalTask((-0.4, -0.4)))
    far = rollout_return(env, actions)
    assert near > far + 5


def test_pickle_env():
    env = Navigation2D()
    env.set_task(GoalTask((0.1, 0.2)))
    assert pickle.loads(pickle.dumps(env)).get_task() == GoalTask((0.1, 0.2))


@pytest.mark.parametrize("normalize_actions", [True, False])
def test_native_vec_env_matches_dummy_vec_env(normalize_actions):
    n_envs = 5
    tasks = Navigation2D().sample_tasks(n_envs, seed=1)
    native = Navigation2DVecEnv(n_envs, normalize_actions=normalize_actions)
    dummy = DummyVecEnv([lambda: Navigation2D(normalize_actions=normalize_actions) for _ in range(n_envs)])
    assert native.action_space == dummy.action_space
    for i, task in enumerate(tasks):
        native.env_method("set_task", task, indices=i)
        dummy.env_method("set_task", task, indices=i)
    assert native.env_method("get_task") == tasks
    np.testing.assert_allclose(native.reset(), dummy.reset())
    rng = np.random.default_rng(0)
    for _ in range(250):
        actions = (rng.uniform(-1.5, 1.5, size=(n_envs, 2)) * (1.0 if normalize_actions else 0.1)).astype(np.float32)
        obs_n, rew_n, done_n, info_n = native.step(actions)
        obs_d, rew_d, done_d, info_d = dummy.step(actions)
        np.testing.assert_allclose(obs_n, obs_d, atol=1e-6)
        np.testing.assert_allclose(rew_n, rew_d, atol=1e-5)
        np.testing.assert_array_equal(done_n, done_d)
        for a, b in zip(info_n, info_d):
            assert a.get("success", 0.0) == b["success"]
            if "terminal_observation" in b:
                np.testing.assert_allclose(a["terminal_observation"], b["terminal_observation"], atol=1e-6)
                assert a["TimeLimit.truncated"] == b["TimeLimit.truncated"]


def test_native_vec_env_is_much_faster():
    n_envs, n_steps = 20, 200
    actions = np.zeros((n_envs, 2), dtype=np.float32)

    def steps_per_second(venv):
        venv.reset()
        start = time.perf_counter()
        for _ in range(n_steps):
            venv.step(actions)
        return n_envs * n_steps / (time.perf_counter() - start)

    native = steps_per_second(Navigation2DVecEnv(n_envs))
    dummy = steps_per_second(DummyVecEnv([Navigation2D for _ in range(n_envs)]))
    assert native > 5 * dummy  # the benchmark measures ~30x; the test keeps a margin for a busy machine


def test_the_family_declares_its_native_vec_env():
    from sb3_meta.maml import MetaTRPO
    from sb3_meta.vec_env import make_meta_vec_env, native_vec_env

    assert Navigation2D.native_vec_env is Navigation2DVecEnv
    assert native_vec_env("sb3_meta/Navigation2D-v0") is Navigation2DVecEnv
    assert native_vec_env("sb3_meta/HalfCheetahDir-v0") is None and native_vec_env("sb3_meta/Nope-v0") is None
    assert isinstance(make_meta_vec_env("sb3_meta/Navigation2D-v0", n_envs=3).venv, Navigation2DVecEnv)
    assert isinstance(make_meta_vec_env("sb3_meta/Navigation2D-v0", n_envs=3, vec_env_cls=DummyVecEnv).venv, DummyVecEnv)
    # a vectorized family gets one sub-env per episode of a meta-iteration
    model = MetaTRPO(
        "MlpPolicy", "sb3_meta/Navigation2D-v0", meta_batch_size=2, episodes_per_task=3, policy_kwargs={"net_arch": [8]}
    )
    assert model.n_envs == 6


@pytest.mark.parametrize("algo", ["MetaTRPO", "MetaPPO"])
def test_a_constructors_default_width_is_widened_to_the_meta_batch(algo):
    import warnings

    cls = getattr(sb3_meta, algo)
    env = sb3_meta.Navigation2DEnv(split="test", seed=3, max_episode_steps=7)
    assert env.num_envs == 1 and env.remake is not None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # widened, so no warning
        model = cls("MlpPolicy", env, meta_batch_size=3, episodes_per_task=4, policy_kwargs={"net_arch": [8]})
    wide = model.get_env()
    assert wide.num_envs == 12 and isinstance(wide.venv, Navigation2DVecEnv)
    assert wide.split == "test" and wide.venv.max_episode_steps == 7  # same split and env arguments
    assert wide.sample_tasks(5) == sb3_meta.Navigation2DEnv(n_envs=12, split="test", seed=3).sample_tasks(5)  # same seed
    given = cls("MlpPolicy", sb3_meta.Navigation2DEnv(), meta_batch_size=3, episodes_per_task=4, n_envs=6)
    assert given.get_env().num_envs == 6  # the algorithm's n_envs sets the width


def test_a_chosen_too_narrow_width_is_kept_with_a_warning_naming_n_envs():
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_meta import MetaTRPO

    kwargs = {"meta_batch_size": 5, "episodes_per_task": 4, "policy_kwargs": {"net_arch": [8]}}
    with pytest.warns(UserWarning, match=r"has 2 sub-env\(s\) for the 5 x 4 episodes.*pass n_envs=20"):
        model = MetaTRPO("MlpPolicy", sb3_meta.Navigation2DEnv(n_envs=2), **kwargs)
    assert model.get_env().num_envs == 2
    with pytest.warns(UserWarning, match="pass n_envs=20"):  # not remade below a VecNormalize
        model = MetaTRPO("MlpPolicy", VecNormalize(sb3_meta.Navigation2DEnv()), **kwargs)
    assert isinstance(model.get_env(), VecNormalize) and model.get_env().num_envs == 1
    # a DummyVecEnv of one sub-env (ML10Env()'s default): one sub-env per task batches the policy forward
    with pytest.warns(UserWarning, match=r"DummyVecEnv.*pass n_envs=5 \(one sub-env per task\)"):
        model = MetaTRPO("MlpPolicy", sb3_meta.Navigation2DEnv(vec_env_cls=DummyVecEnv), **kwargs)
    assert model.get_env().num_envs == 1


def test_a_wide_enough_env_gets_no_warning():
    import warnings

    from sb3_meta import MetaTRPO

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        MetaTRPO("MlpPolicy", sb3_meta.Navigation2DEnv(n_envs=20), meta_batch_size=5, episodes_per_task=4)
        MetaTRPO("MlpPolicy", sb3_meta.Navigation2DEnv(n_envs=2, vec_env_cls=DummyVecEnv), meta_batch_size=5)
        MetaTRPO("MlpPolicy", "sb3_meta/Navigation2D-v0", meta_batch_size=5, episodes_per_task=4)
