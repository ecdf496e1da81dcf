"""Where the data lives: the data root (``$WAG_DATA``, else ``./data``), a foundation module so
that the error messages and the file helpers can name it without importing the data manifest."""

from __future__ import annotations

import os
from pathlib import Path


def data_root() -> Path:
    """The data root: ``$WAG_DATA`` if set, else ``./data`` (relative to the working directory)."""
    return Path(os.environ.get("WAG_DATA", "data")).expanduser()
