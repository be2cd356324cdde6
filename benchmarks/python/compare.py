"""Side-by-side of lwl's LWPRRegressor and other online / nonparametric regressors, from
Python: nMSE on the test set, learning throughput and prediction cost.

    pip install ./crates/lwl-py -r benchmarks/python/requirements.txt
    python benchmarks/python/compare.py --dataset cross2d --repeats 3
    python benchmarks/python/compare.py --dataset arm7 --data-dir shared/data --repeats 1

Protocols (every random choice seeded by --seed):

* cross2d: a stream of 20,000 fresh points x ~ U[-1, 1]^2, y = f(x) + N(0, 0.1^2)
  (`shared/data/cross.md`), learned once in arrival order, in chunks of 1,000 for the
  incremental learners; test on the noiseless 41 x 41 grid.
* arm7: `arm7_train.csv` (45,000 x 21 -> 7 torques), `--epochs` passes, each in a fresh
  seeded shuffle, chunks of 1,000; test on `arm7_test.csv`.

nMSE is the test MSE over the population variance of the test targets, averaged over
outputs. "learn/s" is training samples divided by the time spent learning (for
KNeighborsRegressor: its `fit`); "us/pred" is the time of one batch `predict` over the test
set divided by its size (river: `predict_one` in a loop, its API). Times are medians over
--repeats fresh runs; they are wall-clock on a shared machine, so read them as rough.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
from sklearn.neighbors import KNeighborsRegressor
from sklearn.neural_network import MLPRegressor
from sklearn.preprocessing import StandardScaler

from lwl.sklearn import LWPRRegressor

CHUNK = 1000


def cross(x):
    x1, x2 = x[:, 0], x[:, 1]
    return np.maximum.reduce(
        [np.exp(-10 * x1**2), np.exp(-50 * x2**2), 1.25 * np.exp(-5 * (x1**2 + x2**2))]
    )


def cross2d(seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, size=(20_000, 2))
    y = cross(x) + 0.1 * rng.standard_normal(len(x))
    g = np.linspace(-1, 1, 41)
    xt = np.array([[a, b] for a in g for b in g])
    return x[None], y[None, :, None], xt, cross(xt)[:, None]  # one pass over fresh data


def arm7(data_dir, epochs, seed):
    def read(name):
        return np.loadtxt(Path(data_dir) / name, delimiter=",", skiprows=1)

    train, test = read("arm7_train.csv"), read("arm7_test.csv")
    x, y = train[:, :21], train[:, 21:]
    rng = np.random.default_rng(seed)
    orders = [rng.permutation(len(x)) for _ in range(epochs)]
    return (np.stack([x[o] for o in orders]), np.stack([y[o] for o in orders]),
            test[:, :21], test[:, 21:])


def nmse(pred, target):
    pred = pred.reshape(target.shape)
    return float(np.mean(np.mean((pred - target) ** 2, axis=0) / np.var(target, axis=0)))


class Incremental:
    """partial_fit over chunks; optional standardisation fitted on the training data."""

    def __init__(self, make, scale=False):
        self.make, self.scale = make, scale

    def learn(self, xs, ys):
        self.est = self.make()
        flat_x, flat_y = xs.reshape(-1, xs.shape[-1]), ys.reshape(-1, ys.shape[-1])
        self.sx = StandardScaler().fit(flat_x) if self.scale else None
        self.sy = StandardScaler().fit(flat_y) if self.scale else None
        start = time.perf_counter()
        for x, y in zip(xs, ys):
            if self.scale:
                x, y = self.sx.transform(x), self.sy.transform(y)
            for i in range(0, len(x), CHUNK):
                yi = y[i:i + CHUNK]
                self.est.partial_fit(x[i:i + CHUNK], yi[:, 0] if yi.shape[1] == 1 else yi)
        return time.perf_counter() - start

    def predict(self, xt):
        x = self.sx.transform(xt) if self.scale else xt
        start = time.perf_counter()
        p = self.est.predict(x)
        spent = time.perf_counter() - start
        p = p.reshape(len(xt), -1)
        return (self.sy.inverse_transform(p) if self.scale else p), spent


class Batch(Incremental):
    """`fit` on all training data (the last epoch: a nonparametric learner stores it once)."""

    def learn(self, xs, ys):
        self.est = self.make()
        x, y = xs[-1], ys[-1]
        self.sx = StandardScaler().fit(x) if self.scale else None
        self.sy = None
        start = time.perf_counter()
        self.est.fit(self.sx.transform(x) if self.scale else x, y[:, 0] if y.shape[1] == 1 else y)
        return time.perf_counter() - start

    def predict(self, xt):
        x = self.sx.transform(xt) if self.scale else xt
        start = time.perf_counter()
        p = self.est.predict(x)
        return p.reshape(len(xt), -1), time.perf_counter() - start


class River:
    """river's KNNRegressor (one model per output), learn_one / predict_one."""

    def __init__(self, window, scale=False):
        self.window, self.scale = window, scale

    def learn(self, xs, ys):
        from river import neighbors

        n_out = ys.shape[-1]
        self.models = [
            neighbors.KNNRegressor(engine=neighbors.LazySearch(window_size=self.window))
            for _ in range(n_out)
        ]
        x, y = xs[-1], ys[-1]  # one pass: river keeps only its window anyway
        self.sx = StandardScaler().fit(x) if self.scale else None
        if self.scale:
            x = self.sx.transform(x)
        rows = [dict(enumerate(r)) for r in x]
        start = time.perf_counter()
        for r, t in zip(rows, y):
            for m, tj in zip(self.models, t):
                m.learn_one(r, float(tj))
        return time.perf_counter() - start

    def predict(self, xt):
        x = self.sx.transform(xt) if self.scale else xt
        rows = [dict(enumerate(r)) for r in x]
        start = time.perf_counter()
        p = np.array([[m.predict_one(r) for m in self.models] for r in rows])
        return p, time.perf_counter() - start


