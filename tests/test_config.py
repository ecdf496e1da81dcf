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


def _schema():
    from wag.config import Schema, check, choice, integer, number

    def at_most_n(dim, conf, context):
        return None if dim <= conf["n"] * context() else f"must be at most n * {context()}"

    return Schema(
        (
            integer("n", 1, help="how many"),
            choice("model.kind", lambda: ["a", "b"]),
            number("model.dim", "> 0", want="must be a positive number", when=("model.kind", "a")),
            check("model.dim", at_most_n, "at most n times the context", when=("model.kind", "a")),
            number("extra.frac", "[0, 1)", null=True),
        ),
        optional=("extra",),
    )


def test_a_schema_checks_its_rules_in_order_with_their_messages():
    schema = _schema()
    ok = {"n": 2, "model": {"kind": "a", "dim": 3.0}}
    schema.validate(ok, lambda: 2)
    cases = [
        ({"n": 0, "model": {"kind": "z", "dim": 3.0}}, "n=0: must be an integer >= 1"),
        (
            {"n": 2, "model": {"kind": "z", "dim": 3.0}},
            r"model.kind='z': choose one of \['a', 'b'\]",
        ),
        ({"n": 2, "model": {"kind": "a", "dim": "x"}}, "model.dim='x': must be a positive number$"),
        ({"n": 1, "model": {"kind": "a", "dim": 3.0}}, r"model.dim=3.0: must be at most n \* 2$"),
        ({**ok, "extra": {"frac": 1.0}}, r"extra.frac=1.0: must be null or a number in \[0, 1\)$"),
    ]
    for conf, message in cases:
        with pytest.raises(ConfigError, match=f"^{message}"):
            schema.validate(conf, lambda: 2)
    # a rule with ``when`` holds only then; an optional group's rules only where it is present
    schema.validate({"n": 1, "model": {"kind": "b", "dim": "x"}}, lambda: 1e9)
    schema.validate({**ok, "extra": {"frac": None}}, lambda: 2)


def test_the_context_is_made_once_and_only_when_a_rule_asks():
    made = []

    def context():
        made.append(1)
        return 2

    with pytest.raises(ConfigError):
        _schema().validate({"n": 0, "model": {"kind": "a", "dim": 1.0}}, context)
    assert made == []
    _schema().validate({"n": 2, "model": {"kind": "a", "dim": 1.0}}, context)
    assert made == [1]


def test_a_schema_reads_as_a_reference():
    from wag.config import MISSING

    rows = _schema().reference({"n": 1, "model": {"kind": "a", "dim": 8.0}})
    assert rows == [
        ("n", 1, "integer >= 1", "how many"),
        ("model.kind", "a", "one of ['a', 'b']", ""),
        (
            "model.dim",
            8.0,
            "number > 0 (when model.kind = 'a'); "
            "at most n times the context (when model.kind = 'a')",
            "",
        ),
        ("extra.frac", MISSING, "null or number in [0, 1)", ""),
    ]


def test_the_run_and_training_references_cover_every_setting():
    """Every setting of the run and training defaults has a rule (the configuration reference
    the docs are made from), and every rule names a setting."""
    from wag.nn.train import DEFAULTS as TRAIN_DEFAULTS
    from wag.nn.train import TRAIN_SCHEMA
    from wag.system.presets import DEFAULTS, reference

    def leaves(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from leaves(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}"

    run_keys = {row[0] for row in reference()}
    assert set(leaves(DEFAULTS)) <= run_keys
    assert {k for k in run_keys if k.startswith("system.fine.")} == {
        "system.fine.checkpoint",
        "system.fine.half_m",
        "system.fine.step_m",
        "system.fine.threshold",
        "system.fine.sigma",
    }
    train_keys = {row[0] for row in TRAIN_SCHEMA.reference(TRAIN_DEFAULTS)}
    unchecked = set(leaves(TRAIN_DEFAULTS)) - train_keys
    assert unchecked == {"data.val_worlds", "model.backbone"}  # checked by their builders


def test_rewag_linear_reaches_the_pose_filter_and_planar_systems_refuse_heading_interp(tmp_path):
    """``system.heading_interp`` (``rewag-linear``) is the pose filter's interpolation between
    heading bins; ``rewag`` keeps the nearest bin; a planar system refuses the key by name."""
    import numpy as np

    from wag.config import ConfigError
    from wag.filter.measurement import GaussianModel
    from wag.filter.tracker import make_filter
    from wag.geo import TileGrid
    from wag.system.presets import make_config

    grid = TileGrid((0.0, 0.0), 60.0, 4, 4)
    for system, want in (("rewag-linear", "linear"), ("rewag", "nearest")):
        conf = make_config("chicago-c1-fov90", system, {"n_particles": 100})
        rng = np.random.default_rng(0)
        filt = make_filter(grid, GaussianModel(0.2), conf, rng, n_bins=4)
        assert filt.heading_interp == want
    conf = make_config("chicago-c1-fov90", "rewag-linear")
    conf["system"]["filter"] = "particle"
    from wag.system.schema import validate

    with pytest.raises(ConfigError, match="system.heading_interp"):
        validate(conf)
