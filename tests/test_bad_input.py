"""Every public constructor and entry point rejects bad input at once, with a message that names it."""

import gymnasium as gym
import pytest

import sb3_meta
from sb3_meta import GoalTask, MetaPPO, MetaTRPO, evaluate_adaptation
from sb3_meta.cli import main
from sb3_meta.common.callbacks import MetaEvalCallback
from sb3_meta.envs.navigation import Navigation2D, Navigation2DVecEnv
from sb3_meta.ml3 import RegressionLoss
from sb3_meta.mql import MQL

TINY = {"net_arch": [8]}


def navigation():
    return sb3_meta.Navigation2DEnv(n_envs=4, seed=0, max_episode_steps=10)


def maml(algo, **kwargs):
    return algo("MlpPolicy", navigation(), **{"meta_batch_size": 2, "episodes_per_task": 2, "policy_kwargs": TINY, **kwargs})


MAML_CASES = [
    ({"meta_batch_size": 0}, "meta_batch_size must be a positive integer"),
    ({"episodes_per_task": 0}, "episodes_per_task must be a positive integer"),
    ({"inner_steps": 2.5}, "inner_steps must be a positive integer"),
    ({"inner_lr": float("nan")}, "inner_lr must be a finite number > 0"),
    ({"inner_lr": float("inf")}, "inner_lr must be a finite number > 0"),
    ({"inner_lr": "0.1"}, r"inner_lr must be a finite number > 0, got '0.1' \(str\)"),
    ({"inner_loss_weights": [float("nan")]}, "inner_loss_weights"),
    ({"inner_loss_weights": 5}, "inner_loss_weights must hold 1"),
    ({"inner_loss_weights": [1.0, 2.0]}, "inner_loss_weights must hold 1"),
    ({"gamma": 1.5}, r"gamma must be in \[0, 1\]"),
    ({"gae_lambda": -0.1}, r"gae_lambda must be in \[0, 1\]"),
    ({"baseline_reg": -1.0}, "baseline_reg must be a finite number >= 0"),
    ({"adapt_layers": "body"}, "accepted values are 'all'"),
    ({"test_inner_lr": [0.1, 0.0]}, "test_inner_lr"),
    ({"policy_kwargs": {"use_sde": True}}, "do not support gSDE"),
    ({"n_envs": 0}, "n_envs must be a positive integer"),
]
TRPO_CASES = [
    ({"target_kl": float("nan")}, "target_kl must be a finite number > 0"),
    ({"line_search_max_iter": 0}, "line_search_max_iter must be a positive integer"),
    ({"cg_damping": -1e-3}, "cg_damping must be a finite number >= 0"),
    ({"cg_max_steps": 0}, "cg_max_steps must be a positive integer"),
    ({"line_search_shrinking_factor": 1.0}, r"line_search_shrinking_factor must be in \(0, 1\)"),
    ({"line_search_shrinking_factor": 0.0}, r"line_search_shrinking_factor must be in \(0, 1\)"),
    ({"hvp_subsample": 2.0}, r"hvp_subsample must be in \(0, 1\]"),
]
PPO_CASES = [
    ({"n_epochs": 2.5}, "n_epochs must be a positive integer"),
    ({"max_grad_norm": -1.0}, "max_grad_norm must be a finite number > 0"),
    ({"kl_coef": -0.1}, "kl_coef must be a finite number >= 0"),
    ({"target_kl": -0.01}, "target_kl must be a finite number > 0"),
    ({"clip_range": 0.0}, "clip_range must be a finite number > 0"),
]


@pytest.mark.parametrize(("kwargs", "message"), MAML_CASES + TRPO_CASES)
def test_meta_trpo(kwargs, message):
    with pytest.raises(ValueError, match=message):
        maml(MetaTRPO, **kwargs)


