"""Training of the Siamese network: presets, the epoch loop, validation, checkpoints, resume.

Presets mirror the paper's schedule at CPU scale: ``baseline`` trains with the binomial loss
from scratch on positive pairs only (the semi-positive aerial images are not in its batches,
as in networks trained for one-to-one retrieval); ``trinomial`` starts from the baseline
checkpoint and trains more epochs with the trinomial loss, batches holding each sample's
positive and semi-positive aerial images (paper: 30 + 15 epochs). ``pose`` (issue 28, ReWAG)
trains the pose-aware network (:mod:`wag.nn.pose`, ``model.kind: pose``) for a limited-FOV
camera (``data.camera``, ``wag train --camera fov90``): pinhole views of the cached panorama
pairs at random headings, labels over (tile, heading bin) (:mod:`wag.nn.pose_data`), both
backbones initialised from a panorama network (``init``), validation with heading.

:func:`train` (the hloc-style stage) writes into ``out_dir``:

* ``last.pt``: full state after each finished epoch (weights, optimizer, scheduler, history),
  written atomically; rerunning the same command resumes from it;
* ``final.pt``: weights and metadata only (what ships in ``wag/checkpoints/``);
* ``history.json``: per-epoch train/validation figures.

Determinism: every draw comes from generators seeded by ``(seed, epoch)`` (batch order,
augmentation) or ``seed`` (initial weights), so on CPU a run and an interrupted-and-resumed
run give identical weights.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from wag.config import (
    ConfigError,
    Schema,
    bad_setting,
    check,
    choice,
    flag,
    int_list,
    integer,
    is_integer,
    is_number,
    merge,
    number,
    resolve,
    rule,
)
from wag.data.vigor import GET_VIGOR, PROTOCOL_CITIES
from wag.io import write_json
from wag.nn.batches import Batch, collate, hard_negatives, mined_batches, non_overlapping_batches
from wag.nn.checkpoint import (
    CheckpointError,
    checkpoint_name,
    checkpoint_worlds,
    model_from_checkpoint,
    read_checkpoint,
    save_checkpoint,
)
from wag.nn.data import SOURCES, build_pair_dataset, expand_seeds, split_worlds
from wag.nn.losses import LOSSES, TrinomialParams, get_loss, pair_labels
from wag.nn.model import ModelConfig, SiameseNet, default_device, load_vgg16_weights
from wag.nn.pose import PoseModelConfig, PoseNet, is_pose_config
from wag.nn.pose_data import (
    PoseBatchSet,
    camera_problem,
    pose_batch_loss,
    pose_init_problem,
    pose_model_config,
    pose_model_from_init,
    pose_settings,
    validate_pose,
)
from wag.nn.pose_views import with_views
from wag.retrieval import ranks_of_true
from wag.world.config import world_config
from wag.world.dataset import CAPTURE_MODES

DEFAULTS: dict = {
    "data": {
        "source": "world",
        # world groups {name, seeds, difficulty, overrides} (wag.nn.data.world_specs); training
        # and validation worlds use seeds >= 1000 only: experiments run in unseen worlds
        "worlds": [{"name": "chicago", "seeds": "1000-1031", "difficulty": [0.6, 1.4]}],
        "val_worlds": [{"name": "chicago", "seeds": "1900-1901"}],  # None: the training worlds
        # "sample": a fresh aerial and ground capture (sun, colour, season, cars...) per sample;
        # "world": the world's own captures
        "captures": "sample",
        "patches": [1, 2],  # sample each world in n chunk-aligned windows of k x k chunks
        "workers": 2,  # worlds rendered in parallel processes
        "n_train": 16384,  # 512 per training world
        "n_val": 512,
        "n_test": 512,
        "aerial_px": 64,
        "pano_hw": [32, 128],
        "seed": 0,
        "augment": True,
        # positives as in the paper and VIGOR: location anywhere in the aerial image's central box
        # (|d| < W/4), not exactly centred; exactly centred positives teach a network that only
        # matches pixel-exact alignments, which grid tiles never give
        "pos_jitter_frac": 0.25,
        "min_sep_footprints": 2.0,  # batch samples at least this many footprints apart
        "root": None,  # real-data sources: dataset folder
        "protocol": None,
        # issue 28: a limited-field-of-view camera (fovNN, fov60-100) with model.kind pose: the
        # ground image is the pinhole view of each cached panorama at a random heading
        # (wag.nn.pose_data); None: the 360-degree panorama
        "camera": None,
        "ground_hw": [32, 32],  # the pinhole image's (H, W), pixels (model.kind pose)
        # pose: share of training samples whose ground image is a ray-cast view of the camera
        # (wag.nn.pose_views, rendered once per sample and cached) instead of the panorama's
        # bilinear reprojection (smoother than a camera image)
        "view_share": 0.0,
    },
    "model": {
        "kind": "siamese",  # siamese (panorama, north-up tile) | pose (wag.nn.pose.PoseNet)
        "headings": 16,  # pose: K heading bins of each tile
        "crop_cols": 4,  # pose: feature columns kept around a heading (of 16), None: all
        "backbone": "small",
        "channels": [32, 48, 64, 64],
        "heads": 8,
        "dim": 128,
        "vgg16_weights": None,
    },
    "loss": {
        "name": "binomial",  # binomial | trinomial | triplet | infonce
        "semi_in_batch": False,  # put each sample's semi-positive aerial image in the batch
        "a_p": 5.0,
        "m_p": 0.0,
        "a_s": 6.0,
        "m_s": 0.3,
        "a_n": 20.0,
        "m_n": 0.7,
        "alpha": 10.0,  # triplet
        "temperature": 0.1,  # infonce
        "neighbour_bins_semi": True,  # pose: the own tile's bins +-1 are semi-positives (ReWAG)
        # pose: the off-centre (semi-positive) tile at the right bin is a positive: in a grid
        # database the agent stands anywhere in its tile
        "semi_as_positive": False,
    },
    "optim": {
        "lr": 1.0e-3,
        "weight_decay": 1.0e-4,
        "epochs": 16,
        "batch_size": 32,
        "schedule": "cosine",
        "warmup_steps": 50,
    },
    # VIGOR-style hard-negative mining: each epoch, embed the training set with the current
    # network and build batches around every anchor's hardest admissible negatives
    # (wag.nn.batches.mined_batches); hard_frac 0 keeps random non-overlapping batches
    "mining": {"hard_frac": 0.0, "topk": 16},
    "init": None,  # checkpoint (name or path) to start from
    "seed": 0,
    "device": "auto",  # auto | cpu | cuda
    "threads": 2,  # on a shared, oversubscribed CPU use 1: two torch threads then stall each other
    "num_workers": 0,
}

PRESETS: dict[str, dict] = {
    "baseline": {},
    "trinomial": {
        "init": "baseline",
        "loss": {"name": "trinomial", "semi_in_batch": True},
        "optim": {"lr": 5.0e-5, "epochs": 6, "warmup_steps": 0},
    },
    # the loss ablation's extra losses, fine-tuned from the baseline on the trinomial schedule
    "triplet": {
        "init": "baseline",
        "loss": {"name": "triplet", "semi_in_batch": True},
        "optim": {"lr": 5.0e-5, "epochs": 6, "warmup_steps": 0},
    },
    "infonce": {
        "init": "baseline",
        "loss": {"name": "infonce", "semi_in_batch": True},
        "optim": {"lr": 5.0e-5, "epochs": 6, "warmup_steps": 0},
    },
    # issue 28: the pose-aware network (ReWAG) for a limited field of view; both backbones start
    # from the four-style panorama network, SAFA and the projections fresh
    "pose": {
        "init": "multi-trinomial",
        "data": {"camera": "fov90"},
        "model": {"kind": "pose"},
        "loss": {"name": "trinomial", "semi_in_batch": True},
        "optim": {"lr": 5.0e-4, "epochs": 8, "warmup_steps": 50},
    },
    # a very small run for tests and smoke checks
    "tiny": {
        "data": {
            "worlds": [{"name": "chicago", "seeds": [1000]}],
            "val_worlds": None,
            "captures": "world",
            "patches": None,
            "workers": 1,
            "n_train": 256,
            "n_val": 64,
            "n_test": 64,
            "pano_hw": [32, 128],
            "pos_jitter_frac": 0.0,
        },
        "model": {"channels": [16, 16, 32, 32], "heads": 2, "dim": 32},
        "optim": {"epochs": 5, "batch_size": 32, "lr": 3.0e-3, "warmup_steps": 0},
    },
}


#: training and validation world seeds of each style (``wag train --styles``): 16 training
#: worlds and one validation world per style (four styles: 64 worlds, 32,768 pairs; with 8 a
#: style, as many worlds as the Chicago-only default, the networks validated worse)
STYLE_SEEDS = "1000-1015"
STYLE_VAL_SEEDS = "1900"
#: training pairs of each world with ``--styles`` (the Chicago-only default's 16,384 / 32)
PAIRS_PER_WORLD = 512


def style_worlds(
    styles: str | list[str], seeds: str | None = None, val_seeds: str | None = None
) -> dict:
    """The ``data`` overrides that train on several city styles: ``worlds`` holds one group per
    style (``seeds``, default :data:`STYLE_SEEDS`, with the default difficulty spread),
    ``val_worlds`` one per style (``val_seeds``, default :data:`STYLE_VAL_SEEDS`), and ``n_train``
    :data:`PAIRS_PER_WORLD` pairs per training world (two styles: half the data of four).
    ``styles`` is a list or a comma-separated string of world presets; Singapore, the transfer
    test, is refused.
    """
    from wag.world.config import PRESETS as WORLD_PRESETS

    names = [s.strip() for s in (styles.split(",") if isinstance(styles, str) else styles)]
    names = [s for s in names if s]
    if not names:
        raise ConfigError("--styles: name at least one style, e.g. manhattan,seattle")
    unknown = [s for s in names if s not in WORLD_PRESETS]
    if unknown:
        raise ConfigError(
            f"--styles: unknown style(s) {unknown}; choose from {sorted(WORLD_PRESETS)}"
        )
    if "singapore" in names:
        raise ConfigError(
            "--styles: singapore is the transfer test (a city no network is trained on); "
            "train on the other styles"
        )
    if len(set(names)) != len(names):
        raise ConfigError(f"--styles: a style is named twice in {names}")
    diff = DEFAULTS["data"]["worlds"][0]["difficulty"]
    n_worlds = len(names) * len(expand_seeds(seeds or STYLE_SEEDS))
    return {
        "n_train": PAIRS_PER_WORLD * n_worlds,
        "worlds": [
            {"name": s, "seeds": seeds or STYLE_SEEDS, "difficulty": list(diff)} for s in names
        ],
        "val_worlds": [{"name": s, "seeds": val_seeds or STYLE_VAL_SEEDS} for s in names],
    }


def style_world_sets(
    styles: str | list[str], seeds: str | None = None, val_seeds: str | None = None
) -> list[str]:
    """:func:`style_worlds` as ``--set`` strings (what ``wag train --styles`` adds)."""
    import json

    d = style_worlds(styles, seeds, val_seeds)
    return [
        f"data.worlds={json.dumps(d['worlds'])}",
        f"data.val_worlds={json.dumps(d['val_worlds'])}",
        f"data.n_train={d['n_train']}",
    ]


def train_config(
    preset: str | None = "baseline", overrides: dict | None = None, *, where: str = "--set"
) -> dict:
    """The resolved configuration, checked by :func:`validate_train_config` (strict: unknown
    keys and bad values raise ``ConfigError``); ``where`` names the overrides' source in errors."""
    conf = resolve(DEFAULTS, PRESETS, preset, overrides, kind="training preset", where=where)
    validate_train_config(conf)
    return conf


