"""ML3: meta-gradient vs finite differences, MSE-network equivalence, save/load, seeding, learning, bad input."""

import math

import numpy as np
import pytest
import torch as th
from torch import nn

import sb3_meta
import sb3_meta.ml3
from sb3_meta.common.maml.functional import actor_modules, gaussian_log_prob, policy_gradient_surrogate
from sb3_meta.maml.policies import MlpPolicy
from sb3_meta.ml3 import LearnedLoss, MetaLossTrainer, PolicyLoss, RegressionLoss, RegressionProblem, sine_task
from sb3_meta.ml3.experiments import policy_experiment, shaping_experiment, sine_experiment
from sb3_meta.ml3.policy import PolicyLossProblem, fit_policy
from sb3_meta.ml3.regression import mlp
from sb3_meta.ml3.shaping import FrequencyProblem, loss_landscape

th.set_num_threads(1)


def tiny_regression(seed=0, **trainer_kwargs):
    th.manual_seed(seed)
    problem = RegressionProblem(mlp(1, 1, [6]), [sine_task(1.0, math.pi, 12, rng=np.random.default_rng(seed))])
    loss = RegressionLoss(1, hidden_sizes=[5])
    options = {"inner_lr": 0.1, "inner_steps": 2, "seed": seed}
    options.update(trainer_kwargs)
    return MetaLossTrainer(problem, loss, **options)


@pytest.mark.parametrize("inner_steps", [1, 2])
def test_meta_gradient_matches_finite_differences(inner_steps):
    trainer = tiny_regression(inner_steps=inner_steps)
    trainer.loss.double()
    trainer.problem.model.double()
    task = trainer.problem.train_tasks[0]
    task.x, task.y = task.x.double(), task.y.double()
    initial = [trainer.problem.initial_parameters(task)]
    params = list(trainer.loss.parameters())
    gradient = th.autograd.grad(trainer.meta_objective([task], initial), params)
    rng = np.random.default_rng(0)
    for index in range(len(params)):
        param, grad = params[index], gradient[index]
        for flat in rng.choice(param.numel(), size=min(3, param.numel()), replace=False):
            eps = 1e-6
            with th.no_grad():
                original = param.view(-1)[flat].item()
                param.view(-1)[flat] = original + eps
                plus = trainer.meta_objective([task], initial).item()
                param.view(-1)[flat] = original - eps
                minus = trainer.meta_objective([task], initial).item()
                param.view(-1)[flat] = original
            assert grad.view(-1)[flat].item() == pytest.approx((plus - minus) / (2 * eps), rel=1e-4, abs=1e-9)


def mse_network():
    """A learned loss fixed to the MSE: a linear layer computing ŷ − y, squared."""

    class SquaredDifference(LearnedLoss):
        def per_sample(self, prediction, target=None, extra=None):
            return self.net(self.inputs(prediction, target, extra)).squeeze(-1).pow(2)

    loss = SquaredDifference(1, 1, hidden_sizes=[], positive=False)
    with th.no_grad():
        loss.net[0].weight.copy_(th.tensor([[1.0, -1.0]]))
        loss.net[0].bias.zero_()
    return loss


def test_fixed_mse_network_reproduces_sgd_on_mse():
    trainer = tiny_regression()
    task = trainer.problem.train_tasks[0]
    initial = trainer.problem.initial_parameters(task)
    learned_params, learned_curve = trainer.fit(task, 5, mse_network(), lr=0.05, params=initial)
    mse_params, mse_curve = trainer.fit(task, 5, None, lr=0.05, params=initial)
    assert learned_curve == pytest.approx(mse_curve, rel=1e-5)
    for name in mse_params:
        assert th.allclose(learned_params[name], mse_params[name], atol=1e-6)
    assert mse_curve[-1] < mse_curve[0]


def test_multi_step_and_averaged_variants_learn():
    for options in ({"multi_step": True}, {"average_over_steps": True}, {}):
        trainer = tiny_regression(inner_steps=3, outer_lr=1e-2, **options)
        history = trainer.meta_train(40)
        assert len(history) == 40 and np.isfinite(history).all()
        assert np.mean(history[-10:]) < np.mean(history[:10])


def test_learned_loss_beats_mse_on_sine_after_short_meta_training():
    th.manual_seed(0)
    rng = np.random.default_rng(0)
    problem = RegressionProblem(mlp(), [sine_task(1.0, math.pi, 100, rng=rng)])
    trainer = MetaLossTrainer(problem, RegressionLoss(1), inner_lr=1e-3, inner_steps=5, seed=0)
    trainer.meta_train(300)
    task = sine_task(2.0, 0.5, 100, rng=rng)
    initial = problem.initial_parameters(task)
    ml3 = trainer.fit(task, 50, "learned", params=initial)[1][-1]
    mse = trainer.fit(task, 50, None, params=initial)[1][-1]
    assert ml3 < 0.5 * mse


