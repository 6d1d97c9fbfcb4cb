"""Nothing lost, nothing hangs, nothing silent: crashes during saves, NaN from an env, bad files, unbounded growth."""

import json
import os
import pickle
import signal
import subprocess
import sys
import textwrap
import time
import warnings
import zipfile

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import sb3_meta
from sb3_meta import GoalTask, MetaPPO, MetaTRPO, evaluate_adaptation
from sb3_meta.common.io import atomic_open, atomic_write_bytes, atomic_write_text
from sb3_meta.envs.navigation import Navigation2D
from sb3_meta.mql import MQL
from sb3_meta.vec_env import TaskVecEnv

TINY = {"net_arch": [8]}
MAML_KWARGS = {"meta_batch_size": 2, "episodes_per_task": 2, "policy_kwargs": TINY, "seed": 0}
MQL_KWARGS = {"policy_kwargs": TINY, "history_length": 2, "context_size": 2, "learning_starts": 20, "batch_size": 8, "seed": 0}


def navigation(n_envs=4, **kwargs):
    return sb3_meta.Navigation2DEnv(n_envs=n_envs, seed=0, max_episode_steps=10, **kwargs)


# --------------------------------------------------------------------------------------------------------------------
# Atomic writes
# --------------------------------------------------------------------------------------------------------------------
def test_atomic_open_keeps_the_old_file_on_error_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "file.txt"
    atomic_write_text(target, "old")
    with pytest.raises(RuntimeError), atomic_open(target, "w") as file:
        file.write("half")
        raise RuntimeError("crash")
    assert target.read_text() == "old"
    atomic_write_text(target, "new")
    assert target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


def test_atomic_writes_get_the_permissions_open_would_give(tmp_path):
    import os
    import stat

    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    atomic_write_text(tmp_path / "atomic.txt", "x")  # not mkstemp's owner-only 0600
    assert stat.S_IMODE(os.stat(tmp_path / "atomic.txt").st_mode) == stat.S_IMODE(os.stat(plain).st_mode)


def test_atomic_writes_follow_the_umask_of_the_moment_they_save(tmp_path):
    import stat

    previous = os.umask(0o077)  # after sb3_meta.common.io was imported
    try:
        atomic_write_text(tmp_path / "private.txt", "x")
        os.umask(0o002)
        MetaTRPO("MlpPolicy", navigation(), **MAML_KWARGS).save(tmp_path / "shared")
    finally:
        os.umask(previous)
    assert stat.S_IMODE(os.stat(tmp_path / "private.txt").st_mode) == 0o600
    assert stat.S_IMODE(os.stat(tmp_path / "shared.zip").st_mode) == 0o664


def test_the_next_save_removes_what_killed_writers_left_of_its_target_only(tmp_path):
    from sb3_meta.common.io import remove_stale_temporaries

    target = tmp_path / "model.zip"
    stale = [tmp_path / ".model.zip.k1lled_1.tmp", tmp_path / ".model.zip.abcdefgh.tmp"]  # no process holds them
    others = [tmp_path / ".model.zip.bak.abcdefgh.tmp", tmp_path / ".other.zip.abcdefgh.tmp", tmp_path / ".model.zip.x.tmp"]
    for path in stale + others:
        path.write_bytes(b"partial")
    with atomic_open(target) as file:  # a live writer's temporary is not stale, even to another writer
        file.write(b"new")
        (live,) = (p for p in tmp_path.iterdir() if p.name.startswith(".model.zip.") and p not in stale + others)
        assert remove_stale_temporaries(target) == [] and live.exists()
    MetaTRPO("MlpPolicy", navigation(), **MAML_KWARGS).save(target)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["model.zip", *(p.name for p in others)])


def test_no_temporary_files_after_saves(tmp_path):
    MetaTRPO("MlpPolicy", navigation(), **MAML_KWARGS).save(tmp_path / "maml")
    mql = MQL("MlpPolicy", navigation(2), **MQL_KWARGS)
    mql.save(tmp_path / "mql")
    mql.save_replay_buffer(tmp_path / "buffer")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["buffer.pkl", "maml.zip", "mql.zip"]


