"""scikit-learn estimators over the Rust learners.

* :class:`LWPRRegressor` -- LWPR with ``fit``, ``partial_fit``, ``predict(return_std=...)``
  and ``score``.
* :class:`RFWRRegressor` -- RFWR, the same interface.
* :class:`LWRRegressor`, :class:`LWPLSRegressor` -- the memory-based learners: ``fit`` and
  ``partial_fit`` store the samples, then select the bandwidth by leave-one-out; they give
  no confidence, so their ``predict`` has no ``return_std``.

Every estimator follows scikit-learn's conventions: ``__init__`` only stores its arguments,
input is checked with scikit-learn's validation helpers, and the fitted low-level model is
the attribute ``model_``.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence, Union

import numpy as np

try:
    from sklearn.base import BaseEstimator, RegressorMixin
    from sklearn.utils import check_random_state
    from sklearn.utils.validation import check_is_fitted, validate_data
except ImportError as e:  # scikit-learn is an optional dependency of lwl
    raise ImportError(
        "lwl.sklearn needs scikit-learn >= 1.6: pip install scikit-learn "
        "(or install lwl with its [sklearn] extra)"
    ) from e

from ._lwl import LWPLS, LWPR, LWR, RFWR

__all__ = ["LWPLSRegressor", "LWPRRegressor", "LWRRegressor", "RFWRRegressor"]

# Parameters of the estimators that are not parameters of the Rust model.
_ESTIMATOR_ONLY = ("normalize", "n_epochs", "shuffle", "random_state")


def _column_scale(a: np.ndarray) -> np.ndarray:
    """Standard deviation per column, 1 where a column is constant."""
    s = np.std(a, axis=0)
    return np.where(np.isfinite(s) & (s > 0), s, 1.0)


class _IncrementalRegressor(RegressorMixin, BaseEstimator):
    """What every incremental estimator shares; subclasses set ``_model_class``."""

    _model_class: Any = None

    def _model_params(self, X: np.ndarray, Y: np.ndarray) -> dict[str, Any]:
        params = {
            k: v
            for k, v in self.get_params(deep=False).items()
            if k not in _ESTIMATOR_ONLY and v is not None
        }
        if getattr(self, "normalize", False):
            params.setdefault("norm_in", _column_scale(X))
            params.setdefault("norm_out", _column_scale(Y))
        return params

    def _new_model(self, X: np.ndarray, Y: np.ndarray) -> Any:
        model = self._model_class(X.shape[1], Y.shape[1], **self._model_params(X, Y))
        # A DataFrame's column names go into the model file (``model_.save``), where
        # ``lwl predict`` reads a CSV file's inputs by them; names the file format cannot
        # hold (repeated or empty) keep the defaults x1, x2, ...
        names = getattr(self, "feature_names_in_", None)
        if names is not None and len(set(names)) == len(names) and all(names):
            model.input_names = [str(n) for n in names]
        return model

    @staticmethod
    def _as_2d(y: np.ndarray) -> np.ndarray:
        return y.reshape(-1, 1) if y.ndim == 1 else y

    def fit(self, X: Any, y: Any) -> "_IncrementalRegressor":
        """Learns ``X`` (n_samples, n_features) -> ``y`` (n_samples,) or (n_samples,
        n_outputs) from scratch: ``n_epochs`` passes, reshuffled each pass when
        ``shuffle`` is true (seeded by ``random_state``). Returns ``self``."""
        X, y = validate_data(self, X, y, multi_output=True, y_numeric=True, dtype=np.float64)
        if not (isinstance(self.n_epochs, (int, np.integer)) and self.n_epochs >= 1):
            raise ValueError(f"n_epochs must be an integer >= 1, got {self.n_epochs!r}")
        Y = self._as_2d(np.asarray(y, dtype=np.float64))
        model = self._new_model(X, Y)
        rng = check_random_state(self.random_state)
        for _ in range(self.n_epochs):
            if self.shuffle:
                order = rng.permutation(X.shape[0])
                model.update(X[order], Y[order])
            else:
                model.update(X, Y)
        self._finish(model)
        self.model_ = model
        self.n_outputs_ = Y.shape[1]
        self._y_1d = y.ndim == 1
        return self

    @staticmethod
    def _finish(model: Any) -> None:
        # Memory-based models (LWR, LWPLS) select their bandwidth after a run of updates.
        finish = getattr(model, "finish_training", None)
        if finish is not None:
            finish()

    def partial_fit(self, X: Any, y: Any) -> "_IncrementalRegressor":
        """Learns one more chunk of samples, in the given order (one pass). The first call
        builds the model (and, with ``normalize``, takes the scales from this chunk).
        With fixed scales (``normalize=False`` or ``norm_in``/``norm_out`` given), chunks in a
        row learn exactly what one call on their concatenation learns."""
        first = not hasattr(self, "model_")
        X, y = validate_data(
            self, X, y, multi_output=True, y_numeric=True, dtype=np.float64, reset=first
        )
        Y = self._as_2d(np.asarray(y, dtype=np.float64))
        if first:
            model = self._new_model(X, Y)
        else:
            model = self.model_
            if Y.shape[1] != self.n_outputs_:
                raise ValueError(
                    f"y has {Y.shape[1]} outputs, but {type(self).__name__} was fitted "
                    f"with {self.n_outputs_}"
                )
        model.update(X, Y)
        self._finish(model)
        if first:
            self.model_ = model
            self.n_outputs_ = Y.shape[1]
            self._y_1d = y.ndim == 1
        return self

    def predict(self, X: Any, return_std: bool = False) -> Any:
        """Predictions for ``X``, of shape (n_samples,) when fitted on 1-D ``y``, else
        (n_samples, n_outputs). With ``return_std`` also returns one standard deviation of
        a new observation at each point (from the model's confidence), of the same shape."""
        check_is_fitted(self, "model_")
        X = validate_data(self, X, reset=False, dtype=np.float64)
        if return_std:
            y, std = self.model_.predict(X, return_conf=True)
            return (y.ravel(), std.ravel()) if self._y_1d else (y, std)
        y = self.model_.predict(X)
        return y.ravel() if self._y_1d else y

    def __sklearn_tags__(self) -> Any:
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        tags.target_tags.single_output = True
        return tags


class LWPRRegressor(_IncrementalRegressor):
    """Locally Weighted Projection Regression as a scikit-learn regressor.

    The LWPR parameters have the names, defaults and validation of the Rust ``LwprParams``
    (``None`` keeps the Rust default); invalid values raise ``ValueError`` in ``fit``.

    Parameters beyond the model's:

    normalize : bool, default True
        When ``norm_in`` / ``norm_out`` are not given, set them to the standard deviations
        of the first training data (constant columns: 1), so that ``init_d`` is in units of
        standard deviations.
    n_epochs : int, default 1
        Passes over the data in ``fit``.
    shuffle : bool, default False
        Reshuffle the samples before each pass of ``fit``.
    random_state : int, RandomState or None
        Seed of the shuffling.

    Attributes
    ----------
    model_ : lwl.LWPR
        The fitted low-level model.
    n_features_in_ : int
    n_outputs_ : int
    """

    _model_class = LWPR

    def __init__(
        self,
        init_d: Union[float, Sequence[float], None] = 25.0,
        init_alpha: float = 50.0,
        penalty: float = 1e-6,
        w_gen: float = 0.1,
        w_prune: float = 1.0,
        init_lambda: float = 0.999,
        final_lambda: float = 0.99999,
        tau_lambda: float = 0.9999,
        init_s2: float = 1e-10,
        add_threshold: float = 0.5,
        meta: bool = False,
        meta_rate: float = 250.0,
        diag_only: bool = True,
        update_d: bool = True,
        kernel: str = "gaussian",
        cutoff: float = 0.001,
        max_projections: Optional[int] = None,
        direction_terms: bool = False,
        steps: str = "reference",
        norm_in: Union[float, Sequence[float], None] = None,
        norm_out: Union[float, Sequence[float], None] = None,
        normalize: bool = True,
        n_epochs: int = 1,
        shuffle: bool = False,
        random_state: Any = None,
    ) -> None:
        self.init_d = init_d
        self.init_alpha = init_alpha
        self.penalty = penalty
        self.w_gen = w_gen
        self.w_prune = w_prune
        self.init_lambda = init_lambda
        self.final_lambda = final_lambda
        self.tau_lambda = tau_lambda
        self.init_s2 = init_s2
        self.add_threshold = add_threshold
        self.meta = meta
        self.meta_rate = meta_rate
        self.diag_only = diag_only
        self.update_d = update_d
        self.kernel = kernel
        self.cutoff = cutoff
        self.max_projections = max_projections
        self.direction_terms = direction_terms
        self.steps = steps
        self.norm_in = norm_in
        self.norm_out = norm_out
        self.normalize = normalize
        self.n_epochs = n_epochs
        self.shuffle = shuffle
        self.random_state = random_state


class RFWRRegressor(_IncrementalRegressor):
    """Receptive Field Weighted Regression as a scikit-learn regressor.

    The RFWR parameters have the names, defaults and validation of the Rust ``RfwrParams``
    (``None`` keeps the Rust default); invalid values raise ``ValueError`` in ``fit``.
    ``normalize``, ``n_epochs``, ``shuffle`` and ``random_state`` are as in
    :class:`LWPRRegressor`.

    Attributes
    ----------
    model_ : lwl.RFWR
        The fitted low-level model.
    n_features_in_ : int
    n_outputs_ : int
    """

    _model_class = RFWR

    def __init__(
        self,
        init_d: Union[float, Sequence[float], None] = 25.0,
        init_alpha: float = 1000.0,
        penalty: float = 1e-7,
        trace_penalty: bool = False,
        w_gen: float = 0.1,
        w_prune: float = 0.9,
        init_lambda: float = 0.995,
        final_lambda: float = 0.99999,
        tau_lambda: float = 0.9999,
        diag_only: bool = False,
        meta: bool = False,
        meta_rate: float = 1000.0,
        init_ridge: Union[float, Sequence[float], None] = 0.001,
        bias_ridge: float = 0.001,
        ridge_rate: float = 0.001,
        update_d: bool = True,
        update_ridge: bool = False,
        outlier_phi: float = 2.576,
        min_samples: float = 0.0,
        max_growth: float = 10.0,
        transient_damping: bool = True,
        kernel: str = "gaussian",
        cutoff: float = 0.001,
        norm_in: Union[float, Sequence[float], None] = None,
        norm_out: Union[float, Sequence[float], None] = None,
        seed: int = 0,
        normalize: bool = True,
        n_epochs: int = 1,
        shuffle: bool = False,
        random_state: Any = None,
    ) -> None:
        self.init_d = init_d
        self.init_alpha = init_alpha
        self.penalty = penalty
        self.trace_penalty = trace_penalty
        self.w_gen = w_gen
        self.w_prune = w_prune
        self.init_lambda = init_lambda
        self.final_lambda = final_lambda
        self.tau_lambda = tau_lambda
        self.diag_only = diag_only
        self.meta = meta
        self.meta_rate = meta_rate
        self.init_ridge = init_ridge
        self.bias_ridge = bias_ridge
        self.ridge_rate = ridge_rate
        self.update_d = update_d
        self.update_ridge = update_ridge
        self.outlier_phi = outlier_phi
        self.min_samples = min_samples
        self.max_growth = max_growth
        self.transient_damping = transient_damping
        self.kernel = kernel
        self.cutoff = cutoff
        self.norm_in = norm_in
        self.norm_out = norm_out
        self.seed = seed
        self.normalize = normalize
        self.n_epochs = n_epochs
        self.shuffle = shuffle
        self.random_state = random_state


class _MemoryRegressor(_IncrementalRegressor):
    """What the memory-based estimators share: ``fit`` stores the data once and selects the
    bandwidth; ``partial_fit`` stores a chunk and selects it again over everything stored.
    The metric is scaled by the stored data's standard deviations in the core, so no
    ``normalize`` is needed."""

    def fit(self, X: Any, y: Any) -> "_MemoryRegressor":
        """Stores ``X`` (n_samples, n_features) -> ``y`` (n_samples,) or (n_samples,
        n_outputs) from scratch, then selects the bandwidth. Returns ``self``."""
        X, y = validate_data(self, X, y, multi_output=True, y_numeric=True, dtype=np.float64)
        Y = self._as_2d(np.asarray(y, dtype=np.float64))
        model = self._new_model(X, Y)
        model.update(X, Y)
        self._finish(model)
        self.model_ = model
        self.n_outputs_ = Y.shape[1]
        self._y_1d = y.ndim == 1
        return self

    def _finish(self, model: Any) -> None:  # type: ignore[override]
        # The core's own error says "stored samples"; scikit-learn's convention names
        # n_samples.
        if model.loo and model.n_samples < 2:
            raise ValueError(
                f"{type(self).__name__} with loo=True needs at least 2 samples to select "
                f"the bandwidth, got n_samples={model.n_samples}"
            )
        model.finish_training()

    def predict(self, X: Any) -> Any:  # type: ignore[override]
        """Predictions for ``X``, of shape (n_samples,) when fitted on 1-D ``y``, else
        (n_samples, n_outputs). These learners give no confidence (no ``return_std``)."""
        check_is_fitted(self, "model_")
        X = validate_data(self, X, reset=False, dtype=np.float64)
        y = self.model_.predict(X)
        return y.ravel() if self._y_1d else y


class LWRRegressor(_MemoryRegressor):
    """Locally weighted regression as a scikit-learn regressor.

    The parameters have the names, defaults and validation of the Rust ``LwrParams``
    (``None`` keeps the Rust default, e.g. the ``h_grid`` of the leave-one-out search);
    invalid values raise ``ValueError`` in ``fit``.

    Attributes
    ----------
    model_ : lwl.LWR
        The fitted low-level model (``model_.h_selected``, ``model_.bandwidth_search()``).
    n_features_in_ : int
    n_outputs_ : int
    """

    _model_class = LWR

    def __init__(
        self,
        h: float = 1.0,
        kernel: str = "gaussian",
        cutoff: float = 1e-4,
        ridge: float = 1.0,
        h_grid: Optional[Sequence[float]] = None,
        loo: bool = True,
        loo_points: int = 2000,
        cv_folds: int = 10,
        loo_block: int = 0,
        loo_descent: int = 0,
        index: str = "auto",
        seed: int = 0,
        norm_in: Optional[Sequence[float]] = None,
        norm_out: Optional[Sequence[float]] = None,
    ) -> None:
        self.h = h
        self.kernel = kernel
        self.cutoff = cutoff
        self.ridge = ridge
        self.h_grid = h_grid
        self.loo = loo
        self.loo_points = loo_points
        self.cv_folds = cv_folds
        self.loo_block = loo_block
        self.loo_descent = loo_descent
        self.index = index
        self.seed = seed
        self.norm_in = norm_in
        self.norm_out = norm_out


class LWPLSRegressor(_MemoryRegressor):
    """Locally weighted partial least squares as a scikit-learn regressor.

    The parameters of :class:`LWRRegressor` plus ``phi`` (ratio of the projection stop
    rule) and ``n_projections`` (a fixed count; 0: the stop rule), as in the Rust
    ``LwplsParams``.

    Attributes
    ----------
    model_ : lwl.LWPLS
        The fitted low-level model.
    n_features_in_ : int
    n_outputs_ : int
    """

    _model_class = LWPLS

    def __init__(
        self,
        h: float = 1.0,
        kernel: str = "gaussian",
        cutoff: float = 1e-4,
        ridge: float = 1.0,
        h_grid: Optional[Sequence[float]] = None,
        loo: bool = True,
        loo_points: int = 2000,
        cv_folds: int = 10,
        loo_block: int = 0,
        loo_descent: int = 0,
        index: str = "auto",
        seed: int = 0,
        norm_in: Optional[Sequence[float]] = None,
        norm_out: Optional[Sequence[float]] = None,
        phi: float = 0.5,
        n_projections: int = 0,
    ) -> None:
        self.h = h
        self.kernel = kernel
        self.cutoff = cutoff
        self.ridge = ridge
        self.h_grid = h_grid
        self.loo = loo
        self.loo_points = loo_points
        self.cv_folds = cv_folds
        self.loo_block = loo_block
        self.loo_descent = loo_descent
        self.index = index
        self.seed = seed
        self.norm_in = norm_in
        self.norm_out = norm_out
        self.phi = phi
        self.n_projections = n_projections
