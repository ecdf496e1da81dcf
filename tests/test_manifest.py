"""data_manifest.yaml and its lock: strict loading, verification and the `wag data` commands."""

import hashlib
import os
import re
import shutil
from pathlib import Path

import pytest
import yaml

from wag.cli import main
from wag.data.manifest import (
    ManifestError,
    default_manifest_path,
    load_manifest,
    parse_worlds,
    sha256_file,
    verify_entry,
)

PAYLOAD = b"tile bytes\n" * 100


def _entry(path: str, sha: str, size: int, **kw) -> dict:
    e = {
        "id": "ckpt-test",
        "kind": "checkpoint",
        "description": "a test checkpoint",
        "source": "made by the test",
        "license": "MIT",
        "layout": "one file",
        "root": "data",
        "required": True,
        "command": "make test-artefact",
        "used_by": ["tests"],
        "files": [{"path": path, "sha256": sha, "size": size}],
    }
    e.update(kw)
    return e


@pytest.fixture
def tree(tmp_path, monkeypatch):
    data = tmp_path / "data"
    (data / "ckpt").mkdir(parents=True)
    f = data / "ckpt" / "model.pt"
    f.write_bytes(PAYLOAD)
    monkeypatch.setenv("WAG_DATA", str(data))
    sha = hashlib.sha256(PAYLOAD).hexdigest()

    def write(entries, version=1) -> Path:
        m = tmp_path / "data_manifest.yaml"
        m.write_text(yaml.safe_dump({"version": version, "entries": entries}))
        return m

    return {"file": f, "sha": sha, "write": write}


def test_valid_manifest_loads_and_verifies(tree, capsys):
    m = tree["write"]([_entry("ckpt/model.pt", tree["sha"], len(PAYLOAD))])
    man = load_manifest(m)
    assert man.entry("ckpt-test").files[0].size == len(PAYLOAD)
    assert [s.status for s in verify_entry(man.entries[0], man)] == ["ok"]
    assert main(["data", "--manifest", str(m), "verify"]) == 0
    assert main(["data", "--manifest", str(m), "list"]) == 0
    assert "ckpt-test" in capsys.readouterr().out


def test_unknown_key_names_entry_and_field(tree):
    m = tree["write"]([_entry("ckpt/model.pt", tree["sha"], 1, colour="red")])
    with pytest.raises(ManifestError, match=r"entry 'ckpt-test': unknown field 'colour'"):
        load_manifest(m)
    assert main(["data", "--manifest", str(m), "verify"]) == 2


def test_missing_field_names_entry_and_field(tree):
    e = _entry("ckpt/model.pt", tree["sha"], 1)
    del e["license"]
    with pytest.raises(ManifestError, match=r"entry 'ckpt-test': missing field 'license'"):
        load_manifest(tree["write"]([e]))
    e = _entry("ckpt/model.pt", tree["sha"], 1)
    del e["files"][0]["sha256"]
    with pytest.raises(
        ManifestError, match=r"entry 'ckpt-test', files\[0\]: missing field 'sha256'"
    ):
        load_manifest(tree["write"]([e]))
    with pytest.raises(ManifestError, match="kind"):
        load_manifest(tree["write"]([_entry("ckpt/model.pt", tree["sha"], 1, kind="movie")]))
    with pytest.raises(ManifestError, match="version"):
        load_manifest(tree["write"]([], version=7))


def test_missing_file_prints_file_and_command(tree, capsys):
    m = tree["write"]([_entry("ckpt/absent.pt", tree["sha"], len(PAYLOAD))])
    assert main(["data", "--manifest", str(m), "verify", "ckpt-test"]) == 1
    out = capsys.readouterr().out
    assert "MISSING" in out and "ckpt/absent.pt" in out and "make test-artefact" in out


def test_wrong_checksum_prints_expected_and_actual_and_never_modifies(tree, capsys):
    wrong = "0" * 64
    m = tree["write"]([_entry("ckpt/model.pt", wrong, len(PAYLOAD))])
    before = (tree["file"].stat().st_mtime_ns, sha256_file(tree["file"]))
    listing = sorted(os.listdir(tree["file"].parent))
    assert main(["data", "--manifest", str(m), "verify"]) == 1
    out = capsys.readouterr().out
    assert "CORRUPT" in out and wrong in out and tree["sha"] in out and "make test-artefact" in out
    assert (tree["file"].stat().st_mtime_ns, sha256_file(tree["file"])) == before
    assert sorted(os.listdir(tree["file"].parent)) == listing


