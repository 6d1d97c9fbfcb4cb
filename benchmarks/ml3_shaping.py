"""ML3 loss shaping on sine-frequency regression (Bechtle et al., Sec. IV-B1, Fig. 5a/b).

Fit ω in sin(ωx) to samples of sin(νx), x ∈ [−1, 1], ν ∈ U[3, 6], ω₀ ∈ U[−3, 3]. Three losses at meta-test
(``--test-steps`` SGD steps at α = 0.5 on 100 held-out (ν, ω₀) per seed): the MSE, an ML3 loss meta-trained
with the MSE as outer loss, and an ML3 loss meta-trained with the shaping loss (ω − ν)². Prints the fraction of
held-out tasks that end with |ω − ν| < 0.1 and writes the Fig. 5a-like landscape plot.

    python benchmarks/ml3_shaping.py --seeds 0 1 2 3 4 --plot docs/img/ml3_shaping_landscape.png
"""

import argparse
import json
import time

import numpy as np
import torch as th

from sb3_meta.ml3.experiments import shaping_experiment
from sb3_meta.ml3.shaping import frequency_task, loss_landscape

NAMES = {"mse": "MSE", "ml3_mse": "ML3 (outer: MSE)", "ml3_shaped": "ML3 (outer: shaping)"}


def plot(result: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    problem, loss = result["problem"], result["losses"]["ml3_shaped"]
    omegas = np.linspace(-3.0, 8.0, 221)
    fig, axes = plt.subplots(2, 1, figsize=(6, 4.5), sharex=True)
    for nu, color in ((3.5, "C0"), (4.5, "C1"), (5.5, "C2")):
        task = frequency_task(nu, 0.0, problem.n_points, grid=problem.loss_input == "vector")
        for ax, values in (
            (axes[0], loss_landscape(problem, task, omegas, loss)),
            (axes[1], loss_landscape(problem, task, omegas)),
        ):
            values = (values - values.min()) / (np.ptp(values) + 1e-12)
            ax.plot(omegas, values, color=color, label=f"ν = {nu}")
            ax.axvline(nu, color="red", lw=0.8)
    axes[0].set_title("learned loss (ML3, shaped), normalised")
    axes[1].set_title("MSE, normalised")
    axes[1].set_xlabel("ω")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    print(f"landscape plot written to {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--meta-iterations", type=int, default=300)
    parser.add_argument("--inner-steps", type=int, default=20)
    parser.add_argument("--test-steps", type=int, default=20)
    parser.add_argument("--loss-input", choices=["vector", "pointwise"], default="vector")
    parser.add_argument("--plot", default="docs/img/ml3_shaping_landscape.png")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    th.set_num_threads(1)
    rows = []
    start = time.perf_counter()
    for seed in args.seeds:
        t0 = time.perf_counter()
        result = shaping_experiment(
            seed=seed,
            meta_iterations=args.meta_iterations,
            inner_steps=args.inner_steps,
            inner_lr=0.5,
            multi_step=True,
            test_steps=args.test_steps,
            n_points=100,
            loss_input=args.loss_input,
            max_grad_norm=1.0,
            tasks_per_iteration=4,
        )
        rows.append({"seed": seed, **result["success"]})
        print(
            f"seed {seed}: "
            + "  ".join(f"{NAMES[k]} {v:.2f}" for k, v in result["success"].items())
            + f"  ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
        if seed == args.seeds[0] and args.plot:
            plot(result, args.plot)
    for key, name in NAMES.items():
        values = np.array([row[key] for row in rows])
        print(f"{name}: fraction within 0.1 of ν = {values.mean():.2f} ± {values.std():.2f}")
    print(f"{time.perf_counter() - start:.0f} s total")
    if args.json:
        with open(args.json, "w") as file:
            json.dump({"args": vars(args), "rows": rows}, file, indent=1)


if __name__ == "__main__":
    main()
