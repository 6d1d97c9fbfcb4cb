"""RayVecEnv: the same episodes as DummyVecEnv, every algorithm on top of it, a two-node cluster, dead workers.

Ray binds the machine's interface address unless it runs in a private network namespace, so these tests
run only there (``make test`` runs them as ``unshare -n bash -c 'ip link set lo up; pytest -m ray ...'``) and
skip elsewhere. Every test stops what it starts.
"""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_meta
from sb3_meta.vec_env import TaskVecEnv, make_meta_vec_env

ray = pytest.importorskip("ray")


def _private_network_namespace() -> bool:
    """Whether this process sees no network interface but loopback (``/proc/net/dev`` is per namespace)."""
    with open("/proc/net/dev") as devices:
        return {line.split(":")[0].strip() for line in devices.readlines()[2:]} == {"lo"}


pytestmark = [
    pytest.mark.ray,
    pytest.mark.skipif(
        not _private_network_namespace(),
        reason="Ray tests run in a private network namespace only (make test runs them with unshare -n)",
    ),
]

from sb3_meta.vec_env.ray_vec_env import RayVecEnv  # noqa: E402


@pytest.fixture(scope="module", autouse=True)
def _stop_ray_at_the_end():
    yield
    ray.shutdown()


@pytest.fixture
def local_ray():
    """One local 2-CPU Ray for the tests that need one (started once, stopped at the end of the module)."""
    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)


def _rollout(env, steps: int, seed: int):
    rng = np.random.default_rng(seed)
    obs = [env.reset()]
    rewards, dones, infos = [], [], []
    for _ in range(steps):
        actions = rng.uniform(-1, 1, size=(env.num_envs, *env.action_space.shape)).astype(np.float32)
        o, r, d, i = env.step(actions)
        obs.append(o), rewards.append(r), dones.append(d), infos.append(i)
    return np.array(obs), np.array(rewards), np.array(dones), infos


@pytest.mark.parametrize("env_id", ["sb3_meta/Navigation2D-v0", "sb3_meta/HalfCheetahVel-v0"])
def test_same_tasks_observations_and_returns_as_dummy_vec_env(local_ray, env_id):
    kwargs = dict(n_envs=5, seed=3, env_kwargs={"max_episode_steps": 12})
    dummy = make_meta_vec_env(env_id, vec_env_cls=DummyVecEnv, **kwargs)
    remote = make_meta_vec_env(env_id, vec_env_cls=RayVecEnv, vec_env_kwargs={"num_workers": 2}, **kwargs)
    try:
        assert isinstance(remote.venv, RayVecEnv) and remote.venv.worker_envs == [[0, 1, 2], [3, 4]]
        assert remote.get_tasks() == dummy.get_tasks()
        assert remote.sample_tasks(4, split="test", seed=1) == dummy.sample_tasks(4, split="test", seed=1)
        a, b = _rollout(dummy, 30, 0), _rollout(remote, 30, 0)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        np.testing.assert_array_equal(a[2], b[2])
        for step_a, step_b in zip(a[3], b[3]):
            for info_a, info_b in zip(step_a, step_b):
                assert info_a.keys() == info_b.keys()
                if "terminal_observation" in info_a:
                    np.testing.assert_array_equal(info_a["terminal_observation"], info_b["terminal_observation"])
        assert [e.episode_return for e in dummy.pop_episodes()] == [e.episode_return for e in remote.pop_episodes()]
        remote.env_method("set_task", dummy.get_tasks()[0], indices=[4])
        assert remote.venv.env_method("get_task", indices=[4, 0]) == [dummy.get_tasks()[0], dummy.get_tasks()[0]]
        assert remote.venv.get_attr("spec", indices=2)[0].id == env_id
    finally:
        dummy.close(), remote.close()


