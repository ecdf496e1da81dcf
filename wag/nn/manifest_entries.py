"""Write the lock entries of the shipped checkpoints (``ckpt-<network>`` of ``data_manifest.yaml``).

    python -m wag.nn.manifest_entries [--retrieval runs/train/retrieval.json]
    python -m wag.nn.manifest_entries --name multi --retrieval runs/train/multi-styles.json
    python -m wag.nn.manifest_entries --only multi-triplet
    python -m wag.nn.manifest_entries --only rewag-fov90 [--retrieval runs/train/rewag-styles.json]

Reads the shipped checkpoints (sha256, size, training time, configuration, the worlds one by
one, the last validation) and, if given, the retrieval table written by ``wag eval-retrieval
--json`` (or ``wag eval-styles --json``: the multi-style networks' VIGOR protocols, or the pose
networks' with heading, ``wag eval-styles rewag-fov90 --json ...``), and records them in the
manifest's generated lock (:mod:`wag.data.lock`), with the current checksum of
``measurement-fits`` (the make targets run ``wag fit-measurement --ship`` first). The
hand-written index says what each network is and how to remake it; it is not touched, but a
network whose worlds differ from the index's ``worlds:`` is named, with the text to write there.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from wag.data.lock import relock, update_lock, worlds_text
from wag.data.manifest import (
    Manifest,
    default_manifest_path,
    file_record,
    load_manifest,
    parse_worlds,
)
from wag.nn.checkpoint import read_checkpoint
from wag.nn.shipped import CHECKPOINT_DIR

#: The networks of ``make checkpoints``, in training order.
NETWORKS = ("baseline", "trinomial", "triplet", "infonce")
#: The multi-style pairs of ``make checkpoints STYLES=... NAME=...``: the four VIGOR-like styles
#: (``multi``, Singapore's networks) and VIGOR's cross-area pair (``cross``).
STYLE_NETWORKS = ("multi", "cross")
#: The pose-aware networks of issue 28 (ReWAG): 90 degrees on the four styles, and a field of
#: view drawn from 60-100 degrees on three styles (chicago unseen: the cross-style test).
POSE_NETWORKS = ("rewag-fov90", "rewag-fov60-100-cross")
#: Every network this module writes: Chicago's, the pairs, Singapore's fine-stage network, the
#: pose-aware ones.
WRITTEN = (
    *NETWORKS,
    *(f"{tag}-{loss}" for tag in STYLE_NETWORKS for loss in ("baseline", "trinomial")),
    "multi-triplet",
    *POSE_NETWORKS,
)


def lock_record(name: str, retrieval: dict | None) -> dict:
    """The lock entry ``{files, extra}`` of the shipped checkpoint ``name``, with the numbers of
    ``retrieval`` (``wag eval-retrieval --json`` or ``wag eval-styles --json``) when it has them."""
    path = CHECKPOINT_DIR / f"{name}.pt"
    obj = read_checkpoint(path, verify_manifest=False)
    extra = _training_facts(obj)
    if name in POSE_NETWORKS:  # retrieval with heading: wag.nn.evaluate_pose
        extra["camera"] = obj["meta"].get("camera")
        extra.update(_pose_style_retrieval(name, retrieval))
    elif name not in NETWORKS:  # a multi-style network: VIGOR's protocols (wag eval-styles)
        extra.update(_style_retrieval(name, retrieval))
    else:
        extra.update(_chicago_retrieval(name, retrieval))
    rel = path.resolve().relative_to(default_manifest_path().parent)
    return {
        "files": [{"path": str(rel), "sha256": obj["meta"]["sha256"], "size": path.stat().st_size}],
        "extra": extra,
    }


def worlds_mismatch(manifest: Manifest, entry_id: str, extra: dict) -> list[str]:
    """What the index's ``worlds:`` of ``entry_id`` says that the checkpoint's recorded worlds
    (``extra["train_worlds"]``, ``extra["val_worlds"]``) do not: one line per key, with the text
    the index should hold; empty when they agree."""
    out = []
    index = manifest.entry(entry_id).worlds
    for key, recorded in (("train", "train_worlds"), ("validation", "val_worlds")):
        worlds = extra.get(recorded) or []
        said = set(parse_worlds(index[key])) if key in index else set()
        got = {(str(w["preset"]), int(w["seed"])) for w in worlds}
        if said != got:
            want = worlds_text(worlds) if worlds else "(none: remove it)"
            out.append(
                f"{entry_id}: {manifest.path.name} says worlds.{key}: {index.get(key)!r}, the "
                f"checkpoint records {want!r}; update the index"
            )
    return out


def _training_facts(obj: dict) -> dict:
    """What a checkpoint records of its training: preset, epochs, time, world(s), model, loss,
    parameters, torch and the last validation."""
    meta = obj["meta"]
    conf = meta["train_config"]
    last = meta["history"][-1]
    extra = {
        "preset": meta.get("preset"),
        "epochs": meta.get("epoch"),
        "epochs_total": meta.get("epochs_total"),
        "train_seconds": round(float(meta.get("train_seconds", 0.0)), 1),
        "n_train": meta["world"].get("n_train"),
        "world": {
            k: meta["world"].get(k)
            for k in ("world_version", "world_preset", "world_seed", "world_config_sha256")
        },
        "model": obj["model_config"],
        "loss": conf["loss"]["name"],
        "parameters": int(sum(v.numel() for v in obj["state_dict"].values())),
        "torch": meta.get("torch"),
        "final_validation": {
            k: round(float(v), 4) for k, v in last.items() if k.startswith("val_")
        },
    }
    if meta.get("train_worlds"):  # many worlds: they replace the one world of older networks
        extra.pop("world", None)
        extra["train_worlds"] = meta["train_worlds"]
        extra["val_worlds"] = meta.get("val_worlds")
    return extra


def _style_retrieval(name: str, retrieval: dict | None) -> dict:
    """``retrieval_command`` and, when ``retrieval`` (``wag eval-styles --json``) has the network,
    ``retrieval_styles``: VIGOR's protocols on every world."""
    extra = {
        "retrieval_command": (
            f"wag eval-styles wag/checkpoints/{name}.pt (the test region of every style's world "
            "0 and all of Singapore, 500 queries of each kind, query seed 0; "
            "docs/vigor_protocols.md)"
        )
    }
    if retrieval and name in retrieval.get("networks", {}):
        extra["retrieval_styles"] = {
            w: {
                "protocol": d["cells"][name]["protocol"],
                **{
                    kind: {
                        k: round(float(d["cells"][name][kind][k]), 4)
                        for k in ("recall_1", "recall_10", "median_rank")
                    }
                    for kind in ("positive", "semi_positive")
                },
            }
            for w, d in retrieval["worlds"].items()
        }
    return extra


