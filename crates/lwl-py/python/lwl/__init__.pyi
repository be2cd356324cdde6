from ._lwl import LWPLS as LWPLS, LWPR as LWPR, LWR as LWR, RFWR as RFWR, __version__ as __version__

__all__ = ["LWPLS", "LWPR", "LWR", "RFWR", "__version__"]
