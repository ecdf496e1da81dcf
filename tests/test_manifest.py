"""data_manifest.yaml: strict loading, verification and the `wag data` commands."""

import hashlib
import os
from pathlib import Path

import pytest
import yaml

from wag.cli import main
from wag.data.manifest import ManifestError, load_manifest, sha256_file, verify_entry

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


def test_refresh_files_rewrites_only_that_entrys_checksums(tmp_path) -> None:
    import hashlib
    import shutil

    import yaml

    from wag.data.manifest import default_manifest_path, load_manifest
    from wag.nn.manifest_entries import refresh_files

    manifest = tmp_path / "data_manifest.yaml"
    shutil.copy(default_manifest_path(), manifest)
    (tmp_path / "docs").mkdir()
    files = []
    for name, body in (("fig_a.png", b"abc"), ("table_b.md", b"| x |\n")):
        (tmp_path / "docs" / name).write_bytes(body)
        files.append(tmp_path / "docs" / name)
    before = yaml.safe_load(manifest.read_text())
    refresh_files("reference-figures", files, manifest)
    after = yaml.safe_load(manifest.read_text())
    got = next(e for e in after["entries"] if e["id"] == "reference-figures")["files"]
    assert got == [
        {
            "path": f"docs/{p.name}",
            "sha256": hashlib.sha256(p.read_bytes()).hexdigest(),
            "size": p.stat().st_size,
        }
        for p in sorted(files)
    ]
    keep = [e for e in before["entries"] if e["id"] != "reference-figures"]
    assert [e for e in after["entries"] if e["id"] != "reference-figures"] == keep
    load_manifest(manifest)  # still a valid manifest
