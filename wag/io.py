"""Atomic file writes: write to a temporary file in the same folder, fsync, then rename.

Whatever is already at the destination stays intact until the new file is complete, so an
interrupted job never leaves a half-written file in place of a good one. Every module that
writes an artefact (checkpoints, embedding caches, tables, .rrd files, images) goes through here.
A disk that fills up while writing is :class:`DiskFullError` (one line: the file, the fix).

Checked caches: :func:`checked_path` also records the file's sha256 in a sidecar
``<name>.sha256`` (``sha256sum`` format), and :func:`read_checked` reads the file back only when
it matches, so a cache replaced, truncated or corrupted on disk is rebuilt (and said so on the
``wag.cache`` logger) instead of silently changing results.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import hashlib
import json
import logging
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from wag.errors import UserError

T = TypeVar("T")
log = logging.getLogger("wag.cache")
#: errno values that mean the disk (or the user's quota) is full.
DISK_FULL = (errno.ENOSPC, errno.EDQUOT)


class DiskFullError(UserError, OSError):
    """The disk filled up while writing a file; the file was not written (one-line message)."""


class CacheError(UserError):
    """A cache that cannot be used as it is; the message says what to delete."""


def disk_full(path: str | Path) -> DiskFullError:
    """The :class:`DiskFullError` of ``path``: what was lost (nothing), and the fix."""
    path = Path(path)
    try:
        st = os.statvfs(path.parent)
        free = f" ({st.f_bavail * st.f_frsize:,} bytes free)"
    except OSError:
        free = ""
    return DiskFullError(
        f"{path}: no space left on the device{free}; it was not written (any earlier file of "
        f"that name is intact, the partial one removed): free some space, or write elsewhere, "
        f"and rerun"
    )


_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success rename it over ``path``.

    On an exception the temporary file is removed and ``path`` is untouched.
    ``suffix`` (default: the destination's own suffix) lets writers that pick a format from
    the extension (numpy, PIL, pandas) see the right one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.name}.tmp-",
        suffix=path.suffix if suffix is None else suffix,
        dir=path.parent,
    )
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the file the usual permissions
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp_path, path)
    except BaseException as exc:
        full = not isinstance(exc, DiskFullError) and _is_disk_full(exc, path.parent)
        error = disk_full(path) if full else None  # the space free before the file goes
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        if error is not None:
            raise error from exc
        raise


def _is_disk_full(exc: BaseException, folder: Path | None = None) -> bool:
    """An ``OSError`` of a full disk, also one a writer wrapped (pyarrow, PIL); or a write error
    without its errno (Rerun's file writer: "thread shut down prematurely") while ``folder``'s
    file system has no space left at all."""
    if isinstance(exc, OSError | RuntimeError) and folder is not None:
        with contextlib.suppress(OSError):
            if os.statvfs(folder).f_bavail == 0:
                return True
    for _ in range(8):  # the exception and what it wraps
        if isinstance(exc, OSError) and exc.errno in DISK_FULL:
            return True
        if isinstance(exc, OSError | RuntimeError) and "No space left on device" in str(exc):
            return True
        exc = exc.__cause__ or exc.__context__
        if exc is None:
            return False
    return False


def write_bytes(path: str | Path, data: bytes) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | Path, text: str) -> Path:
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, obj: Any) -> Path:
    return write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n")


def save_npy(path: str | Path, array: np.ndarray) -> Path:
    with atomic_path(path, suffix=".npy") as tmp:
        np.save(tmp, array, allow_pickle=False)
    return Path(path)


# ---------------------------------------------------------------------------------------------
# Checked caches: each file's sha256 recorded beside it, checked on every read
# ---------------------------------------------------------------------------------------------


def checksum_path(path: str | Path) -> Path:
    """The sidecar that records ``path``'s sha256: ``<name>.sha256``."""
    path = Path(path)
    return path.with_name(f"{path.name}.sha256")


def file_sha256(path: str | Path, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file, read in chunks (the project's one hasher of files: manifests,
    checkpoints, runs and caches; :func:`sha256_file` memoises it)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(chunk), b""):
            h.update(block)
    return h.hexdigest()


def _sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@functools.lru_cache(maxsize=256)
def _sha256_stat(path: str, size: int, mtime_ns: int, ino: int) -> str:
    return file_sha256(path)


def sha256_file(path: str | Path) -> str:
    """sha256 (hex) of a file's bytes, memoised on its path, size, mtime and inode (so a
    process that checks a set of files twice reads them once)."""
    st = os.stat(path)
    return _sha256_stat(str(path), st.st_size, st.st_mtime_ns, st.st_ino)


@contextlib.contextmanager
def checked_path(path: str | Path, suffix: str | None = None) -> Iterator[Path]:
    """:func:`atomic_path`, then the new file's sha256 recorded in :func:`checksum_path` (after
    the file is in place: a file caught without its record is rebuilt, never trusted)."""
    path = Path(path)
    with atomic_path(path, suffix) as tmp:
        yield tmp
        digest = file_sha256(tmp)
    write_text(checksum_path(path), f"{digest}  {path.name}\n")


def recorded_sha256(path: str | Path) -> str | None:
    """The sha256 recorded for ``path`` by :func:`checked_path` (``None``: none readable)."""
    try:
        words = checksum_path(path).read_text().split()
    except (OSError, UnicodeDecodeError):
        return None
    ok = words and len(words[0]) == 64 and all(c in "0123456789abcdef" for c in words[0])
    return words[0] if ok else None


def changed_records(root: str | Path) -> tuple[int, list[Path]]:
    """``(files checked, files that do not match their record)`` of every file under ``root``
    with a :func:`checked_path` record (what ``wag data verify`` reports of the caches)."""
    checked, changed = 0, []
    for record in sorted(Path(root).rglob("*.sha256")):
        path = record.with_name(record.name[: -len(".sha256")])
        if not path.is_file():
            continue
        checked += 1
        if recorded_sha256(path) != file_sha256(path):
            changed.append(path)
    return checked, changed


def read_checked(path: str | Path, load: Callable[[bytes], T], what: str = "cache") -> T | None:
    """``load(bytes of path)`` when ``path`` matches the sha256 recorded beside it; ``None`` when
    it is absent, has no record (written before records were kept), does not match it (replaced
    or corrupted) or cannot be loaded: the caller rebuilds it (and writes it with
    :func:`checked_path`). A file that fails its check is said on the ``wag.cache`` logger."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    want = recorded_sha256(path)
    if want is None:
        log.info("%s %s has no recorded sha256: rebuilding it", what, path)
        return None
    if _sha256_bytes(data) != want:
        log.warning(
            "%s %s does not match its recorded sha256 (replaced or corrupted): rebuilding it",
            what,
            path,
        )
        return None
    try:
        return load(data)
    except Exception as exc:  # noqa: BLE001 - any unreadable content is rebuilt
        log.warning("%s %s is unreadable (%s): rebuilding it", what, path, exc)
        return None


def load_npy_bytes(data: bytes) -> np.ndarray:
    """An ``.npy`` file's array from its bytes (no pickles)."""
    import io

    return np.load(io.BytesIO(data), allow_pickle=False)


def load_npz_bytes(data: bytes) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` file's bytes (no pickles)."""
    import io

    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def save_npy_checked(path: str | Path, array: np.ndarray) -> Path:
    """:func:`save_npy` with the sha256 record of :func:`checked_path`."""
    with checked_path(path, suffix=".npy") as tmp:
        np.save(tmp, array, allow_pickle=False)
    return Path(path)


def write_json_checked(path: str | Path, obj: Any) -> Path:
    """:func:`write_json` with the sha256 record of :func:`checked_path`."""
    text = json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n"
    with checked_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def partial_path(path: str | Path) -> Path:
    """Where an output is written before the run is complete: ``x.rrd -> x.partial.rrd``."""
    path = Path(path)
    return path.with_name(f"{path.stem}.partial{path.suffix}")
