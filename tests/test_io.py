import pytest

from wag.io import atomic_path, write_json, write_text


def test_atomic_write_replaces_only_on_success(tmp_path):
    p = tmp_path / "out.txt"
    write_text(p, "good")
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            tmp.write_text("half-writ")
            raise RuntimeError("interrupted")
    assert p.read_text() == "good"
    assert [f.name for f in tmp_path.iterdir()] == ["out.txt"]  # no temporary left behind
    write_json(p, {"a": 1})
    assert p.read_text().strip() == '{\n  "a": 1\n}'


def test_atomic_write_gives_usual_permissions(tmp_path):
    import os

    p = write_text(tmp_path / "perm.txt", "x")
    umask = os.umask(0)
    os.umask(umask)
    assert p.stat().st_mode & 0o777 == 0o666 & ~umask
