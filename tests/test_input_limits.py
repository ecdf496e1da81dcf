"""No input takes down the host or hangs (issue 25, section 3): bounded seed ranges, memory
checked before allocating, a Ray address that does not answer, huge but finite odometry and
priors, drives and manifests that name files outside their folders, NaN inputs, numbers read as
YAML 1.2 does, empty ``--only``, and the world of ``export-drive`` inferred from the route.

Every case runs small: a few hundred particles, a 16 x 16 grid, no network, no rendering.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from wag.cli import main
from wag.config import load_yaml, parse_overrides


def one_line_error(capsys, code: int, *expected: str) -> str:
    """The ``wag`` command ended in exit code 2 and one line naming each of ``expected``."""
    out, err = capsys.readouterr()
    assert code == 2, (code, out, err)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    for e in expected:
        assert e in err, err
    return err


# -- numbers as YAML 1.2 reads them ------------------------------------------------------------


@pytest.mark.parametrize("text", ["1e-3", "1.0e-3", "5E+2", "-2e-3", ".5e1", "1e5", "0.1"])
def test_numbers_read_as_float_reads_them(text):
    assert parse_overrides([f"x={text}"]) == {"x": float(text)}
    assert load_yaml(f"sigma: {text}\n") == {"sigma": float(text)}


def test_strings_and_integers_stay_what_they_were():
    got = parse_overrides(["a=e5", "b=1e", "c=abc", "d=100000", "e=1_000", "f=null"])
    assert got == {"a": "e5", "b": "1e", "c": "abc", "d": 100000, "e": 1000, "f": None}


def test_a_sigma_written_1e_minus_3_is_accepted():
    from wag.system.presets import make_config

    over = parse_overrides(["system.measurement.sigma=1e-3"])
    assert make_config("singapore", "wag", over)["system"]["measurement"]["sigma"] == 0.001


# -- seed ranges -----------------------------------------------------------------------------


def test_a_huge_seed_range_is_refused_before_it_is_expanded(tmp_path, monkeypatch, capsys):
    """``--seeds 0-99999999999`` once grew to 23 GB; now it is one line, at once."""
    from wag.system.seeding import MAX_SEEDS, parse_seeds

    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    code = main(["run", "singapore", "--seeds", "0-99999999999", "--runs-dir", str(tmp_path)])
    one_line_error(capsys, code, "--seeds/--world-seeds '0-99999999999'", "10,000")
    assert len(parse_seeds(f"0-{MAX_SEEDS - 1}")) == MAX_SEEDS  # the limit itself is allowed
    with pytest.raises(ValueError, match="more than 10,000"):
        parse_seeds(f"0-4999,5000-{MAX_SEEDS}")
    code = main(["run", "singapore", "--world-seeds", "0-99999999999", "--runs-dir", str(tmp_path)])
    one_line_error(capsys, code, "--world-seeds '0-99999999999'")
    assert not (tmp_path / "data").exists()


def test_too_many_runs_in_one_command_are_refused(tmp_path, capsys):
    argv = ["run", "all", "--system", "all", "--seeds", "0-9999", "--world-seeds", "0-9999"]
    code = main([*argv, "--runs-dir", str(tmp_path / "runs")])
    one_line_error(capsys, code, "runs, more than 100,000 a command")
    assert not (tmp_path / "runs").exists()


# -- memory checked before allocating ----------------------------------------------------------


def test_the_memory_check_reads_against_a_given_machine():
    from wag.memory import host_memory_bytes, human_bytes, too_big

    assert too_big(100, memory_bytes=1000) is None
    assert too_big(8 * 2**40, memory_bytes=2**30) == (
        "needs about 8 TiB of memory; this machine has 1 GiB"
    )
    assert human_bytes(1536) == "1.5 KiB" and human_bytes(100) == "100 B"
    have = host_memory_bytes()
    assert have is None or 2**26 < have < 2**60


def test_a_particle_count_beyond_the_memory_is_one_line(tmp_path, monkeypatch, capsys):
    """``n_particles=100000000000000`` was a 728 TiB allocation traceback."""
    import numpy as np

    from wag.filter import ParticleFilter
    from wag.filter.measurement import GaussianModel
    from wag.geo import TileGrid

    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    argv = ["run", "singapore", "--runs-dir", str(tmp_path / "runs"), "--quiet"]
    code = main([*argv, "--set", "n_particles=100000000000000"])
    one_line_error(capsys, code, "n_particles=100000000000000: needs about 17.8 PiB of memory")
    assert not (tmp_path / "runs").exists() and not (tmp_path / "data").exists()
    grid, rng = TileGrid((0.0, 0.0), 60.0, 4, 4), np.random.default_rng(0)
    with pytest.raises(ValueError, match="n_particles=100000000000000: needs about"):
        ParticleFilter(grid, GaussianModel(0.1), n_particles=10**14, rng=rng)
    assert ParticleFilter(grid, GaussianModel(0.1), n_particles=1000, rng=rng).n == 1000


def test_an_export_size_beyond_the_memory_is_one_line(tmp_path, monkeypatch, capsys):
    """``export-drive --size 100000x100000`` was a 74.5 GiB allocation traceback."""
    from wag.experiments.drives import export_bytes

    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    argv = ["world", "export-drive", "singapore", str(tmp_path / "drive"), "--world", "singapore"]
    code = main([*argv, "--size", "100000x100000", "-q"])
    one_line_error(capsys, code, "--size 100000x100000 for 101 panoramas needs about")
    assert not (tmp_path / "drive").exists()
    assert export_bytes(101, (64, 256)) == 64 * 256 * (320 + 3 * 126)  # a few MiB: allowed


# -- a Ray address that does not answer --------------------------------------------------------


def _unused_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_ray_address_where_nothing_listens_is_one_line_at_once(tmp_path, capsys):
    """``--ray --address 127.0.0.1:1`` was still retrying after 300 s, without a word."""
    import time

    port = _unused_port()
    argv = ["run", "singapore", "--runs-dir", str(tmp_path / "runs"), "--quiet", "--ray"]
    t0 = time.monotonic()
    code = main([*argv, "--address", f"127.0.0.1:{port}", "--ray-timeout", "2"])
    one_line_error(capsys, code, f"--address 127.0.0.1:{port}: no Ray cluster answers there")
    assert time.monotonic() - t0 < 60  # importing Ray takes seconds; Ray's retries took 600
    code = main([*argv, "--address", f"127.0.0.1:{port}", "--ray-timeout", "0"])
    one_line_error(capsys, code, "--ray-timeout 0: give a number of seconds > 0")
    assert not (tmp_path / "runs").exists()


def test_an_address_that_accepts_but_never_answers_times_out(capsys):
    """A listening socket that says nothing (not a Ray cluster): refused after the timeout."""
    import socket
    import time

    from wag.distributed.cluster import check_reachable

    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        address = f"127.0.0.1:{server.getsockname()[1]}"
        t0 = time.monotonic()
        with pytest.raises(ValueError, match=f"--address {address}: .*no answer within 0.5 s"):
            check_reachable(address, timeout_s=0.5)
        assert 0.4 < time.monotonic() - t0 < 5
    check_reachable("auto", timeout_s=0.1)  # left to Ray


@pytest.mark.parametrize("sigint", ["python", "ignored"])
def test_a_ray_init_that_hangs_is_cut_at_the_timeout(monkeypatch, sigint):
    """Past the probe, ``ray.init`` itself gets the timeout: a stand-in that never returns. Also
    where SIGINT is ignored (a background job of a shell without job control, ``nohup``), whose
    simulated interrupt would otherwise do nothing; the ignore is put back afterwards."""
    import signal
    import time

    import ray

    import wag.distributed.cluster as distributed

    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if sigint == "ignored" else None

    def hang(**kwargs):
        while True:
            time.sleep(0.05)

    monkeypatch.setattr(ray, "init", hang)
    monkeypatch.setattr(distributed, "check_reachable", lambda *a: None)
    t0 = time.monotonic()
    try:
        with pytest.raises(ValueError, match="could not connect to Ray .no answer within 0.5 s"):
            distributed.connect("127.0.0.1:1", timeout_s=0.5)
        assert time.monotonic() - t0 < 5
        if sigint == "ignored":
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        if old is not None:
            signal.signal(signal.SIGINT, old)


# -- recorded drives: odometry, priors, files outside the folder, NaN --------------------------


def _drive(folder, rows, header="image,dx_m,dy_m", meta=None):
    """A drive of tiny PNGs: ``rows`` are the cells after the image name."""
    import json

    import numpy as np
    from PIL import Image

    folder.mkdir(parents=True, exist_ok=True)
    lines = [header]
    for t, cells in enumerate(rows):
        Image.fromarray(np.zeros((8, 16, 3), np.uint8)).save(folder / f"{t:03d}.png")
        lines.append(",".join([f"{t:03d}.png", *cells]))
    (folder / "drive.csv").write_text("\n".join(lines) + "\n")
    if meta is not None:
        (folder / "drive.json").write_text(json.dumps({"format": "wag-drive", **meta}))
    return folder


def _database(path, e=None):
    """A tile database file of random unit embeddings on a 16 x 16 grid of 60 m tiles."""
    import numpy as np

    from wag.geo import LocalFrame, TileGrid
    from wag.nn import ModelConfig
    from wag.tiles.database import database_meta, save_tile_database

    grid = TileGrid((0.0, 0.0), 60.0, 16, 16)
    if e is None:
        e = np.random.default_rng(0).standard_normal((grid.n_tiles, 16)).astype(np.float32)
        e /= np.linalg.norm(e, axis=1, keepdims=True)
    meta = database_meta(
        grid,
        LocalFrame(1.3, 103.8),
        {"name": "test"},
        {"name": "x", "sha256": "0" * 64},
        ModelConfig(dim=16).to_dict(),
        e,
    )
    return save_tile_database(path, e, meta)


@pytest.mark.parametrize(
    "header, rows, expected",
    [
        ("image,dx_m,dy_m", [["", ""], ["1e300", "0"]], "moves 1e+300 m in one step"),
        ("image,dx_m,dy_m", [["", ""], ["10", "0"], ["1e7", "0"]], "drive.csv:4: the odometry"),
        ("image,x_m,y_m", [["-1e308", "0"], ["1e308", "0"]], "moves inf m in one step"),
    ],
)
def test_huge_odometry_in_a_drive_is_refused(header, rows, expected, tmp_path, capsys):
    """``dx_m=1e300`` gave all-NaN estimates, ``dx_m=1e7`` a latitude of 9044.9."""
    from wag.localizer import read_drive

    folder = _drive(tmp_path / "d", rows, header)
    code = main(["localize", str(folder), "--tiles", str(tmp_path / "t.npz")])
    one_line_error(capsys, code, expected, "more than --max-step-m 1000")
    if "inf m" in expected:  # an infinite step is refused under any bound
        with pytest.raises(ValueError, match="moves inf m"):
            read_drive(folder, max_step_m=1e308)
    else:  # the bound is what refuses it
        assert len(read_drive(folder, max_step_m=1e301)) == len(rows)
    code = main(["localize", str(folder), "--tiles", "t.npz", "--max-step-m", "0"])
    one_line_error(capsys, code, "--max-step-m 0: give a number of metres > 0")


def test_a_drive_with_steps_under_the_bound_reads(tmp_path):
    from wag.localizer import read_drive

    folder = _drive(tmp_path / "d", [["", ""], ["999", "0"], ["0", "-999"]])
    assert read_drive(folder).odometry_xy.tolist() == [[999.0, 0.0], [0.0, -999.0]]
    with pytest.raises(ValueError, match="more than --max-step-m 500"):
        read_drive(folder, max_step_m=500.0)


def _localizer(prior=None, **kw):
    import numpy as np

    from wag.experiments import make_config
    from wag.filter.measurement import GaussianModel
    from wag.localizer import Localizer
    from wag.tiles.database import load_tile_database

    conf = make_config("chicago-c1", "wag", {"n_particles": 200})
    db = load_tile_database(kw.pop("tiles"))
    rng = np.random.default_rng(0)
    return Localizer(db, None, conf, GaussianModel(0.1), rng, prior, **kw), db


def test_huge_odometry_in_a_step_is_refused(tmp_path):
    """``Localizer.step(odometry_xy=(1e39, 0))`` gave an all-NaN estimate."""
    import numpy as np

    loc, db = _localizer(tiles=_database(tmp_path / "t.npz"))
    q = db.embeddings[0]
    loc.step(embedding=q)
    for odo in [(1e39, 0.0), (1e7, 0.0), (800.0, 800.0)]:
        with pytest.raises(ValueError, match=r"more than max_step_m=1000"):
            loc.step(embedding=q, odometry_xy=odo)
    est = loc.step(embedding=q, odometry_xy=(900.0, 0.0))
    assert np.all(np.isfinite(est.xy)) and abs(est.latlon[0]) < 90
    loc2, _ = _localizer(tiles=tmp_path / "t.npz", max_step_m=5e3)
    loc2.step(embedding=q)
    assert np.all(np.isfinite(loc2.step(embedding=q, odometry_xy=(4e3, 0.0)).xy))


@pytest.mark.parametrize(
    "spec, expected",
    [
        ("exact:1e9,1e9", "the start (1e+09, 1e+09) m lies 1.41e+09 m outside the map"),
        ("exact:-1400,480", "lies 1.4e+03 m outside the map (x 0 to 960 m, y 0 to 960 m"),
        ("gaussian:1e9,0,100", "more than the 1.66e+03 m allowed (a map diagonal + 3 sigma)"),
        ("gaussian:480,480,1e38", "wider than 10 maps"),
        ("exact-latlon:80,103.8", "outside the map"),
    ],
)
def test_a_prior_off_the_map_is_refused(spec, expected, tmp_path, capsys):
    """``--prior exact:1e9,1e9`` gave a latitude of 9044.9."""
    from wag.localizer import Prior

    tiles = _database(tmp_path / "t.npz")
    folder = _drive(tmp_path / "d", [["", ""], ["10", "0"]])
    code = main(["localize", str(folder), "--tiles", str(tiles), "--prior", spec])
    one_line_error(capsys, code, f"prior {Prior.parse(spec).spec()}: ", expected)
    assert not (tmp_path / "runs").exists() and not (folder.parent / "runs").exists()
    with pytest.raises(ValueError, match="outside the map|wider than"):
        _localizer(Prior.parse(spec), tiles=tiles)


def test_priors_on_and_near_the_map_are_taken(tmp_path):
    from wag.localizer import Prior

    tiles = _database(tmp_path / "t.npz")
    for spec in ["exact:0,0", "exact:960,480", "exact:-1300,480", "gaussian:-1600,480,100"]:
        loc, _ = _localizer(Prior.parse(spec), tiles=tiles)
        assert loc.prior.spec() == Prior.parse(spec).spec()


@pytest.mark.parametrize("name", ["../x.png", "/etc/passwd", "sub/../../x.png"])
def test_a_drive_cannot_name_images_outside_its_folder(name, tmp_path, capsys):
    import numpy as np
    from PIL import Image

    Image.fromarray(np.zeros((8, 16, 3), np.uint8)).save(tmp_path / "x.png")
    folder = _drive(tmp_path / "d", [["", ""], ["10", "0"]])
    text = (folder / "drive.csv").read_text().replace("001.png", name)
    (folder / "drive.csv").write_text(text)
    (folder / "001.png").unlink()
    code = main(["localize", str(folder), "--tiles", str(tmp_path / "t.npz")])
    one_line_error(capsys, code, f"drive.csv:3: image {name}: must be a file of the drive's")


@pytest.mark.parametrize(
    "meta, expected",
    [
        ({"experiment": "../../etc"}, "experiment '../../etc' is not one of wag's experiments"),
        ({"seed": "abc"}, "seed 'abc' must be a whole number >= 0"),
        ({"prior": {"kind": "exact", "xy": [float("nan"), 0.0]}}, "prior {'kind': 'exact'"),
        ({"prior": {"kind": "gaussian", "mean_xy": [1.0, 2.0]}}, "no 'sigma_m'"),
        ({"prior": "uniform"}, "prior 'uniform'"),
        ({"format_version": "x"}, "format_version 'x' is not a whole number"),
    ],
)
def test_a_bad_drive_json_is_one_line(meta, expected, tmp_path, capsys):
    """A NaN prior in drive.json was a traceback; an experiment named ``../../etc`` was read."""
    folder = _drive(tmp_path / "d", [["", ""], ["10", "0"]], meta=meta)
    code = main(["localize", str(folder), "--tiles", str(tmp_path / "t.npz")])
    one_line_error(capsys, code, "drive.json: ", expected)


def test_a_nan_tile_database_whose_checksum_matches_is_one_line(tmp_path, capsys):
    import numpy as np

    e = np.full((256, 16), 0.25, np.float32)
    e[[3, 7]] = np.nan
    tiles = _database(tmp_path / "nan.npz", e)  # its recorded sha256 is of the NaN bytes
    folder = _drive(tmp_path / "d", [["", ""], ["10", "0"]])
    code = main(["localize", str(folder), "--tiles", str(tiles)])
    one_line_error(capsys, code, "2 of its 256 embeddings hold NaN or infinite values (tiles 3, 7)")


def test_a_thread_count_below_one_is_refused(tmp_path):
    from wag.localizer import Localizer

    for bad in [0, -2, 1.5]:
        with pytest.raises(ValueError, match=f"threads={bad!r}: must be a whole number >= 1"):
            Localizer.from_files(tmp_path / "t.npz", "trinomial", threads=bad)


# -- an untrusted --manifest -------------------------------------------------------------------


def _manifest(tmp_path, files) -> str:
    import yaml

    entry = {
        "id": "x",
        "kind": "reference",
        "description": "d",
        "source": "s",
        "license": "l",
        "layout": "l",
        "root": "repo",
        "required": True,
        "command": "c",
        "used_by": [],
        "files": files,
    }
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump({"version": 1, "entries": [entry]}))
    return str(path)


@pytest.mark.parametrize(
    "spec, expected",
    [
        ("tempfile:mkdtemp", "field 'digest' is 'tempfile:mkdtemp'; a digest names a public"),
        ("os:getcwd", "field 'digest' is 'os:getcwd'"),
        ("wag.cli:main", "not a digest function of wag (defined in wag, no arguments"),
        ("wag.io:_tmp", "field 'digest' is 'wag.io:_tmp'"),
        ("wag.nosuch:f", "no such function in wag"),
        ("wag.errors:os", "not a digest function of wag"),
    ],
)
def test_a_manifest_digest_names_only_wag_digest_functions(spec, expected, tmp_path, capsys):
    """``digest: tempfile:mkdtemp`` made a folder; any function could be called."""
    import tempfile

    before = set(Path(tempfile.gettempdir()).iterdir())
    files = [{"digest": spec, "sha256": None, "size": None}]
    code = main(["data", "--manifest", _manifest(tmp_path, files), "verify"])
    one_line_error(capsys, code, expected)
    made = set(Path(tempfile.gettempdir()).iterdir()) - before
    assert not [p for p in made if p.name.startswith("tmp") and p.is_dir() and not any(p.iterdir())]


@pytest.mark.parametrize("path", ["../../../../etc/shadow", "/etc/shadow", "a/../../b", "~/x"])
def test_a_manifest_path_stays_inside_its_root(path, tmp_path, capsys):
    files = [{"path": path, "sha256": None, "size": None}]
    code = main(["data", "--manifest", _manifest(tmp_path, files), "verify"])
    one_line_error(capsys, code, f"field 'path' is {path!r}; a path is relative to the entry's")


def test_the_shipped_digests_still_verify_their_shape(tmp_path):
    from wag.data.manifest import load_manifest

    digests = [f.digest for e in load_manifest().entries for f in e.files if f.digest]
    assert digests and all(d.startswith("wag.world.digest:") for d in digests)
    files = [{"path": "sub/ok.txt", "sha256": None, "size": None}]
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "ok.txt").write_text("x")
    from wag.data.manifest import verify_entry

    man = load_manifest(_manifest(tmp_path, files))
    assert verify_entry(man.entries[0], man)[0].status == "present"


# -- figures --only, export-drive's world -------------------------------------------------------


@pytest.mark.parametrize("only", [",", "", " , "])
def test_figures_only_naming_no_group_is_one_line(only, tmp_path, capsys):
    """``wag figures --only ,`` did nothing and exited 0."""
    code = main(["figures", "--only", only, "-o", str(tmp_path / "out"), "--quick"])
    one_line_error(capsys, code, f"--only {only!r} names no group; give one or more of loss,")
    assert not (tmp_path / "out").exists()


def test_export_drive_lists_each_route_once(tmp_path, capsys):
    folder = str(tmp_path / "d")
    code = main(["world", "export-drive", "nosuch", folder])
    err = one_line_error(capsys, code, "route 'nosuch': no experiment drives it; choose one of")
    assert err.count("C-1 (--world chicago)") == 1 and "singapore (--world singapore)" in err
    code = main(["world", "export-drive", "singapore", folder, "--world", "chicago"])
    err = one_line_error(capsys, code, "route 'singapore' of world 'chicago'")
    assert err.count("C-2 (--world chicago)") == 1
    assert not (tmp_path / "d").exists()


def test_export_drive_infers_the_world_from_the_route(tmp_path, monkeypatch, capsys):
    """``wag world export-drive singapore DIR`` assumed the world was chicago."""
    import json

    from wag.experiments.drives import world_of

    assert world_of("singapore") == "singapore" and world_of("C-3") == "chicago"
    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    folder = tmp_path / "d"
    argv = ["world", "export-drive", "singapore", str(folder), "--steps", "2", "--size", "8x16"]
    assert main([*argv, "-q"]) == 0, capsys.readouterr().err
    meta = json.loads((folder / "drive.json").read_text())
    assert meta["world"]["preset"] == "singapore" and meta["experiment"] == "singapore"
    assert "wag embed singapore" in capsys.readouterr().out