_TRINOMIAL_KEYS = [f.name for f in dataclasses.fields(TrinomialParams)]

# The cross-field rules of a training configuration: (value, conf, context) -> what the value
# must be, or None (wag.config.Problem); they may raise ConfigError themselves.


def _cuda_here(device: str, conf: dict, context: Any) -> str | None:
    if device == "cuda" and not torch.cuda.is_available():
        return "torch sees no CUDA device here; use auto or cpu"
    return None


def _model_sizes(model: dict, conf: dict, context: Any) -> None:
    try:
        model_config_of(conf)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"model/data sizes: {exc}") from None


def _camera_known(camera: Any, conf: dict, context: Any) -> str | None:
    return camera_problem(camera, conf["model"]["kind"])


def _vigor_root(root: Any) -> bool:
    return bool(root) and (Path(str(root)).expanduser() / "splits").is_dir()


def _worlds_render(worlds: Any, conf: dict, context: Any) -> None:
    for split in ("train", "val"):
        for w in split_worlds(conf["data"], split):  # seeds >= TRAIN_SEED_MIN, known keys
            if str(w["name"]).startswith(("real:", "vigor:")):
                continue  # opened (and checked) when the pairs are built
            if w["difficulty"] is not None and not is_number(w["difficulty"]):
                raise bad_setting("data.worlds difficulty", w["difficulty"], "must be a number")
            try:
                world_config(w["name"], w["difficulty"], w["overrides"])
            except (ConfigError, ValueError) as exc:
                raise ConfigError(f"data.worlds ({w['name']!r}): {exc}") from None


