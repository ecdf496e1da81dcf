"""``--realtime`` that cannot keep up (wag.localizer.run): images arrive at their stamps, a step
takes the newest that has arrived and drops the older ones, never reading them; the dropped
frames' odometry goes into the next step. Checked against closed forms with a fake clock that
the steps and the sleeps advance, on a tiny localiser (random network, random tile embeddings,
200 particles) and an in-memory drive of lazy images that count their reads.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pandas as pd
import pytest
import torch

from wag.geo import LocalFrame, TileGrid
from wag.localizer import Localizer, save_tile_database
from wag.localizer.drive import Drive, compose_body
from wag.localizer.run import arrivals, drive_paths, run_drive
from wag.tiles.database import database_meta

GRID = TileGrid((0.0, 0.0), 60.0, 16, 16)
FRAME = LocalFrame(41.8, -87.7)
#: a frame every 1/8 s, a step 5/16 s: 2.5 frames arrive per step (binary fractions, exact sums)
PERIOD_S, STEP_S = 0.125, 0.3125
N = 23


class FakeClock:
    """Seconds that only ``sleep`` and :meth:`advance` move."""

    def __init__(self) -> None:
        self.now = 0.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.now += max(0.0, s)

    def advance(self, s: float) -> None:
        self.now += s


class Counted:
    """A lazy image (:class:`wag.localizer.panorama.LazyImage`) that counts its reads."""

    def __init__(self, t: int, reads: list[int]) -> None:
        self.name, self.t, self.reads = f"frame {t}", t, reads

    def load(self) -> np.ndarray:
        self.reads.append(self.t)
        return np.random.default_rng(self.t).integers(0, 256, (8, 16, 3), dtype=np.uint8)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """``(tiles, checkpoint)``: random unit embeddings of a 16 x 16 grid, made by a random
    network's checkpoint."""
    from wag.nn import ModelConfig, SiameseNet, save_checkpoint

    root = tmp_path_factory.mktemp("rt")
    torch.manual_seed(0)
    ck = save_checkpoint(root / "n.pt", SiameseNet(ModelConfig(dim=16)), {"preset": "t"})
    sha = hashlib.sha256(ck.read_bytes()).hexdigest()
    e = np.random.default_rng(0).standard_normal((GRID.n_tiles, 16)).astype(np.float32)
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    model = ModelConfig(dim=16).to_dict()
    meta = database_meta(GRID, FRAME, {"name": "test"}, {"name": "n", "sha256": sha}, model, e)
    save_tile_database(root / "tiles.npz", e, meta)
    return root / "tiles.npz", ck


def _drive(tmp_path, reads, sigma=None) -> Drive:
    """``N`` frames ``PERIOD_S`` apart along a turning line in the grid's middle."""
    heading = np.radians(np.arange(N - 1) * 7.0)
    moves = np.stack([np.cos(heading), np.sin(heading)], axis=1) * [3.0, 2.0]
    return Drive(
        folder=tmp_path,
        images=[Counted(t, reads) for t in range(N)],
        lines=list(range(N)),
        odometry_xy=moves,
        stamps_s=100.0 + PERIOD_S * np.arange(N),
        odometry_sigma_m=sigma,
    )


def _localizer(tiny, seen):
    """The tiny localiser, its steps taking ``STEP_S`` of ``seen["clock"]`` and recording what
    they were given in ``seen["calls"]``."""
    from wag.localizer import Prior

    tiles, ck = tiny
    loc = Localizer.from_files(
        tiles, ck, prior=Prior.gaussian((480.0, 480.0), 30.0), overrides={"n_particles": 200}
    )
    step = loc.step

    def timed(*args, **kw):
        seen["calls"].append((kw.get("odometry"), kw.get("odometry_sigma_m")))
        out = step(*args, **kw)
        seen["clock"].advance(STEP_S)
        return out

    loc.step = timed
    return loc


def closed_form(n: int, step_s: float, period_s: float) -> list[int]:
    """The frames a localiser taking ``step_s`` a step steps, frames arriving every
    ``period_s`` (slower than them): after ``k`` steps (time ``k step_s``) the newest arrived
    is ``floor(k step_s / period_s)``, until the last."""
    frames = [0]
    k = 1
    while frames[-1] < n - 1:
        frames.append(min(n - 1, math.floor(k * step_s / period_s)))
        k += 1
    return frames


def test_a_slow_localiser_drops_the_frames_it_missed_and_keeps_the_newest(tiny, tmp_path):
    reads: list[int] = []
    clock = FakeClock()
    seen = {"calls": [], "clock": clock}
    sigma = np.linspace(0.1, 0.3, N - 1)
    drive = _drive(tmp_path, reads, sigma)
    loc = _localizer(tiny, seen)
    paths = drive_paths(tmp_path / "out", "wag", 0)
    s = run_drive(
        drive, loc, paths, progress=False, realtime_stamps=True, sleep=clock.sleep, clock=clock
    )
    want = closed_form(N, STEP_S, PERIOD_S)
    assert want[:6] == [0, 2, 5, 7, 10, 12]  # 2.5 frames a step
    table = pd.read_parquet(paths["table"])
    assert table["frame"].tolist() == want
    dropped = [0] + [b - a - 1 for a, b in zip(want, want[1:], strict=False)]
    assert table["dropped"].tolist() == dropped and s["frames_dropped"] == N - len(want)
    assert s["metrics"]["n_steps"] == len(want) and s["realtime"]["frames"] == N
    assert clock.sleeps == []  # never idle: a frame had always arrived
    # a dropped frame is never read; each stepped one once, in order (nothing queued)
    assert reads == want
    # its odometry went into the next step: the moves of the frames between, summed, exactly
    for k in range(1, len(want)):
        a, b = want[k - 1], want[k]
        odo, sig = seen["calls"][k]
        np.testing.assert_array_equal(odo, drive.odometry_xy[a:b].sum(axis=0))
        np.testing.assert_allclose(sig, np.sqrt(np.sum(sigma[a:b] ** 2)), rtol=1e-12)
        assert table["odometry_x"][k] == pytest.approx(odo[0], abs=1e-12)
    assert seen["calls"][0] == (None, None)
    assert paths["mcap"].is_file()


