"""The collapse fit: parameters back from synthetic data within their error bars, and the hard cases.

Like lmfit's NIST tests, but the certified values are the ones the data were made from.
"""

import dataclasses

import numpy as np
import pytest
import xarray as xr
from hypothesis import given, settings
from hypothesis import strategies as st

from data_schema import COLLAPSE_RESULT, SchemaError, read_dataset, write_dataset
from scalingrheo.collapse import (
    CollapseFitError, ErrorModel, FewPointsWarning, _Design, _Evaluator, fit_collapse, from_collapse, to_collapse,
)
from scalingrheo.models import ScalingModel, model_from_result
from scalingrheo.selection import Selection
from scalingrheo.synthetic import make_flow_curves, paper_truth, ragged_stress_grid

PHIS = tuple(np.round(np.arange(0.50, 0.5751, 0.005), 3))   # up to x ~ 0.9: the divergence is probed
SCAN = [10, 50, 100, 150, 200, 300]


def _pulls(fit, truth):
    return {n: (fit.params[n] - truth[n]) / fit.stderr[n] for n in fit.params if fit.vary[n]}


@pytest.fixture(scope="module")
def truth():
    return paper_truth("per_phi", phis=PHIS)


@pytest.fixture(scope="module")
def data(truth):
    model, p = truth
    return make_flow_curves(p, model, phis=PHIS, sigma_star=ragged_stress_grid(PHIS, 12, include_inf=True, seed=0),
                            sigma_a_star=SCAN, noise=0.04, seed=0)


@pytest.fixture(scope="module")
def fit(data):
    return fit_collapse(data)


# -- recovery ---------------------------------------------------------------------------------
def test_per_phi_fit_recovers_the_truth_within_its_error_bars(fit, truth):
    model, p = truth
    assert fit.success and fit.model.perturbation == "stretched_exp" and fit.model.phis == PHIS
    assert fit.n_varys == len(model.parameter_names) == 25
    pulls = _pulls(fit, p)
    assert max(abs(v) for v in pulls.values()) < 3.0, pulls
    # chi-square per degree of freedom ~ 1 for 4 % noise with eta_r_err = 4 %
    assert 0.8 < fit.redchi < 1.2
    assert fit.params["delta"] == pytest.approx(1.48, abs=3 * fit.stderr["delta"])
    # the fit is at least as good as the truth
    from_truth = fit_collapse(fit.flow, initial=p)
    assert fit.chisqr <= from_truth.chisqr * (1 + 1e-6)


def test_linear_anisotropy_recovers_the_paper_line():
    model, p = paper_truth("linear")
    ds = make_flow_curves(p, model, phis=PHIS, sigma_star=ragged_stress_grid(PHIS, 10, include_inf=True, seed=5),
                          sigma_a_star=SCAN, noise=0.03, seed=5)
    fit = fit_collapse(ds, anisotropy="linear", x_c_report=25.0967)
    pulls = _pulls(fit, p)
    assert max(abs(v) for v in pulls.values()) < 3.0, pulls
    paper = fit.parameters_in_gauge(25.0967)
    assert paper["c1"] == pytest.approx(25.0967 * fit.params["c1"]) and paper["x_c"] == 25.0967
    assert abs(paper["c1"] - 7.51) < 3 * 25.0967 * fit.stderr["c1"]
    assert fit.to_dataset().attrs["x_c"] == 25.0967


def test_fixed_and_bounded_parameters(data, truth):
    _, p = truth
    fit = fit_collapse(data, fixed={"delta": 1.48, "w": 1.0}, bounds={"beta": (0.5, 0.9)})
    assert fit.params["delta"] == 1.48 and fit.params["w"] == 1.0
    assert not fit.vary["delta"] and np.isnan(fit.stderr["delta"])
    assert np.isnan(fit.correlation.loc["delta", "sigma0"])
    assert 0.5 <= fit.params["beta"] <= 0.9 and fit.bounds["beta"] == (0.5, 0.9)
    assert fit.params["beta"] == pytest.approx(0.9, abs=1e-3)      # the truth (1) is outside: pinned at the bound
    table = fit.table()
    assert table.loc["delta", "vary"] == False  # noqa: E712
    assert table.loc["phi0", "relative error"] == pytest.approx(fit.stderr["phi0"] / fit.params["phi0"])
    with pytest.raises(CollapseFitError, match="unknown parameter"):
        fit_collapse(data, fixed={"x_c": 2.0})


