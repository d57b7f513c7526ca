"""The registry of model pieces: values against closed formulas, gradients against finite
differences, the generic evaluator against the one it replaced, and fits with the new forms."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from hypothesis import given, settings
from hypothesis import strategies as st

from evaluator_eefd510 import ReferenceEvaluator
from scalingrheo import model_pieces as mp
from scalingrheo.collapse import _Design, _Evaluator, fit_collapse
from scalingrheo.models import ScalingModel, model_from_result
from scalingrheo.synthetic import make_flow_curves, ragged_stress_grid

DATA = Path(__file__).resolve().parents[1] / "scalingrheo" / "data"
PHIS = (0.5, 0.52, 0.54, 0.55, 0.56, 0.565)

#: Central differences with relative step h have a truncation error ~ h^2 times the third
#: derivative (below 1e-8 relative for these smooth functions) and a rounding error ~ eps |f|/h,
#: which dominates where |f| is large (the jammed continuation): the check allows both.
FD_STEP = 1e-6
FD_RTOL = 1e-5


def _check_fd(analytic, fun, p: dict, name: str):
    """``analytic`` against the central difference of ``fun`` in parameter ``name``."""
    h = FD_STEP * max(abs(p[name]), 1e-3)
    up, down = dict(p), dict(p)
    up[name] += h
    down[name] -= h
    f_up, f_down = np.asarray(fun(up), dtype=float), np.asarray(fun(down), dtype=float)
    numeric = (f_up - f_down) / (2 * h)
    # ln F is a sum of terms of order max(|ln F|, 1) (ln xi, ln A, ...): each carries its rounding
    rounding = 64 * np.finfo(float).eps * np.maximum(np.maximum(np.abs(f_up), np.abs(f_down)), 1.0) / h
    scale = max(1.0, float(np.max(np.abs(numeric))))
    bad = np.abs(np.asarray(analytic) - numeric) > FD_RTOL * np.abs(numeric) + rounding + 1e-8 * scale
    assert not np.any(bad), f"d/d {name}: analytic {np.asarray(analytic)[bad]} vs numeric {numeric[bad]}"


# --------------------------------------------------------------------------------------------
# the registry
# --------------------------------------------------------------------------------------------
def test_every_form_is_found_by_name_and_owns_its_parameters():
    assert set(mp.forms("anisotropy")) == {"per_phi", "linear", "quadratic", "logistic"}
    assert set(mp.forms("perturbation")) == {None, "stretched_exp", "onset_shift", "additive_power",
                                             "additive_voltage", "additive_user", "onset_per_level"}
    assert set(mp.forms("crossover")) == {"ramaswamy", "asymptote", "wyart_cates"}
    m = ScalingModel("asymptote", "logistic", "additive_voltage")
    assert m.parameter_names == ["sigma0", "beta", "s_a", "phi0", "c_max", "phi_c", "w_c", "A", "delta"]
    with pytest.raises(ValueError, match="anisotropy must be one of"):
        ScalingModel(anisotropy="cubic")
    with pytest.raises(ValueError, match="additive_user' needs transform"):
        ScalingModel(anisotropy="linear", perturbation="additive_user")


def test_a_new_form_is_one_class():
    @mp.register
    class Constant(mp.Anisotropy):
        name = "constant_for_test"
        coefficient_names = ("c_const",)

        def default_bounds(self):
            return {"c_const": (0.0, np.inf)}

        def guess(self, ctx):
            return {"c_const": float(np.median(ctx.C))}

        def C(self, p, phi, index=None):
            return p["c_const"] + 0.0 * np.asarray(phi, dtype=float)

        def C_grad(self, p, phi, index=None):
            return {"c_const": np.ones(np.shape(phi))}

    try:
        flow = xr.load_dataset(DATA / "flow_curves_synthetic.nc")
        fit = fit_collapse(flow, ScalingModel("ramaswamy", "constant_for_test", "stretched_exp"))
        assert "c_const" in fit.params and np.isfinite(fit.chisqr)
    finally:
        del mp.REGISTRY[("anisotropy", "constant_for_test")]


# --------------------------------------------------------------------------------------------
# values against closed formulas
# --------------------------------------------------------------------------------------------
PHI = np.linspace(0.45, 0.62, 9)
P_LEVELS = np.array([0.0, 0.5, 1.0, 2.0, 3.5])


def test_anisotropy_values():
    opts = mp.PieceOptions(phis=tuple(PHI))
    p = {"c_max": 0.08, "phi_c": 0.53, "w_c": 0.02}
    logistic = mp.LogisticAnisotropy().C(p, PHI)
    np.testing.assert_allclose(logistic, 0.08 / (1 + np.exp(-(PHI - 0.53) / 0.02)), rtol=1e-14)
    np.testing.assert_allclose(mp.QuadraticAnisotropy().C({"c2": -3.0, "c1": 3.5, "c0": -0.9}, PHI),
                               -3.0 * PHI**2 + 3.5 * PHI - 0.9, rtol=1e-12)
    table = {f"C_{i}": 0.01 * (i + 1) for i in range(PHI.size)}
    np.testing.assert_array_equal(mp.PerPhiAnisotropy(opts).C(table, PHI[::-1]), 0.01 * np.arange(PHI.size, 0, -1))


def test_perturbation_values():
    p = {"s_a": 2.5, "p_a": 1.7, "k_onset": 0.3, "sigma_a0": 1.5, "alpha": 2.2}
    np.testing.assert_allclose(mp.PowerLawOnset().shift(p, P_LEVELS), 2.5 * P_LEVELS**1.7, rtol=1e-14)
    np.testing.assert_allclose(mp.VoltageEnergyOnset().shift(p, P_LEVELS), 2.5 * P_LEVELS**2, rtol=1e-14)
    np.testing.assert_allclose(mp.LinearOnsetShift().shift(p, P_LEVELS), 0.3 * P_LEVELS, rtol=1e-14)
    np.testing.assert_allclose(mp.StretchedExpPerturbation().log_g(p, P_LEVELS), -(P_LEVELS / 1.5) ** 2.2, rtol=1e-14)
    per_level = mp.PerLevelOnset(mp.PieceOptions(levels=(0.5, 1.0, 2.0, 3.5)))
    q = {"sigma_a_1": 0.1, "sigma_a_2": 0.4, "sigma_a_3": 1.6, "sigma_a_4": 4.9}
    np.testing.assert_array_equal(per_level.shift(q, P_LEVELS), [0.0, 0.1, 0.4, 1.6, 4.9])
    with pytest.raises(ValueError, match="not among the fitted levels"):
        per_level.shift(q, np.array([0.7]))
    # an additive form moves the onset: f(sigma; sigma0 + s_a V^2)
    m = ScalingModel("ramaswamy", "linear", "additive_voltage")
    sig = np.geomspace(0.01, 100, 7)
    par = {"sigma0": 0.25, "beta": 1.3, "s_a": 0.2, "phi0": 0.64, "c1": 0.3, "c0": -0.1, "F0": 0.5, "A": 0.25, "delta": 1.5, "w": 1.0}
    np.testing.assert_allclose(np.exp(m.log_f(par, sig, 2.0)), np.exp(-((0.25 + 0.2 * 4.0) / sig) ** 1.3), rtol=1e-13)
    assert np.all(m.log_g(par, 2.0) == 0.0)


def test_crossover_values():
    x = np.array([1e-6, 0.1, 0.5, 0.9, 0.999])
    asym = mp.AsymptoteCrossover().F({"A": 0.3, "delta": 1.6}, x)
    np.testing.assert_allclose(asym, 0.3 * (1 - x) ** -1.6, rtol=1e-13)
    np.testing.assert_allclose(mp.WyartCatesCrossover().F({"F0": 0.7}, x), 0.7 * (1 - x) ** -2.0, rtol=1e-13)
    F0, A, delta, w = 0.5, 0.25, 1.48, 1.2
    xi = 1 / x - 1
    xi0 = (A / F0) ** (1 / (delta - 2))
    H = np.sqrt(A * F0) * xi ** (-(delta + 2) / 2) * ((xi / xi0) ** w + (xi / xi0) ** -w) ** ((delta - 2) / (2 * w))
    np.testing.assert_allclose(mp.RamaswamyCrossover().F({"F0": F0, "A": A, "delta": delta, "w": w}, x), H / x**2, rtol=1e-11)


# --------------------------------------------------------------------------------------------
# gradients against finite differences (a parameter grid per piece)
# --------------------------------------------------------------------------------------------
GRID_LOG_SIGMA = np.log(np.geomspace(1e-3, 1e3, 13))


@pytest.mark.parametrize("beta,s0", list(itertools.product([0.4, 1.0, 2.5], [0.05, 0.25, 3.0])))
def test_onset_gradient(beta, s0):
    p = {"beta": beta, "s0": s0}
    onset = mp.StretchedOnset()
    d_s0, d = onset.log_f_grad(p, GRID_LOG_SIGMA, s0)
    fun = lambda q: onset.log_f(q, GRID_LOG_SIGMA, q["s0"])  # noqa: E731
    _check_fd(d_s0, fun, p, "s0")
    _check_fd(d["beta"], fun, p, "beta")


TRANSFORM = mp.PerturbationTransform(lambda P, u0, k: u0 * np.log1p(k * P**2), {"u0": (1.0, 0.0, np.inf), "k": (1.0, 0.0, np.inf)},
                                     label="log1p")
PERTURBATION_CASES = [
    (mp.StretchedExpPerturbation(), {"sigma_a0": 1.3, "alpha": 2.4}),
    (mp.LinearOnsetShift(), {"k_onset": 0.4}),
    (mp.PowerLawOnset(), {"s_a": 0.7, "p_a": 1.6}),
    (mp.VoltageEnergyOnset(), {"s_a": 0.7}),
    (mp.UserOnset(mp.PieceOptions(transform=TRANSFORM)), {"u0": 0.8, "k": 2.0}),
    (mp.PerLevelOnset(mp.PieceOptions(levels=(0.5, 1.0, 2.0, 3.5))),
     {"sigma_a_1": 0.1, "sigma_a_2": 0.4, "sigma_a_3": 1.6, "sigma_a_4": 4.9}),
]


@pytest.mark.parametrize("piece,p", PERTURBATION_CASES, ids=lambda c: getattr(c, "name", None) or "")
def test_perturbation_gradient(piece, p):
    assert sorted(p) == sorted(piece.parameter_names)
    for value, grad in ((piece.shift, piece.shift_grad), (piece.log_g, piece.log_g_grad)):
        g = grad(p, P_LEVELS)
        for n in g:
            _check_fd(g[n], lambda q: value(q, P_LEVELS), p, n)
        if not g:
            assert np.all(np.asarray(value(p, P_LEVELS)) == 0.0)


ANISOTROPY_CASES = [
    (mp.LinearAnisotropy(), {"c1": 0.3, "c0": -0.1}),
    (mp.QuadraticAnisotropy(), {"c2": -3.0, "c1": 3.5, "c0": -0.9}),
    (mp.LogisticAnisotropy(), {"c_max": 0.08, "phi_c": 0.53, "w_c": 0.02}),
    (mp.PerPhiAnisotropy(mp.PieceOptions(phis=tuple(PHI), smoothness=2.0)),
     {f"C_{i}": 0.02 + 0.01 * np.sin(i) ** 2 for i in range(PHI.size)}),
]


@pytest.mark.parametrize("piece,p", ANISOTROPY_CASES, ids=lambda c: getattr(c, "name", None) or "")
def test_anisotropy_gradient(piece, p):
    g = piece.C_grad(p, PHI)
    assert sorted(g) == sorted(p)
    for n in p:
        _check_fd(g[n], lambda q: piece.C(q, PHI), p, n)
        if piece.penalty(p) is not None:
            _check_fd(piece.penalty_grad(p)[n], piece.penalty, p, n)


def test_smoothness_penalty_is_the_second_difference_of_log_C():
    phis = (0.50, 0.52, 0.54, 0.56)
    piece = mp.PerPhiAnisotropy(mp.PieceOptions(phis=phis, smoothness=3.0))
    C = np.array([0.02, 0.03, 0.05, 0.06])
    rows = piece.penalty({f"C_{i}": c for i, c in enumerate(C)})
    L = np.log(C)
    np.testing.assert_allclose(rows, 3.0 * (L[2:] - 2 * L[1:-1] + L[:-2]), rtol=1e-12)   # even grid
    # ln C linear in phi (C exponential) costs nothing, on any grid
    uneven = mp.PerPhiAnisotropy(mp.PieceOptions(phis=(0.5, 0.51, 0.55, 0.56, 0.6), smoothness=5.0))
    expo = {f"C_{i}": float(np.exp(20 * phi)) for i, phi in enumerate((0.5, 0.51, 0.55, 0.56, 0.6))}
    np.testing.assert_allclose(uneven.penalty(expo), 0.0, atol=1e-12)
    assert mp.PerPhiAnisotropy(mp.PieceOptions(phis=phis)).penalty({f"C_{i}": c for i, c in enumerate(C)}) is None


CROSSOVER_CASES = [
    (mp.RamaswamyCrossover(), {"F0": 0.5, "A": 0.25, "delta": 1.48, "w": 1.0}),
    (mp.RamaswamyCrossover(), {"F0": 2.0, "A": 0.05, "delta": 2.6, "w": 3.0}),
    (mp.AsymptoteCrossover(), {"A": 0.3, "delta": 1.6}),
    (mp.WyartCatesCrossover(), {"F0": 0.7}),
]
# ln x from deep in the lubricated branch to the linear continuation beyond x_max
LX = np.concatenate([np.log(np.array([1e-8, 1e-3, 0.1, 0.5, 0.9, 0.999])), [np.log1p(-mp.X_JAM_EPS) + 0.01, 0.3]])


@pytest.mark.parametrize("piece,p", CROSSOVER_CASES, ids=lambda c: getattr(c, "name", None) or "")
def test_crossover_gradient(piece, p):
    D, dF = piece.log_F_grad(p, LX)
    assert sorted(dF) == sorted(p)
    for n in p:
        _check_fd(dF[n], lambda q: piece.log_F(q, LX), p, n)
    inside = LX < np.log(0.9995)
    _check_fd(D[inside], lambda q: piece.log_F(p, LX[inside] + q["lx"] - 1.0), {"lx": 1.0}, "lx")   # step 1e-6 in ln x
    # beyond x_max: the continuation's slope delta x_max/(1 - x_max)
    delta = p.get("delta", 2.0)
    np.testing.assert_allclose(D[-2:], delta * (1 - mp.X_JAM_EPS) / mp.X_JAM_EPS, rtol=1e-12)


# --------------------------------------------------------------------------------------------
# the generic evaluator: unchanged on the old forms, exact Jacobian on the new ones
# --------------------------------------------------------------------------------------------
def _design(flow: xr.Dataset, model: ScalingModel) -> _Design:
    phi = flow["phi"].values.astype(float)
    sa = flow["sigma_a_star"].values.astype(float) if model.perturbation is not None else None
    index = np.searchsorted(np.asarray(PHIS), np.round(phi, 9))
    y = np.log(flow["eta_r"].values)
    s = flow["eta_r_err"].values / flow["eta_r"].values
    return _Design(phi, np.log(flow["sigma_star"].values), sa, y, s, index, None, None)


def _theta(model: ScalingModel, rng) -> np.ndarray:
    base = {"sigma0": 0.25, "beta": 1.0, "sigma_a0": 125.0, "alpha": 3.2, "k_onset": 0.004, "phi0": 0.64,
            "c1": 7.51 / 25.1, "c0": -2.85 / 25.1, "c2": -0.05, "F0": 0.5, "A": 0.25, "delta": 1.48, "w": 1.0,
            "s_a": 2e-5, "p_a": 1.8, "c_max": 0.06, "phi_c": 0.5, "w_c": 0.03}
    base.update({f"C_{i}": 0.036 + 0.004 * i for i in range(len(PHIS))})
    base.update({f"sigma_a_{i}": 0.05 * i for i in range(1, 10)})
    return np.array([base[n] * (1 + 0.05 * rng.standard_normal()) for n in model.parameter_names])


OLD_FORMS = list(itertools.product(("ramaswamy", "asymptote", "wyart_cates"), ("per_phi", "linear", "quadratic"),
                                   (None, "stretched_exp", "onset_shift")))


@pytest.mark.parametrize("crossover,anisotropy,perturbation", OLD_FORMS)
def test_evaluator_matches_the_one_it_replaced(crossover, anisotropy, perturbation):
    """Same ln eta (one and many parameter vectors) and Jacobian as at eefd510, to 1e-10 relative.

    The pieces do the same floating-point operations as before; 1e-10 leaves room for a
    reordering by a compiler or BLAS without hiding a change of formula.
    """
    flow = xr.load_dataset(DATA / "flow_curves_synthetic.nc")
    model = ScalingModel(crossover, anisotropy, perturbation, phis=PHIS if anisotropy == "per_phi" else ())
    names = model.parameter_names
    d = _design(flow, model)
    new, old = _Evaluator(model, names), ReferenceEvaluator(model, names)
    rng = np.random.default_rng(7)
    thetas = np.array([_theta(model, rng) for _ in range(4)])
    jammed = thetas[0].copy()
    jammed[names.index("phi0")] = 0.5601          # some points above phi0, some beyond x_max
    thetas = np.vstack([thetas, jammed])
    np.testing.assert_allclose(new.log_eta(thetas, d), old.log_eta(thetas, d), rtol=1e-10, atol=0)
    for theta in thetas:
        np.testing.assert_allclose(new.log_eta(theta, d), old.log_eta(theta, d), rtol=1e-10, atol=0)
        np.testing.assert_allclose(new.log_eta_grad(theta, d), old.log_eta_grad(theta, d), rtol=1e-10, atol=1e-300)
        np.testing.assert_allclose(new.residual(theta, d), old.residual(theta, d), rtol=1e-10, atol=0)


NEW_FORMS = [("ramaswamy", "logistic", "stretched_exp"), ("ramaswamy", "linear", "additive_power"),
             ("asymptote", "quadratic", "additive_voltage"), ("ramaswamy", "per_phi", "onset_per_level"),
             ("wyart_cates", "linear", "additive_user")]


@pytest.mark.parametrize("crossover,anisotropy,perturbation", NEW_FORMS)
def test_evaluator_jacobian_of_new_forms(crossover, anisotropy, perturbation):
    flow = xr.load_dataset(DATA / "flow_curves_synthetic.nc")
    levels = np.unique(flow["sigma_a_star"].values)
    transform = mp.PerturbationTransform(lambda P, u0: u0 * P**1.5, {"u0": (1e-3, 0.0, np.inf)},
                                         gradient=lambda P, u0: {"u0": P**1.5})
    model = ScalingModel(crossover, anisotropy, perturbation, phis=PHIS, levels=tuple(levels), smoothness=0.7,
                         transform=transform)
    names = model.parameter_names
    d = _design(flow, model)
    ev = _Evaluator(model, names)
    theta = _theta(model, np.random.default_rng(3)) if perturbation != "additive_user" else None
    if theta is None:
        base = dict(zip(ScalingModel(crossover, anisotropy, "onset_shift").parameter_names,
                        _theta(ScalingModel(crossover, anisotropy, "onset_shift"), np.random.default_rng(3))))
        theta = np.array([base.get(n, 2e-4) for n in names])
    J = ev.residual_jacobian(theta, d)
    r0 = ev.residual(theta, d)
    assert J.shape == (r0.size, len(names))
    for j, n in enumerate(names):
        h = FD_STEP * max(abs(theta[j]), 1e-3)
        up, down = theta.copy(), theta.copy()
        up[j] += h
        down[j] -= h
        numeric = (ev.residual(up, d) - ev.residual(down, d)) / (2 * h)
        np.testing.assert_allclose(J[:, j], numeric, rtol=1e-4, atol=1e-6 * max(1.0, np.abs(numeric).max()),
                                   err_msg=f"d residual/d {n}")
    # vectorized evaluation (MCMC) agrees with one vector at a time
    many = np.vstack([theta, theta * 1.01])
    np.testing.assert_allclose(ev.log_eta(many, d)[1], ev.log_eta(theta * 1.01, d), rtol=1e-13)


# --------------------------------------------------------------------------------------------
# fits with the new forms, and serialisation
# --------------------------------------------------------------------------------------------
def _voltage_data(noise=0.0):
    """Flow curves at 4 voltages with sigma*_total = sigma0 + s_a V^2 (whole curves at each V)."""
    model = ScalingModel("ramaswamy", "linear", "additive_voltage")
    truth = {"sigma0": 0.25, "beta": 1.0, "s_a": 0.01, "phi0": 0.64, "c1": 7.51 / 25.1, "c0": -2.85 / 25.1,
             "F0": 0.5, "A": 0.25, "delta": 1.48, "w": 1.0}
    phis = (0.50, 0.52, 0.54, 0.55, 0.56)
    grids = ragged_stress_grid(phis, 14, 0.02, 60.0, seed=1)
    sets = [make_flow_curves(truth, model, phis=phis, sigma_star=grids, sigma_a_star=[v], active_sigma_star=grids[0],
                             noise=noise, seed=2 + i) for i, v in enumerate((2.0, 4.0, 6.0))]
    passive = sets[0].isel(point=sets[0]["sigma_a_star"].values == 0)
    active = [s.isel(point=s["sigma_a_star"].values > 0) for s in sets]
    flow = xr.concat([passive, *active], dim="point")
    flow.attrs = sets[0].attrs
    return model, truth, flow


def _near(truth: dict, spread: float = 0.1, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    return {k: v * (1 + spread * rng.standard_normal()) for k, v in truth.items()}


# Noise-free data generated by the form itself: from a start within ~10 % of the truth the
# optimum is the truth up to the optimizer's tolerances (ftol = xtol = 1e-8), so 1e-5 relative is
# loose. (From the data-derived default start these data, which stay far from x_c, do not fix A
# and delta: that is the identifiability question, not the form's.)
RECOVER = 1e-5


def test_additive_voltage_fit_recovers_the_truth_where_g_cannot_fit():
    model, truth, flow = _voltage_data(noise=0.0)
    fit = fit_collapse(flow, model, initial=_near(truth), fixed={"w": 1.0})
    for n in ("sigma0", "beta", "s_a", "phi0", "delta", "c1", "c0"):
        assert fit.params[n] == pytest.approx(truth[n], rel=RECOVER), n
    # the multiplicative g cannot make an onset that moves with V: its best chi-square stays
    # far above the additive one (which is zero up to rounding)
    mult = fit_collapse(flow, ScalingModel("ramaswamy", "linear", "stretched_exp"), fixed={"w": 1.0, "delta": 1.48})
    assert mult.chisqr > 1e-3 > 1e6 * fit.chisqr


def test_power_law_onset_finds_the_exponent_two():
    model, truth, flow = _voltage_data(noise=0.0)
    start = {**truth, "s_a": truth["s_a"] * 1.2, "p_a": 1.8}
    start.pop("w")
    fit = fit_collapse(flow, ScalingModel("ramaswamy", "linear", "additive_power"), initial=start, fixed={"w": 1.0})
    assert fit.params["p_a"] == pytest.approx(2.0, rel=RECOVER)
    assert fit.params["s_a"] == pytest.approx(truth["s_a"], rel=10 * RECOVER)


def test_onset_per_level_reads_the_onset_off_the_data():
    model, truth, flow = _voltage_data(noise=0.0)
    start = {k: v for k, v in truth.items() if k not in ("s_a", "w")}
    start.update({f"sigma_a_{i}": 1.2 * truth["s_a"] * v**2 for i, v in enumerate((2.0, 4.0, 6.0), start=1)})
    fit = fit_collapse(flow, ScalingModel("ramaswamy", "linear", "onset_per_level"), initial=start, fixed={"w": 1.0})
    assert fit.model.levels == (2.0, 4.0, 6.0)
    for i, v in enumerate(fit.model.levels, start=1):
        assert fit.params[f"sigma_a_{i}"] == pytest.approx(truth["s_a"] * v**2, rel=10 * RECOVER)
    again, _ = model_from_result(fit.to_dataset())
    assert again == fit.model


def test_smooth_per_phi_fit_adds_penalty_rows():
    flow = xr.load_dataset(DATA / "flow_curves_synthetic.nc")
    free = fit_collapse(flow, fixed={"w": 1.0})
    smooth = fit_collapse(flow, ScalingModel("ramaswamy", "per_phi", "stretched_exp", phis=PHIS, smoothness=30.0), fixed={"w": 1.0})
    L = lambda f: np.log([f.params[f"C_{i}"] for i in range(len(PHIS))])  # noqa: E731
    rough = lambda L: np.sum(np.diff(L, 2) ** 2)  # noqa: E731
    assert rough(L(smooth)) < rough(L(free))
    assert smooth.n_data == free.n_data + len(PHIS) - 2


def test_logistic_fit_runs_and_round_trips():
    flow = xr.load_dataset(DATA / "flow_curves_synthetic.nc")
    fit = fit_collapse(flow, anisotropy="logistic", fixed={"w": 1.0})
    assert {"c_max", "phi_c", "w_c"} <= set(fit.params) and np.isfinite(fit.chisqr)
    C = fit.model.C(fit.params, np.asarray(PHIS))
    assert np.all(C > 0) and np.all(C <= fit.params["c_max"])
    again, values = model_from_result(fit.to_dataset())
    assert again == fit.model and values == pytest.approx(fit.params)


def test_json_of_old_files_and_of_user_functions():
    old = json.dumps({"crossover": "ramaswamy", "anisotropy": "per_phi", "perturbation": "stretched_exp",
                      "phis": [0.5, 0.52], "x_c_gauge": 1.0})
    model = ScalingModel.from_json(old)
    assert model.levels == () and model.smoothness == 0.0 and model.phis == (0.5, 0.52)
    smooth = ScalingModel("asymptote", "per_phi", "onset_per_level", phis=(0.5, 0.52, 0.54), levels=(1.0, 2.0), smoothness=2.0)
    assert ScalingModel.from_json(smooth.to_json()) == smooth
    user = ScalingModel("ramaswamy", "linear", "additive_user", transform=TRANSFORM)
    text = user.to_json()
    assert json.loads(text)["transform"]["label"] == "log1p"
    with pytest.raises(ValueError, match="user function .*'log1p'.* JSON cannot store"):
        ScalingModel.from_json(text)
    assert ScalingModel.from_json(text, transform=TRANSFORM).parameter_names == user.parameter_names


def test_gauge_scales_only_the_amplitude_of_a_logistic_C():
    from scalingrheo.models import to_gauge
    m = ScalingModel("ramaswamy", "logistic", None)
    p = {"sigma0": 0.25, "beta": 1.0, "phi0": 0.64, "c_max": 0.06, "phi_c": 0.5, "w_c": 0.03,
         "F0": 0.5, "A": 0.25, "delta": 1.48, "w": 1.0}
    q = to_gauge(p, m, 25.0)
    assert q["c_max"] == pytest.approx(1.5) and q["phi_c"] == 0.5 and q["w_c"] == 0.03


# --------------------------------------------------------------------------------------------
# the comparison
# --------------------------------------------------------------------------------------------
def test_form_specs_name_models():
    from scalingrheo.comparison import parse_form

    base = ScalingModel("ramaswamy", "per_phi", "stretched_exp", phis=PHIS)
    assert parse_form("logistic", base).anisotropy == "logistic"
    m = parse_form("anisotropy=linear, perturbation=additive_voltage, crossover=asymptote", base)
    assert (m.crossover, m.anisotropy, m.perturbation) == ("asymptote", "linear", "additive_voltage")
    assert parse_form("per_phi,smoothness=2", base).smoothness == 2.0
    assert parse_form("none", base).perturbation is None
    with pytest.raises(ValueError, match="'cubic' is not a form name"):
        parse_form("cubic", base)
    with pytest.raises(ValueError, match="form key 'colour' unknown"):
        parse_form("colour=red", base)


def test_compare_table_and_cli(tmp_path, capsys):
    from scalingrheo.cli import main
    from scalingrheo.comparison import _identifiability

    out = tmp_path / "compare.csv"
    code = main(["compare", str(DATA / "flow_curves_synthetic.nc"), "--forms", "linear", "quadratic",
                 "--fix", "w=1", "--csv", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "ramaswamy/linear/stretched_exp" in printed and "lowest BIC" in printed
    import pandas as pd

    table = pd.read_csv(out, index_col=0)
    assert list(table.index) == ["ramaswamy/linear/stretched_exp", "ramaswamy/quadratic/stretched_exp"]
    assert list(table["n_parameters"]) == [10, 11]          # w fixed in both
    # the statistics follow from chi-square, n and k by their definitions
    n, k, chi2 = table["n_data"], table["n_parameters"], table["chisqr"]
    np.testing.assert_allclose(table["bic"], n * np.log(chi2 / n) + k * np.log(n), rtol=1e-9)
    np.testing.assert_allclose(table["redchi"], chi2 / (n - k), rtol=1e-9)
    # quadratic contains linear (c2 = 0): its chi-square cannot be higher at the optimum, up to
    # the optimizer's tolerance (ftol = 1e-8 relative)
    assert chi2.iloc[1] <= chi2.iloc[0] * (1 + 1e-6)
    # the identifiability hook reads a fit's verdicts once fits have them
    fit_with_verdicts = type("Fit", (), {"verdicts": {"phi0": "determined", "w": "not_determined", "A": "not_determined"}})()
    assert _identifiability(fit_with_verdicts) == "not_determined: w, A"
    assert _identifiability(object()) == ""
    # a bad form is one line and exit code 2
    assert main(["compare", str(DATA / "flow_curves_synthetic.nc"), "--forms", "cubic"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'cubic' is not a form name" in err[0]


@given(F0=st.floats(0.05, 20), A=st.floats(0.01, 20), delta=st.floats(0.5, 6.0), w=st.floats(0.2, 8.0),
       x=st.floats(1e-6, 0.999))
@settings(max_examples=80, deadline=None)
def test_ramaswamy_gradient_anywhere(F0, A, delta, w, x):
    """The crossover's gradient over its whole parameter box (delta = 2 itself is nudged, so stay 0.02 off)."""
    if abs(delta - 2.0) < 0.02:
        delta += 0.05
    piece, p = mp.RamaswamyCrossover(), {"F0": F0, "A": A, "delta": delta, "w": w}
    lx = np.array([np.log(x)])
    D, dF = piece.log_F_grad(p, lx)
    for n in p:
        _check_fd(dF[n], lambda q: piece.log_F(q, lx), p, n)
    _check_fd(D, lambda q: piece.log_F(p, lx + q["lx"] - 1.0), {"lx": 1.0}, "lx")   # a step of 1e-6 in ln x


def test_compare_passes_on_warnings_with_the_form(capsys, tmp_path):
    from scalingrheo.cli import main

    flow = xr.load_dataset(DATA / "flow_curves_synthetic.nc")
    thin = flow.isel(point=np.flatnonzero((flow["phi"].values != 0.5) | (flow["sigma_star"].values < 0.1)))
    thin.to_netcdf(tmp_path / "thin.nc")
    assert main(["compare", str(tmp_path / "thin.nc"), "--forms", "linear", "--fix", "w=1"]) == 0
    err = capsys.readouterr().err
    assert "warning: ramaswamy/linear/stretched_exp: volume fraction(s) [0.5] have fewer than 3 selected points" in err
    assert "Warning" not in err                       # no Python category or source location