@pytest.mark.parametrize("algo", ["meta_trpo", "meta_ppo", "mql"])
def test_algorithms_train_and_evaluate_on_ray(local_ray, algo):
    from tests.conftest import TINY, TINY_STEPS

    th.set_num_threads(1)
    cls, kwargs = TINY[algo]
    env = make_meta_vec_env(
        "sb3_meta/Navigation2D-v0", n_envs=4, seed=0, vec_env_cls=RayVecEnv, vec_env_kwargs={"num_workers": 2},
        env_kwargs={"max_episode_steps": 20},
    )  # fmt: skip
    try:
        model = cls("MlpPolicy", env, seed=0, **kwargs).learn(TINY_STEPS[algo])
        result = sb3_meta.evaluate_adaptation(model, n_tasks=2, adapt_steps=(0, 1), episodes_per_task=1)
        assert np.isfinite(result.returns[1]).all()
    finally:
        env.close()


def test_a_killed_worker_is_a_clear_error_not_a_hang(local_ray):
    # the default timeout (300 s): starting the workers took over 60 s on a loaded 2-core machine; the death of a
    # worker is detected without waiting for it (asserted below)
    env = TaskVecEnv(RayVecEnv([lambda: sb3_meta.envs.Navigation2D(max_episode_steps=10) for _ in range(4)], num_workers=2))
    try:
        env.reset()
        pid, _ = env.venv.worker_locations()[1]
        os.kill(pid, signal.SIGKILL)
        start = time.perf_counter()
        with pytest.raises(RuntimeError, match=r"worker 1 died during step \(sub-envs 2-3\)"):
            env.step(np.zeros((4, 2), np.float32))
        assert time.perf_counter() - start < 30
    finally:
        env.close()


def test_too_many_workers_for_the_cluster_is_an_error(local_ray):
    with pytest.raises(ValueError, match="would wait forever"):
        RayVecEnv([lambda: sb3_meta.envs.Navigation2D() for _ in range(4)], num_workers=3)


def test_two_node_cluster_spreads_workers_and_close_stops_them():
    from ray.cluster_utils import Cluster

    ray.shutdown()  # the local Ray of the other tests, if any
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    try:
        env = make_meta_vec_env(
            "sb3_meta/Navigation2D-v0", n_envs=4, seed=0, vec_env_cls=RayVecEnv,
            vec_env_kwargs={"num_workers": 2, "address": cluster.address},
        )  # fmt: skip
        locations = env.venv.worker_locations()
        assert len({node for _, node in locations}) == 2  # one actor on each node
        _rollout(env, 5, 0)
        env.close()
        pids = [pid for pid, _ in locations]
        deadline = time.time() + 20
        while time.time() < deadline and any(_running(pid) for pid in pids):
            time.sleep(0.2)
        assert not any(_running(pid) for pid in pids)  # close() left no worker process behind
    finally:
        ray.shutdown()
        cluster.shutdown()


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as stat:
        return stat.read().split()[2] != "Z"


def test_maml_collects_whole_rounds_on_the_workers(local_ray):
    """With collect_on_workers (the default) MetaTRPO's episodes are collected on the actors, the policy sent once per
    round: the same quotas and episode fields as local collection, the steps counted, training and meta-test run."""
    from sb3_meta import MetaTRPO
    from sb3_meta.common.collection import PolicyActors, collect_episodes

    th.set_num_threads(1)
    env = make_meta_vec_env(
        "sb3_meta/Navigation2D-v0", n_envs=6, seed=0, vec_env_cls=RayVecEnv, vec_env_kwargs={"num_workers": 2},
        env_kwargs={"max_episode_steps": 15},
    )  # fmt: skip
    calls = []
    real = env.venv.collect_round_on_workers
    env.venv.collect_round_on_workers = lambda *args: calls.append(1) or real(*args)
    try:
        model = MetaTRPO("MlpPolicy", env, meta_batch_size=3, episodes_per_task=4, seed=0, policy_kwargs={"net_arch": [16]})
        tasks = env.sample_tasks(3, seed=1)
        episodes, _ = collect_episodes(env, tasks, 4, PolicyActors(model.meta_policies(3), False))
        assert calls and [len(e) for e in episodes] == [4, 4, 4]
        assert [episode.raw_return for episode in episodes[0]] == pytest.approx([float(e.rewards.sum()) for e in episodes[0]])
        assert all(len(e) <= 15 and e.next_observations.shape == e.observations.shape for task in episodes for e in task)
        assert env.get_tasks() == [tasks[j % 3] for j in range(6)]  # the driver's task records follow the workers'
        model.learn(1, log_interval=None)
        assert model.num_timesteps >= 2 * 6 * 2 and len(model.ep_info_buffer) > 0  # pre + post, episode statistics
        result = sb3_meta.evaluate_adaptation(model, n_tasks=3, adapt_steps=(0, 1), episodes_per_task=2)
        assert np.isfinite(result.returns[1]).all()
        env_fns = [lambda: sb3_meta.envs.Navigation2D() for _ in range(2)]
        with pytest.raises(ValueError, match="0 free"):  # the 2 CPUs are held by env's workers: no waiting forever
            RayVecEnv(env_fns, num_workers=1)
        lockstep = RayVecEnv(env_fns, num_workers=1, cpus_per_worker=0, collect_on_workers=False)
        assert lockstep.collect_round_on_workers is None
        lockstep.close()
    finally:
        env.close()