def test_a_fast_localiser_waits_for_each_frame_and_drops_none(tiny, tmp_path):
    reads: list[int] = []
    clock = FakeClock()
    seen = {"calls": [], "clock": clock}
    drive = _drive(tmp_path, reads).truncated(6)
    loc = _localizer(tiny, seen)
    paths = drive_paths(tmp_path / "out", "wag", 0)
    paths.pop("mcap")
    s = run_drive(
        drive,
        loc,
        paths,
        progress=False,
        realtime_m_s=2.0,
        sleep=clock.sleep,
        clock=clock,
        views=False,
    )
    table = pd.read_parquet(paths["table"])
    assert table["frame"].tolist() == list(range(6)) and s["frames_dropped"] == 0
    # frame t arrives at its distance / 2 m/s; the step before ends STEP_S after it started
    arrive = np.r_[0.0, np.cumsum(drive.step_m)] / 2.0
    assert len(clock.sleeps) == 5
    starts = [0.0]
    for t in range(1, 6):
        starts.append(max(starts[-1] + STEP_S, arrive[t]))
    np.testing.assert_allclose(clock.sleeps, np.array(starts[1:]) - np.array(starts[:-1]) - STEP_S)
    assert reads == list(range(6)) and not paths["summary"].with_suffix(".mcap").exists()


def test_the_schedule_holds_one_index_however_far_behind():
    """A localiser a hundred times slower than its images: the schedule yields only the newest
    frame each time, its state one index (no queue grows)."""
    clock = FakeClock()
    arrive = np.arange(10_000) * 0.01
    got = []
    for t, dropped in arrivals(arrive, clock, clock.sleep):
        got.append((t, dropped))
        clock.advance(1.0)
    assert [t for t, _ in got] == [0, *range(100, 10_000, 100), 9_999]
    assert sum(d for _, d in got) == 10_000 - len(got)


def test_dropped_body_frame_moves_compose_as_the_chord_of_a_circle():
    """On a circle of radius R turning ``a`` a frame (clockwise), each body-frame move is
    ``(R sin a, -R (1 - cos a), a)``; ``k`` of them compose to the chord of ``k a``."""
    r, a = 40.0, math.radians(9.0)
    row = [r * math.sin(a), -r * (1 - math.cos(a)), math.degrees(a)]
    for k in (1, 2, 5, 19):
        got = compose_body(np.tile(row, (k, 1)))
        want = [r * math.sin(k * a), -r * (1 - math.cos(k * a)), math.degrees(k * a)]
        np.testing.assert_allclose(got, want, atol=1e-9)
    drive = Drive(
        folder=None,
        images=[None] * 6,
        lines=list(range(6)),
        odometry_xy=None,
        odometry_body=np.tile(row, (5, 1)),
        odometry_sigma_m=np.full(5, 0.5),
    )
    two = drive.select([0, 3, 5])
    np.testing.assert_allclose(two.odometry_body[0], compose_body(np.tile(row, (3, 1))))
    np.testing.assert_allclose(two.odometry_sigma_m, [0.5 * math.sqrt(3), 0.5 * math.sqrt(2)])


def test_a_stopped_drive_leaves_a_valid_bag_of_its_steps(tiny, tmp_path):
    """Stopped at step 4 (a KeyboardInterrupt in the fifth), the run leaves the rosbag2 folder
    ``<system>-seed<k>.partial/`` closed and readable, with the four steps' messages, and no
    final ``.mcap``."""
    from rosbags.highlevel import AnyReader

    from wag.localizer.bag_out import partial_folder

    reads: list[int] = []
    clock = FakeClock()
    seen = {"calls": [], "clock": clock}
    loc = _localizer(tiny, seen)
    step = loc.step

    def stop_at_4(*args, **kw):
        if len(seen["calls"]) == 4:
            raise KeyboardInterrupt
        return step(*args, **kw)

    loc.step = stop_at_4
    paths = drive_paths(tmp_path / "out", "wag", 0)
    with pytest.raises(KeyboardInterrupt):
        run_drive(_drive(tmp_path, reads), loc, paths, progress=False, batch=1)
    part = partial_folder(paths["mcap"])
    assert not paths["mcap"].exists() and (part / "metadata.yaml").is_file()
    with AnyReader([part]) as r:
        counts = {t: i.msgcount for t, i in r.topics.items()}
        stamps = [t for c, t, _ in r.messages() if c.topic == "/wag/pose"]
    assert counts == {"/wag/pose": 4, "/wag/fix": 4, "/wag/diagnostics": 4}
    assert stamps == [round((100.0 + PERIOD_S * k) * 1e9) for k in range(4)]
