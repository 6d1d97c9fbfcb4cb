"""Torch threads for one phase only (the meta-update), set and restored around it."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch as th

from sb3_meta.common.checks import check_count

__all__ = ["torch_threads"]


@contextlib.contextmanager
def torch_threads(n_threads: int | None) -> Iterator[None]:
    """Run the ``with`` block with ``n_threads`` torch threads (``None``: leave them as they are), then restore them.

    Sampling runs the small policy forward of every env step, where one thread is fastest (and a
    ``RayVecEnv``'s workers want the other cores); the meta-update's large batched matrix products can use the
    cores the sampler does not.
    """
    if n_threads is None:
        yield
        return
    n_threads = check_count("update_threads", n_threads)
    previous = th.get_num_threads()
    th.set_num_threads(n_threads)
    try:
        yield
    finally:
        th.set_num_threads(previous)
