"""The functional inner loop of MAML/ANIL on an SB3 ``ActorCriticPolicy``.

Parameters travel as dictionaries ``name -> tensor`` (names as in ``policy.named_parameters()``);
the policy's modules are never copied or written to. A *stacked* dictionary holds one copy
per task along a leading dimension, and :class:`PolicyFunctional` evaluates the actor with
every task's parameters in one batched call (``torch.func.vmap`` over ``functional_call``).

An inner step is plain SGD, ``θ'ᵢ = θᵢ − αₖ ∇L(θᵢ)``, with per-parameter-tensor step
sizes ``αₖ`` (learnable, as in Meta-SGD / MAML++ LSLR). It is differentiable (second-order)
unless ``first_order=True`` (FOMAML: the gradient is treated as a constant).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import nn
from torch.func import functional_call, vmap

from sb3_meta.common.checks import check_number

__all__ = [
    "ADAPT_CHOICES",
    "InnerStepSizes",
    "PolicyFunctional",
    "actor_modules",
    "adapted_parameter_names",
    "gaussian_log_prob",
    "policy_gradient_surrogate",
    "sgd_step",
    "stack_parameters",
]

Params = dict[str, th.Tensor]

#: ``"all"``: MAML adapts every actor parameter; ``"head"``: ANIL adapts only the action head and log-std.
ADAPT_CHOICES = ("all", "head")
_HEAD_PREFIXES = ("action_net.", "log_std")


class _Actor(nn.Module):
    """The actor path of an ``ActorCriticPolicy`` as a module whose ``forward`` gives the distribution parameters."""

    def __init__(self, policy: ActorCriticPolicy) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, obs: th.Tensor) -> th.Tensor:
        policy = self.policy
        features = policy.extract_features(obs, policy.pi_features_extractor)
        assert isinstance(features, th.Tensor)
        if obs.is_floating_point() and features.dtype != obs.dtype:
            features = features.to(obs.dtype)  # SB3's preprocessing casts to float32; keep float64 inputs float64
        return policy.action_net(policy.mlp_extractor.forward_actor(features))


def actor_modules(policy: ActorCriticPolicy) -> list[tuple[str, nn.Module]]:
    """The actor's modules after its features extractor, in order, each with the prefix of its parameters' names.

    Every module of ``policy.mlp_extractor.policy_net`` (``"mlp_extractor.policy_net.<i>"``: linear layers and
    activations), then the action head (``"action_net"``); the parameters of a module are named
    ``f"{prefix}.weight"``, ``f"{prefix}.bias"`` in ``policy.named_parameters()``.
    """
    hidden = [(f"mlp_extractor.policy_net.{index}", module) for index, module in enumerate(policy.mlp_extractor.policy_net)]
    return [*hidden, ("action_net", policy.action_net)]


def gaussian_log_prob(mean: th.Tensor, log_std: th.Tensor, actions: th.Tensor) -> th.Tensor:
    """Log-likelihood of ``actions`` under the diagonal Gaussian ``N(mean, exp(log_std)²)``, summed over the last dimension.

    :param mean: the mean, ``(..., A)``
    :param log_std: the log standard deviation, broadcastable to ``mean``
    :param actions: the actions, ``(..., A)``
    :return: ``(...)``
    """
    z = (actions - mean) * th.exp(-log_std)
    return (-0.5 * z.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)


def policy_gradient_surrogate(log_prob: th.Tensor, advantages: th.Tensor, mask: th.Tensor) -> th.Tensor:
    """The vanilla policy-gradient loss ``−mean(log π(a|s) Â)`` over the real steps of each task.

    :param log_prob: log-likelihoods of the actions, ``(T, N)`` (or ``(N,)`` for one task)
    :param advantages: their advantages, same shape
    :param mask: 1 on real steps, 0 on padding, same shape
    :return: the loss of each task, ``(T,)`` (a scalar for one task)
    """
    return -(log_prob * advantages * mask).sum(-1) / mask.sum(-1).clamp(min=1.0)


def actor_parameter_names(policy: ActorCriticPolicy) -> list[str]:
    """Names of the parameters the actor depends on (features extractor, policy net, action head, log-std)."""
    prefixes = ["action_net.", "mlp_extractor.policy_net.", "log_std"]
    prefixes.append("pi_features_extractor." if not policy.share_features_extractor else "features_extractor.")
    return [name for name, _ in policy.named_parameters() if name.startswith(tuple(prefixes))]


def adapted_parameter_names(policy: ActorCriticPolicy, adapt: str) -> list[str]:
    """The parameters the inner loop adapts: every actor parameter (``"all"``) or the head only (``"head"``, ANIL)."""
    if adapt not in ADAPT_CHOICES:
        raise ValueError(f"Unknown adapt={adapt!r}: accepted values are 'all' (MAML) and 'head' (ANIL).")
    names = actor_parameter_names(policy)
    return names if adapt == "all" else [name for name in names if name.startswith(_HEAD_PREFIXES)]


def stack_parameters(params: Mapping[str, th.Tensor], n: int) -> Params:
    """``n`` copies of ``params`` along a new leading dimension (differentiable)."""
    return {name: value.unsqueeze(0).expand(n, *value.shape) for name, value in params.items()}


class PolicyFunctional:
    """Evaluates an SB3 policy's action distribution under given parameters, batched over tasks.

    Supports ``Box`` (diagonal Gaussian, no gSDE, no squashing) and ``Discrete`` action spaces.

    :param policy: the SB3 ``ActorCriticPolicy``
    :param adapted_names: the names of the parameters that differ across tasks
    """

    def __init__(self, policy: ActorCriticPolicy, adapted_names: list[str]) -> None:
        if getattr(policy, "use_sde", False):
            raise ValueError("MAML/ANIL do not support gSDE policies (use_sde=True): use a plain Gaussian policy.")
        if getattr(policy, "squash_output", False):
            raise ValueError("MAML/ANIL do not support squashed (tanh) Gaussian policies.")
        if isinstance(policy.action_space, spaces.Box):
            self.discrete = False
        elif isinstance(policy.action_space, spaces.Discrete):
            self.discrete = True
        else:
            raise ValueError(f"Unsupported action space {policy.action_space}: MAML/ANIL accept Box and Discrete.")
        self.policy = policy
        self.actor = _Actor(policy)
        self.adapted_names = list(adapted_names)
        self.actor_names = actor_parameter_names(policy)
        self._adapt_log_std = "log_std" in self.adapted_names
        self._batched = vmap(self._forward_one, in_dims=(0, None, 0))
        self._mlp_layers = _plain_mlp_layers(policy)

    def parameters(self) -> Params:
        """The policy's own actor parameters (leaf tensors, with their gradients)."""
        named = dict(self.policy.named_parameters())
        return {name: named[name] for name in self.actor_names}

    def split(self, params: Mapping[str, th.Tensor]) -> tuple[Params, Params]:
        """Split actor parameters into (adapted, shared)."""
        adapted = {name: params[name] for name in self.adapted_names}
        shared = {name: value for name, value in params.items() if name not in adapted}
        return adapted, shared

    def _forward_one(self, adapted: Params, shared: Params, obs: th.Tensor) -> th.Tensor:
        merged = {f"policy.{name}": value for name, value in {**shared, **adapted}.items() if name != "log_std"}
        return functional_call(self.actor, merged, (obs,))

    def _batched_mlp(self, adapted: Params, shared: Params, obs: th.Tensor) -> th.Tensor:
        """The actor of a plain MLP policy with per-task weights as batched matrix products (what vmap computes,
        without its per-call overhead, which dominates the small per-step forwards of a rollout)."""
        assert self._mlp_layers is not None
        x = obs.float() if not obs.is_floating_point() else obs
        for prefix, module in self._mlp_layers:
            if prefix is None:
                x = module(x)
            elif f"{prefix}.weight" in adapted:
                x = th.baddbmm(adapted[f"{prefix}.bias"].unsqueeze(1), x, adapted[f"{prefix}.weight"].transpose(1, 2))
            else:
                x = th.nn.functional.linear(x, shared[f"{prefix}.weight"], shared[f"{prefix}.bias"])
        return x

    def distribution_params(self, adapted: Params, shared: Params, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor | None]:
        """Mean (or logits) of shape ``(T, N, A)`` and log-std ``(T, 1, A)`` (``None`` for Discrete).

        :param adapted: stacked adapted parameters, leading dimension T
        :param shared: the parameters common to all tasks
        :param obs: observations of shape ``(T, N, obs_dim)``
        """
        if self._mlp_layers is not None:
            out = self._batched_mlp(adapted, shared, obs)
        elif obs.shape[0] == 1 and all(value.shape[0] == 1 for value in adapted.values()):
            # One parameter set: a plain call is several times cheaper than vmap (every rollout step with θ).
            out = self._forward_one({k: v[0] for k, v in adapted.items()}, shared, obs[0]).unsqueeze(0)
        else:
            out = self._batched(adapted, shared, obs)
        if self.discrete:
            return out, None
        log_std = adapted["log_std"] if self._adapt_log_std else shared["log_std"].expand(obs.shape[0], -1)
        return out, log_std.unsqueeze(1)

    def log_prob(self, dist: tuple[th.Tensor, th.Tensor | None], actions: th.Tensor) -> th.Tensor:
        """Log-likelihood of ``actions`` (``(T, N, A)``, or ``(T, N)`` integer for Discrete), shape ``(T, N)``."""
        out, log_std = dist
        if self.discrete:
            return th.log_softmax(out, dim=-1).gather(-1, actions.long().unsqueeze(-1)).squeeze(-1)
        assert log_std is not None
        return gaussian_log_prob(out, log_std, actions)

    def kl(self, old: tuple[th.Tensor, th.Tensor | None], new: tuple[th.Tensor, th.Tensor | None]) -> th.Tensor:
        """KL(old || new) per sample, shape ``(T, N)``."""
        if self.discrete:
            old_log_p, new_log_p = th.log_softmax(old[0], -1), th.log_softmax(new[0], -1)
            return (old_log_p.exp() * (old_log_p - new_log_p)).sum(-1)
        (old_mean, old_log_std), (new_mean, new_log_std) = old, new
        assert old_log_std is not None and new_log_std is not None
        old_var, new_var = th.exp(2 * old_log_std), th.exp(2 * new_log_std)
        kl = new_log_std - old_log_std + (old_var + (old_mean - new_mean).pow(2)) / (2 * new_var) - 0.5
        return kl.sum(-1)

    def entropy(self, dist: tuple[th.Tensor, th.Tensor | None]) -> th.Tensor:
        """Entropy per sample (Gaussian: per task, broadcast), shape ``(T, N)`` or ``(T, 1)``."""
        out, log_std = dist
        if self.discrete:
            log_p = th.log_softmax(out, -1)
            return -(log_p.exp() * log_p).sum(-1)
        assert log_std is not None
        return (log_std + 0.5 * (1.0 + math.log(2 * math.pi))).sum(-1)

    def sample(self, dist: tuple[th.Tensor, th.Tensor | None], deterministic: bool = False) -> th.Tensor:
        """Sample an action per row (mode if ``deterministic``)."""
        out, log_std = dist
        if self.discrete:
            return out.argmax(-1) if deterministic else th.distributions.Categorical(logits=out).sample()
        assert log_std is not None
        return out if deterministic else out + th.randn_like(out) * th.exp(log_std)