def _init_matches(init: Any, conf: dict, context: Any) -> None:
    if init is None:
        return
    try:
        obj = read_checkpoint(str(init))
    except CheckpointError as exc:
        raise ConfigError(f"init={init!r}: {exc}") from None
    if conf["model"]["kind"] == "pose":
        try:
            pose_init_problem(obj, model_config_of(conf))
        except ValueError as exc:
            raise ConfigError(f"init={init!r}: {exc}") from None
        return
    if is_pose_config(obj["model_config"]):
        raise ConfigError(f"init={init!r} is a pose network; set model.kind=pose (--camera)")
    held, mc = ModelConfig.from_dict(obj["model_config"]), model_config_of(conf)
    if held != mc:
        raise ConfigError(
            f"init={init!r} holds {held}, the configuration asks for {mc}; make model/data "
            "sizes match the init checkpoint"
        )


_VIGOR, _WORLD = ("data.source", "vigor"), ("data.source", "world")
_POSITIVE = "must be a positive number, e.g. 0.001"

#: The rules of a training configuration (:func:`validate_train_config`), checked in order.
TRAIN_SCHEMA = Schema(
    (
        choice("data.source", lambda: ["world", *SOURCES], help="where the pairs come from"),
        choice("model.kind", ["siamese", "pose"], help="panorama network or pose-aware (FOV)"),
        check("data.camera", _camera_known, "null or a camera name (fov90, fov60-100)"),
        int_list("data.ground_hw", 2, help="the pinhole image's (H, W), pixels (pose)"),
        integer("model.headings", 1, help="pose: heading bins per tile"),
        integer("model.crop_cols", 1, null=True, help="pose: feature columns per heading"),
        flag("loss.neighbour_bins_semi", help="pose: neighbouring bins are semi-positives"),
        flag(
            "loss.semi_as_positive", help="pose: the off-centre tile at the right bin is a positive"
        ),
        number("data.view_share", "[0, 1]", help="pose: share of ray-cast training views"),
        rule(
            "data.view_share",
            lambda v: v == 0,
            "must be 0 unless model.kind is pose and data.source world (views are rendered)",
            when=("model.kind", "siamese"),
        ),
        rule(
            "mining.hard_frac",
            lambda v: v == 0,
            "must be 0 with model.kind pose (no hard-negative mining of pose networks yet)",
            when=("model.kind", "pose"),
        ),
        integer("data.n_train", 1, help="training pairs"),
        integer("data.n_val", 1),
        integer("data.n_test", 1),
        integer("data.aerial_px", 8, help="the aerial image's side, pixels"),
        integer("model.heads", 1),
        integer("model.dim", 1, help="the embedding's size"),
        integer("optim.epochs", 1),
        integer("optim.batch_size", 2),
        integer("optim.warmup_steps", 0),
        integer("seed", 0),
        integer("data.seed", 0),
        integer("threads", 1),
        integer("num_workers", 0),
        integer("mining.topk", 1),
        int_list("data.pano_hw", 2, help="the panorama's (H, W), pixels"),
        int_list("model.channels", 4),
        number("data.pos_jitter_frac", "[0, 0.5]"),
        number("data.min_sep_footprints", "[0, inf]"),
        number("optim.weight_decay", "[0, inf]"),
        number("mining.hard_frac", "[0, 1]", help="share of mined hard negatives"),
        *(number(f"loss.{k}", "[-inf, inf]") for k in _TRINOMIAL_KEYS),
        number("optim.lr", "> 0", want=_POSITIVE),
        number("loss.alpha", "> 0", want=_POSITIVE, help="the triplet loss's scale"),
        number("loss.temperature", "> 0", want=_POSITIVE, help="the InfoNCE temperature"),
        flag("data.augment"),
        flag("loss.semi_in_batch"),
        choice("loss.name", lambda: sorted(LOSSES)),
        choice("optim.schedule", ["constant", "cosine"]),
        choice("device", ["auto", "cpu", "cuda"]),
        check("device", _cuda_here, "a device torch sees"),
        check("model", _model_sizes, "sizes the network can take"),
        rule(
            "data.root",
            _vigor_root,
            f"needs a VIGOR folder holding splits/; {GET_VIGOR}",
            "a VIGOR folder holding splits/",
            when=_VIGOR,
        ),
        rule(
            "data.protocol",
            lambda v: v is None or v in PROTOCOL_CITIES,
            f"choose one of {sorted(PROTOCOL_CITIES)}",
            f"null or one of {sorted(PROTOCOL_CITIES)}",
            when=_VIGOR,
        ),
        choice("data.captures", list(CAPTURE_MODES), when=_WORLD),
        rule(
            "data.patches",
            lambda p: (
                p is None
                or (
                    isinstance(p, list | tuple)
                    and len(p) == 2
                    and all(is_integer(v) and v >= 1 for v in p)
                )
            ),
            "must be null or [n_patches, patch_chunks] (ints >= 1)",
            when=_WORLD,
        ),
        integer("data.workers", 1, when=_WORLD, help="worlds rendered in parallel processes"),
        check("data.worlds", _worlds_render, "world groups of known presets", when=_WORLD),
        rule(
            "model.vgg16_weights",
            lambda v: v is None or Path(str(v)).expanduser().is_file(),
            "must be null or an existing file",
        ),
        check("init", _init_matches, "null or a checkpoint of the same sizes"),
    )
)


