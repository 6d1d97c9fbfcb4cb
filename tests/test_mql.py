"""MQL: history windows, propensity/ESS, tasks per episode, save/load, seeding, adaptation, bad input."""

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import sb3_meta
from sb3_meta.common.callbacks import MetaEvalCallback
from sb3_meta.common.evaluation import evaluate_adaptation
from sb3_meta.common.meta_learner import run_meta_test
from sb3_meta.common.tasks import FiniteTaskDistribution, GoalTask, MetaEnvMixin
from sb3_meta.mql import (
    MQL,
    ContextReplayBuffer,
    MQLAdaptation,
    effective_sample_size,
    fit_logistic_regression,
    propensity_weights,
    proximal_coefficient,
)

th.set_num_threads(1)
TINY = {"net_arch": [16]}
ADAPT = {"adaptation_new_steps": 4, "adaptation_meta_steps": 4, "batch_size": 16}


def navigation_model(seed=0, n_envs=2, horizon=20, **kwargs):
    env = sb3_meta.Navigation2DEnv(n_envs=n_envs, seed=seed, max_episode_steps=horizon)
    options = {"policy_kwargs": TINY, "history_length": 4, "context_size": 4, "learning_starts": 40, "seed": seed, **ADAPT}
    options.update(kwargs)
    return MQL("MlpPolicy", env, **options)


@pytest.fixture(scope="module")
def trained():
    return navigation_model().learn(200)


def parameters(model):
    return {k: v.detach().clone() for k, v in model.policy.state_dict().items()}


def assert_same_parameters(a, b):
    assert a.keys() == b.keys()
    for name in a:
        assert th.equal(a[name], b[name]), name


# History windows
def naive_windows(records, size, n_added, length):
    """History windows by walking back through each episode's stored transitions (a reference, not fast)."""
    alive = [r for r in records if r["serial"] > n_added - size - 1]
    by_key = {(r["env"], r["episode"], r["step"]): r for r in alive}
    windows = {}
    for r in alive:
        elements = []
        for i in range(r["step"] - length + 1, r["step"] + 1):
            current = by_key.get((r["env"], r["episode"], i))
            previous = by_key.get((r["env"], r["episode"], i - 1))
            if current is None:
                elements.append(np.zeros_like(np.concatenate([r["action"], [0.0], r["obs"]])))
                continue
            prev_part = (
                np.concatenate([previous["action"], [previous["reward"]]]) if previous else np.zeros(len(r["action"]) + 1)
            )
            elements.append(np.concatenate([prev_part, current["obs"]]))
        last = np.concatenate([r["action"], [r["reward"]], r["next_obs"]])
        windows[(r["serial"] % size, r["env"])] = (np.array(elements), np.array([*elements[1:], last]))
    return windows


@pytest.mark.parametrize("size", [400, 37])  # 37: wraps around and overwrites episodes' beginnings
@pytest.mark.parametrize("length", [1, 5])
def test_history_windows_match_naive_reference(size, length):
    rng = np.random.default_rng(0)
    obs_space, act_space = spaces.Box(-5, 5, (3,), np.float32), spaces.Box(-1, 1, (2,), np.float32)
    n_envs = 2
    buffer = ContextReplayBuffer(size * n_envs, obs_space, act_space, "cpu", n_envs=n_envs, history_length=length)
    records, step, episode = [], np.zeros(n_envs, int), np.zeros(n_envs, int)
    obs = rng.normal(size=(n_envs, 3)).astype(np.float32)
    for serial in range(120):
        action = rng.uniform(-1, 1, (n_envs, 2)).astype(np.float32)
        reward = rng.normal(size=n_envs).astype(np.float32)
        next_obs = rng.normal(size=(n_envs, 3)).astype(np.float32)
        done = rng.random(n_envs) < 0.15
        buffer.add(obs, next_obs, action, reward, done, [{} for _ in range(n_envs)])
        for e in range(n_envs):
            records.append(
                dict(
                    serial=serial,
                    env=e,
                    episode=episode[e],
                    step=step[e],
                    obs=obs[e],
                    action=action[e],
                    reward=reward[e],
                    next_obs=next_obs[e],
                )
            )
        step = np.where(done, 0, step + 1)
        episode = episode + done
        obs = np.where(done[:, None], rng.normal(size=(n_envs, 3)), next_obs).astype(np.float32)
    reference = naive_windows(records, size, 120, length)
    positions = np.array([k[0] for k in reference])
    envs = np.array([k[1] for k in reference])
    windows, next_windows = buffer.histories(positions, envs)
    for k, key in enumerate(reference):
        np.testing.assert_allclose(windows[k], reference[key][0], atol=1e-6)
        np.testing.assert_allclose(next_windows[k], reference[key][1], atol=1e-6)
    np.testing.assert_array_equal(next_windows[:, :-1], windows[:, 1:])  # the next window is the shifted one
    first_steps = buffer.episode_steps[positions, envs] == 0
    assert first_steps.any()
    assert not windows[first_steps, :-1].any()  # zero padding at an episode's start: nothing of the previous one
    np.testing.assert_array_equal(windows[first_steps, -1, :3], 0.0)  # a_{-1} = 0, r_{-1} = 0


