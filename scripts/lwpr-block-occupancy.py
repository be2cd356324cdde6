"""How many 4-field blocks the active fields of a cross2d update occupy, by field order.

A measurement behind the README's speed status (issue 2), not a test. The update runs the
active fields four at a time, one per AVX lane, gathering each batch's state from the fields
and scattering it back. Keeping the state in lane order instead (no gather or scatter) means
running every 4-field block that holds an active field, inactive lanes included; this counts
those blocks for the creation order the model has and for three spatial orders of the field
centres. Usage: target/pyenv/bin/python scripts/lwpr-block-occupancy.py [--seed S]
"""

import argparse
import math

import numpy as np

import lwl

LANES = 4


def morton(u):
    """Z-order code of integer grid coordinates `u` (n × 2)."""
    code = np.zeros(len(u), dtype=np.int64)
    for b in range(16):
        for j in range(2):
            code |= ((u[:, j] >> b) & 1) << (2 * b + j)
    return code


def hilbert(u, side):
    """Distance along the Hilbert curve over a `side` × `side` grid (side a power of 2)."""
    out = []
    for x, y in u:
        d, s = 0, side // 2
        while s > 0:
            rx, ry = int(x & s > 0), int(y & s > 0)
            d += s * s * ((3 * rx) ^ ry)
            if ry == 0:
                if rx == 1:
                    x, y = s - 1 - x, s - 1 - y
                x, y = y, x
            s //= 2
        out.append(d)
    return np.array(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--stream", type=int, default=100000)
    ap.add_argument("--queries", type=int, default=10000)
    a = ap.parse_args()
    x, y, _, _ = lwl.cross_data("cross2d", points=a.stream + a.queries, seed=a.seed)
    # The reference's cross2d settings of issue 2.
    model = lwl.LWPR(2, 1, init_d=50.0, init_alpha=250.0, w_gen=0.2)
    for i in range(a.stream):
        model.update(x[i], y[i : i + 1])
    c = model.centers(0)
    d = np.array([np.diag(m) for m in model.distance_metrics(0)])
    nf = len(c)
    # Active: activation above the default cutoff 0.001, i.e. q < -2 ln 0.001.
    q_lim = -2.0 * math.log(0.001)
    queries = x[a.stream :]
    q = ((queries[:, None, :] - c[None, :, :]) ** 2 * d[None, :, :]).sum(-1)
    active = q < q_lim
    n_active = active.sum(1)
    side = 1 << 10
    grid = np.clip(((c + 1.0) / 2.0 * (side - 1)).round().astype(int), 0, side - 1)
    orders = {
        "creation (as now)": np.arange(nf),
        "sorted by x2": np.argsort(c[:, 1], kind="stable"),
        "Morton": np.argsort(morton(grid), kind="stable"),
        "Hilbert": np.argsort(hilbert(grid, side), kind="stable"),
    }
    print(f"{nf} fields after {a.stream} samples (seed {a.seed}); {n_active.mean():.2f} active "
          f"fields per sample; gathered batches of {LANES}: "
          f"{np.ceil(n_active / LANES).mean():.2f} per sample")
    for name, perm in orders.items():
        pos = np.empty(nf, dtype=int)
        pos[perm] = np.arange(nf)
        blocks = np.array([len(set(pos[np.nonzero(row)[0]] // LANES)) for row in active])
        print(f"  {name:18s} blocks holding an active field: {blocks.mean():.2f} per sample "
              f"({LANES * blocks.mean():.1f} lanes)")


if __name__ == "__main__":
    main()