def validate_train_config(conf: dict) -> None:
    """Check every setting of a resolved training configuration before any pair is rendered
    (:data:`TRAIN_SCHEMA`).

    Types and ranges, the choices (data source, loss, schedule, device), the model's sizes, that
    ``init`` is a shipped checkpoint or a readable one of the same architecture, and that the data
    roots and weight files exist. Raises :class:`ConfigError` naming the setting and the fix.
    """
    TRAIN_SCHEMA.validate(conf)


def model_config_of(conf: dict) -> ModelConfig | PoseModelConfig:
    m, d = conf["model"], conf["data"]
    if m.get("kind") == "pose":
        return pose_model_config(conf)
    return ModelConfig(
        backbone=m["backbone"],
        channels=tuple(m["channels"]),
        heads=int(m["heads"]),
        dim=int(m["dim"]),
        aerial_px=int(d["aerial_px"]),
        pano_hw=tuple(d["pano_hw"]),
    )


def make_loss(loss_conf: dict):
    """``fn(sim, labels) -> scalar`` for the configured loss."""
    fn = get_loss(loss_conf["name"])
    if loss_conf["name"] in ("binomial", "trinomial"):
        params = TrinomialParams(
            *(float(loss_conf[k]) for k in ("a_p", "m_p", "a_s", "m_s", "a_n", "m_n"))
        )
        return lambda s, lab: fn(s, lab, params)
    if loss_conf["name"] == "triplet":
        return lambda s, lab: fn(s, lab, float(loss_conf["alpha"]))
    return lambda s, lab: fn(s, lab, float(loss_conf["temperature"]))


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return default_device()
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError(
            "device 'cuda' was asked for but torch sees no CUDA device; use device=auto or cpu"
        )
    return torch.device(name)


