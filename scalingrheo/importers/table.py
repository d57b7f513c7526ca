"""Rheometer tables (CSV, TSV, semicolon exports) to flow-curve sets.

Two layouts are read:

* **long**: one row per point, with columns for the volume fraction, the stress and the viscosity
  (or the shear rate, then ``eta = stress / shear_rate``), and optionally a perturbation level and
  error bars. A file measured at one volume fraction may leave out the ``phi`` column and give
  ``phi=`` instead.
* **wide**: one shared stress column and one viscosity column per volume fraction, the volume
  fraction written in the column header (``"eta phi=0.52 [Pa s]"``, ``"0.52"``, ``"52 %"``).
  Empty cells there mean "not measured at this stress" and are skipped.

Instrument exports are accepted as they come: UTF-8 (with or without byte-order mark) or UTF-16
(recognised by its byte-order mark), comma, tab or semicolon separated (sniffed), with preamble
lines before the table (the header is the row of names above the longest run of rows of numbers,
optionally with a row of units between them), and decimal commas (guessed for semicolon
and tab separated files, or ``decimal=","``). A blank line ends the table; rows of numbers after it
(more intervals or steps) give an :class:`IgnoredRowsWarning`, and ``skip_rows`` picks another.
Column names are matched case-insensitively to quantities, with units read from brackets in the
header (``"Shear Stress [Pa]"``) or from a units row, unless given.

Problems are collected over the whole file and raised together as one
:class:`~data_schema.errors.DataFileError` naming line and column.
"""

from __future__ import annotations

import codecs
import csv
import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from data_schema.errors import DataFileError, Problem
from scalingrheo.flags import HUGE_VISCOSITY, stress_flag, viscosity_flag
from scalingrheo.importers.points import build_flow_curves, check_invalid_option
from scalingrheo.importers.units import DIMENSIONLESS, Unit, UnknownUnitError, known_units_text, parse_unit, unit_from_header

__all__ = ["QUANTITIES", "IgnoredRowsWarning", "read_table"]


class IgnoredRowsWarning(UserWarning):
    """An export holds more than one table (several intervals or steps); only the first is read."""

# Quantities a table column can hold, and the dimensions their units may have.
QUANTITIES: dict[str, tuple[str, ...]] = {
    "phi": ("dimensionless",),
    "phi_err": ("dimensionless",),
    "stress": ("stress", "dimensionless"),
    "viscosity": ("viscosity", "dimensionless"),
    "viscosity_err": ("viscosity", "dimensionless"),
    "shear_rate": ("rate",),
    "sigma_a_star": ("dimensionless",),
    "perturbation": (),  # any unit: stored as given, not converted
    "n_fc": ("dimensionless",),
}

# Header names recognised without a user mapping, compared after _key() (lower case, letters
# and digits only, units in brackets removed). German names because Anton Paar software exports
# in the language of the installation.
_DEFAULT_NAMES: dict[str, tuple[str, ...]] = {
    "phi": ("phi", "φ", "ϕ", "volumefraction", "vf", "packingfraction", "solidfraction", "solidsvolumefraction",
            "volumenanteil", "feststoffanteil"),
    "phi_err": ("phierr", "phierror", "dphi", "phiuncertainty", "phistd"),
    "stress": ("shearstress", "stress", "sigma", "σ", "τ", "tau", "sigmastar", "dimensionlessstress",
               "schubspannung", "scherspannung"),
    "viscosity": ("viscosity", "eta", "η", "shearviscosity", "apparentviscosity", "dynamicviscosity", "etar",
                  "relativeviscosity", "ηr", "viskosität", "viskositat", "viskositaet"),
    "viscosity_err": ("viscosityerr", "viscosityerror", "viscositystd", "viscositysd", "etaerr", "etaerror", "etastd", "etarerr", "etarerror", "deta"),
    "shear_rate": ("shearrate", "rate", "strainrate", "gammadot", "γ", "scherrate", "schergeschwindigkeit"),
    "sigma_a_star": ("sigmaastar", "sigmaa", "activestress"),
    "perturbation": ("perturbation",),
    "n_fc": ("nfc", "frictionalcontacts", "contactsperparticle"),
}

# Readable examples of those names, for messages.
_EXAMPLES = {
    "phi": "'phi', 'Volume fraction'", "stress": "'Shear Stress [Pa]', 'stress', 'sigma_star'",
    "viscosity": "'Viscosity [Pa s]', 'eta', 'eta_r'", "shear_rate": "'Shear Rate [1/s]'",
}

