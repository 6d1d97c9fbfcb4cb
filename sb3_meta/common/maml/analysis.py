"""Representation analysis: how much does inner-loop adaptation change each layer?

Raghu et al. (2020, "Rapid Learning or Feature Reuse?") compare the activations of
every layer of a network before and after MAML's inner-loop adaptation. A body whose
representation barely changes (similarity close to 1) indicates *feature reuse*: the
meta-learnt features are kept and only the head adapts, which is what ANIL makes
explicit. Low similarity indicates *rapid learning*: the representation itself moves.

This module provides the two similarity measures used for that question, both
invariant to the quantities that should not matter when comparing representations
(rotations of the feature space, overall scale, translation):

* :func:`cca_similarity`, the mean canonical correlation after an SVD reduction, as in
  SVCCA (Raghu et al. 2017) and the ANIL paper;
* :func:`linear_cka`, linear Centered Kernel Alignment (Kornblith et al. 2019);

and the glue to apply them to an SB3 :class:`~stable_baselines3.common.policies.ActorCriticPolicy`:
:func:`layer_activations` runs the actor path under any set of (adapted) parameters with
:func:`torch.func.functional_call`, never copying or modifying the policy, and
:func:`representation_change` reports both measures per layer.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.preprocessing import preprocess_obs
from torch import nn
from torch.func import functional_call

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

from sb3_meta.common.checks import check_count, check_number, check_range
from sb3_meta.common.maml.functional import actor_modules

__all__ = [
    "canonical_correlations",
    "cca_similarity",
    "layer_activations",
    "linear_cka",
    "plot_representation_change",
    "representation_change",
]

# A centered matrix whose norm is below this fraction of the raw matrix's norm is treated as constant:
# float64 rounding in the mean leaves residues around 1e-16 relative, real variation is far above this.
_CONSTANT_RTOL = 1e-10


def _as_matrix(x: torch.Tensor | np.ndarray, name: str) -> torch.Tensor:
    """``x`` as a float64 ``(n, d)`` tensor on the CPU (trailing dimensions flattened, a 1-D input is one feature)."""
    t = torch.as_tensor(x).detach().to(device="cpu", dtype=torch.float64)
    if t.ndim == 0:
        raise ValueError(f"{name} must have a batch dimension, got a scalar.")
    if t.ndim == 1:
        t = t.unsqueeze(1)
    elif t.ndim > 2:
        t = t.reshape(t.shape[0], -1)
    if not torch.isfinite(t).all():
        raise ValueError(f"{name} contains NaN or infinite values.")
    return t


def _check_pair(x: torch.Tensor | np.ndarray, y: torch.Tensor | np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    xm, ym = _as_matrix(x, "x"), _as_matrix(y, "y")
    if xm.shape[0] != ym.shape[0]:
        raise ValueError(f"x and y must hold the activations of the same inputs: got {xm.shape[0]} and {ym.shape[0]} rows.")
    if xm.shape[0] < 2:
        raise ValueError("At least two inputs are needed to compare representations.")
    return xm, ym


def _center(x: torch.Tensor) -> tuple[torch.Tensor, bool]:
    """Subtract the column means; also say whether ``x`` is constant across inputs (no variance at all)."""
    xc = x - x.mean(dim=0, keepdim=True)
    scale = torch.linalg.matrix_norm(x)
    constant = bool(torch.linalg.matrix_norm(xc) <= _CONSTANT_RTOL * scale) or bool(scale == 0)
    return xc, constant


def linear_cka(x: torch.Tensor | np.ndarray, y: torch.Tensor | np.ndarray) -> float:
    """Linear Centered Kernel Alignment (Kornblith et al. 2019) between two representations of the same inputs.

    With ``X`` and ``Y`` the column-centered activations,
    ``CKA = ||Y^T X||_F^2 / (||X^T X||_F ||Y^T Y||_F)``, which equals the normalised HSIC
    ``HSIC(K, L) / sqrt(HSIC(K, K) HSIC(L, L))`` of the linear Gram matrices ``K = X X^T`` and
    ``L = Y Y^T``. It lies in ``[0, 1]``, is 1 for identical representations and is invariant to
    orthogonal transforms, isotropic scaling and translation of either representation (but not
    to arbitrary invertible linear maps).

    :param x: activations of ``n`` inputs, shape ``(n, d1)`` (trailing dimensions are flattened).
    :param y: activations of the same ``n`` inputs, shape ``(n, d2)``.
    :return: the similarity in ``[0, 1]``; ``0.0`` when either representation is constant across
        the inputs (the measure is undefined there, and a constant layer carries no information).
    :raises ValueError: if the numbers of rows differ, there are fewer than two, or values are not finite.
    """
    xm, ym = _check_pair(x, y)
    xc, x_constant = _center(xm)
    yc, y_constant = _center(ym)
    if x_constant or y_constant:
        return 0.0
    # Normalise first so that the squared norms below cannot overflow or underflow.
    xc = xc / torch.linalg.matrix_norm(xc)
    yc = yc / torch.linalg.matrix_norm(yc)
    cross = torch.linalg.matrix_norm(yc.T @ xc) ** 2
    norm_x = torch.linalg.matrix_norm(xc.T @ xc)
    norm_y = torch.linalg.matrix_norm(yc.T @ yc)
    return float((cross / (norm_x * norm_y)).clamp(0.0, 1.0))


def _principal_basis(xc: torch.Tensor, epsilon: float, keep_variance: float | None, n_components: int | None) -> torch.Tensor:
    """An orthonormal basis ``(n, k)`` of the retained principal directions of the centered ``xc`` (``k`` may be 0)."""
    u, s, _ = torch.linalg.svd(xc, full_matrices=False)
    if s.numel() == 0 or s[0] <= 0:
        return u[:, :0]
    # Directions whose singular value is negligible against the largest one are numerical noise
    # (rank deficiency, the direction removed by centering): they are dropped, never inverted.
    k = int((s > epsilon * s[0]).sum())
    if n_components is not None:
        k = min(k, n_components)
    elif keep_variance is not None and keep_variance < 1.0:
        variance = s[:k] ** 2
        explained = torch.cumsum(variance, dim=0) / variance.sum()
        k = min(k, int((explained < keep_variance - 1e-12).sum()) + 1)
    return u[:, :k]


def canonical_correlations(
    x: torch.Tensor | np.ndarray,
    y: torch.Tensor | np.ndarray,
    epsilon: float = 1e-6,
    n_components: int | None = None,
    keep_variance: float | None = 0.99,
) -> torch.Tensor:
    """The canonical correlations between two representations of the same inputs, largest first.

    Each representation is centered and reduced by an SVD to its leading principal directions
    (the "SV" step of SVCCA). Whitening a representation then amounts to taking the orthonormal
    left singular vectors ``U`` of those directions, so the canonical correlations are the
    singular values of ``U_x^T U_y``: no covariance matrix is ever formed or inverted, which keeps
    the computation stable for ill-conditioned and rank-deficient inputs.

    :param x: activations of ``n`` inputs, shape ``(n, d1)`` (trailing dimensions are flattened).
    :param y: activations of the same ``n`` inputs, shape ``(n, d2)``.
    :param epsilon: relative regularisation: principal directions whose singular value is at most
        ``epsilon`` times the largest one are discarded as numerical noise (this handles
        rank-deficient inputs, e.g. duplicated or linearly dependent units).
    :param n_components: if given, keep (at most) this many leading principal directions of each
        representation, instead of selecting them by ``keep_variance``.
    :param keep_variance: keep the fewest leading directions that explain this fraction of each
        representation's variance (SVCCA's 99%); ``None`` or ``1.0`` keeps every non-negligible direction.
    :return: a float64 tensor of ``min(k_x, k_y)`` correlations in ``[0, 1]``, empty when either
        representation is constant.
    :raises ValueError: on mismatched or too few rows, non-finite values or invalid options.
    """
    check_number("epsilon", epsilon, non_negative=True)
    if n_components is not None:
        check_count("n_components", n_components)
    if keep_variance is not None:
        check_range("keep_variance", keep_variance, 0.0, 1.0, low_open=True)
    xm, ym = _check_pair(x, y)
    xc, x_constant = _center(xm)
    yc, y_constant = _center(ym)
    if x_constant or y_constant:
        return torch.zeros(0, dtype=torch.float64)
    ux = _principal_basis(xc, epsilon, keep_variance, n_components)
    uy = _principal_basis(yc, epsilon, keep_variance, n_components)
    correlations = torch.linalg.svdvals(ux.T @ uy)
    return correlations.clamp(0.0, 1.0)


def cca_similarity(
    x: torch.Tensor | np.ndarray,
    y: torch.Tensor | np.ndarray,
    epsilon: float = 1e-6,
    n_components: int | None = None,
    keep_variance: float | None = 0.99,
) -> float:
    """Mean canonical correlation between two representations (SVCCA, the measure of the ANIL paper).

    See :func:`canonical_correlations` for the computation. The result lies in ``[0, 1]`` and is 1
    for identical representations. It is invariant to orthogonal transforms, isotropic scaling and
    translation; with ``keep_variance=None`` (no variance-based reduction) it is invariant to any
    invertible linear map of either representation, as plain CCA is. Note that when a
    representation has about as many retained directions as there are inputs, every pair of
    representations looks similar: use many more inputs than units.

    :param x: activations of ``n`` inputs, shape ``(n, d1)`` (trailing dimensions are flattened).
    :param y: activations of the same ``n`` inputs, shape ``(n, d2)``.
    :param epsilon: relative tolerance below which principal directions are dropped as noise.
    :param n_components: if given, the number of leading principal directions kept per representation.
    :param keep_variance: fraction of variance the kept directions must explain (ignored when
        ``n_components`` is given); ``None`` keeps every non-negligible direction.
    :return: the mean canonical correlation; ``0.0`` when either representation is constant across
        the inputs (no direction of variation is left to correlate).
    :raises ValueError: on mismatched or too few rows, non-finite values or invalid options.
    """
    correlations = canonical_correlations(x, y, epsilon=epsilon, n_components=n_components, keep_variance=keep_variance)
    if correlations.numel() == 0:
        return 0.0
    return float(correlations.mean())


class _ActorPath(nn.Module):
    """The actor path of an ``ActorCriticPolicy`` as a module, recording every layer's output.

    The policy is registered as the submodule ``policy``, so :func:`torch.func.functional_call`
    on this wrapper accepts the policy's own parameter names prefixed with ``"policy."``.
    """

    def __init__(self, policy: ActorCriticPolicy) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, obs: Any) -> dict[str, torch.Tensor]:
        policy = self.policy
        activations: dict[str, torch.Tensor] = {}
        preprocessed = preprocess_obs(obs, policy.observation_space, normalize_images=policy.normalize_images)
        hidden = policy.pi_features_extractor(preprocessed)
        activations["features"] = hidden
        *hidden_modules, (_, action_net) = actor_modules(policy)
        modules = [module for _, module in hidden_modules]
        layer = 0
        for i, module in enumerate(modules):
            hidden = module(hidden)
            # A hidden layer ends right before the next Linear (after its activation), or at the end.
            if i == len(modules) - 1 or isinstance(modules[i + 1], nn.Linear):
                activations[f"policy_net.{layer}"] = hidden
                layer += 1
        activations["action_net"] = action_net(hidden)
        return activations


def _obs_to_tensor(policy: ActorCriticPolicy, obs: Any) -> Any:
    if isinstance(obs, torch.Tensor):
        obs = obs.to(policy.device)
        shape = policy.observation_space.shape
        if shape is not None and tuple(obs.shape) == tuple(shape):
            obs = obs.unsqueeze(0)
        return obs
    if isinstance(obs, Mapping) and all(isinstance(v, torch.Tensor) for v in obs.values()):
        return {key: value.to(policy.device) for key, value in obs.items()}
    tensor, _ = policy.obs_to_tensor(obs)
    return tensor


def layer_activations(
    policy: ActorCriticPolicy,
    obs: torch.Tensor | np.ndarray | Mapping[str, Any],
    params: Mapping[str, torch.Tensor] | None = None,
) -> dict[str, torch.Tensor]:
    """The activations of every layer of a policy's actor path for a batch of observations.

    Layers, in order (the dict keeps it):

    * ``"features"``: output of the actor's features extractor (``policy.pi_features_extractor``,
      which is ``policy.features_extractor`` when it is shared), after SB3's observation preprocessing;
    * ``"policy_net.<i>"``: output of the ``i``-th hidden layer of ``policy.mlp_extractor.policy_net``
      after its activation function, ``i = 0, 1, ...`` counting *hidden layers*, not modules (so
      ``"policy_net.1"`` is produced by the weights ``"mlp_extractor.policy_net.2.*"`` in SB3's
      ``Linear, activation, Linear, activation`` stack);
    * ``"action_net"``: output of the action head, i.e. the mean of a Gaussian policy (before any
      clipping or squashing) or the unnormalised logits of a categorical one.

    The actor path is run through :func:`torch.func.functional_call`, so ``params`` may replace any
    subset of the policy's parameters (e.g. adapted parameters from an inner loop) without copying
    or modifying the policy. The computation runs without gradient tracking.

    :param policy: an SB3 actor-critic policy (PPO, A2C, TRPO, ...).
    :param obs: a batch of observations (tensor, numpy array or dict of them for Dict spaces);
        a single unbatched numpy observation or tensor of the observation space's shape is also accepted.
    :param params: optional overrides, name -> tensor, with names exactly as in
        ``dict(policy.named_parameters())`` (e.g. ``"mlp_extractor.policy_net.0.weight"``,
        ``"action_net.weight"``, ``"log_std"``); the other parameters are the policy's own.
    :return: layer name -> detached activations of shape ``(batch, units)``.
    :raises KeyError: if ``params`` names a parameter the policy does not have.
    """
    overrides: dict[str, torch.Tensor] = {}
    if params:
        known = dict(policy.named_parameters(remove_duplicate=False))
        unknown = sorted(name for name in params if name not in known)
        if unknown:
            raise KeyError(f"Unknown parameter names {unknown}: expected names from policy.named_parameters().")
        overrides = {f"policy.{name}": tensor for name, tensor in params.items()}
    obs_tensor = _obs_to_tensor(policy, obs)
    with torch.no_grad():
        activations = functional_call(_ActorPath(policy), overrides, (obs_tensor,))
    return {name: value.detach() for name, value in activations.items()}


def representation_change(
    policy: ActorCriticPolicy,
    obs: torch.Tensor | np.ndarray | Mapping[str, Any],
    params_before: Mapping[str, torch.Tensor] | None,
    params_after: Mapping[str, torch.Tensor] | None,
    **cca_kwargs: Any,
) -> dict[str, dict[str, float]]:
    """Per-layer similarity of the actor's representation under two sets of parameters.

    Typically ``params_before`` is the meta-learnt initialisation and ``params_after`` the
    parameters after inner-loop adaptation to a task: similarity close to 1 in the body means
    feature reuse, low similarity means rapid learning (Raghu et al. 2020).

    Layers whose activations are identical under both parameter sets are reported as ``1.0`` for
    both measures (no change), even when they are constant, where the measures themselves are undefined.

    :param policy: an SB3 actor-critic policy.
    :param obs: the batch of observations on which the representations are compared; use many more
        observations than the widest layer has units.
    :param params_before: parameter overrides (see :func:`layer_activations`), or ``None`` for the policy's own.
    :param params_after: parameter overrides, or ``None`` for the policy's own.
    :param cca_kwargs: passed on to :func:`cca_similarity` (``epsilon``, ``n_components``, ``keep_variance``).
    :return: layer name -> ``{"cca": ..., "cka": ...}``, layers in the order of :func:`layer_activations`.
    """
    before = layer_activations(policy, obs, params_before)
    after = layer_activations(policy, obs, params_after)
    results: dict[str, dict[str, float]] = {}
    for name, act_before in before.items():
        act_after = after[name]
        if torch.equal(act_before, act_after):
            results[name] = {"cca": 1.0, "cka": 1.0}
        else:
            results[name] = {
                "cca": cca_similarity(act_before, act_after, **cca_kwargs),
                "cka": linear_cka(act_before, act_after),
            }
    return results


def plot_representation_change(results: Mapping[str, Mapping[str, float]], ax: Axes | None = None) -> Figure:
    """Bar chart of :func:`representation_change` results: one group per layer, one bar per measure.

    matplotlib is imported only when this function is called.

    :param results: layer name -> measure name -> similarity, as returned by :func:`representation_change`.
    :param ax: axes to draw on; a new figure is created when ``None``.
    :return: the figure holding the chart.
    """
    import matplotlib.pyplot as plt

    created = ax is None
    if ax is None:
        fig, ax = plt.subplots(figsize=(max(4.0, 1.2 * len(results) + 2.0), 3.5))
    else:
        fig = cast("Figure", ax.figure)  # the (sub)figure holding the given axes
    layers = list(results)
    measures: list[str] = []
    for values in results.values():
        measures.extend(m for m in values if m not in measures)
    positions = np.arange(len(layers))
    width = 0.8 / max(1, len(measures))
    for j, measure in enumerate(measures):
        heights = [results[layer].get(measure, np.nan) for layer in layers]
        offset = (j - (len(measures) - 1) / 2) * width
        ax.bar(positions + offset, heights, width, label=measure.upper())
    ax.set_xticks(positions)
    ax.set_xticklabels(layers, rotation=30, ha="right")
    ax.set_ylim(0.0, 1.05)
    ax.set_ylabel("similarity (before vs after)")
    ax.set_title("Representation change per layer")
    if measures:
        ax.legend()
    if created:
        fig.tight_layout()
    return fig