def test_wrong_size_is_reported(tree, capsys):
    m = tree["write"]([_entry("ckpt/model.pt", tree["sha"], 3)])
    assert main(["data", "--manifest", str(m), "verify"]) == 1
    assert "expected size 3" in capsys.readouterr().out


def test_optional_absent_entry_does_not_fail_full_verify(tree, capsys):
    e = _entry("real/vigor/splits.txt", None, None, id="vigor", kind="real", required=False)
    m = tree["write"]([e])
    assert main(["data", "--manifest", str(m), "verify"]) == 0
    assert "absent" in capsys.readouterr().out
    assert (
        main(["data", "--manifest", str(m), "verify", "vigor"]) == 1
    )  # asked for by id: it must be there


def test_digest_entry(tree, monkeypatch):
    import sys
    import types

    made = {"bytes": b"rendered sample"}

    def sample() -> bytes:
        return made["bytes"]

    mod = types.ModuleType("wag.test_digest_mod")  # a digest names a function of wag
    sample.__module__, mod.sample = mod.__name__, sample
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    sha = hashlib.sha256(b"rendered sample").hexdigest()
    e = _entry("x", sha, 15, kind="synthetic")
    e["files"] = [{"digest": "wag.test_digest_mod:sample", "sha256": sha, "size": 15}]
    man = load_manifest(tree["write"]([e]))
    assert verify_entry(man.entries[0], man)[0].status == "ok"
    made["bytes"] = b"changed generator"
    assert verify_entry(man.entries[0], man)[0].status == "corrupt"


def test_repository_manifest_is_valid():
    load_manifest()  # the shipped data_manifest.yaml parses strictly


def test_cli_version_and_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert "wag 0.1.0" in capsys.readouterr().out
    assert main([]) == 0


def _repo_copy(tmp_path: Path) -> Path:
    """The repository's index and lock in ``tmp_path`` (the lock as ``lock.yaml``), with the
    repository's docs/ and wag/ reached through links: verification reads the real files."""
    root = default_manifest_path().parent
    index = tmp_path / "data_manifest.yaml"
    text = default_manifest_path().read_text()
    index.write_text(text.replace("\nlock: wag/data/manifest.lock.yaml\n", "\nlock: lock.yaml\n"))
    shutil.copy(load_manifest().lock, tmp_path / "lock.yaml")
    for folder in ("docs", "wag"):
        (tmp_path / folder).symlink_to(root / folder)
    return index


def test_refresh_files_rewrites_only_that_entrys_checksums(tmp_path) -> None:
    from wag.nn.manifest_entries import refresh_files

    index = tmp_path / "data_manifest.yaml"
    index.write_text(default_manifest_path().read_text())
    lock = tmp_path / "wag" / "data" / "manifest.lock.yaml"
    lock.parent.mkdir(parents=True)
    shutil.copy(load_manifest().lock, lock)
    (tmp_path / "docs").mkdir()
    files = []
    for name, body in (("fig_a.png", b"abc"), ("table_b.md", b"| x |\n")):
        (tmp_path / "docs" / name).write_bytes(body)
        files.append(tmp_path / "docs" / name)
    index_before, before = index.read_bytes(), yaml.safe_load(lock.read_text())["entries"]
    assert refresh_files("reference-figures", files, index) == lock
    after = yaml.safe_load(lock.read_text())["entries"]
    assert after["reference-figures"]["files"] == [
        {
            "path": f"docs/{p.name}",
            "sha256": hashlib.sha256(p.read_bytes()).hexdigest(),
            "size": p.stat().st_size,
        }
        for p in sorted(files)
    ]
    assert list(after) == list(before)  # the same entries, in the index's order
    assert {k: v for k, v in after.items() if k != "reference-figures"} == {
        k: v for k, v in before.items() if k != "reference-figures"
    }
    assert index.read_bytes() == index_before  # the hand-written index is never rewritten
    assert load_manifest(index).entry("reference-figures").files[0].path == "docs/fig_a.png"


# -- the index and its lock --------------------------------------------------------------------


def test_the_index_is_short_and_readable():
    lines = default_manifest_path().read_text().splitlines()
    assert len(lines) < 600
    assert max(len(line) for line in lines) <= 100
    text = "\n".join(lines)
    assert not re.search(r"-\s*\{?\s*preset:", text)  # no lists of worlds: seed ranges
    assert text.count("worlds:") >= 9
    assert not re.search(r"\bissue \d+", text)


