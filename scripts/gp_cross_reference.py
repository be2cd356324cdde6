#!/usr/bin/env python3
"""A batch reference for the cross2d fixed-set figures: Gaussian-process regression
(scikit-learn, squared-exponential kernel with one length scale per input plus a white
noise term, hyperparameters by maximum marginal likelihood, best of 11 starts) fitted to exactly the data
`lwl eval --dataset cross2d --points N --seed S` learns from (`lwl.cross_data`, the same
arrays `lwl dataset` writes).

It measures how low a near-optimal batch smoother gets with the benchmark's noise
(standard deviation 0.1) and N points; it is a measurement, not a test.

    target/pyenv/bin/python scripts/gp_cross_reference.py [--points 500] [--seeds 1-10]
                                                          [--kernel rbf|matern32|matern52]

Prints one JSON object: the per-seed nMSE on the 41 x 41 test grid, their mean and
standard deviation, and the fitted kernels. Needs the lwl package, numpy and scikit-learn
(the test environment under target/pyenv has all three).
"""
import argparse
import json

import lwl
import numpy as np
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Matern, WhiteKernel


def seeds(text):
    lo, _, hi = text.partition("-")
    return range(int(lo), int(hi or lo) + 1)


def kernel(kind, n_in):
    scales, bounds = [0.3] * n_in, (0.01, 3.0)
    base = {
        "rbf": RBF(scales, bounds),
        "matern32": Matern(scales, bounds, nu=1.5),
        "matern52": Matern(scales, bounds, nu=2.5),
    }[kind]
    return ConstantKernel(0.1, (1e-3, 10.0)) * base + WhiteKernel(0.01, (1e-4, 1.0))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=500)
    ap.add_argument("--seeds", type=seeds, default=seeds("1-10"))
    ap.add_argument("--kernel", choices=["rbf", "matern32", "matern52"], default="rbf")
    args = ap.parse_args()
    per_seed, kernels = {}, {}
    for s in args.seeds:
        x, y, xt, yt = lwl.cross_data("cross2d", points=args.points, seed=s)
        gp = GaussianProcessRegressor(
            kernel(args.kernel, x.shape[1]), normalize_y=True,
            n_restarts_optimizer=10, random_state=s,
        ).fit(x, y)
        per_seed[s] = float(np.mean((gp.predict(xt) - yt) ** 2) / np.var(yt))
        kernels[s] = f"{gp.kernel_}, log marginal likelihood {gp.log_marginal_likelihood_value_:.2f}"
    values = np.array(list(per_seed.values()))
    print(json.dumps({
        "kernel": args.kernel, "points": args.points, "nmse": per_seed,
        "nmse_mean": float(values.mean()), "nmse_sd": float(values.std(ddof=1)) if len(values) > 1 else None,
        "fitted": kernels,
    }, indent=1))


if __name__ == "__main__":
    main()
