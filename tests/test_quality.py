"""Collapse-quality measures: ~0 for a perfect collapse, ~1 (Houdayer-Hartmann) with noise, worse when wrong."""

import numpy as np
import pytest

from scalingrheo.collapse import fit_collapse, to_collapse
from scalingrheo.quality import bhattacharjee_seno, collapse_quality, curves_from_fit, houdayer_hartmann
from scalingrheo.synthetic import make_flow_curves, paper_truth, ragged_stress_grid


def master(x):
    """A smooth master curve in log-log coordinates."""
    return 0.5 * np.tanh(x) + 0.05 * x**2


def _curves(n_curves=12, n=40, noise=0.0, shift=0.0, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n_curves):
        x = np.sort(rng.uniform(-3, 3, n)) + 0.3 * k / n_curves
        y = master(x) + shift * (k - n_curves / 2) / n_curves + noise * rng.standard_normal(n)
        out.append((x, y, np.full(n, noise if noise > 0 else 1e-3)))
    return out


def test_perfect_collapse_scores_zero():
    curves = _curves(noise=0.0)
    assert bhattacharjee_seno(curves) < 2e-3                 # linear-interpolation error only
    # with the error bars of 5 % noisy data, noiseless curves score ~0 (and the noisy ones ~1, below)
    assert houdayer_hartmann([(x, y, np.full(x.size, 0.05)) for x, y, _ in curves]) < 0.05
    assert houdayer_hartmann([(c[0], c[1]) for c in curves]) < 1e-4   # unit dy: mean squared deviation


def test_houdayer_hartmann_is_chi_square_like_with_noise():
    values = [houdayer_hartmann(_curves(noise=0.05, seed=s)) for s in range(5)]
    assert 0.85 < np.mean(values) < 1.15
    # Bhattacharjee-Seno measures the noise: mean |difference| of two N(0, s^2) values = 2 s/sqrt(pi)
    P = np.mean([bhattacharjee_seno(_curves(noise=0.05, seed=s)) for s in range(5)])
    assert P == pytest.approx(2 * 0.05 / np.sqrt(np.pi), rel=0.15)


def test_shifted_curves_score_worse_and_order_does_not_matter():
    good, bad = _curves(noise=0.05), _curves(noise=0.05, shift=0.5)
    assert houdayer_hartmann(bad) > 5 * houdayer_hartmann(good)
    assert bhattacharjee_seno(bad) > 2 * bhattacharjee_seno(good)
    assert houdayer_hartmann(good[::-1]) == pytest.approx(houdayer_hartmann(good))
    assert bhattacharjee_seno(good[::-1]) == pytest.approx(bhattacharjee_seno(good))


def test_no_overlap_is_nan_and_counts_are_reported():
    apart = [(np.array([0.0, 1.0]), np.array([0.0, 1.0])), (np.array([2.0, 3.0]), np.array([0.0, 1.0]))]
    assert np.isnan(houdayer_hartmann(apart)) and np.isnan(bhattacharjee_seno(apart))
    S, n = houdayer_hartmann(_curves(n_curves=3, n=10), return_count=True)
    assert 0 < n <= 30


def test_wrong_phi0_collapses_clearly_worse():
    phis = tuple(np.round(np.arange(0.50, 0.5751, 0.005), 3))
    model, p = paper_truth("per_phi", phis=phis, perturbation=None)
    ds = make_flow_curves(p, model, phis=phis, sigma_star=ragged_stress_grid(phis, 14, include_inf=True, seed=3),
                          noise=0.04, seed=3)
    fit = fit_collapse(ds, fixed={"delta": 1.48, "w": 1.0})
    q = collapse_quality(fit)
    assert 0.7 < q["houdayer_hartmann"] < 1.5
    assert len(curves_from_fit(fit)) == len(phis)
    # the same data transformed with a wrong phi0 (C kept): the curves no longer fall on one
    wrong = dict(fit.params, phi0=fit.params["phi0"] + 0.01)
    shifted = []
    phi = ds["phi"].values
    for ph in phis:
        on = phi == ph
        x, F = to_collapse(wrong, fit.model, phi[on], ds["sigma_star"].values[on], ds["eta_r"].values[on])
        shifted.append((np.log(x), np.log(F), np.full(on.sum(), 0.04)))
    assert houdayer_hartmann(shifted) > 3 * q["houdayer_hartmann"]
    assert bhattacharjee_seno(shifted) > 1.5 * q["bhattacharjee_seno"]
