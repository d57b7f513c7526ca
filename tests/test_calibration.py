"""Calibrated profile levels (a parametric bootstrap of the profile statistic) and profiles with two valleys."""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass

import numpy as np
import pytest
from scipy import stats

from data_schema import write_dataset
from scalingrheo.cli import main
from scalingrheo.identifiability import Problem, assess, calibrate_levels, profile_parameters
from scalingrheo.synthetic import make_flow_curves, paper_truth, ragged_stress_grid
from test_identifiability import _Line, _LineDesign     # y = a + b x: the profile statistic has a known law


def _binomial_band(p: float, k: int, n_sd: float = 3.0) -> tuple[float, float]:
    """Probabilities between which the empirical p-quantile of k draws lies with n_sd binomial standard deviations."""
    half = n_sd * np.sqrt(p * (1.0 - p) / k)
    return p - half, p + half


@pytest.mark.parametrize("estimated", [True, False])
def test_calibrated_level_of_a_linear_model_is_the_exact_one(estimated):
    """With an estimated scale (n - p = 4) the profile statistic of a linear model is exactly F(1, 4), whose
    95 % quantile (7.71) is twice the chi-square(1) one (3.84); with absolute error bars it is chi-square(1).
    The calibrated level must be the exact one, not the asymptotic one."""
    rng = np.random.default_rng(11)
    x = np.linspace(0.0, 1.0, 6)
    s = np.full(x.size, 0.1)
    d = _LineDesign(x, 1.0 + 2.0 * x + s * rng.standard_normal(x.size), s)
    dof = x.size - 2 if estimated else None
    problem = Problem(_Line(), d, np.full(2, -np.inf), np.full(2, np.inf), np.ones(2, bool), dof=dof)
    A = np.stack([np.ones_like(x), x], axis=1) / s[:, None]
    theta = np.linalg.lstsq(A, d.y / s, rcond=None)[0]
    chi2 = problem.chisqr(theta)
    scale = chi2 / dof if estimated else 1.0
    k = 400
    cal = calibrate_levels(problem, theta, chi2, scale, ["a", "b"], k, seed=3)
    exact = stats.f(1, dof) if estimated else stats.chi2(1)
    assert cal.used == k
    for name in ("a", "b"):
        for key, p in (("68", 0.6826894921370859), ("95", 0.95)):
            # the empirical quantile of k exact draws: within 3 binomial standard deviations of its rank
            lo, hi = _binomial_band(p, k)
            level = cal.quantiles[name][key] / scale
            assert exact.ppf(lo) < level < exact.ppf(hi), (name, key, level, exact.ppf(p))
            # the level used is never below the standard one (the exact one here with an estimated scale)
            assert cal.levels[name][key] == max(cal.quantiles[name][key], cal.default_levels[key])
        assert cal.levels_95_range[name][0] <= cal.quantiles[name]["95"] <= cal.levels_95_range[name][1]
    if estimated:
        # the asymptotic level is outside that band: the test tells the two apart
        assert stats.chi2(1).ppf(0.95) < exact.ppf(_binomial_band(0.95, k)[0])


