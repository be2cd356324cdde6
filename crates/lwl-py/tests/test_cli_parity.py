"""The Python package computes exactly what the `lwl` command line computes.

Same CSV files, same parameters (given to the CLI as `--set key=value` text and to Python as
keyword arguments), temporal order, one pass: the per-output nMSE, field counts and mean
projections `lwl eval --json` reports must equal those of `lwl.LWPR` on the same rows.
"""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import lwl

from conftest import cross

REPO = Path(__file__).resolve().parents[3]


def lwl_binary():
    candidates = [os.environ.get("LWL_BIN"), REPO / "target/release/lwl",
                  REPO / "target/debug/lwl", shutil.which("lwl")]
    for c in candidates:
        if c and Path(c).is_file():
            return str(c)
    pytest.skip("the lwl binary is not built (cargo build -p lwl-cli, or set LWL_BIN)")


def write_csv(path, x, y):
    cols = [f"x{i}" for i in range(x.shape[1])] + [f"y{j}" for j in range(y.shape[1])]
    with open(path, "w") as f:
        f.write(",".join(cols) + "\n")
        for row in np.hstack([x, y]):
            f.write(",".join(repr(float(v)) for v in row) + "\n")  # repr: exact round trip


def nmse(pred, target):
    mse = np.mean((pred - target) ** 2, axis=0)
    var = np.var(target, axis=0)
    return np.where(var > 0, mse / np.where(var > 0, var, 1), mse)


PARAMS = [
    dict(init_d=30.0, w_gen=0.2, init_alpha=100.0),
    dict(init_d=[20.0, 40.0, 60.0], meta=True, norm_in=[1.0, 2.0, 0.5], norm_out=[2.0, 0.5]),
    dict(init_d=15.0, diag_only=False, kernel="bisquare", penalty=1e-4, max_projections=2),
]


@pytest.mark.parametrize("params", PARAMS)
def test_same_figures_as_lwl_eval(tmp_path, params):
    binary = lwl_binary()
    rng = np.random.default_rng(42)
    n_train, n_test = 2000, 300
    x = rng.uniform(-1, 1, size=(n_train + n_test, 3))
    f = cross(x)
    y = np.column_stack([f + 0.1 * rng.standard_normal(len(x)), np.sin(3 * x[:, 2]) + x[:, 0]])
    write_csv(tmp_path / "train.csv", x[:n_train], y[:n_train])
    write_csv(tmp_path / "test.csv", x[n_train:], y[n_train:])

    def text(v):
        if isinstance(v, bool):
            return str(v).lower()
        if isinstance(v, str):
            return v
        if isinstance(v, list):
            return ",".join(repr(float(a)) for a in v)
        return repr(v)

    cmd = [binary, "eval", "--train", str(tmp_path / "train.csv"),
           "--test", str(tmp_path / "test.csv"), "--targets", "y0,y1",
           "--order", "temporal", "--epochs", "1", "--json"]
    for k, v in params.items():
        cmd += ["--set", f"{k}={text(v)}"]
    report = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)

    m = lwl.LWPR(3, 2, **params)
    m.update(x[:n_train], y[:n_train])
    pred = m.predict(x[n_train:])
    assert report["presentations"] == n_train
    assert report["n_rfs"] == m.n_fields
    assert report["mean_projections"] == pytest.approx(m.mean_projections, rel=1e-15)
    np.testing.assert_allclose(report["nmse"], nmse(pred, y[n_train:]), rtol=1e-12)


def read_csv(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


@pytest.mark.parametrize("name,irrelevant", [("cross2d", 0), ("cross10d", 2), ("cross20d", 1)])
def test_cross_data_is_what_lwl_dataset_writes(tmp_path, name, irrelevant):
    x, y, xt, yt = lwl.cross_data(name, points=64, seed=5, irrelevant=irrelevant)
    n_in = {"cross2d": 2, "cross10d": 10, "cross20d": 20}[name] + irrelevant
    assert x.shape == (64, n_in) and y.shape == (64,)
    assert xt.shape == (1681, n_in) and yt.shape == (1681,)
    # The test targets are the noiseless function on the grid (independent formula), the
    # training targets carry the benchmark's noise of standard deviation 0.1.
    g = -1 + 0.05 * np.arange(41)
    grid = np.array([[a, b] for a in g for b in g])
    np.testing.assert_allclose(yt, cross(grid), rtol=0, atol=1e-15)
    if name == "cross2d":
        np.testing.assert_array_equal(xt[:, :2], grid)
        assert 0.05 < np.std(y - cross(x)) < 0.15
    tr, te = tmp_path / "train.csv", tmp_path / "test.csv"
    subprocess.run([lwl_binary(), "dataset", "--dataset", name, "--points", "64", "--seed", "5",
                    "--irrelevant", str(irrelevant), "--train-out", str(tr),
                    "--test-out", str(te)], check=True)
    for (xa, ya), path in (((x, y), tr), ((xt, yt), te)):
        header, rows = read_csv(path)
        assert header == [f"x{i + 1}" for i in range(n_in)] + ["y"]
        np.testing.assert_array_equal(rows[:, :-1], xa)  # bit for bit: CSV text round-trips
        np.testing.assert_array_equal(rows[:, -1], ya)


def test_cross_data_refuses_unknown_names():
    with pytest.raises(ValueError, match="unknown dataset `cross3d`"):
        lwl.cross_data("cross3d")