@pytest.mark.parametrize(("kwargs", "message"), MAML_CASES + PPO_CASES)
def test_meta_ppo(kwargs, message):
    with pytest.raises(ValueError, match=message):
        maml(MetaPPO, **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"buffer_size": 0}, "buffer_size must be a positive integer"),
        ({"batch_size": 0}, "batch_size must be a positive integer"),
        ({"tau": 0.0}, r"tau must be in \(0, 1\]"),
        ({"tau": 1.5}, r"tau must be in \(0, 1\]"),
        ({"gamma": -0.5}, r"gamma must be in \[0, 1\]"),
        ({"policy_delay": 0}, "policy_delay must be a positive integer"),
        ({"propensity_max_iter": 0}, "propensity_max_iter must be a positive integer"),
        ({"propensity_reg": float("nan")}, "propensity_reg must be a finite number > 0"),
        ({"adaptation_learning_rate": -1e-3}, "adaptation_learning_rate must be a finite number > 0"),
        ({"history_length": 0}, "history_length must be a positive integer"),
        ({"episodes_per_task": 0}, "episodes_per_task must be a positive integer"),
        ({"learning_rate": "fast"}, "learning_rate must be a finite number > 0"),
    ],
)
def test_mql(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MQL("MlpPolicy", navigation(), policy_kwargs=TINY, **kwargs)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: Navigation2D(max_episode_steps=0), "max_episode_steps must be a positive integer"),
        (lambda: Navigation2D(goal_tolerance=-0.1), "goal_tolerance must be a finite number >= 0"),
        (lambda: Navigation2DVecEnv(n_envs=0), "n_envs must be a positive integer"),
        (lambda: Navigation2D().set_task(GoalTask((0.3,))), "needs 2 coordinates"),
        (lambda: Navigation2DVecEnv(2).set_task(GoalTask((0.1, 0.2, 0.3)), index=0), "needs 2 coordinates"),
        (lambda: gym.make("sb3_meta/Navigation2D-v0", reward="manhattan"), "accepted values"),
        (lambda: RegressionLoss(1, 1, hidden_sizes="64"), "hidden_sizes must be a sequence"),
        (lambda: RegressionLoss(1, 1, hidden_sizes=(0,)), r"hidden_sizes\[0\] must be a positive integer"),
        (lambda: MetaEvalCallback(n_tasks=0), "n_tasks must be a positive integer"),
        (lambda: MetaEvalCallback(adapt_steps=(1.5,)), "adapt_steps must be a non-negative integer"),
        (lambda: MetaEvalCallback(eval_freq=0), "eval_freq must be a positive integer"),
        (lambda: MetaEvalCallback(inner_lr="fast"), "inner_lr must be a finite number > 0"),
        (lambda: sb3_meta.make_meta_vec_env("sb3_meta/Navigation2D-v0", n_envs=0), "n_envs must be a positive integer"),
    ],
)
def test_envs_losses_callbacks(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_ml1_horizon_beyond_metaworlds_is_rejected():
    pytest.importorskip("metaworld")
    with pytest.raises(ValueError, match="max_episode_steps must be between 1 and 500"):
        sb3_meta.ML1Env("reach-v3", max_episode_steps=600)


@pytest.fixture(scope="module")
def trained():
    return maml(MetaTRPO)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda m: m.adapt(task=GoalTask((0.1, 0.1)), episodes=-1), "episodes must be a positive integer"),
        (lambda m: m.adapt(task=GoalTask((0.1, 0.1)), episodes=0), "episodes must be a positive integer"),
        (lambda m: m.adapt(task=GoalTask((0.1, 0.1)), n_steps=-1), "n_steps must be a non-negative integer"),
        (lambda m: evaluate_adaptation(m, episodes_per_task=-1), "episodes_per_task must be a positive integer"),
        (lambda m: evaluate_adaptation(m, episodes_per_task=0), "episodes_per_task must be a positive integer"),
        (lambda m: evaluate_adaptation(m, n_tasks=0), "n_tasks must be a positive integer"),
        (lambda m: evaluate_adaptation(m, adapt_steps=(1.5,)), "adapt_steps must be a non-negative integer"),
        (lambda m: evaluate_adaptation(m, adapt_steps=()), "adapt_steps must be a non-empty sequence"),
        (lambda m: evaluate_adaptation(m, tasks=[]), "tasks is empty"),
        (lambda m: evaluate_adaptation(m, batch_timesteps=0), "batch_timesteps must be a positive integer"),
        (lambda m: evaluate_adaptation(m, sb3_meta.HalfCheetahDirEnv(n_envs=1)), "observation_space .* differs"),
    ],
)
def test_adaptation_and_evaluation(trained, call, message):
    with pytest.raises(ValueError, match=message):
        call(trained)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["demo", "--iterations", "0"], "--iterations: must be positive"),
        (["demo", "--iterations", "-1"], "--iterations: must be positive"),
        (["demo", "--hvp-subsample", "2"], r"--hvp-subsample: must be in \(0, 1\]"),
        (["demo", "--num-threads", "0"], "--num-threads: must be positive"),
        (["evaluate", "run", "--n-tasks", "0"], "--n-tasks: must be positive"),
        (["evaluate", "run", "--episodes", "-1"], "--episodes: must be positive"),
        (["evaluate", "run", "--adapt-steps", "-1"], "--adapt-steps: must be at least 0"),
        (["evaluate", "run", "--device", "tpu"], "unknown torch device 'tpu'"),
        (["evaluate", "run", "--inner-lr", "fast"], "--inner-lr: expected a number"),
    ],
)
def test_cli_arguments(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    error_lines = [line for line in capsys.readouterr().err.splitlines() if "error:" in line]
    assert len(error_lines) == 1 and pytest.importorskip("re").search(message, error_lines[0])