# Header names that say the quantity is already dimensionless (sigma_star, eta_r): unit "1".
_REDUCED_NAMES = ("sigmastar", "dimensionlessstress", "etar", "ηr", "relativeviscosity", "etarerr", "etarerror")

# Quantities whose empty or NaN cells are allowed (stored as NaN).
_OPTIONAL = ("phi_err", "viscosity_err", "n_fc")

_ORIGINS = (
    ("rheocompass", "Anton Paar RheoCompass"), ("anton paar", "Anton Paar"), ("rheoplus", "Anton Paar RheoPlus"),
    ("trios", "TA Instruments TRIOS"), ("ta instruments", "TA Instruments"), ("kinexus", "Malvern Kinexus"),
    ("rspace", "Malvern rSpace"), ("haake", "Thermo HAAKE"), ("rheowin", "Thermo HAAKE RheoWin"),
    ("brookfield", "Brookfield"),
)

_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")
_COMMA_NUMBER = re.compile(r"^[+-]?\d+,\d+([eE][+-]?\d+)?$")
_DOT_NUMBER = re.compile(r"^[+-]?\d*\.\d+([eE][+-]?\d+)?$")
_SPECIAL = {"nan": float("nan"), "-nan": float("nan"), "+nan": float("nan"), "inf": float("inf"), "+inf": float("inf"),
            "-inf": -float("inf"), "infinity": float("inf"), "-infinity": -float("inf")}
_PHI_IN_NAME = re.compile(r"(?:phi|φ|ϕ|vf|volume\s*fraction)\s*[=:_ ]?\s*(\d*[.,]\d+)", re.IGNORECASE)
_PERCENT_IN_NAME = re.compile(r"(\d+(?:[.,]\d+)?)\s*(?:vol\s*)?%")
_BARE_NUMBER = re.compile(r"^\s*(0?[.,]\d+)\s*$")


def _key(text: str) -> str:
    return "".join(ch for ch in str(text).lower() if ch.isalnum())


def _number(cell: str, decimal: str) -> float | None:
    """The number in a cell, or None. NaN and infinities are numbers here."""
    text = cell.strip().replace("\u2212", "-")
    if decimal == ",":
        text = text.replace(",", ".")
    if _NUMBER.match(text):
        return float(text)
    return _SPECIAL.get(text.lower())


@dataclass
class _Column:
    index: int
    header: str  # as written in the file, with its unit
    name: str  # without the unit
    unit: str | None


@dataclass
class _Table:
    path: Path
    encoding: str
    delimiter: str
    decimal: str
    header_line: int  # 1-based
    columns: list[_Column]
    rows: list[tuple[int, list[str]]]  # (1-based line, cells)
    preamble: list[str]
    problems: list[Problem] = field(default_factory=list)


# -- reading the file ----------------------------------------------------------------------

def _decode(path: Path, encoding: str | None) -> tuple[list[str], str]:
    raw = path.read_bytes()
    if encoding is None:
        if raw.startswith(codecs.BOM_UTF8):
            encoding = "utf-8-sig"
        elif raw.startswith(codecs.BOM_UTF16_LE) or raw.startswith(codecs.BOM_UTF16_BE):
            encoding = "utf-16"  # this codec reads the byte-order mark and drops it
        else:
            encoding = "utf-8"
    try:
        text = raw.decode(encoding)
    except UnicodeDecodeError as err:
        line = raw[: err.start].count(b"\n") + 1
        raise DataFileError(path, [Problem(
            f"line {line}", f"is not valid {encoding} (byte {raw[err.start]:#04x} at offset {err.start})",
            "UTF-8, or UTF-16 with a byte-order mark; for other exports pass encoding='cp1252' or the right one",
        )]) from None
    text = text.lstrip("\ufeff")
    return re.split(r"\r\n|\r|\n", text), encoding


def _sniff_delimiter(lines: list[str]) -> str | None:
    # The table is at the end of an export; the preamble above it has other shapes. The delimiter
    # is the candidate whose count is the same on most of the last lines. Ties go to tab, then
    # semicolon, because a comma may be a decimal comma.
    body = [line for line in lines if line.strip()][-30:]
    best, best_score = None, 0.0
    for candidate in ("\t", ";", ","):
        counts = [line.count(candidate) for line in body]
        if not counts:
            continue
        values, freq = np.unique(counts, return_counts=True)
        k = int(np.argmax(freq))
        if values[k] == 0:
            continue
        score = freq[k] / len(body)
        if score > best_score + 1e-12:
            best, best_score = candidate, score
    return best


