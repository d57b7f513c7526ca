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
lines before the tables, and decimal commas (guessed for semicolon and tab separated files, or
``decimal=","``). An export may hold several tables (measuring intervals, steps or actions):

* a table is a header row of names (its first cell may be a label such as ``"Interval data:"``
  or ``"Variables"``), optionally lines of empty cells and a row of units, then rows of numbers,
  up to a blank line or a line of text (the next interval's preamble, ``[step]``);
* a column named ``Action Name`` (Malvern rSpace) or ``Nr-Seg`` (HAAKE RheoWin, ``segment|point``)
  splits one table into one per action or segment;
* one table is read by ``interval=K`` (counted from 1 in the file), several by
  ``interval=[...]``, all by ``phi=[...]`` with one volume fraction per table; ``perturbation=[...]``
  gives each table read its own perturbation level (the drive voltage of each interval).

Column names are matched case-insensitively to quantities, by name and never by unit (a
``Complex Viscosity`` column in mPa·s beside ``Viscosity`` in mPa·s is not a viscosity), with
units read with pint from brackets in the header (``"Shear Stress [Pa]"``) or from a units row,
unless given. A geometry factor declares stresses and viscosities in "rheometer units".

Numbers that could be read two ways are refused, not guessed: ``1,000`` (a thousands separator
or a decimal comma) needs ``decimal=`` or ``thousands=``; a unit that can mean two things
(``mpa``) is an error. A last line without a line break may have been cut inside a number and is
left out with a :class:`TruncatedLineWarning`.

Problems are collected over the whole file and raised together as one
:class:`~data_schema.errors.DataFileError` naming line and column.
"""

from __future__ import annotations

import codecs
import dataclasses
import csv
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from data_schema.errors import DataFileError, Problem
from scalingrheo.flags import HUGE_VISCOSITY, stress_flag, viscosity_flag
from scalingrheo.importers.points import TruncatedLineWarning, build_flow_curves, check_invalid_option, check_readable
from scalingrheo.importers.units import (DIMENSIONLESS, AmbiguousUnitError, Unit, UnknownUnitError, known_units_text, parse_factor,
                                         parse_unit, unit_from_header)

__all__ = ["QUANTITIES", "IgnoredRowsWarning", "TruncatedLineWarning", "read_table"]


class IgnoredRowsWarning(UserWarning):
    """Rows of numbers in an export that belong to no table (no header row above them) are not read."""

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
    "shear_rate": ("shearrate", "rate", "strainrate", "gammadot", "γ", "scherrate", "schergeschwindigkeit",
                   "gp", "γ̇"),  # "GP" (gamma point) in HAAKE RheoWin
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

# Columns named exactly like a variable of the flow-curve schema are in the schema's units (a plain
# long CSV "phi,sigma,eta"); any other name needs its unit in the header or in units=.
_SCHEMA_NAMED = {"stress": {"sigma": "Pa"}, "viscosity": {"eta": "Pa s"}, "viscosity_err": {"etaerr": "Pa s"},
                 "shear_rate": {"shearrate": "1/s"}}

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


# A cell that is a decimal comma or a thousands separator alike: "1,000", "12,500", "-3,250,000".
_THOUSANDS_LIKE = re.compile(r"^[+-]?[1-9]\d{0,2}(,\d{3})+$")
_THOUSANDS_SEPARATORS = (",", ".", " ", "'", "\u202f", "\u00a0")


@dataclass(frozen=True)
class _Format:
    """How numbers are written: the decimal separator and, if declared, the thousands separator."""

    decimal: str = "."
    thousands: str | None = None


def _number(cell: str, fmt: _Format) -> float | None:
    """The number in a cell, or None. NaN and infinities are numbers here."""
    text = cell.strip().replace("\u2212", "-")
    special = _SPECIAL.get(text.lower())
    if special is not None:
        return special
    if fmt.thousands:
        # Only separators between groups of three digits are dropped ("12,500.5", "1.000,5").
        text = re.sub(rf"(?<=\d){re.escape(fmt.thousands)}(?=\d{{3}}(?!\d))", "", text)
    if fmt.decimal == ",":
        if "." in text:  # a dot in a decimal-comma file: a thousands separator or a mistake, never guessed
            return None
        text = text.replace(",", ".")
    if _NUMBER.match(text):
        return float(text)
    return None


def _number_hint(cell: str, fmt: _Format) -> str:
    """Why a cell that looks numeric is not a number under ``fmt``, for the message."""
    if fmt.decimal == "." and re.match(r"^[+-]?[1-9]\d{0,2}(,\d{3})+(\.\d*)?$", cell):
        return "; this is a thousands separator or a decimal comma: pass thousands=',' or decimal=','"
    if fmt.decimal == "." and _COMMA_NUMBER.match(cell):
        return "; this looks like a decimal comma: pass decimal=','"
    if fmt.decimal == "," and re.match(r"^[+-]?\d[\d.,]*([eE][+-]?\d+)?$", cell) and "." in cell:
        return "; a '.' in a file with decimal commas: pass thousands='.' if it separates thousands, or decimal='.'"
    return ""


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
    fmt: _Format = field(default_factory=_Format)
    name: str = ""  # "interval 2", or the action or step name
    width: int = 0  # cells in the header row


# -- reading the file ----------------------------------------------------------------------

def check_encoding(encoding: str | None) -> str | None:
    """Return ``encoding`` if Python knows it, else raise ValueError with one clear line."""
    if encoding is None:
        return None
    try:
        text_encoding = getattr(codecs.lookup(encoding), "_is_text_encoding", True)  # False for 'hex', 'zlib'
    except (LookupError, TypeError):
        text_encoding = False
    if not text_encoding:
        raise ValueError(f"encoding={encoding!r} is not a text encoding Python knows; e.g. 'utf-8', 'utf-16', 'cp1252', 'latin-1'")
    return encoding


def check_delimiter(delimiter: str | None) -> str | None:
    """Return ``delimiter`` if it is one character (not a quote, digit or line break), else raise ValueError."""
    if delimiter is None:
        return None
    if not isinstance(delimiter, str) or len(delimiter) != 1 or delimiter in "\"\r\n0123456789.":
        raise ValueError(f"delimiter={delimiter!r}: expected one character such as ',', ';' or a tab ('tab' on the command line)")
    return delimiter


def _decode(path: Path, encoding: str | None) -> tuple[list[str], str, bool]:
    """The lines of the file, the encoding used, and whether the file ends with a line break."""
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
    ends_with_break = text.endswith(("\n", "\r")) or not text.strip()
    lines = re.split(r"\r\n|\r|\n", text)
    if lines and lines[-1] == "":
        lines.pop()
    return lines, encoding, ends_with_break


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
    # Line by line, so that line numbers stay those of the file. A blank line gives [], a line of
    # delimiters only (empty cells) a list of empty strings: the first ends a table, the second not.
    out = []
    for line in lines:
        if not line.strip(" \t\x00") and delimiter not in line:
            out.append([])
        else:
            out.append([c.strip() for c in next(csv.reader([line], delimiter=delimiter))])
    return out


def _guess_decimal(path: Path, rows: list[list[str]], delimiter: str) -> str:
    if delimiter == ",":
        return "."
    sure_comma = dot = 0
    ambiguous = None
    for i, row in enumerate(rows):
        for k, c in enumerate(row):
            if _THOUSANDS_LIKE.match(c):
                ambiguous = ambiguous or (i + 1, k + 1, c)
            elif _COMMA_NUMBER.match(c):
                sure_comma += 1
            elif _DOT_NUMBER.match(c):
                dot += 1
    if sure_comma > dot:
        return ","
    if ambiguous is not None and sure_comma == 0 and dot == 0:
        line, column, cell = ambiguous
        raise DataFileError(path, [Problem(
            f"line {line}, cell {column}", f"is {cell!r}: 1 with a decimal comma, or {cell.replace(',', '')} with a thousands separator",
            "decimal=',' (European) or thousands=',' (US); the file has no other number that tells",
        )])
    return "."


def _trim(row: list[str]) -> list[str]:
    end = len(row)
    while end and not row[end - 1]:
        end -= 1
    return row[:end]


def _is_data_row(row: list[str], width: int, decimal: _Format) -> bool:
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


def _is_units_row(row: list[str], decimal: _Format) -> bool:
    filled = [c for c in row if c]
    if not filled or any(_number(c, decimal) is not None for c in filled):
        return False
    return 2 * sum(_looks_like_unit(c) for c in filled) >= len(filled)


def _is_header_row(row: list[str], decimal: _Format) -> bool:
    filled = [c for c in _trim(row) if c]
    return len(filled) >= 2 and all(_number(c, decimal) is None for c in filled)


def _skip_empty_cells(rows: list[list[str]], j: int) -> int:
    # Lines of delimiters only (RheoCompass writes one between the header and the units row).
    while j < len(rows) and rows[j] and not any(rows[j]):
        j += 1
    return j


def _has_number(row: list[str], fmt: _Format) -> bool:
    return any(_number(c, fmt) is not None for c in row if c)


@dataclass
class _Block:
    header: int  # 0-based row index of the header
    units: int | None  # of the units row
    start: int  # first data row
    end: int  # one past the last
    run: int  # rows of numbers at the start (the evidence that this is a table)


def _block_at(rows: list[list[str]], i: int, fmt: _Format) -> _Block | None:
    """The table whose header is row ``i``, or None if no rows of numbers follow it."""
    width = len(_trim(rows[i]))
    j = _skip_empty_cells(rows, i + 1)
    units = None
    if j < len(rows) and _is_units_row(rows[j], fmt):
        units, j = j, _skip_empty_cells(rows, j + 1)
    k = j
    while k < len(rows) and _is_data_row(rows[k], width, fmt):
        k += 1
    if k == j:
        return None
    run = k - j
    # The table goes on to a blank line or a line without numbers (a bad cell stays in, to be named).
    while k < len(rows) and any(rows[k]) and _has_number(rows[k], fmt):
        k += 1
    return _Block(i, units, j, k, run)


def _find_blocks(rows: list[list[str]], fmt: _Format) -> list[_Block]:
    blocks = []
    i = 0
    while i < len(rows):
        block = _block_at(rows, i, fmt) if _is_header_row(rows[i], fmt) else None
        if block is None:
            i += 1
            continue
        blocks.append(block)
        i = block.end
    # Preamble lines can look like a header over one row of numbers ("Interval and data points:",
    # "1", "8"); such one-row blocks without units are not tables when real tables follow.
    real = [b for b in blocks if b.run > 1 or b.units is not None]
    return real if real else blocks


def _table_of(path: Path, rows: list[list[str]], lines: list[str], block: _Block, encoding: str, delimiter: str,
              fmt: _Format) -> _Table:
    names = rows[block.header]
    units_row = rows[block.units] if block.units is not None else None
    columns = []
    for k, text in enumerate(names):
        if not text and (units_row is None or k >= len(units_row) or not units_row[k]):
            continue
        name, unit = unit_from_header(text)
        if unit is None and (m := _UNIT_IN_WORDS.match(text)) and _looks_like_unit(m.group(2)):
            name, unit = m.group(1), m.group(2)  # RheoWin: "Tau en Pa", "Eta in Pas"
        if units_row is not None and k < len(units_row) and units_row[k]:
            unit = units_row[k].strip()
            while len(unit) >= 2 and unit[0] in "[(" and unit[-1] in "])":
                unit = unit[1:-1].strip()
            text = f"{text} [{unit}]"
            if not unit:
                unit = None
        columns.append(_Column(k, text, name, unit))
    table_rows = [(i + 1, rows[i]) for i in range(block.start, block.end) if any(rows[i])]
    width = len(names)
    table = _Table(path, encoding, delimiter, fmt.decimal, block.header + 1, columns, table_rows,
                   lines[: block.header], fmt=fmt, width=width)
    for line, cells in table_rows:
        if len(_trim(cells)) > width:
            table.problems.append(Problem(f"line {line}", f"has {len(_trim(cells))} cells, the header (line {block.header + 1}) names {width}", "one cell per header column"))
    return table


# Columns that name the step a row belongs to: the action (Malvern rSpace), or "segment|point"
# (HAAKE RheoWin "Nr-Seg", e.g. "2|5").
_STEP_COLUMNS = ("actionname", "stepname", "nrseg")
_UNIT_IN_WORDS = re.compile(r"^(.*?\S)\s+(?:in|en)\s+(\S+)\s*$")


def _step_of(column: _Column, cell: str) -> str:
    if _key(column.name) == "nrseg":
        return f"segment {cell.split('|')[0].strip()}"
    return cell


def _split_steps(table: _Table) -> list[_Table]:
    """One table per action or segment (rSpace and RheoWin write all of them into one table)."""
    step = next((c for c in table.columns if _key(c.name) in _STEP_COLUMNS), None)
    if step is None:
        return [table]
    parts: list[_Table] = []
    for line, cells in table.rows:
        value = _step_of(step, cells[step.index] if step.index < len(cells) else "")
        if not parts or parts[-1].name != value:
            parts.append(_Table(table.path, table.encoding, table.delimiter, table.decimal, table.header_line,
                                table.columns, [], table.preamble, fmt=table.fmt, name=value, width=table.width))
        parts[-1].rows.append((line, cells))
    if table.problems and parts:
        parts[0].problems.extend(table.problems)
    return parts or [table]


def _read(path: Path, *, encoding: str | None, delimiter: str | None, decimal: str | None, thousands: str | None,
          skip_rows: int | None) -> list[_Table]:
    """Every table of the file, in file order."""
    lines, encoding, ends_with_break = _decode(path, encoding)
    if delimiter is None:
        delimiter = _sniff_delimiter(lines)
        if delimiter is None:
            raise DataFileError(path, [Problem("line 1", "no comma, tab or semicolon separates the columns", "a delimited table; pass delimiter=")])
    rows = _split(lines, delimiter)
    if decimal not in (None, ".", ","):
        raise ValueError(f"decimal={decimal!r}; expected '.' or ','")
    if thousands is not None:
        if thousands not in _THOUSANDS_SEPARATORS or thousands == decimal:
            raise ValueError(f"thousands={thousands!r}; expected one of ',', '.', ' ', \"'\" and not the decimal separator")
        if decimal is None and thousands in (",", "."):
            decimal = "," if thousands == "." else "."
    if decimal is None:
        decimal = _guess_decimal(path, rows, delimiter)
    fmt = _Format(decimal, thousands)
    if skip_rows is not None:
        if skip_rows < 0 or skip_rows >= len(rows) or not any(rows[skip_rows]):
            raise DataFileError(path, [Problem(f"line {skip_rows + 1}", "is empty or past the end of the file", f"the header row after skip_rows={skip_rows}")])
        block = _block_at(rows, skip_rows, fmt)
        if block is None:  # the user says where the header is: read to the next blank line, naming bad cells
            j = _skip_empty_cells(rows, skip_rows + 1)
            units = j if j < len(rows) and _is_units_row(rows[j], fmt) else None
            start = _skip_empty_cells(rows, j + 1) if units is not None else j
            end = start
            while end < len(rows) and rows[end]:
                end += 1
            block = _Block(skip_rows, units, start, end, 0)
        blocks = [block]
    else:
        blocks = _find_blocks(rows, fmt)
        if not blocks:
            raise DataFileError(path, [Problem(
                "header", "no row of column names followed by a row of numbers was found",
                "a table with a header row; pass skip_rows= (lines before the header) or delimiter=",
            )])
        inside = {i for b in blocks for i in range(b.header, b.end)}
        orphan = next((i for i in range(len(rows)) if i not in inside and _is_data_row(rows[i], len(rows[i]), fmt)
                       and i > blocks[0].header), None)
        if orphan is not None:
            warnings.warn(IgnoredRowsWarning(
                f"{path}: line {orphan + 1} is a row of numbers under no header row; it and any like it are not read"
            ), stacklevel=3)
    if not ends_with_break and blocks:
        last = max(i for i, row in enumerate(rows) if any(row)) if any(any(r) for r in rows) else -1
        for b in blocks:
            if b.start <= last < b.end:
                warnings.warn(TruncatedLineWarning(
                    f"{path}: line {last + 1} does not end with a line break, so its last number may have been cut "
                    "(a file copied while being written); that line is not read. End the file with a line break if it is complete."
                ), stacklevel=3)
                b.end = last
    tables = []
    for b in blocks:
        above = [c for c in rows[b.header - 1] if c] if b.header > 0 else []
        for t in _split_steps(_table_of(path, rows, lines, b, encoding, delimiter, fmt)):
            # A TRIOS step is named on the line above its header ("Flow ramp - 1").
            t.name = t.name or (above[0] if len(above) == 1 and not above[0].startswith("[") else "")
            tables.append(t)
    return tables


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
        if _key(column.name) in _SCHEMA_NAMED.get(quantity, ()):  # "sigma", "eta": the schema's own variables
            return parse_unit(_SCHEMA_NAMED[quantity][_key(column.name)])
        table.problems.append(Problem(
            where, f"gives no unit for {quantity}",
            f"a unit in the header such as '[Pa]', or units={{'{quantity}': ...}}; known units: {known_units_text()}",
        ))
        return None
    try:
        unit = parse_unit(text)
    except AmbiguousUnitError as err:
        table.problems.append(Problem(where, f"has {err} (for {quantity})", f"units={{'{quantity}': ...}} with the unit meant"))
        return None
    except UnknownUnitError:
        table.problems.append(Problem(where, f"has unknown unit {text!r} for {quantity}", known_units_text()))
        return None
    if unit.dimension not in QUANTITIES[quantity]:
        what = unit.dimensionality if unit.dimension == "other" else unit.dimension
        table.problems.append(Problem(where, f"has unit {unit.name!r} ({what}) for {quantity}", f"a unit of {' or '.join(QUANTITIES[quantity])}"))
        return None
    if quantity == "shear_rate" and unit.angular and quantity not in units:
        table.problems.append(Problem(
            where, f"has unit {unit.name!r}, an angular or rotational speed, not a shear rate",
            f"a shear rate in 1/s; if the column truly holds shear rates in {unit.name}, declare units={{'shear_rate': {unit.name!r}}}",
        ))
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
        value = _number(cell, self.table.fmt)
        if value is None:
            hint = _number_hint(cell, self.table.fmt)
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
    phi: float | Sequence[float] | None = None,
    phi_columns: Mapping[float, str] | None = None,
    interval: int | Sequence[int] | str | None = None,
    perturbation_name: str | None = None,
    perturbation_units: str | None = None,
    perturbation: float | Sequence[float] | None = None,
    sigma_a_star: float | None = None,
    geometry_factor: float | str | None = None,
    delimiter: str | None = None,
    decimal: str | None = None,
    thousands: str | None = None,
    skip_rows: int | None = None,
    encoding: str | None = None,
    origin: str | None = None,
    invalid: str = "error",
    huge: float = HUGE_VISCOSITY,
) -> xr.Dataset:
    """Read a rheometer table (or some or all tables of a multi-interval export) into a flow-curve set.

    Parameters
    ----------
    path : path-like
        A CSV, TSV or semicolon-separated export.
    columns : mapping of quantity to column name, optional
        Which column holds what, overriding the default name matching. Quantities: ``phi``,
        ``phi_err``, ``stress``, ``viscosity``, ``viscosity_err``, ``shear_rate``,
        ``sigma_a_star``, ``perturbation``, ``n_fc``. Names match the header with or without its
        unit, ignoring case, spaces and punctuation (``"shear stress"`` finds
        ``"Shear Stress [Pa]"``). Columns are always chosen by name, never by unit.
    units : mapping of quantity to unit, optional
        Units overriding those in the header, any pint unit of the right dimension: stress in
        ``Pa``, ``mPa``, ``kPa``, ``MPa`` (megapascal: case matters) or ``1`` (dimensionless,
        giving ``sigma_star``); viscosity in ``Pa s``, ``mPa*s``, ``cP``, ``P`` or ``1``
        (relative, giving ``eta_r``); shear rate in ``1/s`` or ``1/min`` (``rad/s``, ``Hz`` and
        ``rpm`` only when declared here); ``phi`` in ``1`` or ``%``. Values are converted to
        Pa, Pa s and 1/s.
    layout : {"auto", "long", "wide"}
        ``auto`` reads a long table when a ``phi`` column is found or ``phi`` is given, else a
        wide one when column headers carry volume fractions.
    phi : float or sequence of float, optional
        Volume fraction of every row, for a long table without a ``phi`` column; a sequence
        gives one per table read (all tables of the file, or those of ``interval``).
    phi_columns : mapping of float to column name, optional
        For a wide table: the viscosity column of each volume fraction, overriding the fractions
        read from the headers.
    interval : int, sequence of int or "all", optional
        Which tables of an export to read, counted from 1 in file order (a RheoCompass measuring
        interval, a TRIOS step, an rSpace action). Needed when the file holds several tables,
        unless ``phi`` gives one value per table.
    perturbation_name, perturbation_units : str, optional
        A named perturbation (``"osp_rate"``, ``"1/s"``; ``"acoustic_voltage"``, ``"V"``;
        ``"acoustic_intensity"``, ``"W/cm^2"``). Its column is found under
        ``columns["perturbation"]``, the name itself or "perturbation"; its values are stored
        unconverted in ``perturbation`` with the given units (or those of the header, checked
        with pint) and the name in the ``perturbation_name`` attribute.
    perturbation : float or sequence of float, optional
        The perturbation level of a file without such a column (needs ``perturbation_name``): one
        value for the whole file, or a sequence with one value per table read (all tables of the
        file, or those of ``interval``), e.g. the drive voltage of each measuring interval.
    sigma_a_star : float, optional
        One dimensionless active stress for the whole file, when it has no such column.
    geometry_factor : float or str, optional
        Stresses and viscosities are in "rheometer units": the real value is ``geometry_factor``
        times the reported one (a number or an expression such as ``"(50/19)**3"``). Recorded
        in the ``geometry_factor`` attributes of the set and of the variables.
    delimiter : str, optional
        Cell separator, one character; sniffed from the last lines (tab, semicolon or comma) if
        not given.
    decimal : {".", ","}, optional
        Decimal separator; guessed from the cells for semicolon or tab separated files. A file
        whose only evidence is a cell like ``1,000`` (a decimal comma or a thousands separator)
        is refused until ``decimal=`` or ``thousands=`` says which.
    thousands : {",", ".", " ", "'"}, optional
        Thousands separator, dropped between groups of three digits. Without it a number with a
        thousands separator is an error, never read as a smaller number.
    skip_rows : int, optional
        Lines before the header row of the one table to read (counted in the file, blank lines
        included). If not given the tables are found: a header row above rows of numbers (a row
        of units and lines of empty cells may sit between them).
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
        (Pa s) or ``eta_r``, and per-point ``source`` "file:line". The variables keep the units
        the file gave in the attribute ``reported_units``.

    Raises
    ------
    DataFileError
        Listing every problem of the file with its line and column: missing columns (naming the
        columns there are), unknown or ambiguous units, non-numeric, empty or NaN cells, numbers
        that could be read two ways, ``phi`` outside (0, 1), several tables without a choice,
        and with ``invalid="error"`` non-positive or huge viscosities and stresses.
    ValueError
        For options that contradict each other or the file, an unknown encoding, a delimiter
        that is not one character.
    """
    check_invalid_option(invalid, huge)
    if layout not in ("auto", "long", "wide"):
        raise ValueError(f"layout={layout!r}; expected 'auto', 'long' or 'wide'")
    if perturbation is not None and sigma_a_star is not None:
        raise ValueError("give perturbation or sigma_a_star, not both")
    if perturbation is not None and columns and "perturbation" in columns:
        raise ValueError("give a perturbation column or one perturbation= for the file, not both")
    check_encoding(encoding)
    check_delimiter(delimiter)
    factor = None if geometry_factor is None else parse_factor(geometry_factor)
    units = dict(units or {})
    if "perturbation" in units:  # units={"perturbation": "V"} is perturbation_units="V"
        given = units.pop("perturbation")
        if perturbation_units is not None and perturbation_units != given:
            raise ValueError(f"units['perturbation']={given!r} and perturbation_units={perturbation_units!r}; give one")
        perturbation_units = given
    if perturbation_units is not None:
        try:
            parse_unit(perturbation_units)
        except UnknownUnitError as err:
            raise ValueError(f"perturbation_units: {err}") from None
    path = Path(path)
    check_readable(path)
    for quantity in units:
        if quantity not in QUANTITIES:
            raise ValueError(f"units has unknown quantity {quantity!r}; expected some of {', '.join(QUANTITIES)}")
    tables = _read(path, encoding=encoding, delimiter=delimiter, decimal=decimal, thousands=thousands, skip_rows=skip_rows)
    chosen = _choose(path, tables, interval, phi)
    levels = _levels_per_table(path, tables, chosen, perturbation)
    options = dict(columns=columns, units=units, layout=layout, phi_columns=phi_columns,
                   perturbation_name=perturbation_name, perturbation_units=perturbation_units, factor=factor,
                   invalid=invalid, huge=huge)
    parts = [(number, table, _read_one(table, phi=phi_k, perturbation=level, **options))
             for (number, table, phi_k), level in zip(chosen, levels)]
    problems = [p for _, table, _ in parts for p in table.problems]
    if problems:
        raise DataFileError(path, problems)
    data = _merge(path, parts)
    n = len(data["source"])
    if perturbation is not None:
        data["perturbation"] = [level for (_, _, part), level in zip(parts, levels) for _ in part["data"]["source"]]
    if sigma_a_star is not None:
        data["sigma_a_star"] = [float(sigma_a_star)] * n
    first_table, first = parts[0][1], parts[0][2]
    provenance = {
        "importer": "scalingrheo.importers.read_table",
        "file": str(path),
        "encoding": first_table.encoding,
        "delimiter": first_table.delimiter,
        "decimal": first_table.fmt.decimal,
        "thousands": first_table.fmt.thousands,
        "header_line": first_table.header_line,
        "tables": [{"interval": number, "name": table.name, "header_line": table.header_line,
                    "rows": len(part["data"]["source"]), "phi": part["phi"],
                    **({"perturbation": level} if level is not None else {})}
                   for (number, table, part), level in zip(parts, levels)],
        "layout": first["layout"],
        "columns": {q: c.header for q, c in first["found"].items()},
        "units": {q: u.name for q, u in first["unit_of"].items() if u is not None},
        "phi": phi if not isinstance(phi, Sequence) else list(phi),
        "geometry_factor": factor,
        "wide_columns": {f"{p:g}": c.header for p, c in first["wide_columns"]},
        "invalid": invalid,
        "huge": huge,
    }
    attrs = {"geometry_factor": factor} if factor is not None else {}
    return build_flow_curves(
        data,
        origin=origin or _detect_origin(first_table),
        provenance=provenance,
        perturbation_name=perturbation_name if "perturbation" in data else None,
        perturbation_units=first["pert_units"] if "perturbation" in data else None,
        attrs=attrs,
        variable_attrs=_reported_units(data, first["unit_of"], factor),
    )


def _reported_units(data: Mapping[str, list], unit_of: Mapping[str, Unit | None], factor: float | None) -> dict[str, dict]:
    """Per-variable attributes: the unit the file gave, and the declared geometry factor."""
    out: dict[str, dict] = {}
    names = {"stress": ("sigma", "sigma_star"), "viscosity": ("eta", "eta_r"), "viscosity_err": ("eta_err", "eta_r_err"),
             "shear_rate": ("shear_rate",)}
    for quantity, candidates in names.items():
        unit = unit_of.get(quantity)
        for name in candidates:
            if name in data and unit is not None:
                out[name] = {"reported_units": unit.name}
                if factor is not None and quantity != "shear_rate":
                    out[name]["geometry_factor"] = factor
    return out


def _choose(path: Path, tables: list[_Table], interval, phi) -> list[tuple[int, _Table, float | None]]:
    """The tables to read, each with its number (from 1) and its volume fraction (or None)."""
    n = len(tables)
    listing = "; ".join(f"{k}: {t.name + ', ' if t.name else ''}header at line {t.header_line}, {len(t.rows)} rows"
                        for k, t in enumerate(tables, start=1))
    phis = None if phi is None or isinstance(phi, (int, float, np.floating)) else [float(v) for v in phi]
    if interval is None:
        if n == 1:
            numbers = [1]
        elif phis is not None:
            numbers = list(range(1, n + 1))  # one phi per table; a wrong count is named below
        else:
            raise DataFileError(path, [Problem(
                "tables", f"the file holds {n} tables ({listing})",
                "interval=K to read one (counted from 1), interval=[...] for several, or phi=[...] with one "
                "volume fraction per table to read all (command line: --interval K, --phi 0.50,0.52,...)",
            )])
    elif isinstance(interval, str):
        if interval != "all":
            raise ValueError(f"interval={interval!r}; expected a table number from 1 to {n}, a list of them, or 'all'")
        numbers = list(range(1, n + 1))
    else:
        numbers = [interval] if isinstance(interval, (int, np.integer)) else list(interval)
        for k in numbers:
            if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= n:
                raise ValueError(f"interval={interval!r}: {path} holds {n} table(s), numbered from 1 ({listing})")
    if phis is not None and len(phis) != len(numbers):
        raise ValueError(f"phi has {len(phis)} values for {len(numbers)} table(s) of {path} ({listing}); give one per table")
    values = phis if phis is not None else [None if phi is None else float(phi)] * len(numbers)
    return [(k, tables[k - 1], v) for k, v in zip(numbers, values)]


def _levels_per_table(path: Path, tables: list[_Table], chosen, perturbation) -> list[float | None]:
    """The perturbation level of each chosen table: one value for all, one per table, or None."""
    if perturbation is None or isinstance(perturbation, (int, float, np.integer, np.floating)):
        return [None if perturbation is None else float(perturbation)] * len(chosen)
    if isinstance(perturbation, str):
        raise ValueError(f"perturbation={perturbation!r}: expected a number, or a list with one number per table")
    try:
        levels = [float(v) for v in perturbation]
    except (TypeError, ValueError):
        raise ValueError(f"perturbation={perturbation!r}: expected a number, or a list with one number per table") from None
    if len(levels) != len(chosen):
        listing = ", ".join(str(number) for number, _, _ in chosen)
        raise ValueError(f"perturbation has {len(levels)} values for {len(chosen)} table(s) of {path} "
                         f"(tables {listing} of {len(tables)}); give one per table read")
    bad = [v for v in levels if not np.isfinite(v) or v < 0]
    if bad:
        raise ValueError(f"perturbation={list(perturbation)!r}: {bad[0]} is not a finite number >= 0")
    return levels


def _read_one(table: _Table, *, phi, columns, units, layout, phi_columns, perturbation, perturbation_name,
              perturbation_units, factor, invalid, huge) -> dict | None:
    """The points of one table (problems go to ``table.problems``; None if there are any)."""
    path = table.path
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
        else:
            try:
                parse_unit(pert_units)
            except UnknownUnitError as err:
                table.problems.append(Problem(f"line {table.header_line}, column {found['perturbation'].header!r}", f"has a perturbation unit pint cannot read: {err}", "perturbation_units= with a pint unit ('V', 'W/cm^2', '1/s')"))
    if "viscosity" not in found and layout == "long" and unit_of.get("stress") is not None and unit_of["stress"].dimension == "dimensionless":
        table.problems.append(Problem(
            f"line {table.header_line}, column {found['stress'].header!r}",
            "is dimensionless, so no viscosity can be computed from it and the shear rate", "a viscosity column, or a stress in Pa",
        ))
    if factor is not None:
        for quantity in ("stress", "viscosity", "viscosity_err"):
            unit = unit_of.get(quantity)
            if unit is not None and unit.dimension == "dimensionless":
                table.problems.append(Problem(
                    f"line {table.header_line}, column {found[quantity].header!r}" if quantity in found else f"line {table.header_line}",
                    f"is dimensionless ({quantity}), so a geometry factor cannot apply to it", "geometry_factor only for stresses and viscosities in rheometer units",
                ))
        unit_of = {q: (dataclasses.replace(u, factor=u.factor * factor)
                       if u is not None and q in ("stress", "viscosity", "viscosity_err") and u.dimension != "dimensionless" else u)
                   for q, u in unit_of.items()}
        wide_units = [None if u is None else dataclasses.replace(u, factor=u.factor * factor) for u in wide_units]
    if table.problems:
        return None
    if layout == "long":
        data = _long_points(table, found, unit_of, phi, invalid, huge)
    else:
        data = _wide_points(table, found, unit_of, list(zip(wide_columns, wide_units)), invalid, huge)
    if not table.problems and not data["source"]:
        table.problems.append(Problem(f"line {table.header_line}", "the table has no data rows", "at least one row"))
    if table.problems:
        return None
    return {"data": data, "found": found, "unit_of": unit_of, "layout": layout, "pert_units": pert_units,
            "wide_columns": wide_columns, "phi": phi}


def _merge(path: Path, parts) -> dict[str, list]:
    """Join the points of several tables; they must give the same variables."""
    (first_number, _, first), *rest = parts
    data = {k: list(v) for k, v in first["data"].items()}
    for number, table, part in rest:
        if set(part["data"]) != set(data):
            raise DataFileError(path, [Problem(
                f"line {table.header_line}", f"table {number} gives {', '.join(sorted(part['data']))}; table {first_number} gives {', '.join(sorted(data))}",
                "tables with the same quantities (read them separately, or map columns=)",
            )])
        for k, v in part["data"].items():
            data[k].extend(v)
    return data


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