def test_no_perturbation_data_fit_no_g():
    model, p = paper_truth("per_phi", phis=PHIS, perturbation=None)
    ds = make_flow_curves(p, model, phis=PHIS, sigma_star=ragged_stress_grid(PHIS, 14, include_inf=True, seed=1),
                          noise=0.03, seed=1)
    fit = fit_collapse(ds)
    assert fit.model.perturbation is None
    assert "sigma_a0" not in fit.params and "alpha" not in fit.params
    # this draw has two valleys: the truth's, and one about 3.6 lower in chi-square with delta near 2 and
    # C five times smaller, which the screening search of the multistart finds. The fit reaches at least
    # the truth's valley; the data do not exclude the truth at the 99 % level; from there the truth is recovered
    from_truth = fit_collapse(ds, initial=p, identify=False)
    assert fit.chisqr < from_truth.chisqr + 1.0
    assert from_truth.chisqr - fit.chisqr < 6.63 * fit.redchi
    assert max(abs(v) for v in _pulls(from_truth, p).values()) < 3.0
    # an activity axis that is zero everywhere is no perturbation either
    zero = ds.assign(sigma_a_star=("point", np.zeros(ds.sizes["point"]), {"units": "1", "long_name": "active"}))
    assert fit_collapse(zero).model.perturbation is None


def test_onset_shift_perturbation_is_recovered():
    """The acoustic picture sigma0 -> sigma0 + k_onset sigma_a fits the same slot."""
    base, p = paper_truth("per_phi", phis=PHIS)
    model = dataclasses.replace(base, perturbation="onset_shift")
    q = {k: v for k, v in p.items() if k not in ("sigma_a0", "alpha")} | {"k_onset": 0.01}
    ds = make_flow_curves(q, model, phis=PHIS, sigma_star=ragged_stress_grid(PHIS, 12, include_inf=True, seed=0),
                          sigma_a_star=SCAN, noise=0.04, seed=0)
    np.testing.assert_allclose(ds["eta_r"].values / model.eta_r(q, ds["phi"].values, ds["sigma_star"].values,
                                                                ds["sigma_a_star"].values), 1, atol=0.25)
    fit = fit_collapse(ds, perturbation="onset_shift")
    assert fit.model.perturbation == "onset_shift" and "sigma_a0" not in fit.params
    assert max(abs(v) for v in _pulls(fit, q).values()) < 3.0


# -- clear errors and warnings ------------------------------------------------------------------
def test_one_phi_is_a_clear_error_unless_C_is_fixed(truth):
    model = ScalingModel("wyart_cates", "per_phi", None, phis=(0.56,))
    p = {"sigma0": 0.25, "beta": 1.0, "phi0": 0.64, "C_0": 0.07, "F0": 0.5}
    ds = make_flow_curves(p, model, phis=(0.56,), sigma_star=np.geomspace(1e-3, 1e2, 15), noise=0.02, seed=2)
    with pytest.raises(CollapseFitError, match="only one volume fraction"):
        fit_collapse(ds)
    fit = fit_collapse(ds, fixed={"C_0": p["C_0"]}, crossover="wyart_cates")
    assert fit.success and fit.params["C_0"] == p["C_0"]
    assert abs(fit.params["phi0"] - p["phi0"]) < 3 * fit.stderr["phi0"]
    fit = fit_collapse(ds, fixed={"phi0": 0.64}, crossover="wyart_cates")
    assert abs(fit.params["C_0"] - p["C_0"]) < 3 * fit.stderr["C_0"]


def test_too_few_points_warns(data):
    # leave two points at phi = 0.5
    idx = np.flatnonzero(data["phi"].values == 0.5)[2:]
    with pytest.warns(FewPointsWarning, match=r"0\.5"):
        fit_collapse(data, selection=Selection(exclude=[{"index": idx.tolist()}]), fixed={"delta": 1.48})


