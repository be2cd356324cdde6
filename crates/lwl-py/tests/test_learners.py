"""What every low-level class (LWPR, RFWR, LWR, LWPLS) shares: learning the cross function,
bad input leaving the model unchanged, pickling, files and concurrent prediction."""

import copy
import pickle
import threading

import numpy as np
import pytest

import lwl

from conftest import LEARNERS, make, train


@pytest.fixture
def trained(learner_name, cross_train):
    x, y = cross_train
    return train(make(learner_name), x[:1500], y[:1500])


def unchanged(model, call):
    before = copy.deepcopy(model)
    assert before == model
    call()
    assert model == before


def test_learns_cross(learner_name, cross_train, grid):
    m = train(make(learner_name), *cross_train)
    xt, yt = grid
    pred = m.predict(xt)
    assert pred.shape == (len(xt), 1)
    assert np.mean((pred[:, 0] - yt) ** 2) / np.var(yt) < 0.15


def test_update_return_value(learner_name, cross_train):
    x, y = cross_train
    out = make(learner_name).update(x[:50], y[:50])
    if LEARNERS[learner_name]["memory"]:
        assert out is None
    else:
        assert out.shape == (50,)


@pytest.mark.parametrize(
    "x, y, match",
    [
        ([0.1, np.nan], [1.0], r"x\[1\] is not finite"),
        ([0.1, 0.2], [np.inf], r"y\[0\] is not finite"),
        ([[0.1, 0.2], [0.3, -np.inf]], [1.0, 2.0], r"x\[1, 1\] is not finite"),
        ([0.1, 0.2, 0.3], [1.0], "expected 2 inputs, got 3"),
        ([[0.1, 0.2, 0.3]], [1.0], "expected 2 columns"),
        ([[0.1, 0.2], [0.3, 0.4]], [1.0], r"y: expected shape \(2, 1\)"),
        (np.zeros((2, 2, 2)), [1.0], "1-D or 2-D"),
    ],
)
def test_bad_update_is_value_error_and_changes_nothing(trained, x, y, match):
    def call():
        with pytest.raises(ValueError, match=match):
            trained.update(x, y)

    unchanged(trained, call)


def test_bad_predict_and_dtype(trained):
    def call():
        with pytest.raises(ValueError, match=r"x\[0\] is not finite"):
            trained.predict([np.nan, 0.0])
        with pytest.raises(ValueError, match="expected 2 columns"):
            trained.predict(np.zeros((4, 3)))
        with pytest.raises(TypeError, match="not supported"):
            trained.update(np.array([1 + 2j, 0.5]), [1.0])

    unchanged(trained, call)


def test_overflow_after_normalisation_late_in_a_batch_changes_nothing(learner_name, cross_train):
    """Finite input whose normalised value overflows is refused by the core mid-batch; the
    memory-based learners store a batch all or nothing."""
    if not LEARNERS[learner_name]["memory"]:
        pytest.skip("the incremental learners learn row by row (see docs/python.md)")
    x, y = cross_train
    m = train(make(learner_name, norm_in=[1e-300, 1.0]), x[:200], y[:200])
    bad = x[200:300].copy()
    bad[60, 0] = 1e300

    def call():
        with pytest.raises(ValueError, match="not finite"):
            m.update(bad, y[200:300])

    unchanged(m, call)


@pytest.mark.parametrize(
    "name, params, match",
    [
        ("RFWR", dict(w_gen=1.5), "w_gen"),
        ("RFWR", dict(init_d=[1.0, 2.0, 3.0]), "init_d"),
        ("RFWR", dict(kernel="cosine"), "kernel"),
        ("RFWR", dict(no_such_key=1), "unknown parameter `no_such_key`; valid keys: init_d"),
        ("LWR", dict(h=-1.0), "h"),
        ("LWR", dict(cutoff=1.0), "cutoff"),
        ("LWR", dict(norm_in=[1.0]), "norm_in"),
        ("LWR", dict(index="octree"), "index"),
        ("LWR", dict(h_grid=[]), "h_grid"),
        ("LWR", dict(phi=0.5), "unknown parameter `phi`"),
        ("LWPLS", dict(phi=0.0), "phi"),
        ("LWPLS", dict(n_projections=3), "n_projections"),
        ("LWPLS", dict(no_such_key=1), "unknown parameter `no_such_key`; valid keys: h"),
    ],
)
def test_bad_parameters_are_value_errors(name, params, match):
    with pytest.raises(ValueError, match=match):
        getattr(lwl, name)(2, 1, **params)