def lr_factor(step: int, total: int, conf: dict) -> float:
    """Learning-rate multiplier: linear warm-up then cosine decay to 5 % (or constant)."""
    warm = int(conf["warmup_steps"])
    if step < warm:
        return (step + 1) / warm
    if conf["schedule"] == "constant":
        return 1.0
    t = (step - warm) / max(1, total - warm)
    return 0.05 + 0.95 * 0.5 * (1.0 + math.cos(math.pi * min(1.0, t)))


def epoch_batches(
    ds,
    conf: dict,
    epoch: int,
    *,
    shuffle_seed: int,
    model: SiameseNet | None = None,
    device: torch.device | None = None,
) -> list[np.ndarray]:
    """The batches of ``epoch``: random non-overlapping ones, or (``mining.hard_frac`` > 0 and
    a ``model`` given) batches mined around hard negatives under the current weights."""
    rng = np.random.default_rng([shuffle_seed, epoch, 17])
    sep = float(conf["data"]["min_sep_footprints"]) * float(ds.footprint_m)
    bs = int(conf["optim"]["batch_size"])
    frac = float(conf.get("mining", {}).get("hard_frac", 0.0))
    if frac <= 0.0 or model is None:
        return non_overlapping_batches(ds.locations_xy, bs, sep, rng)
    g, a = embed_pair_set(model, ds, device or torch.device("cpu"))
    nb = hard_negatives(g @ a.T, ds.locations_xy, sep, int(conf["mining"]["topk"]))
    return mined_batches(ds.locations_xy, nb, bs, sep, rng, frac)


@torch.no_grad()
def embed_pair_set(
    model: SiameseNet, ds, device: torch.device, chunk: int = 256
) -> tuple[np.ndarray, np.ndarray]:
    """Ground and positive-aerial embeddings ``(N, D)`` float32 of every sample (eval mode, no
    augmentation); the model is returned to training mode."""
    model.eval()
    g, a = [], []
    for start in range(0, len(ds), chunk):
        b = collate([ds[k] for k in range(start, min(len(ds), start + chunk))], False, None, device)
        eg, ea = model(b.ground, b.aerial)
        g.append(eg.float().cpu().numpy())
        a.append(ea.float().cpu().numpy())
    model.train()
    return np.concatenate(g), np.concatenate(a)


@torch.no_grad()
def validate(model: SiameseNet, ds, conf: dict, loss_fn, device: torch.device) -> dict[str, float]:
    """Loss of the configured kind on fixed validation batches, and recall@1 of positive and
    semi-positive pairs within the validation set (each ground image against all positive,
    respectively all semi-positive, aerial images of the set). A pose network: R@1 over
    (tile, heading), over tiles and the heading error (:func:`wag.nn.pose_data.validate_pose`)."""
    if isinstance(model, PoseNet):
        batches = epoch_batches(ds, conf, 0, shuffle_seed=12345)
        return validate_pose(model, ds, batches, conf, loss_fn, device)
    model.eval()
    with_semi = bool(conf["loss"]["semi_in_batch"])
    batches = epoch_batches(ds, conf, 0, shuffle_seed=12345)
    losses = []
    for idx in batches:
        b = collate([ds[int(k)] for k in idx], with_semi, None, device)
        eg, ea = model(b.ground, b.aerial)
        losses.append(float(loss_fn(eg @ ea.T, pair_labels(b.size, with_semi, device=device))))
    eg, epos, esemi = [], [], []
    for start in range(0, len(ds), 128):
        b = collate([ds[k] for k in range(start, min(len(ds), start + 128))], True, None, device)
        g, a = model(b.ground, b.aerial)
        eg.append(g)
        epos.append(a[: b.size])
        esemi.append(a[b.size :])
    eg, epos, esemi = torch.cat(eg), torch.cat(epos), torch.cat(esemi)
    out = {"val_loss": float(np.mean(losses)) if losses else float("nan")}
    for name, ea in (("pos", epos), ("semi", esemi)):
        sim = eg @ ea.T
        rank = ranks_of_true(sim.float().cpu().numpy(), np.arange(len(sim)))  # the one tie rule
        out[f"val_{name}_r1"] = float(np.mean(rank < 1))
        out[f"val_{name}_r5"] = float(np.mean(rank < 5))
        out[f"val_{name}_sim"] = float(sim.diagonal().mean())
    model.train()
    return out


