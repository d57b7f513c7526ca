"""Data shipped with scalingrheo: the default flow-curve set of ``scalingrheo demo``.

The files are read with :mod:`importlib.resources` (see :func:`scalingrheo.report.default_data_path`),
so they work from an installed package as well as from a source checkout. What they are and the
command that made them are in ``scalingrheo/data/README.md``.
"""
