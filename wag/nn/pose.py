"""The pose-aware Siamese network: one aerial embedding per (tile, heading bin).

ReWAG (Downes et al., "Wide-Area Geolocalization with a Limited Field of View Camera in
Challenging Urban Environments", arXiv 2308.07432) gives the network each particle's heading as
well as its position: the aerial image is seen from the camera's side. This module does that
with Shi et al.'s dynamic similarity matching (CVPR 2020) on SAFA's polar transform (Shi et al.,
NeurIPS 2019): on a polar-transformed tile a heading is a circular shift of the columns, so one
backbone pass per tile gives the embeddings of all ``K`` headings.

Conventions (``/tmp/fov28/BRIEF.md``, shared by the filter):

* heading ``theta``: degrees clockwise from north; bin ``k`` of ``K`` is centred at
  ``theta_k = 360 k / K``; ``bin(theta) = round(theta K / 360) mod K``;
* polar map ``(Hp, Wp) = (32, 128)`` of an ``(S, S)`` north-up tile: row 0 is the outer radius
  ``S/2``, the last row the centre; column ``j`` looks at azimuth
  ``360 (j - stride/2) / Wp`` clockwise from north. The half-feature-column offset
  (``stride/2`` = 4 polar columns = 11.25 degrees) puts feature column ``m`` of the stride-8
  backbone (centred on polar column ``8 m``) at azimuth ``22.5 m - 11.25``, so the heading
  ``theta_k`` falls exactly between feature columns ``k`` and ``k + 1`` and a crop of an even
  number ``c`` of columns (``k + 1 - c/2 .. k + c/2``) is centred on it (4 columns: exactly
  ``theta_k - 45 .. theta_k + 45``, the 90-degree field of view);
* rotating the tile by 90 degrees clockwise (``np.rot90(tile, -1)``) shifts the polar map by
  ``Wp / 4`` columns, the feature map by ``w / 4`` columns and the bins by ``K / 4``
  (``tests/test_nn_pose.py`` checks it);
* ground images: pinhole images ``(B, 3, H, W)`` in ``[0, 1]`` (default ``(32, 32)``), the
  small backbone with zero padding (a pinhole image has left and right edges).

:meth:`PoseNet.embed_aerial_headings` gives ``(B, K, D)``; flattened C-order it is the
``tile * K + k`` row order of the pose-aware tile database.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from wag.nn.model import IMAGENET_MEAN, IMAGENET_STD, SAFA, small_backbone, to_input

#: ``model_config["kind"]`` of a pose checkpoint (panorama checkpoints have no ``kind``)
POSE_KIND = "pose"


@dataclass(frozen=True)
class PoseModelConfig:
    """Architecture of a :class:`PoseNet` (stored in every pose checkpoint, with ``kind``).

    Attributes:
        channels: widths of the four ``small`` backbone stages.
        heads: SAFA heads per branch.
        dim: ``D``, embedding dimension.
        aerial_px: side ``S`` of the square aerial tile, pixels.
        polar_hw: ``(Hp, Wp)`` of the polar map (SAFA's ``(32, 128)`` at this scale).
        ground_hw: ``(H, W)`` of the pinhole ground image.
        headings: ``K``, heading bins (the feature map's width must be a multiple of it).
        crop_cols: feature columns kept around each heading (the field of view as a polar crop:
            4 of 16 for 90 degrees), or ``None`` for the full 360-degree map.
    """

    channels: tuple[int, int, int, int] = (32, 48, 64, 64)
    heads: int = 8
    dim: int = 128
    aerial_px: int = 64
    polar_hw: tuple[int, int] = (32, 128)
    ground_hw: tuple[int, int] = (32, 32)
    headings: int = 16
    crop_cols: int | None = 4

    stride = 8

    def __post_init__(self) -> None:
        for name in ("channels", "polar_hw", "ground_hw"):
            object.__setattr__(self, name, tuple(int(c) for c in getattr(self, name)))
        if len(self.channels) != 4:
            raise ValueError(f"PoseModelConfig.channels must list 4 widths; got {self.channels}")
        if self.heads < 1 or self.dim < 1 or self.headings < 1:
            raise ValueError(
                "PoseModelConfig.heads, dim and headings must be positive; got "
                f"{self.heads}, {self.dim}, {self.headings}"
            )
        for name, size in (
            *zip(("polar H", "polar W"), self.polar_hw),
            *zip(("ground H", "ground W"), self.ground_hw),
        ):
            if size % self.stride:
                raise ValueError(
                    f"PoseModelConfig: {name} = {size} must be a multiple of the backbone "
                    f"stride {self.stride}"
                )
        w = self.polar_hw[1] // self.stride
        if w % self.headings:
            raise ValueError(
                f"PoseModelConfig.headings = {self.headings} must divide the feature map's width "
                f"{w} (polar W {self.polar_hw[1]} / stride {self.stride}); use e.g. 8 or 16"
            )
        if self.crop_cols is not None and not 1 <= int(self.crop_cols) <= w:
            raise ValueError(
                f"PoseModelConfig.crop_cols must be None or in 1..{w}; got {self.crop_cols}"
            )

    @property
    def feature_hw(self) -> tuple[int, int]:
        """``(h, w)`` of the aerial feature map (before the crop)."""
        return self.polar_hw[0] // self.stride, self.polar_hw[1] // self.stride

    def to_dict(self) -> dict:
        d = asdict(self)
        for name in ("channels", "polar_hw", "ground_hw"):
            d[name] = list(d[name])
        return {"kind": POSE_KIND, **d}

    @classmethod
    def from_dict(cls, d: dict) -> PoseModelConfig:
        d = {k: v for k, v in d.items() if k != "kind"}
        return cls(**d)


def is_pose_config(model_config: dict) -> bool:
    """Whether a checkpoint's ``model_config`` dict describes a :class:`PoseNet`."""
    return isinstance(model_config, dict) and model_config.get("kind") == POSE_KIND


def polar_grid(aerial_px: int, polar_hw: tuple[int, int], stride: int = 8) -> torch.Tensor:
    """``(1, Hp, Wp, 2)`` ``F.grid_sample`` coordinates (``align_corners=False``) of the polar
    map of an ``(S, S)`` north-up tile (module docstring): row ``i`` at radius
    ``(S/2) (Hp - i) / Hp`` pixels (row 0 the outer edge, the last row next to the centre),
    column ``j`` at azimuth ``a = 2 pi (j - stride/2) / Wp``, the point ``(east, north) =
    r (sin a, cos a)`` from the tile centre."""
    hp, wp = polar_hw
    s = float(aerial_px)
    i = np.arange(hp, dtype=np.float64)
    j = np.arange(wp, dtype=np.float64)
    r = (s / 2.0) * (hp - i) / hp  # pixels
    a = 2.0 * math.pi * (j - stride / 2.0) / wp
    east = r[:, None] * np.sin(a)[None, :]
    north = r[:, None] * np.cos(a)[None, :]
    # normalised: x = 2 col / S - 1 with col the continuous column (centres at k + 0.5)
    gx = 2.0 * (s / 2.0 + east) / s - 1.0
    gy = 2.0 * (s / 2.0 - north) / s - 1.0
    grid = np.stack([gx, gy], axis=-1)[None]
    return torch.from_numpy(grid.astype(np.float32))


def heading_crop_index(w: int, headings: int, crop_cols: int | None) -> torch.Tensor:
    """``(K, c)`` int64 feature columns of each heading bin: bin ``k`` (column ``k w / K`` of
    the bins' grid) keeps columns ``q + 1 - ceil(c/2) .. q + floor(c/2)`` (mod ``w``) with
    ``q = k w / K``, centred on the heading (module docstring); ``crop_cols=None`` keeps the
    whole map rolled so that it starts the same way (``c = w``)."""
    c = w if crop_cols is None else int(crop_cols)
    step = w // headings
    start = np.arange(headings)[:, None] * step + 1 - (c + 1) // 2
    return torch.from_numpy((start + np.arange(c)[None, :]) % w).long()


class PoseNet(nn.Module):
    """Ground (pinhole) and aerial (polar, per heading) branches with separate weights."""

    def __init__(self, config: PoseModelConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or PoseModelConfig()
        ch = c.channels[-1]
        h, w = c.feature_hw
        gh, gw = c.ground_hw[0] // c.stride, c.ground_hw[1] // c.stride
        cols = w if c.crop_cols is None else int(c.crop_cols)
        self.ground_backbone = small_backbone(c.channels, False)
        self.ground_safa = SAFA(gh * gw, c.heads)
        self.ground_proj = nn.Linear(c.heads * ch, c.dim, bias=False)
        self.aerial_backbone = small_backbone(c.channels, True)
        self.aerial_safa = SAFA(h * cols, c.heads)
        self.aerial_proj = nn.Linear(c.heads * ch, c.dim, bias=False)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        self.register_buffer(
            "grid", polar_grid(c.aerial_px, c.polar_hw, c.stride), persistent=False
        )
        self.register_buffer(
            "crop_index", heading_crop_index(w, c.headings, c.crop_cols), persistent=False
        )

    @staticmethod
    def _check(x: torch.Tensor, hw: tuple[int, int], what: str) -> None:
        if x.ndim != 4 or x.shape[1] != 3 or tuple(x.shape[2:]) != tuple(hw):
            raise ValueError(
                f"{what} must be (B, 3, {hw[0]}, {hw[1]}) float in [0, 1]; got {tuple(x.shape)}"
            )

    def polar(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 3, S, S)`` north-up tiles -> ``(B, 3, Hp, Wp)`` polar maps (bilinear)."""
        self._check(x, (self.config.aerial_px,) * 2, "aerial batch")
        grid = self.grid.expand(x.shape[0], -1, -1, -1)
        return F.grid_sample(x, grid, mode="bilinear", padding_mode="border", align_corners=False)

    def aerial_features(self, polar: torch.Tensor) -> torch.Tensor:
        """``(B, 3, Hp, Wp)`` polar maps in ``[0, 1]`` -> ``(B, C, h, w)`` feature maps."""
        self._check(polar, self.config.polar_hw, "polar batch")
        return self.aerial_backbone((polar - self.mean) / self.std)

    def embed_features(self, feat: torch.Tensor) -> torch.Tensor:
        """``(B, C, h, w)`` feature maps -> ``(B, K, D)`` unit-norm embeddings, one per bin:
        each bin's crop (:func:`heading_crop_index`) through SAFA and the projection."""
        b, c, h, _ = feat.shape
        k, cols = self.crop_index.shape
        crops = feat[:, :, :, self.crop_index.reshape(-1)]  # (B, C, h, K * cols)
        crops = crops.reshape(b, c, h, k, cols).permute(0, 3, 1, 2, 4).reshape(b * k, c, h, cols)
        out = self.aerial_proj(self.aerial_safa(crops))
        return F.normalize(out, dim=1).reshape(b, k, -1)

    def embed_aerial_headings(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 3, S, S)`` north-up tiles in ``[0, 1]`` -> ``(B, K, D)``: bin ``k`` is the tile
        seen by a camera facing ``theta_k = 360 k / K``. One backbone pass per tile."""
        return self.embed_features(self.aerial_features(self.polar(x)))

    def embed_aerial(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, K * D)``: :meth:`embed_aerial_headings` flattened, what the tile caches store
        (:func:`wag.nn.embed.embed_tiles`); ``.reshape(-1, D)`` gives the tile database's rows,
        row ``tile * K + k``."""
        return self.embed_aerial_headings(x).flatten(1)

    def embed_ground(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 3, H, W)`` pinhole images in ``[0, 1]`` -> ``(B, D)`` unit-norm embeddings."""
        self._check(x, self.config.ground_hw, "ground batch")
        f = self.ground_backbone((x - self.mean) / self.std)
        return F.normalize(self.ground_proj(self.ground_safa(f)), dim=1)

    def forward(
        self, ground: torch.Tensor, aerial: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(B, D)`` ground and ``(Ba * K, D)`` aerial embeddings (row ``tile * K + k``)."""
        ea = self.embed_aerial_headings(aerial)
        return self.embed_ground(ground), ea.reshape(-1, ea.shape[-1])

    def n_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


def init_backbones_from(model: PoseNet, panorama_model: nn.Module) -> None:
    """Copy the conv and BatchNorm weights of a panorama :class:`~wag.nn.model.SiameseNet`
    (``small`` backbone, same channels) into both backbones: ground from its ground branch,
    aerial from its aerial branch, stage by stage (the padding modules differ, so layers are
    matched in order). SAFA and the projections stay fresh."""
    pairs = (
        (model.ground_backbone, panorama_model.ground.backbone),
        (model.aerial_backbone, panorama_model.aerial.backbone),
    )
    for dst, src in pairs:
        d = [m for m in dst if isinstance(m, nn.Conv2d | nn.BatchNorm2d)]
        s = [m for m in src if isinstance(m, nn.Conv2d | nn.BatchNorm2d)]
        if len(d) != len(s) or any(type(a) is not type(b) for a, b in zip(d, s)):
            raise ValueError(
                "init checkpoint: its backbone is not the small backbone of the same stages; "
                "init a pose network from a small-backbone panorama checkpoint"
            )
        for a, b in zip(d, s):
            try:
                a.load_state_dict(b.state_dict())
            except RuntimeError:
                raise ValueError(
                    "init checkpoint: backbone channels differ from model.channels; use the "
                    "init's channels"
                ) from None


@torch.no_grad()
def embed_tiles_headings(
    model: PoseNet, images: np.ndarray, batch: int = 256, device: torch.device | str = "cpu"
) -> np.ndarray:
    """``(N, S, S, 3)`` uint8 north-up tiles -> ``(N, K, D)`` float32 embeddings (eval mode)."""
    images = np.asarray(images)
    if batch < 1:
        raise ValueError(f"batch must be at least 1; got {batch}")
    model.eval()
    out = [
        model.embed_aerial_headings(to_input(images[i : i + batch], device)).float().cpu().numpy()
        for i in range(0, len(images), batch)
    ]
    k, d = model.config.headings, model.config.dim
    return np.concatenate(out) if out else np.zeros((0, k, d), np.float32)


def heading_bin(theta_deg: np.ndarray | float, headings: int) -> np.ndarray:
    """``round(theta K / 360) mod K`` (int64), the bin of heading ``theta`` (degrees)."""
    if headings < 1:
        raise ValueError(f"headings must be at least 1; got {headings}")
    t = np.asarray(theta_deg, dtype=np.float64)
    return (np.round(t * headings / 360.0).astype(np.int64)) % headings


def bin_heading(k: np.ndarray | int, headings: int) -> np.ndarray:
    """``360 k / K``: the heading (degrees) at the centre of bin ``k``."""
    return np.asarray(k, dtype=np.float64) * 360.0 / headings
