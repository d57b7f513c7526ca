"""Units of imported columns: parse the spellings instruments use, convert to the schema's units.

The flow-curve schema stores stresses in Pa (``sigma``) or dimensionless (``sigma_star``),
viscosities in Pa s (``eta``) or relative to the solvent (``eta_r``), and shear rates in 1/s.
A column's unit is given by the user or read from its header (``"Viscosity [mPa·s]"``); this
module turns that text into a :class:`Unit` and the values into schema units. A dimensionless
unit ``"1"`` marks data that are already reduced (``sigma_star``, ``eta_r``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

__all__ = [
    "DIMENSIONLESS", "KNOWN_UNITS", "SCHEMA_UNITS", "Unit", "UnknownUnitError",
    "convert", "known_units_text", "parse_unit", "to_schema_units", "unit_from_header",
]


@dataclass(frozen=True)
class Unit:
    """A unit of one physical dimension.

    Attributes
    ----------
    name : str
        Canonical spelling ("mPa s").
    dimension : {"stress", "viscosity", "rate", "dimensionless"}
        What it measures.
    factor : float
        Value in the schema unit of that dimension (Pa, Pa s, 1/s) of one of this unit.
    """

    name: str
    dimension: str
    factor: float


DIMENSIONLESS = Unit("1", "dimensionless", 1.0)

# The schema unit of each dimension: converting there multiplies by Unit.factor.
SCHEMA_UNITS: dict[str, str] = {"stress": "Pa", "viscosity": "Pa s", "rate": "1/s", "dimensionless": "1"}

_CANONICAL = (
    Unit("Pa", "stress", 1.0),
    Unit("mPa", "stress", 1e-3),
    Unit("kPa", "stress", 1e3),
    Unit("dyn/cm2", "stress", 0.1),
    Unit("Pa s", "viscosity", 1.0),
    Unit("mPa s", "viscosity", 1e-3),
    Unit("cP", "viscosity", 1e-3),
    Unit("P", "viscosity", 0.1),
    Unit("1/s", "rate", 1.0),
    Unit("1/min", "rate", 1.0 / 60.0),
    DIMENSIONLESS,
    Unit("%", "dimensionless", 0.01),
)

# Other spellings, after normalisation by _normalise (lower case, separators unified).
_ALIASES = {
    "pa": "Pa", "pascal": "Pa",
    "mpa": "mPa",  # milli, never mega: no rheometer reports stresses in MPa
    "kpa": "kPa",
    "dyn/cm2": "dyn/cm2", "dyn/cm^2": "dyn/cm2", "dyne/cm2": "dyn/cm2", "dyne/cm^2": "dyn/cm2",
    "pa s": "Pa s", "pas": "Pa s", "pa*s": "Pa s", "pa.s": "Pa s", "pa-s": "Pa s",
    "mpa s": "mPa s", "mpas": "mPa s", "mpa*s": "mPa s", "mpa.s": "mPa s", "mpa-s": "mPa s",
    "cp": "cP", "centipoise": "cP", "p": "P", "poise": "P",
    "1/s": "1/s", "s^-1": "1/s", "s-1": "1/s", "/s": "1/s", "hz": "1/s", "1/sec": "1/s",
    "1/min": "1/min", "min^-1": "1/min", "min-1": "1/min", "rpm": None,  # rpm is not a shear rate
    "1": "1", "-": "1", "": None, "none": "1", "dimensionless": "1", "rel": "1", "relative": "1", "%": "%",
    "vol%": "%", "vol %": "%",
}

KNOWN_UNITS: dict[str, Unit] = {u.name: u for u in _CANONICAL}


class UnknownUnitError(ValueError):
    """A unit text that this module cannot interpret. The message lists the known units."""


def known_units_text() -> str:
    """The known units, grouped by dimension, for error messages."""
    groups: dict[str, list[str]] = {}
    for unit in _CANONICAL:
        groups.setdefault(unit.dimension, []).append(unit.name)
    return "; ".join(f"{dim}: {', '.join(names)}" for dim, names in groups.items())


def _normalise(text: str) -> str:
    # Instruments write "Pa·s", "Pa⋅s", "mPa•s", "s⁻¹", "1/s" and pad with spaces or brackets.
    t = text.strip().strip("[](){}").strip()
    t = t.replace("\u00b7", " ").replace("\u22c5", " ").replace("\u2022", " ").replace("\u2219", " ")
    t = t.replace("\u207b\u00b9", "^-1").replace("\u00b2", "2").replace("\u2212", "-")
    t = re.sub(r"\s+", " ", t).lower()
    return t


def parse_unit(text: str) -> Unit:
    """Interpret a unit text.

    Parameters
    ----------
    text : str
        "Pa", "mPa s", "mPa·s", "Pa.s", "cP", "1/s", "s⁻¹", "1" (dimensionless), ...
        Case is ignored except that "mPa" always means millipascal.

    Returns
    -------
    Unit

    Raises
    ------
    UnknownUnitError
        If the text is not a known unit; the message lists the known ones.
    """
    key = _normalise(str(text))
    canonical = _ALIASES.get(key)
    if canonical is None:
        raise UnknownUnitError(f"unknown unit {text!r}; known units are {known_units_text()}")
    return KNOWN_UNITS[canonical]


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
        For an unknown unit.
    ValueError
        For units of different dimensions.
    """
    a = from_unit if isinstance(from_unit, Unit) else parse_unit(from_unit)
    b = to_unit if isinstance(to_unit, Unit) else parse_unit(to_unit)
    if a.dimension != b.dimension:
        raise ValueError(f"cannot convert {a.name} ({a.dimension}) to {b.name} ({b.dimension})")
    return np.asarray(values, dtype=np.float64) * (a.factor / b.factor)


def to_schema_units(values, unit: str | Unit) -> tuple[np.ndarray, Unit]:
    """Convert values to the schema unit of their dimension (Pa, Pa s, 1/s or 1).

    Returns the converted values and the schema unit.
    """
    u = unit if isinstance(unit, Unit) else parse_unit(unit)
    target = KNOWN_UNITS[SCHEMA_UNITS[u.dimension]]
    return convert(values, u, target), target
