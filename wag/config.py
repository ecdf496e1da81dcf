"""One configuration mechanism for the whole package: named presets as plain nested dicts
merged strictly over defaults (in the style of hloc's ``confs``).

A key that is not in the defaults is an error that lists the valid keys, so a typo never runs
silently. Values are copied, never shared with the defaults.

    >>> DEFAULTS = {"n": 1, "model": {"dim": 8}}
    >>> merge(DEFAULTS, {"model": {"dim": 16}})
    {'n': 1, 'model': {'dim': 16}}

The values are checked by a declared :class:`Schema`: one :class:`Rule` a setting (dotted key,
test, message, what is allowed), in the order they are checked, with the cross-field rules as
small named functions (:func:`check`). The first broken rule raises ``ConfigError("key=value:
want")``; :meth:`Schema.reference` lists the rules as data (key, default, allowed, help).

    >>> SCHEMA = Schema((integer("n", 1), integer("model.dim", 8, help="embedding size")))
    >>> try:
    ...     SCHEMA.validate({"n": 0, "model": {"dim": 8}})
    ... except ConfigError as exc:
    ...     print(exc)
    n=0: must be an integer >= 1
"""

from __future__ import annotations

import copy
import functools
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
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


# ---------------------------------------------------------------------------------------------
# Declared checks of the values: a schema of rules
# ---------------------------------------------------------------------------------------------