def test_save_load_roundtrip(tmp_path):
    for loss in (RegressionLoss(1, extra_dim=1, hidden_sizes=[4, 3]), PolicyLoss(2, 2, goal_dim=2, hidden_sizes=[4])):
        path = tmp_path / f"{type(loss).__name__}.pt"
        loss.save(path)
        loaded = LearnedLoss.load(path)
        assert type(loaded) is type(loss) and loaded.config() == loss.config()
        x = th.randn(7, loss.input_dim)
        assert th.equal(loaded.net(x), loss.net(x))
        assert not list(tmp_path.glob(".*.tmp"))
    with pytest.raises(ValueError, match="holds a PolicyLoss, not a RegressionLoss"):
        RegressionLoss.load(tmp_path / "PolicyLoss.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="not a readable saved loss"):
        LearnedLoss.load(tmp_path / "junk.pt")
    th.save({"something": 1}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a loss network saved by"):
        LearnedLoss.load(tmp_path / "other.pt")


def test_seeds_reproduce():
    def run(seed):
        trainer = tiny_regression(seed)
        history = trainer.meta_train(5)
        return history, [p.detach().clone() for p in trainer.loss.parameters()]

    (h1, p1), (h2, p2), (h3, _) = run(0), run(0), run(1)
    assert h1 == h2 and all(th.equal(a, b) for a, b in zip(p1, p2))
    assert h1 != h3


def test_bad_input():
    loss = RegressionLoss(1)
    with pytest.raises(ValueError, match="Shape mismatch"):
        loss(th.zeros(5, 1), th.zeros(4, 1))
    with pytest.raises(ValueError, match="last dimension 1"):
        loss(th.zeros(5, 2), th.zeros(5, 2))
    with pytest.raises(ValueError, match="takes a target"):
        loss(th.zeros(5, 1))
    with pytest.raises(ValueError, match="takes no extra"):
        loss(th.zeros(5, 1), th.zeros(5, 1), th.zeros(5, 1))
    with pytest.raises(ValueError, match="hidden_sizes"):
        RegressionLoss(1, hidden_sizes=[0])
    with pytest.raises(ValueError, match="Unknown activation"):
        RegressionLoss(1, activation="gelu")
    problem = RegressionProblem(mlp(1, 1, [4]), [sine_task(n_points=5)])
    for kwargs, message in (
        ({"inner_lr": 0.0}, "inner_lr must be a finite number > 0"),
        ({"inner_lr": -1e-3}, "inner_lr must be a finite number > 0"),
        ({"outer_lr": 0}, "outer_lr must be a finite number > 0"),
        ({"inner_steps": 0}, "inner_steps must be a positive integer"),
        ({"inner_steps": 1.5}, "inner_steps must be a positive integer"),
        ({"tasks_per_iteration": 0}, "tasks_per_iteration must be a positive integer"),
    ):
        with pytest.raises(ValueError, match=message):
            MetaLossTrainer(problem, loss, **kwargs)
    trainer = MetaLossTrainer(problem, loss)
    with pytest.raises(ValueError, match="lr must be a finite number > 0"):
        trainer.fit(problem.train_tasks[0], 3, lr=-0.1)
    with pytest.raises(ValueError, match="model predicts shape"):
        MetaLossTrainer(RegressionProblem(mlp(1, 2, [4]), [sine_task(n_points=5)]), loss).meta_train(1)
    with pytest.raises(TypeError, match="MetaLossProblem"):
        MetaLossTrainer(object(), loss)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="Unknown outer_loss"):
        FrequencyProblem(outer_loss="l1")


def test_shaping_problem_and_landscape():
    problem = FrequencyProblem(n_points=20, loss_input="vector")
    task = problem.sample_task(np.random.default_rng(0))
    loss = problem.make_loss([8])
    trainer = MetaLossTrainer(problem, loss, inner_lr=0.5, inner_steps=3, multi_step=True, seed=0)
    assert np.isfinite(trainer.meta_train(3)).all()
    omegas = np.linspace(0, 6, 7)
    mse = loss_landscape(problem, task, omegas)
    assert mse[np.argmin(np.abs(omegas - task.nu))] == pytest.approx(
        float(np.mean((np.sin(omegas[np.argmin(np.abs(omegas - task.nu))] * task.x.numpy()) - task.y.numpy()) ** 2)), rel=1e-5
    )
    assert loss_landscape(problem, task, omegas, loss).shape == (7,)
    assert problem.outer_loss({"omega": th.tensor([task.nu + 0.5])}, task).item() == pytest.approx(0.25, rel=1e-5)


def test_policy_meta_training_and_fit_policy(tmp_path):
    env = sb3_meta.Navigation2DEnv(n_envs=2, seed=0, max_episode_steps=8)
    tasks = env.sample_tasks(2)
    problem = PolicyLossProblem(env, tasks, {"net_arch": [8]}, episodes_per_step=2)
    loss = PolicyLoss(2, 2, goal_dim=2, hidden_sizes=[8])
    trainer = MetaLossTrainer(problem, loss, inner_lr=0.1, inner_steps=2, average_over_steps=True, seed=0)
    before = [p.detach().clone() for p in loss.parameters()]
    assert np.isfinite(trainer.meta_train(2)).all()
    assert any(not th.equal(a, b) for a, b in zip(before, loss.parameters()))
    policy = MlpPolicy(env.observation_space, env.action_space, lambda _: 0.0, net_arch=[4, 4])  # another architecture
    start = {k: v.clone() for k, v in policy.state_dict().items()}
    result = fit_policy(policy, env, loss, steps=2, lr=0.1, task=tasks[0])
    assert len(result.returns) == 3 and result.samples == sorted(result.samples) and result.samples[0] == 16
    assert any(not th.equal(start[k], v) for k, v in policy.state_dict().items())
    assert fit_policy(policy, env, None, steps=1, task=tasks[0], optimizer="adam").samples[-1] == 32
    with pytest.raises(ValueError, match="Unknown optimizer"):
        fit_policy(policy, env, loss, steps=1, optimizer="rmsprop")
    with pytest.raises(TypeError, match="ActorCriticPolicy"):
        fit_policy(nn.Linear(2, 2), env, loss, steps=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="steps must be a positive integer"):
        fit_policy(policy, env, loss, steps=0)


def test_policy_helpers_match_torch():
    mean, log_std, actions = th.randn(3, 5, 2), th.randn(3, 1, 2), th.randn(3, 5, 2)
    expected = th.distributions.Normal(mean, log_std.exp()).log_prob(actions).sum(-1)
    assert th.allclose(gaussian_log_prob(mean, log_std, actions), expected, atol=1e-5)
    log_prob, advantages = th.randn(3, 5), th.randn(3, 5)
    mask = th.tensor([[1.0] * 5, [1.0, 1.0, 0.0, 0.0, 0.0], [0.0] * 5])
    per_task = policy_gradient_surrogate(log_prob, advantages, mask)
    assert per_task.shape == (3,) and per_task[2] == 0
    assert per_task[1].item() == pytest.approx(-(log_prob[1, :2] * advantages[1, :2]).mean().item(), rel=1e-6)
    assert policy_gradient_surrogate(log_prob[0], advantages[0], mask[0]).item() == pytest.approx(per_task[0].item())
    env = sb3_meta.Navigation2DEnv(n_envs=1, seed=0)
    policy = MlpPolicy(env.observation_space, env.action_space, lambda _: 0.0, net_arch=[4, 3])
    named = dict(policy.named_parameters())
    modules = actor_modules(policy)
    assert [prefix for prefix, _ in modules][-1] == "action_net"
    assert all(named[f"{prefix}.weight"] is module.weight for prefix, module in modules if isinstance(module, nn.Linear))


def test_paper_experiments_are_separate_and_run_small():
    for name in ("sine_experiment", "shaping_experiment", "policy_experiment"):
        assert name not in sb3_meta.ml3.__all__ and not hasattr(sb3_meta.ml3, name)
    sine = sine_experiment(meta_iterations=3, test_steps=3, n_test_tasks=2, loss_hidden_sizes=[4])
    assert len(sine["ml3"]) == len(sine["mse"]) == 2 and len(sine["ml3_curve"]) == 4 and len(sine["meta_train_loss"]) == 3
    shaping = shaping_experiment(meta_iterations=2, inner_steps=2, test_steps=3, n_test_tasks=3, n_points=10)
    assert set(shaping["success"]) == {"mse", "ml3_mse", "ml3_shaped"} and len(shaping["final_error"]["mse"]) == 3
    result = policy_experiment(
        meta_iterations=1,
        inner_steps=1,
        episodes_per_step=2,
        n_train_tasks=2,
        n_test_tasks=1,
        ml3_steps=1,
        task_loss_steps=1,
        max_episode_steps=5,
        net_arch=(4,),
        test_architectures=[(3,)],
    )
    assert len(result["ml3"]) == len(result["task_loss"]) == len(result["architectures"][(3,)]) == 1
    assert result["architectures"][(4,)] is result["ml3"] and len(result["ml3"][0].returns) == 2
