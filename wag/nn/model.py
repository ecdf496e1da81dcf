"""The two-branch Siamese network: a SAFA-style model as used by VIGOR.

Each branch (ground panorama, aerial image) has its own weights: a convolutional backbone,
``K`` spatial-aware feature aggregation heads (SAFA, Shi et al. 2019: each head is a learned
spatial weighting of the last feature map, computed from its channel-max map by two fully
connected layers), and a linear projection of the ``K * C`` aggregated features to an
L2-normalised embedding of dimension ``D``.

Backbones:

* ``small`` (default): four 3x3 conv + BatchNorm + ReLU stages with strides 2, 2, 2, 1
  (output stride 8), CPU-friendly; trained in this repository on the synthetic world.
* ``vgg16``: torchvision's ``vgg16().features`` layer stack rebuilt here (same indices, so a
  torchvision state dict loads), without its last max-pool (output stride 16) as in SAFA/VIGOR.
  Weights come only from a local file (:func:`load_vgg16_weights`); nothing is downloaded.

Inputs of :meth:`SiameseNet.embed_ground` / :meth:`SiameseNet.embed_aerial`: ``(B, 3, H, W)``
float tensors with values in ``[0, 1]`` (RGB); the model applies the ImageNet mean/std
normalisation itself. :func:`to_input` converts ``(B, H, W, 3)`` uint8 images.
The ground branch pads circularly in azimuth (a 360-degree panorama has no left/right edge).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)

#: torchvision's ``cfgs["D"]``: channel counts, ``"M"`` a 2x2 max-pool.
VGG16_CFG = (64, 64, "M", 128, 128, "M", 256, 256, 256, "M", 512, 512, 512, "M", 512, 512, 512, "M")


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of a :class:`SiameseNet` (stored in every checkpoint).

    Attributes:
        backbone: ``"small"`` or ``"vgg16"``.
        channels: widths of the four ``small`` stages (ignored for ``vgg16``: 512).
        heads: ``K``, number of SAFA heads per branch.
        dim: ``D``, embedding dimension.
        aerial_px: side of the square aerial input, pixels.
        pano_hw: ``(H, W)`` of the ground panorama input, pixels.
    """

    backbone: str = "small"
    channels: tuple[int, int, int, int] = (32, 48, 64, 64)
    heads: int = 8
    dim: int = 128
    aerial_px: int = 64
    pano_hw: tuple[int, int] = (32, 128)

    def __post_init__(self) -> None:
        if self.backbone not in ("small", "vgg16"):
            raise ValueError(
                f"ModelConfig.backbone must be 'small' or 'vgg16'; got {self.backbone!r}"
            )
        object.__setattr__(self, "channels", tuple(int(c) for c in self.channels))
        object.__setattr__(self, "pano_hw", tuple(int(c) for c in self.pano_hw))
        if len(self.channels) != 4:
            raise ValueError(f"ModelConfig.channels must list 4 widths; got {self.channels}")
        if self.heads < 1 or self.dim < 1:
            raise ValueError(
                f"ModelConfig.heads and dim must be positive; got {self.heads}, {self.dim}"
            )
        stride = self.stride
        for name, size in (
            ("aerial_px", self.aerial_px),
            ("pano_hw[0]", self.pano_hw[0]),
            ("pano_hw[1]", self.pano_hw[1]),
        ):
            if size % stride:
                raise ValueError(
                    f"ModelConfig.{name} = {size} must be a multiple of the backbone stride "
                    f"{stride}"
                )

    @property
    def stride(self) -> int:
        return 8 if self.backbone == "small" else 16

    def to_dict(self) -> dict:
        d = asdict(self)
        d["channels"] = list(self.channels)
        d["pano_hw"] = list(self.pano_hw)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ModelConfig:
        return cls(**{**d, "channels": tuple(d["channels"]), "pano_hw": tuple(d["pano_hw"])})


# ---------------------------------------------------------------------------------------------
# Backbones
# ---------------------------------------------------------------------------------------------


class CircularWidthPad(nn.Module):
    """Pad ``(B, C, H, W)`` by ``p`` pixels: circularly along W (azimuth), zeros along H."""

    def __init__(self, p: int) -> None:
        super().__init__()
        self.p = p

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = F.pad(x, (self.p, self.p, 0, 0), mode="circular")
        return F.pad(x, (0, 0, self.p, self.p))


def small_backbone(channels: tuple[int, ...], circular: bool) -> nn.Sequential:
    """Four 3x3 conv/BN/ReLU stages with strides 2, 2, 2, 1:
    ``(B, 3, H, W) -> (B, C, H/8, W/8)``."""
    layers: list[nn.Module] = []
    c_in = 3
    for c_out, stride in zip(channels, (2, 2, 2, 1)):
        if circular:
            layers += [
                CircularWidthPad(1),
                nn.Conv2d(c_in, c_out, 3, stride, padding=0, bias=False),
            ]
        else:
            layers += [nn.Conv2d(c_in, c_out, 3, stride, padding=1, bias=False)]
        layers += [nn.BatchNorm2d(c_out), nn.ReLU(inplace=True)]
        c_in = c_out
    return nn.Sequential(*layers)


def vgg16_features() -> nn.Sequential:
    """torchvision's ``vgg16().features`` (31 modules, same indices and parameter names)."""
    layers: list[nn.Module] = []
    c_in = 3
    for v in VGG16_CFG:
        if v == "M":
            layers.append(nn.MaxPool2d(kernel_size=2, stride=2))
        else:
            layers += [nn.Conv2d(c_in, int(v), kernel_size=3, padding=1), nn.ReLU(inplace=True)]
            c_in = int(v)
    return nn.Sequential(*layers)


