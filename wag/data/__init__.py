"""Data: the manifest, pair datasets, the VIGOR loader and the Google Static Maps fetcher."""
