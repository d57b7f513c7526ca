"""Importers: rheometer tables, LAMMPS logs and LF-DEM output to flow-curve sets.

Each reader returns a validated :data:`~data_schema.flow_curves.FLOW_CURVES` dataset:

* :func:`read_table` — CSV/TSV/semicolon rheometer exports, long or wide layout, units converted
  to Pa and Pa s. Meaningless values are an error by default (``invalid="error"``).
* :func:`read_lammps_logs` — one steady-state point per LAMMPS log.
* :func:`read_lfdem` — one steady-state point per LF-DEM ``data_*.dat`` file.

For simulator output meaningless means (jammed runs) are kept flagged by default
(``invalid="flag"``), with a :class:`FlaggedPointsWarning`. Bad files raise
:class:`~data_schema.errors.DataFileError` naming file, line and column.
"""

from data_schema.importers.lammps import read_lammps_logs
from data_schema.importers.lfdem import read_lfdem
from data_schema.importers.points import HUGE_VISCOSITY, DataFilesError, FlaggedPointsWarning, concat_flow_curves
from data_schema.importers.steady_state import BlockAverage, block_average
from data_schema.importers.table import IgnoredRowsWarning, read_table
from data_schema.importers.units import UnknownUnitError, convert, parse_unit

__all__ = [
    "HUGE_VISCOSITY", "BlockAverage", "DataFilesError", "FlaggedPointsWarning", "IgnoredRowsWarning", "UnknownUnitError", "block_average",
    "concat_flow_curves", "convert", "parse_unit", "read_lammps_logs", "read_lfdem", "read_table",
]
