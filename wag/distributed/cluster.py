"""The Ray cluster of ``--ray``: its options (:func:`add_ray_options`, :func:`ray_settings`),
the connection (:func:`connect`: the address probed first, :func:`check_reachable`, and
``ray.init`` cut at a deadline, ``--ray-timeout``), the cluster's size (:func:`cluster_size`)
and the check that a path is on the shared storage (:func:`check_shared`).

Both jobs on Ray (the tile embeddings, :mod:`wag.distributed.tiles`; sweeps,
:mod:`wag.distributed.sweep`) need the data root (``$WAG_DATA``) and the outputs on storage
every node mounts at the same path (an NFS or cluster file system): the workers read the caches
and write the runs there. A node that lacks them fails its task with an error naming the path
and the fix (:func:`check_shared`); a run whose summary the driver cannot see afterwards says
the same.

Ray is an optional extra: ``pip install -e '.[distributed]'`` (``make test`` installs it).
"""

from __future__ import annotations

import _thread
import argparse
import contextlib
import logging
import os
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from wag.errors import UserError

INSTALL_HINT = "pip install -e '.[distributed]'"


def require_ray() -> Any:
    """The ``ray`` module, or a :class:`UserError` that says how to install it."""
    try:
        import ray
        import ray.data  # noqa: F401  (the [data] extra)
    except ImportError:
        raise UserError(
            f"--ray needs Ray, an optional extra: {INSTALL_HINT} (or pip install 'ray[data]')"
        ) from None
    return ray


#: Seconds ``--ray`` waits for a cluster at ``--address`` to answer (``--ray-timeout``); Ray's own
#: retries would go on for about ten minutes without a word.
CONNECT_TIMEOUT_S = 60.0
#: What a gRPC server (Ray's GCS, a Ray Client server) answers the HTTP/2 client preface with: a
#: SETTINGS frame (type 4).
_H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"