def _plain_mlp_layers(policy: ActorCriticPolicy) -> list[tuple[str | None, nn.Module]] | None:
    """The actor of ``policy`` as (parameter prefix or None, module) steps if it is a plain MLP on a flat Box, else None."""
    extractor = policy.pi_features_extractor
    flat_box = isinstance(policy.observation_space, spaces.Box) and len(policy.observation_space.shape) == 1
    if not (flat_box and isinstance(extractor, FlattenExtractor) and isinstance(policy.action_net, nn.Linear)):
        return None
    steps: list[tuple[str | None, nn.Module]] = []
    for prefix, module in actor_modules(policy):  # the action head is a Linear (checked above)
        if isinstance(module, nn.Linear) and module.bias is not None:
            steps.append((prefix, module))
        elif next(module.parameters(), None) is None:
            steps.append((None, module))  # an activation
        else:
            return None
    return steps


class InnerStepSizes(nn.Module):
    """Inner-loop step sizes: one per adapted parameter tensor and inner step (MAML++ LSLR / Meta-SGD per tensor).

    Stored as log step sizes so that learned ones stay positive.

    :param names: adapted parameter names
    :param inner_lr: initial step size α
    :param inner_steps: number of inner steps (each gets its own step sizes)
    :param learnable: whether the outer loop learns them
    """

    def __init__(self, names: list[str], inner_lr: float, inner_steps: int, learnable: bool = False) -> None:
        super().__init__()
        inner_lr = check_number("inner_lr", inner_lr, positive=True)
        self.names = list(names)
        self.log_lrs = nn.Parameter(th.full((inner_steps, len(names)), math.log(inner_lr)), requires_grad=learnable)

    def step_sizes(self, step: int) -> dict[str, th.Tensor]:
        """Step size of every adapted tensor at inner step ``step`` (steps past the last reuse the last step's)."""
        lrs = self.log_lrs[min(step, self.log_lrs.shape[0] - 1)].exp()
        return {name: lrs[i] for i, name in enumerate(self.names)}


def sgd_step(
    params: Params, loss: th.Tensor, step_sizes: Mapping[str, th.Tensor], first_order: bool = False, create_graph: bool = True
) -> Params:
    """One differentiable SGD step on ``params`` (all of which must have influenced ``loss``).

    :param params: (stacked) adapted parameters
    :param loss: a scalar depending on ``params``; for stacked params, the sum of per-task losses
        gives each task its own gradient in its own slice
    :param step_sizes: a step size per parameter name
    :param first_order: treat the gradient as a constant (FOMAML)
    :param create_graph: keep the graph of the step (needed for any meta-gradient)
    """
    names = list(params)
    second_order = create_graph and not first_order
    grads = th.autograd.grad(loss, [params[n] for n in names], create_graph=second_order, retain_graph=create_graph)
    return {name: params[name] - step_sizes[name] * grad for name, grad in zip(names, grads)}