def test_zoo_train_with_vec_env_ray_then_evaluate(tmp_path):
    """``python -m sb3_meta train --vec-env ray --ray-workers 2``: the training env's sub-envs in Ray actors."""
    from sb3_meta.cli import main
    from tests.test_zoo import small_params, zoo_train_command

    ray.shutdown()  # the command starts (and stops) its own local Ray
    command = zoo_train_command("meta_trpo", tmp_path, extra=["--vec-env", "ray", "--ray-workers", "2"])
    assert main([*command, "-params", *small_params("meta_trpo")]) == 0
    assert not ray.is_initialized()  # closing the training env stopped the local Ray it started
    run = next((tmp_path / "meta_trpo").glob("sb3_meta-Navigation2D-v0_*"))
    assert main(["evaluate", str(run), "--n-tasks", "2"]) == 0
    assert main(["train", "--algo", "meta_trpo", "--env", "sb3_meta/Navigation2D-v0", "--ray-workers", "2"]) == 2


def test_workers_collect_each_their_own_task_assignment(local_ray):
    """4 sub-envs, 2 workers, 3 tasks: the workers' blocks run different task patterns ([0, 1] and [2, 0]) with
    different quotas; a deterministic policy's episodes of every task are those a DummyVecEnv collects."""
    from sb3_meta import MetaTRPO
    from sb3_meta.common.collection import PolicyActors, collect_episodes

    th.set_num_threads(1)
    kwargs = dict(n_envs=4, seed=0, env_kwargs={"max_episode_steps": 15})
    dummy = make_meta_vec_env("sb3_meta/Navigation2D-v0", vec_env_cls=DummyVecEnv, **kwargs)
    remote = make_meta_vec_env(
        "sb3_meta/Navigation2D-v0", vec_env_cls=RayVecEnv, vec_env_kwargs={"num_workers": 2}, **kwargs
    )  # fmt: skip
    try:
        assert remote.venv.worker_envs == [[0, 1], [2, 3]]
        model = MetaTRPO("MlpPolicy", dummy, meta_batch_size=3, episodes_per_task=3, seed=0, policy_kwargs={"net_arch": [16]})
        tasks = dummy.sample_tasks(3, seed=1)
        assert len({repr(task) for task in tasks}) == 3
        calls = []
        real = remote.venv.collect_round_on_workers
        remote.venv.collect_round_on_workers = lambda *args: calls.append(1) or real(*args)
        local, _ = collect_episodes(dummy, tasks, 3, PolicyActors(model.meta_policies(3), True))
        on_workers, _ = collect_episodes(remote, tasks, 3, PolicyActors(model.meta_policies(3), True))
        assert calls == [1]  # one round, collected on the workers
        assert remote.get_tasks() == [tasks[0], tasks[1], tasks[2], tasks[0]]
        assert [len(task) for task in on_workers] == [len(task) for task in local] == [3, 3, 3]
        for task, (ours, theirs) in enumerate(zip(on_workers, local)):
            for episode, expected in zip(ours, theirs):
                np.testing.assert_array_equal(episode.observations, expected.observations, err_msg=f"task {task}")
                np.testing.assert_array_equal(episode.rewards, expected.rewards, err_msg=f"task {task}")
                np.testing.assert_array_equal(episode.actions, expected.actions, err_msg=f"task {task}")
    finally:
        dummy.close(), remote.close()