def test_no_points_left_and_too_many_parameters(data):
    with pytest.raises(CollapseFitError, match="no point is left"):
        fit_collapse(data, selection=Selection(exclude=[{"phi_min": 0.0}]))
    rows = np.concatenate([np.flatnonzero(data["phi"].values == phi)[:4] for phi in (0.5, 0.55)])
    small = data.isel(point=rows)
    with pytest.raises(CollapseFitError, match="free parameters"):
        fit_collapse(small)


# -- hard cases ---------------------------------------------------------------------------------
def test_extreme_stresses_activity_and_viscosities():
    """sigma* -> 0 (f underflows), sigma* = inf, g -> 0, eta_r from ~1 to ~1e7, points near x_c and phi0."""
    phis = (0.05, 0.4, 0.5, 0.54, 0.56, 0.57, 0.575, 0.579, 0.6, 0.62, 0.635)
    model, p = paper_truth("per_phi", phis=phis)
    for i, phi in enumerate(phis):   # the paper's line is negative below phi ~ 0.38: keep C > 0
        p[f"C_{i}"] = max(p[f"C_{i}"], 0.01)
    base = np.concatenate([[1e-300, 1e-12], np.geomspace(1e-3, 1e3, 25), [np.inf]])
    grids = []
    for i, phi in enumerate(phis):
        # stresses where x = 1 - 1e-3 and 1 - 1e-4 (just below shear jamming), where it exists
        f_jam = (p["phi0"] - phi) / p[f"C_{i}"]
        near = [p["sigma0"] / -np.log(f_jam * (1 - eps)) for eps in (1e-3, 1e-4)] if f_jam < 1 else []
        # (np.log(f_jam) < 0 here, so the stresses are positive)
        grids.append(np.concatenate([base, near]))
    ds = make_flow_curves(p, model, phis=phis, sigma_star=grids, sigma_a_star=[30, 100, 150, 250, 1e4, 1e6],
                          active_sigma_star=(7.29, np.inf), noise=0.03, seed=7)
    eta = ds["eta_r"].values
    assert eta.min() < 1.6 and eta.max() > 1e7
    truth_x = model.x(p, ds["phi"].values, ds["sigma_star"].values, ds["sigma_a_star"].values)
    assert truth_x.max() > 0.999                              # within 1e-3 of x_c
    # at phi = 0.05 and 0.4, x < 0.02 at every stress: their C has no effect on the data and is
    # not identifiable (a singular covariance), so it is held at the truth
    fit = fit_collapse(ds, fixed={"C_0": p["C_0"], "C_1": p["C_1"]})
    for arr in (fit.x, fit.F, fit.residuals[fit.mask]):
        assert not np.any(np.isnan(arr))
    assert np.isfinite(fit.chisqr) and fit.redchi < 1.2
    # the points within 1e-4 of x_c carve a narrow valley: the fit needs its retries here
    assert fit.success and "retried" in fit.uncertainty
    assert max(abs(v) for v in _pulls(fit, p).values()) < 3.5


def test_nan_inf_negative_values_are_excluded_or_refused(data):
    ds = data.copy(deep=True)
    eta = ds["eta_r"].values.copy()
    valid = ds["valid"].values.copy()
    flag = ds["flag"].values.copy()
    bad = [0, 5, 9, 20]
    eta[bad] = [np.nan, -3.0, np.inf, 1e15]
    valid[bad] = False
    flag[bad] = ["nan", "negative viscosity (jammed)", "diverged", "shear jammed"]
    ds["eta_r"].values[:] = eta
    ds["valid"].values[:] = valid
    ds["flag"].values[:] = flag
    fit = fit_collapse(ds, fixed={"delta": 1.48})
    assert not fit.mask[bad].any()
    assert fit.reasons[bad].tolist() == ["invalid"] * 4
    assert np.all(np.isfinite(fit.residuals[fit.mask])) and np.all(np.isnan(fit.residuals[bad]))
    used = fit_collapse(ds, fixed={"delta": 1.48}, selection=Selection(use_invalid=True))
    assert used.reasons[bad].tolist() == ["not finite", "shear jammed", "not finite", "shear jammed"]
    # a NaN marked valid is refused by the schema, naming the variable
    ds["valid"].values[0] = True
    with pytest.raises(SchemaError, match="eta_r"):
        fit_collapse(ds)