def _host_port(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of a ``host:port`` or ``ray://host:port`` address; ``None`` for the
    forms Ray resolves itself (``auto``, ``local``)."""
    rest = address.split("://", 1)[1] if "://" in address else address
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit():
        return None
    return host.strip("[]") or "127.0.0.1", int(port)


def _answers(host: str, port: int, timeout_s: float) -> str | None:
    """Why ``host:port`` is not a gRPC server that answers within ``timeout_s``; ``None`` if it
    answers the HTTP/2 preface with its SETTINGS frame."""
    deadline = time.monotonic() + timeout_s
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            sock.sendall(_H2_PREFACE)
            head = b""
            while len(head) < 9:
                sock.settimeout(max(0.01, deadline - time.monotonic()))
                chunk = sock.recv(9 - len(head))
                if not chunk:
                    return "it closed the connection"
                head += chunk
    except TimeoutError:
        return f"no answer within {timeout_s:g} s"
    except OSError as exc:
        return exc.strerror or str(exc)
    return None if head[3] == 4 else "it does not speak gRPC"


def check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """A :class:`UserError` unless a Ray cluster answers at ``address`` within ``timeout_s``
    seconds (``auto`` and ``local`` are left to Ray). A loopback address that is refused is
    tried at this node's own address too, as Ray does."""
    hp = _host_port(address)
    if hp is None:
        return
    why = _answers(*hp, timeout_s)
    if why is not None and hp[0] in ("127.0.0.1", "localhost", "::1"):
        import ray.util

        if _answers(ray.util.get_node_ip_address(), hp[1], timeout_s) is None:
            return
    if why is not None:
        raise UserError(
            f"--address {address}: no Ray cluster answers there ({why}); start one with "
            "`ray start --head` and pass the address it prints (host:6379), or wait longer "
            "with --ray-timeout SECONDS"
        )


def connect(
    address: str | None = None,
    num_cpus: int | None = None,
    timeout_s: float = CONNECT_TIMEOUT_S,
) -> Any:
    """Connect to the Ray cluster at ``address`` (``host:port`` of ``ray start --head``, or
    ``auto``), or start a local one with ``num_cpus`` CPUs (default: all) when ``address`` is
    ``None`` and ``$RAY_ADDRESS`` is unset. Already connected: the same session is used.

    A cluster that does not answer within ``timeout_s`` seconds is a :class:`UserError`: the
    address is probed first (:func:`check_reachable`), then ``ray.init`` itself gets the rest
    of the time (checked in the main thread only, where it can be interrupted)."""
    ray = require_ray()
    if ray.is_initialized():
        return ray
    kwargs: dict[str, Any] = dict(
        include_dashboard=False, logging_level="ERROR", configure_logging=True
    )
    target = address or os.environ.get("RAY_ADDRESS")
    if not target:
        kwargs["num_cpus"] = num_cpus
    else:
        check_reachable(target, timeout_s)
    try:
        with _deadline(timeout_s if target else None) as late:
            ray.init(address=address, **kwargs)
    except (ConnectionError, RuntimeError, ValueError, TimeoutError) as exc:
        where = target or "a new local instance"
        if late():
            with contextlib.suppress(Exception):
                ray.shutdown()  # whatever the interrupted ray.init left
        why = f"no answer within {timeout_s:g} s" if late() else " ".join(str(exc).split())[:300]
        raise UserError(
            f"--address {where}: could not connect to Ray ({why}); start a cluster with "
            "`ray start --head` and pass the address it prints (host:6379)"
        ) from None
    ctx = ray.data.DataContext.get_current()
    ctx.enable_progress_bars = False  # wag draws its own bar
    ctx.print_on_execution_start = False
    for name in ("ray.data", "ray.data._internal"):  # "execution finished", "bars disabled"
        logging.getLogger(name).setLevel(logging.ERROR)
    return ray


@contextlib.contextmanager
def _deadline(timeout_s: float | None) -> Iterator[Callable[[], bool]]:
    """Within the block, the main thread is interrupted after ``timeout_s`` seconds and the
    block's ``KeyboardInterrupt`` becomes ``TimeoutError`` (a real Ctrl-C stays one); yields
    whether the time ran out. ``None``, or another thread than the main one: no deadline.

    The interruption is a simulated SIGINT, which does nothing where SIGINT is ignored (a job
    started in the background by a shell without job control, ``nohup``): the block installs
    Python's own handler meanwhile, and puts the old one back after."""
    fired = threading.Event()
    timer = None
    restore = None  # the SIGINT disposition to put back, if the block replaced it
    if timeout_s is not None and threading.current_thread() is threading.main_thread():
        if signal.getsignal(signal.SIGINT) in (signal.SIG_IGN, signal.SIG_DFL):
            restore = signal.signal(signal.SIGINT, signal.default_int_handler)

        def fire() -> None:
            fired.set()
            _thread.interrupt_main()

        timer = threading.Timer(timeout_s, fire)
        timer.daemon = True
        timer.start()
    try:
        yield fired.is_set
    except KeyboardInterrupt:
        if not fired.is_set():
            raise
        raise TimeoutError(f"no answer within {timeout_s:g} s") from None
    finally:
        if timer is not None:
            timer.cancel()
        if restore is not None:
            signal.signal(signal.SIGINT, restore)


def cluster_size(ray: Any) -> tuple[int, int]:
    """``(CPUs, GPUs)`` of the connected cluster."""
    res = ray.cluster_resources()
    return int(res.get("CPU", 0)), int(res.get("GPU", 0))


def check_shared(path: str | Path, what: str, write: bool = False) -> Path:
    """``path`` as it is on this node, or a :class:`UserError` saying that ``what`` must be on
    storage that every node of the cluster mounts at the same path."""
    p = Path(path)
    ok = p.is_dir() and (not write or os.access(p, os.W_OK))
    if not ok:
        state = "is not writable" if p.is_dir() else "does not exist"
        raise UserError(
            f"{what} {p} {state} on node {socket.gethostname()}: with --ray the data root "
            "($WAG_DATA) and --runs-dir must be on storage every node mounts at the same path "
            "(e.g. an NFS share); mount it there, or set them to such a path"
        )
    return p


def add_ray_options(p: argparse.ArgumentParser, what: str) -> None:
    """``--ray``, ``--address`` and ``--ray-cpus`` (:mod:`wag.distributed.cluster`)."""
    p.add_argument(
        "--ray",
        action="store_true",
        help=f"{what} (the optional extra: pip install -e '.[distributed]'); the data root and "
        "the outputs must be on storage every node mounts at the same path",
    )
    p.add_argument(
        "--address",
        default=None,
        help="with --ray: the cluster's address (host:6379 from `ray start --head`, or auto); "
        "default $RAY_ADDRESS, else a new local instance",
    )
    p.add_argument(
        "--ray-cpus",
        type=int,
        default=None,
        metavar="N",
        help="with --ray and no --address: CPUs of the local instance (default all)",
    )
    p.add_argument(
        "--ray-timeout",
        type=float,
        default=CONNECT_TIMEOUT_S,
        metavar="SECONDS",
        help=f"with --ray: how long the cluster at --address has to answer (default "
        f"{CONNECT_TIMEOUT_S:g})",
    )


def ray_settings(args: argparse.Namespace) -> dict | None:
    """The ``ray=`` argument of :func:`wag.experiments.runner.run_many` from the options, with
    Ray imported (a clear error if the extra is missing)."""
    if not args.ray:
        if args.address is not None or args.ray_cpus is not None:
            raise UserError("--address and --ray-cpus go with --ray")
        if args.ray_timeout != CONNECT_TIMEOUT_S:
            raise UserError("--ray-timeout goes with --ray")
        return None
    if args.ray_cpus is not None and (args.ray_cpus < 1 or args.address is not None):
        raise UserError(
            f"--ray-cpus {args.ray_cpus}: a positive number, for a local instance (no --address)"
        )
    timeout_s = args.ray_timeout
    if not (0 < timeout_s < float("inf")):
        raise UserError(f"--ray-timeout {timeout_s:g}: give a number of seconds > 0, e.g. 60")
    require_ray()
    target = args.address or os.environ.get("RAY_ADDRESS")
    if target:
        check_reachable(target, timeout_s)  # before any work
    return {"address": args.address, "num_cpus": args.ray_cpus, "timeout_s": timeout_s}
