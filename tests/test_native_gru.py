"""MQL's GRU backend: nn.GRU by default, the compiled kernel as an option that save/load keeps, and a kernel
loader that refuses libraries it cannot trust (symbolic links, files or folders others can write, missing symbols)."""

import os
import shutil
import stat
import subprocess
import warnings

import pytest
import torch as th

import sb3_meta
from sb3_meta.mql import MQL, native_gru
from sb3_meta.mql.policies import ContextEncoder

th.set_num_threads(1)
HAS_COMPILER = shutil.which("cc") is not None or shutil.which("gcc") is not None
needs_compiler = pytest.mark.skipif(not HAS_COMPILER, reason="no C compiler: the kernel cannot be built here")


def small_mql(**kwargs):
    env = sb3_meta.Navigation2DEnv(n_envs=1, seed=0, max_episode_steps=10)
    return MQL("MlpPolicy", env, policy_kwargs={"net_arch": [16]}, history_length=3, context_size=4, seed=0, **kwargs)


def encoders(model):
    return [net.context_encoder for net in (model.actor, model.actor_target, model.critic, model.critic_target)]


def ran_kernel(encoder: ContextEncoder) -> bool:
    history = th.randn(2, 3, encoder.gru.input_size)
    return type(encoder(history).grad_fn).__name__ == "_GRUBackward"


def test_nn_gru_is_the_default(monkeypatch):
    monkeypatch.delenv("SB3_META_NATIVE_GRU", raising=False)
    model = small_mql()
    assert model.gru_backend == "torch" and model.policy_kwargs["gru_backend"] == "torch"
    assert all(e.gru_backend == "torch" for e in encoders(model))
    assert not ran_kernel(model.actor.context_encoder)
    assert not ran_kernel(ContextEncoder(3, 4))


@pytest.mark.parametrize("setting, expected", [("1", "native"), ("0", "torch"), ("", "torch")])
def test_environment_variable_picks_the_default(monkeypatch, setting, expected):
    monkeypatch.setenv("SB3_META_NATIVE_GRU", setting)
    assert small_mql().gru_backend == expected
    assert small_mql(gru_backend="torch").gru_backend == "torch"  # an explicit value wins


def test_bad_backend_values_are_refused(monkeypatch):
    with pytest.raises(ValueError, match=r"gru_backend must be one of 'torch', 'native', got 'cuda'"):
        small_mql(gru_backend="cuda")
    with pytest.raises(ValueError, match=r"gru_backend.*got 'nativ'"):
        ContextEncoder(3, 4, gru_backend="nativ")
    with pytest.raises(ValueError, match=r"backend must be one of .*got 1"):
        native_gru.gru_final_hidden(th.zeros(1, 2, 3), *[p for p in th.nn.GRU(3, 4).parameters()], backend=1)
    monkeypatch.setenv("SB3_META_NATIVE_GRU", "yes")
    with pytest.raises(ValueError, match=r"SB3_META_NATIVE_GRU must be 1 .* or 0 .*, got 'yes'"):
        small_mql()


def test_save_load_keeps_the_backend(tmp_path, monkeypatch):
    monkeypatch.delenv("SB3_META_NATIVE_GRU", raising=False)
    small_mql(gru_backend="native").save(tmp_path / "native")
    loaded = MQL.load(tmp_path / "native")
    assert loaded.gru_backend == "native" and all(e.gru_backend == "native" for e in encoders(loaded))
    assert loaded.policy.gru_backend == "native"
    changed = MQL.load(tmp_path / "native", gru_backend="torch")
    assert changed.gru_backend == "torch" and all(e.gru_backend == "torch" for e in encoders(changed))
    with pytest.raises(ValueError, match="got 'cpu'"):
        MQL.load(tmp_path / "native", gru_backend="cpu")
    # the policy saved on its own keeps it too
    loaded.policy.save(tmp_path / "policy")
    policy = type(loaded.policy).load(tmp_path / "policy")
    assert policy.actor.context_encoder.gru_backend == "native"