def test_calibrated_levels_widen_the_profile_interval_to_the_t_interval():
    """assess(calibrate=K) re-profiles with the calibrated level: for a linear model with an estimated scale
    the 95 % interval is then the t interval (up to the spread of the quantile of K = 300 draws)."""
    rng = np.random.default_rng(5)
    x = np.linspace(0.0, 1.0, 6)
    s = np.ones(x.size)
    d = _LineDesign(x, 1.0 + 2.0 * x + 0.1 * rng.standard_normal(x.size), s)
    dof = x.size - 2
    problem = Problem(_Line(), d, np.full(2, -np.inf), np.full(2, np.inf), np.ones(2, bool), dof=dof)
    A = np.stack([np.ones_like(x), x], axis=1)
    theta = np.linalg.lstsq(A, d.y, rcond=None)[0]
    chi2 = problem.chisqr(theta)
    scale = chi2 / dof
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, _, ident = assess(problem, theta, chi2, scale, "scale {scale}", [], calibrate=300, seed=1)
    assert ident.calibration.replicates == 300 and set(ident.calibration.levels) == {"a", "b"}
    cov = np.linalg.inv(A.T @ A) * scale
    for j, name in enumerate(("a", "b")):
        lo, hi = ident.interval_95[name]
        # the half-width is sqrt(level x var): its band follows from the binomial band of the level's rank
        p_lo, p_hi = _binomial_band(0.95, 300)
        band = [np.sqrt(stats.f(1, dof).ppf(p) * cov[j, j]) for p in (p_lo, p_hi)]
        assert band[0] < 0.5 * (hi - lo) < band[1]
        assert ident.profiles[name].levels["95"] == pytest.approx(ident.calibration.levels[name]["95"], rel=1e-12)
    # each parameter is named in the sentence that says what its calibration did: raised, or kept
    raised, kept = ident.calibration.raised, [n for n in ("a", "b") if n not in ident.calibration.raised]
    assert all(any("calibrated by 300" in w and n in w for w in ident.warnings) for n in raised)
    assert all(any("are kept" in w and n in w for w in ident.warnings) for n in kept)


# -- replicates whose lowest minimum is in another valley ----------------------------------------------
class _SineAndBump:
    """Four points of one value m(p) = sin(p) + 3 exp(-(p - 6)^2), and b fitted to a fifth point. Near p = 1.2
    m tops out at 1 (p = pi/2); the bump at p = 6 reaches 2.7. A replicate whose mean lies above 1 is fitted
    exactly only in the bump's valley: a refit started at the generating p stops at the top of the sine."""

    names = ["p", "b"]

    def residual(self, theta, d):
        p, b = theta
        m = np.sin(p) + 3.0 * np.exp(-(p - 6.0) ** 2)
        return np.concatenate([(m - d.y[:4]) / d.s[:4], [(b - d.y[4]) / d.s[4]]])

    def residual_jacobian(self, theta, d):
        p, _ = theta
        dm = np.cos(p) - 6.0 * (p - 6.0) * np.exp(-(p - 6.0) ** 2)
        jac = np.zeros((5, 2))
        jac[:4, 0] = dm / d.s[:4]
        jac[4, 1] = 1.0 / d.s[4]
        return jac


def test_calibration_replicates_search_every_valley_the_fit_searched():
    """With absolute error bars the statistic at the generating p is exactly chi-square(1) when each
    replicate's free refit finds its lowest minimum (here: also started in the bump's valley). Started at the
    generating p only, the refit of every replicate whose mean lies above the sine's top stops there, and
    the statistic (so the calibrated level) comes out too small."""
    theta = np.array([1.2, 0.0])
    d = _ValleyDesign(np.concatenate([np.full(4, np.sin(1.2)), [0.0]]), np.ones(5))
    problem = Problem(_SineAndBump(), d, np.full(2, -np.inf), np.full(2, np.inf), np.ones(2, bool))
    k = 400
    local = calibrate_levels(problem, theta, 0.0, 1.0, ["p"], k, seed=2)
    searched = calibrate_levels(problem, theta, 0.0, 1.0, ["p"], k, seed=2, starts=[("bump", np.array([5.5, 0.0]))])
    assert local.starts == 0 and searched.starts == 1 and searched.used == k
    lo, hi = _binomial_band(0.6826894921370859, k)
    exact = stats.chi2(1)
    assert exact.ppf(lo) < searched.quantiles["p"]["68"] < exact.ppf(hi)
    assert local.quantiles["p"]["68"] < exact.ppf(lo)
    # the too-small quantile does not narrow the interval: the standard chi-square(1) level is kept
    assert local.levels["p"]["68"] == local.default_levels["68"] == pytest.approx(exact.ppf(0.6826894921370859))
    assert "p" not in local.raised


# -- a profile with two valleys ---------------------------------------------------------------------
@dataclass
class _ValleyDesign:
    y: np.ndarray
    s: np.ndarray


