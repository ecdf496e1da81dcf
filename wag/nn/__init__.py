"""The Siamese network of WAG: model, losses, batches, training, embedding, checkpoints.

Public entry points::

    from wag.nn import SiameseNet, ModelConfig, load_checkpoint
    model, meta = load_checkpoint("baseline")        # or "trinomial", or a path
    from wag.nn.embed import embed_tiles, embed_panoramas
"""

from wag.nn.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from wag.nn.model import ModelConfig, SiameseNet, to_input

__all__ = [
    "CheckpointError",
    "ModelConfig",
    "SiameseNet",
    "load_checkpoint",
    "save_checkpoint",
    "to_input",
]