def test_unsorted_and_duplicated_points(data, fit):
    rng = np.random.default_rng(11)
    shuffled = data.isel(point=rng.permutation(data.sizes["point"]))
    again = fit_collapse(shuffled)
    for n in fit.params:
        assert again.params[n] == pytest.approx(fit.params[n], rel=1e-4, abs=1e-8)
    # duplicating every point divides the error bars by sqrt(2) and keeps the optimum
    part = data.isel(point=np.flatnonzero(np.isin(data["phi"].values, PHIS[::2])))
    doubled = xr.concat([part, part], dim="point")
    kw = dict(error_model=ErrorModel(scale_covar=False), fixed={"delta": 1.48, "w": 1.0})
    twice = fit_collapse(doubled, **kw)
    once = fit_collapse(part, **kw)
    assert twice.params["phi0"] == pytest.approx(once.params["phi0"], abs=1e-6)
    assert twice.stderr["phi0"] == pytest.approx(once.stderr["phi0"] / np.sqrt(2), rel=1e-3)


def test_jammed_start_recovers(data, truth):
    """Parameters that jam every thickened point give large finite residuals, and the fit comes back."""
    model, p = truth
    names = model.parameter_names
    ev = _Evaluator(model, names)
    phi = data["phi"].values
    d = _Design(phi, np.log(data["sigma_star"].values), data["sigma_a_star"].values, np.log(data["eta_r"].values),
                np.full(phi.size, 0.04), model.phi_index(phi), None, None)
    theta = np.array([p[n] for n in names])
    jammed = theta.copy()
    jammed[names.index("phi0")] = 0.57                       # below some data: isotropically jammed
    jammed[[names.index(n) for n in model.anisotropy_names]] *= 3   # x > 1 for the thickened points
    r = ev.residual(jammed, d)
    assert np.all(np.isfinite(r)) and np.abs(r).max() > 1e3
    deeper = jammed.copy()
    deeper[names.index("phi0")] = 0.56
    assert np.sum(ev.residual(deeper, d) ** 2) > np.sum(r**2)       # a slope back to the physical side
    J = ev.log_eta_grad(jammed, d)
    assert np.all(np.isfinite(J))
    start = {n: jammed[i] for i, n in enumerate(names)}
    start["phi0"] = 0.5751
    fit = fit_collapse(data, initial=start)
    assert fit.success and max(abs(v) for v in _pulls(fit, p).values()) < 3.0


def test_robust_loss_resists_outliers(data, truth):
    _, p = truth
    ds = data.copy(deep=True)
    eta = ds["eta_r"].values.copy()
    rng = np.random.default_rng(3)
    out = rng.choice(eta.size, 12, replace=False)
    eta[out] *= 3.0
    ds["eta_r"].values[:] = eta
    plain = fit_collapse(ds, fixed={"delta": 1.48, "w": 1.0})
    robust = fit_collapse(ds, fixed={"delta": 1.48, "w": 1.0}, loss="soft_l1")
    err = lambda f: abs(f.params["phi0"] - p["phi0"]) + abs(f.params["sigma0"] - p["sigma0"]) / 10  # noqa: E731
    assert err(robust) < err(plain)
    assert robust.loss == "soft_l1"


