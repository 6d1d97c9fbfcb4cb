"""Test-time step sizes and MAML's fixed-timestep evaluation protocol (the Table 4 fixes)."""

import numpy as np
import pytest
import torch as th

import sb3_meta
from sb3_meta import GoalTask, MetaPPO, MetaTRPO, evaluate_adaptation
from sb3_meta.common.buffers import Episode, EpisodeBatch, collect_episodes
from sb3_meta.common.maml.functional import policy_gradient_surrogate, stack_parameters

TINY = {"net_arch": [8]}


def make_model(algo=MetaTRPO, **kwargs):
    env = sb3_meta.Navigation2DEnv(n_envs=8, seed=0)
    options = {"meta_batch_size": 2, "episodes_per_task": 2, "policy_kwargs": TINY, "seed": 0, **kwargs}
    return algo("MlpPolicy", env, **options)


def sizes(model, n_steps, inner_lr=None):
    return model.describe_step_sizes(n_steps, inner_lr)


def test_default_test_time_step_sizes_halve_after_the_trained_steps():
    # MAML's evaluation: alpha for the first step, alpha / 2 for every later one
    assert sizes(make_model(inner_lr=0.1), 4) == pytest.approx([0.1, 0.05, 0.05, 0.05])
    # trained steps keep the training step size; only the steps past them are halved
    assert sizes(make_model(inner_lr=0.2, inner_steps=2), 3) == pytest.approx([0.2, 0.2, 0.1])


def test_explicit_step_sizes_last_one_repeats_and_is_saved(tmp_path):
    model = make_model(inner_lr=0.1, test_inner_lr=[0.3, 0.2])
    assert sizes(model, 4) == pytest.approx([0.3, 0.2, 0.2, 0.2])
    assert sizes(model, 2, inner_lr=0.05) == pytest.approx([0.05, 0.05])  # a call's own schedule wins
    model.save(tmp_path / "model")
    loaded = MetaTRPO.load(tmp_path / "model.zip")
    assert loaded.test_inner_lr == [0.3, 0.2]
    assert sizes(loaded, 3) == pytest.approx([0.3, 0.2, 0.2])


def test_learned_step_sizes_keep_their_own():
    model = make_model(learn_inner_lr=True, inner_lr=0.1)
    with th.no_grad():
        model.inner_step_sizes.log_lrs.fill_(np.log(0.07))
    assert sizes(model, 3) == pytest.approx([0.07, 0.07, 0.07])


def test_step_sizes_change_the_adapted_parameters():
    model = make_model()
    task = GoalTask((0.3, -0.2))
    th.manual_seed(0)
    small = model.adapt(task=task, n_steps=1, inner_lr=0.01).parameters
    th.manual_seed(0)
    large = model.adapt(task=task, n_steps=1, inner_lr=0.5).parameters
    theta = {k: v.detach() for k, v in model.functional.split(model.functional.parameters())[0].items()}
    for name in small:
        moved_small = float((small[name] - theta[name]).norm())
        moved_large = float((large[name] - theta[name]).norm())
        assert moved_large == pytest.approx(50 * moved_small, rel=2e-2)  # float32 differences of small moves


@pytest.mark.parametrize("bad", [0.0, -0.1, float("nan"), float("inf"), "0.1", [], [0.1, -1.0]])
def test_bad_step_sizes(bad):
    with pytest.raises(ValueError, match="test_inner_lr"):
        make_model(test_inner_lr=bad)
    with pytest.raises(ValueError, match="inner_lr"):
        make_model().adapt(task=GoalTask((0.1, 0.1)), inner_lr=bad)


def test_fixed_timestep_batches_keep_every_path_that_ended():
    # MAML's sampler: each sub-env runs batch_timesteps / k steps; every episode that ended in them counts
    env = sb3_meta.Navigation2DEnv(n_envs=4, seed=0, max_episode_steps=10)
    tasks = [GoalTask((0.3, 0.0)), GoalTask((-0.45, 0.45))]  # reached in 3 steps / never within 10
    actor = {0: np.array([1.0, 0.0]), 1: np.array([0.0, 0.0])}

    def make_actor(assignment):
        return lambda obs: np.stack([actor[int(i)] for i in assignment]).astype(np.float32)

    episodes, _ = collect_episodes(env, tasks, None, make_actor, batch_timesteps=40)
    # task 0: 2 sub-envs x 20 steps, episodes of 3 steps -> 6 complete each (the 2-step tail is dropped)
    assert len(episodes[0]) == 12 and all(len(e) == 3 and e.success for e in episodes[0])
    # task 1: 2 sub-envs x 20 steps of 10-step episodes -> 2 each
    assert len(episodes[1]) == 4 and all(len(e) == 10 and not e.success for e in episodes[1])
    with pytest.raises(ValueError, match="too small"):
        collect_episodes(env, tasks[1:], None, make_actor, batch_timesteps=12)  # 3 steps per sub-env, H=10
    with pytest.raises(ValueError, match="either n_episodes or batch_timesteps"):
        collect_episodes(env, tasks, 2, make_actor, batch_timesteps=40)