def test_history_windows_are_normalized_like_the_transitions():
    obs_space, act_space = spaces.Box(-5, 5, (3,), np.float32), spaces.Box(-1, 1, (2,), np.float32)
    buffer = ContextReplayBuffer(50, obs_space, act_space, "cpu", history_length=4)
    rng = np.random.default_rng(1)
    for step in range(30):
        obs, next_obs = rng.normal(size=(2, 1, 3)).astype(np.float32)
        buffer.add(obs, next_obs, rng.uniform(-1, 1, (1, 2)), rng.normal(size=1), np.array([step % 7 == 6]), [{}])
    normalizer = VecNormalize(DummyVecEnv([lambda: gym.make("Pendulum-v1")]), gamma=0.9)
    normalizer.observation_space = obs_space  # only its statistics are used
    normalizer.obs_rms.mean, normalizer.obs_rms.var = np.array([1.0, -2.0, 0.5]), np.array([4.0, 0.25, 9.0])
    normalizer.ret_rms.var = np.array(16.0)
    positions, envs = np.arange(30), np.zeros(30, dtype=int)
    raw, raw_next = buffer.histories(positions, envs)
    normalized, normalized_next = buffer.histories(positions, envs, normalizer)
    for window, reference in ((normalized, raw), (normalized_next, raw_next)):
        padding = ~reference.any(axis=-1)  # elements before an episode's start stay zero
        np.testing.assert_array_equal(window[padding], 0.0)
        has_obs = ~padding & reference[..., 3:].any(axis=-1)
        np.testing.assert_allclose(window[..., 3:][has_obs], normalizer.normalize_obs(reference[..., 3:][has_obs]), atol=1e-5)
        np.testing.assert_allclose(window[..., 2], normalizer.normalize_reward(reference[..., 2]), atol=1e-6)
        np.testing.assert_array_equal(window[..., :2], reference[..., :2])  # actions are not normalized


def test_buffer_memory_does_not_grow_with_history_length():
    obs_space, act_space = spaces.Box(-1, 1, (17,), np.float32), spaces.Box(-1, 1, (6,), np.float32)

    def nbytes(length):
        buffer = ContextReplayBuffer(1000, obs_space, act_space, "cpu", history_length=length)
        return sum(v.nbytes for v in vars(buffer).values() if isinstance(v, np.ndarray))

    assert nbytes(1) == nbytes(100)


def test_online_history_matches_buffer(trained):
    buffer = trained.replay_buffer
    last = (buffer.pos - 1) % buffer.buffer_size
    for env_index in range(trained.n_envs):
        data = buffer.samples_at(np.array([last]), np.array([env_index]))
        if buffer.dones[last, env_index]:
            expected = trained.policy.initial_history(trained._last_obs[env_index : env_index + 1])[0]
        else:
            expected = data.next_histories[0].numpy()
        np.testing.assert_allclose(trained._history[env_index], expected, atol=1e-6)