def vgg16_backbone() -> nn.Sequential:
    """VGG16 features without the last max-pool (output stride 16, 512 channels), as SAFA uses."""
    return nn.Sequential(*list(vgg16_features().children())[:30])


def load_vgg16_weights(backbone: nn.Sequential, path: str | Path) -> None:
    """Load ImageNet VGG16 conv weights from a local torchvision state-dict file.

    Accepts a full ``vgg16`` state dict (keys ``features.N.weight``, classifier keys ignored)
    or a ``features``-only one (``N.weight``). Never downloads anything.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"VGG16 weights file {path} not found; download torchvision's vgg16 ImageNet weights "
            "(vgg16-397923af.pth) yourself and pass its local path"
        )
    state = torch.load(path, map_location="cpu", weights_only=True)
    if any(k.startswith("features.") for k in state):
        state = {k[len("features.") :]: v for k, v in state.items() if k.startswith("features.")}
    own = backbone.state_dict()
    missing = sorted(set(own) - set(state))
    if missing:
        raise ValueError(
            f"VGG16 weights file {path} lacks {missing[:4]}...; "
            "is it torchvision's vgg16 state dict?"
        )
    backbone.load_state_dict({k: state[k] for k in own})


# ---------------------------------------------------------------------------------------------
# SAFA aggregation
# ---------------------------------------------------------------------------------------------


class SAFA(nn.Module):
    """Spatial-aware feature aggregation: ``(B, C, h, w) -> (B, K * C)``.

    The channel-max map ``(B, h w)`` goes through, per head,
    ``Linear(hw, hw/2) -> Linear(hw/2, hw)`` giving a spatial weighting ``(B, K, h w)``; head
    ``k``'s feature is
    ``sum_p feat[:, :, p] * weight[:, k, p]``.
    """

    def __init__(self, hw: int, heads: int) -> None:
        super().__init__()
        hidden = max(hw // 2, 1)
        self.w1 = nn.Parameter(torch.empty(heads, hw, hidden))
        self.b1 = nn.Parameter(torch.zeros(heads, hidden))
        self.w2 = nn.Parameter(torch.empty(heads, hidden, hw))
        self.b2 = nn.Parameter(torch.zeros(heads, hw))
        nn.init.normal_(self.w1, std=0.005)
        nn.init.normal_(self.w2, std=0.005)
        nn.init.constant_(self.b1, 0.1)
        nn.init.constant_(self.b2, 0.1)

    def forward(self, feat: torch.Tensor) -> torch.Tensor:
        b, c, h, w = feat.shape
        f = feat.reshape(b, c, h * w)
        m = f.max(dim=1).values  # (B, hw)
        z = torch.einsum("bp,kpq->bkq", m, self.w1) + self.b1
        weight = torch.einsum("bkq,kqp->bkp", z, self.w2) + self.b2  # (B, K, hw)
        out = torch.einsum("bcp,bkp->bkc", f, weight)  # (B, K, C)
        return out.reshape(b, -1)


class Branch(nn.Module):
    """Backbone -> SAFA -> linear -> L2 normalisation, for one view."""

    def __init__(self, backbone: nn.Module, channels: int, hw: int, heads: int, dim: int) -> None:
        super().__init__()
        self.backbone = backbone
        self.safa = SAFA(hw, heads)
        self.proj = nn.Linear(heads * channels, dim, bias=False)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = (x - self.mean) / self.std
        return F.normalize(self.proj(self.safa(self.backbone(x))), dim=1)


class SiameseNet(nn.Module):
    """Ground and aerial branches with separate weights, both ending in unit-norm ``D`` vectors."""

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        self.config = config or ModelConfig()
        c = self.config
        s = c.stride
        if c.backbone == "small":
            ground_bb, aerial_bb, ch = (
                small_backbone(c.channels, True),
                small_backbone(c.channels, False),
                c.channels[-1],
            )
        else:
            ground_bb, aerial_bb, ch = vgg16_backbone(), vgg16_backbone(), 512
        self.ground = Branch(
            ground_bb, ch, (c.pano_hw[0] // s) * (c.pano_hw[1] // s), c.heads, c.dim
        )
        self.aerial = Branch(aerial_bb, ch, (c.aerial_px // s) ** 2, c.heads, c.dim)

    def _check(self, x: torch.Tensor, hw: tuple[int, int], what: str) -> None:
        if x.ndim != 4 or x.shape[1] != 3 or tuple(x.shape[2:]) != hw:
            raise ValueError(
                f"{what} must be (B, 3, {hw[0]}, {hw[1]}) float in [0, 1]; got {tuple(x.shape)}"
            )

    def embed_ground(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 3, Hg, Wg)`` float in ``[0, 1]`` panoramas -> ``(B, D)`` unit-norm embeddings."""
        self._check(x, self.config.pano_hw, "ground batch")
        return self.ground(x)

    def embed_aerial(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 3, S, S)`` float in ``[0, 1]`` aerial images -> ``(B, D)`` unit-norm embeddings."""
        self._check(x, (self.config.aerial_px, self.config.aerial_px), "aerial batch")
        return self.aerial(x)

    def forward(
        self, ground: torch.Tensor, aerial: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        return self.embed_ground(ground), self.embed_aerial(aerial)

    def n_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


def to_input(images: np.ndarray, device: torch.device | str = "cpu") -> torch.Tensor:
    """``(B, H, W, 3)`` uint8 -> ``(B, 3, H, W)`` float32 in ``[0, 1]`` on ``device``."""
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
        raise ValueError(f"images must be (B, H, W, 3) uint8; got {images.shape} {images.dtype}")
    t = torch.from_numpy(np.ascontiguousarray(images)).to(device)
    return t.permute(0, 3, 1, 2).float().div_(255.0)


def default_device() -> torch.device:
    """CUDA when present, else CPU."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")
