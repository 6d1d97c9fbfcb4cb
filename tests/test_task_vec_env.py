import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import sb3_meta
from sb3_meta.common.tasks import DirectionTask, GoalTask
from sb3_meta.envs.navigation import Navigation2D
from sb3_meta.vec_env import TaskVecEnv, make_meta_vec_env


@pytest.mark.parametrize("vec_env_cls", [None, DummyVecEnv, SubprocVecEnv])
def test_tasks_are_routed_to_sub_envs(vec_env_cls):
    env = sb3_meta.Navigation2DEnv(n_envs=3, seed=0, vec_env_cls=vec_env_cls)
    try:
        tasks = [GoalTask((0.4, 0.0)), GoalTask((0.0, 0.4)), GoalTask((-0.4, 0.0))]
        env.set_tasks(tasks)
        assert env.get_tasks() == tasks
        assert env.venv.env_method("get_task") == tasks
        env.set_tasks(GoalTask((0.1, 0.1)), indices=[1])
        assert env.venv.env_method("get_task", indices=1) == [GoalTask((0.1, 0.1))]
        env.set_tasks(tasks)
        env.reset()
        # Move right: the first goal lies on the way, the third behind, so the returns are ordered.
        for _ in range(100):
            env.step(np.tile([1.0, 0.0], (3, 1)).astype(np.float32))
        by_task = env.episodes_by_task()
        assert set(by_task) == set(tasks)
        returns = {task: episodes[0].episode_return for task, episodes in by_task.items()}
        assert returns[tasks[0]] > returns[tasks[1]] > returns[tasks[2]]
        assert all(e.env_index == tasks.index(e.task) for e in env.episodes)
    finally:
        env.close()


def test_episode_bookkeeping_and_success():
    env = sb3_meta.Navigation2DEnv(n_envs=2, seed=0)
    env.set_tasks([GoalTask((0.2, 0.0)), GoalTask((-0.3, 0.3))])
    env.reset()
    for _ in range(3):
        env.step(np.tile([1.0, 0.0], (2, 1)).astype(np.float32))
    episodes = env.pop_episodes()
    assert len(episodes) == 1
    assert episodes[0].success and episodes[0].length == 2 and not episodes[0].truncated
    assert episodes[0].episode_return == pytest.approx(-0.1, abs=1e-6)
    assert env.pop_episodes() == []


def test_sampling_is_reproducible():
    a = sb3_meta.Navigation2DEnv(n_envs=4, seed=7)
    b = sb3_meta.Navigation2DEnv(n_envs=4, seed=7)
    assert a.get_tasks() == b.get_tasks()
    assert a.sample_tasks(3) == b.sample_tasks(3)
    assert a.sample_tasks(3) != a.sample_tasks(3)
    assert a.sample_tasks(3, seed=1) == b.sample_tasks(3, seed=1)
    test_env = sb3_meta.Navigation2DEnv(n_envs=4, seed=7, split="test")
    assert set(test_env.get_tasks()).isdisjoint(a.get_tasks())


def test_bad_input():
    with pytest.raises(TypeError, match="MetaEnv protocol"):
        TaskVecEnv(DummyVecEnv([lambda: gym.make("CartPole-v1")]))
    with pytest.raises(ValueError, match="n_envs must be a positive integer"):
        sb3_meta.Navigation2DEnv(n_envs=0)
    with pytest.raises(ValueError, match="Unknown env id 'sb3_meta/Nope-v0'"):
        make_meta_vec_env("sb3_meta/Nope-v0")
    with pytest.raises(ValueError, match="accepted splits"):
        sb3_meta.Navigation2DEnv(split="val")
    env = sb3_meta.Navigation2DEnv(n_envs=2)
    with pytest.raises(ValueError, match="one task per index"):
        env.set_tasks([GoalTask((0.0, 0.0))] * 3)
    with pytest.raises(TypeError, match="expected a GoalTask"):
        env.set_tasks(DirectionTask(1))
    with pytest.raises(ValueError, match="Unknown MetaWorld task 'shove-v3'"):
        sb3_meta.ML1Env("shove-v3")


def test_spaces_must_agree():
    class Wider(Navigation2D):
        def __init__(self):
            super().__init__()
            self.observation_space = gym.spaces.Box(-1, 1, (3,), np.float32)

    with pytest.raises(ValueError, match="observation_spaces differ"):
        TaskVecEnv(DummyVecEnv([Navigation2D, Wider]))


def test_sb3_logs_episodes():
    from stable_baselines3 import PPO

    env = sb3_meta.Navigation2DEnv(n_envs=2, seed=0)
    model = PPO("MlpPolicy", env, n_steps=100, batch_size=100, n_epochs=1, policy_kwargs={"net_arch": [8]}, seed=0)
    model.learn(200)
    assert len(model.ep_info_buffer) >= 2


