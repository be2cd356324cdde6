"""The low-level class: learning, shapes, parameters, views, Jacobian."""

import numpy as np
import pytest

import lwl


def fitted(x, y, **params):
    m = lwl.LWPR(2, 1, init_d=50, w_gen=0.2, **params)
    m.update(x, y)
    return m


def test_learns_cross(cross_train, grid):
    m = fitted(*cross_train)
    xt, yt = grid
    pred = m.predict(xt)
    assert pred.shape == (len(xt), 1)
    nmse = np.mean((pred[:, 0] - yt) ** 2) / np.var(yt)
    assert nmse < 0.1
    assert m.n_updates == len(cross_train[0])
    assert m.n_fields[0] > 5


def test_batch_update_equals_sample_by_sample(cross_train):
    x, y = cross_train
    a = lwl.LWPR(2, 1, init_d=50)
    b = lwl.LWPR(2, 1, init_d=50)
    batch_pred = a.update(x[:500], y[:500])
    single = np.array([b.update(x[i], y[i : i + 1])[0] for i in range(500)])
    assert a == b
    np.testing.assert_array_equal(batch_pred, single)


def test_update_returns_the_online_predictions_row_by_row(cross_train):
    """The returned values are the model's predictions for each row in turn: once the model
    has learned, they track the targets row by row (a shifted or wrong row would not)."""
    x, y = cross_train
    m = lwl.LWPR(2, 1, init_d=50, w_gen=0.2)
    online = m.update(x, y)
    late = slice(2000, None)
    err = np.mean((online[late] - y[late]) ** 2)
    shifted = np.mean((online[late][1:] - y[late][:-1]) ** 2)
    assert err < 0.3 * np.var(y)
    assert shifted > 2 * err
    np.testing.assert_allclose(m.predict(x[-1]), online[-1:], atol=0.05)


def test_shapes_follow_the_input(cross_train):
    x, y = cross_train
    m = lwl.LWPR(2, 1)
    assert m.update(x[:10], y[:10]).shape == (10,)
    assert m.update(x[:10], y[:10, None]).shape == (10, 1)
    assert m.update(x[0], y[:1]).shape == (1,)
    assert m.predict(x[0]).shape == (1,)
    y1, c1, j1 = m.predict(x[0], return_conf=True, return_jacobian=True)
    assert (y1.shape, c1.shape, j1.shape) == ((1,), (1,), (1, 2))
    yb, jb = m.predict(x[:4], return_jacobian=True)
    assert (yb.shape, jb.shape) == ((4, 1), (4, 1, 2))


def test_two_outputs_are_independent(cross_train):
    x, y = cross_train
    both = lwl.LWPR(2, 2, init_d=50)
    both.update(x, np.column_stack([y, -2 * y]))
    one = lwl.LWPR(2, 1, init_d=50)
    one.update(x, y)
    xt = x[:50]
    np.testing.assert_allclose(both.predict(xt)[:, 0], one.predict(xt)[:, 0], rtol=0, atol=0)
    assert both.n_fields[0] == one.n_fields[0]


def test_jacobian_matches_finite_differences(cross_train):
    m = fitted(*cross_train, norm_in=[0.5, 2.0], norm_out=3.0)
    rng = np.random.default_rng(5)
    h = 1e-6
    for x0 in rng.uniform(-0.8, 0.8, size=(10, 2)):
        _, jac = m.predict(x0, return_jacobian=True)
        fd = [
            (m.predict(x0 + h * e)[0] - m.predict(x0 - h * e)[0]) / (2 * h) for e in np.eye(2)
        ]
        np.testing.assert_allclose(jac[0], fd, rtol=1e-4, atol=1e-6)


def test_detailed_prediction_equals_plain(cross_train, grid):
    m = fitted(*cross_train)
    y_plain = m.predict(grid[0])
    y, conf = m.predict(grid[0], return_conf=True)
    np.testing.assert_allclose(y, y_plain, rtol=1e-12, atol=1e-14)
    assert np.all(conf >= 0) and np.all(np.isfinite(conf))


