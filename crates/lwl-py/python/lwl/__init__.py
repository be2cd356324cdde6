"""Locally weighted learning for Python: a thin layer over the Rust crate ``lwl``.

Low-level models mirror the Rust types and learn one sample (or a batch) at a time:

* :class:`LWPR` -- Locally Weighted Projection Regression (incremental).
* :class:`RFWR` -- Receptive Field Weighted Regression (incremental).
* :class:`LWR` -- locally weighted regression (memory-based).
* :class:`LWPLS` -- locally weighted partial least squares (memory-based).

Models are saved in lwl's model-file format (``model.save("m.lwl")`` or ``"m.json"``; the
``lwl`` command line reads and writes the same files); :func:`load` returns whichever class a
file holds. A model saved by the LWPR C library loads with :func:`import_lwpr_c`.

:func:`cross_data` returns the built-in cross benchmark data (the same arrays
``lwl eval --dataset`` uses), for comparing other tools on it.

scikit-learn estimators over them are in :mod:`lwl.sklearn` (``LWPRRegressor``,
``RFWRRegressor``, ``LWRRegressor``, ``LWPLSRegressor``).
"""

from ._lwl import LWPLS, LWPR, LWR, RFWR, __version__, cross_data, import_lwpr_c, load

__all__ = ["LWPLS", "LWPR", "LWR", "RFWR", "__version__", "cross_data", "import_lwpr_c", "load"]