def _split(lines: list[str], delimiter: str) -> list[list[str]]:
    # Line by line, so that line numbers stay those of the file.
    return [[c.strip() for c in next(csv.reader([line], delimiter=delimiter))] if line.strip() else [] for line in lines]


def _guess_decimal(rows: list[list[str]], delimiter: str) -> str:
    if delimiter == ",":
        return "."
    comma = sum(1 for row in rows for c in row if _COMMA_NUMBER.match(c))
    dot = sum(1 for row in rows for c in row if _DOT_NUMBER.match(c))
    return "," if comma > dot else "."


def _trim(row: list[str]) -> list[str]:
    end = len(row)
    while end and not row[end - 1]:
        end -= 1
    return row[:end]


def _is_data_row(row: list[str], width: int, decimal: str) -> bool:
    cells = _trim(row)
    filled = [c for c in cells if c]
    numeric = sum(1 for c in filled if _number(c, decimal) is not None)
    return 0 < len(cells) <= width and numeric >= 2 and 2 * numeric >= len(filled)


def _looks_like_unit(cell: str) -> bool:
    if re.match(r"^[\[(].*[\])]$", cell):
        return True
    try:
        parse_unit(cell)
    except UnknownUnitError:
        return False
    return True


def _is_units_row(row: list[str], decimal: str) -> bool:
    filled = [c for c in row if c]
    if not filled or any(_number(c, decimal) is not None for c in filled):
        return False
    return 2 * sum(_looks_like_unit(c) for c in filled) >= len(filled)


def _is_header_row(row: list[str], decimal: str) -> bool:
    filled = [c for c in _trim(row) if c]
    return len(filled) >= 2 and all(_number(c, decimal) is None for c in filled)


def _find_header(rows: list[list[str]], decimal: str) -> int | None:
    # Preamble lines can look like a header over one row of numbers ("Interval and data points:",
    # "1", "8"), so the header is the candidate with the longest run of data rows below it.
    best, best_run = None, 0
    for i, row in enumerate(rows):
        if not _is_header_row(row, decimal):
            continue
        width = len(_trim(row))
        j = i + 1
        if j < len(rows) and _is_units_row(rows[j], decimal):
            j += 1
        run = 0
        while j + run < len(rows) and _is_data_row(rows[j + run], width, decimal):
            run += 1
        if run > best_run:
            best, best_run = i, run
    return best


def _read(path: Path, *, encoding: str | None, delimiter: str | None, decimal: str | None, skip_rows: int | None) -> _Table:
    lines, encoding = _decode(path, encoding)
    if delimiter is None:
        delimiter = _sniff_delimiter(lines)
        if delimiter is None:
            raise DataFileError(path, [Problem("line 1", "no comma, tab or semicolon separates the columns", "a delimited table; pass delimiter=")])
    rows = _split(lines, delimiter)
    if decimal is None:
        decimal = _guess_decimal(rows, delimiter)
    if decimal not in (".", ","):
        raise ValueError(f"decimal={decimal!r}; expected '.' or ','")
    if skip_rows is not None:
        header = skip_rows
        if header >= len(rows) or not any(rows[header]):
            raise DataFileError(path, [Problem(f"line {header + 1}", "is empty or past the end of the file", f"the header row after skip_rows={skip_rows}")])
    else:
        header = _find_header(rows, decimal)
        if header is None:
            raise DataFileError(path, [Problem(
                "header", "no row of column names followed by a row of numbers was found",
                "a table with a header row; pass skip_rows= (lines before the header) or delimiter=",
            )])
    names = rows[header]
    start = header + 1
    units_row = None
    if start < len(rows) and _is_units_row(rows[start], decimal):
        units_row, start = rows[start], start + 1
    columns = []
    for k, text in enumerate(names):
        if not text and (units_row is None or k >= len(units_row) or not units_row[k]):
            continue
        name, unit = unit_from_header(text)
        if units_row is not None and k < len(units_row) and units_row[k]:
            unit = units_row[k].strip().strip("[]()").strip()
            text = f"{text} [{unit}]"
        columns.append(_Column(k, text, name, unit))
    table_rows = []
    end = len(rows)
    for i in range(start, len(rows)):
        if not any(rows[i]):  # a blank line ends the table (the next block is another export step)
            end = i
            break
        table_rows.append((i + 1, rows[i]))
    later = next((i for i in range(end, len(rows)) if _is_data_row(rows[i], len(names), decimal)), None)
    if later is not None:
        warnings.warn(IgnoredRowsWarning(
            f"{path}: the table of line {header + 1} ends at line {end + 1}; more rows of numbers follow "
            f"from line {later + 1} and are not read (give skip_rows= to read another table)"
        ), stacklevel=3)
    table = _Table(path, encoding, delimiter, decimal, header + 1, columns, table_rows, lines[:header])
    width = len(names)
    for line, cells in table_rows:
        if len(_trim(cells)) > width:
            table.problems.append(Problem(f"line {line}", f"has {len(_trim(cells))} cells, the header (line {header + 1}) names {width}", "one cell per header column"))
    return table


