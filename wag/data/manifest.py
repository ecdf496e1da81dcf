"""``data_manifest.yaml``: every dataset, world, checkpoint and generated artefact of the project.

The manifest is two files:

- the **index**, ``data_manifest.yaml`` at the repository root, written by hand: what each entry
  is, where it comes from, how to remake it, and the files a user must supply;
- the **lock**, ``wag/data/manifest.lock.yaml``, written by the code (:mod:`wag.data.lock`): the
  sha256 and size of every generated file, and what each checkpoint records of its training
  (the lists of worlds, the validation, the retrieval numbers). The index names it (``lock:``).

Index (schema version 1)::

    version: 1
    lock: wag/data/manifest.lock.yaml  # optional; relative to the index's folder
    entries:
      - id: ckpt-baseline              # unique, [a-z0-9-]
        kind: checkpoint               # synthetic | real | checkpoint | reference
        description: ...
        source: ...                    # where it comes from, or the recipe that makes it
        license: ...
        layout: ...                    # on-disk layout, free text
        root: repo                     # repo (relative to the index's folder) | data (WAG_DATA)
        required: true                 # false: may be absent (real data a user fetches)
        command: make checkpoints      # the exact command that makes or fetches it
        used_by: [wag demo, ...]
        worlds: {train: chicago 1000-1031, validation: chicago 1900-1901}  # optional
        files:                         # here, or in the lock: in one of the two
          - path: VIGOR/splits/Chicago/satellite_list.txt
            sha256: <64 hex> | null    # null: presence only (for data too large to hash)
            size: 1234 | null
          - digest: wag.world.digest:chicago_sample   # computed: "module:function" -> bytes
            sha256: <64 hex>
            size: 1234
        extra: {}                      # optional facts; the lock's extra is merged in

Lock::

    version: 1
    entries:
      ckpt-baseline:                   # an id of the index
        files: [...]                   # as above
        extra: {...}                   # keys the index's extra does not have

Loading is strict: an unknown key or a missing field raises :class:`ManifestError` naming the
file, the entry and the field; so does a lock entry that the index does not list, an entry whose
files are in both files or in neither. A manifest given with ``--manifest`` may come from
anywhere, so a digest may name only a digest function of the ``wag`` package (public, no
arguments, ``-> bytes``), and a path (the lock's too) must stay inside its root (a relative path
without ``..``). Verification only reads files; it never modifies them.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from wag.config import load_yaml
from wag.io import file_sha256 as sha256_file
from wag.paths import data_root

SCHEMA_VERSION = 1
KINDS = ("synthetic", "real", "checkpoint", "reference")
ROOTS = ("repo", "data")
ENTRY_FIELDS = (
    "id",
    "kind",
    "description",
    "source",
    "license",
    "layout",
    "root",
    "required",
    "command",
    "used_by",
)
ENTRY_OPTIONAL = ("files", "extra", "worlds")
LOCK_ENTRY_FIELDS = ("files", "extra")
WORLDS_KEYS = ("train", "validation")
FILE_FIELDS_PATH = ("path", "sha256", "size")
FILE_FIELDS_DIGEST = ("digest", "sha256", "size")
#: How to remake the lock, for the messages.
LOCK_HINT = "remake it with `wag data lock ID ...` or the entry's command (docs/data.md)"
_ID_RE = re.compile(r"^[a-z0-9][a-z0-9._-]*$")
#: A digest: a public function of a module of the wag package.
_DIGEST_RE = re.compile(r"^wag(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z][A-Za-z0-9_]*$")
#: ``worlds`` text: ``STYLE[, STYLE ...] SEEDS``, e.g. ``manhattan, seattle 1000-1007``.
_WORLDS_RE = re.compile(r"^\s*([a-z0-9_]+(?:\s*,\s*[a-z0-9_]+)*)\s+([0-9][0-9,\s-]*)$")


class ManifestError(ValueError):
    """The manifest file is malformed: names the entry and the field."""


def default_manifest_path() -> Path:
    """``data_manifest.yaml`` at the repository root (next to the ``wag`` package)."""
    return Path(__file__).resolve().parents[2] / "data_manifest.yaml"


@dataclass(frozen=True)
class FileSpec:
    path: str | None
    digest: str | None
    sha256: str | None
    size: int | None

    @property
    def label(self) -> str:
        return self.path if self.path is not None else f"digest {self.digest}"


@dataclass(frozen=True)
class Entry:
    id: str
    kind: str
    description: str
    source: str
    license: str
    layout: str
    root: str
    required: bool
    command: str
    used_by: list[str]
    files: list[FileSpec]
    extra: dict[str, Any] = field(default_factory=dict)
    #: ``{"train": "chicago 1000-1031", "validation": ...}``: the index's summary of the worlds
    #: a network was trained and validated on (the lists are in the lock's ``extra``).
    worlds: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Manifest:
    version: int
    entries: list[Entry]
    path: Path
    #: The lock file the index names, or None (a manifest in one file).
    lock: Path | None = None

    def entry(self, entry_id: str) -> Entry:
        for e in self.entries:
            if e.id == entry_id:
                return e
        raise ManifestError(
            f"no entry {entry_id!r} in {self.path}; ids: {[e.id for e in self.entries]}"
        )


def parse_worlds(text: Any) -> list[tuple[str, int]]:
    """``"manhattan, seattle 1000-1007"`` -> ``[("manhattan", 1000), ..., ("seattle", 1007)]``:
    every style with every seed (``1000-1007``, ``1900``, ``0,3,5-7``), styles outermost."""
    m = _WORLDS_RE.match(text) if isinstance(text, str) else None
    if m is None:
        raise ValueError(f"{text!r} is not 'STYLE[, STYLE ...] SEEDS', e.g. 'chicago 1000-1031'")
    seeds: list[int] = []
    for part in m.group(2).replace(" ", "").split(","):
        lo, _, hi = part.partition("-")
        if not lo or (hi and int(hi) < int(lo)):
            raise ValueError(f"{text!r}: bad seed range {part!r}; use e.g. 1000-1031 or 0,3,5-7")
        seeds += range(int(lo), int(hi or lo) + 1)
    return [(s.strip(), k) for s in m.group(1).split(",") for k in seeds]


def _check_keys(obj: Any, required: tuple[str, ...], optional: tuple[str, ...], where: str) -> None:
    if not isinstance(obj, dict):
        raise ManifestError(f"{where}: expected a mapping, got {type(obj).__name__}")
    unknown = sorted(set(obj) - set(required) - set(optional))
    if unknown:
        raise ManifestError(
            f"{where}: unknown field {unknown[0]!r}; valid fields: {list(required + optional)}"
        )
    missing = [k for k in required if k not in obj]
    if missing:
        raise ManifestError(f"{where}: missing field {missing[0]!r}")


def _parse_file(raw: Any, where: str) -> FileSpec:
    if isinstance(raw, dict) and "digest" in raw:
        _check_keys(raw, FILE_FIELDS_DIGEST, (), where)
    else:
        _check_keys(raw, FILE_FIELDS_PATH, (), where)
    sha = raw["sha256"]
    if sha is not None and not (isinstance(sha, str) and re.fullmatch(r"[0-9a-f]{64}", sha)):
        raise ManifestError(
            f"{where}: field 'sha256' must be 64 lowercase hex digits or null; got {sha!r}"
        )
    size = raw["size"]
    if size is not None and not (isinstance(size, int) and size >= 0):
        raise ManifestError(
            f"{where}: field 'size' must be a non-negative integer or null; got {size!r}"
        )
    digest, path = raw.get("digest"), raw.get("path")
    if digest is not None and not (isinstance(digest, str) and _DIGEST_RE.match(digest)):
        raise ManifestError(
            f"{where}: field 'digest' is {digest!r}; a digest names a public function of wag, "
            "e.g. wag.world.digest:chicago_sample"
        )
    if path is not None and not _inside(path):
        raise ManifestError(
            f"{where}: field 'path' is {path!r}; a path is relative to the entry's root (the "
            "repository or the data root), without .."
        )
    return FileSpec(path=path, digest=digest, sha256=sha, size=size)


def _inside(path: Any) -> bool:
    """``path`` is a non-empty relative path that does not climb out (no ``..``)."""
    if not isinstance(path, str) or not path.strip():
        return False
    p = Path(path)
    return not p.is_absolute() and ".." not in p.parts and not path.startswith("~")


def _check_fields(e: dict, where: str) -> None:
    """The index's own fields of entry ``e``: id, kind, root, required and the texts."""
    if not isinstance(e["id"], str) or not _ID_RE.match(e["id"]):
        raise ManifestError(f"{where}: field 'id' must match {_ID_RE.pattern}")
    if e["kind"] not in KINDS:
        raise ManifestError(f"{where}: field 'kind' is {e['kind']!r}; valid kinds: {list(KINDS)}")
    if e["root"] not in ROOTS:
        raise ManifestError(f"{where}: field 'root' is {e['root']!r}; valid roots: {list(ROOTS)}")
    if not isinstance(e["required"], bool):
        raise ManifestError(f"{where}: field 'required' must be true or false")
    for fld in ("description", "source", "license", "layout", "command"):
        if not isinstance(e[fld], str) or not e[fld].strip():
            raise ManifestError(f"{where}: field {fld!r} must be a non-empty string")
    if not isinstance(e["used_by"], list):
        raise ManifestError(f"{where}: field 'used_by' must be a list")
    worlds = e.get("worlds", {}) or {}
    _check_keys(worlds, (), WORLDS_KEYS, f"{where}, field 'worlds'")
    for key, text in worlds.items():
        try:
            parse_worlds(text)
        except ValueError as exc:
            raise ManifestError(f"{where}: field 'worlds.{key}': {exc}") from None


