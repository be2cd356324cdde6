"""Type stubs of the native module ``lwl._lwl`` (written by hand; keep in step with
``crates/lwl-py/src``)."""

import os
from typing import Any, Literal, Sequence, Union, final, overload

import numpy as np
import numpy.typing as npt

__all__ = ["LWPLS", "LWPR", "LWR", "RFWR", "__version__", "cross_data", "import_lwpr_c", "load"]

__version__: str

_Array = npt.NDArray[np.float64]
_ArrayLike = npt.ArrayLike
_Path = Union[str, "os.PathLike[str]"]

@final
class LWPR:
    """Locally Weighted Projection Regression, incremental (the Rust ``lwl::Lwpr``)."""

    # Parameters: read-only, by their documented names (see ``get_params``).
    init_d: Union[float, list[float], list[list[float]]]
    init_alpha: float
    penalty: float
    w_gen: float
    w_prune: float
    init_lambda: float
    final_lambda: float
    tau_lambda: float
    init_s2: float
    add_threshold: float
    meta: bool
    meta_rate: float
    diag_only: bool
    update_d: bool
    kernel: Literal["gaussian", "bisquare"]
    cutoff: float
    max_projections: int
    direction_terms: bool
    steps: Literal["reference", "guarded", "bounded"]
    norm_in: list[float]
    norm_out: list[float]

    def __new__(
        cls,
        n_in: int,
        n_out: int,
        *,
        init_d: Union[float, Sequence[float], Sequence[Sequence[float]], _ArrayLike] = ...,
        init_alpha: float = ...,
        penalty: float = ...,
        w_gen: float = ...,
        w_prune: float = ...,
        init_lambda: float = ...,
        final_lambda: float = ...,
        tau_lambda: float = ...,
        init_s2: float = ...,
        add_threshold: float = ...,
        meta: bool = ...,
        meta_rate: float = ...,
        diag_only: bool = ...,
        update_d: bool = ...,
        kernel: Literal["gaussian", "bisquare"] = ...,
        cutoff: float = ...,
        max_projections: int = ...,
        direction_terms: bool = ...,
        steps: Literal["reference", "guarded", "bounded"] = ...,
        norm_in: Union[float, Sequence[float], _ArrayLike] = ...,
        norm_out: Union[float, Sequence[float], _ArrayLike] = ...,
    ) -> "LWPR":
        """Builds an empty model; invalid parameters raise ValueError."""
    def update(self, x: _ArrayLike, y: _ArrayLike) -> _Array:
        """Learns one sample or a batch; returns the predictions the update computes."""
    @overload
    def predict(
        self, x: _ArrayLike, return_conf: Literal[False] = ..., return_jacobian: Literal[False] = ...
    ) -> _Array: ...
    @overload
    def predict(
        self, x: _ArrayLike, return_conf: Literal[True], return_jacobian: Literal[False] = ...
    ) -> tuple[_Array, _Array]: ...
    @overload
    def predict(
        self, x: _ArrayLike, return_conf: Literal[False], return_jacobian: Literal[True]
    ) -> tuple[_Array, _Array]: ...
    @overload
    def predict(
        self, x: _ArrayLike, return_conf: Literal[True], return_jacobian: Literal[True]
    ) -> tuple[_Array, _Array, _Array]: ...
    @property
    def n_in(self) -> int:
        """Input dimension."""
    @property
    def n_out(self) -> int:
        """Output dimension."""
    @property
    def n_updates(self) -> int:
        """Number of samples learned."""
    @property
    def n_fields(self) -> list[int]:
        """Number of receptive fields per output."""
    @property
    def mean_projections(self) -> float:
        """Mean number of projections per receptive field."""
    def get_params(self) -> dict[str, Any]:
        """Every parameter by its documented name."""
    def fields(self, output: int = 0) -> list[dict[str, Any]]:
        """The receptive fields of one output, one dict each (copies)."""
    def centers(self, output: int = 0) -> _Array:
        """Centres of the receptive fields of one output, shape (n_fields, n_in)."""
    def distance_metrics(self, output: int = 0) -> _Array:
        """Distance metrics D of one output's fields, shape (n_fields, n_in, n_in)."""
    input_names: list[str]
    """Input column names saved with the model (``x1, ...`` unless set or loaded)."""
    output_names: list[str]
    """Output column names saved with the model (``y1, ...`` unless set or loaded)."""
    def to_bytes(self) -> bytes:
        """The model in lwl's binary model-file format (what ``save`` writes to ``.lwl``)."""
    @staticmethod
    def from_bytes(data: bytes) -> "LWPR":
        """The model stored in ``data`` (any model file's content); ValueError if malformed."""
    def save(self, path: _Path) -> None:
        """Writes the model file atomically: ``.lwl`` binary, ``.json`` JSON."""
    @staticmethod
    def load(path: _Path) -> "LWPR":
        """Reads a model file (from ``save`` or ``lwl fit``; binary or JSON)."""
    def __reduce__(self) -> tuple[Any, tuple[bytes]]: ...
    def __eq__(self, other: object, /) -> bool: ...

