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
    "embed_aerial_images": "wag.nn.embed",
    "embed_panoramas": "wag.nn.embed",
    "embed_tiles": "wag.nn.embed",
    "IGNORE": "wag.nn.losses",
    "NEG": "wag.nn.losses",
    "POS": "wag.nn.losses",
    "SEMI": "wag.nn.losses",
    "TrinomialParams": "wag.nn.losses",
    "binomial_loss": "wag.nn.losses",
    "pair_labels": "wag.nn.losses",
    "trinomial_loss": "wag.nn.losses",
    "ModelConfig": "wag.nn.model",
    "SiameseNet": "wag.nn.model",
    "to_input": "wag.nn.model",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # what static tools see
    from wag.nn.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
    from wag.nn.embed import embed_aerial_images, embed_panoramas, embed_tiles
    from wag.nn.losses import (
        IGNORE,
        NEG,
        POS,
        SEMI,
        TrinomialParams,
        binomial_loss,
        pair_labels,
        trinomial_loss,
    )
    from wag.nn.model import ModelConfig, SiameseNet, to_input
