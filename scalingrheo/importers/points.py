"""Assemble imported points into a validated flow-curve set: flags, provenance, concatenation.

Every importer collects per-point values in plain lists, decides for each point whether it is
meaningful (with :mod:`scalingrheo.flags`, which the collection of simulator runs uses too), and
hands the lists to :func:`build_flow_curves`. Points that are present in real data but mean nothing
(a jammed simulation with a negative or 1e15 viscosity) stay in the set with ``valid = False`` and
a ``flag``; a :class:`FlaggedPointsWarning` says how many and why.
"""

from __future__ import annotations

import json
import warnings
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from data_schema.errors import DataFileError
from data_schema.flow_curves import FLOW_CURVES, MAX_VALID_VISCOSITY
from scalingrheo.flags import HUGE_VISCOSITY

__all__ = [
    "INVALID_CHOICES", "DataFilesError", "FlaggedPointsWarning", "TruncatedLineWarning", "build_flow_curves",
    "check_invalid_option", "check_readable",
    "concat_flow_curves", "per_file", "read_each", "warn_flagged",
]

INVALID_CHOICES = ("error", "flag")


class DataFilesError(ValueError):
    """Several files of one import are malformed; holds each file's :class:`DataFileError`.

    Parameters
    ----------
    errors : list of DataFileError
        One per bad file, each listing that file's problems.
    """

    def __init__(self, errors: list[DataFileError]):
        self.errors = list(errors)
        super().__init__(f"{len(self.errors)} files cannot be imported:\n" + "\n".join(str(e) for e in self.errors))


