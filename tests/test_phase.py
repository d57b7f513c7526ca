"""Phase diagrams: phi_J (closed form vs root finder), the DST boundary vs finite differences, regions."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from hypothesis import given, settings
from hypothesis import strategies as st

from exact_collapse import exact_result
from scalingrheo.models import ScalingModel
from scalingrheo.phase import (BAND_QUANTILES, DST, DST_POSSIBLE, ISOTROPIC_JAMMING, SHEAR_JAMMING, CONTINUOUS,
                               InterpolatedAnisotropy, JammedIslandWarning, PhaseDiagramError, bisect, dln_eta_dln_sigma,
                               dln_F_dln_x, dst_boundary, ensemble_bands, ensemble_from_covariance, false_position,
                               monotone_brackets, paper_model, phase_diagram, phi_at_x, phi_J, phi_mu)

LINEAR = ScalingModel("ramaswamy", "linear", "stretched_exp")


def linear_params(**over):
    """Paper-like parameters in the x_c = 1 gauge (phi_mu = 0.58, phi0 = 0.64)."""
    x_c = (7.51 * 0.58 - 2.85) / 0.06
    p = {"sigma0": 0.25, "beta": 1.0, "sigma_a0": 125.0, "alpha": 3.2, "phi0": 0.64, "c1": 7.51 / x_c,
         "c0": -2.85 / x_c, "F0": 0.5, "A": 0.25, "delta": 1.48, "w": 1.0}
    p.update(over)
    return p


def fd_slope(model, params, phi, sigma, sigma_a, h=1e-5):
    """Central finite difference of ln eta_r in ln sigma, from the model's own eta_r."""
    up = model.eta_r(params, phi, sigma * np.exp(h), sigma_a)
    down = model.eta_r(params, phi, sigma * np.exp(-h), sigma_a)
    return (np.log(up) - np.log(down)) / (2 * h)


# --------------------------------------------------------------------------------------------
# phi_J
# --------------------------------------------------------------------------------------------
@settings(max_examples=80, deadline=None)
@given(phi0=st.floats(0.6, 0.7), phi_mu_gap=st.floats(0.01, 0.1), c1=st.floats(0.05, 2.0),
       sigma0=st.floats(0.01, 10), beta=st.floats(0.3, 3), sigma_a0=st.floats(10, 500), alpha=st.floats(0.5, 4),
       log_sigma=st.floats(-4, 4), sigma_a=st.floats(0, 400))
def test_closed_form_phi_J_equals_root_finder(phi0, phi_mu_gap, c1, sigma0, beta, sigma_a0, alpha, log_sigma, sigma_a):
    phi_m = phi0 - phi_mu_gap
    c0 = phi_mu_gap - c1 * phi_m          # so that C(phi_mu) = phi0 - phi_mu: x = 1 at phi_mu, f = g = 1
    p = {"sigma0": sigma0, "beta": beta, "sigma_a0": sigma_a0, "alpha": alpha, "phi0": phi0, "c1": c1, "c0": c0,
         "F0": 1.0, "A": 1.0, "delta": 1.5, "w": 1.0}
    sigma = 10.0**log_sigma
    closed = phi_J(LINEAR, p, sigma, sigma_a, method="closed_form")
    root = phi_J(LINEAR, p, sigma, sigma_a, method="bisection", phi_min=0.0)
    assert closed == pytest.approx(root, abs=1e-11)
    assert phi_m - 1e-12 <= closed <= phi0 + 1e-12
    assert phi_mu(LINEAR, p) == pytest.approx(phi_m, abs=1e-12)


def test_phi_J_paper_formula_in_the_paper_gauge():
    """The paper's Eq. 0 with x_c = 25.1, c1 = 7.51, c0 = -2.85, evaluated by hand."""
    model, p, x_c = paper_model()
    sigma, sa = np.array([0.1, 1.0, 10.0]), 150.0
    fg = np.exp(-0.25 / sigma) * np.exp(-(sa / 125.0) ** 3.2)
    expected = (x_c * 0.64 + 2.85 * fg) / (x_c + 7.51 * fg)
    np.testing.assert_allclose(phi_J(model, p, sigma, sa), expected, rtol=1e-13)
    assert x_c == pytest.approx(25.0967, abs=1e-3)
    assert phi_mu(model, p) == pytest.approx(0.58, abs=1e-12)


