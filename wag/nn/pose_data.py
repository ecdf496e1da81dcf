"""Training samples, labels, batches and validation of the pose-aware network (:mod:`wag.nn.pose`).

A pose sample is a cached panorama pair (:mod:`wag.nn.data`) seen through a limited-field-of-view
camera: the ground image is the pinhole view of the panorama at a heading ``theta`` drawn
uniformly per sample and per epoch from a seeded generator (for ``fov60-100`` the field of view
is drawn per sample too); its target is the positive tile at bin ``round(theta K / 360) mod K``.

Labels of a batch (ReWAG, arXiv 2308.07432, Sec. III): the similarity is ``(B, 2 B K)``, the
``B`` ground images against the ``K`` bins of the ``B`` positive tiles (columns ``b K + k``),
then of the ``B`` semi-positive tiles (columns ``B K + b K + k``). For ground ``i`` with bin
``t_i``: own tile at ``t_i`` :data:`POS`; own tile at ``t_i +- 1`` :data:`SEMI` when
``neighbour_bins_semi`` (ReWAG's neighbouring heading bins) else :data:`NEG`; own tile at the
other bins :data:`NEG`; own semi-positive tile at ``t_i`` :data:`SEMI` (the trinomial loss's
off-centre position), at other bins :data:`IGNORE`; every other sample's tiles :data:`NEG`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from wag.nn.batches import rotate_views
from wag.nn.checkpoint import model_from_checkpoint
from wag.nn.losses import IGNORE, NEG, POS, SEMI
from wag.nn.model import ModelConfig, to_input
from wag.nn.pose import (
    PoseModelConfig,
    PoseNet,
    bin_heading,
    heading_bin,
    init_backbones_from,
    is_pose_config,
)
from wag.nn.pose_views import PoseSample, augment_view
from wag.retrieval import ranks_of_true
from wag.world.camera import PANO_ELEVATION_DEG, Camera, pinhole_from_panorama


def camera_fov(name: str) -> tuple[float, float]:
    """``(lo, hi)`` field of view (degrees) of a pinhole camera name
    (:meth:`wag.world.camera.Camera.from_name`): ``"fovNN"`` -> ``(NN, NN)``, ``"fov60-100"`` ->
    ``(60, 100)`` (drawn uniformly per sample)."""
    try:
        cam = Camera.from_name(str(name))
    except ValueError as exc:
        raise ValueError(f"data.camera {name!r}: {exc}") from None
    if cam.kind != "pinhole":
        raise ValueError(f"data.camera {name!r}: a pose network needs a pinhole camera (fovNN)")
    return cam.fov_range if cam.fov_range is not None else (cam.fov_deg, cam.fov_deg)


def camera_problem(camera, kind: str) -> str | None:
    """What is wrong with ``data.camera`` for ``model.kind`` (a sentence), or ``None``."""
    if camera is None:
        return "must name a camera (e.g. fov90) with model.kind pose" if kind == "pose" else None
    if kind != "pose":
        return "a limited-FOV camera needs model.kind pose (wag train pose --camera NAME)"
    try:
        camera_fov(str(camera))
    except ValueError as exc:
        return str(exc)
    return None


def pose_model_config(conf: dict) -> PoseModelConfig:
    """The :class:`~wag.nn.pose.PoseModelConfig` of a training configuration."""
    m, d = conf["model"], conf["data"]
    if m["backbone"] != "small":
        raise ValueError(f"model.kind pose takes the small backbone; got {m['backbone']!r}")
    return PoseModelConfig(
        channels=tuple(m["channels"]),
        heads=int(m["heads"]),
        dim=int(m["dim"]),
        aerial_px=int(d["aerial_px"]),
        ground_hw=tuple(d["ground_hw"]),
        headings=int(m["headings"]),
        crop_cols=None if m["crop_cols"] is None else int(m["crop_cols"]),
    )


def pose_init_problem(obj: dict, config: PoseModelConfig) -> None:
    """Refuse (``ValueError``) an init checkpoint a pose network of ``config`` cannot start
    from: a pose network of another config, or a panorama network of other backbone sizes."""
    mc = obj["model_config"]
    if is_pose_config(mc):
        held = PoseModelConfig.from_dict(mc)
        if held != config:
            raise ValueError(f"holds {held}, the configuration asks for {config}")
        return
    held = ModelConfig.from_dict(mc)
    if held.backbone != "small" or tuple(held.channels) != tuple(config.channels):
        raise ValueError(
            f"a pose network takes the backbones of a small panorama network with channels "
            f"{list(config.channels)}; this one has {held.backbone} {list(held.channels)}"
        )


def pose_model_from_init(obj: dict, config: PoseModelConfig) -> PoseNet:
    """The pose network a training run starts from: the init's own weights when it is a pose
    network, else a fresh :class:`PoseNet` whose backbones are the panorama network's
    (:func:`wag.nn.pose.init_backbones_from`)."""
    pose_init_problem(obj, config)
    init = model_from_checkpoint(obj)
    if isinstance(init, PoseNet):
        return init
    model = PoseNet(config)
    init_backbones_from(model, init)
    return model


def pinhole_from_panoramas(
    panos: np.ndarray,
    headings_deg: np.ndarray,
    fovs_deg: np.ndarray,
    size: tuple[int, int] = (32, 32),
    elevation_deg: float = PANO_ELEVATION_DEG,
) -> np.ndarray:
    """Level pinhole views ``(B, H, W, 3)`` uint8 of north-aligned panoramas ``(B, Hp, Wp, 3)``
    at headings ``(B,)`` with fields of view ``(B,)`` (degrees): the world's bilinear
    reprojection :func:`wag.world.camera.pinhole_from_panorama` (the brief's pinhole
    convention: ``f = (W/2) / tan(fov/2)``, pixel ``(r, c)`` has ``u = c + 0.5 - W/2``,
    ``v = H/2 - r - 0.5``, azimuth ``heading + atan2(u, f)``, elevation
    ``atan2(v, hypot(f, u))``)."""
    cams = [Camera("pinhole", float(f), tuple(size)) for f in np.asarray(fovs_deg, np.float64)]
    return pinhole_from_panorama(np.asarray(panos), np.asarray(headings_deg), cams, elevation_deg)


def pose_labels(
    bins: torch.Tensor,
    headings: int,
    with_semi: bool,
    neighbour_bins_semi: bool,
    semi_as_positive: bool = False,
) -> torch.Tensor:
    """``(B, B K)`` or, ``with_semi``, ``(B, 2 B K)`` int64 labels (module docstring) of a batch
    whose ground ``i`` faces bin ``bins[i]``."""
    bins = torch.as_tensor(bins, dtype=torch.int64)
    b, k = int(bins.shape[0]), int(headings)
    if b < 1 or bins.ndim != 1:
        raise ValueError(f"bins must be (B,) with B >= 1; got shape {tuple(bins.shape)}")
    if torch.any((bins < 0) | (bins >= k)):
        raise ValueError(f"bins must lie in [0, {k}); got {bins.tolist()}")
    i = torch.arange(b, device=bins.device)
    own = torch.full((b, b, k), NEG, dtype=torch.int64, device=bins.device)
    if neighbour_bins_semi and k > 2:
        own[i, i, (bins + 1) % k] = SEMI
        own[i, i, (bins - 1) % k] = SEMI
    own[i, i, bins] = POS
    if not with_semi:
        return own.reshape(b, b * k)
    semi = torch.full((b, b, k), NEG, dtype=torch.int64, device=bins.device)
    semi[i, i] = IGNORE
    # the off-centre tile at the right bin: the trinomial loss's semi-positive, or (for a grid
    # database, where the agent stands anywhere in its tile) a positive
    semi[i, i, bins] = POS if semi_as_positive else SEMI
    return torch.cat([own.reshape(b, b * k), semi.reshape(b, b * k)], dim=1)


@dataclass
class PoseBatch:
    """``ground (B, 3, H, W)`` pinhole images, ``aerial (B or 2B, 3, S, S)`` north-up tiles
    (positives, then semi-positives), ``bins (B,)`` the ground images' heading bins, and their
    headings ``(B,)`` degrees."""

    ground: torch.Tensor
    aerial: torch.Tensor
    bins: torch.Tensor
    headings_deg: np.ndarray
    with_semi: bool

    @property
    def size(self) -> int:
        return int(self.ground.shape[0])

    def to(self, device: torch.device | str) -> PoseBatch:
        return PoseBatch(
            self.ground.to(device),
            self.aerial.to(device),
            self.bins.to(device),
            self.headings_deg,
            self.with_semi,
        )


def pose_collate(
    samples, with_semi: bool, pose: dict, rng: np.random.Generator, augment: bool
) -> PoseBatch:
    """A :class:`PoseBatch` of pair samples: each sample first rotated/mirrored with its aerial
    images (``augment``: :func:`wag.nn.batches.rotate_views`), then a heading ``U[0, 360)`` and
    a field of view ``U[lo, hi]`` (:func:`camera_fov`) drawn from ``rng`` per sample, the ground
    image the panorama's pinhole view. Samples with a ray-cast view
    (:class:`wag.nn.pose_views.PoseSample`) use it instead with probability
    ``pose["view_share"]`` (its heading, under the same rigid motion:
    :func:`wag.nn.pose_views.augment_view`). ``pose``: :func:`pose_settings`."""
    lo, hi = camera_fov(pose["camera"])
    n = len(samples)
    motions = [
        (int(rng.integers(4)), bool(rng.integers(2))) if augment else (0, False) for _ in range(n)
    ]
    theta = rng.uniform(0.0, 360.0, n)
    fov = rng.uniform(lo, hi, n) if hi > lo else np.full(n, lo)
    share = float(pose.get("view_share", 0.0))
    use = np.zeros(n, bool)
    if share > 0 and isinstance(samples[0], PoseSample):
        use = rng.random(n) < share
    ground = np.zeros((n, *pose["ground_hw"], 3), np.uint8)
    panos: dict[int, np.ndarray] = {}
    pos, semi = [], []
    for i, s in enumerate(samples):
        pair = s.pair if isinstance(s, PoseSample) else s
        views = [pair.aerial_pos, pair.aerial_semi] if with_semi else [pair.aerial_pos]
        k, flip = motions[i]
        if use[i]:
            ground[i], theta[i], views = augment_view(s.view, s.view_heading_deg, views, k, flip)
        else:
            g = pair.ground
            panos[i], views = rotate_views(g, views, k, flip) if augment else (g, views)
        pos.append(views[0])
        semi += views[1:]
    if panos:
        idx = np.array(sorted(panos))
        stack = np.stack([panos[i] for i in idx])
        ground[idx] = pinhole_from_panoramas(stack, theta[idx], fov[idx], tuple(pose["ground_hw"]))
    bins = torch.from_numpy(heading_bin(theta, int(pose["headings"])))
    return PoseBatch(to_input(ground), to_input(np.stack(pos + semi)), bins, theta, with_semi)


class PoseBatchSet(torch.utils.data.Dataset):
    """Batch ``k`` of an epoch as a :class:`PoseBatch`; headings, fields of view and augmentation
    drawn from ``(seed, epoch, k)``."""

    def __init__(self, ds, batches, with_semi: bool, seed: int, epoch: int, pose: dict) -> None:
        self.ds, self.batches, self.with_semi = ds, batches, with_semi
        self.seed, self.epoch, self.pose = seed, epoch, pose

    def __len__(self) -> int:
        return len(self.batches)

    def __getitem__(self, k: int) -> PoseBatch:
        rng = np.random.default_rng([self.seed, self.epoch, k, 31])
        samples = [self.ds[int(i)] for i in self.batches[k]]
        return pose_collate(samples, self.with_semi, self.pose, rng, bool(self.pose["augment"]))


def pose_settings(conf: dict) -> dict:
    """The pose options of a training configuration (what :class:`PoseBatchSet` needs)."""
    return {
        "camera": conf["data"]["camera"],
        "headings": int(conf["model"]["headings"]),
        "ground_hw": list(conf["data"]["ground_hw"]),
        "augment": bool(conf["data"]["augment"]),
        "neighbour_bins_semi": bool(conf["loss"]["neighbour_bins_semi"]),
        "semi_as_positive": bool(conf["loss"].get("semi_as_positive", False)),
        "view_share": float(conf["data"]["view_share"]),
    }


def pose_batch_loss(model, b: PoseBatch, loss_fn, pose: dict, device) -> torch.Tensor:
    """The configured loss of one batch over the ``(B, 2 B K)`` similarity and
    :func:`pose_labels`."""
    b = b.to(device)
    eg, ea = model(b.ground, b.aerial)
    labels = pose_labels(
        b.bins,
        int(pose["headings"]),
        b.with_semi,
        pose["neighbour_bins_semi"],
        bool(pose.get("semi_as_positive", False)),
    )
    return loss_fn(eg @ ea.T, labels)


def heading_error_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``|wrap(a - b)|`` in ``[0, 180]`` degrees."""
    d = (np.asarray(a, np.float64) - np.asarray(b, np.float64) + 180.0) % 360.0 - 180.0
    return np.abs(d)