def test_parameters_round_trip(learner_name):
    m = make(learner_name, norm_in=[2.0, 0.5], norm_out=[3.0])
    p = m.get_params()
    assert p["n_in"] == 2 and p["n_out"] == 1 and p["norm_in"] == [2.0, 0.5]
    assert getattr(m, "kernel") == "gaussian"
    rebuilt = type(m)(p.pop("n_in"), p.pop("n_out"), **p)
    assert rebuilt == m and rebuilt.get_params() == m.get_params()
    with pytest.raises(AttributeError):
        m.no_such_parameter


def test_confidence_only_where_the_core_has_one(trained, learner_name, grid):
    if LEARNERS[learner_name]["detailed"]:
        y, conf, jac = trained.predict(grid[0], return_conf=True, return_jacobian=True)
        np.testing.assert_allclose(y, trained.predict(grid[0]), rtol=1e-12, atol=1e-14)
        assert conf.shape == y.shape and np.all(conf >= 0) and jac.shape == (len(y), 1, 2)
    else:
        with pytest.raises(RuntimeError, match="no confidence"):
            trained.predict(grid[0], return_conf=True)


def test_rfwr_jacobian_matches_finite_differences(cross_train):
    m = train(make("RFWR", norm_in=[0.5, 2.0], norm_out=3.0), *cross_train)
    h = 1e-6
    for x0 in np.random.default_rng(5).uniform(-0.8, 0.8, size=(10, 2)):
        _, jac = m.predict(x0, return_jacobian=True)
        fd = [(m.predict(x0 + h * e)[0] - m.predict(x0 - h * e)[0]) / (2 * h) for e in np.eye(2)]
        np.testing.assert_allclose(jac[0], fd, rtol=1e-4, atol=1e-6)


def _rfwr_eq4(m, fields, z, slopes=None, distance=None):
    """Eq. 4 in numpy over ``fields()`` at normalised ``z``: inputs where ``slopes`` is false
    are left out of the local models, where ``distance`` is false out of the activations."""
    n_out = fields[0]["beta"].shape[1]
    sums = {True: [np.zeros(n_out), 0.0], False: [np.zeros(n_out), 0.0]}  # trusted / all
    for f in fields:
        dx = z - f["center"]
        dq = dx if distance is None else np.where(distance, dx, 0.0)
        w = np.exp(-0.5 * dq @ f["D"] @ dq)
        if w <= m.cutoff:
            continue
        ds = dx if slopes is None else np.where(slopes, dx, 0.0)
        local = np.append(ds, 1.0) @ f["beta"]
        for key in {False, f["trustworthy"]}:
            sums[key][0] += w * local
            sums[key][1] += w
    num, den = sums[True] if sums[True][1] > 0 else sums[False]
    return num / den if den > 0 else np.zeros(n_out)