def is_number(value: Any) -> bool:
    """A finite int or float (a bool or a string such as ``"abc"`` is not)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def is_integer(value: Any) -> bool:
    """An int (a bool or a float such as ``10.7`` is not)."""
    return isinstance(value, int) and not isinstance(value, bool)


def bad_setting(key: str, value: Any, want: str) -> ConfigError:
    """``ConfigError("key=value: want")``, e.g. ``optim.lr='abc': must be a positive number``."""
    return ConfigError(f"{key}={value!r}: {want}")


def lookup(conf: Mapping[str, Any], key: str) -> Any:
    """The value at dotted ``key``: ``"a.b"`` is ``conf["a"]["b"]`` (``KeyError`` if missing)."""
    for part in key.split("."):
        conf = conf[part]
    return conf


#: ``(value, conf, context) -> want``: the message's end when ``value`` breaks the rule, else
#: ``None`` (or it raises :class:`ConfigError`); ``context()``: see :meth:`Schema.validate`.
Problem = Callable[[Any, Mapping[str, Any], Callable[[], Any]], "str | None"]
Text = str | Callable[[], str]  # or made when asked (the choices of a registry that grows)


def _text(text: Text) -> str:
    return text() if callable(text) else text


@dataclass(frozen=True)
class Rule:
    """One declared rule: the setting at dotted ``key`` keeps it or is refused.

    Attributes:
        key: the dotted setting (``"init.sigma_m"``); the message names it and its value.
        problem: ``(value, conf, context) -> want | None`` (:data:`Problem`).
        allowed: what the setting may be, for the reference (``"number > 0"``).
        when: ``(key, value)``: the rule holds only while setting ``key`` is ``value``.
        help: one line for the reference.
    """

    key: str
    problem: Problem
    allowed: Text
    when: tuple[str, Any] | None = None
    help: str = ""

    def describe(self) -> str:
        """What is allowed, with the condition: ``number > 0 (when init.kind = 'gaussian')``."""
        text = _text(self.allowed)
        return text if self.when is None else f"{text} (when {self.when[0]} = {self.when[1]!r})"


def rule(
    key: str,
    test: Callable[[Any], bool],
    want: Text,
    allowed: Text | None = None,
    *,
    when: tuple[str, Any] | None = None,
    help: str = "",
) -> Rule:
    """A rule on one value: ``test(value)``, or ``ConfigError("key=value: want")``; ``allowed``
    (default: ``want`` without its ``must be``) is what the reference shows."""

    def problem(value: Any, conf: Mapping[str, Any], context: Callable[[], Any]) -> str | None:
        return None if test(value) else _text(want)

    shown = allowed if allowed is not None else (lambda: _text(want).removeprefix("must be "))
    return Rule(key, problem, shown, when, help)


#: A cross-field rule, ``check(key, problem, allowed)``: a named :data:`Problem` function.
check = Rule


def integer(
    key: str,
    least: int,
    *,
    null: bool = False,
    want: str = "",
    when: tuple[str, Any] | None = None,
    help: str = "",
) -> Rule:
    """An int (not a bool) ``>= least`` (or ``None`` with ``null``); the message is ``want``, by
    default ``must be [null or ]an integer >= least``."""
    nullable = "null or " if null else ""
    return rule(
        key,
        lambda v: (null and v is None) or (is_integer(v) and v >= least),
        want or f"must be {nullable}an integer >= {least}",
        f"{nullable}integer >= {least}",
        when=when,
        help=help,
    )


_INTERVAL = re.compile(r"^([\[(])(\S+), (\S+)([\])])$|^(>=|>) (\S+)$")


def number(
    key: str,
    interval: str,
    *,
    null: bool = False,
    words: Sequence[str] = (),
    want: str = "",
    when: tuple[str, Any] | None = None,
    help: str = "",
) -> Rule:
    """A finite number in ``interval`` (``"[0, 1)"``, ``"> 0"``, ``">= 0"``), or one of ``words``
    (``"fit"``), or ``None`` with ``null``; the message ``want``, or ``must be a number in ...``."""
    m = _INTERVAL.match(interval)
    if m is None:
        raise ValueError(f"interval {interval!r}: write it as [lo, hi), > lo or >= lo")
    left, lo, hi, right = m.group(1, 2, 3, 4) if m[1] else (m[5], m[6], "inf", "]")
    lo_, hi_ = float(lo), float(hi)

    def test(v: Any) -> bool:
        if (null and v is None) or v in words:
            return True
        if not is_number(v):
            return False
        above = v >= lo_ if left in ("[", ">=") else v > lo_
        return above and (v <= hi_ if right == "]" else v < hi_)

    shown = " in " + interval if m[1] else " " + interval
    others = [*(["null"] if null else []), *map(repr, words)]
    allowed = " or ".join([*others, "number" + shown])
    default = "must be " + " or ".join([*others, "a number" + shown])
    return rule(key, test, want or default, allowed, when=when, help=help)


def choice(
    key: str,
    values: Sequence[Any] | Callable[[], Sequence[Any]],
    *,
    when: tuple[str, Any] | None = None,
    help: str = "",
) -> Rule:
    """One of ``values`` (or of what the callable returns when asked: a registry that grows),
    ``choose one of VALUES`` (shown as given: a list or a tuple)."""

    def valid() -> Sequence[Any]:
        return values() if callable(values) else values

    return rule(
        key,
        lambda v: v in valid(),
        lambda: f"choose one of {valid()}",
        lambda: f"one of {valid()}",
        when=when,
        help=help,
    )


def flag(key: str, *, help: str = "") -> Rule:
    """``true`` or ``false`` (a bool, not ``0`` or ``1``)."""
    return rule(key, lambda v: isinstance(v, bool), "must be true or false", help=help)


def int_list(key: str, n: int, *, help: str = "") -> Rule:
    """A list (or tuple) of ``n`` positive ints."""
    return rule(
        key,
        lambda v: (
            isinstance(v, list | tuple) and len(v) == n and all(is_integer(x) and x > 0 for x in v)
        ),
        f"must be a list of {n} positive integers",
        help=help,
    )


#: The default of a setting that has none (:meth:`Schema.reference`: a group only some carry).
MISSING: Any = type("Missing", (), {"__repr__": lambda self: "MISSING"})()


@dataclass(frozen=True)
class Schema:
    """The declared rules of a configuration, checked in order.

    Attributes:
        rules: the :class:`Rule` s, in the order they are checked (the first broken one raises).
        optional: groups only some configurations carry (``"system.fine"``): the rules of such
            a group and of the keys under it hold only where it is present.
    """

    rules: tuple[Rule, ...]
    optional: tuple[str, ...] = ()

    def _holds(self, r: Rule, conf: Mapping[str, Any]) -> bool:
        for group in self.optional:
            if r.key == group or r.key.startswith(group + "."):
                parent, _, last = group.rpartition(".")
                if last not in (lookup(conf, parent) if parent else conf):
                    return False
        return r.when is None or lookup(conf, r.when[0]) == r.when[1]

    def validate(self, conf: Mapping[str, Any], context: Callable[[], Any] | None = None) -> None:
        """Check the rules in order: the first broken one raises ``ConfigError("key=value:
        want")``. ``context()`` makes what the cross-field rules share, once, when first asked."""
        shared = functools.cache(context or (lambda: None))
        for r in self.rules:
            if self._holds(r, conf):
                value = lookup(conf, r.key)
                want = r.problem(value, conf, shared)
                if want is not None:
                    raise bad_setting(r.key, value, want)

    def reference(self, defaults: Mapping[str, Any]) -> list[tuple[str, Any, str, str]]:
        """The rules as data, one row a setting, in the order they are checked: ``(dotted key,
        default, allowed, help)``, the default from ``defaults`` (:data:`MISSING` where it has
        none); a setting's several rules are joined by ``; ``."""
        rows: dict[str, tuple[Any, list[str], list[str]]] = {}
        for r in self.rules:
            try:
                default = lookup(defaults, r.key)
            except (KeyError, TypeError):
                default = MISSING
            _, allowed, helps = rows.setdefault(r.key, (default, [], []))
            allowed.append(r.describe())
            helps += [r.help] if r.help else []
        return [(k, d, "; ".join(a), " ".join(h)) for k, (d, a, h) in rows.items()]