def pose_query_arrays(sim: np.ndarray, true_tile: np.ndarray, headings_deg: np.ndarray) -> dict:
    """Per-query retrieval with heading from a pose-aware similarity ``(Q, n_tiles, K)``, each
    query's true tile (a column of ``sim``) ``(Q,)`` and true heading ``(Q,)`` degrees.

    Returns ``(Q,)`` arrays: ``rank_pose`` (0-based rank of (true tile, true bin) among all
    ``n_tiles K`` items, ties against the query: :func:`wag.retrieval.ranks_of_true`),
    ``rank_tile`` (rank of the true tile, each tile scored by its best bin), ``best_tile`` and
    ``best_bin`` (the best item), ``own_best_bin`` (the true tile's best bin), ``heading_err_deg``
    (of ``best_bin``'s heading), ``own_heading_err_deg`` (of ``own_best_bin``'s), ``true_bin``,
    ``sim_true`` (at the true tile and bin), ``sim_max`` and ``z = sim_max - sim_true`` (the
    pose-aware WAG measurement)."""
    sim = np.asarray(sim, np.float32)
    if sim.ndim != 3:
        raise ValueError(f"sim must be (Q, n_tiles, K); got shape {sim.shape}")
    q, n, k = sim.shape
    tiles = np.asarray(true_tile, np.int64)
    theta = np.asarray(headings_deg, np.float64)
    if tiles.shape != (q,) or theta.shape != (q,):
        raise ValueError(
            f"true_tile and headings_deg must be ({q},); got {tiles.shape}, {theta.shape}"
        )
    true_bin = heading_bin(theta, k)
    flat = sim.reshape(q, n * k)
    best = flat.argmax(axis=1)
    own = sim[np.arange(q), tiles]  # (Q, K)
    own_best = own.argmax(axis=1)
    s_true = own[np.arange(q), true_bin].astype(np.float64)
    s_max = flat.max(axis=1).astype(np.float64)
    return {
        "rank_pose": ranks_of_true(flat, tiles * k + true_bin),
        "rank_tile": ranks_of_true(sim.max(axis=2), tiles),
        "best_tile": best // k,
        "best_bin": best % k,
        "own_best_bin": own_best,
        "true_bin": true_bin,
        "heading_err_deg": heading_error_deg(bin_heading(best % k, k), theta),
        "own_heading_err_deg": heading_error_deg(bin_heading(own_best, k), theta),
        "sim_true": s_true,
        "sim_max": s_max,
        "z": s_max - s_true,
    }