@final
class RFWR:
    """Receptive Field Weighted Regression, incremental (the Rust ``lwl::Rfwr``)."""

    init_d: Union[float, list[float], list[list[float]]]
    init_alpha: float
    penalty: float
    trace_penalty: bool
    w_gen: float
    w_prune: float
    init_lambda: float
    final_lambda: float
    tau_lambda: float
    diag_only: bool
    meta: bool
    meta_rate: float
    init_ridge: Union[float, list[float]]
    bias_ridge: float
    ridge_rate: float
    update_d: bool
    update_ridge: bool
    outlier_phi: float
    min_samples: float
    max_growth: float
    transient_damping: bool
    kernel: Literal["gaussian", "bisquare"]
    cutoff: float
    norm_in: list[float]
    norm_out: list[float]
    seed: int

    def __new__(
        cls,
        n_in: int,
        n_out: int,
        *,
        init_d: Union[float, Sequence[float], Sequence[Sequence[float]], _ArrayLike] = ...,
        init_alpha: float = ...,
        penalty: float = ...,
        trace_penalty: bool = ...,
        w_gen: float = ...,
        w_prune: float = ...,
        init_lambda: float = ...,
        final_lambda: float = ...,
        tau_lambda: float = ...,
        diag_only: bool = ...,
        meta: bool = ...,
        meta_rate: float = ...,
        init_ridge: Union[float, Sequence[float], _ArrayLike] = ...,
        bias_ridge: float = ...,
        ridge_rate: float = ...,
        update_d: bool = ...,
        update_ridge: bool = ...,
        outlier_phi: float = ...,
        min_samples: float = ...,
        max_growth: float = ...,
        transient_damping: bool = ...,
        kernel: Literal["gaussian", "bisquare"] = ...,
        cutoff: float = ...,
        norm_in: Union[float, Sequence[float], _ArrayLike] = ...,
        norm_out: Union[float, Sequence[float], _ArrayLike] = ...,
        seed: int = ...,
    ) -> "RFWR":
        """Builds an empty model; invalid parameters raise ValueError."""
    def update(self, x: _ArrayLike, y: _ArrayLike) -> _Array:
        """Learns one sample or a batch; returns the predictions the update computes."""
    @overload
    def predict(
        self, x: _ArrayLike, return_conf: Literal[False] = ..., return_jacobian: Literal[False] = ...
    ) -> _Array: ...
    @overload
    def predict(
        self, x: _ArrayLike, return_conf: Literal[True], return_jacobian: Literal[False] = ...
    ) -> tuple[_Array, _Array]: ...
    @overload
    def predict(
        self, x: _ArrayLike, return_conf: Literal[False], return_jacobian: Literal[True]
    ) -> tuple[_Array, _Array]: ...
    @overload
    def predict(
        self, x: _ArrayLike, return_conf: Literal[True], return_jacobian: Literal[True]
    ) -> tuple[_Array, _Array, _Array]: ...
    def predict_with_inputs(
        self, x: _ArrayLike, use_input: Sequence[bool], *, activations: bool = False
    ) -> _Array:
        """Like ``predict``, with the local models using only the slopes of the inputs where
        ``use_input`` is true (§4.2's Test1); with ``activations=True`` the activations
        ignore the other inputs too (the model restricted to the kept inputs)."""
    @property
    def n_in(self) -> int: ...
    @property
    def n_out(self) -> int: ...
    @property
    def n_updates(self) -> int:
        """Number of samples learned."""
    @property
    def n_fields(self) -> int:
        """Number of receptive fields (shared by all outputs)."""
    def stats(self) -> dict[str, int]:
        """Counters of creations, prunings, re-initialisations, skipped updates."""
    def centers(self) -> _Array:
        """Centres of the receptive fields, shape (n_fields, n_in)."""
    def distance_metrics(self) -> _Array:
        """Distance metrics D of the receptive fields, shape (n_fields, n_in, n_in)."""
    def fields(self) -> list[dict[str, Any]]:
        """The receptive fields, one dict each (copies): center, D, M, beta (n_in + 1, n_out;
        slopes, then intercept), ridge, lambda, n_data, W, learning_rates, trustworthy."""
    def get_params(self) -> dict[str, Any]: ...
    input_names: list[str]
    output_names: list[str]
    def to_bytes(self) -> bytes: ...
    @staticmethod
    def from_bytes(data: bytes) -> "RFWR": ...
    def save(self, path: _Path) -> None: ...
    @staticmethod
    def load(path: _Path) -> "RFWR": ...
    def __reduce__(self) -> tuple[Any, tuple[bytes]]: ...
    def __eq__(self, other: object, /) -> bool: ...

