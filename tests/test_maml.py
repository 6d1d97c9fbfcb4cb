"""MetaTRPO / MetaPPO: gradients, ANIL, learned step sizes, save/load, seeding, learning, bad input."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_meta
from sb3_meta.common.evaluation import evaluate_adaptation
from sb3_meta.common.maml.inner_loop import inner_loop, old_distributions
from sb3_meta.common.meta_learner import run_meta_test
from sb3_meta.maml import MetaPPO, MetaTRPO

th.set_num_threads(1)
TINY = {"net_arch": [8]}


def tiny_model(algo=MetaTRPO, n_envs=4, horizon=10, **kwargs):
    env = sb3_meta.Navigation2DEnv(n_envs=n_envs, seed=0, max_episode_steps=horizon)
    options = {"meta_batch_size": 2, "episodes_per_task": 2, "policy_kwargs": TINY, "seed": 0}
    options.update(kwargs)
    return algo("MlpPolicy", env, **options)


def sampled_batches(model):
    model._env_time = model._collect_time = 0.0
    return model._collect_iteration(model.env.sample_tasks(model.meta_batch_size, seed=1))


def to_double(model, batches, chain):
    model.policy.double()
    model.inner_step_sizes.double()
    for batch in batches:
        for name in ("observations", "actions", "rewards", "mask", "advantages"):
            setattr(batch, name, getattr(batch, name).double())
    return [{k: v.double() for k, v in step.items()} for step in chain]


def meta_objective(model, batches, old_dists):
    chain, shared = model._inner_loop(dict(model.functional.parameters()), batches[:-1], create_graph=True)
    return model.outer_objective(chain, shared, batches, old_dists)[0]


@pytest.mark.parametrize("inner_steps", [1, 2])
def test_second_order_meta_gradient_matches_finite_differences(inner_steps):
    model = tiny_model(inner_steps=inner_steps, inner_lr=0.5)
    batches, chain = sampled_batches(model)
    chain = to_double(model, batches, chain)
    old = old_distributions(model.functional, batches, chain)
    params = model.meta_parameters()
    gradient = th.autograd.grad(meta_objective(model, batches, old), params)
    rng = np.random.default_rng(0)
    for index in rng.choice(len(params), size=min(4, len(params)), replace=False):
        param, grad = params[index], gradient[index]
        for flat in rng.choice(param.numel(), size=min(3, param.numel()), replace=False):
            eps = 1e-6
            with th.no_grad():
                original = param.view(-1)[flat].item()
                param.view(-1)[flat] = original + eps
                plus = meta_objective(model, batches, old).item()
                param.view(-1)[flat] = original - eps
                minus = meta_objective(model, batches, old).item()
                param.view(-1)[flat] = original
            numeric = (plus - minus) / (2 * eps)
            assert grad.view(-1)[flat].item() == pytest.approx(numeric, rel=1e-4, abs=1e-7)


def test_first_order_differs_from_second_order():
    model = tiny_model(inner_lr=0.5)
    batches, chain = sampled_batches(model)
    old = old_distributions(model.functional, batches, chain)
    params = model.meta_parameters()
    second = th.cat([g.reshape(-1) for g in th.autograd.grad(meta_objective(model, batches, old), params)])
    model.first_order = True
    first = th.cat([g.reshape(-1) for g in th.autograd.grad(meta_objective(model, batches, old), params)])
    assert not th.allclose(first, second, rtol=1e-3, atol=1e-6)
    assert th.nn.functional.cosine_similarity(first, second, dim=0) > 0  # close, but not equal


def test_kl_hessian_vector_product_matches_double_backward():
    from sb3_contrib.common.utils import flat_grad

    for adapt in ("all", "head"):
        model = tiny_model(adapt_layers=adapt, inner_steps=2, learn_inner_lr=True, inner_loss_weights=[0.4, 0.6])
        model.cg_damping = 0.0
        batches, chain = sampled_batches(model)
        chain = to_double(model, batches, chain)
        old = old_distributions(model.functional, batches, chain)
        params = model.meta_parameters()
        new_chain, shared = model._inner_loop(dict(model.functional.parameters()), batches[:-1], create_graph=True)
        _, kl = model.outer_objective(new_chain, shared, batches, old)
        grad_kl = flat_grad(kl, params, create_graph=True, retain_graph=True)
        vector = th.randn_like(grad_kl)
        reference = flat_grad(grad_kl @ vector, params, retain_graph=True)
        fast = model.kl_hessian_vector_product(new_chain, shared, batches, old, params)(vector)
        th.testing.assert_close(fast, reference, rtol=1e-5, atol=1e-8)
        assert reference.abs().max() > 1e-3


def test_anil_inner_loop_leaves_the_body_untouched():
    model = tiny_model(adapt_layers="head")
    assert set(model.functional.adapted_names) == {"action_net.weight", "action_net.bias", "log_std"}
    _batches, chain = sampled_batches(model)
    assert set(chain[0]) == {"action_net.weight", "action_net.bias", "log_std"}
    theta = dict(model.functional.parameters())
    for name, value in chain[0].items():
        assert not th.allclose(value[0], theta[name])
    # MAML adapts the body as well
    maml = tiny_model(adapt_layers="all")
    _, maml_chain = sampled_batches(maml)
    assert "mlp_extractor.policy_net.0.weight" in maml_chain[0]


def test_learned_inner_lr_gets_gradients_and_survives_save_load(tmp_path):
    model = tiny_model(learn_inner_lr=True, inner_steps=2)
    batches, chain = sampled_batches(model)
    old = old_distributions(model.functional, batches, chain)
    (gradient,) = th.autograd.grad(meta_objective(model, batches, old), [model.inner_step_sizes.log_lrs])
    assert gradient.abs().sum() > 0 and gradient.shape == (2, len(model.functional.adapted_names))
    before = model.inner_step_sizes.log_lrs.detach().clone()
    model.learn(1)
    after = model.inner_step_sizes.log_lrs.detach().clone()
    assert not th.allclose(before, after)
    model.save(tmp_path / "model")
    loaded = MetaTRPO.load(tmp_path / "model.zip", env=model.env)
    th.testing.assert_close(loaded.inner_step_sizes.log_lrs.detach(), after)
    assert loaded.learn_inner_lr and loaded.inner_step_sizes.log_lrs.requires_grad


@pytest.mark.parametrize("algo", [MetaTRPO, MetaPPO])
def test_save_load_identical_predict_and_adaptation(algo, tmp_path):
    model = tiny_model(algo, adapt_layers="head", inner_lr=0.23)
    model.learn(1)
    model.save(tmp_path / "model.zip")
    loaded = algo.load(tmp_path / "model.zip", env=model.env)
    obs = np.random.default_rng(0).uniform(-0.5, 0.5, size=(16, 2)).astype(np.float32)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    task = sb3_meta.GoalTask((0.3, -0.2))
    th.manual_seed(3)
    adapted = model.adapt(task=task, n_steps=1)
    th.manual_seed(3)
    adapted_loaded = loaded.adapt(task=task, n_steps=1)
    np.testing.assert_allclose(
        adapted.predict(obs, deterministic=True)[0], adapted_loaded.predict(obs, deterministic=True)[0], atol=1e-6
    )
    assert loaded.adapt_layers == "head" and loaded.inner_lr == 0.23  # not the defaults ("all", 0.1)
    assert loaded.describe_step_sizes(2) == pytest.approx([0.23, 0.115])


def test_adapt_leaves_meta_parameters_untouched():
    model = tiny_model()
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    adapted = model.adapt(task=sb3_meta.GoalTask((0.4, 0.4)), n_steps=2)
    for key, value in model.policy.state_dict().items():
        th.testing.assert_close(value, before[key])
    obs = np.zeros((3, 2), dtype=np.float32)
    assert not np.allclose(adapted.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    single, _ = adapted.predict(np.zeros(2, dtype=np.float32))
    assert single.shape == (2,)


def test_a_training_iteration_adapts_at_the_training_step_sizes():
    """Meta-training runs the meta-test loop, but with the trained step sizes, not the test-time ones."""
    model = tiny_model(inner_steps=2, inner_lr=0.1, test_inner_lr=3.0)
    batches, chain = sampled_batches(model)
    assert len(batches) == 3 and len(chain) == 2 and model.num_timesteps == 0  # no callback: nothing counted
    theta = {k: v.detach() for k, v in model.functional.parameters().items()}
    expected, _ = inner_loop(model.functional, theta, batches[:-1], model.inner_step_sizes.step_sizes, create_graph=False)
    at_test_sizes, _ = inner_loop(model.functional, theta, batches[:-1], model._test_step_sizes(), create_graph=False)
    for step in range(2):
        for name, value in chain[step].items():
            th.testing.assert_close(value, expected[step][name])
    assert not th.allclose(chain[1]["action_net.weight"], at_test_sizes[1]["action_net.weight"])


def test_run_meta_test_hooks_count_steps_stop_and_adapt():
    model = tiny_model()
    tasks = model.env.sample_tasks(2, seed=1)
    steps, adapted_rounds = [], []

    def adapt(rounds):
        adapted_rounds.append(len(rounds))
        return model.adapt_to_episodes(rounds)

    run = run_meta_test(model, model.env, tasks, 2, on_step=lambda dones, infos: steps.append(len(dones)) or True, adapt=adapt)
    assert not run.stopped and len(run.rounds) == 3 and adapted_rounds == [1, 2]
    assert sum(steps) == 3 * 2 * 2 * 10 and run.collect_time >= run.env_time > 0  # 3 rounds, 2 tasks x 2 episodes x 10
    stopped = run_meta_test(model, model.env, tasks, 2, on_step=lambda dones, infos: False)
    assert stopped.stopped and stopped.rounds == [] and len(stopped.policies) == 1


def test_dump_logs_writes_sb3s_on_policy_keys(tmp_path):
    model = tiny_model()
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(80)
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    expected = {"time/iterations", "time/fps", "time/time_elapsed", "time/total_timesteps", "meta/post_adaptation_return"}
    assert expected <= set(header)


def test_adapt_is_only_the_method():
    env = sb3_meta.Navigation2DEnv(n_envs=2, seed=0, max_episode_steps=10)
    with pytest.raises(TypeError, match="adapt"):
        MetaTRPO("MlpPolicy", env, adapt="head")
    assert callable(tiny_model(adapt_layers="head").adapt)


def test_learn_counts_whole_meta_iterations():
    model = tiny_model(horizon=10)
    model.learn(1)
    # 2 tasks x 2 episodes x 10 steps, before and after adaptation, on 4 sub-envs: exactly one iteration
    assert model.num_timesteps == 2 * 2 * 2 * 10
    assert model._n_updates == 1
    model.learn(41, reset_num_timesteps=False)
    assert model._n_updates == 2  # reset_num_timesteps=False: 41 more steps, one more whole iteration


def test_same_seed_same_learning_curve():
    curves = []
    for _ in range(2):
        model = tiny_model(seed=5)
        returns = []
        for _ in range(3):
            model.learn(1, reset_num_timesteps=False, log_interval=None)
            returns.append(model.logger.name_to_value["meta/post_adaptation_return"])
        curves.append((returns, model.policy.state_dict()))
    assert curves[0][0] == curves[1][0]
    for key in curves[0][1]:
        th.testing.assert_close(curves[0][1][key], curves[1][1][key])


@pytest.mark.parametrize("algo", [MetaTRPO, MetaPPO])
def test_discrete_actions(algo):
    class DiscreteNavigation(sb3_meta.envs.Navigation2D):
        moves = np.array([[0.1, 0.0], [-0.1, 0.0], [0.0, 0.1], [0.0, -0.1]])

        def __init__(self):
            super().__init__(max_episode_steps=10)
            self.action_space = gym.spaces.Discrete(4)

        def step(self, action):
            return super().step(self.moves[int(action)])

    model = algo(
        "MlpPolicy", DummyVecEnv([DiscreteNavigation] * 2), meta_batch_size=2, episodes_per_task=1, policy_kwargs=TINY
    )
    model.learn(1)
    assert model.policy.action_space == gym.spaces.Discrete(4)
    adapted = model.adapt(task=sb3_meta.GoalTask((0.2, 0.2)))
    assert adapted.predict(np.zeros(2, dtype=np.float32))[0] in range(4)


def test_meta_ppo_options():
    model = tiny_model(MetaPPO, n_epochs=2, kl_coef=0.1, learn_inner_lr=True, inner_steps=2, inner_loss_weights=[1, 1])
    before = [p.detach().clone() for p in model.meta_parameters()]
    model.learn(1, log_interval=None)
    assert model.logger.name_to_value["train/n_epochs_done"] == 2
    assert any(not th.allclose(b, p) for b, p in zip(before, model.meta_parameters()))


def test_evaluate_adaptation_and_callback(tmp_path):
    from sb3_meta.common.callbacks import MetaEvalCallback

    model = tiny_model()
    result = evaluate_adaptation(model, n_tasks=3, adapt_steps=(0, 1, 2), episodes_per_task=2, seed=0)
    assert set(result.returns) == {0, 1, 2} and result.returns[0].shape == (3,)
    assert "steps" in result.table() and len(result.summary()) == 3
    again = evaluate_adaptation(model, n_tasks=3, adapt_steps=(0,), episodes_per_task=2, seed=0)
    assert again.tasks == result.tasks
    callback = MetaEvalCallback(n_tasks=2, adapt_steps=(0, 1), eval_freq=1, best_model_save_path=str(tmp_path), verbose=0)
    from stable_baselines3.common.logger import configure

    model.set_logger(configure(str(tmp_path / "logs"), ["csv"]))
    model.learn(80, callback=callback, reset_num_timesteps=False)
    assert len(callback.results) >= 2
    assert (tmp_path / "best_model.zip").exists()
    header = (tmp_path / "logs" / "progress.csv").read_text().splitlines()[0]
    assert "eval/return_1_steps" in header  # dumped at the timestep of the evaluation


def test_bad_input():
    with pytest.raises(TypeError, match="MetaEnv protocol"):
        MetaTRPO("MlpPolicy", gym.make("CartPole-v1"))
    with pytest.raises(TypeError, match="MetaEnv protocol"):
        MetaPPO("MlpPolicy", "CartPole-v1")
    for kwargs, message in [
        ({"inner_steps": 0}, "inner_steps must be a positive integer"),
        ({"inner_lr": 0.0}, "inner_lr must be a finite number > 0"),
        ({"episodes_per_task": 0}, "episodes_per_task must be a positive integer"),
        ({"meta_batch_size": 0}, "meta_batch_size must be a positive integer"),
        ({"adapt_layers": "body"}, "accepted values are 'all'"),
        ({"inner_loss_weights": [1.0, 2.0]}, "inner_loss_weights must hold 1"),
    ]:
        with pytest.raises(ValueError, match=message):
            tiny_model(**kwargs)


def test_meta_batch_larger_than_finite_split():
    pytest.importorskip("gymnasium.envs.mujoco")
    env = sb3_meta.HalfCheetahDirEnv(n_envs=1)
    with pytest.raises(ValueError, match="without replacement"):
        MetaTRPO("MlpPolicy", env, meta_batch_size=3, sample_without_replacement=True)


def test_corrupt_model_file(tmp_path):
    path = tmp_path / "broken.zip"
    path.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="zip"):
        MetaTRPO.load(path)


def test_learning_improves_post_adaptation_return():
    """A short MetaTRPO run on Navigation2D (H=20) improves the post-adaptation return clearly."""
    env = sb3_meta.Navigation2DEnv(n_envs=40, seed=0, max_episode_steps=20)
    model = MetaTRPO(
        "MlpPolicy", env, meta_batch_size=10, episodes_per_task=4, inner_lr=0.1, policy_kwargs={"net_arch": [32, 32]}, seed=0
    )
    before = evaluate_adaptation(model, n_tasks=20, adapt_steps=(0, 1), episodes_per_task=4, seed=123)
    model.learn(40 * 20 * 2 * 15)
    after = evaluate_adaptation(model, n_tasks=20, adapt_steps=(0, 1), episodes_per_task=4, seed=123)
    assert after.mean_return(1) > before.mean_return(1) + 2.5  # measured: +4 to +5 over seeds 0-2
    assert after.mean_return(1) > after.mean_return(0) + 0.5  # adaptation itself helps (measured: +2 to +3)


@pytest.mark.parametrize("adapt", ["all", "head"])
def test_batched_mlp_matches_vmap(adapt):
    """The plain-MLP fast path computes what vmap over functional_call computes, gradients included."""
    from sb3_meta.common.maml.functional import stack_parameters

    model = tiny_model(adapt_layers=adapt)
    functional = model.functional
    assert functional._mlp_layers is not None
    adapted, shared = functional.split(functional.parameters())
    stacked = {k: v + 0.1 * th.randn_like(v) for k, v in stack_parameters(adapted, 3).items()}
    obs = th.randn(3, 5, 2)
    fast, reference = functional._batched_mlp(stacked, shared, obs), functional._batched(stacked, shared, obs)
    th.testing.assert_close(fast, reference)
    params = [v for k, v in {**stacked, **shared}.items() if k != "log_std"]  # log_std is not in the mean
    th.testing.assert_close(th.autograd.grad(fast.sum(), params), th.autograd.grad(reference.sum(), params))


def test_hvp_subsample():
    model = tiny_model(meta_batch_size=4, n_envs=8, hvp_subsample=0.5)
    seen = []
    hvp = model.kl_hessian_vector_product

    def recording(chain, shared, batches, old_dists, meta_params):
        seen.append([batch.n_tasks for batch in batches])
        return hvp(chain, shared, batches, old_dists, meta_params)

    model.kl_hessian_vector_product = recording
    model.learn(1, log_interval=None)
    assert seen == [[2, 2]]  # half of the 4 tasks enter the Hessian-vector products, pre- and post-adaptation
    with pytest.raises(ValueError, match="hvp_subsample"):
        tiny_model(hvp_subsample=0.0)


def test_update_threads_apply_to_the_update_only():
    model = tiny_model(update_threads=2)
    seen = []
    update = model.meta_update

    def recording(batches, chain):
        seen.append(th.get_num_threads())
        return update(batches, chain)

    model.meta_update = recording
    threads = th.get_num_threads()
    th.set_num_threads(1)
    try:
        model.learn(1, log_interval=None)
        assert seen == [2] and th.get_num_threads() == 1  # restored after the update
    finally:
        th.set_num_threads(threads)
    with pytest.raises(ValueError, match="update_threads"):
        tiny_model(update_threads=0)
