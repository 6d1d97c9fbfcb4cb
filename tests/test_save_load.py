"""Save/load, parameters, prediction and determinism across every meta-learner (SB3's test_save_load.py and
test_deterministic.py, for MetaTRPO, ANIL, MetaPPO and MQL)."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch as th

from sb3_meta.common.meta_learner import ContextPredictor, MetaLearner, TaskPolicies
from tests.conftest import TINY


def _obs(n: int = 5) -> np.ndarray:
    return np.random.default_rng(0).uniform(-0.5, 0.5, size=(n, 2)).astype(np.float32)


def _adapted_actions(model, task, seed: int) -> np.ndarray:
    th.manual_seed(seed)
    np.random.seed(seed)  # SB3's replay buffers sample with numpy's global generator (MQL's adaptation)
    policy = model.adapt(task=task, n_steps=1)
    state = policy.initial_state(_obs()) if isinstance(policy, ContextPredictor) else None
    return policy.predict(_obs(), state=state, deterministic=True)[0]


def test_every_learner_implements_the_contract(algo_name, tiny_trained) -> None:
    model = tiny_trained()
    assert isinstance(model, MetaLearner)
    policies = model.meta_policies(3)
    assert isinstance(policies, TaskPolicies) and policies.n_tasks == 3
    actions = policies.actor(np.array([0, 1, 2, 0]), deterministic=True)(np.zeros((4, 2), np.float32))
    assert actions.shape == (4, 2)


@pytest.mark.parametrize("target", ["path", "bytesio"])
def test_save_load_gives_identical_predictions_and_adaptation(algo_name, tiny_trained, tmp_path, target) -> None:
    model = tiny_trained()
    algo = TINY[algo_name][0]
    buffer = io.BytesIO() if target == "bytesio" else tmp_path / "model.zip"
    model.save(buffer)
    if target == "bytesio":
        buffer.seek(0)
    loaded = algo.load(buffer, env=model.env)
    if algo_name == "mql":  # MQL adapts with its replay buffer, which SB3 saves apart from the model
        model.save_replay_buffer(tmp_path / "buffer")
        loaded.load_replay_buffer(tmp_path / "buffer")
    np.testing.assert_allclose(model.predict(_obs(), deterministic=True)[0], loaded.predict(_obs(), deterministic=True)[0])
    params, loaded_params = model.get_parameters(), loaded.get_parameters()
    assert params.keys() == loaded_params.keys()
    for name in params:
        for key, value in params[name].items():
            if isinstance(value, th.Tensor):
                assert th.equal(value, loaded_params[name][key]), (name, key)
            else:  # an optimizer's state and param groups
                assert str(value) == str(loaded_params[name][key]), (name, key)
    task = model.env.sample_tasks(1, split="test", seed=3)[0]
    np.testing.assert_allclose(_adapted_actions(model, task, 7), _adapted_actions(loaded, task, 7), rtol=1e-5, atol=1e-6)
    assert callable(loaded.adapt)  # no constructor argument shadows the method after load


def test_set_parameters_copies_one_model_into_another(algo_name, tiny_trained) -> None:
    a, b = tiny_trained(seed=0), tiny_trained(seed=1)
    assert not np.allclose(a.predict(_obs(), deterministic=True)[0], b.predict(_obs(), deterministic=True)[0])
    b.set_parameters(a.get_parameters(), exact_match=True)
    np.testing.assert_allclose(a.predict(_obs(), deterministic=True)[0], b.predict(_obs(), deterministic=True)[0])


def test_same_seed_same_training(algo_name, tiny_trained) -> None:
    a, b, c = tiny_trained(seed=2), tiny_trained(seed=2), tiny_trained(seed=3)
    pa, pb, pc = a.policy.state_dict(), b.policy.state_dict(), c.policy.state_dict()
    assert all(th.equal(pa[k], pb[k]) for k in pa)
    assert not all(th.equal(pa[k], pc[k]) for k in pa)


def test_adaptation_changes_the_policy_but_not_the_meta_parameters(algo_name, tiny_trained) -> None:
    model = tiny_trained()
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    task = model.env.sample_tasks(1, split="test", seed=5)[0]
    adapted = _adapted_actions(model, task, 0)
    meta = model.predict(_obs(), deterministic=True)[0]
    assert not np.allclose(adapted, meta)
    after = model.policy.state_dict()
    assert all(th.equal(before[k], after[k]) for k in before)