_SAVER = textwrap.dedent(
    """
    import sys, torch as th, sb3_meta
    from stable_baselines3.common.vec_env import VecNormalize
    from sb3_meta import MetaTRPO
    from sb3_meta.mql import MQL
    from sb3_meta.ml3 import RegressionLoss
    from sb3_meta.integrations.rl_zoo3 import save_vec_normalize
    kind, path, rounds = sys.argv[1], sys.argv[2], int(sys.argv[3])
    env = sb3_meta.Navigation2DEnv(n_envs=2, seed=0, max_episode_steps=10)
    tiny = {"net_arch": [64, 64]}
    if kind in ("mql", "buffer"):
        model = MQL("MlpPolicy", env, policy_kwargs=tiny, history_length=2, context_size=2, learning_starts=10,
                    buffer_size=20000, seed=0)
        model.learn(200)
        save = model.save if kind == "mql" else model.save_replay_buffer
    elif kind == "maml":
        save = MetaTRPO("MlpPolicy", env, meta_batch_size=2, episodes_per_task=2, policy_kwargs=tiny).save
    elif kind == "loss":
        save = RegressionLoss(1, 1, hidden_sizes=(1024, 1024)).save  # a 4 MB file: a save lasts long enough to be seen
    else:
        normalized = VecNormalize(env)
        save = lambda p: save_vec_normalize(normalized, p)
    save(path)
    print("saved", flush=True)
    for _ in range(rounds):
        save(path)
    """
)


def _load(kind, path):
    if kind == "maml":
        return MetaTRPO.load(path)
    if kind == "mql":
        return MQL.load(path)
    if kind == "buffer":
        model = MQL("MlpPolicy", navigation(2), **MQL_KWARGS)
        model.load_replay_buffer(path)
        return model.replay_buffer
    if kind == "loss":
        from sb3_meta.ml3 import LearnedLoss

        return LearnedLoss.load(path)
    return VecNormalize.load(str(path), navigation(2))


SAVE_PATHS = [("maml", "model.zip"), ("mql", "model.zip"), ("buffer", "buffer.pkl"), ("loss", "loss.pt"), ("vecnorm", "v.pkl")]


def _temporaries(folder, name):
    """The atomic writer's temporary files of ``name`` in ``folder`` (one exists while a save is under way)."""
    return [entry.name for entry in os.scandir(folder) if entry.name.startswith(f".{name}.") and entry.name.endswith(".tmp")]


@pytest.mark.parametrize(("kind", "name"), SAVE_PATHS)
def test_sigkill_during_save_leaves_a_loadable_file(kind, name, tmp_path):
    path = tmp_path / name
    for _ in range(20):  # a kill that lands between two saves (no temporary left behind) is tried again
        process = subprocess.Popen(
            [sys.executable, "-c", _SAVER, kind, str(path), "100000"], stdout=subprocess.PIPE, text=True, env=_one_thread()
        )
        try:
            assert process.stdout is not None and process.stdout.readline().strip() == "saved"
            deadline = time.monotonic() + 5  # it now saves in a loop: kill when a save is seen under way, else at 5 s
            while not _temporaries(tmp_path, name) and time.monotonic() < deadline:
                time.sleep(0.0002)
        finally:
            process.send_signal(signal.SIGKILL)
            process.wait(timeout=60)
        if _temporaries(tmp_path, name):
            break
    assert len(_temporaries(tmp_path, name)) == 1, "no kill of 20 landed during a save (none left its temporary behind)"
    _load(kind, path)  # whole: the previous version
    leftovers = [p.name for p in tmp_path.iterdir() if p.name != name]
    assert all(p.endswith(".tmp") for p in leftovers)  # a killed writer may leave its own temporary, never a bad target
    atomic_write_bytes(path, path.read_bytes())  # the next save of the target removes it
    assert [p.name for p in tmp_path.iterdir()] == [name]


