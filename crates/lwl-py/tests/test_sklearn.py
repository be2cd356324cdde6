"""The scikit-learn estimator."""

import pickle

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.utils.estimator_checks import parametrize_with_checks

import lwl
from lwl.sklearn import LWPLSRegressor, LWPRRegressor, LWRRegressor, RFWRRegressor

FAST_GRID = [0.5, 2.0, 8.0, 32.0, 128.0]


def expected_failures(estimator):
    # RFWR, LWR and LWPLS pass every check (RFWR's default fields overlap enough in 10-D).
    if not isinstance(estimator, LWPRRegressor):
        return {}
    if estimator.init_d == 25.0:
        return {
            "check_regressors_train": (
                "LWPR is a local learner: with the default init_d = 25 (in units of the "
                "inputs' standard deviation) the 200 points in 10-D of this check each get "
                "their own receptive field, none becomes trustworthy and the prediction is "
                "0 (R^2 = 0). With wide fields (init_d=1, the second instance) it passes."
            )
        }
    return {}


@parametrize_with_checks(
    [
        LWPRRegressor(),
        LWPRRegressor(init_d=1.0, n_epochs=5, shuffle=True),
        RFWRRegressor(),
        RFWRRegressor(init_d=1.0, n_epochs=5, shuffle=True),
        LWRRegressor(h_grid=FAST_GRID),
        LWPLSRegressor(h_grid=FAST_GRID),
    ],
    expected_failed_checks=expected_failures,
)
def test_sklearn_compatible(estimator, check):
    check(estimator)


@pytest.mark.parametrize(
    "est_class, model_class, params",
    [
        (RFWRRegressor, lwl.RFWR, dict(init_d=50.0, normalize=False)),
        (LWRRegressor, lwl.LWR, dict(h_grid=FAST_GRID, loo_points=300)),
        (LWPLSRegressor, lwl.LWPLS, dict(h_grid=FAST_GRID, loo_points=300, n_projections=1)),
    ],
)
def test_partial_fit_chunks_equal_one_pass_over_everything(cross_train, est_class,
                                                           model_class, params):
    """Incremental learners: chunks learn what one update over the concatenation learns.
    Memory-based ones re-select the bandwidth after every chunk, over everything stored, so
    the last selection equals the one after storing everything at once."""
    x, y = cross_train
    est = est_class(**params)
    for chunk in np.array_split(np.arange(len(x)), 5):
        est.partial_fit(x[chunk], y[chunk])
    model_params = {k: v for k, v in params.items() if k != "normalize"}
    ref = model_class(2, 1, **model_params)
    ref.update(x, y)
    if hasattr(ref, "finish_training"):
        ref.finish_training()
    assert est.model_ == ref
    assert est_class(**params).fit(x, y).model_ == ref
    np.testing.assert_array_equal(est.predict(x[:100]), ref.predict(x[:100])[:, 0])


@pytest.mark.parametrize(
    "est_class, model_class",
    [(LWPRRegressor, lwl.LWPR), (RFWRRegressor, lwl.RFWR), (LWRRegressor, lwl.LWR),
     (LWPLSRegressor, lwl.LWPLS)],
)
def test_estimator_defaults_are_the_rust_defaults(est_class, model_class):
    rust = model_class(3, 1).get_params()
    for k, v in est_class().get_params().items():
        if v is None or k not in rust:
            continue
        expected = rust[k]
        if isinstance(expected, list) and not isinstance(v, list):
            expected = expected[0] if len(set(expected)) == 1 else expected
        assert v == expected, k


def test_confidence_only_from_rfwr_and_lwpr(cross_train):
    x, y = cross_train
    pred, std = RFWRRegressor(init_d=50.0).fit(x, y).predict(x[:10], return_std=True)
    assert pred.shape == std.shape == (10,) and np.all(std >= 0)
    est = LWRRegressor(h_grid=FAST_GRID, loo_points=300).fit(x, y)
    with pytest.raises(TypeError, match="return_std"):
        est.predict(x[:10], return_std=True)
    assert est.score(x, y) > 0.8