def test_one_task_per_episode_with_auto_reset():
    env = sb3_meta.HalfCheetahVelEnv(n_envs=2, seed=0, max_episode_steps=15, n_train_tasks=6, n_test_tasks=2)
    model = MQL("MlpPolicy", env, policy_kwargs=TINY, history_length=3, context_size=3, learning_starts=200, seed=0)

    class CheckTask(BaseCallback):
        checked = 0

        def _on_step(self):
            tasks = self.model.seen_tasks
            for i, info in enumerate(self.locals["infos"]):
                assert info["target_velocity"] == pytest.approx(tasks[self.model._env_task_ids[i]].velocity)
                self.checked += 1
            return True

    callback = CheckTask()
    model.learn(90, callback=callback)
    assert callback.checked == 90
    buffer = model.replay_buffer
    ids, steps = buffer.task_ids[: buffer.pos, 0], buffer.episode_steps[: buffer.pos, 0]
    starts = np.flatnonzero(steps == 0)
    assert len(starts) == 3
    for begin, end in zip(starts, [*starts[1:], len(ids)]):
        assert len(set(ids[begin:end])) == 1  # one task per episode


# Propensity, ESS, λ
def test_logistic_regression_recovers_the_log_odds():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(0.0, 1.0, 20000), rng.normal(1.0, 1.0, 20000)])[:, None]
    y = np.concatenate([np.zeros(20000), np.ones(20000)])
    classifier = fit_logistic_regression(x, y, reg=1e-6)
    assert classifier.converged
    grid = np.linspace(-1, 2, 7)[:, None]
    np.testing.assert_allclose(classifier.logits(grid), grid[:, 0] - 0.5, atol=0.06)  # true log-odds: x - 1/2


def test_ess_known_values():
    assert effective_sample_size(np.ones(10)) == pytest.approx(1.0)
    assert effective_sample_size(np.array([1.0, 0, 0, 0])) == pytest.approx(0.25)
    assert effective_sample_size(np.zeros(5)) == 0.0
    assert proximal_coefficient(0.3) == pytest.approx(0.7)


@pytest.mark.parametrize("shift, ess_range", [(0.0, (0.9, 1.0)), (4.0, (0.0, 0.3))])
def test_propensity_ess_and_lambda(shift, ess_range):
    rng = np.random.default_rng(1)
    train = rng.normal(0.0, 1.0, (500, 4))
    new = rng.normal(0.0, 1.0, (200, 4)) + np.array([shift, 0, 0, 0])
    classifier = fit_logistic_regression(np.concatenate([new, train]), np.r_[np.ones(200), np.zeros(500)])
    beta = propensity_weights(classifier, train, 200, 500, clip=1.0)
    ess = effective_sample_size(beta)
    assert ess_range[0] <= ess <= ess_range[1]
    assert beta.min() >= 0.0 and beta.max() <= 1.0
    assert proximal_coefficient(ess) == pytest.approx(1 - ess)
    if shift == 0.0:
        assert proximal_coefficient(ess) < 0.1
    unclipped = propensity_weights(classifier, train, 200, 500, clip=None)
    np.testing.assert_allclose(np.minimum(unclipped, 1.0), beta)


def test_logistic_regression_bad_input():
    with pytest.raises(ValueError, match="both classes"):
        fit_logistic_regression(np.zeros((4, 2)), np.ones(4))


# Save/load, seeds, adaptation
def test_save_load_round_trip(trained, tmp_path):
    obs = np.random.default_rng(0).normal(size=(3, 2)).astype(np.float32)
    history = np.random.default_rng(1).normal(size=(3, 4, 5)).astype(np.float32)
    trained.save(tmp_path / "meta")
    loaded = MQL.load(tmp_path / "meta", env=trained.env)
    np.testing.assert_array_equal(trained.predict(obs, state=(history,))[0], loaded.predict(obs, state=(history,))[0])
    assert_same_parameters(parameters(trained), parameters(loaded))
    assert str(trained.actor.optimizer.state_dict()) == str(loaded.actor.optimizer.state_dict())

    adapted = trained.adapt().model
    adapted.save(tmp_path / "adapted")
    loaded_adapted = MQL.load(tmp_path / "adapted", env=trained.env)
    assert loaded_adapted.is_adapted
    np.testing.assert_array_equal(adapted.predict(obs, state=(history,))[0], loaded_adapted.predict(obs, state=(history,))[0])
    for name in adapted.theta_meta.state_dict():
        assert th.equal(adapted.theta_meta.state_dict()[name], loaded_adapted.theta_meta.state_dict()[name])
    assert str(adapted.critic.optimizer.state_dict()) == str(loaded_adapted.critic.optimizer.state_dict())
    with pytest.raises(RuntimeError, match="load_replay_buffer"):
        loaded.adapt()  # SB3 does not save the replay buffer with the model
    trained.save_replay_buffer(tmp_path / "buffer")
    loaded.load_replay_buffer(tmp_path / "buffer")
    loaded.adapt()