def test_two_processes_saving_to_one_path(tmp_path):
    path = tmp_path / "model.zip"
    processes = [
        subprocess.Popen([sys.executable, "-c", _SAVER, "maml", str(path), "15"], env=_one_thread()) for _ in range(2)
    ]
    assert [p.wait(timeout=300) for p in processes] == [0, 0]
    MetaTRPO.load(path)
    assert [p.name for p in tmp_path.iterdir()] == ["model.zip"]


def _one_thread():
    return {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


# --------------------------------------------------------------------------------------------------------------------
# Loading what is not a model
# --------------------------------------------------------------------------------------------------------------------
def _rewrite_zip(source, target, drop=(), replace=None):
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for item in old.namelist():
            if item in drop:
                continue
            new.writestr(item, (replace or {}).get(item, old.read(item)))


def test_unreadable_models_get_a_clear_error(tmp_path):
    good = tmp_path / "good.zip"
    MetaPPO("MlpPolicy", navigation(), **MAML_KWARGS).save(good)
    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    garbage = tmp_path / "garbage.zip"
    garbage.write_bytes(b"not a zip at all" * 100)
    corrupt_pth = tmp_path / "corrupt_pth.zip"
    _rewrite_zip(good, corrupt_pth, replace={"policy.pth": b"garbage" * 50})
    no_variables = tmp_path / "no_variables.zip"
    _rewrite_zip(good, no_variables, drop=("pytorch_variables.pth",))
    for path, message in [
        (truncated, "not a readable"),
        (garbage, "not a readable"),
        (corrupt_pth, "not a readable MetaPPO model"),
        (no_variables, "lacks pytorch_variables.pth"),
    ]:
        with pytest.raises(ValueError, match=message):
            MetaPPO.load(path)
    with pytest.raises(ValueError, match="holds a MetaPPO model, not a MetaTRPO"):
        MetaTRPO.load(good)
    with pytest.raises(ValueError, match="holds a MetaPPO model, not a MQL"):
        MQL.load(good)
    mql = tmp_path / "mql.zip"
    MQL("MlpPolicy", navigation(2), **MQL_KWARGS).save(mql)
    with pytest.raises(ValueError, match="holds a MQL model, not a MetaPPO"):
        MetaPPO.load(mql)
    with pytest.raises(FileNotFoundError):
        MetaPPO.load(tmp_path / "missing.zip")


def test_a_readable_model_on_an_env_with_other_spaces_is_told_the_env_does_not_fit(tmp_path):
    MetaTRPO("MlpPolicy", navigation(), **MAML_KWARGS).save(tmp_path / "model")
    with pytest.raises(ValueError, match=r"The env does not fit the MetaTRPO model in .*Action spaces do not match") as info:
        MetaTRPO.load(tmp_path / "model", env=navigation(normalize_actions=False))  # other action bounds
    assert "not a readable" not in str(info.value)


def test_a_model_loaded_without_an_env_says_to_pass_one(tmp_path):
    MetaTRPO("MlpPolicy", navigation(), **MAML_KWARGS).save(tmp_path / "model")
    model = MetaTRPO.load(tmp_path / "model")
    assert model.get_env() is None
    with pytest.raises(ValueError, match=r"loaded without an env\. Pass env= .* or an env id"):
        evaluate_adaptation(model, split="test", n_tasks=2, adapt_steps=(0, 1))
    with pytest.raises(ValueError, match="loaded without an env"):
        model.adapt(task=GoalTask((0.3, -0.2)), n_steps=1)
    result = evaluate_adaptation(model, "sb3_meta/Navigation2D-v0", n_tasks=2, adapt_steps=(0, 1), episodes_per_task=2)
    assert len(result.tasks) == 2 and np.isfinite(result.returns[1]).all()


# --------------------------------------------------------------------------------------------------------------------
# Non-finite values
# --------------------------------------------------------------------------------------------------------------------
class NanNavigation(Navigation2D):
    """Navigation2D whose reward becomes NaN at a given step of the first episode."""

    def __init__(self, nan_at: int = 3, what: str = "reward") -> None:
        super().__init__(max_episode_steps=10)
        self.nan_at, self.what, self.steps = nan_at, what, 0

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        self.steps += 1
        if self.steps == self.nan_at:
            if self.what == "reward":
                reward = float("nan")
            else:
                obs = np.full_like(obs, np.inf)
        return obs, reward, terminated, truncated, info


def nan_env(what="reward", check_finite=True):
    return TaskVecEnv(DummyVecEnv([lambda: NanNavigation(what=what)] * 2), seed=0, check_finite=check_finite)


@pytest.mark.parametrize("what", ["reward", "observation"])
@pytest.mark.parametrize("make", [lambda env: MetaTRPO("MlpPolicy", env, **MAML_KWARGS), lambda env: MetaPPO(
    "MlpPolicy", env, **MAML_KWARGS), lambda env: MQL("MlpPolicy", env, **MQL_KWARGS)])  # fmt: skip
def test_a_non_finite_value_stops_collection_naming_sub_env_task_and_step(make, what):
    model = make(nan_env(what))
    with pytest.raises(
        ValueError, match=rf"Sub-env 0 returned a non-finite {what} .* at step 3 of its episode on task GoalTask"
    ):
        model.learn(200)


@pytest.mark.parametrize("algo", [MetaTRPO, MetaPPO])
def test_non_finite_updates_are_skipped_not_written(algo, tmp_path):
    model = algo("MlpPolicy", nan_env("reward", check_finite=False), **MAML_KWARGS)
    with pytest.warns(RuntimeWarning, match="Skipped"):
        model.learn(1)
    assert all(th.isfinite(p).all() for p in model.policy.parameters())
    assert model._skipped_updates == 1
    model.save(tmp_path / "model")
    assert all(th.isfinite(p).all() for p in algo.load(tmp_path / "model.zip").policy.parameters())


def test_mql_skips_non_finite_gradient_steps():
    model = MQL("MlpPolicy", nan_env("reward", check_finite=False), **MQL_KWARGS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        model.learn(60)
    assert model._skipped_updates > 0
    assert all(th.isfinite(p).all() for p in model.policy.parameters())


# --------------------------------------------------------------------------------------------------------------------
# Reproducibility
# --------------------------------------------------------------------------------------------------------------------
def test_ml1_goals_are_the_same_in_two_processes():
    pytest.importorskip("metaworld")
    code = "import sb3_meta; print([t.rand_vec.tolist() for t in sb3_meta.ML1Env('reach-v3', seed=0).sample_tasks(3)])"
    outputs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300) for _ in range(2)]
    assert all(o.returncode == 0 for o in outputs), outputs[0].stderr
    first, second = (json.loads(o.stdout.strip().splitlines()[-1]) for o in outputs)
    assert first == second


