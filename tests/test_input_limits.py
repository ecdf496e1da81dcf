"""No input takes down the host or hangs (issue 25, section 3): bounded seed ranges, memory
checked before allocating, a Ray address that does not answer, huge but finite odometry and
priors, drives and manifests that name files outside their folders, NaN inputs, numbers read as
YAML 1.2 does, empty ``--only``, and the world of ``export-drive`` inferred from the route.

Every case runs small: a few hundred particles, a 16 x 16 grid, no network, no rendering.
"""

from __future__ import annotations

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
    from wag.experiments.presets import make_config

    over = parse_overrides(["system.measurement.sigma=1e-3"])
    assert make_config("singapore", "wag", over)["system"]["measurement"]["sigma"] == 0.001


# -- seed ranges -----------------------------------------------------------------------------


def test_a_huge_seed_range_is_refused_before_it_is_expanded(tmp_path, monkeypatch, capsys):
    """``--seeds 0-99999999999`` once grew to 23 GB; now it is one line, at once."""
    from wag.experiments.seeding import MAX_SEEDS, parse_seeds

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
    from wag.localizer.export import export_bytes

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

    from wag.distributed import check_reachable

    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        address = f"127.0.0.1:{server.getsockname()[1]}"
        t0 = time.monotonic()
        with pytest.raises(ValueError, match=f"--address {address}: .*no answer within 0.5 s"):
            check_reachable(address, timeout_s=0.5)
        assert 0.4 < time.monotonic() - t0 < 5
    check_reachable("auto", timeout_s=0.1)  # left to Ray


def test_a_ray_init_that_hangs_is_cut_at_the_timeout(monkeypatch):
    """Past the probe, ``ray.init`` itself gets the timeout: a stand-in that never returns."""
    import time

    import ray

    import wag.distributed as distributed

    def hang(**kwargs):
        while True:
            time.sleep(0.05)

    monkeypatch.setattr(ray, "init", hang)
    monkeypatch.setattr(distributed, "check_reachable", lambda *a: None)
    t0 = time.monotonic()
    with pytest.raises(ValueError, match="could not connect to Ray .no answer within 0.5 s"):
        distributed.connect("127.0.0.1:1", timeout_s=0.5)
    assert time.monotonic() - t0 < 5