def test_seeds_reproduce():
    a, b = navigation_model(seed=3).learn(120), navigation_model(seed=3).learn(120)
    assert_same_parameters(parameters(a), parameters(b))
    c = navigation_model(seed=4).learn(120)
    assert not all(th.equal(v, parameters(c)[k]) for k, v in parameters(a).items())


def test_adaptation_leaves_meta_model_untouched(trained):
    before = parameters(trained)
    optimizer_state = str(trained.critic.optimizer.state_dict())
    size, n_updates = trained.replay_buffer.size(), trained._n_updates
    policy = trained.adapt(task=trained.env.sample_tasks(1, split="test", seed=0)[0])
    adapted = policy.model
    assert_same_parameters(before, parameters(trained))
    assert str(trained.critic.optimizer.state_dict()) == optimizer_state
    assert trained.replay_buffer.size() == size and trained._n_updates == n_updates
    assert not trained.is_adapted and adapted.is_adapted
    assert adapted.replay_buffer is not trained.replay_buffer
    assert not all(th.equal(v, parameters(adapted)[k]) for k, v in before.items())
    info = adapted.adaptation_info
    assert 0.0 <= info["ess"] <= 1.0 and info["proximal_coef"] == pytest.approx(1 - info["ess"])
    assert info["beta_max"] <= trained.beta_clip
    # θ_meta is the meta-trained model's parameters
    for name, param in trained.actor.named_parameters():
        assert th.equal(adapted.theta_meta.get(f"actor.{name}"), param)
    trained.learn(20, reset_num_timesteps=False)  # training goes on after adapting on the training env


def test_mql_adaptation_is_an_object_over_the_model(trained):
    """``MQLAdaptation(model)`` is what ``adapt_to_episodes`` runs: same seeds, same adapted model; the model is kept."""
    run = run_meta_test(trained, trained.env, trained.env.sample_tasks(1, split="test", seed=0), 0)
    episodes = run.rounds[0][0]
    before = parameters(trained)
    th.manual_seed(0), np.random.seed(0)
    by_object = MQLAdaptation(trained).adapted_model(episodes)
    th.manual_seed(0), np.random.seed(0)
    by_contract = trained.adapt_to_episodes(run.rounds).models[0]
    assert by_object is not trained and by_object.is_adapted and not trained.is_adapted
    assert_same_parameters(parameters(by_object), parameters(by_contract))
    assert_same_parameters(before, parameters(trained))
    td3_context = navigation_model(adaptation=False)
    assert MQLAdaptation(td3_context).adapted_model(episodes) is td3_context  # TD3-context does not adapt


def test_fixed_proximal_coefficient(trained):
    model = copy.copy(trained)  # the module-scoped model stays as it is
    model.proximal_coef = 0.5
    assert model.adapt().model.adaptation_info["proximal_coef"] == 0.5
    assert trained.proximal_coef is None


def _flat_distance(module, reference):
    """``‖θ − θ_meta‖²`` by hand: the flattened parameters of ``module`` against those of ``reference``."""
    theta = th.cat([p.detach().flatten() for p in module.parameters()])
    theta_meta = th.cat([p.detach().flatten() for p in reference.parameters()])
    return float((theta - theta_meta).pow(2).sum())