def test_evaluate_adaptation_with_the_papers_protocol():
    model = make_model(MetaPPO)
    test_env = sb3_meta.Navigation2DEnv(n_envs=8, seed=1, split="test")
    goals = test_env.sample_tasks(2, seed=0)
    result = evaluate_adaptation(model, test_env, tasks=goals, adapt_steps=(0, 1, 2), batch_timesteps=400)
    assert result.protocol == "batch_timesteps" and result.batch_timesteps == 400
    assert result.episodes_per_task >= 4  # 4 sub-envs x 100 steps per task: at least one path each
    assert result.step_sizes == pytest.approx([0.1, 0.05])
    assert "batches of 400 timesteps" in result.table() and "step sizes 0.1, 0.05" in result.table()
    assert all(np.isfinite(result.returns[k]).all() for k in (0, 1, 2))
    episodes = evaluate_adaptation(model, test_env, tasks=goals, adapt_steps=(0, 1), episodes_per_task=3)
    assert episodes.protocol == "episodes" and "2 tasks x 3 episodes" in episodes.table()
    with pytest.raises(ValueError, match="not both"):
        evaluate_adaptation(model, test_env, tasks=goals, episodes_per_task=3, batch_timesteps=400)


def test_meta_eval_callback_writes_the_zoo_keys(tmp_path):
    """evaluations.npz has SB3's EvalCallback keys (rl-zoo's plots read them) next to the per-step returns."""
    from sb3_meta import MetaEvalCallback
    from tests.conftest import make_tiny

    model = make_tiny("meta_trpo")
    callback = MetaEvalCallback(n_tasks=3, adapt_steps=(0, 1), eval_freq=1, log_path=str(tmp_path), verbose=0)
    model.learn(2, callback=callback)
    data = np.load(tmp_path / "evaluations.npz")
    n_evals = len(callback.results)
    assert n_evals >= 2 and data["timesteps"].shape == (n_evals,)
    assert data["results"].shape == data["ep_lengths"].shape == data["successes"].shape == (n_evals, 3)
    assert np.all((data["ep_lengths"] >= 1) & (data["ep_lengths"] <= 20))
    np.testing.assert_allclose(data["results"], data["returns"][:, -1])  # after the most steps
    assert data["returns"].shape == (n_evals, 2, 3) and list(data["adapt_steps"]) == [0, 1]


def test_evaluation_takes_any_vec_env_of_meta_envs_as_learn_does():
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_meta import MetaEvalCallback
    from sb3_meta.envs import Navigation2D
    from tests.conftest import make_tiny

    model = make_tiny("meta_trpo")
    plain = DummyVecEnv([lambda: Navigation2D(max_episode_steps=20) for _ in range(2)])
    result = evaluate_adaptation(model, plain, n_tasks=2, adapt_steps=(0, 1), episodes_per_task=1, seed=0)
    assert result.returns[1].shape == (2,)
    callback = MetaEvalCallback(eval_env=plain, n_tasks=2, eval_freq=1, verbose=0)
    model.learn(1, callback=callback)
    assert len(callback.results) >= 1


def test_unhashable_tasks_get_a_clear_error():
    env = sb3_meta.Navigation2DEnv(n_envs=2, seed=0)
    with pytest.raises(TypeError, match=r"cannot be hashed.*frozen dataclass"):
        env.set_tasks({"goal": (0.1, 0.2)})


def test_adapt_steps_take_any_integer_sequence():
    from sb3_meta import MetaEvalCallback

    model = make_model()
    kwargs = {"n_tasks": 1, "episodes_per_task": 1, "seed": 0}
    for steps in (np.array([0, 1]), np.array([1, 0, 1], dtype=np.int32), [np.int64(0), np.int64(1)], range(2)):
        result = evaluate_adaptation(model, adapt_steps=steps, **kwargs)
        assert result.adapt_steps == (0, 1) and all(type(k) is int for k in result.adapt_steps)
        assert set(result.returns) == {0, 1}
    assert MetaEvalCallback(adapt_steps=np.array([0, 1])).adapt_steps == (0, 1)
    for bad, message in [
        (np.array([0.0, 1.0]), r"adapt_steps must be a non-negative integer, got 0.0 \(float\)"),
        (np.array([0, -1]), "adapt_steps must be a non-negative integer, got -1"),
        (np.array([], dtype=int), "adapt_steps must be a non-empty sequence"),
        (np.array([[0, 1]]), "adapt_steps must be a non-empty sequence"),
        (np.int64(1), "adapt_steps must be a non-empty sequence"),
        ("01", "adapt_steps must be a non-empty sequence"),
    ]:
        with pytest.raises(ValueError, match=message):
            evaluate_adaptation(model, adapt_steps=bad, **kwargs)


