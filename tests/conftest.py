"""Shared fixtures: small valid datasets of each kind, built through the schemas."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")  # tests draw figures without a screen

import numpy as np
import pytest
from hypothesis import settings

from data_schema import COLLAPSE_RESULT, FLOW_CURVES, RUN

# CI runs the property tests with a fixed example sequence, so that a landing is decided by the code,
# not by which examples a run happened to draw; local runs keep exploring new ones.
settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".numba_cache"))


@pytest.fixture
def flow_curves():
    phi = np.array([0.50, 0.50, 0.55, 0.55, 0.55])
    return FLOW_CURVES.build(
        {
            "phi": phi,
            "sigma_star": [0.1, np.inf, 0.05, 1.0, 10.0],
            "sigma_a_star": [0.0, 50.0, 0.0, 0.0, 100.0],
            "eta_r": [20.0, 80.0, 40.0, 200.0, -3.0],
            "eta_r_err": [1.0, 4.0, np.nan, 10.0, np.nan],
            "n_fc": [0.5, 3.0, 0.2, 2.0, 4.0],
            "valid": [True, True, True, True, False],
            "flag": ["", "", "", "", "negative viscosity (jammed)"],
            "source": ["run_a", "run_b", "run_c", "run_d", "run_e"],
        },
        {"origin": "tests", "created": "2026-12-12T00:00:00Z"},
    )


@pytest.fixture
def run_dataset():
    n = 11
    strain = np.linspace(0.0, 1.0, n)
    rng = np.random.default_rng(3)
    parts = {f"sigma_xy_{p}": rng.random(n) for p in ("contact", "lubrication", "repulsion")}
    parts["sigma_xy_solvent"] = np.ones(n)
    total = sum(parts.values())
    data = {
        "strain": strain, "time": strain.copy(), "sigma_xy": total, **parts,
        "sigma_xx": -rng.random(n), "sigma_yy": -rng.random(n), "sigma_zz": -rng.random(n),
        "eta_r": total, "sigma_star": total / 2.0, "n_fc": rng.random(n), "contact_number": rng.random(n),
        "n_contacts": np.arange(n), "n_sticking": np.arange(n) // 2, "n_sliding": np.arange(n) - np.arange(n) // 2,
        "max_overlap": rng.random(n) * 0.01,
        "position": rng.random((4, 3)), "radius": [1.0, 1.0, 1.4, 1.4],
        "bond_i": [0, 1], "bond_j": [2, 3], "bond_force": [0.5, 1.5],
    }
    data["N1"] = data["sigma_xx"] - data["sigma_yy"]
    data["N2"] = data["sigma_yy"] - data["sigma_zz"]
    data["pressure"] = -(data["sigma_xx"] + data["sigma_yy"] + data["sigma_zz"]) / 3
    attrs = dict(phi=0.56, N=4, a=1.0, radius_ratio=1.4, box_length=3.0, mu_p=1.0, k_n=1e4, k_t=1e4 * 2 / 7,
                 debye_length=0.02, f_r=2.0, f_a=0.0, tau_p=1.0, sigma_a_star=0.0, shear_rate=1.0, eta_f=1.0,
                 stokes_number=0.01, density=0.01, dt=1e-4, seed=1, integrator="inertial", code_version="test",
                 stress_parts="contact,lubrication,repulsion,solvent")
    return RUN.build(data, attrs)


@pytest.fixture
def collapse_result():
    names = ["sigma0", "beta", "phi0", "C_0"]
    k = len(names)
    corr = np.eye(k)
    corr[0, 1] = corr[1, 0] = 0.3
    return COLLAPSE_RESULT.build(
        {
            "parameter": names, "parameter_b": names,
            "value": [0.25, 1.0, 0.64, 0.1], "stderr": [0.01, 0.05, np.nan, 0.002],
            "vary": [True, True, False, True], "lower": [0.0, 0.1, -np.inf, 0.0], "upper": [np.inf, 5.0, np.inf, 1.0],
            "correlation": corr,
            "phi": [0.5, 0.55], "sigma_star": [0.1, np.inf], "eta_r": [10.0, 100.0], "selected": [True, False],
            "exclusion": ["", "shear jammed"], "x": [0.2, np.inf], "F": [0.2, np.inf], "residual": [0.01, np.nan],
        },
        {"model": "{}", "selection": "{}", "uncertainty": "covariance", "source_data": "tests", "n_data": 1,
         "n_varys": 3, "chisqr": 0.1, "redchi": 0.1, "aic": -1.0, "bic": -1.0, "success": True, "x_c": 1.0},
    )
