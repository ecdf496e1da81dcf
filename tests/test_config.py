import pytest

from wag.config import ConfigError, merge, parse_overrides, resolve

DEFAULTS = {"n": 1, "model": {"dim": 8, "heads": 4}, "name": None}


def test_merge_is_deep_and_copies():
    out = merge(DEFAULTS, {"model": {"dim": 16}})
    assert out == {"n": 1, "model": {"dim": 16, "heads": 4}, "name": None}
    out["model"]["heads"] = 99
    assert DEFAULTS["model"]["heads"] == 4


def test_unknown_key_lists_valid_keys():
    with pytest.raises(
        ConfigError, match=r"^config: unknown setting 'model.dims'; valid: model.dim, model.heads$"
    ):
        merge(DEFAULTS, {"model": {"dims": 16}})
    with pytest.raises(
        ConfigError, match=r"^--set nosuch=\.\.\.: unknown setting 'nosuch'; valid: model, n, name$"
    ):
        resolve(DEFAULTS, {}, None, {"nosuch": 1})
    with pytest.raises(ConfigError, match="'model' is a group of settings"):
        merge(DEFAULTS, {"model": 3})


def test_resolve_presets():
    presets = {"big": {"model": {"dim": 64}}}
    assert resolve(DEFAULTS, presets, "big", {"n": 2})["model"]["dim"] == 64
    with pytest.raises(ConfigError, match=r"unknown preset 'huge'; valid presets: \['big'\]"):
        resolve(DEFAULTS, presets, "huge")


def test_parse_overrides():
    assert parse_overrides(["model.dim=32", "name=abc", "n=2.5"]) == {
        "model": {"dim": 32},
        "name": "abc",
        "n": 2.5,
    }
    with pytest.raises(ConfigError):
        parse_overrides(["nonsense"])
