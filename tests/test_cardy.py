"""Cardy analysis: the limits of H, local slopes, power-law fits and delta(x_c) on exact model data."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from exact_collapse import cardy_test_model, exact_result, points_at_xi
from scalingrheo.cardy import (cardy_analysis, cardy_from_points, cardy_H_slope, fit_power_law, local_slopes,
                               model_cardy_curve)
from scalingrheo.models import log_cardy_H


def _exact(crossover="ramaswamy", xi=None, x_c=1.0):
    model, params = cardy_test_model(crossover)
    xi = np.logspace(-4, 4, 161) if xi is None else xi
    phi, sigma = points_at_xi(model, params, xi)
    return model, params, exact_result(model, params, phi, sigma, x_c=x_c)


def test_points_are_placed_where_asked():
    model, params, ds = _exact()
    xi = np.logspace(-4, 4, 161)
    np.testing.assert_allclose(1.0 / ds["x"].values - 1.0, xi, rtol=1e-8)


def test_H_is_eta_r_times_C_f_g_squared():
    model, params, ds = _exact(x_c=25.0)
    cardy = cardy_analysis(ds)
    phi, sigma = ds["phi"].values, ds["sigma_star"].values
    Cfg = 25.0 * model.C(params, phi) * np.exp(model.log_f(params, sigma))   # reported gauge: C -> x_c C
    np.testing.assert_allclose(cardy.H, ds["eta_r"].values * Cfg**2, rtol=1e-10)
    np.testing.assert_allclose(cardy.xi, np.abs(1 / cardy.x - 1 / 25.0), rtol=1e-12)


@settings(max_examples=60, deadline=None)
@given(log_xi=st.floats(-6, 6), F0=st.floats(0.05, 5), A=st.floats(0.01, 5), delta=st.floats(1.05, 3.5),
       w=st.floats(0.3, 3))
def test_analytic_H_slope_matches_finite_difference(log_xi, F0, A, delta, w):
    if abs(delta - 2.0) < 1e-3:
        delta += 0.01
    h = 1e-5
    xi = np.exp(log_xi)
    fd = (log_cardy_H(xi * np.exp(h), F0, A, delta, w) - log_cardy_H(xi * np.exp(-h), F0, A, delta, w)) / (2 * h)
    assert cardy_H_slope(xi, F0, A, delta, w) == pytest.approx(fd, abs=1e-6)


def test_H_limits_far_and_near():
    """H -> F0 xi^-2 for xi >> xi0 and H -> A xi^-delta for xi << xi0 (docs/model.md)."""
    model, params = cardy_test_model("ramaswamy")
    F0, A, delta = params["F0"], params["A"], params["delta"]
    far, near = np.array([1e5, 1e6]), np.array([1e-6, 1e-5])
    np.testing.assert_allclose(model_cardy_curve(model, params, far), F0 * far**-2, rtol=1e-6)
    np.testing.assert_allclose(model_cardy_curve(model, params, near), A * near**-delta, rtol=1e-6)


def test_fitted_slopes_on_exact_data_are_minus_two_and_minus_delta():
    model, params, ds = _exact()
    cardy = cardy_analysis(ds)
    assert cardy.far.slope == pytest.approx(-2.0, abs=1e-3)
    assert cardy.near.slope == pytest.approx(-params["delta"], abs=1e-3)
    assert cardy.delta == pytest.approx(params["delta"], abs=1e-3)
    # automatic ranges are the end decades of the data
    assert cardy.near.xi_range == pytest.approx((1e-4, 1e-3), rel=1e-6)
    assert cardy.far.xi_range == pytest.approx((1e3, 1e4), rel=1e-6)
    assert cardy.near.automatic and cardy.far.automatic
    assert cardy.far.prefactor == pytest.approx(params["F0"], rel=1e-3)
    assert cardy.near.prefactor == pytest.approx(params["A"], rel=1e-2)


def test_gauge_changes_prefactors_not_slopes():
    x_c = 25.1
    model, params, ds = _exact(x_c=x_c)
    cardy = cardy_analysis(ds)
    assert cardy.x_c == x_c
    assert cardy.delta == pytest.approx(params["delta"], abs=1e-3)
    assert cardy.far.slope == pytest.approx(-2.0, abs=1e-3)
    # H -> F0 xi^-2 in every gauge; the near amplitude becomes A x_c^(2 - delta)
    assert cardy.far.prefactor == pytest.approx(params["F0"], rel=1e-3)
    assert cardy.near.prefactor == pytest.approx(params["A"] * x_c ** (2 - params["delta"]), rel=1e-2)
    # the model curve drawn in this gauge goes through the points
    np.testing.assert_allclose(model_cardy_curve(model, params, cardy.xi, x_c), cardy.H, rtol=1e-8)


def test_user_ranges_are_used():
    model, params, ds = _exact()
    near, far = (0.99e-2, 1.01e-1), (0.99e1, 1.01e2)   # a little wider than the decades, against rounding
    cardy = cardy_analysis(ds, near=near, far=far)
    assert cardy.near.xi_range == near and not cardy.near.automatic
    assert cardy.near.n_points == 21 and cardy.far.n_points == 21
    # a decade closer to the crossover xi0 ~ 3.8 both slopes are pulled towards each other
    for fit, rng in ((cardy.near, (-2, -1)), (cardy.far, (1, 2))):
        s = cardy_H_slope(np.logspace(*rng, 21), params["F0"], params["A"], params["delta"], params["w"])
        assert fit.slope == pytest.approx(s.mean(), abs=5e-3)
    assert -2.0 < cardy.far.slope < -1.98 and -1.49 < cardy.near.slope < -1.48


def test_local_slopes_follow_the_analytic_slope():
    model, params, ds = _exact()
    cardy = cardy_analysis(ds)
    s = cardy.slopes
    assert len(s) > 10
    analytic = cardy_H_slope(s["xi"].values, params["F0"], params["A"], params["delta"], params["w"])
    np.testing.assert_allclose(s["slope"].values, analytic, atol=0.02)
    assert s["slope"].iloc[0] == pytest.approx(-params["delta"], abs=1e-3)
    assert s["slope"].iloc[-1] == pytest.approx(-2.0, abs=1e-3)


def test_local_slopes_ignore_a_few_outliers():
    rng = np.random.default_rng(1)
    xi = np.logspace(0, 2, 200)
    H = 3.0 * xi**-1.7
    bad = rng.choice(200, 8, replace=False)
    H[bad] *= 50.0
    s = local_slopes(xi, H, window_decades=1.0)
    np.testing.assert_allclose(s["slope"], -1.7, atol=0.05)
    ols = fit_power_law(xi, H)
    assert abs(ols.slope + 1.7) > abs(s["slope"].median() + 1.7)   # OLS is pulled, Theil-Sen is not


def test_power_law_standard_error_matches_scatter():
    rng = np.random.default_rng(7)
    slopes = []
    errs = []
    for _ in range(200):
        xi = np.logspace(-2, 0, 30)
        H = 2.0 * xi**-1.5 * np.exp(0.05 * rng.standard_normal(xi.size))
        fit = fit_power_law(xi, H)
        slopes.append(fit.slope)
        errs.append(fit.slope_stderr)
    assert np.mean(slopes) == pytest.approx(-1.5, abs=0.01)
    assert np.std(slopes) == pytest.approx(np.mean(errs), rel=0.2)


def test_delta_vs_x_c_recovers_true_delta_at_true_x_c():
    for crossover in ("asymptote", "ramaswamy"):
        model, params, ds = _exact(crossover, xi=np.logspace(-4, 3, 141), x_c=25.0)
        cardy = cardy_analysis(ds, x_c_range=(24.5, 25.5), n_x_c=21)
        d = cardy.delta_vs_x_c
        at_true = d.loc[np.isclose(d["x_c"], 25.0)]
        assert len(at_true) == 1
        assert at_true["delta"].iloc[0] == pytest.approx(params["delta"], abs=2e-3)
        # and it is sensitive: 1 % away from x_c the exponent is far off (the paper's 1.45-2.5)
        off = d.loc[np.isclose(d["x_c"], 25.25), "delta"].iloc[0]
        assert abs(off - params["delta"]) > 0.3
        # assumed x_c below some points' x leaves those points out
        low = d.loc[np.isclose(d["x_c"], 24.5)]
        assert low["n_points"].iloc[0] >= 3


def test_points_beyond_x_c_are_plotted_not_fitted():
    model, params, ds = _exact()
    x = ds["x"].values.copy()
    F = ds["F"].values.copy()
    x_extra = np.append(x, [1.001, 1.01])
    F_extra = np.append(F, [1e4, 1e3])
    a = cardy_from_points(x, F)
    b = cardy_from_points(x_extra, F_extra)
    assert b.above_x_c.sum() == 2
    assert b.delta == pytest.approx(a.delta, abs=1e-12)
    assert b.summary()["n_above_x_c"] == 2


def test_too_few_points_is_a_clear_error():
    with pytest.raises(ValueError, match="at least 6 points"):
        cardy_from_points([0.1, 0.2, 1.5], [1.0, 2.0, 3.0])


def test_result_is_read_only():
    model, params, ds = _exact()
    cardy = cardy_analysis(ds)
    with pytest.raises(AttributeError):
        cardy.delta = 2.0
    with pytest.raises(ValueError):
        cardy.H[0] = 1.0
    summary = cardy.summary()
    assert summary["delta"] == pytest.approx(cardy.delta)
    assert set(summary["delta_vs_x_c"]) >= {"x_c", "delta", "delta_stderr"}


def test_wrong_dataset_kind_is_refused(flow_curves):
    with pytest.raises(ValueError, match="collapse_result"):
        cardy_analysis(flow_curves)


@pytest.mark.parametrize("verdict, determined", [("determined", True), ("fixed", True),
                                                 ("upper_bound_only", False), ("not_determined", False)])
def test_delta_follows_the_collapse_fits_verdict(verdict, determined):
    # the points' x come from the fit: a delta the fit does not determine makes the near-x_c slope the fit's choice
    model, params, ds = _exact()
    ds = ds.copy()
    ds["verdict"] = ("parameter", np.array(["determined"] * ds.sizes["parameter"], dtype=object))
    ds["verdict"].loc[{"parameter": "delta"}] = verdict
    cardy = cardy_analysis(ds)
    assert (cardy.delta_note is None) is determined
    if determined:
        assert cardy.delta == pytest.approx(params["delta"], abs=1e-3)
    else:
        assert np.isnan(cardy.delta) and verdict.replace("_", " ") in cardy.delta_note