def test_parameters_are_attributes_and_round_trip():
    m = lwl.LWPR(3, 2, init_d=[10, 20, 30], w_gen=0.3, kernel="bisquare", meta=True,
                 max_projections=2, norm_in=np.array([1.0, 2.0, 4.0]), norm_out=0.5)
    assert m.w_gen == 0.3 and m.kernel == "bisquare" and m.meta is True
    assert m.init_d == [10.0, 20.0, 30.0]
    assert m.norm_out == [0.5, 0.5] and m.max_projections == 2
    p = m.get_params()
    assert p["n_in"] == 3 and p["n_out"] == 2
    rebuilt = lwl.LWPR(p.pop("n_in"), p.pop("n_out"), **p)
    assert rebuilt == m and rebuilt.get_params() == m.get_params()
    with pytest.raises(AttributeError):
        m.no_such_parameter


def test_metric_step_rules_by_name(cross_train):
    x, y = cross_train
    assert lwl.LWPR(2, 1).steps == "reference"
    models = {s: fitted(x, y, steps=s) for s in ("reference", "guarded", "bounded")}
    for s, m in models.items():
        assert m.steps == s and m.get_params()["steps"] == s
    # The rule sets learn differently on the same data.
    fields = {s: tuple(m.n_fields) for s, m in models.items()}
    assert models["reference"] != models["guarded"] and models["guarded"] != models["bounded"], fields
    with pytest.raises(ValueError, match="steps"):
        lwl.LWPR(2, 1, steps="unbounded")


def test_full_initial_metric_as_nested_list():
    d = [[40.0, 5.0], [5.0, 30.0]]
    m = lwl.LWPR(2, 1, init_d=d, diag_only=False)
    assert m.init_d == d
    m.update([0.1, 0.2], [1.0])
    np.testing.assert_allclose(m.distance_metrics()[0], d, rtol=1e-12)


def test_field_views(cross_train):
    m = fitted(*cross_train)
    fields = m.fields(0)
    assert len(fields) == m.n_fields[0]
    centers = m.centers()
    assert centers.shape == (len(fields), 2)
    np.testing.assert_array_equal(centers, np.array([f["center"] for f in fields]))
    d = m.distance_metrics()
    assert d.shape == (len(fields), 2, 2)
    for f, dk in zip(fields, d):
        np.testing.assert_allclose(f["M"].T @ f["M"], dk, rtol=1e-12)
        assert f["betas"].shape == (f["n_projections"],)
    assert np.mean([f["n_projections"] for f in fields]) == pytest.approx(m.mean_projections)
    with pytest.raises(IndexError):
        m.fields(1)
    fields[0]["center"][:] = 99.0
    assert not np.any(m.centers() == 99.0), "views must be copies"


def test_inputs_converted_from_other_layouts_and_dtypes(cross_train):
    x, y = cross_train
    x = x[:400]
    y = y[:400]
    ref = lwl.LWPR(2, 1, init_d=50)
    ref.update(x, y)
    variants = [
        np.asfortranarray(x),
        np.repeat(x, 2, axis=0)[::2],  # strided view
        x.tolist(),
    ]
    for xv in variants:
        m = lwl.LWPR(2, 1, init_d=50)
        m.update(xv, y.tolist())
        assert m == ref
    xi = np.round(x * 10).astype(np.int32)
    a, b = lwl.LWPR(2, 1, init_d=50), lwl.LWPR(2, 1, init_d=50)
    a.update(xi, y.astype(np.float32))
    b.update(xi.astype(np.float64), y.astype(np.float32).astype(np.float64))
    assert a == b
    np.testing.assert_array_equal(ref.predict(x.astype(np.float32)),
                                  ref.predict(x.astype(np.float32).astype(np.float64)))


def test_predict_with_no_field_is_zero():
    m = lwl.LWPR(2, 1)
    np.testing.assert_array_equal(m.predict(np.zeros((3, 2))), np.zeros((3, 1)))
