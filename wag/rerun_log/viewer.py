"""Reading recordings back, ``rerun rrd verify``, the viewer (replay), headless snapshots and
notebooks."""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any

import rerun as rr

from wag.errors import UserError
from wag.io import atomic_path
from wag.rerun_log.layout import APPLICATION_ID, default_blueprint


def rerun_executable() -> Path:
    """The ``rerun`` viewer binary bundled in rerun-sdk."""
    import rerun_cli

    exe = Path(rerun_cli.__file__).parent / "rerun"
    if not exe.exists():
        raise FileNotFoundError(
            f"the rerun viewer binary is missing at {exe}; reinstall rerun-sdk==0.41.0"
        )
    return exe


def read_steps(path: str | Path) -> dict[str, list[int]]:
    """Steps present per entity in a recording (static entities map to ``[]``):
    ``{entity: steps}``."""
    steps: dict[str, set[int]] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        ent = chunk.entity_path.lstrip("/")
        got = steps.setdefault(ent, set())
        if not chunk.is_static and "step" in chunk.timeline_names:
            got.update(int(t) for t in chunk.to_record_batch().column("step").to_pylist())
    return {k: sorted(v) for k, v in sorted(steps.items())}


def read_rows(path: str | Path, entity: str, column: str) -> dict[int, Any]:
    """``{step: value}`` of one column of a temporal entity (e.g. ``"world/headings"``,
    ``"Arrows2D:vectors"``: each value the step's list of rows), read straight from the chunks;
    a step logged twice is a :class:`ValueError`."""
    got: dict[int, Any] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        if chunk.entity_path.lstrip("/") != entity or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        if column not in rb.schema.names or "step" not in rb.schema.names:
            continue
        for step, value in zip(rb.column("step").to_pylist(), rb.column(column).to_pylist()):
            if step in got:
                raise ValueError(f"{entity}:{column} is logged twice at step {step} in {path}")
            got[int(step)] = value
    return got


def _check_rrd(path: str | Path) -> Path:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"no recording at {path}; runs write runs/<experiment>/<system>-seed<k>.rrd"
        )
    return path


def _unreadable(path: Path, exc: Exception) -> UserError:
    why = str(exc).replace(f"Failed to read RRD file at {path}: ", "").splitlines()[0]
    return UserError(
        f"{path} is not a readable Rerun recording ({why}); it is truncated or not an .rrd: "
        f"rerun the run that writes it (wag run ... --overwrite)"
    )


