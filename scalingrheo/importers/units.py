"""Units of imported columns, read with pint: parse what instruments write, convert to the schema's units.

The flow-curve schema stores stresses in Pa (``sigma``) or dimensionless (``sigma_star``),
viscosities in Pa s (``eta``) or relative to the solvent (``eta_r``), and shear rates in 1/s.
A column's unit is given by the user or read from its header (``"Viscosity [mPa·s]"``); this
module turns that text into a :class:`Unit` with pint (any pint unit expression: ``"mPa*s"``,
``"cP"``, ``"kPa"``, ``"dyn/cm^2"``, ``"W/cm^2"``, ``"V"``) and the values into schema units.
A dimensionless unit ``"1"`` marks data that are already reduced (``sigma_star``, ``eta_r``).

Spellings that could mean two things are refused, never guessed: pint is case sensitive, so
``"MPa"`` is megapascal and ``"mPa"`` millipascal, and a spelling that only differs from them by
case (``"mpa"``, ``"MPA"``) is an error; ``"cps"`` (centipoise or counts per second) likewise.
Angular and rotational speeds (``"rad/s"``, ``"Hz"``, ``"rpm"``) have the dimension of a rate
but are not shear rates: they are refused for a shear rate unless the user declares them.

pint is imported on first use, so that importing this module (and the command line) stays fast.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from data_schema.flow_curves import axis_label  # its home is the schema whose attributes it reads

__all__ = [
    "DIMENSIONLESS", "KNOWN_UNITS", "SCHEMA_UNITS", "AmbiguousUnitError", "Unit", "UnknownUnitError",
    "axis_label", "convert", "is_angular_speed", "known_units_text", "parse_factor", "parse_unit",
    "to_schema_units", "unit_from_header",
]


@dataclass(frozen=True)
class Unit:
    """A unit and what it measures.

    Attributes
    ----------
    name : str
        The unit as written by the user or the instrument, cleaned ("mPa s", "1/s").
    dimension : {"stress", "viscosity", "rate", "dimensionless", "other"}
        What it measures; "other" for the units of a perturbation (V, W/cm^2, ...).
    factor : float
        Value in the schema unit of that dimension (Pa, Pa s, 1/s, 1) of one of this unit;
        1 for "other" (stored as given).
    angular : bool
        True for an angular or rotational speed (rad/s, Hz, rpm), which is not a shear rate.
    dimensionality : str
        pint's dimensionality ("[length]"), for messages.
    """

    name: str
    dimension: str
    factor: float
    angular: bool = False
    dimensionality: str = ""


DIMENSIONLESS = Unit("1", "dimensionless", 1.0)

# The schema unit of each dimension: converting there multiplies by Unit.factor.
SCHEMA_UNITS: dict[str, str] = {"stress": "Pa", "viscosity": "Pa s", "rate": "1/s", "dimensionless": "1"}

# pint expressions of the schema units.
_PINT_SCHEMA = {"stress": "Pa", "viscosity": "Pa*s", "rate": "1/s", "dimensionless": "dimensionless"}

# Units that instruments write, for messages and for tests (any other pint unit works too).
_EXAMPLES = ("Pa", "mPa", "kPa", "dyn/cm^2", "Pa s", "mPa s", "cP", "P", "1/s", "1/min", "1", "%")

# Spellings refused because they can mean two things.
_AMBIGUOUS = {
    "cps": "'cps' can be centipoise or counts per second; write 'cP' (or 'counts/s')",
}

# Rheometer spellings pint does not read as meant: "Pas" is pascal-second on every instrument
# (pint would read the plural of pascal), "mPas" millipascal-second.
_INSTRUMENT_SPELLINGS = {"Pas": "Pa*s", "mPas": "mPa*s", "kPas": "kPa*s", "1": "dimensionless", "-": "dimensionless",
                         "rel": "dimensionless", "relative": "dimensionless", "none": "dimensionless",
                         "vol%": "percent", "vol %": "percent", "%": "percent"}

# pint unit names of angular or rotational speeds.
_ANGULAR_NAMES = ("radian", "degree", "revolution", "turn", "cycle", "hertz", "revolutions_per_minute",
                  "revolutions_per_second", "counts_per_second")


class UnknownUnitError(ValueError):
    """A unit text that cannot be interpreted. The message says why and gives examples."""


class AmbiguousUnitError(UnknownUnitError):
    """A unit text that can mean two different units (``"mpa"``: milli- or megapascal)."""


@functools.lru_cache(maxsize=1)
def _registry():
    import pint  # a kept unit library; imported here so that the command line answers --help fast

    return pint.UnitRegistry()


def known_units_text() -> str:
    """Examples of accepted units, for error messages."""
    return ("any pint unit of the right dimension, e.g. " + ", ".join(_EXAMPLES)
            + " (case matters: 'mPa' is millipascal, 'MPa' megapascal)")


def _normalise(text: str) -> str:
    # Instruments write "Pa·s", "Pa⋅s", "mPa•s", "s⁻¹", "s-¹", "1/s", "cm2" and pad with brackets.
    t = str(text).strip()
    while len(t) >= 2 and t[0] in "[({" and t[-1] in "])}":
        t = t[1:-1].strip()
    for dot in ("\u00b7", "\u22c5", "\u2022", "\u2219"):
        t = t.replace(dot, "*")
    t = t.replace("\u2212", "-").replace("\u207b", "-")
    t = t.translate(str.maketrans("\u00b9\u00b2\u00b3", "123"))
    t = re.sub(r"\s*\*\s*", "*", t)
    t = re.sub(r"(?<=[A-Za-z])\.(?=[A-Za-z])", "*", t)  # "Pa.s"
    t = re.sub(r"(?<=[A-Za-z])-(?=[A-Za-z])", "*", t)  # "Pa-s"
    t = re.sub(r"(?<=[A-Za-z])\^?(-?\d+)\b", r"^\1", t)  # "s-1", "cm2", "s^-1"
    t = re.sub(r"\s+", " ", t)
    return _INSTRUMENT_SPELLINGS.get(t, t)


def _ambiguity(text: str, clean: str) -> str | None:
    low = clean.lower()
    if low in _AMBIGUOUS:
        return _AMBIGUOUS[low]
    # m/M prefixes of pascal: only the exact cases "mPa" and "MPa" are read.
    m = re.match(r"^([mM])pa(.*)$", low)
    if m and not clean.startswith(("mPa", "MPa")):
        return f"{text!r} can be millipascal ('mPa') or megapascal ('MPa'); write it with that case"
    return None


def _dimension(dimensionality) -> str:
    dims = dict(dimensionality)
    if not dims:
        return "dimensionless"
    if dims == {"[mass]": 1, "[length]": -1, "[time]": -2}:
        return "stress"
    if dims == {"[mass]": 1, "[length]": -1, "[time]": -1}:
        return "viscosity"
    if dims == {"[time]": -1}:
        return "rate"
    return "other"


@functools.lru_cache(maxsize=512)
def parse_unit(text: str) -> Unit:
    """Interpret a unit text with pint.

    Parameters
    ----------
    text : str
        "Pa", "mPa s", "mPa·s", "Pa.s", "mPas", "cP", "kPa", "1/s", "s⁻¹", "1" (dimensionless),
        "V", "W/cm^2", ... Brackets around it are dropped. Case matters ("MPa" is megapascal).

    Returns
    -------
    Unit

    Raises
    ------
    AmbiguousUnitError
        If the text can mean two units ("mpa", "MPA", "cps").
    UnknownUnitError
        If pint does not know it.
    """
    clean = _normalise(text)
    if not clean:
        raise UnknownUnitError(f"empty unit {text!r}; {known_units_text()}")
    why = _ambiguity(str(text), clean)
    if why:
        raise AmbiguousUnitError(f"ambiguous unit {text!r}: {why}")
    ureg = _registry()
    try:
        unit = ureg.Unit(clean)
    except Exception:  # pint raises several kinds (undefined unit, syntax, ...)
        raise UnknownUnitError(f"unknown unit {text!r}; {known_units_text()}") from None
    dimension = _dimension(unit.dimensionality)
    angular = any(name in _ANGULAR_NAMES for name in dict(unit._units))
    if dimension == "other":
        factor = 1.0
    else:
        factor = float(ureg.Quantity(1.0, unit).to(_PINT_SCHEMA[dimension]).magnitude)
    name = clean.replace("*", " ")
    if name not in _EXAMPLES and not angular:
        name = _example_names().get((dimension, factor), name)
    return Unit(name, dimension, factor, angular, str(unit.dimensionality))


@functools.lru_cache(maxsize=1)
def _example_names() -> dict[tuple[str, float], str]:
    # Units equal to an example are named like it ("s^-1" is "1/s", "mPas" is "mPa s").
    ureg = _registry()
    out = {}
    for text in _EXAMPLES:
        unit = ureg.Unit(_normalise(text))
        dimension = _dimension(unit.dimensionality)
        out.setdefault((dimension, float(ureg.Quantity(1.0, unit).to(_PINT_SCHEMA[dimension]).magnitude)), text)
    return out


def is_angular_speed(unit: Unit) -> bool:
    """True for rad/s, Hz, rpm and the like: a rate in dimension, not a shear rate."""
    return unit.angular


# A table of the examples, kept for callers that list units.
class _KnownUnits(Mapping):
    def __getitem__(self, key):
        if key not in _EXAMPLES:
            raise KeyError(key)
        return parse_unit(key)

    def __iter__(self):
        return iter(_EXAMPLES)

    def __len__(self):
        return len(_EXAMPLES)


KNOWN_UNITS: Mapping[str, Unit] = _KnownUnits()


def parse_factor(value, what: str = "geometry_factor") -> float:
    """A positive, finite scale factor from a number or an expression ("(50/19)**3", "(50/19)^3").

    Raises
    ------
    ValueError
        If the value is not a positive finite dimensionless number.
    """
    if isinstance(value, (int, float, np.floating)) and not isinstance(value, bool):
        number = float(value)
    else:
        text = str(value).strip().replace("^", "**")
        if not re.fullmatch(r"[0-9eE+\-*/().\s]+", text):
            raise ValueError(f"{what}={value!r} is not a number or an arithmetic expression like '(50/19)**3'")
        try:
            quantity = _registry().Quantity(text)
            number = float(quantity.to("dimensionless").magnitude)
        except Exception:
            raise ValueError(f"{what}={value!r} is not a number or an arithmetic expression like '(50/19)**3'") from None
    if not (math.isfinite(number) and number > 0):
        raise ValueError(f"{what}={value!r}: expected a positive, finite number")
    return number


_HEADER_UNIT = re.compile(r"[\[(]([^\[\]()]*)[\])]\s*$")


def unit_from_header(header: str) -> tuple[str, str | None]:
    """Split a column header into its name and the unit text in trailing brackets.

    ``"Shear Stress [Pa]"`` gives ``("Shear Stress", "Pa")``; ``"Viscosity (mPa·s)"`` gives
    ``("Viscosity", "mPa·s")``; a header without brackets gives ``(header, None)``.
    """
    match = _HEADER_UNIT.search(header)
    if not match:
        return header.strip(), None
    return header[: match.start()].strip(), match.group(1).strip()


def convert(values, from_unit: str | Unit, to_unit: str | Unit) -> np.ndarray:
    """Convert values between two units of the same dimension.

    Parameters
    ----------
    values : array-like
        Values in ``from_unit``.
    from_unit, to_unit : str or Unit
        Units of the same dimension ("mPa s" and "Pa s", "cP" and "mPa s").

    Returns
    -------
    numpy.ndarray
        Values in ``to_unit``.

    Raises
    ------
    UnknownUnitError
        For an unknown or ambiguous unit.
    ValueError
        For units of different dimensions, or of a perturbation (not converted).
    """
    a = from_unit if isinstance(from_unit, Unit) else parse_unit(from_unit)
    b = to_unit if isinstance(to_unit, Unit) else parse_unit(to_unit)
    if a.dimension != b.dimension or a.dimension == "other":
        raise ValueError(f"cannot convert {a.name} ({a.dimension}) to {b.name} ({b.dimension})")
    return np.asarray(values, dtype=np.float64) * (a.factor / b.factor)


def to_schema_units(values, unit: str | Unit) -> tuple[np.ndarray, Unit]:
    """Convert values to the schema unit of their dimension (Pa, Pa s, 1/s or 1).

    Returns the converted values and the schema unit.
    """
    u = unit if isinstance(unit, Unit) else parse_unit(unit)
    if u.dimension == "other":
        raise ValueError(f"{u.name} is not a stress, viscosity, rate or dimensionless unit")
    target = Unit(SCHEMA_UNITS[u.dimension], u.dimension, 1.0)
    return convert(values, u, target), target