def test_proximal_term_of_the_adaptation_loss(trained):
    """A step with λ has the losses of the same step without it plus λ‖θ − θ_meta‖² (θ_meta: the meta-trained model)."""
    adapted = trained.adapt().model
    distances = {
        "critic": _flat_distance(adapted.critic, trained.critic),
        "actor": _flat_distance(adapted.actor, trained.actor),
    }
    assert min(distances.values()) > 0  # the new-task steps moved both away from θ_meta
    data = trained.replay_buffer.sample(32)
    weights = th.as_tensor(np.random.default_rng(0).uniform(0.5, 2.0, size=(32, 1)), dtype=th.float32)
    lam, losses = 0.7, {}
    for proximal in (lam, 0.0):
        model = copy.deepcopy(adapted, {id(adapted.env): adapted.env, id(trained.replay_buffer): trained.replay_buffer})
        for group in model.critic.optimizer.param_groups:
            group["lr"] = 0.0  # the actor's loss then sees the same critic in both steps
        model._n_updates = model.policy_delay - 1  # this step updates the actor too
        th.manual_seed(0)  # the same target-policy noise
        losses[proximal] = model._gradient_step(data, weights, proximal)
    (critic, actor), (plain_critic, plain_actor) = losses[lam], losses[0.0]
    assert critic - plain_critic == pytest.approx(lam * distances["critic"], rel=1e-4)
    assert actor - plain_actor == pytest.approx(lam * distances["actor"], rel=1e-4)


def test_large_proximal_coefficient_keeps_the_adapted_model_near_theta_meta(trained):
    distances = {}
    for lam in (0.0, 1000.0):
        model = copy.copy(trained)  # the module-scoped model stays as it is
        model.proximal_coef, model.adaptation_meta_steps = lam, 20
        th.manual_seed(0)
        adapted = model.adapt().model
        assert adapted.adaptation_info["proximal_coef"] == lam
        distances[lam] = {name: _flat_distance(getattr(adapted, name), getattr(trained, name)) for name in ("critic", "actor")}
    for name in ("critic", "actor"):
        assert distances[1000.0][name] < 0.5 * distances[0.0][name], (name, distances)


def test_evaluate_adaptation_and_callback(trained):
    result = evaluate_adaptation(trained, trained.env, n_tasks=3, adapt_steps=(0, 1), seed=0)
    assert result.returns[0].shape == (3,) and result.returns[1].shape == (3,)
    td3_context = navigation_model(adaptation=False)
    callback = MetaEvalCallback(n_tasks=2, adapt_steps=(0, 1), eval_freq=1000, verbose=0)
    td3_context.learn(60, callback=callback)
    assert len(callback.results) == 2
    assert td3_context.adapt().model is td3_context


def test_plain_td3_anchor_without_context():
    model = navigation_model(use_context=False).learn(60)
    assert model.actor.context_encoder is None and model.replay_buffer.history_length == 0
    adapted = model.adapt().model  # propensity on observations
    assert adapted.adaptation_info["n_new_transitions"] > 0
    assert not all(th.equal(v, parameters(adapted)[k]) for k, v in parameters(model).items())


# Bad input
class DiscreteMetaEnv(MetaEnvMixin, gym.Env):
    observation_space = spaces.Box(-1, 1, (2,), np.float32)
    action_space = spaces.Discrete(3)

    def __init__(self):
        self.task_distribution = FiniteTaskDistribution([GoalTask((0.0,))], [GoalTask((1.0,))], GoalTask)
        self._init_task()

    def reset(self, *, seed=None, options=None):
        return np.zeros(2, np.float32), {}

    def step(self, action):
        return np.zeros(2, np.float32), 0.0, True, False, {}


def test_bad_input(trained):
    with pytest.raises(TypeError, match="MetaEnv"):
        MQL("MlpPolicy", gym.make("Pendulum-v1"))
    with pytest.raises(ValueError, match="continuous"):
        MQL("MlpPolicy", DummyVecEnv([DiscreteMetaEnv]))
    for length in (0, -3, 2.5):
        with pytest.raises(ValueError, match="history_length"):
            navigation_model(history_length=length)
    with pytest.raises(RuntimeError, match="learn"):
        navigation_model().adapt()
    with pytest.raises(ValueError, match="ContextReplayBuffer"):
        navigation_model(replay_buffer_class=sb3_meta.mql.mql.ReplayBuffer)


