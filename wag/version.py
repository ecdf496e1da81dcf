"""The package version (a module of its own: modules that record it import it from here, not
from the ``wag`` package, whose lazy exports reach most of the code)."""

__version__ = "0.1.0"