def check_readable(path: Path) -> Path:
    """Return ``path`` if it is a file this process can read; else raise FileNotFoundError (exit 2 on the command line)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    if not path.is_file():
        raise FileNotFoundError(f"{path} is a directory or a special file, not a data file")
    try:
        with open(path, "rb"):
            pass
    except OSError as err:
        raise FileNotFoundError(f"{path} cannot be read: {err.strerror or err}") from None
    return path


def read_each(paths: Sequence[Path], read_one: Callable[[Path], Any]) -> list[Any]:
    """Call ``read_one`` on every file, collecting the files' errors before raising them together.

    Raises
    ------
    DataFileError
        If one file is bad.
    DataFilesError
        If several are.
    """
    results, errors = [], []
    for path in paths:
        try:
            results.append(read_one(path))
        except DataFileError as err:
            errors.append(err)
    if len(errors) == 1:
        raise errors[0]
    if errors:
        raise DataFilesError(errors)
    return results


class TruncatedLineWarning(UserWarning):
    """The last line of a file has no line break: it may have been cut inside a number, and is not read."""


class FlaggedPointsWarning(UserWarning):
    """Some imported points were kept with ``valid = False``; the message counts them by reason."""


def check_invalid_option(invalid: str, huge: float = HUGE_VISCOSITY) -> str:
    """Return ``invalid`` if it is "error" or "flag" and ``huge`` a threshold the schema allows, else raise ValueError.

    ``huge`` may not exceed the flow-curve schema's largest valid viscosity
    (:data:`data_schema.flow_curves.MAX_VALID_VISCOSITY`): a point above it could never be kept as valid.
    """
    if invalid not in INVALID_CHOICES:
        raise ValueError(f"invalid={invalid!r}; expected one of {INVALID_CHOICES}")
    if not 0 < huge <= MAX_VALID_VISCOSITY:
        raise ValueError(f"huge={huge:g}: expected a viscosity threshold in (0, {MAX_VALID_VISCOSITY:g}] (above "
                         f"{MAX_VALID_VISCOSITY:g} no point is a valid flow-curve point)")
    return invalid


def _reason(flag: str) -> str:
    # "eta_r <= 0 (-3.2)" and "eta_r <= 0 (-1)" are the same reason.
    return flag.split(" (")[0]


def build_flow_curves(
    data: Mapping[str, Sequence[Any]],
    *,
    origin: str,
    provenance: Mapping[str, Any],
    perturbation_name: str | None = None,
    perturbation_units: str | None = None,
    attrs: Mapping[str, Any] | None = None,
    variable_attrs: Mapping[str, Mapping[str, Any]] | None = None,
    stacklevel: int = 3,
) -> xr.Dataset:
    """Build and validate a flow-curve set from per-point lists; warn about flagged points.

    Parameters
    ----------
    data : mapping of str to sequence
        Per-point values by schema variable name; must include ``valid``, ``flag``, ``source``.
    origin : str
        Instrument or simulator that made the data.
    provenance : mapping
        Import options, stored as JSON in the ``provenance`` attribute.
    perturbation_name, perturbation_units : str, optional
        For a named ``perturbation`` variable: what it measures and its units.
    attrs : mapping, optional
        More global attributes (``geometry_factor``).
    variable_attrs : mapping, optional
        More attributes per variable (``reported_units``).
    stacklevel : int
        Passed to :func:`warnings.warn` so the warning points at the caller's code.

    Returns
    -------
    xarray.Dataset
        A valid ``flow_curves`` dataset.
    """
    extra_attrs = dict(attrs or {})
    attrs = {
        **extra_attrs,
        "origin": origin,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "provenance": json.dumps(provenance, default=str, sort_keys=True),
    }
    variable_attrs = {k: dict(v) for k, v in (variable_attrs or {}).items()}
    if "perturbation" in data:
        attrs["perturbation_name"] = perturbation_name
        variable_attrs.setdefault("perturbation", {})["units"] = perturbation_units
    ds = FLOW_CURVES.build(dict(data), attrs, variable_attrs=variable_attrs)
    warn_flagged(ds, stacklevel=stacklevel + 1)
    return ds


def warn_flagged(ds: xr.Dataset, *, stacklevel: int = 2) -> None:
    """Issue one :class:`FlaggedPointsWarning` counting the invalid points of ``ds`` by reason."""
    valid = np.asarray(ds["valid"].values, dtype=bool)
    if valid.all():
        return
    flags = ds["flag"].values if "flag" in ds else np.array([""] * valid.size, dtype=object)
    reasons = Counter(_reason(str(f)) or "no reason given" for f, ok in zip(flags, valid) if not ok)
    text = ", ".join(f"{n} with {why}" for why, n in reasons.most_common())
    warnings.warn(
        FlaggedPointsWarning(
            f"{int((~valid).sum())} of {valid.size} points kept with valid=False and left out of "
            f"fits: {text}"
        ),
        stacklevel=stacklevel,
    )


def _loads(text: str) -> Any:
    try:
        return json.loads(text)
    except (TypeError, ValueError):  # free-text provenance from elsewhere is kept as text
        return text


def concat_flow_curves(datasets: Iterable[xr.Dataset]) -> xr.Dataset:
    """Join flow-curve sets (from several files) into one, keeping every point.

    The sets must have the same variables and the same perturbation name. The ``origin``
    attributes are joined with "; " when they differ and the provenances are kept as a JSON list.

    Raises
    ------
    ValueError
        If the sets have different variables or perturbations.
    """
    sets = list(datasets)
    if not sets:
        raise ValueError("no flow-curve sets to join")
    if len(sets) == 1:
        return sets[0]
    names = [sorted(ds.data_vars) for ds in sets]
    for i, n in enumerate(names[1:], start=1):
        if n != names[0]:
            raise ValueError(
                f"flow-curve set {i} has variables {n}, set 0 has {names[0]}; import files of the "
                "same kind with the same options together"
            )
    pert = {ds.attrs.get("perturbation_name") for ds in sets}
    if len(pert) > 1:
        raise ValueError(f"the sets have different perturbations {sorted(map(str, pert))}")
    joined = xr.concat(sets, dim="point", data_vars="all", combine_attrs="drop_conflicts")
    origins = list(dict.fromkeys(str(ds.attrs["origin"]) for ds in sets))
    joined.attrs.update(sets[0].attrs)
    joined.attrs["origin"] = "; ".join(origins)
    joined.attrs["created"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    joined.attrs["provenance"] = json.dumps([_loads(ds.attrs.get("provenance", "")) for ds in sets], sort_keys=True)
    for name in joined.variables:
        joined[name].attrs = dict(sets[0][name].attrs)
    # Declared factors and reported units that differ by file are listed, not taken from the first.
    for key in ("geometry_factor",):
        values = list(dict.fromkeys(str(ds.attrs.get(key, "none")) for ds in sets))
        if len(values) > 1:
            joined.attrs[key] = "; ".join(values)
    for name in joined.variables:
        for key in ("reported_units", "geometry_factor"):
            values = list(dict.fromkeys(str(ds[name].attrs.get(key, "none")) for ds in sets))
            if len(values) > 1:
                joined[name].attrs[key] = "; ".join(values)
    return FLOW_CURVES.validate(joined)


def per_file(value, paths: Sequence[Path], name: str) -> list:
    """Spread a per-file option over files: one value for all, a sequence (one per file) or a
    mapping from path or file name to value (missing files get None)."""
    if value is None or isinstance(value, (int, float, np.floating)):
        return [value] * len(paths)
    if isinstance(value, Mapping):
        return [value.get(str(p), value.get(p.name)) for p in paths]
    values = list(value)
    if len(values) != len(paths):
        raise ValueError(f"{name} has {len(values)} values for {len(paths)} files")
    return values
