"""A model can be used from several Python threads at once for prediction."""

import threading
import time

import numpy as np

import lwl


def test_concurrent_predictions_equal_serial(cross_train, grid):
    m = lwl.LWPR(2, 1, init_d=50)
    m.update(*cross_train)
    xt = grid[0]
    expected = m.predict(xt)
    expected_conf = m.predict(xt, return_conf=True)[1]
    results, errors = {}, []
    barrier = threading.Barrier(6)

    def work(k):
        try:
            barrier.wait()
            for _ in range(20):
                if k % 2:
                    y = m.predict(xt)
                else:
                    y, c = m.predict(xt, return_conf=True)
                    np.testing.assert_array_equal(c, expected_conf)
                np.testing.assert_array_equal(y, expected)
            results[k] = True
        except Exception as e:  # reported below, on the main thread
            errors.append(e)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert len(results) == 6


def test_update_during_a_prediction_is_refused_not_raced(cross_train):
    """pyo3's borrow check turns a concurrent update into RuntimeError instead of a race."""
    m = lwl.LWPR(2, 1, init_d=50)
    m.update(*cross_train)
    big = np.tile(cross_train[0], (400, 1))  # 1.2 M predictions: long enough to overlap
    started = threading.Event()

    def predict():
        started.set()
        while True:
            try:
                m.predict(big)
                return
            except RuntimeError:  # the main thread's update held the model: try again
                pass

    t = threading.Thread(target=predict)
    t.start()
    started.wait()
    refused = False
    deadline = time.monotonic() + 60
    while t.is_alive() and not refused and time.monotonic() < deadline:
        try:
            m.update([0.0, 0.0], [0.0])
        except RuntimeError as e:
            assert "borrow" in str(e).lower()
            refused = True
    t.join()
    assert refused
