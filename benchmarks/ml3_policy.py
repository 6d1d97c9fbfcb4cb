"""ML3 for model-free policy learning on Navigation2D (Bechtle et al., Sec. IV-A3, Alg. 4, Fig. 4), small budget.

Meta-train a PolicyLoss (inputs: state, Gaussian mean and std, goal) on 20 train goals: fresh 32-32 policy per goal
and outer iteration, ``--inner-steps`` SGD steps (α = 0.5) on the learned loss, outer objective the policy-gradient
surrogate on fresh episodes of the updated policy (averaged over the inner steps, Alg. 4). Meta-test on 10
held-out goals: a fresh policy trained with the learned loss (SGD, α = 0.5) vs the task loss (the vanilla policy
gradient, with Adam 1e-2 and with SGD 0.5). Reports the samples to reach 80% of the task loss's (Adam) final
improvement, and the learned loss applied to policies of other depths (Fig. 4c/d).

    python benchmarks/ml3_policy.py --seeds 0 1 2
"""

import argparse
import json
import math
import time

import numpy as np
import torch as th

from sb3_meta.ml3.experiments import policy_experiment
from sb3_meta.ml3.policy import samples_to_fraction


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--meta-iterations", type=int, default=150)
    parser.add_argument("--inner-steps", type=int, default=2)
    parser.add_argument("--ml3-steps", type=int, default=20)
    parser.add_argument("--task-loss-steps", type=int, default=40)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    th.set_num_threads(1)
    rows = []
    start = time.perf_counter()
    for seed in args.seeds:
        t0 = time.perf_counter()
        result = policy_experiment(
            seed=seed,
            meta_iterations=args.meta_iterations,
            inner_steps=args.inner_steps,
            inner_lr=0.5,
            outer_lr=3e-3,
            tasks_per_iteration=4,
            ml3_steps=args.ml3_steps,
            task_loss_steps=args.task_loss_steps,
            log_std_init=-2.3,
            test_architectures=[(32,), (32, 32, 32)],
        )
        row: dict = {"seed": seed, "samples": {}, "final_return": {}, "initial_return": {}}
        reference = result["task_loss"]
        finals = [float(np.mean(r.returns[-5:])) for r in reference]
        methods = {"ml3": result["ml3"], "task_loss_adam": reference, "task_loss_sgd": result["task_loss_sgd"]}
        methods.update({f"ml3_arch{list(a)}": fits for a, fits in result["architectures"].items() if a != (32, 32)})
        for name, fits in methods.items():
            samples = [samples_to_fraction(f, f.returns[0], final) for f, final in zip(fits, finals)]
            row["samples"][name] = float(np.median(samples))
            row["final_return"][name] = float(np.mean([np.mean(f.returns[-3:]) for f in fits]))
            row["initial_return"][name] = float(np.mean([f.returns[0] for f in fits]))
        rows.append(row)
        print(
            f"seed {seed} ({time.perf_counter() - t0:.0f} s): median samples to 80% of the task loss's final improvement "
            + ", ".join(f"{k} {v:.0f}" for k, v in row["samples"].items()),
            flush=True,
        )
        print(
            "    return first -> last: "
            + ", ".join(f"{k} {row['initial_return'][k]:.1f} -> {row['final_return'][k]:.1f}" for k in row["samples"]),
            flush=True,
        )
    for name in rows[0]["samples"]:
        values = np.array([r["samples"][name] for r in rows])
        finite = values[np.isfinite(values)]
        mean = f"{finite.mean():.0f}" if len(finite) else "inf"
        print(
            f"{name}: samples to 80% {mean} (seeds reaching it: {len(finite)}/{len(values)}), final return "
            f"{np.mean([r['final_return'][name] for r in rows]):.1f}"
        )
    print(f"{time.perf_counter() - start:.0f} s total")
    if args.json:
        with open(args.json, "w") as file:
            json.dump({"args": vars(args), "rows": rows}, file, indent=1, default=lambda v: None if v == math.inf else v)


if __name__ == "__main__":
    main()
