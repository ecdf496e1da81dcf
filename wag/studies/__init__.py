"""The studies behind the figures and tables: each module runs experiments, trains or evaluates
for one figure or table and returns its results (a data frame or a dataclass, cached where the
work is long); :mod:`wag.figures` draws them and ``wag figures`` wires the two together.

Nothing here is needed to localise: the library's online path is :mod:`wag.localizer`.
"""
