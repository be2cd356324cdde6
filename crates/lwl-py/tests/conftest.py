"""Shared data for the tests: the cross function of ``shared/data/cross.md``."""

import numpy as np
import pytest


def cross(x: np.ndarray) -> np.ndarray:
    """f(x1, x2) of the cross benchmark, row-wise."""
    x1, x2 = x[:, 0], x[:, 1]
    return np.maximum.reduce(
        [np.exp(-10 * x1**2), np.exp(-50 * x2**2), 1.25 * np.exp(-5 * (x1**2 + x2**2))]
    )


def cross_data(n: int, seed: int, noise: float = 0.1):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, size=(n, 2))
    return x, cross(x) + noise * rng.standard_normal(n)


@pytest.fixture
def cross_train():
    return cross_data(3000, seed=1)


@pytest.fixture
def grid():
    g = np.linspace(-1, 1, 21)
    x = np.array([[a, b] for a in g for b in g])
    return x, cross(x)


# Every low-level class, with parameters that learn the cross function, and whether it
# gives a confidence (and Jacobian) and computes a prediction while learning.
LEARNERS = {
    "LWPR": dict(params=dict(init_d=50, w_gen=0.2), detailed=True, memory=False),
    "RFWR": dict(params=dict(init_d=50, penalty=1e-7), detailed=True, memory=False),
    "LWR": dict(params=dict(loo_points=300, h_grid=[16.0, 32.0, 64.0, 128.0, 256.0]),
                detailed=False, memory=True),
    "LWPLS": dict(params=dict(n_projections=2, loo_points=300, h_grid=[16.0, 32.0, 64.0, 128.0]),
                  detailed=False, memory=True),
}


def make(name, n_in=2, n_out=1, **params):
    import lwl

    return getattr(lwl, name)(n_in, n_out, **{**LEARNERS[name]["params"], **params})


def train(model, x, y):
    """Learns and, for the memory-based learners, selects the bandwidth."""
    model.update(x, y)
    if hasattr(model, "finish_training"):
        model.finish_training()
    return model


@pytest.fixture(params=list(LEARNERS))
def learner_name(request):
    return request.param
