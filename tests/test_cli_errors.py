"""User mistakes end in one line naming the input, exit code 2 and no traceback, before any work.

Every case runs through the ``wag`` entry point (:func:`wag.cli.main` in-process; two of them also
as ``python -m wag`` in a subprocess, to see the real stderr). "Before any work" is checked too:
no case may create the data root (caches) or the runs folder.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import wag
from wag.cli import COMMANDS, build_parser, main

REPO = Path(wag.__file__).resolve().parents[1]
RUN = ["run", "singapore", "--runs-dir", "{tmp}/runs", "--quiet", "--set"]

#: (id, argv, what stderr must contain, environment); ``{tmp}`` is a fresh folder, ``{ro}`` an
#: unwritable folder (two kinds, see :func:`unwritable`), ``{junk}``/``{truncated}`` bad .rrd
#: files and ``{far}`` a route file whose line 3 has latitude 95.
CASES = [
    ("embed-unknown-world", ["embed", "nosuchworld", "baseline"], "world 'nosuchworld'", {}),
    ("embed-real-missing", ["embed", "real:nosucharea", "baseline"], "real:nosucharea", {}),
    (
        "embed-vigor-missing",
        ["embed", "vigor:{tmp}/missing:Chicago", "baseline"],
        "vigor:{tmp}/missing: no VIGOR folder",
        {},
    ),
    ("snapshot-junk", ["snapshot", "{junk}"], "{junk} is not a readable Rerun recording", {}),
    ("snapshot-truncated", ["snapshot", "{truncated}"], "{truncated} is not a readable", {}),
    ("replay-web-junk", ["replay", "{junk}", "--web"], "{junk} is not a readable", {}),
    ("runs-dir", [*RUN[:2], "--runs-dir", "{ro}/runs"], "--runs-dir {ro}/runs: cannot write", {}),
    ("wag-data", RUN[:-1], "WAG_DATA {ro}/data: cannot write", {"WAG_DATA": "{ro}/data"}),
    ("table-csv", ["table", "--runs-dir", "{tmp}", "--csv", "{ro}/t.csv"], "--csv {ro}/t.csv", {}),
    ("figures-out", ["figures", "-o", "{ro}/rep", "--quick"], "-o {ro}/rep: cannot write", {}),
    (
        "gallery-out",
        ["world", "gallery", "singapore", "-o", "{ro}/g.png"],
        "wag world gallery: -o {ro}/g.png: cannot write",
        {},
    ),
    ("set-odometry", [*RUN, "odometry_noise_frac=abc"], "odometry_noise_frac='abc': must", {}),
    ("set-ess", [*RUN, "filter.ess_threshold=abc"], "filter.ess_threshold='abc': must", {}),
    ("set-resampler", [*RUN, "filter.resampler=nosuch"], "filter.resampler='nosuch': choose", {}),
    ("set-route", [*RUN, "route=nosuch"], "route='nosuch': world singapore has the routes", {}),
    ("set-converged", [*RUN, "converged_m=abc"], "converged_m='abc': must", {}),
    (
        "set-unknown",
        [*RUN, "nosuch=1"],
        "wag run: --set nosuch=...: unknown setting 'nosuch'; valid: converged_m, embedding,",
        {},
    ),
    (
        "set-unknown-nested",
        [*RUN, "filter.nosuch=1"],
        "unknown setting 'filter.nosuch'; valid: filter.cell_m, filter.ess_threshold, "
        "filter.resampler",
        {},
    ),
    ("demo-seed", ["demo", "--seed=-1", "--runs-dir", "{tmp}/runs"], "--seed -1: a seed", {}),
    (
        "ivf-nprobe-above-nlist",  # Singapore's 256 tiles get 16 clusters
        [*RUN, "system.max_search.nprobe=17", "--system", "wag-ivf"],
        "system.max_search.nprobe=17: must be at most nlist (16 clusters for this map's 256",
        {},
    ),
    (
        "ray-workers-without-ray",
        ["embed", "singapore", "trinomial", "--workers", "2"],
        "--workers 2: a positive number, with --ray",
        {},
    ),
    ("eval-queries", ["eval-retrieval", "baseline", "--queries", "0"], "--queries 0: must", {}),
    (
        "train-init",
        ["train", "tiny", "--set", "init={tmp}/nosuch.pt"],
        "init='{tmp}/nosuch.pt': checkpoint",
        {},
    ),
    ("train-lr", ["train", "tiny", "--set", "optim.lr=abc"], "optim.lr='abc': must", {}),
    ("train-config-missing", ["train", "{tmp}/nosuch.yaml"], "{tmp}/nosuch.yaml: no such", {}),
    (
        "train-vigor-root",
        ["train", "tiny", "--data", "vigor", "--root", "{tmp}/missing"],
        "data.root='{tmp}/missing': needs a VIGOR folder",
        {},
    ),
    ("train-out", ["train", "tiny", "--out", "{ro}/run"], "--out {ro}/run: cannot write", {}),
    ("table-no-runs", ["table", "--runs-dir", "{tmp}"], "--runs-dir {tmp}: no run summaries", {}),
    (
        "table-unknown",
        ["table", "nosuch", "--runs-dir", "{tmp}"],
        "unknown experiment 'nosuch'",
        {},
    ),
    (
        "train-styles-singapore",
        ["train", "tiny", "--styles", "chicago,singapore", "--out", "{tmp}/t"],
        "singapore is the transfer test",
        {},
    ),
    ("train-styles-unknown", ["train", "tiny", "--styles", "atlantis"], "unknown style", {}),
    (
        "train-seeds-without-styles",
        ["train", "tiny", "--world-seeds", "1000-1001"],
        "--world-seeds and --val-seeds need --styles",
        {},
    ),
    (
        "train-styles-seen-seeds",
        ["train", "tiny", "--styles", "seattle", "--world-seeds", "0-3"],
        "below 1000",
        {},
    ),
    (
        "eval-styles-world",
        ["eval-styles", "baseline", "--worlds", "chicago,atlantis"],
        "--worlds chicago,atlantis: ['atlantis']",
        {},
    ),
    (
        "eval-styles-json",
        ["eval-styles", "baseline", "--json", "{ro}/s.json"],
        "--json {ro}/s.json: cannot write",
        {},
    ),
    ("eval-styles-queries", ["eval-styles", "baseline", "--queries", "0"], "--queries 0", {}),
    (
        "eval-styles-pose-pano",
        ["eval-styles", "rewag-fov90", "--camera", "pano"],
        "--camera pano: a pose-aware network takes a limited-FOV pinhole camera",
        {},
    ),
    (
        "eval-styles-camera-of-a-panorama-net",
        ["eval-styles", "baseline", "--camera", "fov90"],
        "--camera fov90: a camera is for pose-aware checkpoints",
        {},
    ),
    (
        "eval-styles-pose-and-panorama",
        ["eval-styles", "rewag-fov90", "baseline"],
        "rewag-fov90: pose-aware, the others panorama networks",
        {},
    ),
    (
        "fetch-panoramas-latitude",
        ["data", "fetch-panoramas", "singapore", "--route", "{far}", "--dry-run"],
        "{far}:3: latitude 95 is outside [-90, 90]",
        {},
    ),
]
SUBPROCESS = {"gallery-out", "fetch-panoramas-latitude"}  # the cheap ones: no torch import


def _params():
    for name, argv, expected, env in CASES:
        kinds = ["under-a-file", "read-only"] if "{ro}" in repr((argv, env)) else [None]
        for kind in kinds:
            for via in ["main", "subprocess"] if name in SUBPROCESS else ["main"]:
                ident = "-".join(x for x in (name, kind, via if via != "main" else None) if x)
                yield pytest.param(argv, expected, env, kind, via, id=ident)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> dict[str, Path]:
    """A junk ``.rrd`` and a truncated copy of a real one."""
    import rerun as rr

    folder = tmp_path_factory.mktemp("rrd")
    rec = rr.RecordingStream("wag", recording_id="cli-errors")
    rec.save(folder / "whole.rrd")
    for k in range(5):
        rec.set_time("step", sequence=k)
        rec.log("metrics/error_m", rr.Scalars(float(k)))
    rec.flush()
    rec.disconnect()
    whole = (folder / "whole.rrd").read_bytes()
    (folder / "truncated.rrd").write_bytes(whole[: len(whole) * 2 // 3])
    (folder / "junk.rrd").write_text("not a recording\n")
    return {"junk": folder / "junk.rrd", "truncated": folder / "truncated.rrd"}


def unwritable(tmp: Path, kind: str) -> Path:
    """A folder that cannot be written: one "under" a regular file (unwritable even for root), or
    a read-only folder (chmod 555; skipped where chmod does not stop writes, i.e. as root)."""
    if kind == "under-a-file":
        (tmp / "a-file").write_text("")
        return tmp / "a-file" / "sub"
    ro = tmp / "read-only"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        (ro / "probe").write_text("")
    except PermissionError:
        return ro
    (ro / "probe").unlink()
    ro.chmod(0o755)
    pytest.skip("chmod does not stop writes here (running as root); under-a-file covers it")


@pytest.mark.parametrize("argv, expected, env, kind, via", list(_params()))
def test_user_mistakes_end_in_one_line_and_exit_code_2(
    argv, expected, env, kind, via, recordings, tmp_path, monkeypatch, capsys
):
    tmp = tmp_path / "t"
    tmp.mkdir()
    (tmp / "far.csv").write_text("lat,lon\n1.29,103.78\n95,103.78\n")
    names = {"tmp": tmp, "far": tmp / "far.csv", **recordings}
    if kind is not None:
        names["ro"] = unwritable(tmp_path, kind)
    fill = {k: str(v) for k, v in names.items()}
    argv = [a.format(**fill) for a in argv]
    expected = expected.format(**fill)
    monkeypatch.setenv("WAG_DATA", str(tmp / "data"))
    for k, v in env.items():
        monkeypatch.setenv(k, v.format(**fill))
    if via == "main":
        code = main(argv)
        out, err = capsys.readouterr()
    else:
        environ = {**os.environ, "PYTHONPATH": str(REPO)}
        res = subprocess.run(
            [sys.executable, "-m", "wag", *argv], capture_output=True, text=True, env=environ
        )
        code, out, err = res.returncode, res.stdout, res.stderr
    assert code == 2, (code, out, err)
    assert "Traceback" not in err and expected in err, err
    assert len(err.strip().splitlines()) == 1 and err.startswith(f"wag {argv[0]}"), err
    assert not (tmp / "data").exists() and not (tmp / "runs").exists(), "work started"
    if kind == "read-only":
        names["ro"].chmod(0o755)


def test_a_bug_keeps_its_traceback(monkeypatch):
    """Only user mistakes become one line: a KeyError (ConfigError's base) from a bug propagates."""
    import wag.cli.experiments as experiments_cli

    def broken(args):
        raise KeyError("a bug")

    monkeypatch.setattr(experiments_cli, "cmd_table", broken)
    with pytest.raises(KeyError, match="a bug"):
        main(["table"])


def test_help_is_fast_and_every_module_registers_its_commands():
    """``wag --help`` imports no feature module (so neither torch, pandas, matplotlib nor rerun);
    the full parser imports every module, each registering exactly the commands of its row."""
    code = (
        "import sys; from wag.cli import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "heavy = ('torch', 'pandas', 'matplotlib', 'rerun', 'scipy', 'wag.nn', 'wag.world')\n"
        "print('IMPORTED', [m for m in heavy if m in sys.modules])\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert "IMPORTED []" in res.stdout, res.stdout + res.stderr
    assert all(name in res.stdout for name in COMMANDS)
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert list(sub.choices) == list(COMMANDS)
    for name, p in sub.choices.items():
        assert p.add_help and p.description, f"{name} was not registered by {COMMANDS[name][0]}"


def test_every_sub_command_help_imports_no_heavy_library():
    """``wag COMMAND --help`` imports none of torch, pandas, matplotlib or rerun (the packages
    export lazily, wag._lazy), so every help screen comes up at once."""
    code = (
        "import sys\nfrom wag.cli import COMMANDS, main\nbad = {}\n"
        "heavy = ('torch', 'pandas', 'matplotlib', 'rerun')\n"
        "for name in COMMANDS:\n"
        "    try:\n        main([name, '--help'])\n    except SystemExit:\n        pass\n"
        "    got = [m for m in heavy if m in sys.modules]\n"
        "    if got:\n        bad[name] = got\n"
        "print('HEAVY', bad)\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert "HEAVY {}" in res.stdout, res.stdout[-2000:] + res.stderr[-2000:]


def test_demo_hints_name_a_command_that_works_in_a_fresh_shell(tmp_path, monkeypatch):
    """``wag`` when it is on PATH, else the virtual environment's script, relative to here."""
    from wag.cli.experiments import wag_command

    bin_dir = tmp_path / "venv" / "bin"
    bin_dir.mkdir(parents=True)
    (bin_dir / "wag").write_text("#!/bin/sh\n")
    (bin_dir / "wag").chmod(0o755)
    monkeypatch.setattr(sys, "executable", str(bin_dir / "python"))
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("PATH", "/nonexistent")
    assert wag_command() == "venv/bin/wag"
    monkeypatch.setenv("PATH", str(bin_dir))
    assert wag_command() == "wag"
    (bin_dir / "wag").unlink()
    monkeypatch.setenv("PATH", "/nonexistent")
    assert wag_command() == "venv/bin/python -m wag"


def test_reused_runs_are_counted_from_the_outcomes():
    from types import SimpleNamespace

    from wag.cli.experiments import _made_and_reused

    def outcomes(*ran):
        return [SimpleNamespace(ran=r) for r in ran]

    assert _made_and_reused(outcomes(False, False, False)) == "all 3 runs reused"
    assert _made_and_reused(outcomes(False, True, False)) == "1 run made, 2 reused"
    assert _made_and_reused(outcomes(True, True)) == "2 runs made"
    assert _made_and_reused(outcomes(False)) == "1 run reused"


def _parsers(parser, path=()):
    """Every (command path, parser) under ``parser``: sub-commands and their actions."""
    import argparse

    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _parsers(sub, (*path, name))


QUIET = ("-q", "--quiet", "--no-progress")


def test_every_command_with_progress_takes_every_spelling_of_quiet():
    """One option, three spellings: ``-q/--quiet`` (documented) and ``--no-progress`` (its alias)
    are the same argument wherever a command takes one of them (a command keeps its ``dest``)."""
    found = {}
    for path, p in _parsers(build_parser()):
        actions = {p._option_string_actions[s] for s in QUIET if s in p._option_string_actions}
        if not actions:
            continue
        assert len(actions) == 1, f"wag {' '.join(path)}: the spellings are different options"
        action = actions.pop()
        assert set(QUIET) <= set(action.option_strings), (path, action.option_strings)
        assert action.nargs == 0 and action.const is True and action.default is False, path
        found[" ".join(path)] = action.dest
    expected = {
        **dict.fromkeys(["train", "eval-retrieval", "eval-styles", "embed"], "no_progress"),
        **dict.fromkeys(["data fetch-tiles", "data fetch-panoramas"], "no_progress"),
        **dict.fromkeys(["run", "demo", "diagnose", "offsets", "sensitivity"], "quiet"),
        **dict.fromkeys(["localize", "world export-drive"], "quiet"),
    }
    assert found == expected
    for argv, dest in (
        (["train", "tiny"], "no_progress"),
        (["run", "singapore"], "quiet"),
        (["data", "fetch-tiles", "chicago"], "no_progress"),
    ):
        parser = build_parser([argv[0]])
        assert getattr(parser.parse_args(argv), dest) is False
        for spelling in QUIET:
            assert getattr(parser.parse_args([*argv, spelling]), dest) is True, (argv, spelling)
