"""Write the ``ckpt-<network>`` entries of ``data_manifest.yaml`` (:data:`NETWORKS`).

    python -m wag.nn.manifest_entries [--retrieval runs/train/retrieval.json]
    python -m wag.nn.manifest_entries --name multi --retrieval runs/train/multi-styles.json
    python -m wag.nn.manifest_entries --only multi-triplet

Reads the shipped checkpoints (sha256, size, training time, configuration, validation
history) and, if given, the retrieval table written by ``wag eval-retrieval --json``, and
replaces only these entries in the manifest (the rest of the file is left byte for byte).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import yaml

from wag.data.manifest import default_manifest_path, load_manifest
from wag.io import write_text
from wag.nn.checkpoint import read_checkpoint
from wag.nn.shipped import CHECKPOINT_DIR

#: The networks of ``make checkpoints``, in training order.
NETWORKS = ("baseline", "trinomial", "triplet", "infonce")
COMMANDS = {
    "baseline": (
        "make checkpoints  # = wag train baseline --out runs/train/baseline "
        "--export wag/checkpoints/baseline.pt"
    ),
    **{
        name: (
            f"make checkpoints  # = wag train {name} --out runs/train/{name} "
            f"--set init=wag/checkpoints/baseline.pt --export wag/checkpoints/{name}.pt"
        )
        for name in NETWORKS[1:]
    },
}
#: The multi-style networks of ``make checkpoints STYLES=... NAME=...`` (issue 13): the four
#: VIGOR-like styles (``multi``, Singapore's networks) and VIGOR's cross-area pair (``cross``).
STYLE_NETWORKS = {
    "multi": ("manhattan,seattle,sanfrancisco,chicago", "1000-1015"),
    "cross": ("manhattan,seattle", "1000-1007"),
}
for _tag, (_styles, _seeds) in STYLE_NETWORKS.items():
    COMMANDS[f"{_tag}-baseline"] = (
        f"make checkpoints STYLES={_styles} SEEDS={_seeds} NAME={_tag}  # = wag train baseline "
        f"--styles {_styles} --world-seeds {_seeds} "
        f"--out runs/train/{_tag}-baseline --export wag/checkpoints/{_tag}-baseline.pt"
    )
    COMMANDS[f"{_tag}-trinomial"] = (
        f"make checkpoints STYLES={_styles} SEEDS={_seeds} NAME={_tag}  # = wag train trinomial "
        f"--styles {_styles} --world-seeds {_seeds} --out runs/train/{_tag}-trinomial "
        f"--set init=wag/checkpoints/{_tag}-baseline.pt "
        f"--export wag/checkpoints/{_tag}-trinomial.pt"
    )
#: Singapore's fine-stage network (issue 25): the triplet loss on the four styles' worlds
COMMANDS["multi-triplet"] = (
    "make fine-checkpoint  # = wag train triplet --styles manhattan,seattle,sanfrancisco,chicago "
    "--world-seeds 1000-1015 --out runs/train/multi-triplet --set init=multi-baseline "
    "--export wag/checkpoints/multi-triplet.pt"
)
_WORLDS = (
    "on positive pairs of 32 synthetic Chicago worlds (seeds 1000-1031, difficulty 0.6-1.4, one "
    "fresh aerial and ground capture per sample), validated on worlds 1900-1901: never on an "
    "experiment world (seed < 1000)"
)
DESCRIPTIONS = {
    "baseline": (
        "Siamese network (SAFA-style, small CPU backbone) trained from scratch with the binomial "
        f"loss {_WORLDS} (the paper's VIGOR network without trinomial training)."
    ),
    "trinomial": (
        "The baseline network trained further with the trinomial loss (paper Eq. 1-2, Table "
        "loss_params) on positive and semi-positive pairs of the same training worlds: WAG's "
        "network. Serves Chicago and Singapore, as in the paper."
    ),
    "triplet": (
        "The loss ablation's soft-margin triplet network (VIGOR's loss), fine-tuned from the "
        "baseline on the trinomial schedule and the same training worlds."
    ),
    "infonce": (
        "The loss ablation's InfoNCE network, fine-tuned from the baseline on the trinomial "
        "schedule and the same training worlds."
    ),
    "multi-baseline": (
        "Siamese network trained from scratch with the binomial loss on positive pairs of 64 "
        "synthetic worlds of four city styles (manhattan, seattle, sanfrancisco, chicago; seeds "
        "1000-1015 of each, difficulty 0.6-1.4, 512 pairs a world), validated on world 1900 of "
        "each style; never on an experiment world nor on Singapore. Singapore's baseline."
    ),
    "multi-trinomial": (
        "multi-baseline trained further with the trinomial loss (paper Eq. 1-2) on positive and "
        "semi-positive pairs of the same four-style worlds: WAG's network in Singapore."
    ),
    "multi-triplet": (
        "multi-baseline trained further with the soft-margin triplet loss on the same four-style "
        "worlds (the schedule of Chicago's triplet network): the network of Singapore's fine "
        "stage (wag-fine), whose similarity peaks at the agent; its fine sigma is fitted on the "
        "four styles' validation worlds."
    ),
    "cross-baseline": (
        "VIGOR's cross-area protocol: the binomial network trained on two styles only "
        "(manhattan, seattle; seeds 1000-1007 of each, 512 pairs a world), validated on world "
        "1900 of each; sanfrancisco, chicago and Singapore are unseen styles for it."
    ),
    "cross-trinomial": (
        "cross-baseline trained further with the trinomial loss on the same two styles (VIGOR's "
        "cross-area protocol)."
    ),
}


def entry_for(name: str, retrieval: dict | None) -> dict:
    """The manifest entry ``ckpt-<name>`` of the shipped checkpoint ``name``, with the numbers of
    ``retrieval`` (``wag eval-retrieval --json`` or ``wag eval-styles --json``) when it has them."""
    path = CHECKPOINT_DIR / f"{name}.pt"
    obj = read_checkpoint(path, verify_manifest=False)
    extra = _training_facts(obj)
    if name not in NETWORKS:  # a multi-style network: VIGOR's protocols (wag eval-styles)
        extra.update(_style_retrieval(name, retrieval))
    else:
        extra.update(_chicago_retrieval(name, retrieval))
    rel = path.resolve().relative_to(default_manifest_path().parent)
    return {
        "id": f"ckpt-{name}",
        "kind": "checkpoint",
        "description": DESCRIPTIONS[name],
        "source": (
            "Trained in this repository on the synthetic world (no external data or weights)."
        ),
        "license": "Same as wag.",
        "layout": (
            f"{rel}: torch.save dict "
            "(format wag-siamese v1: model_config, state_dict, payload_sha256, meta)"
        ),
        "root": "repo",
        "required": True,
        "command": COMMANDS[name],
        "used_by": [
            "wag.nn.load_checkpoint",
            "wag embed",
            "wag eval-retrieval",
            "experiments",
            "notebooks",
        ],
        "files": [{"path": str(rel), "sha256": obj["meta"]["sha256"], "size": path.stat().st_size}],
        "extra": extra,
    }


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


def replace_entries(text: str, entries: list[dict]) -> str:
    """Replace (or append) the blocks ``  - id: <id>`` of ``entries`` in the manifest text."""
    lines = text.rstrip("\n").split("\n")
    ids = {e["id"] for e in entries}
    out, skip = [], False
    for line in lines:
        if line.startswith("  - id: "):
            skip = line[len("  - id: ") :].strip() in ids
        elif skip and line and not line.startswith("    "):
            skip = False  # a comment or anything else at entry level ends the block
        if not skip:
            out.append(line)
    if out and out[-1].strip() == "entries: []":
        out[-1] = "entries:"
    block = yaml.safe_dump(entries, sort_keys=False, width=110, allow_unicode=False)
    out += ["  " + ln if ln else ln for ln in block.rstrip("\n").split("\n")]
    return "\n".join(out) + "\n"


def refresh_files(entry_id: str, paths: list[Path], manifest: Path | None = None) -> Path:
    """Rewrite the ``files`` list of entry ``entry_id`` with the checksums and sizes of ``paths``
    (the rest of the entry, and of the manifest, is kept), e.g. after ``wag figures --publish``."""
    from wag.data.manifest import file_record

    path = Path(manifest) if manifest is not None else default_manifest_path()
    text = path.read_text()
    raw = yaml.safe_load(text)
    entry = next((e for e in raw.get("entries") or [] if e.get("id") == entry_id), None)
    if entry is None:
        raise KeyError(f"{path} has no entry {entry_id!r}")
    entry["files"] = [file_record(p, path.parent) for p in sorted(paths)]
    write_text(path, replace_entries(text, [entry]))
    load_manifest(path)  # still valid
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--retrieval",
        default=None,
        help="JSON written by wag eval-retrieval --json (or wag eval-styles --json for --name)",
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
        choices=sorted(COMMANDS),
        help="just these networks' entries (e.g. multi-triplet)",
    )
    args = ap.parse_args(argv)
    retrieval = json.loads(Path(args.retrieval).read_text()) if args.retrieval else None
    names = NETWORKS if args.name is None else (f"{args.name}-baseline", f"{args.name}-trinomial")
    if args.only:
        names = tuple(args.only)
    entries = [entry_for(n, retrieval) for n in names]
    path = default_manifest_path()
    write_text(path, replace_entries(path.read_text(), entries))
    load_manifest(path)  # still valid
    print(f"updated {path}: {[e['id'] for e in entries]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