def test_per_phi_C_on_a_line_gives_the_linear_phi_J():
    p_lin = linear_params()
    phis = (0.50, 0.52, 0.54, 0.56)
    per_phi = ScalingModel("ramaswamy", "per_phi", "stretched_exp", phis=phis)
    p_pp = {k: v for k, v in p_lin.items() if k not in ("c1", "c0")}
    p_pp.update({f"C_{i}": p_lin["c1"] * q + p_lin["c0"] for i, q in enumerate(phis)})
    sigma = np.logspace(-2, 2, 50)
    np.testing.assert_allclose(phi_J(per_phi, p_pp, sigma, 30.0), phi_J(LINEAR, p_lin, sigma, 30.0), atol=1e-11)


def test_interpolated_anisotropy_is_smooth_and_extrapolates_with_the_fitted_slope():
    phis = np.array([0.50, 0.52, 0.54, 0.56])
    C = np.array([0.030, 0.036, 0.041, 0.047])
    interp = InterpolatedAnisotropy(phis, C)
    np.testing.assert_allclose(interp(phis), C, rtol=1e-14)
    slope = np.polyfit(phis, C, 1)[0]
    assert interp(0.60) == pytest.approx(C[-1] + slope * 0.04, rel=1e-12)
    assert interp(0.45) == pytest.approx(C[0] - slope * 0.05, rel=1e-12)
    grid = np.linspace(0.50, 0.56, 601)
    assert np.all(np.diff(interp(grid)) > 0)   # PCHIP keeps monotone data monotone


def test_phi_J_per_phi_solves_x_equals_one():
    phis = (0.50, 0.52, 0.54, 0.56)
    model = ScalingModel("asymptote", "per_phi", None, phis=phis)
    p = {"sigma0": 0.3, "beta": 1.2, "phi0": 0.65, "C_0": 0.030, "C_1": 0.037, "C_2": 0.040, "C_3": 0.047,
         "A": 1.0, "delta": 1.6}
    sigma = np.logspace(-2, 3, 40)
    root = phi_J(model, p, sigma)
    interp = InterpolatedAnisotropy(phis, [p[f"C_{i}"] for i in range(4)])
    f = np.exp(-(p["sigma0"] / sigma) ** p["beta"])
    # f C(phi_J) = phi0 - phi_J to rounding (x itself is ill-conditioned where phi0 - phi_J ~ 1e-16)
    np.testing.assert_allclose(f * interp(root), p["phi0"] - root, rtol=1e-9, atol=1e-15)
    assert np.all(np.diff(root) <= 0) and root[-1] > 0.55     # phi_J falls with stress, towards phi_mu


def test_phi_at_x_hits_any_target_x():
    p = linear_params()
    sigma = np.logspace(-1, 2, 7)[:, None]
    target = np.array([0.1, 0.5, 0.9])[None, :]
    for method in ("closed_form", "bisection"):
        phi = phi_at_x(LINEAR, p, target, sigma, 20.0, method=method)
        assert phi.shape == (7, 3)
        np.testing.assert_allclose(LINEAR.x(p, phi, sigma, 20.0), np.broadcast_to(target, phi.shape), rtol=1e-9)
    with pytest.raises(ValueError, match="linear"):
        phi_at_x(ScalingModel("ramaswamy", "quadratic", None), {"phi0": 0.64, "sigma0": 1, "beta": 1, "c2": 0, "c1": 1, "c0": 0},
                 1.0, 1.0, method="closed_form")


def test_bisect_on_arrays_and_missing_brackets():
    targets = np.array([0.1, 0.5, 2.0])
    roots = bisect(lambda z: z**2 - targets, np.zeros(3), np.array([1.0, 1.0, 1.0]))
    np.testing.assert_allclose(roots[:2], np.sqrt(targets[:2]), atol=1e-12)
    assert np.isnan(roots[2])          # no sign change in [0, 1]


# --------------------------------------------------------------------------------------------
# d ln F/d ln x and the DST boundary
# --------------------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(x=st.floats(1e-4, 1 - 1e-4), F0=st.floats(0.05, 5), A=st.floats(0.01, 5), delta=st.floats(1.05, 3.5),
       w=st.floats(0.3, 3), crossover=st.sampled_from(["ramaswamy", "asymptote", "wyart_cates"]))
def test_dln_F_dln_x_matches_finite_difference(x, F0, A, delta, w, crossover):
    if abs(delta - 2.0) < 1e-3:
        delta += 0.01
    model = ScalingModel(crossover, "linear", None)
    p = {"F0": F0, "A": A, "delta": delta, "w": w}
    h = 1e-6 * min(1.0, (1 - x) / x)
    xs = np.array([x * np.exp(h), x * np.exp(-h)])
    fd = np.diff(np.log(model.F(p, xs)))[0] / (-2 * h)
    assert dln_F_dln_x(model, p, x) == pytest.approx(float(fd), rel=1e-5, abs=1e-7)