def test_pickled_memory_estimator_predicts_identically(cross_train):
    x, y = cross_train
    est = LWPLSRegressor(h_grid=FAST_GRID, loo_points=300).fit(x[:1000], y[:1000])
    c = pickle.loads(pickle.dumps(est))
    np.testing.assert_array_equal(c.predict(x), est.predict(x))
    c.partial_fit(x[1000:1200], y[1000:1200])
    est.partial_fit(x[1000:1200], y[1000:1200])
    assert c.model_ == est.model_


def test_partial_fit_chunks_equal_update_of_concatenation(cross_train):
    x, y = cross_train
    est = LWPRRegressor(init_d=50, normalize=False)
    for chunk in np.array_split(np.arange(len(x)), 7):
        est.partial_fit(x[chunk], y[chunk])
    ref = lwl.LWPR(2, 1, init_d=50)
    ref.update(x, y)
    assert est.model_ == ref
    full = LWPRRegressor(init_d=50, normalize=False).fit(x, y)
    assert full.model_ == ref
    np.testing.assert_array_equal(est.predict(x[:100]), ref.predict(x[:100])[:, 0])


def test_normalize_uses_training_std(cross_train):
    x, y = cross_train
    xs, ys = x * [10.0, 0.1], y * 100.0
    est = LWPRRegressor(init_d=50).fit(xs, ys)
    np.testing.assert_allclose(est.model_.norm_in, xs.std(axis=0))
    np.testing.assert_allclose(est.model_.norm_out, [ys.std()])
    # Normalised learning does not depend on the units of the data.
    unscaled = LWPRRegressor(init_d=50).fit(x, y)
    assert unscaled.model_.n_fields == est.model_.n_fields
    np.testing.assert_allclose(est.predict(xs[:200]) / 100.0, unscaled.predict(x[:200]),
                               rtol=1e-6, atol=1e-9)


def test_return_std_and_multi_output(cross_train):
    x, y = cross_train
    est = LWPRRegressor(init_d=50).fit(x, y)
    pred, std = est.predict(x[:10], return_std=True)
    assert pred.shape == std.shape == (10,)
    assert np.all(std > 0)
    two = LWPRRegressor(init_d=50).fit(x, np.column_stack([y, 2 * y]))
    pred, std = two.predict(x[:10], return_std=True)
    assert pred.shape == std.shape == (10, 2)
    assert two.score(x, np.column_stack([y, 2 * y])) > 0.8


def test_params_validated_in_fit_not_init(cross_train):
    est = LWPRRegressor(w_gen=-1.0)
    assert est.get_params()["w_gen"] == -1.0
    with pytest.raises(ValueError, match="w_gen"):
        est.fit(*cross_train)
    est.set_params(w_gen=0.2)
    assert clone(est).w_gen == 0.2
    est.fit(*cross_train)


@pytest.mark.parametrize("n_epochs", [0, -1, 1.5])
def test_bad_epochs(cross_train, n_epochs):
    with pytest.raises(ValueError, match="n_epochs"):
        LWPRRegressor(n_epochs=n_epochs).fit(*cross_train)


def test_partial_fit_checks_dimensions(cross_train):
    x, y = cross_train
    est = LWPRRegressor().partial_fit(x[:10], y[:10])
    with pytest.raises(ValueError, match="features"):
        est.partial_fit(np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="outputs"):
        est.partial_fit(x[:3], np.zeros((3, 2)))


def test_pickled_estimator_predicts_identically(cross_train):
    x, y = cross_train
    est = LWPRRegressor(init_d=50).fit(x, y)
    c = pickle.loads(pickle.dumps(est))
    np.testing.assert_array_equal(c.predict(x), est.predict(x))
    c.partial_fit(x[:100], y[:100])
    est.partial_fit(x[:100], y[:100])
    assert c.model_ == est.model_


def test_bad_partial_fit_leaves_the_model_unchanged(cross_train):
    x, y = cross_train
    est = LWPRRegressor(init_d=50).partial_fit(x[:500], y[:500])
    before = pickle.loads(pickle.dumps(est.model_))
    bad = x[500:600].copy()
    bad[50, 1] = np.nan
    with pytest.raises(ValueError):
        est.partial_fit(bad, y[500:600])
    with pytest.raises(ValueError):
        est.partial_fit(x[500:600].astype(complex), y[500:600])
    assert est.model_ == before
