"""The package version (a module of its own: modules that record it import it from here, not
from the ``wag`` package, whose lazy exports reach most of the code)."""

__version__ = "0.1.0"


def versions() -> dict[str, str]:
    """Versions of the package, Python and the numerical libraries."""
    import platform

    import numpy as np
    import pandas
    import torch

    return {
        "wag": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pandas": pandas.__version__,
        "torch": torch.__version__,
    }
