# Every dataset, checkpoint and generated artefact of wag. Schema: wag/data/manifest.py.
# Check with `wag data list` and `wag data verify [ID ...]`.
version: 1
entries: []