def test_fused_contexts_equal_separate_encoders():
    from sb3_meta.mql.policies import ContextEncoder, fused_contexts

    th.manual_seed(0)
    encoders = [ContextEncoder(5, 3), ContextEncoder(5, 4)]
    history = th.randn(6, 7, 5)
    fused = fused_contexts(encoders, history)
    for encoder, z in zip(encoders, fused):
        th.testing.assert_close(z, encoder(history), rtol=1e-5, atol=1e-6)
    (fused[0].sum() + 2 * fused[1].sum()).backward()
    for scale, encoder in zip((1, 2), encoders):
        expected = th.autograd.grad(scale * encoder(history).sum(), list(encoder.gru.parameters()))
        for parameter, grad in zip(encoder.gru.parameters(), expected):
            th.testing.assert_close(parameter.grad, grad, rtol=1e-5, atol=1e-6)


def _gru_weights(input_size: int, units: int, seed: int = 0) -> list[th.Tensor]:
    gru = th.nn.GRU(input_size, units, batch_first=True)
    th.manual_seed(seed)
    for weight in gru.parameters():  # larger than the default init, so that the gates saturate in places
        weight.data.uniform_(-1.0, 1.0)
    return [gru.weight_ih_l0, gru.weight_hh_l0, gru.bias_ih_l0, gru.bias_hh_l0]


@pytest.mark.parametrize("batch, steps, units", [(256, 20, 15), (7, 1, 3), (1, 5, 30), (33, 9, 4), (3, 4, 1)])
def test_native_gru_equals_nn_gru(batch, steps, units):
    import shutil

    from sb3_meta.mql import native_gru

    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: the kernel is not built here (nn.GRU runs instead)")
    assert native_gru.available()
    weights = _gru_weights(6, units)
    history = (2 * th.randn(batch, steps, 6)).requires_grad_()
    reference = native_gru._reference(history, *weights)
    native = native_gru.gru_final_hidden(history, *weights, backend="native")
    assert native.grad_fn is not None and type(native.grad_fn).__name__ == "_GRUBackward"
    th.testing.assert_close(native, reference, rtol=1e-5, atol=1e-6)
    upstream = th.randn_like(reference)
    expected = th.autograd.grad(reference, [history, *weights], grad_outputs=upstream)
    kept = upstream.clone()
    got = th.autograd.grad(native, [history, *weights], grad_outputs=upstream)
    assert th.equal(upstream, kept)  # the kernel's backward works on its own copy of the incoming gradient
    for name, a, b in zip(["history", "weight_ih", "weight_hh", "bias_ih", "bias_hh"], got, expected):
        # Adam's first steps are about lr * sign(gradient): rounding differences between the two GRUs stay
        # ~1e-5 after 3 steps (they then grow, ~5e-4 after 30), a wrong gradient moves parameters by ~lr = 1e-3
        th.testing.assert_close(a, b, rtol=0, atol=2e-4, msg=lambda text, name=name: f"{name}: {text}")


def test_native_gru_nan_and_fallbacks():
    from sb3_meta.mql import native_gru

    weights = _gru_weights(4, 5)
    history = th.randn(8, 6, 4)
    # a non-contiguous window (every other step of a longer one) gives what its contiguous copy gives
    longer = th.randn(8, 12, 4)
    th.testing.assert_close(
        native_gru.gru_final_hidden(longer[:, ::2], *weights, backend="native"),
        native_gru._reference(longer[:, ::2].contiguous(), *weights),
    )
    # wrong shapes are refused before any pointer reaches the kernel
    short_hh, narrow_ih, short_bias = weights[1][:-1], weights[0][:, :3], weights[3][:6]
    for bad in ([weights[0], short_hh, *weights[2:]], [narrow_ih, *weights[1:]], [*weights[:3], short_bias]):
        with pytest.raises(ValueError, match="gru_final_hidden needs"):
            native_gru.gru_final_hidden(history, *bad, backend="native")
    history[3, 2, 1] = float("nan")
    hidden = native_gru.gru_final_hidden(history, *weights, backend="native")
    assert th.isnan(hidden[3]).all() and th.isfinite(hidden[[0, 1, 2, 4, 5, 6, 7]]).all()
    # gradients only where asked (here: the recurrent weight alone), and none through a no-grad call
    weight_hh = weights[1]
    (grad,) = th.autograd.grad(native_gru.gru_final_hidden(history[:3], *weights, backend="native").sum(), [weight_hh])
    assert grad.shape == weight_hh.shape and th.isfinite(grad).all()
    with th.no_grad():
        assert native_gru.gru_final_hidden(history, *weights, backend="native").grad_fn is None
    # float64 runs nn.GRU (and second-order gradients work there)
    doubles = [w.detach().double().requires_grad_() for w in weights]
    out = native_gru.gru_final_hidden(history[:3].double(), *doubles, backend="native")
    assert out.dtype == th.float64 and out.grad_fn is not None and type(out.grad_fn).__name__ != "_GRUBackward"
    assert th.autograd.gradcheck(
        lambda *w: native_gru.gru_final_hidden(history[:2, :3].double(), *w, backend="native"), doubles
    )