# -- units --------------------------------------------------------------------------------------
def test_pascal_data_with_and_without_solvent_viscosity():
    phis = PHIS[::3]
    model, p = paper_truth("per_phi", phis=phis, perturbation=None)
    kw = dict(phis=phis, sigma_star=ragged_stress_grid(phis, 14, seed=4), noise=0.03, seed=4)
    star = fit_collapse(make_flow_curves(p, model, **kw), crossover="wyart_cates")
    pa = make_flow_curves(p, model, stress_scale=40.0, eta_solvent=2e-3, **kw)
    with_solvent = fit_collapse(pa, eta_solvent=2e-3, crossover="wyart_cates")
    without = fit_collapse(pa, crossover="wyart_cates")
    assert with_solvent.params["sigma0"] == pytest.approx(40.0 * star.params["sigma0"], rel=1e-5)
    assert with_solvent.params["F0"] == pytest.approx(star.params["F0"], rel=1e-5)
    assert without.params["F0"] == pytest.approx(2e-3 * star.params["F0"], rel=1e-5)
    assert without.params["phi0"] == pytest.approx(star.params["phi0"], rel=1e-7)
    # predictions come back in Pa s
    i = np.flatnonzero(pa["phi"].values == phis[1])[3]
    for f in (with_solvent, without):
        assert f.predict(phis[1], pa["sigma"].values[i]) == pytest.approx(pa["eta"].values[i], rel=0.1)
    ds = with_solvent.to_dataset()
    assert "sigma" in ds and "eta" in ds and ds.attrs["eta_solvent"] == 2e-3


# -- results ------------------------------------------------------------------------------------
def test_result_dataset_round_trip(fit, tmp_path):
    ds = fit.to_dataset()
    COLLAPSE_RESULT.validate(ds)
    path = write_dataset(ds, tmp_path / "fit.nc")
    back = read_dataset(path, "collapse_result")
    model, values = model_from_result(back)
    assert model == fit.model
    for n, v in fit.params.items():
        assert values[n] == pytest.approx(v, rel=1e-12)
    assert back.attrs["n_data"] == fit.n_data and back.attrs["success"] == 1
    assert int(back["selected"].sum()) == fit.n_data
    corr = back["correlation"].values
    np.testing.assert_allclose(corr, corr.T, atol=1e-12)
    assert np.all(np.diag(corr) == 1.0)
    # x and F per point are the collapse transform of the data
    x, F = to_collapse(fit.params, fit.model, fit.flow["phi"].values, fit.flow["sigma_star"].values,
                       fit.flow["eta_r"].values, fit.flow["sigma_a_star"].values)
    np.testing.assert_allclose(back["x"].values, x)
    np.testing.assert_allclose(back["F"].values, F)


def test_predict_and_gauge(fit):
    phi = fit.model.phis[3]
    sigma = np.array([0.01, 1.0, np.inf])
    np.testing.assert_allclose(fit.predict(phi, sigma), fit.model.eta_r(fit.params, np.full(3, phi), sigma))
    np.testing.assert_allclose(fit.predict(phi, 7.29, [0.0, 1e6]),
                               fit.model.eta_r(fit.params, np.full(2, phi), np.full(2, 7.29), np.array([0.0, 1e6])))
    g = fit.parameters_in_gauge(20.0)
    assert g["C_3"] == pytest.approx(20.0 * fit.params["C_3"])
    assert g["A"] == pytest.approx(fit.params["A"] * 20.0 ** fit.params["delta"])


def test_bootstrap_and_mcmc_error_bars(data):
    small = data.isel(point=np.flatnonzero(np.isin(data["phi"].values, PHIS[::2])))
    fit = fit_collapse(small, fixed={"w": 1.0}, bootstrap=6, mcmc={"steps": 120, "burn": 60}, seed=2)
    for n in ("sigma0", "phi0", "delta"):
        assert np.isfinite(fit.stderr_bootstrap[n]) and fit.stderr_bootstrap[n] > 0
        assert np.isfinite(fit.stderr_mcmc[n]) and fit.stderr_mcmc[n] > 0
    assert np.isnan(fit.stderr_bootstrap["w"]) and np.isnan(fit.stderr_mcmc["w"])
    assert "bootstrap" in fit.uncertainty and "MCMC" in fit.uncertainty
    assert fit.bootstrap_samples.shape[1] == len(fit.params)
    assert fit.mcmc_info["walkers"] >= 2 * fit.n_varys
    ds = fit.to_dataset()
    assert "stderr_bootstrap" in ds and "stderr_mcmc" in ds
    assert list(fit.table().columns[:4]) == ["value", "stderr", "bootstrap", "mcmc"]


