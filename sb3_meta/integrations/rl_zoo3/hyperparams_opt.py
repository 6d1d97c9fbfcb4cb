"""Optuna samplers of sb3_meta's algorithm keys, in ``rl_zoo3.hyperparams_opt``'s signature (``-optimize``)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import optuna
from torch import nn

__all__ = [
    "HYPERPARAMS_CONVERTER",
    "HYPERPARAMS_SAMPLER",
    "convert_maml_params",
    "sample_meta_ppo_params",
    "sample_meta_trpo_params",
]

_NET_ARCH = {"small": [64, 64], "medium": [100, 100], "big": [256, 256]}
_ACTIVATION = {"tanh": nn.Tanh, "relu": nn.ReLU}


def _suggest_maml(trial: optuna.Trial) -> dict[str, Any]:
    # The meta-batch (tasks x episodes) is left to the YAML: it sets the cost of an iteration.
    return {
        "inner_lr": trial.suggest_float("inner_lr", 1e-3, 1.0, log=True),
        "inner_steps": trial.suggest_int("inner_steps", 1, 3),
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 1e-3, 0.1, log=True),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.97, 1.0]),
        "net_arch": trial.suggest_categorical("net_arch", list(_NET_ARCH)),
        "activation_fn": trial.suggest_categorical("activation_fn", list(_ACTIVATION)),
    }


def convert_maml_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """Optuna's sampled values -> constructor arguments (also used by ``--trial-id``)."""
    hyperparams = dict(params)
    hyperparams["gamma"] = 1 - hyperparams.pop("one_minus_gamma")
    net_arch = _NET_ARCH[hyperparams.pop("net_arch")]
    activation_fn = _ACTIVATION[hyperparams.pop("activation_fn")]
    return {"policy_kwargs": {"net_arch": net_arch, "activation_fn": activation_fn}, **hyperparams}


def sample_meta_trpo_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Optuna sampler for MetaTRPO (MAML / ANIL): inner step, inner steps, KL bound, γ, λ, network."""
    params = _suggest_maml(trial)
    params["target_kl"] = trial.suggest_float("target_kl", 1e-3, 0.05, log=True)
    return convert_maml_params(params)


def sample_meta_ppo_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Optuna sampler for MetaPPO (MAML / ANIL): MetaTRPO's, with Adam's step, epochs and clipping for the KL bound."""
    params = _suggest_maml(trial)
    params["learning_rate"] = trial.suggest_float("learning_rate", 1e-5, 1e-2, log=True)
    params["n_epochs"] = trial.suggest_int("n_epochs", 1, 10)
    params["clip_range"] = trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3])
    return convert_maml_params(params)


#: Optuna samplers of sb3_meta's MAML keys (MQL uses the zoo's TD3 sampler: it is a TD3 subclass).
HYPERPARAMS_SAMPLER: dict[str, Callable[..., dict[str, Any]]] = {
    "meta_trpo": sample_meta_trpo_params,
    "anil_trpo": sample_meta_trpo_params,
    "meta_ppo": sample_meta_ppo_params,
    "anil_ppo": sample_meta_ppo_params,
}
#: Sampled values -> hyperparameters (``--storage ... --study-name ... --trial-id``).
HYPERPARAMS_CONVERTER: dict[str, Callable[[Mapping[str, Any]], dict[str, Any]]] = {
    key: convert_maml_params for key in HYPERPARAMS_SAMPLER
}
