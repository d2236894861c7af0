"""spvtp-bench: the benchmark toolkit for Spatially Prompted Visual Trajectory Prediction (SP-VTP).

Importing this package is light: numpy only. Video, zarr, torch and plotting are imported lazily by the
modules that need them.
"""

__version__ = "0.3.0"

__all__ = ["__version__"]