# -- columns and units ---------------------------------------------------------------------

def _columns_text(table: _Table) -> str:
    return ", ".join(repr(c.header) for c in table.columns)


def _match_columns(table: _Table, columns: Mapping[str, str] | None, perturbation_name: str | None) -> dict[str, _Column]:
    found: dict[str, _Column] = {}
    for quantity, wanted in (columns or {}).items():
        if quantity not in QUANTITIES:
            raise ValueError(f"columns has unknown quantity {quantity!r}; expected some of {', '.join(QUANTITIES)}")
        hits = [c for c in table.columns if _key(wanted) in (_key(c.header), _key(c.name))]
        if hits:
            found[quantity] = hits[0]
        else:
            table.problems.append(Problem(
                f"line {table.header_line}", f"has no column {wanted!r} (given for {quantity})",
                f"one of the columns {_columns_text(table)}",
            ))
    used = {c.index for c in found.values()}
    for quantity, aliases in _DEFAULT_NAMES.items():
        if quantity in found or (columns and quantity in columns):
            continue
        if quantity == "perturbation" and perturbation_name:
            aliases = (_key(perturbation_name), *aliases)
        for c in table.columns:
            if c.index not in used and _key(c.name) in aliases:
                found[quantity] = c
                used.add(c.index)
                break
    return found


def _resolve_unit(table: _Table, quantity: str, column: _Column, units: Mapping[str, str]) -> Unit | None:
    where = f"line {table.header_line}, column {column.header!r}"
    text = units.get(quantity, column.unit)
    if text is None:
        if quantity in ("phi", "phi_err", "sigma_a_star", "n_fc") or _key(column.name) in _REDUCED_NAMES:
            return DIMENSIONLESS
        table.problems.append(Problem(
            where, f"gives no unit for {quantity}",
            f"a unit in the header such as '[Pa]', or units={{'{quantity}': ...}}; known units: {known_units_text()}",
        ))
        return None
    try:
        unit = parse_unit(text)
    except UnknownUnitError:
        table.problems.append(Problem(where, f"has unknown unit {text!r} for {quantity}", f"one of: {known_units_text()}"))
        return None
    if unit.dimension not in QUANTITIES[quantity]:
        table.problems.append(Problem(where, f"has unit {unit.name!r} ({unit.dimension}) for {quantity}", f"a unit of {' or '.join(QUANTITIES[quantity])}"))
        return None
    return unit


def _units_of(table: _Table, found: dict[str, _Column], units: dict[str, str]) -> dict[str, Unit | None]:
    """The unit of each found column (None where it is missing or unknown, with a problem)."""
    out: dict[str, Unit | None] = {}
    for quantity, column in found.items():
        if quantity == "perturbation":  # stored as given, see perturbation_units
            continue
        if quantity == "viscosity_err" and "viscosity_err" not in units and column.unit is None and "viscosity" in found:
            units = {**units, "viscosity_err": units.get("viscosity", found["viscosity"].unit)}  # as the viscosity
        out[quantity] = _resolve_unit(table, quantity, column, units)
    return out


def _phi_from_header(name: str) -> float | None:
    for pattern, scale in ((_PHI_IN_NAME, 1.0), (_BARE_NUMBER, 1.0), (_PERCENT_IN_NAME, 0.01)):
        m = pattern.search(name)
        if m:
            return float(m.group(1).replace(",", ".")) * scale
    return None


