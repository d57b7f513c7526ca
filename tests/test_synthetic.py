"""Synthetic flow curves: valid datasets, the noise they claim, jammed points, the paper's truth."""

import json

import numpy as np
import pytest

from data_schema import FLOW_CURVES
from scalingrheo.models import ScalingModel
from scalingrheo.synthetic import (
    PAPER_PHI0, PAPER_PHI_MU, PAPER_PHIS, PAPER_X_C, make_flow_curves, paper_truth, ragged_stress_grid,
)


def test_paper_truth_keeps_every_paper_phi_below_jamming():
    model, p = paper_truth("per_phi")
    phi = np.asarray(PAPER_PHIS)
    # sigma* = inf, no activity: the most thickened state; x must stay below x_c = 1
    x = model.x(p, phi, np.full(phi.size, np.inf), np.zeros(phi.size))
    assert np.all(x < 1) and x.max() > 0.5
    # the chosen x_c puts the frictional jamming point at phi_mu: x(phi_mu) = 1 with the linear C
    lin, q = paper_truth("linear")
    assert lin.x(q, PAPER_PHI_MU, np.inf, 0.0) == pytest.approx(1.0, rel=1e-12)
    # and in the paper's normalization C is the paper's line
    paper = {k: v * PAPER_X_C for k, v in q.items() if k in ("c1", "c0")}
    assert paper["c1"] == pytest.approx(7.51) and paper["c0"] == pytest.approx(-2.85)
    assert q["phi0"] == PAPER_PHI0 and q["sigma0"] == 0.25 and q["alpha"] == 3.2 and q["delta"] == 1.48


def test_flow_curves_are_valid_ragged_and_carry_their_noise():
    model, p = paper_truth("per_phi", phis=(0.52, 0.55))
    grids = ragged_stress_grid((0.52, 0.55), 40, seed=3, include_inf=True)
    assert grids[0].size != grids[1].size or not np.allclose(grids[0], grids[1])
    ds = make_flow_curves(p, model, phis=(0.52, 0.55), sigma_star=grids, sigma_a_star=[20, 80, 160],
                          noise=0.05, seed=4, replicas=3)
    FLOW_CURVES.validate(ds)
    assert set(np.unique(ds["replica"].values)) == {0, 1, 2}
    truth = model.eta_r(p, ds["phi"].values, ds["sigma_star"].values, ds["sigma_a_star"].values)
    log_ratio = np.log(ds["eta_r"].values / truth)
    assert abs(log_ratio.mean()) < 0.01
    assert np.std(log_ratio) == pytest.approx(0.05, rel=0.15)
    np.testing.assert_allclose(ds["eta_r_err"].values, 0.05 * ds["eta_r"].values)
    # the activity scans are at sigma* = 7.29 only
    active = ds["sigma_a_star"].values > 0
    assert np.all(ds["sigma_star"].values[active] == 7.29)
    assert json.loads(ds.attrs["provenance"])["seed"] == 4


def test_no_perturbation_means_no_sigma_a_variable():
    model, p = paper_truth("per_phi", phis=(0.5,), perturbation=None)
    ds = make_flow_curves(p, model, phis=(0.5,), sigma_star=[0.1, 1.0], noise=0.0)
    assert "sigma_a_star" not in ds
    np.testing.assert_allclose(ds["eta_r"].values, model.eta_r(p, 0.5, np.array([0.1, 1.0])))


def test_jammed_points_are_dropped_or_flagged():
    model = ScalingModel("wyart_cates", "linear", None)
    p = {"sigma0": 1.0, "beta": 1.0, "phi0": 0.64, "c1": 0.0, "c0": 0.06, "F0": 1.0}   # phi_mu = 0.58
    phis = (0.56, 0.60, 0.65)
    kw = dict(phis=phis, sigma_star=[0.01, 1.0, 100.0], noise=0.02, seed=0)
    dropped = make_flow_curves(p, model, drop_jammed=True, **kw)
    flagged = make_flow_curves(p, model, drop_jammed=False, **kw)
    assert flagged.sizes["point"] == 9 and dropped.sizes["point"] < 9
    assert dropped["valid"].values.all()
    bad = ~flagged["valid"].values
    assert set(flagged["flag"].values[bad]) == {"shear jammed", "isotropically jammed"}
    assert np.all(flagged["eta_r"].values[bad] == 1e15)
    assert np.all(flagged["phi"].values[flagged["flag"].values == "isotropically jammed"] == 0.65)


def test_phi_error_shifts_whole_curves_and_is_recorded():
    model, p = paper_truth("linear", perturbation=None)
    kw = dict(phis=(0.5, 0.55), sigma_star=[0.01, 0.02], noise=0.0, seed=2)
    exact = make_flow_curves(p, model, **kw)
    shifted = make_flow_curves(p, model, phi_err=0.005, **kw)
    assert np.all(shifted["phi_err"].values == 0.005)
    ratio = shifted["eta_r"].values / exact["eta_r"].values
    # one systematic factor per curve (both points of a curve move together), not point noise
    assert ratio[0] == pytest.approx(ratio[1], rel=1e-3) and ratio[2] == pytest.approx(ratio[3], rel=1e-3)
    assert abs(ratio[0] - 1) > 1e-4


def test_pascal_units():
    model, p = paper_truth("per_phi", phis=(0.55,), perturbation=None)
    ds = make_flow_curves(p, model, phis=(0.55,), sigma_star=[0.1, 1.0], noise=0.0, stress_scale=20.0, eta_solvent=1e-3)
    assert "sigma" in ds and "eta" in ds and ds["sigma"].attrs["units"] == "Pa"
    np.testing.assert_allclose(ds["sigma"].values, [2.0, 20.0])
    np.testing.assert_allclose(ds["eta"].values, 1e-3 * model.eta_r(p, 0.55, np.array([0.1, 1.0])))
    with pytest.raises(ValueError, match="eta_solvent"):
        make_flow_curves(p, model, phis=(0.55,), sigma_star=[0.1], stress_scale=20.0)