class _BatchSet(torch.utils.data.Dataset):
    """Batch ``k`` of an epoch, collated on CPU; augmentation drawn from ``(seed, epoch, k)``."""

    def __init__(
        self, ds, batches: list[np.ndarray], with_semi: bool, aug_seed: int | None, epoch: int
    ) -> None:
        self.ds, self.batches, self.with_semi, self.aug_seed, self.epoch = (
            ds,
            batches,
            with_semi,
            aug_seed,
            epoch,
        )

    def __len__(self) -> int:
        return len(self.batches)

    def __getitem__(self, k: int) -> Batch:
        rng = (
            None
            if self.aug_seed is None
            else np.random.default_rng([self.aug_seed, self.epoch, k, 29])
        )
        return collate([self.ds[int(i)] for i in self.batches[k]], self.with_semi, rng)


def batch_loader(
    ds,
    batches,
    with_semi: bool,
    aug_seed: int | None,
    epoch: int,
    num_workers: int,
    pose: dict | None = None,
    seed: int = 0,
) -> torch.utils.data.DataLoader:
    """Iterate the collated batches of an epoch in order (``num_workers`` > 0: in worker
    processes); ``pose`` (:func:`wag.nn.pose_data.pose_settings`): pose batches, headings drawn
    from ``(seed, epoch, batch)``."""
    batch_set = (
        _BatchSet(ds, batches, with_semi, aug_seed, epoch)
        if pose is None
        else PoseBatchSet(ds, batches, with_semi, seed, epoch, pose)
    )
    return torch.utils.data.DataLoader(
        batch_set,
        batch_size=None,
        shuffle=False,
        num_workers=num_workers,
        collate_fn=lambda b: b,
    )


def _build_model(conf: dict, device: torch.device) -> tuple[SiameseNet | PoseNet, dict]:
    torch.manual_seed(int(conf["seed"]))
    mc = model_config_of(conf)
    init_meta: dict = {}
    if conf["init"] is not None:
        obj = read_checkpoint(conf["init"])
        if isinstance(mc, PoseModelConfig):  # a pose network or a panorama one's backbones
            model = pose_model_from_init(obj, mc)
        else:
            model = model_from_checkpoint(obj)
        if model.config != mc:
            raise CheckpointError(
                f"init checkpoint {conf['init']} holds {model.config}, the configuration asks "
                f"for {mc}; make model/data sizes match the init checkpoint"
            )
        init_meta = {  # by name and sha256, never a path of this machine
            "init": checkpoint_name(conf["init"], obj["meta"]["sha256"]),
            "init_sha256": obj["meta"]["sha256"],
            "init_epochs": obj["meta"].get("epochs_total", obj["meta"].get("epoch")),
            "train_worlds": checkpoint_worlds(obj["meta"])["train"],
            "val_worlds": checkpoint_worlds(obj["meta"])["val"],
        }
    elif isinstance(mc, PoseModelConfig):
        model = PoseNet(mc)
    else:
        model = SiameseNet(mc)
        if mc.backbone == "vgg16" and conf["model"]["vgg16_weights"]:
            load_vgg16_weights(model.ground.backbone, conf["model"]["vgg16_weights"])
            load_vgg16_weights(model.aerial.backbone, conf["model"]["vgg16_weights"])
    return model.to(device), init_meta


@dataclass
class _RunState:
    """Where a training run stands: the model and what the next epoch continues from."""

    model: SiameseNet
    init_meta: dict
    history: list[dict] = field(default_factory=list)
    start_epoch: int = 0
    elapsed_s: float = 0.0
    train_state: dict | None = None  # optimizer and scheduler state of a resumed run


def _resume_or_start(conf: dict, last: Path, device: torch.device) -> _RunState:
    """The state saved in ``last`` (``last.pt``) if it exists and was written by the same
    configuration (else :class:`CheckpointError`), or a fresh model."""
    if not last.exists():
        model, init_meta = _build_model(conf, device)
        return _RunState(model, init_meta)
    obj = read_checkpoint(last)
    saved = obj["meta"].get("train_config")
    try:  # a run written before an option existed resumes under the option's default
        saved = merge(DEFAULTS, saved, where=str(last))
    except ConfigError as exc:
        raise CheckpointError(
            f"{last} was written with options this version no longer has ({exc}); "
            f"use another --out folder (or delete {last})"
        ) from exc
    init_meta = dict(obj["meta"].get("init_meta") or {})
    # the init by its bytes: the run records its name, the configuration may give a path
    want = None if conf["init"] is None else read_checkpoint(str(conf["init"]))["meta"]["sha256"]
    if _comparable(saved) != _comparable(conf) or init_meta.get("init_sha256") != want:
        raise CheckpointError(
            f"{last} was written by a different configuration; resume with the same one "
            f"or use another --out folder (or delete {last})"
        )
    if init_meta.get("init") is not None:  # a run from before init was recorded by name
        init_meta["init"] = checkpoint_name(init_meta["init"], init_meta["init_sha256"])
    return _RunState(
        model_from_checkpoint(obj).to(device),
        init_meta,
        list(obj["meta"]["history"]),
        int(obj["meta"]["epoch"]),
        float(obj["meta"].get("train_seconds", 0.0)),
        obj["train_state"],
    )