def test_dln_F_dln_x_edges():
    model = LINEAR
    p = linear_params()
    assert dln_F_dln_x(model, p, 0.0) == 0.0
    assert dln_F_dln_x(model, p, 1.0) == np.inf
    assert dln_F_dln_x(model, p, 1e-12) == pytest.approx(0.0, abs=1e-10)


@pytest.mark.parametrize("crossover,over", [
    ("ramaswamy", {}),
    ("asymptote", {}),
    ("ramaswamy", {"F0": 2.0, "A": 0.05, "w": 0.5}),     # F(x) not monotone: d ln F/d ln x dips below 0
    ("wyart_cates", {}),
])
@pytest.mark.parametrize("sigma_a", [0.0, 100.0])
def test_dst_boundary_is_where_the_finite_difference_slope_crosses_one(crossover, over, sigma_a):
    model = ScalingModel(crossover, "linear", "stretched_exp")
    p = linear_params(**over)
    sigma = np.logspace(-1.5, 1.5, 40)
    boundary = dst_boundary(model, p, sigma, sigma_a)
    top = phi_J(model, p, sigma, sigma_a)
    inside = boundary < top - 1e-6
    assert inside.sum() > 30
    s, b, t = sigma[inside], boundary[inside], top[inside]
    np.testing.assert_allclose(fd_slope(model, p, b, s, sigma_a), 1.0, atol=2e-5)
    # just above the boundary (towards phi_J) it is DST, just below it is not
    eps = 1e-4 * (t - b)
    assert np.all(fd_slope(model, p, b + eps, s, sigma_a) > 1.0)
    assert np.all(fd_slope(model, p, b - eps, s, sigma_a) < 1.0)
    # and the analytic slope agrees with the finite difference everywhere in between
    mid = 0.5 * (b + t)
    np.testing.assert_allclose(dln_eta_dln_sigma(model, p, mid, s, sigma_a), fd_slope(model, p, mid, s, sigma_a), rtol=1e-4)


def test_dst_boundary_at_many_phis_from_a_stress_scan():
    """Fix phi, scan sigma with finite differences, find where the slope first exceeds 1."""
    model = LINEAR
    p = linear_params()
    sigma = np.logspace(-2, 2, 20001)
    for phi in np.linspace(0.585, 0.635, 11):
        slope = fd_slope(model, p, np.full(sigma.shape, phi), sigma, 0.0)
        above = np.flatnonzero(slope > 1.0)
        assert above.size
        i = above[0]
        # interpolate the crossing in ln sigma, then the boundary at that stress must be this phi
        t = (1.0 - slope[i - 1]) / (slope[i] - slope[i - 1])
        s_cross = np.exp(np.log(sigma[i - 1]) + t * (np.log(sigma[i]) - np.log(sigma[i - 1])))
        assert dst_boundary(model, p, s_cross, 0.0) == pytest.approx(phi, abs=2e-5)


def test_asymptote_boundary_formula():
    """delta x/(1 - x) beta (sigma0/sigma)^beta = 1 on the asymptote line (the paper's Eq. 3, sign fixed)."""
    model = LINEAR
    p = linear_params(beta=1.3)
    sigma = np.logspace(-1, 1, 30)
    phi = dst_boundary(model, p, sigma, 50.0, asymptote=True)
    x = model.x(p, phi, sigma, 50.0)
    lhs = p["delta"] * x / (1 - x) * p["beta"] * (p["sigma0"] / sigma) ** p["beta"]
    np.testing.assert_allclose(lhs, 1.0, rtol=1e-9)


def test_onset_shift_perturbation():
    """sigma0 -> sigma0 + k sigma_a: phi_J and the DST boundary equal those of the shifted model."""
    shifted = ScalingModel("ramaswamy", "linear", "onset_shift")
    plain = ScalingModel("ramaswamy", "linear", None)
    p = linear_params(k_onset=0.002)
    sigma = np.logspace(-1, 1, 25)
    p_equiv = dict(p, sigma0=p["sigma0"] + 0.002 * 80.0)
    np.testing.assert_allclose(phi_J(shifted, p, sigma, 80.0), phi_J(plain, p_equiv, sigma), atol=1e-13)
    np.testing.assert_allclose(dst_boundary(shifted, p, sigma, 80.0), dst_boundary(plain, p_equiv, sigma), atol=1e-12)
    b = dst_boundary(shifted, p, sigma, 80.0)
    ok = b < phi_J(shifted, p, sigma, 80.0) - 1e-6
    np.testing.assert_allclose(fd_slope(shifted, p, b[ok], sigma[ok], 80.0), 1.0, atol=2e-5)


