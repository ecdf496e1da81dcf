"""User mistakes: the error type that the ``wag`` command turns into one line and exit code 2,
which other exception types count as user mistakes, and the checks of output paths that run
before any work starts (so a read-only folder is found before minutes of rendering, not after).

This module imports nothing heavy: the command's safety net (:func:`wag.cli.main`) uses it.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

# the value checks live with the configuration schema (wag.config), re-exported here
from wag.config import bad_setting as bad_setting
from wag.config import is_integer as is_integer
from wag.config import is_number as is_number
from wag.paths import data_root


class UserError(ValueError):
    """A mistake in what was asked (a name, a value, a path). The message names the input and
    says the fix; ``wag`` prints it as ``wag COMMAND: message`` and exits with code 2."""


#: Exception types that mean a user mistake, as ``module:name``. A type counts only once its
#: module is imported (an exception cannot be of a type whose module was never loaded), so
#: :func:`is_user_error` imports nothing.
USER_ERROR_TYPES = (
    "wag.errors:UserError",
    "wag.config:ConfigError",
    "wag.nn.checkpoint:CheckpointError",
    "wag.nn.embed:EmbeddingCacheError",
    "wag.data.manifest:ManifestError",
    "wag.data.fetch:FetchError",
    "wag.data.vigor:VigorError",
    "wag.world.real:RealWorldError",
    "builtins:FileNotFoundError",
    "builtins:PermissionError",
    "builtins:IsADirectoryError",
    "builtins:NotADirectoryError",
)


def is_user_error(exc: BaseException) -> bool:
    """Whether ``exc`` is one of :data:`USER_ERROR_TYPES` (a bug is anything else)."""
    for spec in USER_ERROR_TYPES:
        module, name = spec.split(":")
        cls = getattr(sys.modules.get(module), name, None)
        if isinstance(cls, type) and isinstance(exc, cls):
            return True
    return False


def user_message(exc: BaseException) -> str:
    """The message of a user error; an ``OSError`` reads ``PATH: reason``."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    return str(exc)


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def unwritable(path: Path) -> str | None:
    """Why folder ``path`` cannot be written or created; ``None`` when it can (creates nothing)."""
    if path.exists():
        if not path.is_dir():
            return f"{path} is a file, not a folder"
        if not os.access(path, os.W_OK | os.X_OK):
            return f"{path} is not writable"
        return None
    base = _nearest_existing(path)
    if not base.is_dir():
        return f"{base} is a file, not a folder"
    if not os.access(base, os.W_OK | os.X_OK):
        return f"{base} is not writable, so {path} cannot be created"
    return None


def check_writable_dir(path: str | Path, what: str) -> Path:
    """Raise :class:`UserError` unless folder ``path`` is writable or can be created.

    ``what`` names the input in the message (``"--runs-dir"``, ``"-o"``). Creates nothing.
    """
    path = Path(path).expanduser()
    why = unwritable(path)
    if why:
        raise UserError(
            f"{what} {path}: cannot write there ({why}); choose another folder or fix its "
            f"permissions"
        )
    return path


def check_writable_file(path: str | Path, what: str) -> Path:
    """Raise :class:`UserError` unless file ``path`` can be written atomically (it is not a
    folder, and its folder is writable or can be created). Creates nothing."""
    path = Path(path).expanduser()
    if path.is_dir():
        raise UserError(f"{what} {path}: is a folder; give a file name")
    why = unwritable(path.parent)
    if why:
        raise UserError(
            f"{what} {path}: cannot write there ({why}); choose another place or fix its "
            f"permissions"
        )
    return path


def check_data_root() -> Path:
    """The data root (``$WAG_DATA``, default ``./data``), checked writable: caches go there."""
    what = "WAG_DATA" if os.environ.get("WAG_DATA") else "the data root (set WAG_DATA to move it)"
    return check_writable_dir(data_root(), what)
