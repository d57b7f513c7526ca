"""One steady-state point per simulator output file: what the LAMMPS and LF-DEM readers share.

A simulator's log or data file is one run: it starts from an unsheared packing, goes through a
start-up transient of a few strain units and then fluctuates about a steady state. Each reader
parses its own format into time series (one value per row) and leaves the rest to this module:

* :func:`read_runs` checks the options, reads every file (collecting the files' errors before
  raising them together), joins the per-file points into columns and issues one
  :class:`~scalingrheo.steady.ShortRunWarning` when some runs look too short for their error bars;
* :func:`steady_start` cuts the transient by the user's rule, a fraction of the rows or an amount
  of strain;
* :func:`steady_point` averages the rest with the project's steady-state estimator
  (:func:`scalingrheo.steady.steady_state`: blocking with a plateau test, so the error bars
  respect the correlation in time) and judges the means with :func:`scalingrheo.flags.point_flags`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from data_schema.errors import DataFileError, Problem
from scalingrheo.flags import HUGE_VISCOSITY, point_flags
from scalingrheo.importers.points import check_invalid_option, check_readable, per_file, read_each
from scalingrheo.steady import ShortRunWarning, SteadyState, steady_state

__all__ = ["ImportedRuns", "SteadyPoint", "read_runs", "steady_point", "steady_start"]


@dataclass(frozen=True)
class ImportedRuns:
    """The points of several simulator files, one per file, before they become a flow-curve set.

    Attributes
    ----------
    paths : list of Path
        The files, in the order given.
    data : dict of str to list
        Per-point values by schema variable name (one entry per file).
    notes : dict of str to dict
        What each file's import did (rows kept, columns used, steady-state diagnostics), by path.
    """

    paths: list[Path]
    data: dict[str, list]
    notes: dict[str, dict]

    @property
    def versions(self) -> list[str]:
        """The simulator versions the files name, sorted, without repeats."""
        return sorted({str(n["version"]) for n in self.notes.values() if n.get("version")})

    def provenance(self, importer: str, **options: Any) -> dict[str, Any]:
        """The ``provenance`` attribute: importer, files, every option given, and the notes."""
        plain = {k: dict(v) if isinstance(v, Mapping) else v for k, v in options.items()}
        return {"importer": importer, "files": [str(p) for p in self.paths], **plain, "runs": self.notes}


def read_runs(
    paths,
    read_one: Callable[[Path, Any, Any], tuple[dict[str, Any], dict[str, Any]]],
    *,
    what: str,
    columns: Mapping[str, str] | None,
    quantities: Sequence[str],
    phi,
    sigma_a_star,
    invalid: str,
    huge: float = HUGE_VISCOSITY,
) -> ImportedRuns:
    """Read simulator files, one point each, and join the points into columns.

    Parameters
    ----------
    paths : path-like or sequence of path-like
        The files.
    read_one : callable
        ``read_one(path, phi, sigma_a_star) -> (point, note)``, with this file's ``phi`` and
        ``sigma_a_star`` (None when not given); raises DataFileError for a bad file.
    what : str
        What the files are ("logs", "data files"), for messages.
    columns : mapping, optional
        The user's column mapping; its keys must be among ``quantities``.
    quantities : sequence of str
        The quantities a column can be mapped to.
    phi, sigma_a_star : float, sequence or mapping, optional
        One value for all files, one per file, or a mapping from path or file name to value.
    invalid : {"flag", "error"}
        Checked here; the readers act on it.
    huge : float
        The readers' viscosity threshold, checked here against the schema's largest valid viscosity.

    Returns
    -------
    ImportedRuns

    Warns
    -----
    ShortRunWarning
        Once, if the steady state of some file looks too short (the notes' ``steady_state``
        entries list every warning).

    Raises
    ------
    ValueError
        For unknown options, no files, or files that give different quantities.
    FileNotFoundError
        For a file that does not exist.
    DataFileError, DataFilesError
        For one or several bad files.
    """
    check_invalid_option(invalid, huge)
    paths = [Path(paths)] if isinstance(paths, (str, Path)) else [Path(p) for p in paths]
    if not paths:
        raise ValueError(f"no {what} given")
    for quantity in columns or {}:
        if quantity not in quantities:
            raise ValueError(f"columns has unknown quantity {quantity!r}; expected some of {', '.join(quantities)}")
    phis = per_file(phi, paths, "phi")
    actives = per_file(sigma_a_star, paths, "sigma_a_star")
    for path in paths:
        check_readable(path)
    given = {path: (p, a) for path, p, a in zip(paths, phis, actives)}
    results = read_each(paths, lambda path: read_one(path, *given[path]))
    data: dict[str, list] = {}
    notes: dict[str, dict] = {}
    for path, (point, note) in zip(paths, results):
        notes[str(path)] = note
        for key, value in point.items():
            data.setdefault(key, []).append(value)
    lengths = {k: len(v) for k, v in data.items()}
    if len(set(lengths.values())) != 1:
        raise ValueError(f"the {what} give different quantities ({lengths}); import {what} with the same columns together")
    # As when collecting the project's own runs: one warning for the whole import, the details in
    # the provenance, so that a hundred short runs do not print a hundred lines.
    short = [f"{path}: {text}" for path, note in notes.items()
             for steady in note.get("steady_state", {}).values() for text in steady["warnings"]]
    if short:
        warnings.warn(ShortRunWarning(f"{len(short)} steady-state warning(s), e.g. {short[0]}; see the provenance attribute"),
                      stacklevel=3)
    return ImportedRuns(paths, data, notes)


def steady_start(n_rows: int, *, discard: float = 0.2, strain=None, discard_strain: float | None = None) -> int:
    """Index of the first row of the steady state.

    Parameters
    ----------
    n_rows : int
        Number of rows of the series.
    discard : float
        Fraction of the rows to drop from the start, in [0, 1) (default 0.2). Ignored when
        ``discard_strain`` is given.
    strain : array-like, optional
        Accumulated shear strain of each row (dimensionless); needed for ``discard_strain``.
    discard_strain : float, optional
        Strain to drop from the start, counted from the first row's strain.

    Returns
    -------
    int
        The first row to keep (``n_rows`` if nothing is left).
    """
    if discard_strain is not None:
        if strain is None:
            raise ValueError("discard_strain needs a strain column; map 'strain' to a column or use discard")
        gamma = np.asarray(strain, dtype=np.float64)
        later = np.flatnonzero(gamma - gamma[0] >= discard_strain) if gamma.size else np.array([], int)
        return int(later[0]) if later.size else int(n_rows)
    if not 0.0 <= discard < 1.0:
        raise ValueError(f"discard is {discard}; expected a fraction in [0, 1)")
    return int(math.ceil(discard * n_rows))


@dataclass(frozen=True)
class SteadyPoint:
    """The steady state of one file, as a flow-curve point.

    Attributes
    ----------
    point : dict
        ``eta_r``, ``eta_r_err``, ``sigma_star`` and, with an ``n_fc`` series, ``n_fc`` and
        ``n_fc_err`` (all dimensionless).
    flags : list of str
        Why the means are meaningless (:func:`scalingrheo.flags.point_flags`); empty if valid.
    steady : dict of str to SteadyState
        The estimator's result for every series.
    where : str
        The file lines of the steady state ("lines 52-251").
    problems : list of Problem
        With ``invalid="error"``: NaN samples in the steady state and meaningless means, naming
        line and column. Empty with ``invalid="flag"``.
    """

    point: dict[str, float]
    flags: list[str]
    steady: dict[str, SteadyState]
    where: str
    problems: list[Problem]

    @property
    def note(self) -> dict[str, dict[str, Any]]:
        """Steady-state diagnostics for the provenance, by series."""
        return {q: {"block_size": s.block_size, "n_blocks": s.n_blocks, "n_effective": s.n_effective,
                    "steady": s.steady, "warnings": list(s.warnings)} for q, s in self.steady.items()}


def steady_point(
    path: Path,
    series: Mapping[str, np.ndarray],
    lines: Sequence[int],
    start: int,
    *,
    column_of: Mapping[str, str],
    min_blocks: int,
    invalid: str,
    huge: float,
    options: str = "",
    nan_text: str = "is NaN",
) -> SteadyPoint:
    """Average the rows from ``start`` on into a flow-curve point and judge it.

    Parameters
    ----------
    path : Path
        The file, for errors.
    series : mapping of str to array
        One value per row: ``eta_r`` and ``sigma_star`` (required), optionally ``n_fc`` and other
        quantities (all averaged, in ``steady``), and ``strain`` (checked for NaN, not averaged).
    lines : sequence of int
        1-based file line of each row.
    start : int
        First row of the steady state (from :func:`steady_start`).
    column_of : mapping of str to str
        The file's column behind each series, for messages.
    min_blocks : int
        Fewest blocks at the plateau of the blocking estimate before the error bar is doubtful
        (:func:`scalingrheo.steady.steady_state`).
    invalid : {"flag", "error"}
        With "error", NaN samples and meaningless means become ``problems``.
    huge : float
        ``eta_r`` above this is flagged.
    options : str
        The transient options, for the message when too few rows are left.
    nan_text : str
        How the format writes a missing value, for messages ("is NaN or 'n'").

    Returns
    -------
    SteadyPoint

    Raises
    ------
    DataFileError
        If fewer than two rows are left after the transient.
    """
    n = len(lines)
    if n - start < 2:
        raise DataFileError(path, [Problem(
            f"lines {lines[0]}-{lines[-1]}" if n else "data", f"leave {n - start} row(s) after the transient ({n} rows{options})",
            "at least 2 rows: a longer run or a smaller discard",
        )])
    problems: list[Problem] = []
    if invalid == "error":
        for q, values in series.items():
            bad = np.isnan(values[start:])
            if bad.any():
                first = lines[start + int(np.flatnonzero(bad)[0])]
                problems.append(Problem(f"line {first}, column {column_of[q]!r}", f"{nan_text} ({int(bad.sum())} rows in the steady state)", "numbers, or invalid='flag'"))
    # The user's transient rule picks the rows; steady_state's discard is then that row index
    # (without a strain its positions are sample indices), so both cut at the same row.
    steady = {q: steady_state(values, discard=float(start), min_blocks=min_blocks, name=q, warn=False)
              for q, values in series.items() if q != "strain"}
    point = {"eta_r": steady["eta_r"].mean, "eta_r_err": steady["eta_r"].stderr, "sigma_star": steady["sigma_star"].mean}
    if "n_fc" in steady:
        point["n_fc"], point["n_fc_err"] = steady["n_fc"].mean, steady["n_fc"].stderr
    where = f"lines {lines[start]}-{lines[-1]}"
    flags = point_flags(point["eta_r"], point["sigma_star"], huge)
    if invalid == "error":
        for text in flags:
            column = column_of["eta_r"] if text.startswith("eta_r") else column_of["sigma_star"]
            problems.append(Problem(f"{where}, column {column!r}", f"steady-state mean {text}", "a meaningful run, or invalid='flag' to keep it flagged"))
    return SteadyPoint(point, flags, steady, where, problems)