# --------------------------------------------------------------------------------------------
# regions
# --------------------------------------------------------------------------------------------
def test_region_codes_on_known_points():
    model, p, x_c = paper_model()
    sigma = np.array([0.01, 0.2, 1.0, 100.0])
    phi = np.array([0.50, 0.575, 0.60, 0.62, 0.639, 0.65])
    diagram = phase_diagram((model, p), 0.0, sigma_star=sigma, phi=phi)
    codes = diagram.regions.sel(sigma_a_star=0.0).values
    # independent reference: the paper's Eq. 0 and the asymptote inequality, by hand, paper gauge
    f = np.exp(-0.25 / sigma)[:, None]
    C = 7.51 * phi - 2.85
    x = f * C / (0.64 - phi)
    phiJ = (x_c * 0.64 + 2.85 * f) / (x_c + 7.51 * f)
    dst = 1.48 * x / (x_c - x) * (0.25 / sigma)[:, None] > 1
    expected = np.where(phi >= 0.64, ISOTROPIC_JAMMING,
                        np.where(phi >= phiJ, SHEAR_JAMMING, np.where(dst, DST, CONTINUOUS)))
    np.testing.assert_array_equal(codes, expected)
    assert {CONTINUOUS, DST, SHEAR_JAMMING, ISOTROPIC_JAMMING} <= set(np.unique(codes))


def test_region_boundaries_match_the_lines():
    model, p, _ = paper_model()
    diagram = phase_diagram((model, p), [0.0, 150.0], grid=300)
    phi = diagram.regions["phi"].values
    for i in range(2):
        codes = diagram.regions.isel(sigma_a_star=i).values
        line_J = diagram.lines["phi_J"].isel(sigma_a_star=i).values
        line_D = diagram.lines["phi_dst"].isel(sigma_a_star=i).values
        below_phi0 = phi[None, :] < p["phi0"]
        assert np.array_equal(codes == SHEAR_JAMMING, below_phi0 & (phi[None, :] >= line_J[:, None]))
        dst_expected = (phi[None, :] > line_D[:, None]) & (phi[None, :] < line_J[:, None])
        assert np.array_equal(codes == DST, dst_expected)


def test_paper_phase_diagram_shrinks_with_activity_but_does_not_vanish():
    model, p, _ = paper_model()
    diagram = phase_diagram((model, p), [0.0, 150.0], grid=200)
    frac = diagram.fractions()
    for name in ("shear jamming", "discontinuous shear thickening"):
        assert 0 < frac.loc[150.0, name] < frac.loc[0.0, name]
    assert frac.loc[0.0, "isotropic jamming"] == frac.loc[150.0, "isotropic jamming"]
    # phi_J at large stress moves from phi_mu = 0.58 to about 0.628 under sigma_a* = 150
    g = np.exp(-(150 / 125) ** 3.2)
    x_c = p["x_c"]
    assert diagram.lines["phi_J"].sel(sigma_a_star=150.0).values[-1] == pytest.approx(
        (x_c * 0.64 + 2.85 * g) / (x_c + 7.51 * g), abs=1e-4)


def test_hard_cases_g_to_zero_sigma_limits_and_phi0():
    model, p, _ = paper_model()
    # g -> 0: no frictional contacts at all, only isotropic jamming remains
    d = phase_diagram((model, p), 1e4, grid=50)
    assert set(np.unique(d.regions.values)) == {CONTINUOUS, ISOTROPIC_JAMMING}
    np.testing.assert_allclose(d.lines["phi_J"].values, p["phi0"])
    # sigma -> 0: f -> 0; sigma = inf: f = 1, phi_J = phi_mu and no DST (d ln f/d ln sigma = 0)
    sigma = np.array([0.0, 1e-300, np.inf])
    np.testing.assert_allclose(phi_J(model, p, sigma, 0.0), [0.64, 0.64, 0.58], atol=1e-12)
    slope = dln_eta_dln_sigma(model, p, 0.6, sigma, 0.0)
    assert np.all(np.isfinite(slope[:2])) and np.all(slope[:2] == 0.0)
    assert slope[2] == 0.0
    assert np.all(np.isfinite(dst_boundary(model, p, sigma, 0.0)))
    # phi at phi0 is isotropically jammed at every stress
    d = phase_diagram((model, p), 0.0, sigma_star=np.logspace(-3, 3, 7), phi=np.array([0.6, 0.64]))
    assert np.all(d.regions.values[0, :, 1] == ISOTROPIC_JAMMING)
    assert np.all(np.isinf(dln_eta_dln_sigma(model, p, 0.64, np.logspace(-1, 1, 3), 0.0)))