def test_registration_names_match_metaworld():
    metaworld = pytest.importorskip("metaworld")
    from sb3_meta.envs.registration import METAWORLD_TASK_NAMES

    assert set(METAWORLD_TASK_NAMES) == set(metaworld.ALL_V3_ENVIRONMENTS)


@pytest.mark.parametrize("n_envs", [1, 3, 8])
def test_collect_episodes_gives_each_task_its_episodes(n_envs):
    """Rounds when tasks outnumber sub-envs, quotas per sub-env otherwise; every episode ran on its own task."""
    from sb3_meta.common.buffers import collect_episodes

    env = sb3_meta.Navigation2DEnv(n_envs=n_envs, seed=0, max_episode_steps=5)
    tasks = [GoalTask((0.1 * i, 0.0)) for i in range(1, 5)]
    seen = []

    def make_actor(assignment):
        seen.append(assignment.copy())
        return lambda obs: np.tile([1.0, 0.0], (len(obs), 1)).astype(np.float32)

    episodes, env_time = collect_episodes(env, tasks, 3, make_actor)
    assert env_time > 0 and [len(e) for e in episodes] == [3, 3, 3, 3]
    assert len(seen) == -(-len(tasks) // n_envs)  # one round per n_envs tasks
    for task, task_episodes in zip(tasks, episodes):
        for episode in task_episodes:
            # moving right at 0.1 per step reaches goal x = 0.1 i after i steps (success), or runs the 5 steps
            expected = round(task.goal[0] / 0.1)
            assert len(episode) == min(expected, 5) and episode.success == (expected <= 5)
    assert collect_episodes(env, tasks, 1, make_actor, on_step=lambda dones, infos: False) is None


def test_make_meta_vec_env_wraps_each_sub_env_with_wrapper_class():
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_meta.vec_env import make_meta_vec_env

    class Tagged(gym.Wrapper):
        pass

    env = make_meta_vec_env(
        "sb3_meta/Navigation2D-v0", n_envs=3, seed=0, wrapper_class=Tagged, env_kwargs={"max_episode_steps": 7}
    )
    assert isinstance(env.venv, DummyVecEnv)  # a wrapper needs single envs: the native VecEnv is not used
    assert env.env_is_wrapped(Tagged) == [True, True, True]
    assert env.get_attr("max_episode_steps") == [7, 7, 7]  # the horizon still reaches the self-truncating env
    env.set_tasks(env.sample_tasks(3))  # the MetaEnv methods are reachable through the wrapper


def _gone(pid: int, timeout: float = 5.0) -> bool:
    """Whether process ``pid`` has ended and been reaped (within ``timeout`` seconds)."""
    import os
    import time

    deadline = time.monotonic() + timeout
    while True:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)


# each case starts worker processes that import sb3_meta (seconds on a busy machine): one case in the default run
@pytest.mark.parametrize(
    "failure", ["step", pytest.param("env_method", marks=pytest.mark.slow), pytest.param("killed", marks=pytest.mark.slow)]
)
def test_a_failing_subproc_sub_env_is_named_and_no_worker_is_left(failure):
    import os
    import signal

    from sb3_meta.vec_env import GuardedSubprocVecEnv

    env = sb3_meta.Navigation2DEnv(n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    venv = env.venv
    assert isinstance(venv, GuardedSubprocVecEnv)
    pids = [process.pid for process in venv.processes]
    task = env.get_tasks()[1]
    try:
        with pytest.raises(RuntimeError) as caught:
            if failure == "step":  # sub-env 1 raises in step (its goal is no longer an array)
                venv.env_method("set_wrapper_attr", "_goal", "broken", indices=1)
                env.step(np.zeros((2, 2), dtype=np.float32))
            elif failure == "env_method":  # sub-env 1 refuses a 3D goal, in its own process
                env.venv.env_method("set_task", GoalTask((0.1, 0.2, 0.3)), indices=1)
            else:
                os.kill(pids[1], signal.SIGKILL)
                env.step(np.zeros((2, 2), dtype=np.float32))
        message = str(caught.value)
        assert f"sub-env 1 on task {task!r} stopped its worker process during" in message
        assert ("'step'" if failure != "env_method" else "'env_method'") in message
        assert "exit code -9" in message if failure == "killed" else "exit code 1" in message
        assert isinstance(caught.value.__cause__, (EOFError, ConnectionError, OSError))
        assert all(_gone(pid) for pid in pids)  # the failed worker and the healthy ones: none left
        env.close()  # closing the failed env afterwards is a no-op, not a hang
    finally:
        for pid in pids:
            if not _gone(pid, timeout=0):
                os.kill(pid, signal.SIGKILL)
