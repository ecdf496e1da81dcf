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
from collections.abc import Mapping
from typing import Any


class ConfigError(KeyError):
    """An unknown key, an unknown preset, or a value of the wrong kind in a configuration."""

    def __str__(self) -> str:  # KeyError quotes its message; show it plainly
        return str(self.args[0]) if self.args else ""


def merge(
    defaults: Mapping[str, Any], overrides: Mapping[str, Any] | None, *, where: str = "config"
) -> dict:
    """Return a deep copy of ``defaults`` with ``overrides`` merged in, strictly.

    Nested dicts merge key by key; any other value replaces. A key of ``overrides`` that is
    missing from ``defaults`` raises :class:`ConfigError` naming its dotted path and the valid
    keys at that level. A dict given where the default is not a dict (or the reverse) is an error.
    """
    out = copy.deepcopy(dict(defaults))
    for key, value in (overrides or {}).items():
        path = f"{where}.{key}"
        if key not in out:
            raise ConfigError(f"unknown key {path!r}; valid keys: {sorted(out)}")
        base = out[key]
        if isinstance(base, Mapping):
            if not isinstance(value, Mapping):
                raise ConfigError(
                    f"{path!r} must be a mapping with keys {sorted(base)}; got {value!r}"
                )
            out[key] = merge(base, value, where=path)
        elif isinstance(value, Mapping) and base is not None:
            raise ConfigError(
                f"{path!r} is a plain value (default {base!r}); got a mapping {dict(value)!r}"
            )
        else:
            out[key] = copy.deepcopy(value)
    return out


def resolve(
    defaults: Mapping[str, Any],
    presets: Mapping[str, Mapping[str, Any]],
    name: str | None = None,
    overrides: Mapping[str, Any] | None = None,
    *,
    kind: str = "preset",
) -> dict:
    """Defaults, then the named preset, then ``overrides``, each merged strictly."""
    conf = copy.deepcopy(dict(defaults))
    if name is not None:
        if name not in presets:
            raise ConfigError(f"unknown {kind} {name!r}; valid {kind}s: {sorted(presets)}")
        conf = merge(conf, presets[name], where=name)
    return merge(conf, overrides, where="overrides")


def parse_overrides(items: list[str] | None) -> dict:
    """Parse CLI ``key.sub=value`` strings into a nested dict; values are YAML scalars."""
    import yaml

    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"override {item!r} must look like key.sub=value")
        key, raw = item.split("=", 1)
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = yaml.safe_load(raw)
    return out
