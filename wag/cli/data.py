"""``wag data list``, ``wag data verify [ID ...]``, ``wag data lock ID ...``, ``wag data
fetch-tiles`` and ``wag data fetch-panoramas``."""

from __future__ import annotations

import argparse
import sys

from wag.data.manifest import data_root, load_manifest, verify_entry


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("data")
    p.add_argument(
        "--manifest",
        default=None,
        help="path of the manifest (default: the repository's data_manifest.yaml)",
    )
    dsub = p.add_subparsers(dest="data_command", metavar="ACTION", required=True)
    pl = dsub.add_parser(
        "list", help="every entry with its kind, presence and the command that makes it"
    )
    pl.set_defaults(func=cmd_list)
    pv = dsub.add_parser(
        "verify", help="check presence and sha256 of every file (all required entries, or IDs)"
    )
    pv.add_argument(
        "ids", nargs="*", help="entry ids (default: every entry; optional absent ones are reported)"
    )
    pv.set_defaults(func=cmd_verify)
    pk = dsub.add_parser(
        "lock",
        help="record the sha256 and size of these entries' files, as they are now, in the lock",
        description=(
            "Record in the manifest's generated lock the sha256 and size of the files of the "
            "entries ID ... as they are on disk now (a digest: as computed now), after remaking "
            "them (make galleries, make table-styles, a change of the world generator). The "
            "index, and everything else in the lock, is kept."
        ),
    )
    pk.add_argument("ids", nargs="+", metavar="ID", help="entry ids (wag data list)")
    pk.set_defaults(func=cmd_lock)
    from wag.cli import fetch as fetch_cli  # fetch-tiles, fetch-panoramas

    fetch_cli.register(dsub)


#: The hint that :meth:`wag.data.manifest.FileStatus.message` adds to every bad file.
_HINT = "make or fetch it"


def _load(args: argparse.Namespace):
    return load_manifest(args.manifest)


def cmd_list(args: argparse.Namespace) -> int:
    manifest = _load(args)
    print(f"manifest {manifest.path} (schema v{manifest.version}); data root {data_root()}")
    for e in manifest.entries:
        statuses = [s for s in verify_entry(e, manifest)] if e.kind != "synthetic" else []
        if e.kind == "synthetic":
            state = "generated"
        elif all(s.ok for s in statuses):
            state = "present"
        elif any(s.status == "missing" for s in statuses):
            state = "missing"
        else:
            state = "CORRUPT"
        print(f"  {e.id:<28} {e.kind:<10} {state:<9} {e.description.splitlines()[0][:70]}")
        if state in ("missing", "CORRUPT"):
            print(f"  {'':<28} make or fetch: {e.command}")
    return 0


def cmd_lock(args: argparse.Namespace) -> int:
    from wag.data.lock import relock

    path = relock(args.ids, args.manifest)
    manifest = _load(args)
    for i in args.ids:
        print(f"locked   {i}: {len(manifest.entry(i).files)} file(s)")
    print(f"updated {path}")
    return 0


def cmd_verify(args: argparse.Namespace) -> int:
    manifest = _load(args)
    entries = [manifest.entry(i) for i in args.ids] if args.ids else manifest.entries
    bad = 0
    for e in entries:
        statuses = verify_entry(e, manifest)
        optional_absent = (
            (not args.ids) and (not e.required) and all(s.status == "missing" for s in statuses)
        )
        if optional_absent:
            print(f"absent   {e.id}: optional, not on disk (fetch with: {e.command})")
            continue
        for s in statuses:  # the entry's "make or fetch" hint once, after its files
            print("\n".join(line for line in s.message().splitlines() if _HINT not in line))
            bad += not s.ok
        if not all(s.ok for s in statuses):
            print(f"         make or fetch {e.id} with: {e.command}")
    if not args.ids:  # the caches' files, against the sha256 recorded beside each
        from wag.io import changed_records

        checked, changed = changed_records(data_root() / "cache")
        for path in changed:
            print(f"CHANGED  {path}: does not match its recorded sha256 (rebuilt on its next use)")
        if checked:
            print(f"caches: {checked} file(s) checked, {len(changed)} changed")
        bad += len(changed)
    if bad:
        print(f"{bad} file(s) missing or corrupt", file=sys.stderr)
        return 1
    print("all verified")
    return 0
