"""The flow-curve set: steady-state rheology points, ragged in stress and perturbation.

One dimension, ``point``. Each point has a volume fraction, a stress (dimensionless ``sigma_star``
or ``sigma`` in Pa), optionally a perturbation level (``sigma_a_star``, or a named
``perturbation`` with its own units), a viscosity (``eta_r``, or ``eta`` in Pa s) and provenance.
Meaningless-but-real values (jammed runs with negative or 1e15 viscosities) stay in the set with
``valid = False`` and a ``flag`` saying why; fits leave them out by default.
:func:`axis_label` labels a variable from the set's attributes (units, ``perturbation_name``);
:func:`perturbation_label` names the set's perturbation in text (``sigma_a*``, ``osp_rate``).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from data_schema.errors import Problem
from data_schema.spec import Attribute, DatasetSchema, Variable

P = ("point",)

_variables = (
    Variable("phi", P, "float64", "1", "solid volume fraction", valid_min=0, valid_max=1, min_exclusive=True, max_exclusive=True),
    Variable("phi_err", P, "float64", "1", "uncertainty of phi", required=False, valid_min=0, allow_nan=True),
    Variable("sigma_star", P, "float64", "1", "dimensionless shear stress sigma a^2 / f_r", valid_min=0, min_exclusive=True, allow_inf=True, mask="valid"),
    Variable("sigma", P, "float64", "Pa", "shear stress", valid_min=0, min_exclusive=True, mask="valid"),
    Variable("gamma_dot_star", P, "float64", "1", "dimensionless shear rate 6 pi eta_f a^2 shear_rate / f_r of a rate-controlled run (its control parameter; inf for f_r = 0): points of one perturbation scan share it", required=False, valid_min=0, min_exclusive=True, allow_inf=True),
    Variable("sigma_a_star", P, "float64", "1", "dimensionless active stress f_a / (6 pi eta_f shear_rate a^2)", required=False, valid_min=0),
    Variable("perturbation", P, "float64", None, "perturbation level (named in the attribute perturbation_name)", required=False, valid_min=0, units_free=True),
    Variable("eta_r", P, "float64", "1", "relative viscosity", valid_min=0, min_exclusive=True, mask="valid"),
    Variable("eta", P, "float64", "Pa s", "viscosity", valid_min=0, min_exclusive=True, mask="valid"),
    Variable("eta_r_err", P, "float64", "1", "standard error of eta_r", required=False, valid_min=0, allow_nan=True),
    Variable("eta_err", P, "float64", "Pa s", "standard error of eta", required=False, valid_min=0, allow_nan=True),
    Variable("shear_rate", P, "float64", "1/s", "shear rate", required=False, valid_min=0, allow_nan=True, mask="valid"),
    Variable("n_fc", P, "float64", "1", "frictional contacts per particle", required=False, valid_min=0, allow_nan=True),
    Variable("n_fc_err", P, "float64", "1", "standard error of n_fc", required=False, valid_min=0, allow_nan=True),
    Variable("replica", P, "int64", "1", "replica index (stochastic repeats are never merged)", required=False, valid_min=0),
    Variable("valid", P, "bool", None, "point is physically meaningful and may be fitted"),
    Variable("flag", P, "str", None, "why a point is not valid (empty if valid)", required=False),
    Variable("source", P, "str", None, "file or run the point came from"),
)

_attributes = (
    Attribute("origin", "str", description="simulator or instrument that made the data"),
    Attribute("created", "str", description="ISO 8601 time the set was made"),
    Attribute("perturbation_name", "str", required=False, description="what 'perturbation' measures (osp_rate, acoustic_voltage, ...)"),
    Attribute("provenance", "str", required=False, description="free text or JSON: commands, files, settings"),
)


#: Largest viscosity (eta_r, or eta in Pa s) a *valid* point may have. A suspension that flows at all
#: stays orders of magnitude below it; 1e15 is a jammed run's number or a unit mistake. Importers flag
#: points above a lower, adjustable threshold (scalingrheo.flags.HUGE_VISCOSITY, 1e8) as not valid.
MAX_VALID_VISCOSITY = 1e12


def _check_points(ds: xr.Dataset) -> list[Problem]:
    problems = []
    if "perturbation" in ds and "perturbation_name" not in ds.attrs:
        problems.append(Problem("attribute 'perturbation_name'", "is missing while 'perturbation' is present", "a name such as 'osp_rate'"))
    if ds.sizes.get("point", 0) == 0:
        problems.append(Problem("point", "has no points", "at least one"))
    valid = np.asarray(ds["valid"].values, dtype=bool)
    for name in ("eta_r", "eta", "sigma_star", "sigma"):
        if name in ds:
            bad = valid & np.isnan(np.asarray(ds[name].values, dtype=float))
            if bad.any():
                problems.append(Problem(name, f"is NaN at {int(bad.sum())} valid point(s)", "numbers, or valid = False"))
    for name in ("eta_r", "eta"):
        if name in ds:
            values = np.asarray(ds[name].values, dtype=float)
            huge = valid & (values > MAX_VALID_VISCOSITY)
            if huge.any():
                first = int(np.flatnonzero(huge)[0])
                problems.append(Problem(
                    name, f"exceeds {MAX_VALID_VISCOSITY:g} at {int(huge.sum())} valid point(s) (first: point {first}, "
                          f"{values[first]:g}): a jammed run's number or a unit mistake",
                    "valid = False for such points, or the right units"))
    return problems


FLOW_CURVES = DatasetSchema(
    name="flow_curves",
    description=(
        "Steady-state rheology points along one dimension `point` (ragged: each phi has its own "
        "stresses). Fits read `eta_r` (or `eta`) against `sigma_star` (or `sigma`), `phi` and the "
        "perturbation, only where `valid` is true."
    ),
    variables=_variables,
    attributes=_attributes,
    exactly_one_of=(("sigma_star", "sigma"), ("eta_r", "eta")),
    at_most_one_of=(("sigma_a_star", "perturbation"),),
    requires={"eta_r_err": "eta_r", "eta_err": "eta", "n_fc_err": "n_fc"},
    checks=(_check_points,),
)


def stress_name(ds: xr.Dataset) -> str:
    """Name of the stress variable of a flow-curve set (``sigma_star`` or ``sigma``)."""
    return "sigma_star" if "sigma_star" in ds else "sigma"


def viscosity_name(ds: xr.Dataset) -> str:
    """Name of the viscosity variable of a flow-curve set (``eta_r`` or ``eta``)."""
    return "eta_r" if "eta_r" in ds else "eta"


def perturbation_name(ds: xr.Dataset) -> str | None:
    """Name of the perturbation variable (``sigma_a_star``, ``perturbation``) or None."""
    for name in ("sigma_a_star", "perturbation"):
        if name in ds:
            return name
    return None


def perturbation_label(ds: xr.Dataset, default: str | None = None) -> str | None:
    """What a set's perturbation is called in text.

    Parameters
    ----------
    ds : xarray.Dataset
        A flow-curve set (or a collapse result, which has the variables but not the name).
    default : str, optional
        What to return when ``ds`` has no perturbation variable.

    Returns
    -------
    str or None
        ``"sigma_a*"`` for the active stress ``sigma_a_star``; for a named ``perturbation`` its
        ``perturbation_name`` attribute (``"osp_rate"``, ``"acoustic_voltage"``; ``"perturbation"``
        if unnamed); ``default`` without a perturbation. Reports write it as it is; figures set
        ``sigma_a*`` as the symbol of the active stress.
    """
    name = perturbation_name(ds)
    if name == "perturbation":
        return str(ds.attrs.get("perturbation_name") or "perturbation")
    return default if name is None else "sigma_a*"


# Symbols of the schema variables, for axis labels.
_SYMBOLS = {
    "sigma": "σ", "sigma_star": "σ*", "eta": "η", "eta_r": "η_r", "eta_err": "δη", "eta_r_err": "δη_r",
    "shear_rate": "γ̇", "phi": "φ", "phi_err": "δφ", "sigma_a_star": "σ_a*", "n_fc": "n_fc",
}


def axis_label(ds, name: str) -> str:
    """The axis label of a variable of a flow-curve set, from the set's own attributes.

    Stresses and viscosities carry the units they are stored in (``"σ [Pa]"``, ``"η [Pa s]"``;
    dimensionless ``sigma_star`` and ``eta_r`` have none); the perturbation is labelled with its
    own name and units (``"acoustic_voltage [V]"``), not as an active stress.

    Parameters
    ----------
    ds : xarray.Dataset
        A flow-curve set (as the importers return it).
    name : str
        A variable of ``ds``: ``sigma``, ``sigma_star``, ``eta``, ``eta_r``, ``perturbation``, ...

    Returns
    -------
    str

    Raises
    ------
    KeyError
        If ``ds`` has no variable ``name``.
    """
    if name not in ds.variables:
        raise KeyError(f"the set has no variable {name!r}; it has {', '.join(map(str, ds.variables))}")
    if name == "perturbation":
        symbol = perturbation_label(ds)
    else:
        symbol = _SYMBOLS.get(name, name)
    units = ds[name].attrs.get("units")
    if units in (None, "", "1", "dimensionless"):
        return symbol
    return f"{symbol} [{units}]"
