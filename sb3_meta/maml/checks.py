"""Argument checks of the MAML/ANIL constructors."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from gymnasium import spaces

from sb3_meta.common.checks import check_number
from sb3_meta.common.maml.functional import ADAPT_CHOICES

__all__ = ["check_adapt_layers", "check_loss_weights", "check_observation_space", "check_policy"]


def check_adapt_layers(adapt_layers: str) -> str:
    """``adapt_layers`` if it is ``"all"`` (MAML) or ``"head"`` (ANIL), else a ``ValueError``."""
    if adapt_layers not in ADAPT_CHOICES:
        raise ValueError(f"Unknown adapt_layers={adapt_layers!r}: accepted values are 'all' (MAML) and 'head' (ANIL).")
    return adapt_layers


def check_policy(policy: Any, policy_kwargs: dict[str, Any] | None) -> None:
    if policy_kwargs and "use_sde" in policy_kwargs:
        raise ValueError("MAML/ANIL do not support gSDE policies (use_sde in policy_kwargs): use a plain Gaussian policy.")
    if policy in ("CnnPolicy", "MultiInputPolicy"):
        raise ValueError(
            f"Unknown policy {policy!r}: MAML/ANIL offer 'MlpPolicy' only (or an ActorCriticPolicy subclass with a flat "
            "features extractor). The inner loop evaluates the actor functionally, batched over tasks; SB3's CNN and "
            "multi-input extractors are not supported."
        )


def check_observation_space(space: spaces.Space) -> None:
    if not isinstance(space, spaces.Box) or len(space.shape or ()) != 1:
        raise ValueError(
            f"MAML/ANIL take flat Box observations (MlpPolicy), got {space}. Image or dict observations are not supported: "
            "flatten them in the env (gymnasium.wrappers.FlattenObservation)."
        )


def check_loss_weights(weights: Sequence[float] | None, inner_steps: int) -> list[float]:
    if weights is None:
        return [0.0] * (inner_steps - 1) + [1.0]
    message = (
        f"inner_loss_weights must hold {inner_steps} finite non-negative weights (one per inner step) with a positive sum"
    )
    if isinstance(weights, (str, bytes)) or not isinstance(weights, Sequence):
        raise ValueError(f"{message}, got {weights!r}.")
    checked = [check_number(f"inner_loss_weights[{i}]", w, non_negative=True) for i, w in enumerate(weights)]
    if len(checked) != inner_steps or sum(checked) <= 0:
        raise ValueError(f"{message}, got {list(weights)}.")
    return checked