@pytest.mark.parametrize("setting", ["default", "no compiler"])
def test_native_gru_falls_back_to_nn_gru(setting, tmp_path):
    """By default nothing is compiled and nn.GRU runs; asked for, the kernel falls back to nn.GRU without a compiler."""
    import os
    import subprocess
    import sys

    backend = "torch" if setting == "default" else "native"
    code = (
        "import warnings, torch as th; warnings.simplefilter('always')\n"
        "from sb3_meta.mql import native_gru\n"
        "gru = th.nn.GRU(3, 4, batch_first=True); x = th.randn(5, 6, 3)\n"
        "w = [gru.weight_ih_l0, gru.weight_hh_l0, gru.bias_ih_l0, gru.bias_hh_l0]\n"
        f"assert th.equal(native_gru.gru_final_hidden(x, *w, backend={backend!r}), gru(x)[1][0])\n"
        "from sb3_meta.mql import ContextEncoder\n"
        f"e = ContextEncoder(3, 4) if {backend!r} == 'torch' else ContextEncoder(3, 4, gru_backend={backend!r})\n"
        "assert th.equal(e(x), e.gru(x)[1][0])\n"
        "print(native_gru._library.cache_info().currsize)\n"
        f"assert {backend!r} == 'torch' or not native_gru.available()"
    )
    env = {k: v for k, v in os.environ.items() if k != "SB3_META_NATIVE_GRU"}
    env["SB3_META_CACHE_DIR"] = str(tmp_path)
    if setting == "no compiler":
        env["CC"] = str(tmp_path / "no-such-cc")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ("0" if setting == "default" else "1")  # by default, no attempt to build the kernel
    assert ("could not use the GRU kernel" in out.stderr) == (setting == "no compiler")
    assert not list(tmp_path.iterdir())


def test_mql_updates_equal_with_and_without_the_gru_kernel(monkeypatch):
    """The same gradient steps from the same state give the same networks whether the kernel or nn.GRU runs
    (fused target encoders, the actor step's detached critic context, weights to every encoder)."""
    from sb3_meta.mql import native_gru

    model = navigation_model(history_length=6, context_size=5, gru_backend="native").learn(120)
    optimizers = (model.actor.optimizer, model.critic.optimizer)
    start = (copy.deepcopy(model.policy.state_dict()), [copy.deepcopy(o.state_dict()) for o in optimizers], model._n_updates)
    results = []
    for kernel in (True, False):
        if not kernel:  # back to the same state, then the same steps through nn.GRU
            monkeypatch.setattr(native_gru, "_library", lambda: None)
            model.policy.load_state_dict(start[0])
            for optimizer, state in zip(optimizers, start[1]):
                optimizer.load_state_dict(copy.deepcopy(state))
            model._n_updates = start[2]
        np.random.seed(3)
        th.manual_seed(3)
        model.train(gradient_steps=3, batch_size=32)
        results.append(parameters(model))
    assert not native_gru.available()  # the second run really ran nn.GRU
    assert any(not th.equal(a, b) for a, b in zip(start[0].values(), results[0].values()))  # the steps moved them
    for (name, a), b in zip(results[0].items(), results[1].values()):
        # Adam's first steps are about lr * sign(gradient): rounding differences between the two GRUs stay
        # ~1e-5 after 3 steps (they then grow, ~5e-4 after 30), a wrong gradient moves parameters by ~lr = 1e-3
        th.testing.assert_close(a, b, rtol=0, atol=2e-4, msg=lambda text, name=name: f"{name}: {text}")