def _detect_origin(table: _Table) -> str:
    text = " ".join(table.preamble + [c.header for c in table.columns]).lower()
    for needle, origin in _ORIGINS:
        if needle in text:
            return origin
    return "rheometer (unknown instrument)"


# -- values ------------------------------------------------------------------------------

class _Cells:
    """Reads numbers from cells, collecting problems with line and column."""

    def __init__(self, table: _Table):
        self.table = table

    def where(self, line: int, column: _Column) -> str:
        return f"line {line}, column {column.header!r}"

    def read(self, line: int, cells: list[str], column: _Column, *, optional: bool = False, quantity: str = "") -> float | None:
        cell = cells[column.index] if column.index < len(cells) else ""
        if not cell:
            if optional:
                return float("nan")
            self.table.problems.append(Problem(self.where(line, column), "is empty", f"a number for {quantity or column.name}"))
            return None
        value = _number(cell, self.table.decimal)
        if value is None:
            hint = "; this looks like a decimal comma: pass decimal=','" if _COMMA_NUMBER.match(cell) else ""
            self.table.problems.append(Problem(self.where(line, column), f"is {cell!r}, not a number{hint}", "a number"))
            return None
        if np.isnan(value) and not optional:
            self.table.problems.append(Problem(self.where(line, column), "is NaN", f"a number for {quantity or column.name}"))
            return None
        return value


def _judge(table: _Table, invalid: str, flags: list[str], line: int, column: _Column, text: str) -> None:
    """Keep a meaningless value flagged, or record it as a problem of the file."""
    if not text:
        return
    if invalid == "error":
        table.problems.append(Problem(
            f"line {line}, column {column.header!r}", text,
            "a positive, finite value; check the column mapping and unit, or pass invalid='flag' to keep it flagged",
        ))
    flags.append(text)


