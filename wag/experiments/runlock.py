"""One writer per run: the lock a run holds on its files while it decides, runs and commits,
the sweep of the temporary files a killed writer of the same run left, and the check that the
run's folder can hold its files (the runs folder's I/O edge; :mod:`wag.experiments.runner`
uses it).

The lock is ``<system>-seed<k>.lock`` beside the run's files, held with ``flock`` (the kernel
lets go of it when its process ends, however it ends: a lock left by a killed run is taken over
by the next) and naming its holder (pid, host, start time, command). A second writer of the same
run does not wait: it stops at once with :class:`RunLockedError` naming the lock and the other
process (two commands that write the same files are a mistake to see, not to queue), while runs
of other systems or seeds into the same folder go on side by side.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import glob
import json
import os
import socket
import sys
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

from wag.errors import UserError
from wag.io import DISK_FULL, disk_full

#: ``flock`` errors that mean the file system has no locks (some network file systems).
_NO_LOCKS = (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EINVAL)


class RunLockedError(UserError):
    """Another process is writing the same run (one line: the lock, its holder, the fix)."""


def lock_path(summary: str | Path) -> Path:
    """The lock of the run whose summary is ``summary``: ``<system>-seed<k>.lock``."""
    return Path(summary).with_suffix(".lock")


def check_run_folder(folder: str | Path, runs_dir: str | Path) -> Path:
    """Raise :class:`UserError` unless ``folder`` (``<runs>/<experiment>``) is a folder that can
    be written, or can be created (creates nothing)."""
    from wag.errors import unwritable

    folder = Path(folder)
    why = unwritable(folder)
    if why:
        raise UserError(
            f"--runs-dir {runs_dir}: cannot write the runs of {folder.name} in {folder} ({why}); "
            f"move it away or choose another --runs-dir"
        )
    return folder


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _holder_of(fd: int) -> dict:
    try:
        doc = json.loads(os.pread(fd, 4096, 0).decode("utf-8"))
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


def _describe(holder: dict) -> str:
    pid, host = holder.get("pid"), holder.get("host")
    if not isinstance(pid, int):
        return "another process"
    where = f" on {host}" if host and host != socket.gethostname() else ""
    since = holder.get("started")
    text = f"pid {pid}{where}" + (f", since {since}" if since else "")
    if holder.get("command"):
        text += f": {holder['command']}"
    if not where and not _alive(pid):
        text += "; that process is gone, one of its child processes still holds the lock"
    return text


def _program() -> str:
    """``wag`` for the ``wag`` script and ``python -m wag``, else the program's path."""
    prog = Path(sys.argv[0]) if sys.argv and sys.argv[0] else Path("python")
    if prog.name == "wag" or (prog.name == "__main__.py" and prog.parent.name == "wag"):
        return "wag"
    return str(prog)


def _me() -> dict:
    return {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started": time.strftime("%Y-%m-%d %H:%M:%S"),
        "command": " ".join([_program(), *sys.argv[1:]])[:300],
    }


def _refuse(path: Path, holder: dict) -> RunLockedError:
    return RunLockedError(
        f"{path}: this run is being written by {_describe(holder)}; wait for it to finish (or "
        f"stop it) and rerun: the run's files have one writer at a time"
    )


def _lock_fd(path: Path) -> int:
    """An open descriptor of ``path`` holding its ``flock`` (or the pid check where the file
    system has no locks); :class:`RunLockedError` if another process holds it."""
    for _ in range(100):
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder_of(fd)
            os.close(fd)
            raise _refuse(path, holder) from None
        except OSError as exc:
            if exc.errno not in _NO_LOCKS:
                os.close(fd)
                raise
            holder = _holder_of(fd)  # no locks here: the holder's pid, when it is on this host
            pid = holder.get("pid")
            mine = holder.get("host") in (None, socket.gethostname())
            if isinstance(pid, int) and pid != os.getpid() and (not mine or _alive(pid)):
                os.close(fd)
                raise _refuse(path, holder) from None
            return fd
        try:  # the last holder may have removed the file between our open and our lock
            if os.fstat(fd).st_ino == os.stat(path).st_ino:
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)
    raise RunLockedError(f"{path}: could not take the lock; rerun")


@contextlib.contextmanager
def run_lock(summary: str | Path) -> Iterator[Path]:
    """Hold the lock of the run whose summary is ``summary`` (see the module doc); the lock file
    names this process while held and is removed on exit."""
    path = lock_path(summary)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = _lock_fd(path)
    except OSError as exc:
        if exc.errno in DISK_FULL:
            raise disk_full(path) from exc
        raise
    try:
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(_me()).encode("utf-8"), 0)
        except OSError as exc:
            if exc.errno in DISK_FULL:
                raise disk_full(path) from exc
            raise
        yield path
    finally:
        with contextlib.suppress(OSError):
            path.unlink()
        os.close(fd)


def sweep_temporaries(paths: Iterable[Path]) -> list[Path]:
    """Remove the temporary files (:func:`wag.io.atomic_path`'s ``.<name>.tmp-*``) that a killed
    writer left beside ``paths``; only under the run's lock, so none is being written. Returns
    the files removed."""
    removed = []
    for p in paths:
        p = Path(p)
        for tmp in glob.glob(
            os.path.join(glob.escape(str(p.parent)), f".{glob.escape(p.name)}.tmp-*")
        ):
            with contextlib.suppress(OSError):
                os.unlink(tmp)
                removed.append(Path(tmp))
    return removed
