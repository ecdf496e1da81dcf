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