def read_table(
    path,
    *,
    columns: Mapping[str, str] | None = None,
    units: Mapping[str, str] | None = None,
    layout: str = "auto",
    phi: float | None = None,
    phi_columns: Mapping[float, str] | None = None,
    perturbation_name: str | None = None,
    perturbation_units: str | None = None,
    perturbation: float | None = None,
    sigma_a_star: float | None = None,
    delimiter: str | None = None,
    decimal: str | None = None,
    skip_rows: int | None = None,
    encoding: str | None = None,
    origin: str | None = None,
    invalid: str = "error",
    huge: float = HUGE_VISCOSITY,
) -> xr.Dataset:
    """Read a rheometer table into a flow-curve set.

    Parameters
    ----------
    path : path-like
        A CSV, TSV or semicolon-separated export.
    columns : mapping of quantity to column name, optional
        Which column holds what, overriding the default name matching. Quantities: ``phi``,
        ``phi_err``, ``stress``, ``viscosity``, ``viscosity_err``, ``shear_rate``,
        ``sigma_a_star``, ``perturbation``, ``n_fc``. Names match the header with or without its
        unit, ignoring case, spaces and punctuation (``"shear stress"`` finds
        ``"Shear Stress [Pa]"``).
    units : mapping of quantity to unit, optional
        Units overriding those in the header: stress in ``Pa``, ``mPa``, ``kPa`` or ``1``
        (dimensionless, giving ``sigma_star``); viscosity in ``Pa s``, ``mPa s``, ``cP``, ``P``
        or ``1`` (relative, giving ``eta_r``); shear rate in ``1/s`` or ``1/min``; ``phi`` in
        ``1`` or ``%``. Values are converted to Pa, Pa s and 1/s.
    layout : {"auto", "long", "wide"}
        ``auto`` reads a long table when a ``phi`` column is found or ``phi`` is given, else a
        wide one when column headers carry volume fractions.
    phi : float, optional
        Volume fraction of every row, for a long table without a ``phi`` column.
    phi_columns : mapping of float to column name, optional
        For a wide table: the viscosity column of each volume fraction, overriding the fractions
        read from the headers.
    perturbation_name, perturbation_units : str, optional
        A named perturbation (``"osp_rate"``, ``"1/s"``; ``"acoustic_voltage"``, ``"V"``). Its
        column is found under ``columns["perturbation"]``, the name itself or "perturbation";
        its values are stored unconverted in ``perturbation`` with the given units (or those of
        the header) and the name in the ``perturbation_name`` attribute.
    perturbation, sigma_a_star : float, optional
        One perturbation level (or dimensionless active stress) for the whole file, when it has
        no such column.
    delimiter : str, optional
        Cell separator; sniffed from the last lines (tab, semicolon or comma) if not given.
    decimal : {".", ","}, optional
        Decimal separator; guessed from the cells for semicolon or tab separated files.
    skip_rows : int, optional
        Lines before the header row (counted in the file, blank lines included). If not given
        the header is the row of names above the longest run of rows of numbers (a row of units
        may sit between them, as Anton Paar and TA exports write it).
    encoding : str, optional
        Text encoding; detected from a byte-order mark (UTF-8, UTF-16), else UTF-8.
    origin : str, optional
        Instrument name for the ``origin`` attribute; detected from the preamble if not given.
    invalid : {"error", "flag"}
        What to do with a non-positive, NaN-free but meaningless viscosity or stress, or a
        viscosity above ``huge``. The default for rheometer tables is ``"error"``: a negative
        viscosity from an instrument means a wrong column or unit. ``"flag"`` keeps such points
        with ``valid = False`` and a ``flag``, leaves them out of fits and issues a
        :class:`~scalingrheo.importers.FlaggedPointsWarning`.
    huge : float
        Viscosities above this, in schema units (``eta_r``, or ``eta`` in Pa s), are meaningless
        (default 1e8).

    Returns
    -------
    xarray.Dataset
        A validated ``flow_curves`` dataset with ``sigma`` (Pa) or ``sigma_star``, ``eta``
        (Pa s) or ``eta_r``, and per-point ``source`` "file:line".

    Raises
    ------
    DataFileError
        Listing every problem of the file with its line and column: missing columns (naming the
        columns there are), unknown units, non-numeric, empty or NaN cells, ``phi`` outside
        (0, 1), and with ``invalid="error"`` non-positive or huge viscosities and stresses.
    """
    check_invalid_option(invalid)
    if layout not in ("auto", "long", "wide"):
        raise ValueError(f"layout={layout!r}; expected 'auto', 'long' or 'wide'")
    if perturbation is not None and sigma_a_star is not None:
        raise ValueError("give perturbation or sigma_a_star, not both")
    if perturbation is not None and columns and "perturbation" in columns:
        raise ValueError("give a perturbation column or one perturbation= for the file, not both")
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    units = dict(units or {})
    for quantity in units:
        if quantity not in QUANTITIES:
            raise ValueError(f"units has unknown quantity {quantity!r}; expected some of {', '.join(QUANTITIES)}")
    table = _read(path, encoding=encoding, delimiter=delimiter, decimal=decimal, skip_rows=skip_rows)
    found = _match_columns(table, columns, perturbation_name)
    if layout == "auto":
        layout = "long" if ("phi" in found or phi is not None) else "wide"
    if layout == "wide" and phi is not None:
        raise ValueError("phi= is for a long table; a wide table names its volume fractions in the headers or phi_columns=")
    if layout == "long" and phi is not None and "phi" in found:
        raise ValueError(f"{path} has a phi column {found['phi'].header!r} and phi={phi} was given; give one")
    if (perturbation is not None or "perturbation" in found) and perturbation_name is None:
        what = f"{path} has a column {found['perturbation'].header!r}" if "perturbation" in found else "perturbation= was given"
        raise ValueError(f"{what}; a perturbation needs perturbation_name (e.g. 'osp_rate') and perturbation_units")

    wide_columns: list[tuple[float, _Column]] = []
    if layout == "wide":
        wide_columns = _wide_columns(table, found, phi_columns)
    required = ["stress"] + (["phi"] if layout == "long" and phi is None else [])
    if "viscosity" not in found and "shear_rate" not in found and layout == "long":
        required.append("viscosity")
    for quantity in required:
        if quantity not in found:
            examples = _EXAMPLES.get(quantity, repr(quantity))
            table.problems.append(Problem(
                f"line {table.header_line}", f"has no column for {quantity}",
                f"a column named like {examples}, or columns={{'{quantity}': NAME}}; the columns are {_columns_text(table)}",
            ))
    unit_of = _units_of(table, found, units)
    wide_units = [_resolve_unit(table, "viscosity", column, units) for _, column in wide_columns]
    if wide_units and all(u is not None for u in wide_units):
        if len({u.dimension for u in wide_units}) > 1:
            table.problems.append(Problem(f"line {table.header_line}", "mixes dimensionless and dimensional viscosity columns", "all in Pa s (or mPa s, cP) or all relative"))
        unit_of["viscosity"] = wide_units[0]
    pert_units = perturbation_units
    if "perturbation" in found or perturbation is not None:
        pert_units = perturbation_units or (found["perturbation"].unit if "perturbation" in found else None)
        if not pert_units:
            table.problems.append(Problem(f"line {table.header_line}", f"gives no unit for the perturbation {perturbation_name!r}", "perturbation_units='1/s' (or the right unit)"))
    if "viscosity" not in found and layout == "long" and unit_of.get("stress") is not None and unit_of["stress"].dimension == "dimensionless":
        table.problems.append(Problem(
            f"line {table.header_line}, column {found['stress'].header!r}",
            "is dimensionless, so no viscosity can be computed from it and the shear rate", "a viscosity column, or a stress in Pa",
        ))
    if table.problems:
        raise DataFileError(path, table.problems)

    if layout == "long":
        data = _long_points(table, found, unit_of, phi, invalid, huge)
    else:
        data = _wide_points(table, found, unit_of, list(zip(wide_columns, wide_units)), invalid, huge)
    if table.problems:
        raise DataFileError(path, table.problems)
    n = len(data["source"])
    if n == 0:
        raise DataFileError(path, [Problem(f"line {table.header_line}", "the table has no data rows", "at least one row")])
    if perturbation is not None:
        data["perturbation"] = [float(perturbation)] * n
    if sigma_a_star is not None:
        data["sigma_a_star"] = [float(sigma_a_star)] * n
    provenance = {
        "importer": "scalingrheo.importers.read_table",
        "file": str(path),
        "encoding": table.encoding,
        "delimiter": table.delimiter,
        "decimal": table.decimal,
        "header_line": table.header_line,
        "layout": layout,
        "columns": {q: c.header for q, c in found.items()},
        "units": {q: u.name for q, u in unit_of.items() if u is not None},
        "phi": phi,
        "wide_columns": {f"{p:g}": c.header for p, c in wide_columns},
        "invalid": invalid,
        "huge": huge,
    }
    return build_flow_curves(
        data,
        origin=origin or _detect_origin(table),
        provenance=provenance,
        perturbation_name=perturbation_name if "perturbation" in data else None,
        perturbation_units=pert_units if "perturbation" in data else None,
    )