@needs_compiler
def test_native_backend_runs_the_kernel():
    model = small_mql(gru_backend="native")
    assert all(ran_kernel(e) for e in encoders(model))


# The loader
@pytest.fixture(scope="module")
def built_library(tmp_path_factory):
    """The kernel built into a fresh cache folder under a permissive umask (its expected name and path)."""
    if not HAS_COMPILER:
        pytest.skip("no C compiler: the kernel cannot be built here")
    folder = tmp_path_factory.mktemp("kernel") / "cache"
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SB3_META_CACHE_DIR", str(folder))
        native_gru._library.cache_clear()
        old_umask = os.umask(0o002)
        try:
            assert native_gru.available()
        finally:
            os.umask(old_umask)
            native_gru._library.cache_clear()
    (path,) = folder.glob("*.so")
    return path


@pytest.fixture
def fresh_loader(monkeypatch, tmp_path):
    """An empty private cache folder and a loader that has not run yet (and forgets what it loaded afterwards)."""
    folder = tmp_path / "cache"
    folder.mkdir(mode=0o700)
    monkeypatch.setenv("SB3_META_CACHE_DIR", str(folder))
    native_gru._library.cache_clear()
    yield folder
    native_gru._library.cache_clear()


def refused(reason: str) -> None:
    """The loader falls back to nn.GRU with a warning that says ``reason``, and the kernel does not run."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert not native_gru.available()
    assert any(reason in str(w.message) and "run nn.GRU" in str(w.message) for w in caught), [str(w.message) for w in caught]
    assert not ran_kernel(ContextEncoder(3, 4, gru_backend="native"))


def test_a_trusted_library_is_loaded_not_rebuilt(built_library, fresh_loader):
    assert stat.S_IMODE(os.lstat(built_library).st_mode) & 0o022 == 0
    shutil.copy2(built_library, fresh_loader / built_library.name)
    assert native_gru.available()  # a trusted file of the expected name is loaded, not rebuilt
    assert ran_kernel(ContextEncoder(3, 4, gru_backend="native"))


def test_a_symbolic_link_is_refused(built_library, fresh_loader, tmp_path):
    elsewhere = tmp_path / "elsewhere.so"
    shutil.copy2(built_library, elsewhere)
    (fresh_loader / built_library.name).symlink_to(elsewhere)
    refused("not a regular file")


@pytest.mark.parametrize("mode", [0o720, 0o702])
def test_a_library_others_can_write_is_refused(built_library, fresh_loader, mode):
    target = fresh_loader / built_library.name
    shutil.copy2(built_library, target)
    target.chmod(mode)
    refused("writable by group or others (mode " + f"{mode:o})")


def test_a_cache_folder_others_can_write_is_refused(built_library, fresh_loader):
    shutil.copy2(built_library, fresh_loader / built_library.name)
    fresh_loader.chmod(0o777)
    refused("writable by group or others")


def test_a_symbolic_link_as_cache_folder_is_refused(built_library, fresh_loader, tmp_path, monkeypatch):
    shutil.copy2(built_library, fresh_loader / built_library.name)
    link = tmp_path / "link"
    link.symlink_to(fresh_loader, target_is_directory=True)
    monkeypatch.setenv("SB3_META_CACHE_DIR", str(link))
    refused("not a regular folder")


def test_a_library_without_the_kernel_symbols_is_refused(built_library, fresh_loader, tmp_path):
    source = tmp_path / "other.c"
    source.write_text("void gru_forward(void) {}\n")  # gru_backward is missing
    target = fresh_loader / built_library.name
    compiler = shutil.which("cc") or shutil.which("gcc")
    subprocess.run([compiler, "-shared", "-fPIC", "-o", str(target), str(source)], check=True, capture_output=True)
    target.chmod(0o700)
    refused("gru_backward")


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0, reason="giving a file away needs root")
def test_a_library_of_another_user_is_refused(built_library, fresh_loader):
    target = fresh_loader / built_library.name
    shutil.copy2(built_library, target)
    os.chown(target, 12345, -1)
    refused("belongs to user id 12345")
