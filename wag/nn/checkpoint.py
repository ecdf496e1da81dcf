"""Checkpoint files of the Siamese network: save atomically, load with verification.

A checkpoint is a ``torch.save`` dict (loaded with ``weights_only=True``, so it never runs
code)::

    format: "wag-siamese"          format_version: 1
    model_config: ModelConfig.to_dict()
    state_dict: model weights
    payload_sha256: sha256 over the weights (names, dtypes, shapes, bytes)
    meta: {preset, train_config, epoch, history, world, ...}   # JSON-like
    train_state: {optimizer, scheduler, ...} or None           # None in shipped checkpoints

Loading checks the format, the payload checksum (a flipped byte in a tensor is caught), and for
a shipped checkpoint named ``baseline`` or ``trinomial`` the file's sha256 against
``data_manifest.yaml`` (entry ``ckpt-<name>``). Every failure raises
:class:`CheckpointError` naming the file and what to do.
"""

from __future__ import annotations

import functools
import hashlib
import io
from pathlib import Path
from typing import Any

import torch

from wag.data.manifest import ManifestError, load_manifest, sha256_file
from wag.io import atomic_path
from wag.io import sha256_file as memo_sha256
from wag.nn.model import ModelConfig, SiameseNet
from wag.nn.shipped import SHIPPED, resolve_checkpoint_path