def _wide_columns(table: _Table, found: dict[str, _Column], phi_columns: Mapping[float, str] | None) -> list[tuple[float, _Column]]:
    taken = {c.index for c in found.values()}
    out: list[tuple[float, _Column]] = []
    if phi_columns:
        for value, wanted in phi_columns.items():
            hits = [c for c in table.columns if _key(wanted) in (_key(c.header), _key(c.name))]
            if hits:
                out.append((float(value), hits[0]))
            else:
                table.problems.append(Problem(f"line {table.header_line}", f"has no column {wanted!r} (given for phi={value})", f"one of the columns {_columns_text(table)}"))
    else:
        for c in table.columns:
            value = None if c.index in taken else _phi_from_header(c.name)
            if value is not None:
                out.append((value, c))
    if not out and not table.problems:
        table.problems.append(Problem(
            f"line {table.header_line}", "has no phi column and no viscosity columns with a volume fraction in their names",
            f"a long table with a phi column (or phi=), or a wide one with headers like 'eta phi=0.52'; the columns are {_columns_text(table)}",
        ))
    for value, c in out:
        if not 0.0 < value < 1.0:
            table.problems.append(Problem(f"line {table.header_line}, column {c.header!r}", f"names phi = {value:g}, outside (0, 1)", "a volume fraction"))
    return out


def _stress_and_viscosity(unit_of: dict[str, Unit | None]) -> tuple[str, str]:
    stress = "sigma_star" if unit_of["stress"].dimension == "dimensionless" else "sigma"
    visc = unit_of.get("viscosity")
    viscosity = "eta_r" if visc is not None and visc.dimension == "dimensionless" else "eta"
    return stress, viscosity


