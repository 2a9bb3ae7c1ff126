"""sandshape: shaping granular media into goal height maps."""

__version__ = "0.1.0"

from sandshape.errors import SandshapeError

__all__ = ["SandshapeError", "__version__"]
