"""ML3 sine regression (Bechtle et al., Sec. IV-A1 and appendix): learned loss vs MSE at meta-test.

Meta-train a loss on 100 points of sin(x − π), x ∈ [−2, 2] (a fresh 40-40 MLP every outer iteration,
``--inner-steps`` SGD steps at α = 1e-3, Adam η = 1e-3 on the loss); meta-test on 10 held-out tasks
A sin(x − ω), A ∈ [0.2, 5], ω ∈ [−π, π]: MSE after 100 SGD steps (α = 1e-3) with the learned loss vs with the MSE.

    python benchmarks/ml3_sine.py --seeds 0 1 2 3 4
"""

import argparse
import json
import time

import numpy as np
import torch as th

from sb3_meta.ml3.experiments import sine_experiment


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--meta-iterations", type=int, default=300)
    parser.add_argument("--inner-steps", type=int, default=5)
    parser.add_argument("--multi-step", action="store_true", help="meta-update after every inner step")
    parser.add_argument("--test-steps", type=int, default=100)
    parser.add_argument("--json", default=None, help="write the per-seed numbers to this file")
    args = parser.parse_args()
    th.set_num_threads(1)
    rows = []
    start = time.perf_counter()
    for seed in args.seeds:
        t0 = time.perf_counter()
        result = sine_experiment(
            seed=seed,
            meta_iterations=args.meta_iterations,
            inner_steps=args.inner_steps,
            multi_step=args.multi_step,
            test_steps=args.test_steps,
        )
        rows.append({"seed": seed, "ml3": float(np.mean(result["ml3"])), "mse": float(np.mean(result["mse"]))})
        print(
            f"seed {seed}: meta-test MSE after {args.test_steps} steps, "
            f"ML3 {rows[-1]['ml3']:.3f}  MSE-trained {rows[-1]['mse']:.3f}"
            f"  ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    ml3, mse = np.array([r["ml3"] for r in rows]), np.array([r["mse"] for r in rows])
    print(
        f"ML3 {ml3.mean():.3f} ± {ml3.std():.3f} | MSE {mse.mean():.3f} ± {mse.std():.3f} | "
        f"ML3 better on {int((ml3 < mse).sum())}"
        f"/{len(rows)} seeds | {time.perf_counter() - start:.0f} s total"
    )
    if args.json:
        with open(args.json, "w") as file:
            json.dump({"args": vars(args), "rows": rows}, file, indent=1)


if __name__ == "__main__":
    main()