def _merged(e: dict, locked: dict, where: str, lock_where: str) -> tuple[list[FileSpec], dict]:
    """An entry's files (from the index or from the lock) and its extra (both, merged)."""
    if e.get("files") is not None and locked.get("files") is not None:
        raise ManifestError(
            f"{where}: field 'files' is in the index and in the lock; keep it in one of them"
        )
    from_lock = e.get("files") is None and locked.get("files") is not None
    raw_files = locked["files"] if from_lock else e.get("files")
    if not isinstance(raw_files, list) or not raw_files:
        raise ManifestError(f"{where}: field 'files' must be a non-empty list (index or lock)")
    at = lock_where if from_lock else where
    files = [_parse_file(f, f"{at}, files[{i}]") for i, f in enumerate(raw_files)]
    extra, more = e.get("extra", {}) or {}, locked.get("extra", {}) or {}
    if not isinstance(extra, dict) or not isinstance(more, dict):
        raise ManifestError(f"{where}: field 'extra' must be a mapping (index and lock)")
    both = sorted(set(extra) & set(more))
    if both:
        raise ManifestError(f"{where}: field 'extra.{both[0]}' is in the index and in the lock")
    return files, {**extra, **more}


def _parse_entry(e: Any, k: int, path: Path, lock: dict, lock_path: Path | None) -> Entry:
    name = e.get("id", f"#{k}") if isinstance(e, dict) else f"#{k}"
    where = f"{path}: entry {name!r}"
    _check_keys(e, ENTRY_FIELDS, ENTRY_OPTIONAL, where)
    _check_fields(e, where)
    files, extra = _merged(e, lock.get(e["id"], {}), where, f"{lock_path}: entry {name!r}")
    return Entry(
        id=e["id"],
        kind=e["kind"],
        description=e["description"],
        source=e["source"],
        license=e["license"],
        layout=e["layout"],
        root=e["root"],
        required=e["required"],
        command=e["command"],
        used_by=list(e["used_by"]),
        files=files,
        extra=extra,
        worlds=dict(e.get("worlds", {}) or {}),
    )