def check_recording(path: str | Path) -> Path:
    """``path`` if it is a readable ``.rrd`` holding a recording (it is decoded, not streamed);
    else :class:`FileNotFoundError` or :class:`~wag.errors.UserError` saying what to do."""
    path = _check_rrd(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no footer": a file written without a clean close
        try:
            recordings = rr.chunk.RrdReader(path).recordings()
        except (RuntimeError, ValueError, OSError) as exc:
            raise _unreadable(path, exc) from None
    if not recordings:
        raise UserError(f"{path} holds no recording (only blueprints?); pass a run's .rrd")
    return path


def recording_steps(path: str | Path) -> list[int]:
    """The sorted steps of a readable recording (:func:`check_recording`); every chunk is read."""
    path = check_recording(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return sorted({s for v in read_steps(path).values() for s in v})
        except (RuntimeError, ValueError, OSError) as exc:
            raise _unreadable(path, exc) from None


# ---------------------------------------------------------------------------------------------
# Replay, headless snapshots, notebooks
# ---------------------------------------------------------------------------------------------

#: Debian packages the headless viewer needs (Vulkan loader and Mesa's software rasteriser).
VULKAN_PACKAGES = ("mesa-vulkan-drivers", "libvulkan1")


class SnapshotUnavailable(RuntimeError):
    """Headless rendering cannot run here (no Vulkan driver); the message says what to install."""


def vulkan_problem() -> str | None:
    """``None`` when a Vulkan loader and at least one driver (ICD) are installed, else what is
    missing."""
    import ctypes.util
    import glob

    install = (
        "install them with: sudo apt-get install -y --no-install-recommends "
        f"{' '.join(VULKAN_PACKAGES)}"
    )
    if ctypes.util.find_library("vulkan") is None:
        return f"the Vulkan loader libvulkan.so.1 is missing (Debian package libvulkan1); {install}"
    icds = [
        p
        for d in ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d")
        for p in glob.glob(f"{d}/*.json")
    ]
    if not icds:
        return (
            "no Vulkan driver is installed (Debian package mesa-vulkan-drivers provides lavapipe); "
            f"{install}"
        )
    return None


def _die_with_parent() -> None:
    """In the viewer's child process (Linux): stop it if this Python process dies first."""
    import ctypes
    import signal
    import sys

    if sys.platform.startswith("linux"):
        ctypes.CDLL(None).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def snapshot(
    path: str | Path,
    out_png: str | Path,
    *,
    step: int | None = None,
    width: int = 1600,
    height: int = 900,
    timeout_s: float = 90.0,
) -> Path:
    """Render a recording with the viewer bundled in rerun-sdk, headless, to a PNG.

    Args:
        path: the ``.rrd``.
        out_png: the PNG to write (atomically).
        step: time cursor on the ``step`` timeline (default: the last step in the file).
        width, height: image size in pixels.
        timeout_s: give up (and stop the viewer) after this long.

    Raises:
        FileNotFoundError, UserError: the file is missing or not a readable recording (checked
            first, so these errors come the same with or without Vulkan).
        ValueError: ``step`` is not in the file.
        SnapshotUnavailable: no Vulkan driver (see :data:`VULKAN_PACKAGES`) or the viewer failed.
    """
    path = _check_rrd(path).resolve()
    step = _snapshot_step(path, step)
    problem = vulkan_problem()
    if problem:
        raise SnapshotUnavailable(f"wag snapshot renders with Vulkan, but {problem}")
    png = _headless_png(path, step, width, height, timeout_s)
    _write_png(png, out_png, width, height)
    return Path(out_png)


def _snapshot_step(path: Path, step: int | None) -> int:
    """``step``, or the last step of the recording; a step not in it is a :class:`UserError`."""
    steps = recording_steps(path)
    if not steps:
        raise UserError(f"{path} holds no step; nothing to render")
    if step is None:
        step = steps[-1]
    if step not in steps:
        raise UserError(f"--step {step} is not in {path}; it holds steps {steps[0]}..{steps[-1]}")
    return step


def _viewer_command(path: Path, port: int, width: int, height: int) -> list[str]:
    """The headless viewer on ``port`` (this machine only), loading ``path``."""
    return [
        str(rerun_executable()),
        "--headless",
        "--hide-welcome-screen",
        "--bind",
        "127.0.0.1",
        "--port",
        str(port),
        "--window-size",
        f"{width}x{height}",
        "--threads",
        "2",
        str(path),
    ]


def _headless_png(path: Path, step: int, width: int, height: int, timeout_s: float) -> bytes:
    """A PNG of the viewer at ``step``, from a headless viewer started for it and stopped after;
    a failure is :class:`SnapshotUnavailable` with the end of the viewer's log."""
    import subprocess
    import tempfile
    import time

    from rerun.experimental import ViewerClient

    port = _free_port()
    with tempfile.TemporaryFile("w+") as log:
        proc = subprocess.Popen(
            _viewer_command(path, port, width, height),
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            env={**os.environ, "RUST_LOG": "error"},  # no warning toasts on the picture
            preexec_fn=_die_with_parent,
        )
        try:
            return _render(ViewerClient, proc, port, step, time.monotonic() + timeout_s)
        except Exception as exc:
            log.seek(0)
            tail = "\n".join(log.read().splitlines()[-15:])
            raise SnapshotUnavailable(
                f"the headless rerun viewer failed on {path}: {exc}\nviewer log:\n{tail}"
            ) from exc
        finally:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _write_png(png: bytes, out_png: str | Path, width: int, height: int) -> None:
    """``png`` brought to ``width`` x ``height`` (HiDPI scale factors) and written atomically."""
    import io

    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB")
    if img.size != (width, height):  # HiDPI scale factors: bring it to the requested size
        img = img.resize((width, height), Image.Resampling.LANCZOS)
    with atomic_path(out_png, suffix=".png") as tmp:
        img.save(tmp, format="PNG")


def _render(client_cls: Any, proc: Any, port: int, step: int, deadline: float) -> bytes:
    """Connect to the headless viewer on ``port``, wait until the file is loaded, set the time
    cursor to ``step`` and return a PNG of the whole viewer."""
    import time

    url = f"rerun+http://127.0.0.1:{port}/proxy"
    client, last = None, None
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the viewer exited with code {proc.returncode}")
        try:
            client = client if client is not None else client_cls.connect(url)
            state = client.get_state()
            ready = [r for r in state.recordings if any(t.name == "step" for t in r.timelines)]
            if ready and not state.loading:
                client.set_time(
                    "step", sequence=int(step), play_state="paused", recording=ready[0].store_id
                )
                # chunks load on demand: wait until the picture stops changing
                previous = None
                while time.monotonic() < deadline:
                    time.sleep(0.4)
                    small = client.take_screenshot(max_size=480)
                    if small == previous:
                        return client.take_screenshot()
                    previous = small
                raise TimeoutError("the picture kept changing (the viewer was still loading)")
        except Exception as exc:  # not listening yet, or still loading
            last = exc
        time.sleep(0.25)
    raise TimeoutError(f"the viewer did not load the recording in time (last error: {last})")


def verify(path: str | Path) -> tuple[bool, str]:
    """Run ``rerun rrd verify`` on a file: ``(ok, the tool's output)``."""
    import subprocess

    res = subprocess.run(
        [str(rerun_executable()), "rrd", "verify", str(_check_rrd(path))],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    return res.returncode == 0, (res.stdout + res.stderr).strip()


def replay(
    path: str | Path, *, web: bool = False, bind: str = "127.0.0.1", port: int = 9090
) -> int:
    """Open the Rerun viewer on a readable recording (blocks until it is closed); ``web`` serves
    the bundled web viewer on ``http://<bind>:<port>`` instead of opening a window: on this
    machine only by default (``bind="0.0.0.0"`` serves every network). Returns its exit code."""
    import subprocess

    path = check_recording(path)
    if not web and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise UserError(
            f"no display to open the viewer on (DISPLAY and WAYLAND_DISPLAY are unset); use "
            f"`wag replay {path} --web` and open http://localhost:{port}, or `wag snapshot {path}`"
        )
    web_args = ["--web-viewer", "--bind", bind, "--web-viewer-port", str(port)] if web else []
    return subprocess.call([str(rerun_executable()), str(path), *web_args])


def show_notebook(
    path: str | Path, width: int = 1100, height: int = 700, *, display: bool = True
) -> Any:
    """Show a recording inline in JupyterLab with rerun-notebook, fetching nothing from the web.

    The viewer's JavaScript and WebAssembly come from the installed rerun-notebook package,
    served by a local asset server in the kernel (``RERUN_NOTEBOOK_ASSET=serve-local``, for a
    browser on the kernel's machine); set ``RERUN_NOTEBOOK_ASSET=inline`` before the first call
    to embed them in the page instead (any browser; adds ~20 MB to the page and the notebook).
    With ``display=False`` the widget is returned undisplayed (show it as a cell's last expression).
    """
    path = _check_rrd(path)
    asset = os.environ.setdefault("RERUN_NOTEBOOK_ASSET", "serve-local")
    if asset not in ("serve-local", "inline"):
        raise RuntimeError(
            f"RERUN_NOTEBOOK_ASSET={asset!r} loads the viewer from the web; "
            "set it to 'serve-local' "
            f"or 'inline' (before importing rerun_notebook) to work offline"
        )
    import rerun_notebook

    if rerun_notebook.ASSET_IS_URL:
        raise RuntimeError(
            "rerun_notebook was imported before show_notebook with a web asset URL; restart the "
            "kernel and call wag.rerun_log.show_notebook first (it selects the local assets)"
        )
    from rerun.notebook import Viewer

    reader = rr.chunk.RrdReader(path)
    recs = reader.recordings()
    if not recs:
        raise ValueError(f"{path} holds no recording")
    rec = rr.RecordingStream(
        APPLICATION_ID, recording_id=recs[0].recording_id, send_properties=False
    )
    rec.set_log_time_enabled(False)
    viewer = Viewer(width=width, height=height, recording=rec)
    rec.send_blueprint(default_blueprint())
    rec.send_chunks(reader.stream(store=recs[0]))
    rec.flush()
    if not display:
        return viewer
    viewer.display()
    return None
