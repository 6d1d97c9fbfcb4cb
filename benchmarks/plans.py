"""Benchmark plans: the settings, seeds, budget, protocol and target of a reproduction, fixed before its first run.

A plan is a YAML file under ``benchmarks/plans/`` read with ``yaml.safe_load`` (plain types only; an activation
function is named by its class in ``torch.nn``). Every run of a plan records the plan's name in its ``run.json``
so that the report shows every run of every plan.
"""

from __future__ import annotations

import pathlib
from typing import Any

import torch as th
import yaml

PLANS = pathlib.Path(__file__).resolve().parent / "plans"


def load_plan(name: str) -> dict[str, Any]:
    """The plan ``benchmarks/plans/<name>.yml`` as a dict, with ``settings`` ready to pass to the algorithm."""
    path = PLANS / f"{name}.yml"
    if not path.exists():
        known = sorted(p.stem for p in PLANS.glob("*.yml"))
        raise SystemExit(f"error: no plan {name!r} under {PLANS} (plans: {', '.join(known)})")
    plan = yaml.safe_load(path.read_text())
    if plan.get("name") != name:
        raise SystemExit(f"error: {path} names itself {plan.get('name')!r}, expected {name!r}")
    return plan


def algorithm_kwargs(plan: dict[str, Any]) -> dict[str, Any]:
    """The plan's ``settings`` with ``policy_kwargs.activation_fn`` turned from a name into the ``torch.nn`` class."""
    kwargs = dict(plan.get("settings", {}))
    policy_kwargs = dict(kwargs.get("policy_kwargs", {}))
    if "activation_fn" in policy_kwargs:
        policy_kwargs["activation_fn"] = getattr(th.nn, policy_kwargs["activation_fn"])
        kwargs["policy_kwargs"] = policy_kwargs
    return kwargs
