from ._lwl import LWPR as LWPR, __version__ as __version__

__all__ = ["LWPR", "__version__"]