def test_no_perturbation_axis_refuses_nonzero_sigma_a():
    model = ScalingModel("ramaswamy", "linear", None)
    p = {k: v for k, v in linear_params().items() if k not in ("sigma_a0", "alpha")}
    d = phase_diagram((model, p), 0.0, grid=20)
    assert d.regions.shape == (1, 20, 20)
    with pytest.raises(ValueError, match="no perturbation axis"):
        phase_diagram((model, p), [0.0, 150.0], grid=20)
    with pytest.raises(ValueError, match="no perturbation axis"):
        phi_J(model, p, 1.0, 150.0)


def test_from_a_collapse_result_dataset(tmp_path):
    phis = (0.50, 0.52, 0.54, 0.56)
    model = ScalingModel("ramaswamy", "per_phi", "stretched_exp", phis=phis)
    lin = linear_params()
    p = {k: v for k, v in lin.items() if k not in ("c1", "c0")}
    p.update({f"C_{i}": lin["c1"] * q + lin["c0"] for i, q in enumerate(phis)})
    phi = np.repeat(phis, 5)
    sigma = np.tile(np.logspace(-2, 1, 5), 4)
    ds = exact_result(model, p, phi, sigma, np.zeros(phi.size), x_c=25.1)
    d = phase_diagram(ds, [0.0, 150.0], grid=60)
    assert d.x_c == 25.1
    assert "PCHIP" in d.anisotropy_note
    assert d.phi_mu == pytest.approx(0.58, abs=1e-9)
    out = d.to_dataset()
    path = tmp_path / "phase.nc"
    out.to_netcdf(path, engine="h5netcdf")
    back = xr.load_dataset(path, engine="h5netcdf")
    np.testing.assert_array_equal(back["regions"].values, d.regions.values)
    assert "shear_jamming" in back["regions"].attrs["flag_meanings"]
    with pytest.raises(ValueError):
        d.regions.values[0, 0, 0] = 3
    frame = d.lines_frame()
    assert list(frame.columns[:2]) == ["sigma_a_star", "sigma_star"] and len(frame) == 120


def test_dimensional_data_keep_their_names_and_units(tmp_path):
    """A fit of sigma in Pa gives a diagram over sigma (Pa), not a mislabelled sigma*."""
    model = ScalingModel("asymptote", "linear", None)
    p = {"sigma0": 2.0, "beta": 1.0, "phi0": 0.64, "c1": 0.3, "c0": -0.1, "A": 1.0, "delta": 1.5}
    phi = np.repeat([0.50, 0.52, 0.54], 4)
    sigma = np.tile([0.5, 2.0, 8.0, 30.0], 3)
    ds = exact_result(model, p, phi, sigma, stress_name="sigma")
    d = phase_diagram(ds, 0.0, grid=30)
    assert d.stress_name == "sigma" and d.regions.dims == ("sigma_a_star", "sigma", "phi")
    assert d.regions["sigma"].attrs["units"] == "Pa"
    assert d.stress.min() == pytest.approx(0.02) and d.stress.max() == pytest.approx(2000.0)
    ax = d.plot()
    assert ax.get_ylabel() == r"$\sigma$ [Pa]"          # the units as every figure writes them (axis_label)
    import matplotlib.pyplot as plt

    plt.close(ax.figure)
    assert list(d.lines_frame().columns[:2]) == ["sigma_a_star", "sigma"]


def test_closed_form_phi_J_at_tiny_f_is_phi0_not_nan():
    """f g ~ 1e-16: the closed form lands a few ulp above phi0 and must still give phi0 (found by hypothesis)."""
    phi0, gap, c1 = 0.625, 0.0625, 2.0
    p = {"sigma0": 4.25, "beta": 2.50390625, "sigma_a0": 10.0, "alpha": 1.0, "phi0": phi0, "c1": c1,
         "c0": gap - c1 * (phi0 - gap), "A": 0.3, "delta": 1.5}
    closed = phi_J(LINEAR, p, 1.0, 0.0, method="closed_form")
    root = phi_J(LINEAR, p, 1.0, 0.0, method="bisection", phi_min=0.0)
    assert np.isfinite(closed)
    assert closed == pytest.approx(root, abs=1e-11)
    assert closed <= phi0