def parse_lock(raw: Any, path: Path) -> dict[str, dict]:
    """Validate a loaded lock document: ``{entry id: {files, extra}}``."""
    _check_keys(raw, ("version", "entries"), (), f"{path}")
    if raw["version"] != SCHEMA_VERSION:
        raise ManifestError(
            f"{path}: field 'version' is {raw['version']!r}; this wag reads version "
            f"{SCHEMA_VERSION}; {LOCK_HINT}"
        )
    entries = raw["entries"] or {}
    if not isinstance(entries, dict):
        raise ManifestError(f"{path}: field 'entries' must be a mapping of entry ids")
    for eid, e in entries.items():
        _check_keys(e, (), LOCK_ENTRY_FIELDS, f"{path}: entry {eid!r}")
    return entries


def parse_manifest(
    raw: Any, path: Path, lock: Any = None, lock_path: Path | None = None
) -> Manifest:
    """Validate a loaded index (and the loaded lock it names, if any) strictly and build a
    :class:`Manifest`."""
    _check_keys(raw, ("version", "entries"), ("lock",), f"{path}")
    if raw["version"] != SCHEMA_VERSION:
        raise ManifestError(
            f"{path}: field 'version' is {raw['version']!r}; "
            f"this wag reads version {SCHEMA_VERSION}"
        )
    if not isinstance(raw["entries"], list):
        raise ManifestError(f"{path}: field 'entries' must be a list")
    locked = parse_lock(lock, lock_path or path) if lock is not None else {}
    ids = {
        e.get("id") for e in raw["entries"] if isinstance(e, dict) and isinstance(e.get("id"), str)
    }
    stray = sorted(set(locked) - ids)
    if stray:
        raise ManifestError(
            f"{lock_path}: entry {stray[0]!r} is not in the index {path}; {LOCK_HINT}"
        )
    entries: list[Entry] = []
    for k, e in enumerate(raw["entries"]):
        entry = _parse_entry(e, k, path, locked, lock_path)
        if any(x.id == entry.id for x in entries):
            raise ManifestError(f"{path}: entry {entry.id!r}: field 'id' is duplicated")
        entries.append(entry)
    return Manifest(version=raw["version"], entries=entries, path=path, lock=lock_path)


