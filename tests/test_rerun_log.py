"""The Rerun sink, checked by reading the files back with ``rr.chunk.RrdReader`` and
``rerun rrd``."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from PIL import Image
from rerun_runs import GRID, N_PARTICLES, N_STEPS, SUBSAMPLE, real_run, synthetic_route

from wag import rerun_log
from wag.rerun_log import RerunLogger

PER_STEP = [
    "world/particles",
    "world/truth",
    "world/estimate",
    "world/true_path",
    "world/estimate_path",
    "world/similarity",
    "ground/panorama",
    "ground/panorama_view",
    "metrics/error_m",
    "metrics/rms_to_truth_m",
    "metrics/spread_m",
    "metrics/ess",
    "metrics/max_similarity",
    "metrics/log10/error_m",
    "metrics/log10/rms_to_truth_m",
    "metrics/log10/spread_m",
]
STATIC = ["world/map", "world/grid", "config", "status"]
RERUN = str(Path(sys.executable).parent / "rerun")


def chunks_by_entity(path: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        out.setdefault(chunk.entity_path.lstrip("/"), []).append(chunk)
    return out


def rows(path: Path, entity: str, column: str) -> dict[int, object]:
    """``{step: value of column}`` for a temporal entity, read straight from the chunks."""
    got: dict[int, object] = {}
    for chunk in chunks_by_entity(path)[entity]:
        if chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        if column not in rb.schema.names:
            continue
        for step, value in zip(rb.column("step").to_pylist(), rb.column(column).to_pylist()):
            assert step not in got, f"{entity} logged twice at step {step}"
            got[step] = value
    return got


def static_value(path: Path, entity: str, column: str):
    values = [
        v
        for c in chunks_by_entity(path)[entity]
        if c.is_static
        for v in (
            c.to_record_batch().column(column).to_pylist()
            if column in c.to_record_batch().schema.names
            else []
        )
    ]
    assert len(values) == 1, (
        f"{entity}:{column} should be logged once as static data; found {len(values)}"
    )
    return values[0]


@pytest.fixture(scope="module")
def run_file(tmp_path_factory) -> tuple[Path, list, np.ndarray]:
    path = tmp_path_factory.mktemp("rrd") / "unit" / "wag-seed0.rrd"
    records, truth = real_run(path)
    return path, records, truth


def test_every_step_and_entity_read_back(run_file):
    path, records, _ = run_file
    reader = rr.chunk.RrdReader(path)
    (recording,) = reader.recordings()
    assert recording.application_id == "wag" and recording.recording_id == "unit-wag-seed0"
    assert [b.application_id for b in reader.blueprints()] == ["wag"], (
        "the default blueprint must ship in the file"
    )
    by_entity = chunks_by_entity(path)
    for entity in PER_STEP:
        steps = sorted(
            s
            for c in by_entity[entity]
            if not c.is_static
            for s in c.to_record_batch().column("step").to_pylist()
        )
        assert steps == list(range(N_STEPS)), f"{entity}: steps {steps}"
    for entity in STATIC:
        temporal = [c for c in by_entity[entity] if not c.is_static]
        assert not temporal and sum(c.num_rows for c in by_entity[entity]) >= 1, entity
    for (
        chunk
    ) in reader.stream():  # log_time / log_tick are off: the content does not depend on the clock
        assert set(chunk.timeline_names) <= {"step"}, (chunk.entity_path, chunk.timeline_names)
    counts = {s: len(v) for s, v in rows(path, "world/particles", "Points2D:positions").items()}
    assert counts == dict.fromkeys(range(N_STEPS), SUBSAMPLE)
    assert "completed 20 steps" in static_value(path, "status", "TextDocument:text")[0]
    assert '"n": 3000' in static_value(path, "config", "TextDocument:text")[0]
    res = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


def test_positions_colours_and_scalars_match_records(run_file):
    path, records, truth = run_file
    x_min, _, _, y_max = GRID.bounds
    positions = rows(path, "world/particles", "Points2D:positions")
    class_ids = rows(path, "world/particles", "Points2D:class_ids")
    for k in (0, 7, N_STEPS - 1):
        rec = records[k]
        uv = np.asarray(positions[k], dtype=np.float64)
        xy = np.stack([uv[:, 0] + x_min, y_max - uv[:, 1]], axis=1)  # map metres back to east/north
        # every logged point is one of the step's particles (nearest neighbour, brute force)
        d2 = ((xy[:, None, :] - rec.particles_xy[None, :, :].astype(np.float64)) ** 2).sum(-1)
        nearest = d2.argmin(axis=1)
        assert np.sqrt(d2[np.arange(len(xy)), nearest]).max() < 1e-2
        assert len(set(nearest.tolist())) == SUBSAMPLE  # drawn without replacement
        best = np.max(rec.log_weights)
        for i, p in zip(np.asarray(class_ids[k])[:50], nearest[:50]):
            level = min(1.0, max(0.0, 1.0 + (rec.log_weights[p] - best) / np.log(1e4)))
            assert abs(int(i) - round(255 * level)) <= 1
    for name in ("error_m", "rms_to_truth_m", "spread_m", "ess", "max_similarity"):
        logged = rows(path, f"metrics/{name}", "Scalars:scalars")
        for k, rec in enumerate(records):
            w = np.exp(rec.log_weights)
            p = rec.particles_xy.astype(np.float64)
            expected = {
                "error_m": np.linalg.norm(rec.estimate_xy - truth[k]),
                "rms_to_truth_m": np.sqrt(
                    sum(wi * np.sum((pi - truth[k]) ** 2) for wi, pi in zip(w[:], p[:]))
                ),
                "spread_m": np.sqrt(np.sum(w * np.sum((p - w @ p) ** 2, axis=1))),
                "ess": 1.0 / np.sum(w**2),
                "max_similarity": float(np.max(rec.similarity)),
            }[name]
            assert logged[k][0] == pytest.approx(expected, rel=1e-4, abs=1e-3), (name, k)
            if name in ("error_m", "rms_to_truth_m", "spread_m"):  # also in log10 of metres
                log10 = rows(path, f"metrics/log10/{name}", "Scalars:scalars")[k][0]
                assert log10 == pytest.approx(np.log10(max(expected, 1.0)), abs=1e-4), (name, k)
    est = rows(path, "world/estimate", "Points2D:positions")
    true_path = rows(path, "world/true_path", "LineStrips2D:strips")
    for k in (0, N_STEPS - 1):
        u, v = est[k][0]
        assert (u + x_min, y_max - v) == pytest.approx(tuple(records[k].estimate_xy), abs=1e-2)
        assert len(true_path[k][0]) == k + 1


def test_map_and_heat_map_sit_on_the_grid(run_file):
    path, records, truth = run_file
    scale = static_value(path, "world/map", "Transform3D:scale")
    blob = static_value(path, "world/map", "EncodedImage:blob")
    w_px, h_px = Image.open(io.BytesIO(bytes(blob[0]))).size
    assert (w_px, h_px) == (320, 240)
    assert scale[0] == pytest.approx([GRID.width_m / w_px, GRID.height_m / h_px, 1.0])
    assert static_value(path, "world/similarity", "Transform3D:scale")[0] == pytest.approx(
        [60.0, 60.0, 1.0]
    )
    fmt = static_value(path, "world/similarity", "SegmentationImage:format")[0]
    assert (fmt["height"], fmt["width"]) == (GRID.rows, GRID.cols)
    heat_buf = rows(path, "world/similarity", "SegmentationImage:buffer")
    x_min, _, _, y_max = GRID.bounds
    for k in (3, 12):
        heat = np.asarray(heat_buf[k][0], dtype=np.uint8).reshape(GRID.rows, GRID.cols)
        i, j = np.unravel_index(np.argmax(heat), heat.shape)
        # the brightest pixel's centre in map metres is the centre of the most similar tile
        centre = GRID.center_xy_of_index(int(np.argmax(records[k].similarity)))
        assert ((j + 0.5) * 60.0, (i + 0.5) * 60.0) == pytest.approx(
            (centre[0] - x_min, y_max - centre[1])
        )


def test_both_panoramas_are_jpegs_of_the_steps_images(run_file):
    path, _, _ = run_file
    for entity, size, value in (
        ("ground/panorama", (128, 32), lambda k: 10 * k),
        ("ground/panorama_view", (512, 128), lambda k: 200 - 5 * k),
    ):
        blobs = rows(path, entity, "EncodedImage:blob")
        for k in (0, 9, N_STEPS - 1):
            image = Image.open(io.BytesIO(bytes(blobs[k][0])))
            assert image.format == "JPEG" and image.size == size, (entity, k)
            assert np.abs(np.asarray(image, dtype=float) - value(k)).max() <= 2, (entity, k)


def blueprint_rows(path: Path) -> dict[str, dict[str, list]]:
    """``{entity: {column: first row}}`` of the default blueprint stored in the file."""
    reader = rr.chunk.RrdReader(path)
    out: dict[str, dict[str, list]] = {}
    for chunk in reader.stream(store=reader.blueprints()[0]):
        rb = chunk.to_record_batch()
        out.setdefault(chunk.entity_path.lstrip("/"), {}).update(
            {n: rb.column(n).to_pylist()[-1] for n in rb.schema.names if ":" in n}
        )
    return out


def test_default_layout_opens_on_the_large_view_and_the_log10_distances(run_file):
    path, _, _ = run_file
    bp = blueprint_rows(path)
    views = {
        e: (v["ViewBlueprint:display_name"][0], bp[f"{e}/ViewContents"]["ViewContents:query"])
        for e, v in bp.items()
        if "ViewBlueprint:display_name" in v
    }
    tabs = [  # the views of each tab container, in order: the first one is shown
        [views[e] for e in c["ContainerBlueprint:contents"] if e in views]
        for c in bp.values()
        if c.get("ContainerBlueprint:container_kind") == [1]  # 1: tabs
    ]
    first = {t[0][0]: t[0][1] for t in tabs}
    assert first["panorama"] == ["ground/panorama_view"]
    assert first[rerun_log.layout.LOG_VIEW_NAME] == [
        "metrics/log10/error_m",
        "metrics/log10/rms_to_truth_m",
        "metrics/log10/spread_m",
    ]
    assert ("network input", ["ground/panorama"]) in views.values()
    assert ("distances (m)", ["metrics/error_m", "metrics/rms_to_truth_m", "metrics/spread_m"]) in (
        views.values()
    )


def test_large_map_is_downsampled(tmp_path):
    big = np.zeros((3000, 6000, 3), dtype=np.uint8)
    big[:, :, 0] = np.linspace(0, 255, 6000, dtype=np.uint8)[None, :]
    path = tmp_path / "big.rrd"
    real_run(path, n_steps=2, map_img=big)
    w_px, h_px = Image.open(
        io.BytesIO(bytes(static_value(path, "world/map", "EncodedImage:blob")[0]))
    ).size
    assert (w_px, h_px) == (4096, 2048)


def test_full_cloud_option(tmp_path):
    path = tmp_path / "full.rrd"
    real_run(path, n_steps=3, full_cloud=True)
    counts = {s: len(v) for s, v in rows(path, "world/particles", "Points2D:positions").items()}
    assert counts == dict.fromkeys(range(3), N_PARTICLES)


def test_exception_midway_leaves_verified_file_with_steps_done(tmp_path):
    path = tmp_path / "fail.rrd"
    with pytest.raises(RuntimeError, match="injected failure at step 7"):
        real_run(path, fail_at=7)
    res = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    for entity in (
        "world/particles",
        "world/truth",
        "metrics/error_m",
        "ground/panorama",
        "ground/panorama_view",
    ):
        assert sorted(rows(path, entity, next(iter(_first_data_column(path, entity))))) == list(
            range(7)
        ), entity
    status = static_value(path, "status", "TextDocument:text")[0]
    assert "stopped after 7 steps" in status and "injected failure" in status
    assert [p.name for p in tmp_path.iterdir()] == ["fail.rrd"], (
        "no temporary file may be left behind"
    )


def _first_data_column(path: Path, entity: str) -> list[str]:
    for c in chunks_by_entity(path)[entity]:
        if not c.is_static:
            return [n for n in c.to_record_batch().schema.names if ":" in n]
    return []


def test_good_file_is_never_replaced_by_a_partial_one(tmp_path, monkeypatch):
    path = tmp_path / "run.rrd"
    real_run(path, n_steps=3)
    good = path.read_bytes()
    # a second run in progress: the destination still holds the good file
    logger = RerunLogger(path, subsample=100)
    logger.start({"experiment": "unit", "system": "wag", "seed": 1, "grid": GRID, "config": {}})
    assert path.read_bytes() == good
    assert len(list(tmp_path.iterdir())) == 2  # the good file and the temporary one
    # finalisation fails: the good file stays, the temporary one is removed
    monkeypatch.setattr(
        rr.RecordingStream, "disconnect", lambda self: (_ for _ in ()).throw(OSError("disk full"))
    )
    with pytest.raises(OSError, match="disk full"):
        logger.close(None)
    monkeypatch.undo()
    assert path.read_bytes() == good
    assert [p.name for p in tmp_path.iterdir()] == ["run.rrd"]


def test_same_run_same_content(tmp_path):
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    real_run(a, n_steps=5)
    real_run(b, n_steps=5)
    res = subprocess.run(
        [RERUN, "rrd", "compare", "--unordered", str(a), str(b)], capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr[-2000:]


def test_path_and_bad_use(tmp_path):
    logger = RerunLogger.for_run(tmp_path, "C-2", "wag", 3)
    assert logger.path == tmp_path / "C-2" / "wag-seed3.rrd"
    with pytest.raises(KeyError, match="grid"):
        logger.start({"experiment": "C-2", "system": "wag", "seed": 3})
    with pytest.raises(RuntimeError, match="before start"):
        logger.step(None)
    logger.close(None)  # never started: nothing to do
    assert not (tmp_path / "C-2").exists() or not any((tmp_path / "C-2").iterdir())
    with pytest.raises(ValueError, match="subsample"):
        RerunLogger(tmp_path / "x.rrd", subsample=0)


def test_weight_and_heat_levels_against_loops():
    lw = np.array([0.0, np.log(1e-1), np.log(1e-4), np.log(1e-8), -np.inf])
    lw -= np.logaddexp.reduce(lw)
    got = rerun_log.weight_levels(lw)
    best = lw.max()
    expected = [
        round(255 * min(1.0, max(0.0, 1.0 + (x - best) / np.log(1e4)))) if np.isfinite(x) else 0
        for x in lw
    ]
    assert got.tolist() == expected and got[0] == 255 and got[2] == 0
    s = np.arange(GRID.n_tiles, dtype=np.float32)[::-1].copy()
    heat = rerun_log.heat_levels(s, GRID)
    assert heat.shape == (GRID.rows, GRID.cols) and heat[0, 0] == 255 and heat[-1, -1] == 0
    assert rerun_log.heat_levels(np.ones(GRID.n_tiles, np.float32), GRID).max() == 0
    with pytest.raises(ValueError, match="768"):
        rerun_log.heat_levels(np.ones(5, np.float32), GRID)


VULKAN_PROBLEM = rerun_log.vulkan_problem()


@pytest.mark.skipif(
    VULKAN_PROBLEM is not None, reason=f"headless viewer cannot render here: {VULKAN_PROBLEM}"
)
def test_snapshot_renders_requested_size_not_blank(run_file, tmp_path):
    path, _, _ = run_file
    first = rerun_log.snapshot(path, tmp_path / "first.png", step=0, width=640, height=400)
    last = rerun_log.snapshot(
        path, tmp_path / "last.png", width=640, height=400
    )  # default: last step
    a = np.asarray(Image.open(first).convert("RGB"), dtype=np.int16)
    b = np.asarray(Image.open(last).convert("RGB"), dtype=np.int16)
    assert a.shape == b.shape == (400, 640, 3)
    for img in (a, b):
        assert img.std() > 10 and len(np.unique(img.reshape(-1, 3), axis=0)) > 500, "blank picture"
    assert np.abs(a - b).mean() > 0.5, (
        "the time cursor did not move between step 0 and the last step"
    )


def test_snapshot_cli_errors(run_file, tmp_path, monkeypatch, capsys):
    """The file and the step are checked before Vulkan: the same errors on every machine."""
    import ctypes.util

    from wag.cli import main

    monkeypatch.setattr(ctypes.util, "find_library", lambda name: None)  # as without Vulkan
    assert main(["snapshot", str(tmp_path / "missing.rrd")]) == 2
    assert "no recording at" in capsys.readouterr().err
    path, _, _ = run_file
    assert main(["snapshot", str(path), "--step", "99", "-o", str(tmp_path / "x.png")]) == 2
    assert "--step 99 is not in" in (err := capsys.readouterr().err) and "steps 0..19" in err
    assert not (tmp_path / "x.png").exists()
    assert main(["snapshot", str(path), "-o", str(tmp_path / "x.png")]) == 3  # then: no Vulkan
    assert "libvulkan1" in capsys.readouterr().err


def test_worker_failure_is_raised_and_the_file_kept(tmp_path):
    path = tmp_path / "bad.rrd"
    logger = RerunLogger(path, subsample=100, flush_every=4)
    logger.start({"experiment": "unit", "system": "wag", "seed": 0, "grid": GRID, "config": {}})
    truth, _ = synthetic_route(6)
    p = np.random.default_rng(0).normal(truth[0], 100.0, size=(500, 2)).astype(np.float32)
    lw = np.full(500, -np.log(500))
    from wag.filter.record import StepRecord

    with pytest.raises(RuntimeError, match="logging thread failed"):
        try:  # what the filter does around its callbacks
            for k in range(6):
                pano = (
                    np.zeros((8, 8), np.uint8) if k == 3 else np.zeros((8, 8, 3), np.uint8)
                )  # step 3: bad image
                logger.step(
                    StepRecord(
                        step=k,
                        particles_xy=p,
                        log_weights=lw,
                        estimate_xy=truth[k],
                        ess=500.0,
                        truth_xy=truth[k],
                        extra={"panorama": pano},
                    )
                )
        except BaseException as exc:
            logger.close(exc)
            raise
        logger.close(None)
    steps = sorted(rows(path, "world/truth", "Points2D:positions"))
    assert steps == [0, 1, 2], steps
    assert "stopped after 3 steps" in static_value(path, "status", "TextDocument:text")[0]


def test_snapshot_says_what_is_missing_without_vulkan(run_file, tmp_path, monkeypatch, capsys):
    import ctypes.util
    import glob

    from wag.cli.replay import cmd_snapshot, register

    path, _, _ = run_file
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: None)
    assert (
        "libvulkan1" in rerun_log.vulkan_problem()
        and "apt-get install" in rerun_log.vulkan_problem()
    )
    monkeypatch.undo()
    monkeypatch.setattr(glob, "glob", lambda pattern: [])
    assert "mesa-vulkan-drivers" in rerun_log.vulkan_problem()
    import argparse

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    assert (
        cmd_snapshot(parser.parse_args(["snapshot", str(path), "-o", str(tmp_path / "s.png")])) == 3
    )
    err = capsys.readouterr().err
    assert "Vulkan" in err and "mesa-vulkan-drivers libvulkan1" in err
    assert not (tmp_path / "s.png").exists()


def test_a_filter_with_recovery_logs_its_lost_score(tmp_path, run_file):
    """``metrics/lost`` and ``metrics/injected`` at every step, equal to the records', with
    their series style; a run without recovery has neither (its recording is unchanged)."""
    from wag.filter.recovery import Recovery

    path = tmp_path / "rec" / "wag-recover-seed0.rrd"
    records, _ = real_run(path, recovery=Recovery())
    lost = rows(path, "metrics/lost", "Scalars:scalars")
    injected = rows(path, "metrics/injected", "Scalars:scalars")
    assert sorted(lost) == list(range(len(records)))
    for r in records:
        assert lost[r.step][0] == pytest.approx(r.lost)
        assert injected[r.step][0] == r.injected
    assert static_value(path, "metrics/lost", "SeriesLines:names")
    assert "metrics/lost" not in chunks_by_entity(run_file[0])