# --------------------------------------------------------------------------------------------
# dst_boundary without an (n, grid) table
# --------------------------------------------------------------------------------------------
def _x_edge_by_table(model, params, k):
    """The former implementation, kept as the oracle: an (n, 4001) table of D k <= 1 on the x grid,
    the last True from x -> 1 down, then bisection to 1e-15 in its cell."""
    x_grid = 1.0 / (1.0 + np.logspace(10, -10, 4001))
    D = dln_F_dln_x(model, params, x_grid)
    with np.errstate(invalid="ignore"):
        below = D[None, :] * k[:, None] <= 1.0
    rev = below[:, ::-1]
    has = rev.any(axis=1)
    j = np.minimum(x_grid.size - 1 - np.argmax(rev, axis=1), x_grid.size - 2)
    lo, hi = x_grid[j], x_grid[j + 1]
    edge = bisect(lambda x: dln_F_dln_x(model, params, x) * k - 1.0, lo, hi, tol=1e-15)
    edge = np.where(np.isnan(edge), hi, edge)
    edge = np.where(has, edge, x_grid[0])
    return np.where(k == 0, 1.0, edge)


@pytest.mark.parametrize("over", [{}, {"A": 0.02, "w": 8.0}, {"w": 50.0, "delta": 3.0}, {"w": 0.01}, {"F0": 0.05, "A": 2.0}])
def test_dst_boundary_agrees_with_the_table_implementation(over):
    """The O(n) edge search (suffix minimum + regula falsi in ln xi) against the (n, 4001)-table
    oracle, on stresses spanning f ~ 1e-100 to f ~ 1. Both refine to ~1e-15 in x; the tolerance
    1e-12 leaves room for the different stopping rules (the new one stops at 1e-13 in ln xi), and
    phi inherits it through phi_at_x (|d phi/d x| < 1 here)."""
    p = linear_params(**over)
    sigma = np.logspace(-3, 3, 2000)
    k = -p["beta"] * LINEAR.log_f(p, sigma, 150.0)
    from scalingrheo.phase import _x_dst_edge

    new = _x_dst_edge(LINEAR, p, k, False)
    old = _x_edge_by_table(LINEAR, p, k)
    np.testing.assert_allclose(new, old, rtol=0, atol=1e-12)
    phi_old = phi_at_x(LINEAR, p, old, sigma, 150.0)
    np.testing.assert_allclose(dst_boundary(LINEAR, p, sigma, 150.0), phi_old, rtol=0, atol=1e-12)


def test_false_position_finds_roots_to_the_last_float():
    roots = np.array([0.1, 0.3333, 0.5, 0.999999])
    lo, hi = np.zeros(4), np.ones(4)
    got = false_position(lambda x, r: np.tanh(20 * (x - r)), lo, hi, (roots,), tol=0.0)
    np.testing.assert_allclose(got, roots, rtol=0, atol=4e-16)             # a few ulp of 1
    # a root within an ulp of an end, no sign change, exact zeros at the ends
    near = false_position(lambda x: 1e-30 - (1.0 - x), np.zeros(1), np.ones(1), tol=0.0)
    assert 1.0 - near[0] <= 2.3e-16
    assert np.isnan(false_position(lambda x: x + 1.0, np.zeros(1), np.ones(1)))[0]
    assert false_position(lambda x: x, np.zeros(1), np.ones(1))[0] == 0.0


# --------------------------------------------------------------------------------------------
# every root of x = x_c
# --------------------------------------------------------------------------------------------
QUADRATIC = ScalingModel("asymptote", "quadratic", None)


def island_params(r1=0.55, r2=0.60, a=4.0):
    """Quadratic C with C(phi) - (phi0 - phi) = -a (phi - r1)(phi - r2): at f = 1, x = 1 exactly at
    r1 and r2, x > 1 between them and x < 1 above r2 up to phi0 (C(phi0) < 0): a jammed island."""
    phi0 = 0.64
    return {"sigma0": 0.25, "beta": 1.0, "phi0": phi0, "c2": -a, "c1": -1.0 + a * (r1 + r2), "c0": phi0 - a * r1 * r2,
            "A": 1.0, "delta": 1.5}


def test_every_root_of_a_non_monotone_C():
    p = island_params()
    roots = phi_J(QUADRATIC, p, np.inf, roots="all")
    roots = roots[np.isfinite(roots)]
    np.testing.assert_allclose(roots, [0.55, 0.60], rtol=0, atol=1e-12)   # bisection to adjacent floats
    assert phi_mu(QUADRATIC, p) == pytest.approx(0.55, abs=1e-12)          # the lowest

    # three roots: C = (phi0 - phi) + 4 (phi - r1)(phi - r2)(phi - r3), handed in directly, so that
    # x = 1 + 4 (phi - r1)(phi - r2)(phi - r3)/(phi0 - phi) crosses 1 at r1, r2, r3 and diverges at phi0
    r = (0.52, 0.57, 0.61)

    def C(phi):
        phi = np.asarray(phi, dtype=float)
        return (0.64 - phi) + 4.0 * (phi - r[0]) * (phi - r[1]) * (phi - r[2])

    assert len(monotone_brackets(C, 0.0, 0.64)) == 3
    every = phi_at_x(QUADRATIC, p, 1.0, np.array([np.inf, np.inf]), C=C, roots="all")
    assert every.shape == (2, 3)
    np.testing.assert_allclose(every[0], r, rtol=0, atol=1e-12)
    assert phi_at_x(QUADRATIC, p, 1.0, np.inf, C=C) == pytest.approx(r[0], abs=1e-12)