def _read(path: Path, what: str) -> Any:
    if not path.is_file():
        raise ManifestError(f"{what} {path} does not exist")
    with open(path, encoding="utf-8") as fh:
        try:
            return load_yaml(fh)
        except yaml.YAMLError as exc:
            raise ManifestError(f"{path}: not valid YAML: {exc}") from None


def lock_path_of(raw: Any, path: Path) -> Path | None:
    """The lock file named by the loaded index ``raw`` of ``path`` (None if it names none)."""
    rel = raw.get("lock") if isinstance(raw, dict) else None
    if rel is None:
        return None
    if not _inside(rel):
        raise ManifestError(
            f"{path}: field 'lock' is {rel!r}; the lock's path is relative to the index's "
            "folder, without .."
        )
    return path.parent / rel


def load_manifest(path: str | Path | None = None) -> Manifest:
    """Load and validate ``data_manifest.yaml`` (default: the repository's) and its lock."""
    path = Path(path) if path is not None else default_manifest_path()
    raw = _read(path, "manifest")
    lock_path = lock_path_of(raw, path)
    lock = None
    if lock_path is not None:
        if not lock_path.is_file():
            raise ManifestError(f"lock {lock_path} (named by {path}) does not exist; {LOCK_HINT}")
        lock = _read(lock_path, "lock")
    return parse_manifest(raw, path, lock, lock_path)


# ---------------------------------------------------------------------------------------------
# Verification (read-only)
# ---------------------------------------------------------------------------------------------