def summarize_pose(arrays: dict) -> dict:
    """The figures of :func:`pose_query_arrays`' arrays: ``r1_pose`` (the best (tile, bin) is
    the true tile at the true bin), ``r1_tile`` / ``r5_tile`` (over tiles),
    ``heading_err_med_deg`` (median heading error of the best match, whatever its tile),
    ``own_heading_err_med_deg`` (of the true tile's best bin) and ``own_bin_acc`` (share whose
    true tile's best bin is the true bin)."""
    return {
        "r1_pose": float(np.mean(arrays["rank_pose"] < 1)),
        "r1_tile": float(np.mean(arrays["rank_tile"] < 1)),
        "r5_tile": float(np.mean(arrays["rank_tile"] < 5)),
        "heading_err_med_deg": float(np.median(arrays["heading_err_deg"])),
        "own_heading_err_med_deg": float(np.median(arrays["own_heading_err_deg"])),
        "own_bin_acc": float(np.mean(arrays["own_best_bin"] == arrays["true_bin"])),
    }


def pose_retrieval(sim: np.ndarray, true_tile: np.ndarray, headings_deg: np.ndarray) -> dict:
    """:func:`summarize_pose` of :func:`pose_query_arrays` (``sim`` ``(Q, n_tiles, K)``)."""
    return summarize_pose(pose_query_arrays(sim, true_tile, headings_deg))


