"""Collapse-result datasets made exactly from known parameters (no fit), for the Cardy, phase and plotting tests."""

from __future__ import annotations

import numpy as np

from data_schema import COLLAPSE_RESULT
from scalingrheo.models import ScalingModel


def exact_result(model: ScalingModel, params: dict, phi, sigma_star, sigma_a_star=None, *, x_c: float = 1.0,
                 selected=None, stderr_fraction: float = 0.01, stress_name: str = "sigma_star"):
    """A valid collapse_result whose per-point x, F and eta_r are the model's own values.

    Parameters
    ----------
    model, params
        The "fitted" model, x_c = 1 gauge.
    phi, sigma_star, sigma_a_star : array_like
        The points.
    x_c : float
        Reported gauge (the ``x_c`` attribute).
    selected : array_like of bool, optional
        Default all True.
    stderr_fraction : float
        Standard errors as this fraction of |value| (so error bars can be drawn).
    stress_name : {"sigma_star", "sigma"}
        Store the stresses as dimensionless sigma_star or as sigma (Pa; then eta is in "Pa s"
        with a solvent viscosity of 1 Pa s).
    """
    phi = np.asarray(phi, dtype=float)
    sigma_star = np.asarray(sigma_star, dtype=float)
    sa = None if sigma_a_star is None else np.asarray(sigma_a_star, dtype=float)
    names = model.parameter_names
    values = np.array([params[n] for n in names], dtype=float)
    with np.errstate(all="ignore"):
        x = model.x(params, phi, sigma_star, sa)
        eta_r = model.eta_r(params, phi, sigma_star, sa)
        F = eta_r * (params["phi0"] - phi) ** 2
    selected = np.ones(phi.size, bool) if selected is None else np.asarray(selected, bool)
    data = {
        "parameter": names, "parameter_b": names, "value": values,
        "stderr": np.abs(values) * stderr_fraction, "vary": np.ones(len(names), bool),
        "lower": np.full(len(names), -np.inf), "upper": np.full(len(names), np.inf),
        "correlation": np.eye(len(names)),
        "phi": phi, stress_name: sigma_star, ("eta_r" if stress_name == "sigma_star" else "eta"): eta_r,
        "selected": selected,
        "exclusion": np.where(selected, "", "left out by the test"), "x": x, "F": F,
        "residual": np.where(selected, 0.0, np.nan),
    }
    if sa is not None:
        data["sigma_a_star"] = sa
    attrs = {"model": model.to_json(), "selection": "{}", "uncertainty": "exact (test)", "source_data": "tests",
             "n_data": int(selected.sum()), "n_varys": len(names), "chisqr": 0.0, "redchi": 0.0, "aic": 0.0,
             "bic": 0.0, "success": True, "x_c": float(x_c)}
    return COLLAPSE_RESULT.build(data, attrs)


def cardy_test_model(crossover: str = "ramaswamy"):
    """A per-phi model whose phis all reach x_c, so points can be placed at any x in (0, 1)."""
    phis = (0.58, 0.59, 0.60, 0.61)
    phi0 = 0.64
    params = {"sigma0": 0.25, "beta": 1.0, "phi0": phi0}
    params.update({f"C_{i}": 1.5 * (phi0 - p) for i, p in enumerate(phis)})  # C/(phi0 - phi) = 1.5
    if crossover == "ramaswamy":
        params.update(F0=0.5, A=0.25, delta=1.48, w=1.0)
    elif crossover == "asymptote":
        params.update(A=0.25, delta=1.48)
    else:
        params.update(F0=0.5)
    return ScalingModel(crossover, "per_phi", None, phis=phis), params


def points_at_xi(model: ScalingModel, params: dict, xi):
    """phi and sigma* of points with scaling variable x = 1/(1 + xi) (x_c = 1 gauge), cycling over the phis."""
    xi = np.asarray(xi, dtype=float)
    x = 1.0 / (1.0 + xi)
    phis = np.asarray(model.phis)
    phi = phis[np.arange(xi.size) % phis.size]
    f = x * (params["phi0"] - phi) / model.C(params, phi)          # g = 1
    sigma = params["sigma0"] / (-np.log(f)) ** (1.0 / params["beta"])
    return phi, sigma
