"""Importers: rheometer tables, LAMMPS logs and LF-DEM output to flow-curve sets.

Each reader returns a validated :data:`~data_schema.flow_curves.FLOW_CURVES` dataset:

* :func:`read_table` — CSV/TSV/semicolon rheometer exports (RheoCompass multi-interval, TRIOS,
  rSpace, plain long or wide tables), units read with pint and converted to Pa and Pa s.
  Meaningless values are an error by default (``invalid="error"``).
* :func:`read_lammps_logs` — one steady-state point per LAMMPS log.
* :func:`read_lfdem` — one steady-state point per LF-DEM ``data_*.dat`` file.

The simulator readers share :mod:`scalingrheo.importers.runs`: the transient is cut by the user's
rule and the rest averaged with :func:`scalingrheo.steady.steady_state`, the same estimator that
collects the project's own runs. Whether a point is meaningful is decided by
:mod:`scalingrheo.flags`, for imported and collected points alike.

For simulator output meaningless means (jammed runs) are kept flagged by default
(``invalid="flag"``), with a :class:`FlaggedPointsWarning`. Bad files raise
:class:`~data_schema.errors.DataFileError` naming file, line and column. :func:`axis_label` labels
a variable from the set's own attributes (the perturbation's name and units, stresses in Pa).
"""

from scalingrheo.flags import HUGE_VISCOSITY
from scalingrheo.importers.lammps import read_lammps_logs
from scalingrheo.importers.lfdem import read_lfdem
from scalingrheo.importers.points import DataFilesError, FlaggedPointsWarning, TruncatedLineWarning, concat_flow_curves
from scalingrheo.importers.table import IgnoredRowsWarning, read_table
from scalingrheo.importers.units import AmbiguousUnitError, UnknownUnitError, axis_label, convert, parse_unit

__all__ = [
    "HUGE_VISCOSITY", "AmbiguousUnitError", "DataFilesError", "FlaggedPointsWarning", "IgnoredRowsWarning",
    "TruncatedLineWarning", "UnknownUnitError", "axis_label", "concat_flow_curves", "convert", "parse_unit",
    "read_lammps_logs", "read_lfdem", "read_table",
]