class _Memory:
    """What LWR and LWPLS share (not a runtime class)."""

    h: float
    kernel: Literal["gaussian", "bisquare"]
    cutoff: float
    ridge: float
    h_grid: list[float]
    loo: bool
    loo_points: int
    cv_folds: int
    loo_block: int
    loo_descent: int
    index: Literal["auto", "tree", "brute"]
    seed: int
    norm_in: list[float]
    norm_out: list[float]

    def update(self, x: _ArrayLike, y: _ArrayLike) -> None:
        """Stores one sample or a batch (all or nothing)."""
    def finish_training(self) -> None:
        """Freezes the metric, builds the index and selects h by leave-one-out."""
    def predict(self, x: _ArrayLike) -> _Array: ...
    @property
    def n_in(self) -> int: ...
    @property
    def n_out(self) -> int: ...
    @property
    def n_samples(self) -> int:
        """Number of stored samples."""
    @property
    def h_selected(self) -> float:
        """The metric scale h in use."""
    def bandwidth_search(self) -> Union[dict[str, Any], None]:
        """The last leave-one-out search, or None."""
    def get_params(self) -> dict[str, Any]: ...
    input_names: list[str]
    output_names: list[str]
    def to_bytes(self) -> bytes: ...
    def save(self, path: _Path) -> None: ...
    def __reduce__(self) -> tuple[Any, tuple[bytes]]: ...
    def __eq__(self, other: object, /) -> bool: ...

@final
class LWR(_Memory):
    """Locally weighted regression, memory-based (the Rust ``lwl::Lwr``)."""

    def __new__(
        cls,
        n_in: int,
        n_out: int,
        *,
        h: float = ...,
        kernel: Literal["gaussian", "bisquare"] = ...,
        cutoff: float = ...,
        ridge: float = ...,
        h_grid: Union[Sequence[float], _ArrayLike] = ...,
        loo: bool = ...,
        loo_points: int = ...,
        cv_folds: int = ...,
        loo_block: int = ...,
        loo_descent: int = ...,
        index: Literal["auto", "tree", "brute"] = ...,
        seed: int = ...,
        norm_in: Union[Sequence[float], _ArrayLike] = ...,
        norm_out: Union[Sequence[float], _ArrayLike] = ...,
    ) -> "LWR": ...
    @staticmethod
    def from_bytes(data: bytes) -> "LWR": ...
    @staticmethod
    def load(path: _Path) -> "LWR": ...

@final
class LWPLS(_Memory):
    """Locally weighted partial least squares, memory-based (the Rust ``lwl::Lwpls``)."""

    phi: float
    n_projections: int

    def __new__(
        cls,
        n_in: int,
        n_out: int,
        *,
        h: float = ...,
        kernel: Literal["gaussian", "bisquare"] = ...,
        cutoff: float = ...,
        ridge: float = ...,
        h_grid: Union[Sequence[float], _ArrayLike] = ...,
        loo: bool = ...,
        loo_points: int = ...,
        cv_folds: int = ...,
        loo_block: int = ...,
        loo_descent: int = ...,
        index: Literal["auto", "tree", "brute"] = ...,
        seed: int = ...,
        norm_in: Union[Sequence[float], _ArrayLike] = ...,
        norm_out: Union[Sequence[float], _ArrayLike] = ...,
        phi: float = ...,
        n_projections: int = ...,
    ) -> "LWPLS": ...
    @staticmethod
    def from_bytes(data: bytes) -> "LWPLS": ...
    @staticmethod
    def load(path: _Path) -> "LWPLS": ...

def import_lwpr_c(path: _Path) -> LWPR:
    """Imports a model saved by the LWPR C library (binary or XML) as an ``LWPR``."""

def load(path: _Path) -> Union[LWPR, RFWR, LWR, LWPLS]:
    """Reads any model file lwl reads and returns the class it holds."""

def cross_data(
    name: Literal["cross2d", "cross10d", "cross20d"],
    points: int = 500,
    seed: int = 1,
    irrelevant: int = 0,
) -> tuple[
    npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]
]:
    """The cross benchmark as ``(x_train, y_train, x_test, y_test)``: exactly the data
    ``lwl eval --dataset NAME --points N --seed S --irrelevant K`` learns from and is scored on
    (a fixed training set of ``points`` noisy samples, the noiseless 41 x 41 test grid)."""
