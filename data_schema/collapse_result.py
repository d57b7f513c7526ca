"""The collapse result: fitted parameters, their uncertainties and correlations, and the data used."""

from __future__ import annotations

import numpy as np
import xarray as xr

from data_schema.errors import Problem
from data_schema.spec import Attribute, DatasetSchema, Variable

PAR = ("parameter",)
P = ("point",)

_variables = (
    Variable("parameter", PAR, "str", None, "parameter name", coord=True),
    Variable("parameter_b", ("parameter_b",), "str", None, "parameter name (second axis of correlation)", coord=True),
    Variable("value", PAR, "float64", None, "best-fit value"),
    Variable("stderr", PAR, "float64", None, "standard error from the covariance (NaN if fixed or not estimated)", allow_nan=True, valid_min=0),
    Variable("stderr_bootstrap", PAR, "float64", None, "standard error from the bootstrap over phi curves", required=False, allow_nan=True, valid_min=0),
    Variable("stderr_mcmc", PAR, "float64", None, "posterior standard deviation (MCMC)", required=False, allow_nan=True, valid_min=0),
    Variable("interval_68_lower", PAR, "float64", None, "lower end of the 68 % interval (profile or covariance; NaN: not bounded below by the data or not assessed)", required=False, allow_nan=True, allow_inf=True),
    Variable("interval_68_upper", PAR, "float64", None, "upper end of the 68 % interval (NaN: not bounded above by the data or not assessed)", required=False, allow_nan=True, allow_inf=True),
    Variable("interval_95_lower", PAR, "float64", None, "lower end of the 95 % interval (profile or covariance; NaN: not bounded below by the data or not assessed)", required=False, allow_nan=True, allow_inf=True),
    Variable("interval_95_upper", PAR, "float64", None, "upper end of the 95 % interval (NaN: not bounded above by the data or not assessed)", required=False, allow_nan=True, allow_inf=True),
    Variable("verdict", PAR, "str", None, "determined, lower_bound_only, upper_bound_only, not_determined, at_bound or fixed", required=False),
    Variable("interval_method", PAR, "str", None, "how the interval was found: profile, covariance or fixed", required=False),
    Variable("vary", PAR, "bool", None, "parameter was fitted (not held fixed)"),
    Variable("lower", PAR, "float64", None, "lower bound", allow_inf=True),
    Variable("upper", PAR, "float64", None, "upper bound", allow_inf=True),
    Variable("correlation", ("parameter", "parameter_b"), "float64", "1", "correlation matrix of the fitted parameters", allow_nan=True, valid_min=-1.000001, valid_max=1.000001),
    Variable("phi", P, "float64", "1", "volume fraction of each input point", valid_min=0, valid_max=1),
    Variable("sigma_star", P, "float64", "1", "dimensionless stress of each input point", allow_inf=True, allow_nan=True),
    Variable("sigma", P, "float64", "Pa", "stress of each input point", allow_nan=True),
    Variable("sigma_a_star", P, "float64", "1", "dimensionless active stress of each input point", required=False, allow_nan=True),
    Variable("perturbation", P, "float64", None, "perturbation level of each input point", required=False, allow_nan=True, units_free=True),
    Variable("eta_r", P, "float64", "1", "relative viscosity of each input point", allow_nan=True, allow_inf=True),
    Variable("eta", P, "float64", "Pa s", "viscosity of each input point", allow_nan=True, allow_inf=True),
    Variable("scan", P, "int64", "1", "perturbation scan of each input point (points at one phi, replica and stress, or gamma_dot_star for rate-controlled runs; -1: in no scan)", required=False, valid_min=-1),
    Variable("selected", P, "bool", None, "point was used in the fit"),
    Variable("exclusion", P, "str", None, "why a point was left out (empty if selected)", required=False),
    Variable("x", P, "float64", "1", "scaling variable x = f C g/(phi0 - phi) (x_c = 1 gauge)", allow_nan=True, allow_inf=True),
    Variable("F", P, "float64", "1", "eta_r (phi0 - phi)^2", allow_nan=True, allow_inf=True),
    Variable("residual", P, "float64", "1", "weighted residual in log eta (NaN if not selected)", allow_nan=True),
)

_attributes = (
    Attribute("model", "str", description="JSON description of the fitted model (f, g, C and crossover forms)"),
    Attribute("selection", "str", description="JSON description of the data selection"),
    Attribute("uncertainty", "str", description="methods used for the error bars"),
    Attribute("source_data", "str", description="file or description of the fitted flow-curve set"),
    Attribute("n_data", "int", valid_min=0, description="points fitted"),
    Attribute("n_varys", "int", valid_min=0, description="free parameters"),
    Attribute("chisqr", "float", description="sum of squared weighted residuals"),
    Attribute("redchi", "float", description="reduced chi-square"),
    Attribute("aic", "float", description="Akaike information criterion"),
    Attribute("bic", "float", description="Bayesian information criterion"),
    Attribute("success", "bool", description="optimizer reported success"),
    Attribute("x_c", "float", description="critical scaling variable in the paper's normalization"),
    Attribute("identifiability", "str", required=False,
              description="JSON: verdicts, intervals, other minima within the chi-square margin, sloppy modes, warnings"),
    Attribute("warnings", "str", required=False, description="JSON list of plain-sentence warnings about the fit"),
)


def _check_square(ds: xr.Dataset) -> list[Problem]:
    problems = []
    names = list(ds["parameter"].values)
    if list(ds["parameter_b"].values) != names:
        problems.append(Problem("parameter_b", "differs from parameter", "the same names in the same order"))
    corr = np.asarray(ds["correlation"].values)
    finite = np.isfinite(corr)
    if finite.any() and not np.allclose(corr[finite], corr.T[finite], atol=1e-8):
        problems.append(Problem("correlation", "is not symmetric", "a symmetric matrix"))
    return problems


COLLAPSE_RESULT = DatasetSchema(
    name="collapse_result",
    description=(
        "A fit of the scaling collapse: one row per parameter (value, standard errors, bounds, "
        "whether it varied), the correlation matrix, and every input point with its scaling "
        "variable, whether it was selected and why not. Fit statistics are global attributes."
    ),
    variables=_variables,
    attributes=_attributes,
    exactly_one_of=(("sigma_star", "sigma"), ("eta_r", "eta")),
    at_most_one_of=(("sigma_a_star", "perturbation"),),
    checks=(_check_square,),
)
