"""Phase diagrams: phi_J (closed form vs root finder), the DST boundary vs finite differences, regions."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from hypothesis import given, settings
from hypothesis import strategies as st

from exact_collapse import exact_result
from scalingrheo.models import ScalingModel
from scalingrheo.phase import (DST, ISOTROPIC_JAMMING, SHEAR_JAMMING, CONTINUOUS, InterpolatedAnisotropy, bisect,
                               dln_eta_dln_sigma, dln_F_dln_x, dst_boundary, paper_model, phase_diagram, phi_at_x,
                               phi_J, phi_mu)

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
    assert ax.get_ylabel() == r"$\sigma$ (Pa)"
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