def test_a_jammed_island_is_named_and_the_regions_follow_every_line():
    p = island_params()
    with pytest.warns(JammedIslandWarning, match="jammed island"):
        d = phase_diagram((QUADRATIC, p), 0.0, sigma_star=np.logspace(0, 3, 40), phi=np.linspace(0.5, 0.66, 161))
    assert len(d.jammed_islands) == 1
    island = d.jammed_islands.iloc[0]
    assert 0.55 <= island["phi_low"] < 0.56 and 0.59 < island["phi_high"] <= 0.60
    assert "jammed island" in repr(d) and "jammed island" in d.to_dataset().attrs["jammed_islands"]
    np.testing.assert_allclose(d.phi_mu_roots, [0.55, 0.60], atol=1e-12)
    # every cell is shear-jammed exactly when an odd number of drawn roots lie below it
    roots = d.lines["phi_J_roots"].values[0]                    # (stress, root)
    phi = d.regions["phi"].values
    codes = d.regions.values[0]
    below = (roots[:, None, :] <= phi[None, :, None]).sum(axis=-1)
    spacing = np.diff(phi)[0]
    clear = np.all(np.abs(roots[:, None, :] - phi[None, :, None]) > spacing / 10, axis=-1) | np.all(np.isnan(roots), axis=-1)[:, None]
    flowing_side = phi[None, :] < p["phi0"]
    jammed = codes == SHEAR_JAMMING
    assert np.array_equal(jammed[clear & flowing_side], (below % 2 == 1)[clear & flowing_side])
    # left of the lowest line nothing is jammed (the former single root could be any of them)
    lowest = np.fmin.reduce(roots, axis=1)                       # NaN where a stress has no root: no cell is then below it
    assert not np.any(jammed & (phi[None, :] < lowest[:, None] - spacing))


def test_a_monotone_C_has_one_root_and_no_island():
    d = phase_diagram((LINEAR, linear_params()), 0.0, grid=50)
    assert d.lines.sizes["root"] == 1 and d.jammed_islands.empty
    assert "jammed island" not in repr(d)
    np.testing.assert_array_equal(d.lines["phi_J"].values, d.lines["phi_J_roots"].values[..., 0])


# --------------------------------------------------------------------------------------------
# ensembles: DST where it is determined, bands
# --------------------------------------------------------------------------------------------
def test_dst_is_coded_only_where_the_ensemble_agrees():
    """Half the members with delta = 1.2, half with 3: DST where both have it, 'possible' where one does."""
    model = ScalingModel("asymptote", "linear", "stretched_exp")
    p = linear_params()
    a, b = dict(p, delta=1.2), dict(p, delta=3.0)
    axes = {"sigma_star": np.logspace(-2, 2, 60), "phi": np.linspace(0.5, 0.65, 60)}
    d = phase_diagram((model, p), 0.0, ensemble=[a] * 10 + [b] * 10, **axes)
    only_a = phase_diagram((model, a), 0.0, ensemble=None, **axes).regions.values == DST
    only_b = phase_diagram((model, b), 0.0, ensemble=None, **axes).regions.values == DST
    assert d.ensemble_size == 20
    share = d.dst_fraction.values
    np.testing.assert_array_equal(share, 0.5 * only_a + 0.5 * only_b)
    free = ~np.isin(d.regions.values, (SHEAR_JAMMING, ISOTROPIC_JAMMING))
    np.testing.assert_array_equal(d.regions.values == DST, free & only_a & only_b)
    np.testing.assert_array_equal(d.regions.values == DST_POSSIBLE, free & (only_a ^ only_b))
    assert (d.regions.values == DST_POSSIBLE).any() and (d.regions.values == DST).any()
    assert "95 %" in d.uncertainty_note