def test_error_model_terms():
    em = ErrorModel(floor=0.03, dphi=0.002)
    s = em.log_sigma(np.array([10.0, 10.0]), np.array([0.4, np.nan]), np.array([0.5, 0.6]), None, 0.64)
    expected0 = np.sqrt(0.04**2 + 0.03**2 + (2 * 0.002 / 0.14) ** 2)
    expected1 = np.sqrt(0.03**2 + (2 * 0.002 / 0.04) ** 2)
    np.testing.assert_allclose(s, [expected0, expected1])
    # nothing known: unweighted
    assert np.all(ErrorModel().log_sigma(np.ones(3), None, np.full(3, 0.5), None, 0.64) == 1.0)
    assert ErrorModel().unweighted(None, None) and not em.unweighted(None, None)


def test_phi_error_term_widens_the_error_bars(truth):
    model, p = paper_truth("per_phi", phis=PHIS, perturbation=None)
    ds = make_flow_curves(p, model, phis=PHIS, sigma_star=ragged_stress_grid(PHIS, 12, include_inf=True, seed=8),
                          noise=0.03, phi_err=0.001, seed=8)
    with_dphi = fit_collapse(ds, fixed={"delta": 1.48, "w": 1.0})
    without = fit_collapse(ds, fixed={"delta": 1.48, "w": 1.0}, error_model=ErrorModel(dphi=0.0))
    assert "reweighted" in with_dphi.uncertainty and "reweighted" not in without.uncertainty
    assert np.all(with_dphi.log_error[with_dphi.mask] > without.log_error[without.mask])
    assert with_dphi.stderr["phi0"] > without.stderr["phi0"]
    # a per-sample phi error is one shift per curve; the per-point quadrature term cannot know that,
    # so only a loose check of phi0 here (the bootstrap over curves is the tool for this error)
    assert abs(with_dphi.params["phi0"] - p["phi0"]) < 0.005


# -- analytic identities ------------------------------------------------------------------------
def test_wyart_cates_identity():
    """C = x_c (phi0 - phi_mu), F = F0 (1 - x/x_c)^-2  =>  eta_r = F0 (phi_J - phi)^-2, phi_J = f phi_mu + (1 - f) phi0."""
    phi0, phi_mu, F0, sigma0 = 0.64, 0.58, 0.7, 0.3
    model = ScalingModel("wyart_cates", "linear", None)
    p = {"sigma0": sigma0, "beta": 1.0, "phi0": phi0, "c1": 0.0, "c0": phi0 - phi_mu, "F0": F0}   # x_c = 1
    phi = np.repeat(np.linspace(0.4, 0.579, 7), 6)
    sigma = np.tile([1e-3, 0.1, 0.3, 1.0, 30.0, np.inf], 7)
    f = np.exp(-sigma0 / sigma)
    phi_J = f * phi_mu + (1 - f) * phi0
    np.testing.assert_allclose(model.eta_r(p, phi, sigma), F0 * (phi_J - phi) ** -2, rtol=1e-12)
    # the same in another gauge x_c: C -> x_c C and F(x) -> F(x/x_c) leave eta_r unchanged
    xc = 7.0
    x = model.x(p, phi, sigma) * xc
    np.testing.assert_allclose(F0 * (1 - x / xc) ** -2 / (phi0 - phi) ** 2, F0 * (phi_J - phi) ** -2, rtol=1e-10)
    # the Ramaswamy form at delta = 2 is Wyart-Cates for any w
    ram = dataclasses.replace(model, crossover="ramaswamy")
    for w in (0.5, 3.0):
        q = dict(p, A=F0, delta=2.0, w=w)
        np.testing.assert_allclose(ram.eta_r(q, phi, sigma), F0 * (phi_J - phi) ** -2, rtol=1e-6)