def test_the_lock_is_marked_generated_and_matches_the_index():
    man = load_manifest()
    assert man.lock == default_manifest_path().parent / "wag" / "data" / "manifest.lock.yaml"
    text = man.lock.read_text()
    first = text.splitlines()[0]
    assert first.startswith("# GENERATED by ") and "do not edit" in first and "remake with" in first
    locked = yaml.safe_load(text)["entries"]
    index = yaml.safe_load(default_manifest_path().read_text())["entries"]
    checkpoints = {e["id"] for e in index if e["kind"] == "checkpoint"}
    assert checkpoints <= set(locked)  # every checkpoint's checksum and metadata are locked
    assert set(locked) <= {e["id"] for e in index}  # and the lock holds nothing else
    assert [i for i in (e["id"] for e in index) if i in locked] == list(locked)  # in order
    for e in index:  # an entry's files are in one of the two, generated ones in the lock
        in_lock = "files" in locked.get(e["id"], {})
        assert in_lock != ("files" in e), e["id"]
        if not in_lock:
            assert all(f["sha256"] is None for f in e["files"]), e["id"]
    shipped = sorted((man.path.parent / "wag" / "checkpoints").glob("*.pt"))
    recorded = {f.path for e in man.entries if e.kind == "checkpoint" for f in e.files}
    assert {str(p.relative_to(man.path.parent)) for p in shipped} <= recorded


def test_the_index_worlds_are_the_checkpoints_recorded_worlds():
    """The index says "chicago 1000-1031"; the lock lists the worlds one by one, as the
    checkpoint records them: the two must name the same worlds."""
    man = load_manifest()
    networks = [e for e in man.entries if e.kind == "checkpoint" and e.id.startswith("ckpt-")]
    with_worlds = [e for e in networks if "train_worlds" in e.extra]
    assert len(with_worlds) >= 9
    for e in networks:
        for key, recorded in (("train", "train_worlds"), ("validation", "val_worlds")):
            got = {(w["preset"], w["seed"]) for w in e.extra.get(recorded) or []}
            said = set(parse_worlds(e.worlds[key])) if key in e.worlds else set()
            assert said == got, (e.id, key)
    assert len(man.entry("ckpt-baseline").extra["train_worlds"]) == 32


@pytest.mark.parametrize(
    "text, expected",
    [
        ("chicago 1900", [("chicago", 1900)]),
        ("chicago 1900-1901", [("chicago", 1900), ("chicago", 1901)]),
        (
            "manhattan, seattle 3,5-6",
            [("manhattan", k) for k in (3, 5, 6)]
            + [("seattle", 3), ("seattle", 5), ("seattle", 6)],
        ),
    ],
)
def test_parse_worlds(text, expected):
    from wag.data.lock import worlds_text

    assert parse_worlds(text) == expected
    assert parse_worlds(worlds_text([{"preset": p, "seed": k} for p, k in expected])) == expected
    with pytest.raises(ValueError, match="STYLE"):
        parse_worlds("1000-1031")
    with pytest.raises(ValueError, match="bad seed range"):
        parse_worlds("chicago 1031-1000")


def test_verify_detects_a_changed_checksum_in_the_lock(tmp_path, capsys):
    index = _repo_copy(tmp_path)
    assert main(["data", "--manifest", str(index), "verify", "reference-galleries"]) == 0
    lock = tmp_path / "lock.yaml"
    good = load_manifest(index).entry("reference-galleries").files[1].sha256
    lock.write_text(lock.read_text().replace(good, "f" * 64))
    capsys.readouterr()
    assert main(["data", "--manifest", str(index), "verify", "reference-galleries"]) == 1
    out = capsys.readouterr().out
    assert "CORRUPT  reference-galleries: docs/gallery_singapore.png" in out
    assert "expected sha256 " + "f" * 64 in out and "actual   sha256 " + good in out
    assert "make or fetch reference-galleries with: make galleries" in out


def test_lock_errors_name_the_file_and_the_entry(tmp_path):
    index = _repo_copy(tmp_path)
    lock = tmp_path / "lock.yaml"
    text = lock.read_text()
    lock.write_text(text.replace("  reference-figures:\n", "  no-such-entry:\n"))
    with pytest.raises(
        ManifestError, match=r"lock.yaml: entry 'no-such-entry' is not in the index"
    ):
        load_manifest(index)
    lock.write_text(text.replace("    files:\n", "    filez:\n", 1))
    with pytest.raises(ManifestError, match=r"lock.yaml: entry 'world-chicago': unknown field"):
        load_manifest(index)
    lock.unlink()
    with pytest.raises(ManifestError, match=r"lock .*lock.yaml \(named by .*\) does not exist"):
        load_manifest(index)
    assert main(["data", "--manifest", str(index), "verify"]) == 2


