"""A localisation system as its settings name it: the paper's experiments and systems as presets
(:mod:`wag.system.presets`: defaults, :func:`make_config`, the configuration :func:`reference`),
what a configuration may hold (:mod:`wag.system.schema`, :func:`validate`), the seeded streams
(:mod:`wag.system.seeding`), and the parts a configuration assembles: the measurement models and
their fits (:mod:`wag.system.fits`, Eq. 3-4), the coarse-to-fine stage's crops
(:mod:`wag.system.fine`) and the run's tile embeddings and max index (:mod:`wag.system.build`).

Both the online localiser (:mod:`wag.localizer`) and the experiments (:mod:`wag.experiments`)
build on it, so that a drive and a route with the same settings give the same estimates.

>>> conf = make_config("chicago-c1", "wag")  # doctest: +SKIP
>>> measurement, info = make_measurement(conf["system"])  # doctest: +SKIP
"""

from wag._lazy import lazy_exports

#: public name -> the module that defines it (imported on first use: PEP 562)
_EXPORTS = {
    "DEFAULTS": "wag.system.presets",
    "EXPERIMENTS": "wag.system.presets",
    "SYSTEMS": "wag.system.presets",
    "make_config": "wag.system.presets",
    "reference": "wag.system.presets",
    "SCHEMA": "wag.system.schema",
    "validate": "wag.system.schema",
    "config_hash": "wag.system.seeding",
    "filter_rng": "wag.system.seeding",
    "rng_for": "wag.system.seeding",
    "scenario_rng": "wag.system.seeding",
    "make_measurement": "wag.system.fits",
    "make_fine": "wag.system.fits",
    "measurement_fit": "wag.system.fits",
    "embeddings_for": "wag.system.build",
    "fingerprint": "wag.system.build",
    "make_max_index": "wag.system.build",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
