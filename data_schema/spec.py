"""Declarative dataset definitions: one place that builds, validates and documents a dataset.

A :class:`DatasetSchema` lists :class:`Variable` and :class:`Attribute` specifications with their
dims, dtype, CF ``units`` and ``long_name``. ``schema.build(...)`` makes an :class:`xarray.Dataset`
that carries those attributes, ``schema.validate(ds)`` collects *every* problem and raises one
:class:`~data_schema.errors.SchemaError`, and ``schema.describe()`` writes the reference table used
in the user guide.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import xarray as xr

from data_schema.errors import Problem, SchemaError

SCHEMA_VERSION = "1"

_KINDS = {
    "float64": "f",
    "int64": "iu",
    "bool": "b",
    "str": "OUS",
}


@dataclass(frozen=True)
class Variable:
    """Specification of one data variable or coordinate.

    Parameters
    ----------
    name : str
        Variable name, the same in code, files, CLI and docs.
    dims : tuple of str
        Dimension names, in order.
    dtype : {"float64", "int64", "bool", "str"}
        Stored type. Integer data are accepted for float variables.
    units : str or None
        CF/UDUNITS units string ("1" for dimensionless, "Pa", "Pa s"). ``None`` for flags and
        labels, and for variables whose units the data set declares itself (``units_free``).
    long_name : str
        CF long name.
    required : bool
        Whether the variable must be present.
    valid_min, valid_max : float, optional
        Allowed range (inclusive unless ``min_exclusive``/``max_exclusive``).
    allow_nan : bool
        Whether NaN is allowed (for optional per-point quantities such as a missing error bar).
    allow_inf : bool
        Whether infinities are allowed (``sigma_star = inf`` for a run without repulsion, open
        fit bounds). The range check still applies, so ``valid_min=0`` rejects ``-inf``.
    mask : str, optional
        Name of a boolean variable; range checks apply only where it is True. Used to keep
        meaningless-but-real values (jammed runs) in a data set without failing validation.
    units_free : bool
        The dataset gives this variable's units itself (a named perturbation); any non-empty
        ``units`` attribute is accepted.
    coord : bool
        Store as a coordinate rather than a data variable.
    description : str
        Longer text for the documentation.
    """

    name: str
    dims: tuple[str, ...]
    dtype: str
    units: str | None
    long_name: str
    required: bool = True
    valid_min: float | None = None
    valid_max: float | None = None
    min_exclusive: bool = False
    max_exclusive: bool = False
    allow_nan: bool = False
    allow_inf: bool = False
    mask: str | None = None
    units_free: bool = False
    coord: bool = False
    description: str = ""

    def cf_attrs(self) -> dict[str, str]:
        attrs = {"long_name": self.long_name}
        if self.units is not None:
            attrs["units"] = self.units
        return attrs

    def range_text(self) -> str:
        lo = "" if self.valid_min is None else f"{self.valid_min:g} {'<' if self.min_exclusive else '<='} "
        hi = "" if self.valid_max is None else f" {'<' if self.max_exclusive else '<='} {self.valid_max:g}"
        return f"{lo}{self.name}{hi}" if (lo or hi) else ""


@dataclass(frozen=True)
class Attribute:
    """Specification of one global attribute of a dataset.

    Parameters
    ----------
    name : str
        Attribute name.
    kind : {"float", "int", "str", "bool"}
        Stored type. Booleans are stored as int 0/1 (netCDF has no bool attribute).
    required : bool
        Whether it must be present.
    units : str, optional
        Units of the value, for the documentation.
    valid_min, valid_max : float, optional
        Allowed range (inclusive).
    description : str
        What the attribute means.
    """

    name: str
    kind: str
    required: bool = True
    units: str | None = None
    valid_min: float | None = None
    valid_max: float | None = None
    description: str = ""


Check = Callable[[xr.Dataset], list[Problem]]


@dataclass(frozen=True)
class DatasetSchema:
    """A dataset definition.

    Parameters
    ----------
    name : str
        Schema name, stored as the ``schema`` attribute of every dataset it builds.
    description : str
        One paragraph for the documentation.
    variables : tuple of Variable
        Data variables and coordinates.
    attributes : tuple of Attribute
        Global attributes.
    exactly_one_of : tuple of tuple of str
        Groups of variables of which exactly one must be present (``sigma_star`` or ``sigma``).
    at_most_one_of : tuple of tuple of str
        Groups of which at most one may be present.
    requires : mapping of str to str
        ``{"eta_r_err": "eta_r"}``: the key may only be present with the value.
    checks : tuple of callables
        Extra checks ``ds -> list[Problem]`` for rules that span variables.
    """

    name: str
    description: str
    variables: tuple[Variable, ...]
    attributes: tuple[Attribute, ...] = ()
    exactly_one_of: tuple[tuple[str, ...], ...] = ()
    at_most_one_of: tuple[tuple[str, ...], ...] = ()
    requires: Mapping[str, str] = field(default_factory=dict)
    checks: tuple[Check, ...] = ()

    # -- lookup -----------------------------------------------------------------------------
    @property
    def variable_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.variables)

    def variable(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(f"the {self.name} schema has no variable {name!r}; it has {', '.join(self.variable_names)}")

    def _optional_in_group(self, name: str) -> bool:
        return any(name in g for g in self.exactly_one_of)

    # -- building ---------------------------------------------------------------------------
    def build(
        self,
        data: Mapping[str, Any],
        attrs: Mapping[str, Any] | None = None,
        *,
        variable_attrs: Mapping[str, Mapping[str, Any]] | None = None,
        validate: bool = True,
    ) -> xr.Dataset:
        """Build a dataset from arrays and attributes, with CF attributes filled in.

        Parameters
        ----------
        data : mapping of str to array-like
            Values for the variables, by name. Unknown names raise a SchemaError.
        attrs : mapping, optional
            Global attributes. ``schema`` and ``schema_version`` are added.
        variable_attrs : mapping, optional
            Extra attributes per variable (``{"perturbation": {"units": "V"}}``).
        validate : bool
            Validate the result (default True).

        Returns
        -------
        xarray.Dataset
        """
        problems: list[Problem] = []
        known = set(self.variable_names)
        for name in data:
            if name not in known:
                problems.append(Problem(name, "is not a variable of this schema", ", ".join(sorted(known))))
        coords: dict[str, xr.Variable] = {}
        data_vars: dict[str, xr.Variable] = {}
        for spec in self.variables:
            if spec.name not in data or data[spec.name] is None:
                continue
            values = np.asarray(data[spec.name])
            if spec.dtype == "str":
                values = values.astype(str).astype(object)
            elif spec.dtype == "float64" and values.dtype.kind in "iub":
                values = values.astype(np.float64)
            if values.ndim != len(spec.dims):
                problems.append(
                    Problem(spec.name, f"has {values.ndim} dimension(s), shape {values.shape}", f"dims {spec.dims}")
                )
                continue
            var_attrs = spec.cf_attrs()
            if variable_attrs and spec.name in variable_attrs:
                var_attrs.update(variable_attrs[spec.name])
            target = coords if spec.coord else data_vars
            target[spec.name] = xr.Variable(spec.dims, values, attrs=var_attrs)
        if problems:
            raise SchemaError(self.name, problems)
        try:
            ds = xr.Dataset(data_vars=data_vars, coords=coords)
        except ValueError as err:  # conflicting dimension lengths
            raise SchemaError(self.name, [Problem("dimensions", str(err), "consistent lengths")]) from None
        all_attrs = {"schema": self.name, "schema_version": SCHEMA_VERSION}
        for key, value in (attrs or {}).items():
            if isinstance(value, (bool, np.bool_)):
                value = int(value)
            all_attrs[key] = value
        ds.attrs.update(all_attrs)
        if validate:
            self.validate(ds)
        return ds

    # -- validation -------------------------------------------------------------------------
    def check(self, ds: xr.Dataset) -> list[Problem]:
        """Return every problem of ``ds`` against this schema (empty if it is valid)."""
        problems: list[Problem] = []
        if ds.attrs.get("schema") not in (None, self.name):
            problems.append(Problem("attribute 'schema'", f"is {ds.attrs.get('schema')!r}", repr(self.name)))
        present = set(ds.variables)
        for group in self.exactly_one_of:
            have = [n for n in group if n in present]
            if len(have) != 1:
                problems.append(
                    Problem(" / ".join(group), f"{len(have)} of these are present ({', '.join(have) or 'none'})", "exactly one")
                )
        for group in self.at_most_one_of:
            have = [n for n in group if n in present]
            if len(have) > 1:
                problems.append(Problem(" / ".join(group), f"{len(have)} are present", "at most one"))
        for name, needed in self.requires.items():
            if name in present and needed not in present:
                problems.append(Problem(name, f"is present without {needed}", f"{needed} alongside"))
        for spec in self.variables:
            if spec.name not in present:
                if spec.required and not self._optional_in_group(spec.name):
                    problems.append(Problem(spec.name, "is missing", f"dims {spec.dims}, units {spec.units!r}"))
                continue
            problems.extend(self._check_variable(ds, spec))
        for attr in self.attributes:
            problems.extend(_check_attribute(ds, attr))
        if not problems:
            for check in self.checks:
                problems.extend(check(ds))
        return problems

    def validate(self, ds: xr.Dataset) -> xr.Dataset:
        """Raise :class:`SchemaError` listing every problem; return ``ds`` if there is none."""
        problems = self.check(ds)
        if problems:
            raise SchemaError(self.name, problems)
        return ds

    def _check_variable(self, ds: xr.Dataset, spec: Variable) -> list[Problem]:
        var = ds[spec.name]
        out: list[Problem] = []
        if tuple(var.dims) != spec.dims:
            out.append(Problem(spec.name, f"has dims {tuple(var.dims)}", f"{spec.dims}"))
        kind = var.dtype.kind
        ok_kinds = _KINDS[spec.dtype] + ("iu" if spec.dtype == "float64" else "")
        if kind not in ok_kinds:
            out.append(Problem(spec.name, f"has dtype {var.dtype}", spec.dtype))
            return out
        units = var.attrs.get("units")
        if spec.units_free:
            if not units:
                out.append(Problem(spec.name, "has no 'units' attribute", "the unit of this quantity, e.g. '1/s' or 'V'"))
        elif spec.units is not None and units != spec.units:
            out.append(Problem(spec.name, f"has units {units!r}", repr(spec.units)))
        if spec.dtype != "float64" or var.size == 0:
            return out
        values = np.asarray(var.values, dtype=np.float64)
        if spec.mask is not None and spec.mask in ds:
            keep = np.asarray(ds[spec.mask].values, dtype=bool)
            if keep.shape == values.shape:
                values = values[keep]
        bad_nan = np.isnan(values)
        if bad_nan.any() and not spec.allow_nan:
            first = int(np.flatnonzero(bad_nan)[0])
            out.append(Problem(spec.name, f"has {int(bad_nan.sum())} NaN value(s), the first at index {first}", "numbers"))
        values = values[~bad_nan]
        if not spec.allow_inf and np.isinf(values).any():
            first = int(np.flatnonzero(np.isinf(values))[0])
            out.append(Problem(spec.name, f"has {int(np.isinf(values).sum())} infinite value(s), the first at index {first}", "finite numbers"))
        if spec.valid_min is not None:
            low = values <= spec.valid_min if spec.min_exclusive else values < spec.valid_min
            if low.any():
                out.append(Problem(spec.name, f"has {int(low.sum())} value(s) out of range, the smallest {values[low].min():g}", spec.range_text()))
        if spec.valid_max is not None:
            high = values >= spec.valid_max if spec.max_exclusive else values > spec.valid_max
            if high.any():
                out.append(Problem(spec.name, f"has {int(high.sum())} value(s) out of range, the largest {values[high].max():g}", spec.range_text()))
        return out

    # -- documentation ----------------------------------------------------------------------
    def describe(self) -> str:
        """A Markdown reference of this schema (used in docs/user_guide.md)."""
        lines = [f"### `{self.name}`", "", self.description, "", "| variable | dims | dtype | units | long_name | required | valid |", "|---|---|---|---|---|---|---|"]
        for v in self.variables:
            req = "yes" if v.required and not self._optional_in_group(v.name) else "no"
            units = "(declared)" if v.units_free else (v.units or "")
            lines.append(f"| `{v.name}` | {', '.join(v.dims)} | {v.dtype} | {units} | {v.long_name} | {req} | {v.range_text()} |")
        for group in self.exactly_one_of:
            lines.append(f"\nExactly one of {', '.join(f'`{g}`' for g in group)}.")
        for group in self.at_most_one_of:
            lines.append(f"\nAt most one of {', '.join(f'`{g}`' for g in group)}.")
        if self.attributes:
            lines += ["", "| attribute | type | units | required | meaning |", "|---|---|---|---|---|"]
            for a in self.attributes:
                lines.append(f"| `{a.name}` | {a.kind} | {a.units or ''} | {'yes' if a.required else 'no'} | {a.description} |")
        return "\n".join(lines) + "\n"


def _check_attribute(ds: xr.Dataset, attr: Attribute) -> list[Problem]:
    where = f"attribute {attr.name!r}"
    if attr.name not in ds.attrs:
        return [Problem(where, "is missing", attr.description or attr.kind)] if attr.required else []
    value = ds.attrs[attr.name]
    if attr.kind == "str":
        return [] if isinstance(value, str) else [Problem(where, f"is {type(value).__name__} {value!r}", "a string")]
    try:
        number = float(np.asarray(value).item())
    except (TypeError, ValueError):
        return [Problem(where, f"is {value!r}", f"a {attr.kind}")]
    if attr.kind in ("int", "bool") and number != int(number):
        return [Problem(where, f"is {value!r}", f"an integer")]
    if np.isnan(number):
        return [Problem(where, "is NaN", f"a {attr.kind}")]
    if attr.valid_min is not None and number < attr.valid_min:
        return [Problem(where, f"is {number:g}", f">= {attr.valid_min:g}")]
    if attr.valid_max is not None and number > attr.valid_max:
        return [Problem(where, f"is {number:g}", f"<= {attr.valid_max:g}")]
    return []