def test_the_models_seed_seeds_the_task_sampler():
    def tasks_of_a_run():
        env = sb3_meta.Navigation2DEnv(n_envs=4)  # built without a seed
        model = MetaTRPO("MlpPolicy", env, **MAML_KWARGS)
        return model._sample_train_tasks()

    assert tasks_of_a_run() == tasks_of_a_run()


# --------------------------------------------------------------------------------------------------------------------
# Bounded growth
# --------------------------------------------------------------------------------------------------------------------
def test_long_mql_run_on_short_episodes_stays_bounded(tmp_path):
    buffer_size = 300
    env = sb3_meta.Navigation2DEnv(n_envs=2, seed=0, max_episode_steps=3)  # a new continuous task every 3 steps
    model = MQL("MlpPolicy", env, **{**MQL_KWARGS, "learning_starts": 10**6, "buffer_size": buffer_size})
    sizes = []
    for _ in range(2):
        model.learn(3000, reset_num_timesteps=False)
        buffer = model.replay_buffer
        indexed = sum(len(d) for d in buffer._recent.values())
        assert indexed <= 1.25 * buffer_size * env.num_envs + env.num_envs
        assert len(buffer._recent) <= 1.25 * buffer_size / 3 * env.num_envs + 2 * env.num_envs
        assert len(model.seen_tasks) <= len(buffer._recent) + env.num_envs
        assert len(env.episodes) <= env.episodes.maxlen
        model.save(tmp_path / "model")
        sizes.append((tmp_path / "model.zip").stat().st_size)
    assert sizes[1] < 1.1 * sizes[0]