@torch.no_grad()
def validate_pose(model, ds, batches, conf: dict, loss_fn, device, seed: int = 12345) -> dict:
    """Validation of a pose network: the loss over the fixed ``batches`` and, over the whole set
    (each ground image at a heading drawn from ``seed``, against every positive tile's ``K``
    bins), :func:`pose_retrieval`'s numbers as ``val_*``, on the panoramas' pinhole views; with
    ray-cast views (:class:`wag.nn.pose_views.ViewPairs`) those too, as ``val_view_*``."""
    model.eval()
    pose = {**pose_settings(conf), "augment": False, "view_share": 0.0}
    with_semi = bool(conf["loss"]["semi_in_batch"])
    losses = []
    for j, idx in enumerate(batches):
        b = pose_collate(
            [ds[int(i)] for i in idx], with_semi, pose, np.random.default_rng([seed, j]), False
        )
        losses.append(float(pose_batch_loss(model, b, loss_fn, pose, device)))
    out = {"val_loss": float(np.mean(losses)) if losses else float("nan")}
    out.update({f"val_{k}": v for k, v in _set_retrieval(model, ds, pose, seed, device).items()})
    if len(ds) and isinstance(ds[0], PoseSample):
        views = _set_retrieval(model, ds, {**pose, "view_share": 1.0}, seed, device)
        out.update({f"val_view_{k}": v for k, v in views.items()})
    model.train()
    return out


def _set_retrieval(model, ds, pose: dict, seed: int, device) -> dict:
    """:func:`pose_retrieval` of every ground image of ``ds`` (headings drawn from ``seed``)
    against every positive tile's ``K`` bins (eval mode, no augmentation)."""
    eg, ea, theta = [], [], []
    rng = np.random.default_rng([seed, 99])
    for start in range(0, len(ds), 128):
        samples = [ds[k] for k in range(start, min(len(ds), start + 128))]
        b = pose_collate(samples, False, pose, rng, False).to(device)
        g, a = model(b.ground, b.aerial)
        eg.append(g.float().cpu().numpy())
        ea.append(a.float().cpu().numpy())
        theta.append(b.headings_deg)
    eg, ea = np.concatenate(eg), np.concatenate(ea)
    n, k = len(eg), int(pose["headings"])
    return pose_retrieval((eg @ ea.T).reshape(n, n, k), np.arange(n), np.concatenate(theta))
