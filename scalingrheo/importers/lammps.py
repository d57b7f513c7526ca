"""LAMMPS log files to flow-curve sets: one steady-state point per log.

A LAMMPS log holds one thermo block per ``run`` command: a header line naming the thermo columns
(``Step Temp v_visc ...``, whatever ``thermo_style custom`` asked for), one row of numbers per
thermo output, and a closing ``Loop time of ...`` line. Warnings may be interleaved with the rows.
Every block is parsed; those that have all the mapped columns are joined in order (the first row of
a ``run`` repeats the last row of the one before when they share ``Step``; the repeat is dropped),
the start-up transient is cut, and the rest is averaged with the project's steady-state estimator,
whose standard error respects the correlation in time (see :mod:`scalingrheo.importers.runs` and
:func:`scalingrheo.steady.steady_state`).

The user says which thermo column holds which quantity, e.g.
``{"eta_r": "v_visc", "sigma_star": "v_sigstar", "n_fc": "c_nfc", "strain": "v_strain"}``.
Without a mapping a column named like the quantity (``eta_r``, ``v_eta_r``, ``c_eta_r``) is used.
The volume fraction and the active stress come from the user, from ``variable`` lines of the
echoed input (``variable phi equal 0.56``) when the user names the variable, or from a mapped
thermo column.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from data_schema.errors import DataFileError, Problem
from scalingrheo.flags import HUGE_VISCOSITY
from scalingrheo.importers.points import TruncatedLineWarning, build_flow_curves
from scalingrheo.importers.runs import read_runs, steady_point, steady_start

__all__ = ["QUANTITIES", "ThermoBlock", "parse_log", "read_lammps_logs"]

# Quantities a thermo column can be mapped to. eta_r and sigma_star are required.
QUANTITIES = ("eta_r", "sigma_star", "n_fc", "strain", "phi", "sigma_a_star")

_VARIABLE = re.compile(r"^\s*variable\s+(\S+)\s+(equal|index|string|constant|internal|loop|world|universe|format|getenv|file|atomfile|python|timer|vector|atom)\s+(.*?)\s*$")
_VERSION = re.compile(r"^LAMMPS \((.+)\)\s*$")


@dataclass
class ThermoBlock:
    """One thermo block of a LAMMPS log.

    Attributes
    ----------
    columns : list of str
        Thermo column names from the header line.
    header_line : int
        1-based line of the header.
    lines : list of int
        1-based line of each row.
    rows : numpy.ndarray
        Values, shape (rows, columns).
    complete : bool
        Whether the block ended with "Loop time" (False for a run that was cut off).
    """

    columns: list[str]
    header_line: int
    lines: list[int] = field(default_factory=list)
    rows: np.ndarray | None = None
    complete: bool = False


def _float(token: str) -> float | None:
    try:
        return float(token)
    except ValueError:
        return {"-nan": float("nan"), "nan": float("nan")}.get(token.lower())


def _is_header(tokens: list[str]) -> bool:
    return bool(tokens) and tokens[0][0].isalpha() and all(_float(t) is None for t in tokens)


def _is_first_row(lines: list[str], k: int, width: int) -> bool:
    while k < len(lines) and lines[k].lstrip().startswith("WARNING"):
        k += 1
    cells = lines[k].split() if k < len(lines) else []
    return len(cells) == width and all(_float(c) is not None for c in cells)


def parse_log(path, problems: list[Problem] | None = None) -> tuple[list[ThermoBlock], list[tuple[int, str, str]], str | None]:
    """Parse the thermo blocks and ``variable`` lines of a LAMMPS log.

    Parameters
    ----------
    path : path-like
        A ``log.lammps``.
    problems : list of Problem, optional
        Receives rows whose cells are not numbers (with their line and column).

    Returns
    -------
    blocks : list of ThermoBlock
    variables : list of (line, name, value text)
    version : str or None
        The LAMMPS version from the first line ("29 Sep 2021 - Update 2").
    """
    problems = [] if problems is None else problems
    text = Path(path).read_text(encoding="utf-8", errors="replace")
    lines = text.splitlines()
    # A log of a run still going (or copied while written) can end inside a number: "40.125" cut to
    # "4" has as many cells as a whole row. A last line without a line break is not a thermo row.
    cut = len(lines) if text and not text.endswith(("\n", "\r")) else None
    blocks: list[ThermoBlock] = []
    variables: list[tuple[int, str, str]] = []
    version = None
    i = 0
    while i < len(lines):
        text = lines[i]
        if version is None and (m := _VERSION.match(text.strip())):
            version = m.group(1)
        if m := _VARIABLE.match(text):
            variables.append((i + 1, m.group(1), m.group(3)))
        tokens = text.split()
        # A header is a line of names followed by a row of as many numbers (warnings may come
        # between). This finds the header of any thermo_style, not only those starting with "Step".
        if _is_header(tokens) and _is_first_row(lines, i + 1, len(tokens)):
            block = ThermoBlock(tokens, i + 1)
            rows = []
            i += 1
            while i < len(lines):
                text = lines[i]
                if text.startswith("Loop time"):
                    block.complete = True
                    break
                cells = text.split()
                if not cells or text.lstrip().startswith(("WARNING", "ERROR")):
                    if text.lstrip().startswith("ERROR"):
                        break
                    i += 1
                    continue
                values = [_float(c) for c in cells]
                if cut == i + 1 and len(cells) == len(tokens) and all(v is not None for v in values):
                    warnings.warn(TruncatedLineWarning(
                        f"{path}: line {i + 1}, the last, does not end with a line break, so its numbers may have been "
                        "cut (a log still being written); that thermo row is not averaged in"
                    ), stacklevel=2)
                elif len(cells) == len(tokens) and all(v is not None for v in values):
                    rows.append(values)
                    block.lines.append(i + 1)
                elif len(cells) == len(tokens) and any(v is not None for v in values):
                    for name, cell, v in zip(tokens, cells, values):
                        if v is None:
                            problems.append(Problem(f"line {i + 1}, column {name!r}", f"is {cell!r}, not a number", "a number"))
                # Other lines (fix print output, a half-written last row) are not thermo rows.
                i += 1
            block.rows = np.array(rows, dtype=np.float64).reshape(len(rows), len(tokens))
            blocks.append(block)
        i += 1
    return blocks, variables, version


def _default_columns(blocks: list[ThermoBlock]) -> dict[str, str]:
    names = {c.lower(): c for b in blocks for c in b.columns}
    out = {}
    for q in QUANTITIES:
        for candidate in (q, f"v_{q}", f"c_{q}", q.replace("_", ""), f"v_{q.replace('_', '')}", f"c_{q.replace('_', '')}"):
            if candidate.lower() in names:
                out[q] = names[candidate.lower()]
                break
    return out


def _variable_value(variables, name: str, path: Path, problems: list[Problem], what: str) -> float | None:
    found = [(line, value) for line, var, value in variables if var == name]
    if not found:
        problems.append(Problem("variable lines", f"define no variable {name!r} (for {what})", f"a line 'variable {name} equal VALUE' in the echoed input, or {what}= given"))
        return None
    values = {}
    for line, text in found:
        token = text.split()[0] if text.split() else ""
        v = _float(token)
        if v is None:
            problems.append(Problem(f"line {line}", f"variable {name} is {text!r}, not a number", f"a number, or {what}= given"))
            return None
        values.setdefault(v, line)
    if len(values) > 1:
        shown = ", ".join(f"{v:g} (line {line})" for v, line in values.items())
        problems.append(Problem(f"variable {name!r}", f"is defined with different values: {shown}", f"one value, or {what}= given"))
        return None
    return next(iter(values))


def read_lammps_logs(
    paths,
    *,
    columns: Mapping[str, str] | None = None,
    phi=None,
    phi_variable: str | None = None,
    sigma_a_star=None,
    sigma_a_star_variable: str | None = None,
    discard: float = 0.2,
    discard_strain: float | None = None,
    min_blocks: int = 8,
    origin: str | None = None,
    invalid: str = "flag",
    huge: float = HUGE_VISCOSITY,
) -> xr.Dataset:
    """Read LAMMPS logs, one run each, into a flow-curve set with one point per log.

    Parameters
    ----------
    paths : path-like or sequence of path-like
        ``log.lammps`` files.
    columns : mapping of quantity to thermo column, optional
        ``{"eta_r": "v_visc", "sigma_star": "v_sigstar", "n_fc": "c_nfc", "strain": "v_strain"}``.
        Quantities: ``eta_r`` and ``sigma_star`` (required, dimensionless), ``n_fc``, ``strain``
        (accumulated shear strain, for ``discard_strain``), ``phi``, ``sigma_a_star``. Unmapped
        quantities are looked for under their own names (``eta_r``, ``v_eta_r``, ``c_eta_r``).
    phi, sigma_a_star : float, sequence or mapping, optional
        Volume fraction and dimensionless active stress: one value for all logs, one per log, or a
        mapping from file name to value. They take precedence over the variables and columns.
    phi_variable, sigma_a_star_variable : str, optional
        Names of ``variable`` lines in the log holding them (``variable phi equal 0.56``).
    discard : float
        Fraction of the rows to drop as the transient (default 0.2).
    discard_strain : float, optional
        Strain to drop instead (needs a ``strain`` column).
    min_blocks : int
        Fewest blocks at the plateau of the blocking error before the error bar is marked doubtful
        in the provenance (default 8; :func:`scalingrheo.steady.steady_state`).
    origin : str, optional
        Defaults to "LAMMPS (<version>)" from the log's first line.
    invalid : {"flag", "error"}
        What to do with a meaningless steady-state mean (``eta_r <= 0``, ``eta_r > huge``, NaN, or
        ``sigma_star <= 0``). Default ``"flag"`` for simulator output, where jammed runs really
        give them: the point is kept with ``valid = False``, a ``flag``, and a
        :class:`~scalingrheo.importers.FlaggedPointsWarning`. ``"error"`` raises instead.
    huge : float
        ``eta_r`` above this is meaningless (default 1e8).

    Returns
    -------
    xarray.Dataset
        A validated ``flow_curves`` dataset: ``phi``, ``sigma_star``, ``eta_r``, ``eta_r_err``,
        optionally ``n_fc``, ``n_fc_err``, ``sigma_a_star``; ``source`` names file and lines.

    Raises
    ------
    DataFileError
        For a log without a usable thermo block (naming the columns its blocks have), without
        phi, with non-numeric thermo cells, or too short after the transient.
    """
    def read_one(path, phi_value, active):
        return _read_one(path, columns or {}, phi_value, phi_variable, active, sigma_a_star_variable,
                         discard, discard_strain, min_blocks, invalid, huge)

    runs = read_runs(paths, read_one, what="logs", columns=columns, quantities=QUANTITIES,
                     phi=phi, sigma_a_star=sigma_a_star, invalid=invalid, huge=huge)
    if origin is None:
        origin = f"LAMMPS ({', '.join(runs.versions)})" if runs.versions else "LAMMPS"
    provenance = runs.provenance(
        "scalingrheo.importers.read_lammps_logs", columns=dict(columns or {}), phi=phi, phi_variable=phi_variable,
        sigma_a_star=sigma_a_star, sigma_a_star_variable=sigma_a_star_variable, discard=discard,
        discard_strain=discard_strain, min_blocks=min_blocks, invalid=invalid, huge=huge,
    )
    return build_flow_curves(runs.data, origin=origin, provenance=provenance)


def _read_one(path, columns, phi, phi_variable, sigma_a_star, sigma_a_star_variable, discard, discard_strain, min_blocks, invalid, huge):
    problems: list[Problem] = []
    blocks, variables, version = parse_log(path, problems)
    if not blocks:
        raise DataFileError(path, [Problem("line 1", "has no thermo block (a header line followed by rows of numbers)", "a LAMMPS log with thermo output")])
    mapping = {**_default_columns(blocks), **columns}
    for q in ("eta_r", "sigma_star"):
        if q not in mapping:
            shown = "; ".join(f"block at line {b.header_line}: {' '.join(b.columns)}" for b in blocks)
            problems.append(Problem(f"line {blocks[0].header_line}", f"no thermo column is mapped to {q}", f"columns={{'{q}': NAME}} with a column of {shown}"))
    if discard_strain is not None and "strain" not in mapping:
        problems.append(Problem("columns", "discard_strain needs a strain column", "columns={'strain': 'v_strain'} or discard="))
    if problems:
        raise DataFileError(path, problems)
    wanted = list(dict.fromkeys(mapping.values()))
    usable = [b for b in blocks if all(c in b.columns for c in wanted)]
    if not usable:
        shown = "; ".join(f"line {b.header_line}: {' '.join(b.columns)}" for b in blocks)
        present = {c for b in blocks for c in b.columns}
        missing = [f"{c!r} (for {q})" for q, c in mapping.items() if c not in present]
        what = f"has no column {', '.join(missing)}" if missing else f"has no block with all of {', '.join(wanted)}"
        raise DataFileError(path, [Problem(
            f"line {blocks[0].header_line}, thermo header", what, f"columns that exist; the thermo blocks have: {shown}",
        )])
    series = {q: [] for q in mapping}
    lines: list[int] = []
    last_step = None
    for b in usable:
        step = b.columns.index("Step") if "Step" in b.columns else None
        for k, line in enumerate(b.lines):
            if step is not None and k == 0 and last_step is not None and b.rows[k, step] == last_step:
                continue  # a new run repeats the last thermo row of the previous one
            for q, col in mapping.items():
                series[q].append(b.rows[k, b.columns.index(col)])
            lines.append(line)
        if step is not None and b.lines:
            last_step = b.rows[-1, step]
    arrays = {q: np.asarray(v, dtype=np.float64) for q, v in series.items()}
    start = steady_start(len(lines), discard=discard, strain=arrays.get("strain"), discard_strain=discard_strain)
    steady = steady_point(path, arrays, lines, start, column_of=mapping, min_blocks=min_blocks, invalid=invalid, huge=huge,
                          options=f", discard={discard}, discard_strain={discard_strain}")
    problems += steady.problems
    point: dict = dict(steady.point)
    means = {q: s.mean for q, s in steady.steady.items()}
    phi_value = phi if phi is not None else (
        _variable_value(variables, phi_variable, path, problems, "phi") if phi_variable else means.get("phi")
    )
    if phi_value is None and not phi_variable:
        problems.append(Problem("phi", "is not given, named as a variable or mapped to a column", "phi=, phi_variable= or columns={'phi': ...}"))
    elif phi_value is not None and not 0.0 < phi_value < 1.0:
        problems.append(Problem("phi", f"is {phi_value:g}, outside (0, 1)", "a volume fraction"))
    point["phi"] = phi_value
    active = sigma_a_star if sigma_a_star is not None else (
        _variable_value(variables, sigma_a_star_variable, path, problems, "sigma_a_star") if sigma_a_star_variable else means.get("sigma_a_star")
    )
    if active is not None:
        if active < 0:
            problems.append(Problem("sigma_a_star", f"is {active:g}", "sigma_a_star >= 0"))
        point["sigma_a_star"] = active
    if problems:
        raise DataFileError(path, problems)
    point.update(valid=not steady.flags, flag="; ".join(steady.flags), source=f"{path.name}:{steady.where}")
    note = {
        "version": version,
        "blocks": [b.header_line for b in usable],
        "incomplete_blocks": [b.header_line for b in usable if not b.complete],
        "rows": len(lines), "first_kept_row": start,
        "columns": mapping,
        "steady_state": steady.note,
    }
    return point, note