def test_files_in_both_or_neither_are_errors(tree):
    e = _entry("ckpt/model.pt", tree["sha"], len(PAYLOAD))
    m = tree["write"]([e])
    raw = yaml.safe_load(m.read_text())
    raw["lock"] = "lock.yaml"
    m.write_text(yaml.safe_dump(raw))
    lock = m.parent / "lock.yaml"
    lock.write_text(yaml.safe_dump({"version": 1, "entries": {"ckpt-test": {"files": e["files"]}}}))
    with pytest.raises(ManifestError, match="'files' is in the index and in the lock"):
        load_manifest(m)
    del raw["entries"][0]["files"]
    m.write_text(yaml.safe_dump(raw))
    assert load_manifest(m).entry("ckpt-test").files[0].path == "ckpt/model.pt"
    lock.write_text(yaml.safe_dump({"version": 1, "entries": {}}))
    with pytest.raises(ManifestError, match="'files' must be a non-empty list"):
        load_manifest(m)


def test_wag_data_lock_records_the_files_as_they_are(tree, capsys):
    e = _entry("ckpt/model.pt", tree["sha"], len(PAYLOAD))
    m = tree["write"]([{k: v for k, v in e.items() if k != "files"}])
    raw = yaml.safe_load(m.read_text())
    m.write_text(yaml.safe_dump({**raw, "lock": "lock.yaml"}))
    stale = {"path": "ckpt/model.pt", "sha256": "0" * 64, "size": 1}
    lock = m.parent / "lock.yaml"
    lock.write_text(
        yaml.safe_dump({"version": 1, "entries": {"ckpt-test": {"files": [stale], "extra": {}}}})
    )
    assert main(["data", "--manifest", str(m), "verify"]) == 1
    assert main(["data", "--manifest", str(m), "lock", "ckpt-test"]) == 0
    assert lock.read_text().startswith("# GENERATED by ")
    assert main(["data", "--manifest", str(m), "verify"]) == 0
    assert "locked   ckpt-test: 1 file(s)" in capsys.readouterr().out
    assert load_manifest(m).entry("ckpt-test").files[0].sha256 == tree["sha"]
    tree["file"].unlink()
    assert main(["data", "--manifest", str(m), "lock", "ckpt-test"]) == 2  # nothing to record


def _verify_lines(index: list[dict], locked: dict) -> list[str]:
    """What `wag data verify` prints when every required file is there and nothing else is:
    built from the YAML alone, not through wag.data.manifest."""
    out = []
    for e in index:
        files = e.get("files") or locked[e["id"]]["files"]
        if not e["required"]:
            if "files" in e:  # real data a user supplies: absent here
                out.append(
                    f"absent   {e['id']}: optional, not on disk (fetch with: {e['command']})"
                )
                continue
        for f in files:
            out.append(f"ok       {e['id']}: {f.get('path') or 'digest ' + f['digest']}")
    return out + ["all verified"]


@pytest.mark.slow  # renders the worlds' digests and hashes every shipped file
def test_wag_data_verify_output_on_the_repository(tmp_path, monkeypatch, capsys):
    """Every file of the index and the lock is checked, in the index's order, with the messages
    of a one-file manifest (the caches aside: an empty data root has none)."""
    monkeypatch.setenv("WAG_DATA", str(tmp_path / "empty"))
    index = yaml.safe_load(default_manifest_path().read_text())["entries"]
    locked = yaml.safe_load(load_manifest().lock.read_text())["entries"]
    assert main(["data", "verify"]) == 0
    assert capsys.readouterr().out.splitlines() == _verify_lines(index, locked)


def test_the_checkpoint_writer_names_index_worlds_that_disagree(tmp_path):
    from wag.nn.manifest_entries import worlds_mismatch

    index = _repo_copy(tmp_path)
    man = load_manifest(index)
    extra = man.entry("ckpt-cross-baseline").extra
    assert worlds_mismatch(man, "ckpt-cross-baseline", extra) == []
    index.write_text(index.read_text().replace("seattle 1000-1007", "seattle 1000-1009", 1))
    lines = worlds_mismatch(load_manifest(index), "ckpt-cross-baseline", extra)
    assert lines == [
        "ckpt-cross-baseline: data_manifest.yaml says worlds.train: 'manhattan, seattle "
        "1000-1009', the checkpoint records 'manhattan, seattle 1000-1007'; update the index"
    ]