FORMAT = "wag-siamese"
FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint file that is missing, corrupted, of another format or of another model."""


def payload_sha256(state_dict: dict[str, torch.Tensor]) -> str:
    """sha256 over the sorted parameter names, dtypes, shapes and raw bytes."""
    h = hashlib.sha256()
    for name in sorted(state_dict):
        t = state_dict[name].detach().cpu().contiguous().reshape(-1)
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def save_checkpoint(
    path: str | Path,
    model: SiameseNet,
    meta: dict[str, Any],
    train_state: dict[str, Any] | None = None,
) -> Path:
    """Write a checkpoint atomically (temp file + rename). Returns ``path``."""
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    obj = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "model_config": model.config.to_dict(),
        "state_dict": state,
        "payload_sha256": payload_sha256(state),
        "meta": meta,
        "train_state": train_state,
    }
    buf = io.BytesIO()
    torch.save(obj, buf)
    with atomic_path(path) as tmp:
        tmp.write_bytes(buf.getvalue())
    return Path(path)


def checkpoint_name(path_or_name: str | Path, sha256: str | None = None) -> str:
    """How a checkpoint names another one (the ``init`` it was trained from): the shipped name
    (:data:`SHIPPED`) when it is one or its file has the bytes of one (``sha256``, the file's,
    computed when not given and the file exists), else the file's name (``baseline8k.pt``);
    never a path of the machine it was trained on. Record ``sha256`` beside it."""
    s = str(path_or_name)
    if s in SHIPPED:
        return s
    path = Path(s)
    if sha256 is None and path.is_file():
        sha256 = sha256_file(path)
    if sha256 is not None:
        for name in SHIPPED:
            shipped = resolve_checkpoint_path(name)
            if shipped.is_file() and sha256_file(shipped) == sha256:
                return name
    return path.name


def _manifest_sha(name: str) -> str | None:
    try:
        entry = load_manifest().entry(f"ckpt-{name}")
    except (ManifestError, FileNotFoundError):
        return None
    for f in entry.files:
        if f.path is not None and Path(f.path).name == f"{name}.pt":
            return f.sha256
    return None


def read_checkpoint(path_or_name: str | Path, *, verify_manifest: bool = True) -> dict[str, Any]:
    """Read and verify a checkpoint dict (see the module docstring). Adds ``meta["sha256"]``."""
    path = resolve_checkpoint_path(path_or_name)
    hint = (
        "run `make checkpoints` to rebuild the shipped ones"
        if str(path_or_name) in SHIPPED
        else "point to a checkpoint written by `wag train`"
    )
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist; {hint}")
    file_sha = sha256_file(path)
    if verify_manifest and str(path_or_name) in SHIPPED:
        expected = _manifest_sha(str(path_or_name))
        if expected is not None and expected != file_sha:
            raise CheckpointError(
                f"checkpoint {path} has sha256 {file_sha} "
                "but the data manifest's lock (wag/data/manifest.lock.yaml) records "
                f"{expected}; "
                "the file is corrupted or stale: "
                f"restore it with `git checkout -- {path.name}` or {hint}"
            )
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds on truncated or foreign files
        raise CheckpointError(
            f"checkpoint {path} cannot be read ({type(exc).__name__}: {exc}); "
            f"it is corrupted or not a torch file: {hint}"
        ) from None
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise CheckpointError(
            f"{path} is not a {FORMAT} checkpoint (no 'format: {FORMAT}' field); {hint}"
        )
    if obj.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path} has format_version {obj.get('format_version')!r}; this wag reads "
            f"{FORMAT_VERSION}: retrain with `wag train`"
        )
    if payload_sha256(obj["state_dict"]) != obj["payload_sha256"]:
        raise CheckpointError(
            f"checkpoint {path}: the weights do not match their recorded checksum "
            f"(the file is corrupted); {hint}"
        )
    obj["meta"] = dict(obj.get("meta") or {})
    obj["meta"]["sha256"] = file_sha
    obj["meta"]["path"] = str(path)
    return obj


def load_checkpoint(
    path_or_name: str | Path,
    device: torch.device | str | None = None,
    *,
    verify_manifest: bool = True,
) -> tuple[SiameseNet, dict[str, Any]]:
    """Build the model a checkpoint describes and load its weights, in eval mode.

    Args:
        path_or_name: ``"baseline"``, ``"trinomial"`` (shipped) or a file path.
        device: where to put the model (default: CUDA when present, else CPU).

    Returns:
        ``(model, meta)``; ``meta`` holds the training facts plus ``sha256`` (of the file),
        ``path`` and ``model_config``.
    """
    from wag.nn.model import default_device

    obj = read_checkpoint(path_or_name, verify_manifest=verify_manifest)
    model = model_from_checkpoint(obj)
    model.to(device if device is not None else default_device()).eval()
    meta = obj["meta"]
    meta["model_config"] = obj["model_config"]
    if obj["model_config"].get("kind") == "pose":  # a pose network: the camera it was trained for
        meta.setdefault("camera", (meta.get("train_config") or {}).get("data", {}).get("camera"))
    model.checkpoint_sha256 = meta["sha256"]  # recorded in embedding caches
    return model, meta


def model_from_checkpoint(obj: dict[str, Any], expect: Any = None) -> SiameseNet:
    """A :class:`SiameseNet` (or, for a ``model_config`` of ``kind: pose``, a
    :class:`wag.nn.pose.PoseNet`) with the checkpoint's weights; refuses a config other than
    ``expect``."""
    from wag.nn.pose import PoseModelConfig, PoseNet, is_pose_config

    pose = is_pose_config(obj["model_config"])
    config = (PoseModelConfig if pose else ModelConfig).from_dict(obj["model_config"])
    path = obj.get("meta", {}).get("path", "checkpoint")
    if expect is not None and config != expect:
        raise CheckpointError(
            f"{path} holds a model {config} but {expect} was asked for; "
            "start a fresh run directory or use the matching configuration"
        )
    model = PoseNet(config) if pose else SiameseNet(config)
    try:
        model.load_state_dict(obj["state_dict"], strict=True)
    except RuntimeError as exc:
        raise CheckpointError(
            f"{path}: weights do not fit the recorded model config: {exc}"
        ) from None
    return model


def checkpoint_worlds(meta: dict[str, Any]) -> dict[str, list[dict[str, Any]]]:
    """``{"train": [...], "val": [...]}``: the worlds ``{"preset", "seed"}`` a checkpoint was
    trained and validated on (a continuation's include its init's). Checkpoints made before the
    unseen-worlds protocol trained on one world, named in their training configuration."""
    if "train_worlds" in meta:
        return {"train": list(meta["train_worlds"]), "val": list(meta.get("val_worlds") or [])}
    w = (meta.get("train_config") or {}).get("data", {}).get("world")
    if isinstance(w, dict) and w.get("seed") is not None:
        one = [{"preset": w.get("name"), "seed": int(w["seed"])}]
        return {"train": one, "val": one}  # validated on the val region of the same world
    return {"train": [], "val": []}


def trained_on(meta: dict[str, Any], preset: str, seed: int) -> bool:
    """Whether world ``(preset, seed)`` is among a checkpoint's training or validation worlds."""
    worlds = checkpoint_worlds(meta)
    return any(
        w.get("preset") == preset and int(w.get("seed")) == int(seed)
        for w in worlds["train"] + worlds["val"]
    )


@functools.lru_cache(maxsize=4)
def checkpoint_for(name: str) -> tuple[Any, dict[str, Any]]:
    """``(model, meta)`` of a shipped checkpoint (or a path), on the CPU, in eval mode."""
    return load_checkpoint(name, device="cpu")


def checkpoint_sha256(name: str) -> str:
    """sha256 of the checkpoint file (cheap to repeat: :func:`wag.io.sha256_file` memoises it on
    path, size, mtime and inode)."""
    return memo_sha256(resolve_checkpoint_path(name))