class _TwoValleys:
    """chi-square(p, b) = R(p)^2 + b^2 with R(p) = 3 p (p - 7)^2/49: a minimum at p = 0 (error 1/3), a barrier
    (R^2 = 9.7 at p = 7/3) and a flat second valley at p = 7 that is below the 95 % level 3.84 on 4.86-9.14."""

    names = ["p", "b"]

    def residual(self, theta, d):
        p, b = theta
        return np.array([3.0 * p * (p - 7.0) ** 2 / 49.0, b]) - d.y

    def residual_jacobian(self, theta, d):
        p, _ = theta
        return np.array([[3.0 * ((p - 7.0) ** 2 + 2.0 * p * (p - 7.0)) / 49.0, 0.0], [0.0, 1.0]])


def test_a_profile_with_two_valleys_reports_both_regions():
    d = _ValleyDesign(np.zeros(2), np.ones(2))
    problem = Problem(_TwoValleys(), d, np.full(2, -np.inf), np.full(2, np.inf), np.ones(2, bool))
    theta = np.zeros(2)
    pr = profile_parameters(problem, theta, 0.0, 1.0)["p"]
    regions = pr.regions["95"]
    assert len(regions) == 2, regions
    # exact ends: R(p) = +-1.96; the first region is walked on the fine grid (interpolated in sqrt(rise)),
    # the second valley's outer end is bisected 4 times from the coarse walk and interpolated: 0.2 of a
    # valley half-width of 2.1 is ample for both, and far below the 4.2 gap between the regions
    r = lambda p: 3.0 * p * (p - 7.0) ** 2 / 49.0  # noqa: E731
    from scipy.optimize import brentq

    ends = [brentq(lambda p: r(p) + 1.96, -2, 0), brentq(lambda p: r(p) - 1.96, 0, 7 / 3),
            brentq(lambda p: r(p) - 1.96, 7 / 3, 7), brentq(lambda p: r(p) - 1.96, 7, 20)]
    assert regions[0][0] == pytest.approx(ends[0], abs=0.2) and regions[0][1] == pytest.approx(ends[1], abs=0.2)
    assert regions[1][1] == pytest.approx(ends[3], abs=0.2)
    assert regions[1][0] < 7.0 < regions[1][1] and regions[0][1] < 7 / 3 < regions[1][0]
    assert pr.interval_95 == (regions[0][0], regions[1][1]) and pr.verdict == "determined"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, _, ident = assess(problem, theta, 0.0, 1.0, "absolute", [])
    assert ident.regions_95()["p"] == regions
    assert any("region of p is not connected" in w for w in ident.warnings)


# -- the CLI --------------------------------------------------------------------------------------
def test_cli_calibrate_writes_the_calibration_block(tmp_path, capsys):
    phis = (0.52, 0.54, 0.56, 0.575)
    model, p = paper_truth("per_phi", phis=phis, perturbation=None)
    flow = make_flow_curves(p, model, phis=phis, sigma_star=ragged_stress_grid(phis, 12, 1e-2, 1e2, seed=5),
                            noise=0.03, seed=6)
    data = write_dataset(flow, tmp_path / "flow.nc")
    out = tmp_path / "FIT.nc"
    argv = ["fit", str(data), "-o", str(out), "--fix", "w=1", "A=0.5", "delta=1.48", "--no-figures", "--starts", "0"]
    assert main(argv + ["--calibrate", "8"]) == 0
    captured = capsys.readouterr()
    payload = json.loads(out.with_suffix(".json").read_text())
    cal = payload["calibration"]
    assert cal["replicates"] == 8 and 0 < cal["used"] <= 8
    assert cal["starts"] >= 1          # the replicates refit from the fit's own starts too (the data-derived guess)
    shared = {n for n, e in payload["parameters"].items() if e["vary"] and not n.startswith("C_")}
    assert cal["levels"] and set(cal["levels"]) <= shared      # the shared parameters only, not the per-phi C
    for name, lv in cal["levels"].items():
        assert 0 < lv["68"] <= lv["95"]
    assert "calibrated levels" in captured.out
    assert "only 8 calibration replicates" in captured.err.lower()     # K < 100 is said
    # a negative K is refused with one line and exit code 2
    assert main(argv + ["--calibrate", "-1"]) == 2
    err = capsys.readouterr().err
    assert "--calibrate" in err and len(err.strip().splitlines()) == 1
