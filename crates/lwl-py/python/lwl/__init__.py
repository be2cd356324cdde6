"""Locally weighted learning for Python: a thin layer over the Rust crate ``lwl``.

Low-level models mirror the Rust types and learn one sample (or a batch) at a time:

* :class:`LWPR` -- Locally Weighted Projection Regression.

scikit-learn estimators over them are in :mod:`lwl.sklearn` (``LWPRRegressor``).
"""

from ._lwl import LWPR, __version__

__all__ = ["LWPR", "__version__"]
