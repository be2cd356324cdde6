"""Pickling, copying and files go through the Rust serialisation."""

import copy
import pickle

import numpy as np

import lwl


def test_pickle_round_trip_predicts_and_learns_identically(cross_train, grid):
    x, y = cross_train
    m = lwl.LWPR(2, 1, init_d=50, meta=True)
    m.update(x[:1500], y[:1500])
    for proto in range(2, pickle.HIGHEST_PROTOCOL + 1):
        c = pickle.loads(pickle.dumps(m, protocol=proto))
        assert c == m and c is not m
        np.testing.assert_array_equal(c.predict(grid[0], return_conf=True)[1],
                                      m.predict(grid[0], return_conf=True)[1])
    c = pickle.loads(pickle.dumps(m))
    pm = m.update(x[1500:], y[1500:])
    pc = c.update(x[1500:], y[1500:])
    np.testing.assert_array_equal(pm, pc)
    assert c == m
    np.testing.assert_array_equal(c.predict(grid[0]), m.predict(grid[0]))


def test_copy_and_deepcopy_are_independent(cross_train):
    x, y = cross_train
    m = lwl.LWPR(2, 1)
    m.update(x[:200], y[:200])
    for c in (copy.copy(m), copy.deepcopy(m)):
        assert c == m
        c.update(x[200:300], y[200:300])
        assert c != m
        assert m.n_updates == 200


def test_save_load(tmp_path, cross_train, grid):
    x, y = cross_train
    m = lwl.LWPR(2, 1, init_d=50)
    m.update(x, y)
    path = tmp_path / "model.lwl"
    m.save(path)
    assert path.read_bytes() == m.to_bytes()
    loaded = lwl.LWPR.load(str(path))
    assert loaded == m
    np.testing.assert_array_equal(loaded.predict(grid[0]), m.predict(grid[0]))
