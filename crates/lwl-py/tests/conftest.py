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
