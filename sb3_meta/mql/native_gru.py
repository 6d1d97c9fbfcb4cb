"""The final hidden state of a one-layer GRU, with a compiled CPU kernel for the recurrence.

:func:`gru_final_hidden` runs the recurrence of ``nn.GRU`` in ``gru_kernel.c`` (one call forward, one backward;
the input projections and the weight gradients stay single torch matrix products), with the same equations and
results equal to ``nn.GRU``'s to float32 rounding.

The kernel is compiled on first use with the system C compiler (``$CC``, else ``cc``) into
``$SB3_META_CACHE_DIR`` (default ``~/.cache/sb3_meta``), for the machine it runs on. Without a compiler,
for tensors that are not float32 on CPU (CUDA, float64), or with ``SB3_META_NATIVE_GRU=0``, the same
function runs ``nn.GRU``.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path
from typing import Any

import torch as th
from torch import nn
from torch.autograd.function import once_differentiable
from torch.func import functional_call

__all__ = ["available", "gru_final_hidden"]

_SOURCE = Path(__file__).with_name("gru_kernel.c")
# No -ffast-math (NaN must stay NaN); -fno-trapping-math only lets the compiler vectorise the clamps of exp.
_FLAGS = ("-O3", "-fno-trapping-math", "-shared", "-fPIC")


def available() -> bool:
    """Whether the compiled kernel is in use for float32 CPU tensors (compiles it on the first call)."""
    return _library() is not None


def _kernel_applies(*tensors: th.Tensor) -> bool:
    """Whether the kernel runs these tensors (``history`` first): float32 on CPU, non-empty, kernel built."""
    history = tensors[0]
    return (
        history.dim() == 3
        and history.shape[0] > 0
        and history.shape[1] > 0
        and all(t.device.type == "cpu" and t.dtype == th.float32 for t in tensors)
        and _library() is not None
    )


def gru_final_hidden(
    history: th.Tensor,
    weight_ih: th.Tensor,
    weight_hh: th.Tensor,
    bias_ih: th.Tensor,
    bias_hh: th.Tensor,
    fallback: nn.GRU | None = None,
) -> th.Tensor:
    """The final hidden state ``(B, U)`` of a one-layer GRU started from zeros over ``history (B, T, F)``.

    The weights are ``nn.GRU``'s (``weight_ih_l0 (3U, F)``, ``weight_hh_l0 (3U, U)``, ``bias_ih_l0``,
    ``bias_hh_l0``); gradients flow to every argument that requires them (first order only on the
    compiled path).

    :param fallback: the ``nn.GRU`` these weights belong to, called itself where the kernel does not run
        (cuDNN on CUDA); without it, ``nn.GRU`` runs the weights through ``torch.func.functional_call``
    """
    tensors = (history, weight_ih, weight_hh, bias_ih, bias_hh)
    gates = weight_hh.shape[0] if weight_hh.dim() == 2 else -1
    shapes_ok = (
        history.dim() == 3
        and weight_hh.dim() == 2
        and gates == 3 * weight_hh.shape[1]
        and tuple(weight_ih.shape) == (gates, history.shape[-1])
        and tuple(bias_ih.shape) == tuple(bias_hh.shape) == (gates,)
    )
    if not shapes_ok:
        raise ValueError(
            "gru_final_hidden needs history (B, T, F), weight_ih (3U, F), weight_hh (3U, U), biases (3U,); got "
            + ", ".join(str(tuple(t.shape)) for t in tensors)
        )
    if _kernel_applies(*tensors):
        return _GRU.apply(*tensors)
    if fallback is not None:
        return fallback(history)[1][-1]
    return _reference(*tensors)


def _reference(
    history: th.Tensor, weight_ih: th.Tensor, weight_hh: th.Tensor, bias_ih: th.Tensor, bias_hh: th.Tensor
) -> th.Tensor:
    """``nn.GRU`` with the given weights (``torch.func.functional_call`` on a module of that size)."""
    module = _module(history.shape[-1], weight_hh.shape[1])
    weights = {"weight_ih_l0": weight_ih, "weight_hh_l0": weight_hh, "bias_ih_l0": bias_ih, "bias_hh_l0": bias_hh}
    initial = history.new_zeros(1, history.shape[0], weight_hh.shape[1])
    _, hidden = functional_call(module, weights, (history, initial))
    return hidden[-1]


@functools.cache
def _module(input_size: int, hidden_size: int) -> nn.GRU:
    with th.random.fork_rng(devices=[]):  # its own initial weights are never used: leave the global RNG alone
        return nn.GRU(input_size, hidden_size, batch_first=True)


class _GRU(th.autograd.Function):
    """The final hidden state of a GRU over ``history (B, T, F)``, with the recurrence in the compiled kernel.

    The kernel's layouts put the batch last, ``(T, 3U, B)``: the input projections of all steps are one
    batched product straight into that layout (``history`` is read through a permuted view, not copied),
    and so are the input weights' gradients on the way back.
    """

    @staticmethod
    def forward(  # type: ignore[override]
        ctx: Any, history: th.Tensor, weight_ih: th.Tensor, weight_hh: th.Tensor, bias_ih: th.Tensor, bias_hh: th.Tensor
    ) -> th.Tensor:
        library = _library()
        assert library is not None
        batch, steps, _ = history.shape
        gates, units = weight_hh.shape
        x = history.detach().permute(1, 2, 0)  # (T, F, B) view
        weight_ih, weight_hh, bias_ih, bias_hh = (t.detach().contiguous() for t in (weight_ih, weight_hh, bias_ih, bias_hh))
        inputs = th.baddbmm(bias_ih.view(1, gates, 1), weight_ih.expand(steps, -1, -1), x)  # (T, 3U, B)
        hidden = history.new_empty(units, steps + 1, batch)
        saved = history.new_empty(steps, 4 * units, batch)
        scratch = history.new_empty(gates, batch)
        library.gru_forward(batch, steps, units, *(t.data_ptr() for t in (inputs, weight_hh, bias_hh, hidden, saved, scratch)))
        ctx.save_for_backward(history, weight_ih, weight_hh, hidden, saved)
        return hidden[:, steps].t().contiguous()

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad_hidden: th.Tensor) -> tuple[th.Tensor | None, ...]:  # type: ignore[override]
        library = _library()
        assert library is not None
        history, weight_ih, weight_hh, hidden, saved = ctx.saved_tensors
        units, steps, batch = hidden.shape[0], hidden.shape[1] - 1, hidden.shape[2]
        carry = grad_hidden.t().clone(memory_format=th.contiguous_format)  # the kernel overwrites it
        scratch = carry.new_empty(units, batch)
        grad_inputs = carry.new_empty(steps, 3 * units, batch)  # of x W_ih^T + b_ih
        grad_recurrent = carry.new_empty(3 * units, steps * batch)  # of h W_hh^T + b_hh, laid out (3U, T, B)
        library.gru_backward(
            batch,
            steps,
            units,
            *(t.data_ptr() for t in (weight_hh, hidden, saved, carry, scratch, grad_inputs, grad_recurrent)),
        )
        need = ctx.needs_input_grad
        grad_history = th.bmm(weight_ih.t().expand(steps, -1, -1), grad_inputs).permute(2, 0, 1) if need[0] else None
        grad_weight_ih = th.bmm(grad_inputs, history.transpose(0, 1)).sum(0) if need[1] else None
        grad_weight_hh = grad_recurrent @ hidden[:, :steps].reshape(units, -1).t() if need[2] else None
        grad_bias_ih = grad_inputs.sum((0, 2)) if need[3] else None
        grad_bias_hh = grad_recurrent.sum(1) if need[4] else None
        return grad_history, grad_weight_ih, grad_weight_hh, grad_bias_ih, grad_bias_hh


@functools.cache
def _library() -> ctypes.CDLL | None:
    if os.environ.get("SB3_META_NATIVE_GRU", "1") == "0":
        return None
    found = shutil.which("cc") or shutil.which("gcc")
    compiler = shlex.split(os.environ["CC"]) if os.environ.get("CC") else [found] if found else None
    if not compiler:
        warnings.warn("sb3_meta: no C compiler found, MQL's context encoders run nn.GRU (slower on CPU).", stacklevel=3)
        return None
    try:
        path = _build(compiler)
        library = ctypes.CDLL(str(path))
    except (OSError, subprocess.SubprocessError) as error:
        warnings.warn(f"sb3_meta: could not build the GRU kernel ({error}); MQL's context encoders run nn.GRU.", stacklevel=3)
        return None
    size, pointer = ctypes.c_long, ctypes.c_void_p
    library.gru_forward.argtypes = [size] * 3 + [pointer] * 6
    library.gru_backward.argtypes = [size] * 3 + [pointer] * 7
    library.gru_forward.restype = library.gru_backward.restype = None
    return library


def _build(compiler: list[str]) -> Path:
    """Compile the kernel for this machine into the cache (once per source, flags, compiler and CPU)."""
    source = _SOURCE.read_bytes()
    flags = [*_FLAGS, "-march=native"]
    key = hashlib.sha256(b"\0".join([source, " ".join(flags + compiler).encode(), _cpu_identity()]))
    name = f"gru_kernel-{key.hexdigest()[:16]}.so"
    directory = _cache_dir()
    path = directory / name
    if path.exists():
        return path
    handle, partial_name = tempfile.mkstemp(prefix=f"{name}.", suffix=".partial", dir=directory)
    os.close(handle)
    partial = Path(partial_name)
    try:
        errors = ""
        for attempt in (flags, list(_FLAGS)):  # without -march=native where the compiler refuses it
            command = [*compiler, *attempt, "-o", str(partial), str(_SOURCE), "-lm"]
            result = subprocess.run(command, capture_output=True, timeout=120)
            if result.returncode == 0:
                os.replace(partial, path)  # atomic: concurrent builders (test workers) never see half a file
                return path
            errors = result.stderr.decode(errors="replace").strip()
        raise subprocess.SubprocessError(f"{' '.join(compiler)} failed: {errors[-500:]}")
    finally:
        partial.unlink(missing_ok=True)


def _cache_dir() -> Path:
    """``$SB3_META_CACHE_DIR``, else ``~/.cache/sb3_meta`` (``$XDG_CACHE_HOME``), else a folder in the temp dir.

    The folder must belong to this user and not be writable by others: a library found there gets loaded.
    """
    user = getattr(os, "getuid", lambda: None)()
    configured = os.environ.get("SB3_META_CACHE_DIR")
    candidates = [Path(configured)] if configured else []
    if not configured:
        with contextlib.suppress(RuntimeError):  # no home folder
            candidates.append(Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "sb3_meta")
        candidates.append(Path(tempfile.gettempdir()) / f"sb3_meta-{user}")
    for directory in candidates:
        try:
            directory.mkdir(mode=0o700, parents=True, exist_ok=True)
            info = directory.stat()
        except OSError:
            continue
        private = user is None or (info.st_uid == user and not info.st_mode & 0o022)
        if private and os.access(directory, os.W_OK):
            return directory
    raise OSError(f"no private, writable cache folder for the GRU kernel among {[str(c) for c in candidates]}")


def _cpu_identity() -> bytes:
    """What -march=native depends on: the CPU's model and feature flags (Linux), else the platform's name."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        return "\n".join(sorted({line for line in lines if line.startswith(("model name", "flags"))})).encode()
    except OSError:
        return f"{platform.machine()} {platform.processor()}".encode()
