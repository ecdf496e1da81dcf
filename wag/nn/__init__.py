"""The Siamese network of WAG: model, losses, batches, training, embedding, checkpoints.

Public entry points::

    from wag.nn import SiameseNet, ModelConfig, load_checkpoint
    model, meta = load_checkpoint("baseline")        # or "trinomial", or a path
    from wag.nn.embed import embed_tiles, embed_panoramas
"""

from typing import TYPE_CHECKING

from wag._lazy import lazy_exports

#: public name -> the module that defines it (imported on first use: PEP 562)
_EXPORTS = {
    "CheckpointError": "wag.nn.checkpoint",
    "load_checkpoint": "wag.nn.checkpoint",
    "save_checkpoint": "wag.nn.checkpoint",
    "ModelConfig": "wag.nn.model",
    "SiameseNet": "wag.nn.model",
    "to_input": "wag.nn.model",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # what static tools see
    from wag.nn.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
    from wag.nn.model import ModelConfig, SiameseNet, to_input
