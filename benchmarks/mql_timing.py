"""Gradient steps per second of MQL (TD3 + GRU context) against SB3's TD3 with the same layer sizes.

Both models fill their replay buffers with the same number of random HalfCheetahVel transitions, then
time ``train(gradient_steps, batch_size)`` (SB3's TD3 update loop; MQL's adds the history gathers and
the GRU passes of actor, critic and their targets). MQL runs its compiled GRU kernel
(``gru_backend="native"``, ``sb3_meta.mql.native_gru``) and, in the same process, ``nn.GRU`` (the kernel
switched off, as the default ``gru_backend="torch"`` runs) for comparison.
Goal of the issue: the context costs at most 2x at H=20.

    python benchmarks/mql_timing.py --history-length 1 20 --gradient-steps 200 --repeats 3
"""

from __future__ import annotations

import argparse
import contextlib
import time
from collections.abc import Iterator
from unittest import mock

import torch as th
from stable_baselines3 import TD3

import sb3_meta
from sb3_meta.mql import MQL, ContextEncoder, native_gru
from sb3_meta.mql.policies import fused_contexts


def best_rates(runs: dict[str, tuple[object, bool]], gradient_steps: int, batch_size: int, repeats: int) -> dict[str, float]:
    """Best gradient steps/s of each ``(model, kernel on)``, the runs interleaved so that load drifts hit all alike."""
    for model, enabled in runs.values():
        with kernel(enabled):
            model.train(gradient_steps=20, batch_size=batch_size)  # warm-up
    best = dict.fromkeys(runs, 0.0)
    for _ in range(repeats):
        for name, (model, enabled) in runs.items():
            with kernel(enabled):
                start = time.perf_counter()
                model.train(gradient_steps=gradient_steps, batch_size=batch_size)
                best[name] = max(best[name], gradient_steps / (time.perf_counter() - start))
    return best


@contextlib.contextmanager
def kernel(enabled: bool) -> Iterator[None]:
    """Run MQL's context encoders through the compiled kernel (``True``) or ``nn.GRU`` (``False``)."""
    if enabled:
        if not native_gru.available():
            raise SystemExit("The GRU kernel could not be built here (no C compiler?): see sb3_meta/mql/native_gru.py.")
        yield
    else:
        with mock.patch.object(native_gru, "_library", lambda: None):
            yield


def gru_milliseconds(batch: int, length: int, units: int, input_dim: int, n_encoders: int, repeats: int) -> dict[str, float]:
    """The context encoders alone (one, or several fused into one call as MQL's two targets are):
    best ms of a forward + backward pass and of a gradient-free forward, with the kernel and with nn.GRU."""
    encoders = [ContextEncoder(input_dim, units, gru_backend="native") for _ in range(n_encoders)]
    history = th.randn(batch, length, input_dim)

    def contexts() -> th.Tensor:
        return encoders[0](history) if n_encoders == 1 else th.cat(fused_contexts(encoders, history), dim=1)

    times: dict[str, float] = {}
    for enabled in (True, False):
        name = "kernel" if enabled else "nn.GRU"
        with kernel(enabled):
            for label, grad in (("forward + backward", True), ("forward", False)):
                best = float("inf")
                for _ in range(repeats + 1):  # the first round warms up
                    start = time.perf_counter()
                    for _ in range(20):
                        with th.set_grad_enabled(grad):
                            hidden = contexts()
                        if grad:
                            hidden.sum().backward()
                    best = min(best, (time.perf_counter() - start) / 20 * 1e3)
                times[f"{name} {label}"] = best
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--history-length", type=int, nargs="+", default=[20])
    parser.add_argument("--context-size", type=int, default=15)
    parser.add_argument("--net-arch", type=int, nargs="+", default=[300, 300])
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--gradient-steps", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--fill", type=int, default=2000, help="random transitions in the buffer before timing")
    parser.add_argument("--num-threads", type=int, default=1)
    args = parser.parse_args()
    th.set_num_threads(args.num_threads)
    policy_kwargs = {"net_arch": args.net_arch}
    common = dict(learning_starts=args.fill, batch_size=args.batch_size, seed=0, device="cpu", policy_kwargs=policy_kwargs)
    td3 = TD3("MlpPolicy", sb3_meta.HalfCheetahVelEnv(seed=0), **common)
    td3.learn(args.fill)
    print(f"SB3 TD3 {args.net_arch}, batch {args.batch_size}; MQL with GRU {args.context_size}; best of {args.repeats}")
    print("| H | MQL steps/s | TD3 steps/s | MQL time / TD3 time | MQL with nn.GRU steps/s | its time / TD3 time |")
    print("| --- | --- | --- | --- | --- | --- |")
    for length in args.history_length:
        mql = MQL(
            "MlpPolicy",
            sb3_meta.HalfCheetahVelEnv(seed=0),
            history_length=length,
            context_size=args.context_size,
            gru_backend="native",
            **common,
        )
        mql.learn(args.fill)
        runs = {"td3": (td3, True), "kernel": (mql, True), "nn.GRU": (mql, False)}
        rate = best_rates(runs, args.gradient_steps, args.batch_size, args.repeats)
        cells = [f"{rate['kernel']:.1f}", f"{rate['td3']:.1f}", f"{rate['td3'] / rate['kernel']:.2f}x"]
        cells += [f"{rate['nn.GRU']:.1f}", f"{rate['td3'] / rate['nn.GRU']:.2f}x"]
        print(f"| {length} | " + " | ".join(cells) + " |", flush=True)
    input_dim = mql.policy.history_dim
    print(f"\nContext encoders alone, batch {args.batch_size}, {input_dim} inputs, ms, best of {args.repeats} x 20 calls")
    print("(2 encoders: fused into one call, as MQL's two target encoders are)")
    print("| H | encoders | kernel fwd+bwd | nn.GRU fwd+bwd | kernel fwd | nn.GRU fwd |")
    print("| --- | --- | --- | --- | --- | --- |")
    for length in args.history_length:
        for n_encoders in (1, 2):
            ms = gru_milliseconds(args.batch_size, length, args.context_size, input_dim, n_encoders, args.repeats)
            cells = [f"{ms[key]:.2f}" for key in ("kernel forward + backward", "nn.GRU forward + backward")]
            cells += [f"{ms[key]:.2f}" for key in ("kernel forward", "nn.GRU forward")]
            print(f"| {length} | {n_encoders} x {args.context_size} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
