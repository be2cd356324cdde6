from ._lwl import LWPLS as LWPLS, LWPR as LWPR, LWR as LWR, RFWR as RFWR, __version__ as __version__
from ._lwl import cross_data as cross_data, import_lwpr_c as import_lwpr_c, load as load

__all__ = ["LWPLS", "LWPR", "LWR", "RFWR", "__version__", "cross_data", "import_lwpr_c", "load"]