# --------------------------------------------------------------------------------------------------------------------
# Wrong results without an error
# --------------------------------------------------------------------------------------------------------------------
def test_vec_normalize_above_the_task_env_reports_raw_returns_and_freezes_statistics():
    env = VecNormalize(navigation(8))
    model = MetaTRPO("MlpPolicy", env, **MAML_KWARGS)
    assert model.get_env() is env  # not wrapped a second time
    model.learn(1)
    count = env.obs_rms.count
    th.manual_seed(0)
    result = evaluate_adaptation(model, tasks=[GoalTask((0.4, 0.4)), GoalTask((-0.4, 0.4))], adapt_steps=(0,))
    assert env.obs_rms.count == count and env.training
    assert (result.returns[0] < -3.0).all()  # 10 steps ~0.5 away from the goal: raw returns, not normalized ones
    with pytest.raises(ValueError, match="VecNormalize must wrap a TaskVecEnv"):
        MetaTRPO("MlpPolicy", VecNormalize(DummyVecEnv([Navigation2D])), **MAML_KWARGS)


def test_n_tasks_beyond_a_finite_split_evaluates_each_task_once():
    env = sb3_meta.HalfCheetahDirEnv(n_envs=2, seed=0, max_episode_steps=5)
    model = MetaTRPO("MlpPolicy", env, **MAML_KWARGS)
    with pytest.warns(UserWarning, match="evaluating each of them once"):
        result = evaluate_adaptation(model, n_tasks=5, adapt_steps=(0,), split="test")
    assert sorted(t.direction for t in result.tasks) == [-1, 1]


def test_learn_zero_or_negative_is_a_no_op():
    for algo in (MetaTRPO, MetaPPO):
        model = algo("MlpPolicy", navigation(), **MAML_KWARGS)
        before = [p.clone() for p in model.policy.parameters()]
        for total in (0, -5):
            model.learn(total)
        assert model.num_timesteps == 0
        assert all(th.equal(a, b) for a, b in zip(before, model.policy.parameters()))


def test_finite_update_clears_gradients_of_a_non_finite_loss():
    from sb3_meta.common.checks import finite_update

    layer = th.nn.Linear(2, 1)
    optimizer = th.optim.Adam(layer.parameters())
    before = [p.detach().clone() for p in layer.parameters()]
    loss = layer(th.tensor([[float("nan"), 1.0]])).sum()
    loss.backward()
    with pytest.warns(RuntimeWarning, match="Skipped the test step"):
        assert not finite_update(loss, layer.parameters(), "the test step")
    assert all(p.grad is None for p in layer.parameters())
    optimizer.step()  # nothing to apply
    assert all(th.equal(a, b) for a, b in zip(before, layer.parameters()))
    loss = layer(th.ones(1, 2)).sum()
    loss.backward()
    assert finite_update(loss, layer.parameters(), "the test step")


def test_an_unreadable_replay_buffer_gets_a_clear_error(tmp_path):
    model = MQL("MlpPolicy", navigation(2), **MQL_KWARGS)
    model.save_replay_buffer(tmp_path / "buffer")
    whole = (tmp_path / "buffer.pkl").read_bytes()
    (tmp_path / "cut.pkl").write_bytes(whole[: len(whole) // 2])
    (tmp_path / "other.pkl").write_bytes(pickle.dumps({"not": "a buffer"}))
    for name in ("cut.pkl", "other.pkl"):
        with pytest.raises(ValueError, match=f"{name} is not a readable replay buffer"):
            model.load_replay_buffer(tmp_path / name)
    model.load_replay_buffer(tmp_path / "buffer.pkl")