def _long_points(table, found, unit_of, phi, invalid, huge) -> dict[str, list]:
    cells = _Cells(table)
    stress_name, visc_name = _stress_and_viscosity(unit_of)
    data: dict[str, list] = {"phi": [], stress_name: [], visc_name: [], "valid": [], "flag": [], "source": []}
    extras = {"phi_err": "phi_err", "viscosity_err": f"{visc_name}_err", "shear_rate": "shear_rate",
              "sigma_a_star": "sigma_a_star", "perturbation": "perturbation", "n_fc": "n_fc"}
    for q, name in extras.items():
        if q in found:
            data[name] = []
    for line, row in table.rows:
        ok = True
        values: dict[str, float] = {}
        for q, column in found.items():
            optional = q in _OPTIONAL or (q == "shear_rate" and "viscosity" in found)
            v = cells.read(line, row, column, optional=optional, quantity=q)
            if v is None:
                ok = False
                continue
            unit = unit_of.get(q)
            values[q] = v * unit.factor if unit is not None else v
        if phi is not None:
            values["phi"] = float(phi)
        if not ok:
            continue
        where_phi = found.get("phi")
        if not 0.0 < values["phi"] < 1.0:
            where = f"line {line}, column {where_phi.header!r}" if where_phi else f"line {line} (phi={phi})"
            table.problems.append(Problem(where, f"phi = {values['phi']:g} is outside (0, 1)", "a volume fraction; for percent give units={'phi': '%'}"))
            continue
        for q in ("phi_err", "viscosity_err", "sigma_a_star", "perturbation", "n_fc"):
            if q in values and values[q] < 0:
                table.problems.append(Problem(f"line {line}, column {found[q].header!r}", f"{q} = {values[q]:g} is negative", f"{q} >= 0"))
        flags: list[str] = []
        _judge(table, invalid, flags, line, found["stress"], stress_flag(values["stress"], stress_name))
        if "viscosity" in found:
            viscosity = values["viscosity"]
            visc_column = found["viscosity"]
        else:  # eta = sigma / shear_rate, both already in Pa and 1/s
            rate = values["shear_rate"]
            visc_column = found["shear_rate"]
            _judge(table, invalid, flags, line, visc_column, stress_flag(rate, "shear_rate"))
            with np.errstate(divide="ignore", invalid="ignore"):
                viscosity = float(np.float64(values["stress"]) / rate)
        _judge(table, invalid, flags, line, visc_column, viscosity_flag(viscosity, visc_name, huge))
        data["phi"].append(values["phi"])
        data[stress_name].append(values["stress"])
        data[visc_name].append(viscosity)
        for q, name in extras.items():
            if q in found:
                data[name].append(values[q])
        data["valid"].append(not flags)
        data["flag"].append("; ".join(flags))
        data["source"].append(f"{table.path.name}:{line}")
    return data


def _wide_points(table, found, unit_of, wide_columns, invalid, huge) -> dict[str, list]:
    cells = _Cells(table)
    stress_name, visc_name = _stress_and_viscosity(unit_of)
    data: dict[str, list] = {"phi": [], stress_name: [], visc_name: [], "valid": [], "flag": [], "source": []}
    shared = [q for q in ("shear_rate", "sigma_a_star", "perturbation") if q in found]
    for q in shared:
        data[q] = []
    for line, row in table.rows:
        stress = cells.read(line, row, found["stress"], quantity="stress")
        shared_values = {}
        for q in shared:
            v = cells.read(line, row, found[q], optional=(q == "shear_rate"), quantity=q)
            unit = unit_of.get(q)
            shared_values[q] = None if v is None else (v * unit.factor if unit is not None else v)
        if stress is None or any(v is None for v in shared_values.values()):
            continue
        stress *= unit_of["stress"].factor
        stress_text = stress_flag(stress, stress_name)
        row_flags: list[str] = []
        _judge(table, invalid, row_flags, line, found["stress"], stress_text)
        for (phi, column), unit in wide_columns:
            if column.index >= len(row) or not row[column.index]:
                continue  # not measured at this stress and volume fraction
            viscosity = cells.read(line, row, column, quantity="viscosity")
            if viscosity is None:
                continue
            viscosity *= unit.factor
            flags = list(row_flags)
            _judge(table, invalid, flags, line, column, viscosity_flag(viscosity, visc_name, huge))
            data["phi"].append(phi)
            data[stress_name].append(stress)
            data[visc_name].append(viscosity)
            for q in shared:
                data[q].append(shared_values[q])
            data["valid"].append(not flags)
            data["flag"].append("; ".join(flags))
            data["source"].append(f"{table.path.name}:{line}, column {column.header!r}")
    return data
