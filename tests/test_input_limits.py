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