def _optimiser(
    conf: dict, state: _RunState, train_ds
) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.LambdaLR]:
    """AdamW and the warm-up + cosine schedule over all epochs (:func:`lr_factor`), restored
    from ``state`` when the run resumes."""
    opt = torch.optim.AdamW(
        state.model.parameters(),
        lr=float(conf["optim"]["lr"]),
        weight_decay=float(conf["optim"]["weight_decay"]),
    )
    steps_per_epoch = len(epoch_batches(train_ds, conf, 0, shuffle_seed=int(conf["seed"])))
    if steps_per_epoch == 0:
        raise ValueError(
            f"training set of {len(train_ds)} samples gives no full batch of "
            f"{conf['optim']['batch_size']}; lower optim.batch_size or raise data.n_train"
        )
    total = steps_per_epoch * int(conf["optim"]["epochs"])
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: lr_factor(s, total, conf["optim"]))
    if state.train_state is not None:
        opt.load_state_dict(state.train_state["optimizer"])
        sched.load_state_dict(state.train_state["scheduler"])
    return opt, sched


def _train_epoch(
    model: SiameseNet,
    opt: torch.optim.Optimizer,
    sched: torch.optim.lr_scheduler.LambdaLR,
    train_ds,
    conf: dict,
    epoch: int,
    loss_fn,
    device: torch.device,
    desc: str,
    progress: bool,
) -> tuple[float, int]:
    """One epoch of optimiser steps; returns the summed loss (times batch size) and the number
    of samples seen."""
    t0 = time.perf_counter()
    with_semi = bool(conf["loss"]["semi_in_batch"])
    batches = epoch_batches(
        train_ds, conf, epoch, shuffle_seed=int(conf["seed"]), model=model, device=device
    )
    pose = pose_settings(conf) if isinstance(model, PoseNet) else None
    loader = batch_loader(
        train_ds,
        batches,
        with_semi,
        int(conf["seed"]) if conf["data"]["augment"] else None,
        epoch,
        int(conf["num_workers"]),
        pose,
        int(conf["seed"]),
    )
    bar = tqdm(loader, desc=desc, unit="batch", disable=not progress, leave=False)
    run_loss, n_samples = 0.0, 0
    for b in bar:
        if pose is not None:
            loss = pose_batch_loss(model, b, loss_fn, pose, device)
        else:
            b = Batch(b.ground.to(device), b.aerial.to(device), b.with_semi)
            eg, ea = model(b.ground, b.aerial)
            loss = loss_fn(eg @ ea.T, pair_labels(b.size, with_semi, device=device))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        run_loss += float(loss.detach()) * b.size
        n_samples += b.size
        rate = n_samples / max(1e-9, time.perf_counter() - t0)
        bar.set_postfix(loss=f"{run_loss / n_samples:.4f}", samples_s=f"{rate:.0f}")
    return run_loss, n_samples


def _save_epoch(
    out_dir: Path,
    state: _RunState,
    opt: torch.optim.Optimizer,
    sched: torch.optim.lr_scheduler.LambdaLR,
    base_meta: dict,
) -> None:
    """``last.pt`` (weights, optimiser and schedule: what a resume needs) and ``history.json``
    after an epoch (the last row of ``state.history``)."""
    epoch = int(state.history[-1]["epoch"])
    meta = {
        **base_meta,
        "epoch": epoch,
        "epochs_total": epoch + int(state.init_meta.get("init_epochs") or 0),
        "history": state.history,
        "train_seconds": state.elapsed_s,
    }
    save_checkpoint(
        out_dir / "last.pt",
        state.model,
        meta,
        {"optimizer": opt.state_dict(), "scheduler": sched.state_dict()},
    )
    write_json(out_dir / "history.json", state.history)


def _finish(out_dir: Path, epochs: int) -> Path:
    """``final.pt`` (weights and metadata only) once ``last.pt`` holds every epoch."""
    obj = read_checkpoint(out_dir / "last.pt")
    final = out_dir / "final.pt"
    if int(obj["meta"]["epoch"]) >= epochs:
        meta = {k: v for k, v in obj["meta"].items() if k not in ("sha256", "path")}
        save_checkpoint(final, model_from_checkpoint(obj), meta, None)
    return final