#: The figures of a pose network's ``wag eval-styles --json`` cell that the lock records.
POSE_STYLE_KEYS = (
    "r1_pose",
    "r1_tile",
    "r5_tile",
    "median_rank_tile",
    "heading_err_med_deg",
    "own_bin_acc",
)


def _pose_style_retrieval(name: str, retrieval: dict | None) -> dict:
    """``retrieval_command`` and, when ``retrieval`` (``wag eval-styles --json`` of pose
    networks: it names its ``camera``) has the network, ``retrieval_camera`` and
    ``retrieval_styles``: VIGOR's protocols with heading on every world
    (:data:`POSE_STYLE_KEYS` per query kind)."""
    if not (retrieval and "camera" in retrieval and name in retrieval.get("networks", {})):
        return {
            "retrieval_command": (
                "wag.nn.evaluate_pose.evaluate_pose_retrieval (validation above: R@1 over "
                "(tile, heading), over tiles, median heading error of the best match)"
            )
        }
    cam = retrieval["camera"]
    return {
        "retrieval_command": (
            f"wag eval-styles wag/checkpoints/{name}.pt --camera {cam} (the test region of "
            f"every style's world {retrieval['world_seed']} and all of Singapore, "
            f"{retrieval['n_queries']} queries of each kind at headings U[0, 360), query seed "
            f"{retrieval['query_seed']}, against every tile's heading bins)"
        ),
        "retrieval_camera": cam,
        "retrieval_styles": {
            w: {
                "protocol": d["cells"][name]["protocol"],
                **{
                    kind: {k: round(float(d["cells"][name][kind][k]), 4) for k in POSE_STYLE_KEYS}
                    for kind in ("positive", "semi_positive")
                },
            }
            for w, d in retrieval["worlds"].items()
        },
    }


def _chicago_retrieval(name: str, retrieval: dict | None) -> dict:
    """``retrieval_command`` and, when ``retrieval`` (``wag eval-retrieval --json``) has the
    network, ``retrieval_test_region``: recall on the default Chicago world's test region."""
    extra = {
        "retrieval_command": (
            "wag eval-retrieval "
            + " ".join(f"wag/checkpoints/{n}.pt" for n in NETWORKS)
            + " (test region of the default Chicago world, unseen by the networks, 500 queries "
            "of each kind, query seed 0)"
        )
    }
    if retrieval and name in retrieval:
        extra["retrieval_test_region"] = {
            kind: {k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()}
            for kind, r in retrieval[name].items()
        }
    return extra


def refresh_files(entry_id: str, paths: list[Path], manifest: Path | None = None) -> Path:
    """Record in the lock the checksums and sizes of ``paths`` as the files of entry ``entry_id``
    (its ``extra``, and the other entries, are kept), e.g. after ``wag figures --publish``;
    returns the lock's path."""
    index = Path(manifest) if manifest is not None else default_manifest_path()
    files = [file_record(p, index.parent) for p in sorted(paths)]
    return update_lock({entry_id: {"files": files}}, index)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--retrieval",
        default=None,
        help="JSON written by wag eval-retrieval --json (or wag eval-styles --json for --name "
        "or, with --camera, for the pose networks)",
    )
    ap.add_argument(
        "--name",
        default=None,
        choices=sorted(STYLE_NETWORKS),
        help="the multi-style pair NAME-baseline, NAME-trinomial instead of the Chicago networks",
    )
    ap.add_argument(
        "--only",
        nargs="+",
        default=None,
        choices=sorted(WRITTEN),
        help="just these networks' entries (e.g. multi-triplet)",
    )
    args = ap.parse_args(argv)
    retrieval = json.loads(Path(args.retrieval).read_text()) if args.retrieval else None
    names = NETWORKS if args.name is None else (f"{args.name}-baseline", f"{args.name}-trinomial")
    if args.only:
        names = tuple(args.only)
    changes = {f"ckpt-{n}": lock_record(n, retrieval) for n in names}
    path = update_lock(changes)
    relock(["measurement-fits"])  # make checkpoints has just refitted them
    manifest = load_manifest()
    for eid, rec in changes.items():
        for line in worlds_mismatch(manifest, eid, rec["extra"]):
            print(line)
    print(f"updated {path}: {[*changes, 'measurement-fits']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
