r"""LF-DEM ``data_*.dat`` output to flow-curve sets: one steady-state point per file.

An LF-DEM data file starts with ``#`` lines: a few settings (``# LF_DEM version ...``,
``# np 500``, ``# VF 0.56``), the output units (``# data in r units.``) and one line per column,
``#1: time``, ``#2: cumulated shear strain``, ``#3: shear rate``, ``#4: viscosity``, ... A quantity
of several components names a range, ``#20-22: shear strain``. Then come whitespace-separated rows,
``n`` standing for a column with no value. Columns are located by their header numbers, so a file
whose ranges are off by one (some versions wrote ``#i-(i+width)``) is still read right.

Units. LF-DEM's internal force unit is F_R0 (the repulsion, in ``r`` units), lengths are in a, and
it writes viscosities times 6 pi (so in units of the solvent viscosity, whatever the force unit)
and stresses times 6 pi (its ``Dimensional::UnitSystem::convertUnit``). A stress is therefore
written as :math:`\sigma_{LF} = 6\pi a^2 \sigma / F_{R0}`, as the issue states, and with
:math:`F_{R0} = f_r` the schema's :math:`\sigma^* = \sigma a^2/f_r = \sigma_{LF}/(6\pi)`, the
default ``stress_scale``. Its rate is :math:`\dot\gamma^* = 6\pi\eta_0 a^2\dot\gamma/F_{R0}`,
so :math:`\sigma_{LF} = \eta_r \dot\gamma^*`, i.e. :math:`\sigma^* = \eta_r\dot\gamma^*/(6\pi)`
as in docs/model.md section 3. The ``viscosity`` column is the relative viscosity :math:`\eta/\eta_0`.
Older LF-DEM versions used other output factors; give ``stress_scale`` for those.

The stress of a row is the ``shear stress`` column (the imposed stress of a stress-controlled run);
when that column is absent or zero throughout (a rate-controlled run) it is
``viscosity * shear rate``. ``eta_r`` is the steady-state mean of the ``viscosity`` column and
``n_fc`` that of ``frictional contact number`` (frictional contacts per particle, 2 × pairs / N,
as the schema defines it).

The volume fraction is taken from the user, else the ``# VF`` header line, else the file name
(LF-DEM names runs like ``data_D3N500VF0.56Bidi1.4_0.5Cubic_1_....dat``).
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import xarray as xr

from data_schema.errors import DataFileError, Problem
from scalingrheo.flags import HUGE_VISCOSITY
from scalingrheo.importers.points import TruncatedLineWarning, build_flow_curves
from scalingrheo.importers.runs import read_runs, steady_point, steady_start

__all__ = ["DEFAULT_COLUMNS", "LFDEMData", "parse_data_file", "read_lfdem"]

# LF-DEM column names (as in its headers) for each quantity; the first one present is used.
DEFAULT_COLUMNS: dict[str, tuple[str, ...]] = {
    "eta_r": ("viscosity",),
    "stress": ("shear stress",),
    "shear_rate": ("shear rate",),
    "n_fc": ("frictional contact number",),
    "strain": ("cumulated shear strain", "cumulated strain", "shear strain"),
}

SIGMA_LF_TO_SIGMA_STAR = 1.0 / (6.0 * math.pi)

_COLUMN = re.compile(r"^#\s*(\d+)(?:\s*-\s*(\d+))?\s*:\s*(.*?)\s*$")
_UNITS = re.compile(r"^#\s*data in\s+(\S+)\s+units", re.IGNORECASE)
_SETTING = re.compile(r"^#\s*(np|VF|Lx|Ly|Lz|flow_type|LF_DEM version)\s+(.*?)\s*$")
_VF_IN_NAME = re.compile(r"VF(\d*\.\d+)")


class LFDEMData:
    """A parsed LF-DEM data file.

    Attributes
    ----------
    columns : dict of str to int
        0-based index of the first value of each named column (the header's name, as written).
    settings : dict of str to str
        ``np``, ``VF``, ``Lx``, ... and ``LF_DEM version`` from the header.
    units : str or None
        The output unit system ("r", "h", ...).
    rows : numpy.ndarray
        Values, shape (rows, values per row); ``n`` cells are NaN.
    lines : numpy.ndarray
        1-based file line of each row.
    header_lines : tuple of int
        First and last 1-based line of the ``#`` header ((0, 0) if there is none).
    """

    def __init__(self, columns, settings, units, rows, lines, header_lines):
        self.columns = columns
        self.settings = settings
        self.units = units
        self.rows = rows
        self.lines = lines
        self.header_lines = header_lines

    @property
    def header(self) -> str:
        """Where the header is, for messages ("header, lines 1-31")."""
        first, last = self.header_lines
        return f"header, lines {first}-{last}" if first else "header (none found)"

    def find(self, name: str) -> str | None:
        """The header name matching ``name`` case- and space-insensitively, or None."""
        key = " ".join(name.lower().split())
        for column in self.columns:
            if " ".join(column.lower().split()) == key:
                return column
        return None


def parse_data_file(path, problems: list[Problem]) -> LFDEMData:
    """Parse an LF-DEM ``data_*.dat`` file; append bad rows to ``problems`` with line and column."""
    columns: dict[str, int] = {}
    settings: dict[str, str] = {}
    units = None
    rows, lines = [], []
    names_by_index: dict[int, str] = {}
    width = None
    first_header = last_header = 0
    with open(path, encoding="utf-8", errors="replace") as fh:
        for number, text in enumerate(fh, start=1):
            stripped = text.strip()
            if not stripped:
                continue
            if stripped.startswith("#"):
                first_header = first_header or number
                last_header = number
                if m := _COLUMN.match(stripped):
                    columns[m.group(3)] = int(m.group(1)) - 1
                    names_by_index[int(m.group(1)) - 1] = m.group(3)
                elif m := _UNITS.match(stripped):
                    units = m.group(1).rstrip(".")
                elif m := _SETTING.match(stripped):
                    settings[m.group(1)] = m.group(2)
                continue
            if not text.endswith(("\n", "\r")):  # the last line, without a line break: maybe cut inside a number
                warnings.warn(TruncatedLineWarning(
                    f"{path}: line {number}, the last, does not end with a line break, so its numbers may have been "
                    "cut (a file still being written); that row is not averaged in"
                ), stacklevel=2)
                continue
            cells = stripped.split()
            if width is None:
                width = len(cells)
            if len(cells) != width:
                problems.append(Problem(f"line {number}", f"has {len(cells)} values, the first row has {width}", "rows of equal length (a cut-off last line?)"))
                continue
            values = []
            for k, cell in enumerate(cells):
                if cell == "n":
                    values.append(math.nan)
                    continue
                try:
                    values.append(float(cell))
                except ValueError:
                    owner = max((i for i in names_by_index if i <= k), default=None)
                    name = names_by_index.get(owner, f"#{k + 1}")
                    problems.append(Problem(f"line {number}, column {name!r}", f"is {cell!r}, not a number", "a number"))
                    values.append(math.nan)
            rows.append(values)
            lines.append(number)
    array = np.array(rows, dtype=np.float64).reshape(len(rows), width or 0)
    return LFDEMData(columns, settings, units, array, np.asarray(lines, dtype=np.int64), (first_header, last_header))


def _phi_of(path: Path, data: LFDEMData) -> tuple[float | None, str]:
    if "VF" in data.settings:
        try:
            return float(data.settings["VF"]), "header"
        except ValueError:
            pass
    m = _VF_IN_NAME.search(path.name)
    if m:
        return float(m.group(1)), "file name"
    return None, ""


def read_lfdem(
    paths,
    *,
    columns: Mapping[str, str] | None = None,
    phi=None,
    sigma_a_star=None,
    stress_scale: float | None = None,
    discard: float = 0.2,
    discard_strain: float | None = None,
    min_blocks: int = 8,
    origin: str | None = None,
    invalid: str = "flag",
    huge: float = HUGE_VISCOSITY,
) -> xr.Dataset:
    """Read LF-DEM data files, one run each, into a flow-curve set with one point per file.

    Parameters
    ----------
    paths : path-like or sequence of path-like
        ``data_*.dat`` files.
    columns : mapping of quantity to header name, optional
        Overrides :data:`DEFAULT_COLUMNS`: ``eta_r`` ("viscosity"), ``stress`` ("shear stress"),
        ``shear_rate`` ("shear rate"), ``n_fc`` ("frictional contact number") and ``strain``
        ("cumulated shear strain"). Names are matched ignoring case and repeated spaces.
    phi, sigma_a_star : float, sequence or mapping, optional
        One value for all files, one per file, or a mapping from file name to value. ``phi``
        defaults to the ``# VF`` header line, then to ``VF0.56`` in the file name.
    stress_scale : float, optional
        Factor from LF-DEM stresses to ``sigma_star``. Default ``1/(6 pi)`` for files in ``r``
        units (see the module docstring); required for files in other units.
    discard : float
        Fraction of the rows dropped as the start-up transient (default 0.2).
    discard_strain : float, optional
        Strain dropped instead, counted on the strain column.
    min_blocks : int
        Fewest blocks at the plateau of the blocking error before the error bar is marked doubtful
        in the provenance (default 8; :func:`scalingrheo.steady.steady_state`).
    origin : str, optional
        Defaults to "LF_DEM <version>" from the header.
    invalid : {"flag", "error"}
        Default ``"flag"`` for simulator output: a meaningless mean (``eta_r <= 0``,
        ``eta_r > huge``, NaN, ``sigma_star <= 0``), as jammed runs give, is kept with
        ``valid = False`` and a ``flag`` and counted in a
        :class:`~scalingrheo.importers.FlaggedPointsWarning`. ``"error"`` raises instead.
    huge : float
        ``eta_r`` above this is meaningless (default 1e8).

    Returns
    -------
    xarray.Dataset
        A validated ``flow_curves`` dataset: ``phi``, ``sigma_star``, ``eta_r``, ``eta_r_err``,
        and ``n_fc``, ``n_fc_err`` when present. ``shear_rate`` is not stored: the schema's is in
        1/s and LF-DEM's is dimensionless.

    Raises
    ------
    DataFileError
        Naming file, line and column: missing columns (listing those there are), non-numeric
        cells, rows of the wrong length, no phi, units other than ``r`` without
        ``stress_scale``, or too few rows after the transient.
    """
    def read_one(path, phi_value, active):
        return _read_one(path, columns or {}, phi_value, active, stress_scale, discard, discard_strain, min_blocks, invalid, huge)

    runs = read_runs(paths, read_one, what="data files", columns=columns, quantities=tuple(DEFAULT_COLUMNS),
                     phi=phi, sigma_a_star=sigma_a_star, invalid=invalid, huge=huge)
    if origin is None:
        origin = f"LF_DEM {', '.join(runs.versions)}" if runs.versions else "LF_DEM"
    provenance = runs.provenance(
        "scalingrheo.importers.read_lfdem", columns=dict(columns or {}), phi=phi, sigma_a_star=sigma_a_star,
        stress_scale=stress_scale, discard=discard, discard_strain=discard_strain, min_blocks=min_blocks,
        invalid=invalid, huge=huge,
    )
    return build_flow_curves(runs.data, origin=origin, provenance=provenance)


def _read_one(path, columns, phi, sigma_a_star, stress_scale, discard, discard_strain, min_blocks, invalid, huge):
    problems: list[Problem] = []
    parsed = parse_data_file(path, problems)
    if parsed.rows.shape[0] == 0:
        problems.append(Problem("data", "the file has no data rows", "rows of numbers after the '#' header"))
    found: dict[str, str] = {}
    available = ", ".join(repr(c) for c in parsed.columns) or "none (no '#k: name' lines)"
    for quantity, defaults in DEFAULT_COLUMNS.items():
        for name in ((columns[quantity],) if quantity in columns else defaults):
            hit = parsed.find(name)
            if hit is not None:
                found[quantity] = hit
                break
        else:
            if quantity in ("eta_r",) or quantity in columns or (quantity == "strain" and discard_strain is not None):
                problems.append(Problem(parsed.header, f"has no column {(columns.get(quantity) or defaults[0])!r} for {quantity}", f"one of the columns {available}"))
    for quantity, name in found.items():
        if parsed.columns[name] >= parsed.rows.shape[1] and parsed.rows.shape[0]:
            problems.append(Problem(parsed.header, f"puts {name!r} at value {parsed.columns[name] + 1}, but rows have {parsed.rows.shape[1]} values", "a header that matches the rows"))
    if "stress" not in found and "shear_rate" not in found:
        problems.append(Problem(parsed.header, "has neither a 'shear stress' nor a 'shear rate' column, so sigma_star is unknown", f"one of the columns {available}"))
    if stress_scale is None:
        if parsed.units not in (None, "r"):
            problems.append(Problem(parsed.header, f"says 'data in {parsed.units} units'; sigma_star needs stresses in repulsive-force units (r)", "an LF-DEM run with output in r units, or stress_scale= given"))
        stress_scale = SIGMA_LF_TO_SIGMA_STAR
    if phi is None:
        phi, phi_from = _phi_of(path, parsed)
        if phi is None:
            problems.append(Problem(parsed.header, "gives no volume fraction ('# VF' line) and the file name has no 'VF<phi>'", "phi= given"))
    else:
        phi_from = "user"
    if phi is not None and not 0.0 < phi < 1.0:
        problems.append(Problem(parsed.header if phi_from == "header" else "phi", f"phi = {phi:g} ({phi_from}) is outside (0, 1)", "a volume fraction"))
    if problems:
        raise DataFileError(path, problems)

    def col(quantity):
        return parsed.rows[:, parsed.columns[found[quantity]]]

    eta = col("eta_r")
    if "stress" in found and np.any(col("stress") != 0):
        sigma_lf, stress_from = col("stress"), found["stress"]
    else:
        sigma_lf, stress_from = eta * col("shear_rate"), f"{found['eta_r']} * {found['shear_rate']}"
    strain = col("strain") if "strain" in found else None
    start = steady_start(eta.size, discard=discard, strain=strain, discard_strain=discard_strain)
    series = {"eta_r": eta, "sigma_star": sigma_lf * stress_scale}
    if "n_fc" in found:
        series["n_fc"] = col("n_fc")
    steady = steady_point(path, series, parsed.lines, start, column_of={**found, "sigma_star": stress_from},
                          min_blocks=min_blocks, invalid=invalid, huge=huge, nan_text="is NaN or 'n'",
                          options=f", discard={discard}, discard_strain={discard_strain}")
    if steady.problems:
        raise DataFileError(path, steady.problems)
    point = {"phi": phi, **steady.point}
    if sigma_a_star is not None:
        point["sigma_a_star"] = float(sigma_a_star)
    point.update(valid=not steady.flags, flag="; ".join(steady.flags), source=f"{path.name}:{steady.where}")
    note = {
        "version": parsed.settings.get("LF_DEM version"),
        "units": parsed.units, "np": parsed.settings.get("np"), "phi_from": phi_from,
        "stress_from": stress_from, "stress_scale": stress_scale,
        "rows": int(eta.size), "first_kept_row": start, "columns": found,
        "steady_state": steady.note,
    }
    return point, note