def train(
    conf: dict,
    out_dir: str | Path,
    *,
    preset: str = "custom",
    datasets: tuple | None = None,
    progress: bool = True,
    stop_after_epochs: int | None = None,
) -> Path:
    """Train (or resume) a network; returns the path of ``final.pt``.

    Args:
        conf: a resolved configuration (:func:`train_config`).
        out_dir: run folder; an existing ``last.pt`` there is resumed if its configuration
            matches ``conf`` (else :class:`CheckpointError`).
        preset: name recorded in the checkpoint metadata.
        datasets: ``(train, val)`` pair datasets (default: :func:`wag.nn.data.build_pair_dataset`).
        stop_after_epochs: stop (as if interrupted) after this many epochs of this call.
    """
    out_dir = Path(out_dir)
    torch.set_num_threads(int(conf["threads"]))
    device = resolve_device(conf["device"])
    if datasets is None:
        datasets = (
            build_pair_dataset(conf["data"], "train", progress),
            build_pair_dataset(conf["data"], "val", progress),
        )
    if conf["model"]["kind"] == "pose" and float(conf["data"]["view_share"]) > 0:
        datasets = with_views(tuple(datasets), conf, progress)  # ray-cast camera views
    train_ds, val_ds = datasets
    loss_fn = make_loss(conf["loss"])
    epochs = int(conf["optim"]["epochs"])
    state = _resume_or_start(conf, out_dir / "last.pt", device)
    opt, sched = _optimiser(conf, state, train_ds)
    state.model.train()
    base_meta = _base_meta(conf, preset, state, train_ds, val_ds)
    end = (
        epochs if stop_after_epochs is None else min(epochs, state.start_epoch + stop_after_epochs)
    )
    for epoch in range(state.start_epoch, end):
        desc = f"{preset} epoch {epoch + 1}/{epochs}"
        row = _epoch_row(state, opt, sched, datasets, conf, epoch, loss_fn, device, desc, progress)
        state.history.append(row)
        if progress:
            tqdm.write(
                f"{desc}: " + ", ".join(f"{k}={v:.4g}" for k, v in row.items() if k != "epoch")
            )
        _save_epoch(out_dir, state, opt, sched, base_meta)
    return _finish(out_dir, epochs)


def _base_meta(conf: dict, preset: str, state: _RunState, train_ds, val_ds) -> dict:
    """The metadata every checkpoint of the run records: preset, configuration (``init`` by
    name), the init's metadata, the training world and the worlds trained and validated on."""
    recorded = copy.deepcopy(conf)
    recorded["init"] = state.init_meta.get("init")  # its name (and sha256 in init_meta)
    return {
        "preset": preset,
        "train_config": recorded,
        "init_meta": state.init_meta,
        "world": _world_meta(train_ds),
        # the unseen-worlds protocol: the runner refuses these worlds as experiment worlds
        "train_worlds": _worlds_of(train_ds, state.init_meta.get("train_worlds")),
        "val_worlds": _worlds_of(val_ds, state.init_meta.get("val_worlds")),
        "torch": str(torch.__version__),
        **({"camera": conf["data"]["camera"]} if isinstance(state.model, PoseNet) else {}),
    }


def _epoch_row(
    state: _RunState,
    opt: torch.optim.Optimizer,
    sched: torch.optim.lr_scheduler.LambdaLR,
    datasets: tuple,
    conf: dict,
    epoch: int,
    loss_fn,
    device: torch.device,
    desc: str,
    progress: bool,
) -> dict:
    """Train epoch ``epoch`` and validate; the history row (loss, samples/s, learning rate and the
    validation numbers). The epoch's time is added to ``state.elapsed_s``."""
    train_ds, val_ds = datasets
    t0 = time.perf_counter()
    run_loss, n_samples = _train_epoch(
        state.model, opt, sched, train_ds, conf, epoch, loss_fn, device, desc, progress
    )
    train_s = time.perf_counter() - t0
    val = validate(state.model, val_ds, conf, loss_fn, device)
    state.elapsed_s += time.perf_counter() - t0
    return {
        "epoch": epoch + 1,
        "train_loss": run_loss / max(1, n_samples),
        "samples_per_s": n_samples / train_s,
        "lr": sched.get_last_lr()[0],
        **val,
    }


def _comparable(conf: Any) -> Any:
    """A configuration without the keys that may change between resumptions (and ``init``, a
    name in the run and maybe a path in the configuration: compared by sha256)."""
    if not isinstance(conf, dict):
        return conf
    c = copy.deepcopy(conf)
    for k in ("device", "threads", "num_workers", "init"):
        c.pop(k, None)
    return c


def _worlds_of(ds, inherited: list | None = None) -> list[dict]:
    """``[{"preset", "seed"}, ...]``: the worlds of a pair dataset, with those of the init
    checkpoint's training (a continuation has seen both)."""
    own = [
        {"preset": w.get("preset"), "seed": w.get("seed")} for w in getattr(ds, "worlds", []) or []
    ]
    if not own and getattr(ds, "world_identity", {}).get("world_seed") is not None:
        wi = ds.world_identity
        own = [{"preset": wi.get("world_preset"), "seed": wi.get("world_seed")}]
    out: list[dict] = []
    for w in [*(inherited or []), *own]:
        if w not in out:
            out.append(w)
    return out


def _world_meta(ds) -> dict:
    return {
        "footprint_m": float(ds.footprint_m),
        "n_train": len(ds),
        "version": getattr(ds, "world_version", None),
        **getattr(ds, "world_identity", {}),
    }