def test_evaluator_matches_the_model_and_its_jacobian_is_exact(data, truth):
    model, p = truth
    phi = data["phi"].values
    d = _Design(phi, np.log(data["sigma_star"].values), data["sigma_a_star"].values, np.log(data["eta_r"].values),
                np.ones(phi.size), model.phi_index(phi), None, None)
    for cross in ("ramaswamy", "asymptote", "wyart_cates"):
        for pert in ("stretched_exp", "onset_shift"):
            m = dataclasses.replace(model, crossover=cross, perturbation=pert)
            names = m.parameter_names
            q = dict(p, k_onset=1e-3)
            theta = np.array([q[n] for n in names])
            ev = _Evaluator(m, names)
            expected = np.log(m.eta_r(q, phi, data["sigma_star"].values, data["sigma_a_star"].values))
            np.testing.assert_allclose(ev.log_eta(theta, d), expected, rtol=1e-11, atol=1e-11)
            J = ev.log_eta_grad(theta, d)
            for j in range(len(names)):
                h = 1e-6 * max(abs(theta[j]), 1e-3)
                up, down = theta.copy(), theta.copy()
                up[j] += h
                down[j] -= h
                numeric = (ev.log_eta(up, d) - ev.log_eta(down, d)) / (2 * h)
                np.testing.assert_allclose(J[:, j], numeric, rtol=1e-5, atol=1e-6 * np.abs(numeric).max() + 1e-9,
                                           err_msg=f"{cross}/{pert}: d ln eta/d {names[j]}")
            # vectorized over parameter sets (MCMC walkers) gives the same rows
            stacked = ev.log_eta(np.stack([theta, theta * 1.001]), d)
            np.testing.assert_allclose(stacked[0], ev.log_eta(theta, d))


@settings(max_examples=60, deadline=None)
@given(
    phi0=st.floats(0.6, 0.7), gap=st.floats(1e-3, 0.4), sigma=st.floats(1e-6, 1e6), sigma0=st.floats(1e-3, 10.0),
    beta=st.floats(0.3, 3.0), C=st.floats(1e-4, 1.0), sa=st.floats(0.0, 1e3), delta=st.floats(0.5, 4.0),
    A=st.floats(0.01, 10.0), F0=st.floats(0.01, 10.0), w=st.floats(0.2, 5.0),
)
def test_collapse_transform_property(phi0, gap, sigma, sigma0, beta, C, sa, delta, A, F0, w):
    """eta_r -> (x, F) -> eta_r is the identity, and model data lie on the master curve F(x)."""
    phi = phi0 - gap
    model = ScalingModel("ramaswamy", "per_phi", "stretched_exp", phis=(phi,))
    p = {"sigma0": sigma0, "beta": beta, "sigma_a0": 100.0, "alpha": 2.0, "phi0": phi0, "C_0": C,
         "F0": F0, "A": A, "delta": delta, "w": w}
    eta_r = model.eta_r(p, phi, sigma, sa)
    x, F = to_collapse(p, model, phi, sigma, eta_r, sa)
    if np.isfinite(eta_r):
        assert from_collapse(p, phi, F) == pytest.approx(eta_r, rel=1e-12)
        assert F == pytest.approx(float(model.F(p, x)), rel=1e-10)
        assert x < 1
    else:
        assert x >= 1


def test_fit_runs_with_one_blas_thread_and_restores_the_count():
    from threadpoolctl import threadpool_info

    from scalingrheo.collapse import _one_blas_thread

    def blas_threads():
        return [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]

    before = blas_threads()
    assert before, "numpy's BLAS should be visible to threadpoolctl"

    @_one_blas_thread
    def inside():
        return blas_threads()

    assert inside() == [1] * len(before)
    assert blas_threads() == before


def test_joint_workflow_stays_available_and_agrees_on_determined_parameters(data):
    """The former all-free fit is workflow="joint"; where both say "determined" their intervals overlap."""
    staged = fit_collapse(data, starts=1)
    joint = fit_collapse(data, workflow="joint", starts=1)
    assert staged.workflow == "staged" and joint.workflow == "joint" and "joint polish" in staged.uncertainty
    for name in ("phi0", "sigma0", "beta", "sigma_a0", "alpha", "F0"):
        if staged.verdict(name) == joint.verdict(name) == "determined":
            a = staged.identifiability.interval_95[name]
            b = joint.identifiability.interval_95[name]
            assert a[0] <= b[1] and b[0] <= a[1], name
    with pytest.raises(CollapseFitError, match="workflow"):
        fit_collapse(data, workflow="free")