def _fixed_rounds(n_rounds: int, n_tasks: int = 2, seed: int = 0) -> list[list[list[Episode]]]:
    """``rounds[k][task]``: two made-up Navigation2D episodes of different lengths per task and round."""
    rng = np.random.default_rng(seed)
    rounds = []
    for _ in range(n_rounds):
        rounds.append([])
        for _ in range(n_tasks):
            lengths = rng.integers(3, 8, size=2)
            rounds[-1].append(
                [
                    Episode(
                        rng.uniform(-0.5, 0.5, (n, 2)).astype(np.float32),
                        rng.normal(size=(n, 2)).astype(np.float32),
                        -rng.uniform(0, 1, n).astype(np.float32),
                        False,
                    )
                    for n in lengths
                ]
            )
    return rounds


def _explicit_steps(model, rounds, step_sizes):
    """Plain SGD steps from θ, ``θ ← θ − step_sizes[k][name] ∇ Σᵢ −mean(log π_θᵢ(a|s) Âᵢ)`` on round ``k``'s episodes."""
    functional = model.functional
    adapted, shared = functional.split(functional.parameters())
    shared = {name: value.detach() for name, value in shared.items()}
    current = stack_parameters({name: value.detach() for name, value in adapted.items()}, len(rounds[0]))
    for episodes, sizes in zip(rounds, step_sizes):
        batch = EpisodeBatch.from_episodes(episodes, model.device).compute_advantages(
            model.gamma, model.gae_lambda, model.normalize_advantage, model.baseline_reg
        )
        current = {name: value.detach().requires_grad_(True) for name, value in current.items()}
        dist = functional.distribution_params(current, shared, batch.flat_observations())
        log_prob = functional.log_prob(dist, batch.flat_actions())
        loss = policy_gradient_surrogate(log_prob, batch.flat(batch.advantages), batch.flat(batch.mask)).sum()
        grads = th.autograd.grad(loss, list(current.values()))
        current = {name: value - sizes[name] * grad for (name, value), grad in zip(current.items(), grads)}
    return {name: value.detach() for name, value in current.items()}


def _assert_steps(model, rounds, sizes_per_step, inner_lr=None, not_sizes=None):
    """``adapt_to_episodes(rounds)`` is the explicit chain at ``sizes_per_step`` (and not at ``not_sizes``)."""
    adapted = model.adapt_to_episodes(rounds, inner_lr=inner_lr).adapted
    names = model.functional.adapted_names
    as_dicts = [size if isinstance(size, dict) else {name: size for name in names} for size in sizes_per_step]
    expected = _explicit_steps(model, rounds, as_dicts)
    assert adapted.keys() == expected.keys()
    for name in expected:
        th.testing.assert_close(adapted[name], expected[name], msg=lambda text, name=name: f"{name}: {text}")
    if not_sizes is not None:
        other = _explicit_steps(model, rounds, [{name: size for name in names} for size in not_sizes])
        assert any(not th.allclose(adapted[name], other[name]) for name in names)


@pytest.mark.parametrize("algo", [MetaTRPO, MetaPPO])
def test_adapt_to_episodes_steps_at_alpha_then_half_alpha(algo):
    model = make_model(algo, inner_lr=0.3)
    _assert_steps(model, _fixed_rounds(2), [0.3, 0.15], not_sizes=[0.3, 0.3])
    _assert_steps(model, _fixed_rounds(1, seed=1), [0.3])


def test_adapt_to_episodes_with_test_inner_lr_and_a_calls_own_step_sizes():
    model = make_model(inner_lr=0.3, test_inner_lr=[0.2, 0.05])
    rounds = _fixed_rounds(3)
    _assert_steps(model, rounds, [0.2, 0.05, 0.05], not_sizes=[0.3, 0.15, 0.15])
    _assert_steps(model, rounds[:2], [0.4, 0.1], inner_lr=[0.4, 0.1], not_sizes=[0.2, 0.05])


def test_adapt_to_episodes_with_learned_step_sizes():
    model = make_model(inner_lr=0.1, inner_steps=2, learn_inner_lr=True)
    names = model.inner_step_sizes.names
    learned = np.array([[0.02 + 0.03 * i for i in range(len(names))], [0.2 - 0.02 * i for i in range(len(names))]])
    with th.no_grad():
        model.inner_step_sizes.log_lrs.copy_(th.as_tensor(np.log(learned)))
    per_step = [{name: float(learned[k, i]) for i, name in enumerate(names)} for k in range(2)]
    # a third step reuses the last learned sizes, not halved
    _assert_steps(model, _fixed_rounds(3), [*per_step, per_step[1]], not_sizes=[0.1, 0.1, 0.05])
