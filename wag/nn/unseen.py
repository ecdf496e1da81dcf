"""The unseen-worlds protocol at run time: a network is never judged in a world it learnt.

Training and validation worlds use world seeds 1000 and above (:data:`wag.nn.data.TRAIN_SEED_MIN`);
every experiment world (seed 0, the default, and any seed below 1000) is unseen. Checkpoints
record their training and validation worlds (:func:`wag.nn.checkpoint.checkpoint_worlds`); the
runner and ``wag eval-retrieval`` refuse a checkpoint on one of them unless told explicitly
(``--allow-train-world``), which is how the "seen city" reference numbers are made.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from wag.config import ConfigError

#: What the refusal tells the user to do.
ALLOW_HINT = (
    "use a network trained on other worlds (the shipped baseline and trinomial are), another "
    "world seed, or pass --allow-train-world to run it as a seen-city reference"
)


def seen_world_message(checkpoint: str, meta: dict[str, Any], preset: str, seed: int) -> str | None:
    """Why ``checkpoint`` may not be judged in world ``(preset, seed)``, or ``None`` when the
    world is unseen by it."""
    from wag.nn.checkpoint import trained_on

    if not trained_on(meta, preset, int(seed)):
        return None
    return (
        f"checkpoint {checkpoint!r} was trained or validated on world {preset} seed {seed}: its "
        f"results there would measure recognition of a city it has seen, not localisation"
    )


def check_unseen(confs: Iterable[dict[str, Any]], allow: bool = False) -> list[str]:
    """Refuse (:class:`ConfigError`) run configurations whose network learnt their world.

    Returns the messages of the seen-world runs that ``allow`` lets through (for the log).
    """
    from wag.nn.checkpoint import checkpoint_for

    found: list[str] = []
    for conf in confs:
        preset, seed = str(conf["world"]["preset"]), int(conf["world"]["seed"])
        if preset.startswith(("real:", "vigor:")):
            continue  # real areas: the VIGOR cross-area protocol governs those
        names = [conf["system"]["checkpoint"]]
        if conf["system"].get("fine"):  # the coarse-to-fine stage's network too
            names.append(conf["system"]["fine"]["checkpoint"])
        for name in names:
            msg = seen_world_message(name, checkpoint_for(name)[1], preset, seed)
            if msg is not None and msg not in found:
                found.append(f"{conf['experiment']} {conf['system']['name']}: {msg}")
    if found and not allow:
        raise ConfigError(f"{found[0]}; {ALLOW_HINT}")
    return found
