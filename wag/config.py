"""One configuration mechanism for the whole package: named presets as plain nested dicts
merged strictly over defaults (in the style of hloc's ``confs``).

A key that is not in the defaults is an error that lists the valid keys, so a typo never runs
silently. Values are copied, never shared with the defaults.

    >>> DEFAULTS = {"n": 1, "model": {"dim": 8}}
    >>> merge(DEFAULTS, {"model": {"dim": 16}})
    {'n': 1, 'model': {'dim': 16}}
"""

from __future__ import annotations

import copy
import functools
import re
from collections.abc import Mapping
from typing import Any


class ConfigError(KeyError):
    """An unknown key, an unknown preset, or a value of the wrong kind in a configuration."""

    def __str__(self) -> str:  # KeyError quotes its message; show it plainly
        return str(self.args[0]) if self.args else ""


def merge(
    defaults: Mapping[str, Any],
    overrides: Mapping[str, Any] | None,
    *,
    where: str = "config",
    _prefix: str = "",
) -> dict:
    """Return a deep copy of ``defaults`` with ``overrides`` merged in, strictly.

    Nested dicts merge key by key; any other value replaces. A key of ``overrides`` that is
    missing from ``defaults`` raises :class:`ConfigError` naming where the overrides came from
    (``where``: ``"--set"``, a preset or a file), the dotted setting and the valid settings at
    that level. A dict given where the default is not a dict (or the reverse) is an error.
    """
    out = copy.deepcopy(dict(defaults))
    for key, value in (overrides or {}).items():
        path = f"{_prefix}{key}"
        if key not in out:
            valid = ", ".join(f"{_prefix}{k}" for k in sorted(out))
            raise ConfigError(f"{_source(where, path)}: unknown setting {path!r}; valid: {valid}")
        base = out[key]
        if isinstance(base, Mapping):
            if not isinstance(value, Mapping):
                valid = ", ".join(f"{path}.{k}" for k in sorted(base))
                raise ConfigError(
                    f"{_source(where, path)}: {path!r} is a group of settings, not a value; "
                    f"set one of {valid}"
                )
            out[key] = merge(base, value, where=where, _prefix=f"{path}.")
        elif isinstance(value, Mapping) and base is not None:
            raise ConfigError(
                f"{_source(where, path)}: {path!r} is one value (default {base!r}), not a group "
                f"of settings; got {dict(value)!r}"
            )
        else:
            out[key] = copy.deepcopy(value)
    return out


def _source(where: str, path: str) -> str:
    """How an error names the input: ``--set a.b=...`` for command-line overrides, else
    ``where`` (a preset name, a file)."""
    return f"--set {path}=..." if where == "--set" else where


def resolve(
    defaults: Mapping[str, Any],
    presets: Mapping[str, Mapping[str, Any]],
    name: str | None = None,
    overrides: Mapping[str, Any] | None = None,
    *,
    kind: str = "preset",
    where: str = "--set",
) -> dict:
    """Defaults, then the named preset, then ``overrides`` (from ``where``: the command line's
    ``--set`` by default, or a file), each merged strictly."""
    conf = copy.deepcopy(dict(defaults))
    if name is not None:
        if name not in presets:
            raise ConfigError(f"unknown {kind} {name!r}; valid {kind}s: {sorted(presets)}")
        conf = merge(conf, presets[name], where=name)
    return merge(conf, overrides, where=where)


#: YAML 1.2's floats with an exponent and no dot (``1e-3``, ``5E+2``), which PyYAML's YAML 1.1
#: resolver reads as strings (it wants ``1.0e-3``).
_EXPONENT_FLOAT = re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)[eE][-+]?[0-9]+$")


@functools.cache
def _loader() -> type:
    import yaml

    class Loader(yaml.SafeLoader):
        """``yaml.SafeLoader`` that reads numbers as YAML 1.2 does (``1e-3`` is a float)."""

    Loader.add_implicit_resolver("tag:yaml.org,2002:float", _EXPONENT_FLOAT, list("-+.0123456789"))
    return Loader


def load_yaml(text: Any) -> Any:
    """``yaml.safe_load`` of ``text`` (a string or a file), with YAML 1.2's numbers: ``1e-3`` is
    the float 0.001, as ``float()`` reads it, not the string ``"1e-3"``. Every configuration
    wag reads (``--set``, training files, the data manifest) goes through here."""
    import yaml

    return yaml.load(text, Loader=_loader())  # noqa: S506  (a SafeLoader subclass)


def parse_overrides(items: list[str] | None) -> dict:
    """Parse CLI ``key.sub=value`` strings into a nested dict; values are YAML scalars (YAML
    1.2's numbers: :func:`load_yaml`)."""
    import yaml

    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: must look like key.sub=value")
        key, raw = item.split("=", 1)
        parts = key.strip().split(".")
        if not all(parts):
            raise ConfigError(f"--set {item!r}: the setting name must look like key.sub")
        try:
            value = load_yaml(raw)
        except yaml.YAMLError as exc:
            problem = str(exc).splitlines()[0]
            raise ConfigError(
                f"--set {item!r}: the value is not YAML ({problem}); quote it"
            ) from None
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--set {item!r}: {part!r} is already set to a value")
        node[parts[-1]] = value
    return out


def add_set_option(parser: Any, help: str) -> None:
    """The repeatable ``--set KEY=VALUE`` option of every command that takes overrides (into
    ``args.overrides``, a list; :func:`parse_overrides` reads it); ``help`` says what it sets,
    with an example."""
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=help
    )