def test_identical_members_reproduce_the_best_fit():
    model, p, _ = paper_model()
    axes = {"sigma_star": np.logspace(-2, 2, 40), "phi": np.linspace(0.5, 0.65, 40)}
    best = phase_diagram((model, p), [0.0, 150.0], ensemble=None, **axes)
    same = phase_diagram((model, p), [0.0, 150.0], ensemble=pd.DataFrame([p] * 5), **axes)
    np.testing.assert_array_equal(same.regions.values, best.regions.values)
    for q in range(len(BAND_QUANTILES)):
        np.testing.assert_array_equal(same.lines["phi_J_band"].values[q], best.lines["phi_J"].values)
        np.testing.assert_array_equal(same.lines["phi_dst_band"].values[q], best.lines["phi_dst"].values)
    assert same.lines["phi_mu_band"].values == pytest.approx(best.phi_mu, abs=1e-15)
    assert "not tested" in best.uncertainty_note and best.dst_fraction is None


def test_bands_are_ordered_and_follow_the_spread_of_phi0(tmp_path):
    """A spread of phi0 around the best fit: the quantiles rise, the 95 % band is wider than the 68 %
    band, the best fit's line lies inside the 68 % band, and the bands survive a netCDF round trip."""
    model, p, _ = paper_model()
    rng = np.random.default_rng(3)
    members = [dict(p, phi0=p["phi0"] + 0.005 * z) for z in rng.standard_normal(200)]
    d = phase_diagram((model, p), 0.0, ensemble=members, sigma_star=np.logspace(-1, 3, 30), phi=np.linspace(0.5, 0.66, 30))
    band = d.lines["phi_J_band"].values[:, 0]                      # (quantile, stress)
    assert np.all(np.diff(band, axis=0) >= 0)
    assert np.all(band[4] - band[0] > band[3] - band[1])
    assert np.all((band[1] <= d.lines["phi_J"].values[0]) & (d.lines["phi_J"].values[0] <= band[3]))
    mu = d.lines["phi_mu_band"].values
    assert mu[0] < d.phi_mu < mu[4]
    path = tmp_path / "bands.nc"
    d.to_dataset().to_netcdf(path, engine="h5netcdf")
    back = xr.load_dataset(path, engine="h5netcdf")
    np.testing.assert_array_equal(back["phi_J_band"].values, d.lines["phi_J_band"].values)
    assert back["dst_fraction"].shape == d.regions.shape and back.attrs["ensemble_size"] == 200
    # the lines alone, on their own stress axis, give the same bands
    alone = ensemble_bands(model, members, np.logspace(-1, 3, 30), 0.0)
    np.testing.assert_allclose(alone["phi_J_band"].values, d.lines["phi_J_band"].values, rtol=0, atol=1e-15)


def test_ensemble_from_covariance_respects_bounds_and_seed():
    model = ScalingModel("asymptote", "linear", None)
    p = {"sigma0": 2.0, "beta": 1.0, "phi0": 0.64, "c1": 0.3, "c0": -0.1, "A": 1.0, "delta": 1.5}
    phi = np.repeat([0.50, 0.52, 0.54], 4)
    sigma = np.tile([0.5, 2.0, 8.0, 30.0], 3)
    ds = exact_result(model, p, phi, sigma, stderr_fraction=0.2)
    names = [str(n) for n in ds["parameter"].values]
    ds["lower"].values[names.index("delta")] = 1.4                   # a bound the Gaussian crosses
    draws = ensemble_from_covariance(ds, 400, seed=7)
    assert len(draws) == 400 and set(draws.columns) == set(names)
    assert draws["delta"].min() >= 1.4
    pd.testing.assert_frame_equal(draws, ensemble_from_covariance(ds, 400, seed=7))
    # sigma0: stderr 0.4, 400 draws: the mean is within 4 standard errors (0.4/20 * 4 = 0.08)
    assert abs(draws["sigma0"].mean() - 2.0) < 0.08
    ds["stderr"].values[names.index("c1")] = np.nan
    with pytest.raises(PhaseDiagramError, match="c1"):
        ensemble_from_covariance(ds)
    d = phase_diagram(ds, 0.0, grid=20)                               # auto: no ensemble, and it says why
    assert d.ensemble_size == 0 and "not finite" in d.uncertainty_note


@pytest.mark.parametrize("ensemble, message", [
    ([{"delta": np.nan}, {"delta": 1.5}], "member 0: delta"),
    ([{"delta": "abc"}, {"delta": 1.5}], "member 0: delta"),
    ([{"delta": 1.5}], "at least 2"),
    ([{"nonsense": 1.0}, {"nonsense": 2.0}], "none of the model's parameters"),
    ("bootstrap", "ensemble must be"),
    (42, "ensemble must be"),
])
def test_bad_ensembles_say_what_is_wrong(ensemble, message):
    model, p, _ = paper_model()
    with pytest.raises(PhaseDiagramError, match=message):
        phase_diagram((model, p), 0.0, grid=10, ensemble=ensemble)