def test_rfwr_field_views_reproduce_predict(cross_train):
    """Eq. 4 evaluated in numpy over ``fields()`` gives ``predict`` (2 outputs, scaled inputs)."""
    x, y = cross_train
    y2 = np.column_stack([y, 2 * y - x[:, 0]])
    norm = np.array([0.5, 2.0])
    m = train(make("RFWR", n_out=2, norm_in=norm.tolist()), x, y2)
    fields = m.fields()
    assert len(fields) == m.n_fields > 1
    np.testing.assert_array_equal(m.centers(), [f["center"] for f in fields])
    np.testing.assert_array_equal(m.distance_metrics(), [f["D"] for f in fields])
    for f in fields:
        np.testing.assert_allclose(f["M"].T @ f["M"], f["D"], rtol=1e-12, atol=1e-12)
        assert f["beta"].shape == (3, 2) and f["ridge"].shape == (3,)
        assert f["trustworthy"] == (f["n_data"] >= 2 * (2 + 1))
    assert any(f["trustworthy"] for f in fields) and not all(f["trustworthy"] for f in fields)
    qs = np.random.default_rng(3).uniform(-1, 1, size=(60, 2))
    for q in qs:
        np.testing.assert_allclose(m.predict(q), _rfwr_eq4(m, fields, q / norm),
                                   rtol=1e-9, atol=1e-12)
    # Masked predictions: the slopes of dropped inputs left out of the local models, and
    # with ``activations=True`` their offsets left out of the distances too.
    keep = [True, False]
    for q in qs[:20]:
        np.testing.assert_allclose(m.predict_with_inputs(q, keep),
                                   _rfwr_eq4(m, fields, q / norm, slopes=keep),
                                   rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(m.predict_with_inputs(q, keep, activations=True),
                                   _rfwr_eq4(m, fields, q / norm, slopes=keep, distance=keep),
                                   rtol=1e-9, atol=1e-12)
    restricted = m.predict_with_inputs(qs, keep, activations=True)
    np.testing.assert_array_equal(m.predict_with_inputs(qs, [True, True], activations=True),
                                  m.predict(qs))
    assert restricted.shape == (60, 2)
    assert not np.allclose(restricted, m.predict_with_inputs(qs, keep))
    with pytest.raises(ValueError):
        m.predict_with_inputs(qs[0], [True])
    fields[0]["beta"][:] = 99.0
    assert not np.any(m.fields()[0]["beta"] == 99.0), "views must be copies"


@pytest.mark.parametrize("norm_in", [None, [0.3, 7.1]])
def test_pickle_round_trip_predicts_and_learns_identically(learner_name, cross_train, grid,
                                                          norm_in):
    x, y = cross_train
    extra = {} if norm_in is None else dict(norm_in=norm_in, norm_out=[0.7])
    m = train(make(learner_name, **extra), x[:1500], y[:1500])
    for proto in range(2, pickle.HIGHEST_PROTOCOL + 1):
        c = pickle.loads(pickle.dumps(m, protocol=proto))
        assert c == m and c is not m
        np.testing.assert_array_equal(c.predict(grid[0]), m.predict(grid[0]))
    c = pickle.loads(pickle.dumps(m))
    pm = m.update(x[1500:], y[1500:])
    pc = c.update(x[1500:], y[1500:])
    if pm is not None:
        np.testing.assert_array_equal(pm, pc)
    assert c == m
    np.testing.assert_array_equal(c.predict(grid[0]), m.predict(grid[0]))
    if hasattr(m, "finish_training"):
        # Unfinished samples after the last bandwidth selection survive a round trip too.
        c2 = pickle.loads(pickle.dumps(m))
        assert c2 == m
        m.finish_training()
        c2.finish_training()
        assert c2 == m and c2.bandwidth_search() == m.bandwidth_search()


def test_copies_are_independent(trained, cross_train):
    x, y = cross_train
    c = copy.deepcopy(trained)
    assert c == trained
    c.update(x[2000:2100], y[2000:2100])
    assert c != trained


def test_save_load_and_kind_check(learner_name, trained, tmp_path, grid):
    path = tmp_path / "m.lwl"
    trained.save(path)
    assert path.read_bytes() == trained.to_bytes()
    loaded = type(trained).load(str(path))
    assert loaded == trained
    np.testing.assert_array_equal(loaded.predict(grid[0]), trained.predict(grid[0]))
    data = trained.to_bytes()
    with pytest.raises(ValueError, match="truncated or padded file"):
        type(trained).from_bytes(data[: len(data) // 2])
    other = "LWPR" if learner_name != "LWPR" else "RFWR"
    with pytest.raises(ValueError, match=f"not {other.lower()}"):
        getattr(lwl, other).from_bytes(data)


def test_memory_finish_training_on_empty_is_value_error(learner_name):
    if not LEARNERS[learner_name]["memory"]:
        pytest.skip("only the memory-based learners have finish_training")
    m = make(learner_name)
    with pytest.raises(ValueError, match="no samples"):
        m.finish_training()
    assert m == make(learner_name) and m.bandwidth_search() is None


def test_memory_bandwidth_search_is_reported(learner_name, cross_train):
    if not LEARNERS[learner_name]["memory"]:
        pytest.skip("only the memory-based learners select a bandwidth")
    m = train(make(learner_name), *cross_train)
    s = m.bandwidth_search()
    assert s["best_h"] == m.h_selected and s["best_h"] in s["grid"]
    evaluated = [e for e in s["loo_nmse"] if e is not None]
    assert s["best_loo_nmse"] == min(evaluated)
    assert m.n_samples == len(cross_train[0])


def test_concurrent_predictions_equal_serial(trained, learner_name, grid):
    xt = grid[0]
    detailed = LEARNERS[learner_name]["detailed"]
    expected = trained.predict(xt)
    errors, done = [], []
    barrier = threading.Barrier(4)

    def work(k):
        try:
            barrier.wait()
            for _ in range(5):
                if detailed and k % 2:
                    y, _ = trained.predict(xt, return_conf=True)
                else:
                    y = trained.predict(xt)
                np.testing.assert_array_equal(y, expected)
            done.append(k)
        except Exception as e:  # reported below, on the main thread
            errors.append(e)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert len(done) == 4


def test_batch_update_equals_sample_by_sample(learner_name, cross_train):
    x, y = cross_train
    a, b = make(learner_name), make(learner_name)
    batch = a.update(x[:300], y[:300])
    single = [b.update(x[i], y[i : i + 1]) for i in range(300)]
    assert a == b
    if batch is not None:
        np.testing.assert_array_equal(batch, np.concatenate(single))
    if hasattr(a, "finish_training"):
        a.finish_training()
        b.finish_training()
        assert a == b