def compute_digest(spec: str) -> bytes:
    """Call the ``module:function`` named by a digest file spec: a public function defined in
    the wag package that takes no argument and returns bytes (``-> bytes``), nothing else."""
    mod_name, _, fn_name = spec.partition(":")
    if not fn_name or not _DIGEST_RE.match(spec):
        raise ManifestError(
            f"digest {spec!r} must name a public function of wag, e.g. "
            "wag.world.digest:chicago_sample"
        )
    try:
        fn = getattr(importlib.import_module(mod_name), fn_name)
    except (ImportError, AttributeError):
        raise ManifestError(f"digest {spec!r}: no such function in wag") from None
    if not (
        inspect.isfunction(fn)
        and fn.__module__.split(".")[0] == "wag"
        and not inspect.signature(fn).parameters
        and inspect.signature(fn).return_annotation in (bytes, "bytes")
    ):
        raise ManifestError(
            f"digest {spec!r}: not a digest function of wag (defined in wag, no arguments, "
            "returning bytes)"
        )
    out = fn()
    if not isinstance(out, (bytes, bytearray)):
        raise ManifestError(f"digest {spec!r} returned {type(out).__name__}, expected bytes")
    return bytes(out)


@dataclass(frozen=True)
class FileStatus:
    entry: str
    label: str
    status: str  # ok | missing | corrupt | size | present
    expected_sha256: str | None = None
    actual_sha256: str | None = None
    expected_size: int | None = None
    actual_size: int | None = None
    command: str = ""

    @property
    def ok(self) -> bool:
        return self.status in ("ok", "present")

    def message(self) -> str:
        if self.status == "ok":
            return f"ok       {self.entry}: {self.label}"
        if self.status == "present":
            return f"present  {self.entry}: {self.label} (no checksum recorded)"
        if self.status == "missing":
            return (
                f"MISSING  {self.entry}: {self.label}\n"
                f"         make or fetch it with: {self.command}"
            )
        if self.status == "size":
            return (
                f"CORRUPT  {self.entry}: {self.label}\n"
                f"         expected size {self.expected_size} bytes, actual {self.actual_size}\n"
                f"         make or fetch it again with: {self.command}"
            )
        return (
            f"CORRUPT  {self.entry}: {self.label}\n"
            f"         expected sha256 {self.expected_sha256}\n"
            f"         actual   sha256 {self.actual_sha256}\n"
            f"         make or fetch it again with: {self.command}"
        )


def entry_base(entry: Entry, manifest: Manifest) -> Path:
    return manifest.path.parent if entry.root == "repo" else data_root()


def verify_entry(entry: Entry, manifest: Manifest) -> list[FileStatus]:
    """Check every file of an entry: presence, size, sha256. Never writes anything."""
    out: list[FileStatus] = []
    base = entry_base(entry, manifest)
    for f in entry.files:
        common = dict(
            entry=entry.id,
            label=f.label,
            command=entry.command,
            expected_sha256=f.sha256,
            expected_size=f.size,
        )
        if f.digest is not None:
            data = compute_digest(f.digest)
            actual = hashlib.sha256(data).hexdigest()
            size = len(data)
        else:
            p = base / f.path
            if not p.is_file():
                out.append(FileStatus(status="missing", **common))
                continue
            size = p.stat().st_size
            if f.size is not None and size != f.size:
                out.append(FileStatus(status="size", actual_size=size, **common))
                continue
            if f.sha256 is None:
                out.append(FileStatus(status="present", actual_size=size, **common))
                continue
            actual = sha256_file(p)
        if f.sha256 is not None and actual != f.sha256:
            out.append(
                FileStatus(status="corrupt", actual_sha256=actual, actual_size=size, **common)
            )
        elif f.size is not None and size != f.size:
            out.append(FileStatus(status="size", actual_size=size, **common))
        else:
            out.append(FileStatus(status="ok", actual_sha256=actual, actual_size=size, **common))
    return out


def file_record(path: str | Path, rel_to: str | Path) -> dict:
    """A ``files`` item for a file on disk: ``{path, sha256, size}`` (for writing manifests)."""
    p = Path(path)
    return {
        "path": str(p.resolve().relative_to(Path(rel_to).resolve())),
        "sha256": sha256_file(p),
        "size": p.stat().st_size,
    }