def learners(dataset, args):
    if dataset == "cross2d":
        return {
            "lwl LWPRRegressor (init_d=50, init_alpha=250, w_gen=0.2)": Incremental(
                lambda: LWPRRegressor(init_d=50, init_alpha=250, w_gen=0.2, normalize=False)),
            "sklearn KNeighborsRegressor (k=5)": Batch(lambda: KNeighborsRegressor()),
            "sklearn MLPRegressor.partial_fit (100 tanh)": Incremental(
                lambda: MLPRegressor(hidden_layer_sizes=(100,), activation="tanh",
                                     learning_rate_init=0.01, random_state=args.seed)),
            "river KNNRegressor (k=5, window 1000)": River(1000),
        }
    lwpr = dict(init_d=args.arm7_init_d, init_alpha=args.arm7_init_alpha, w_gen=0.2,
                normalize=True)
    text = ", ".join(f"{k}={v}" for k, v in lwpr.items())
    return {
        f"lwl LWPRRegressor ({text})": Incremental(lambda: LWPRRegressor(**lwpr)),
        "sklearn KNeighborsRegressor (k=5, standardised)": Batch(
            lambda: KNeighborsRegressor(), scale=True),
        "sklearn MLPRegressor.partial_fit (100 relu, standardised)": Incremental(
            lambda: MLPRegressor(hidden_layer_sizes=(100,), random_state=args.seed),
            scale=True),
        "river KNNRegressor (k=5, window 1000, standardised)": River(1000, scale=True),
    }


def run(dataset, args):
    if dataset == "cross2d":
        xs, ys, xt, yt = cross2d(args.seed)
    else:
        xs, ys, xt, yt = arm7(args.data_dir, args.epochs, args.seed)
    n_learn = xs.shape[0] * xs.shape[1]
    print(f"\n## {dataset}: {n_learn} training presentations, {len(xt)} test points, "
          f"seed {args.seed}, median of {args.repeats}\n")
    print("| learner | nMSE | learn samples/s | µs per prediction |")
    print("|---|---|---|---|")
    for name, learner in learners(dataset, args).items():
        if args.only and args.only not in name:
            continue
        learn_t, pred_t, scores = [], [], []
        for _ in range(args.repeats):
            spent = learner.learn(xs, ys)
            presented = n_learn if not isinstance(learner, (Batch, River)) else xs.shape[1]
            pred, p_spent = learner.predict(xt)
            learn_t.append(presented / spent)
            pred_t.append(p_spent * 1e6 / len(xt))
            scores.append(nmse(pred, yt))
        extra = ""
        if isinstance(learner.__dict__.get("est"), LWPRRegressor):
            m = learner.est.model_
            extra = f" — fields {m.n_fields}, mean projections {m.mean_projections:.2f}"
        print(f"| {name}{extra} | {statistics.median(scores):.4f} | "
              f"{statistics.median(learn_t):,.0f} | {statistics.median(pred_t):.2f} |",
              flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", choices=["cross2d", "arm7", "all"], default="all")
    ap.add_argument("--data-dir", default=str(Path(__file__).resolve().parents[3] / "shared/data"))
    ap.add_argument("--epochs", type=int, default=1, help="passes over arm7_train.csv")
    ap.add_argument("--arm7-init-d", type=float, default=1.0)
    ap.add_argument("--arm7-init-alpha", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", default="", help="run only learners whose name contains this")
    args = ap.parse_args()
    for d in (["cross2d", "arm7"] if args.dataset == "all" else [args.dataset]):
        run(d, args)


if __name__ == "__main__":
    main()
