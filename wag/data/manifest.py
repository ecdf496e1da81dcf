"""``data_manifest.yaml``: every dataset, checkpoint and generated artefact of the project.

Schema (version 1)::

    version: 1
    entries:
      - id: ckpt-baseline              # unique, [a-z0-9-]
        kind: checkpoint               # synthetic | real | checkpoint | reference
        description: ...
        source: ...                    # where it comes from, or the recipe that makes it
        license: ...
        layout: ...                    # on-disk layout, free text
        root: repo                     # repo (relative to the manifest's folder) | data (WAG_DATA)
        required: true                 # false: may be absent (real data a user fetches)
        command: make checkpoints      # the exact command that makes or fetches it
        used_by: [wag demo, ...]
        files:
          - path: wag/checkpoints/baseline.pt
            sha256: <64 hex> | null     # null: presence only (for data too large to hash)
            size: 1234 | null
          - digest: wag.world.digest:chicago_sample   # computed: "module:function" -> bytes
            sha256: <64 hex>
            size: 1234
        extra: {}                      # optional free-form facts (training time, metrics, ...)

Loading is strict: an unknown key or a missing field raises :class:`ManifestError` naming the
entry and the field. A manifest given with ``--manifest`` may come from anywhere, so a digest
may name only a digest function of the ``wag`` package (public, no arguments, ``-> bytes``), and
a path must stay inside its root (a relative path without ``..``). Verification only reads
files; it never modifies them.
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
    "files",
)
ENTRY_OPTIONAL = ("extra",)
FILE_FIELDS_PATH = ("path", "sha256", "size")
FILE_FIELDS_DIGEST = ("digest", "sha256", "size")
_ID_RE = re.compile(r"^[a-z0-9][a-z0-9._-]*$")
#: A digest: a public function of a module of the wag package.
_DIGEST_RE = re.compile(r"^wag(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z][A-Za-z0-9_]*$")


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


@dataclass(frozen=True)
class Manifest:
    version: int
    entries: list[Entry]
    path: Path

    def entry(self, entry_id: str) -> Entry:
        for e in self.entries:
            if e.id == entry_id:
                return e
        raise ManifestError(
            f"no entry {entry_id!r} in {self.path}; ids: {[e.id for e in self.entries]}"
        )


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


def parse_manifest(raw: Any, path: Path) -> Manifest:
    """Validate a loaded YAML document strictly and build a :class:`Manifest`."""
    _check_keys(raw, ("version", "entries"), (), f"{path}")
    if raw["version"] != SCHEMA_VERSION:
        raise ManifestError(
            f"{path}: field 'version' is {raw['version']!r}; "
            f"this wag reads version {SCHEMA_VERSION}"
        )
    if not isinstance(raw["entries"], list):
        raise ManifestError(f"{path}: field 'entries' must be a list")
    entries: list[Entry] = []
    seen: set[str] = set()
    for k, e in enumerate(raw["entries"]):
        name = e.get("id", f"#{k}") if isinstance(e, dict) else f"#{k}"
        where = f"{path}: entry {name!r}"
        _check_keys(e, ENTRY_FIELDS, ENTRY_OPTIONAL, where)
        if not isinstance(e["id"], str) or not _ID_RE.match(e["id"]):
            raise ManifestError(f"{where}: field 'id' must match {_ID_RE.pattern}")
        if e["id"] in seen:
            raise ManifestError(f"{where}: field 'id' is duplicated")
        seen.add(e["id"])
        if e["kind"] not in KINDS:
            raise ManifestError(
                f"{where}: field 'kind' is {e['kind']!r}; valid kinds: {list(KINDS)}"
            )
        if e["root"] not in ROOTS:
            raise ManifestError(
                f"{where}: field 'root' is {e['root']!r}; valid roots: {list(ROOTS)}"
            )
        if not isinstance(e["required"], bool):
            raise ManifestError(f"{where}: field 'required' must be true or false")
        for fld in ("description", "source", "license", "layout", "command"):
            if not isinstance(e[fld], str) or not e[fld].strip():
                raise ManifestError(f"{where}: field {fld!r} must be a non-empty string")
        if not isinstance(e["used_by"], list):
            raise ManifestError(f"{where}: field 'used_by' must be a list")
        if not isinstance(e["files"], list) or not e["files"]:
            raise ManifestError(f"{where}: field 'files' must be a non-empty list")
        files = [_parse_file(f, f"{where}, files[{i}]") for i, f in enumerate(e["files"])]
        extra = e.get("extra", {}) or {}
        if not isinstance(extra, dict):
            raise ManifestError(f"{where}: field 'extra' must be a mapping")
        entries.append(
            Entry(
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
            )
        )
    return Manifest(version=raw["version"], entries=entries, path=path)


def load_manifest(path: str | Path | None = None) -> Manifest:
    """Load and validate ``data_manifest.yaml`` (default: the repository's)."""
    path = Path(path) if path is not None else default_manifest_path()
    if not path.exists():
        raise ManifestError(f"manifest {path} does not exist")
    with open(path, encoding="utf-8") as fh:
        try:
            raw = load_yaml(fh)
        except yaml.YAMLError as exc:
            raise ManifestError(f"{path}: not valid YAML: {exc}") from None
    return parse_manifest(raw, path)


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
