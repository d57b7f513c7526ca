"""What the data determine: profiles, intervals, verdicts, other minima, and the hard cases of the fit."""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from data_schema import write_dataset
from scalingrheo.cli import main
from scalingrheo.collapse import CollapseFitError, IdentifiabilityWarning, fit_collapse
from scalingrheo.identifiability import (DELTA_CHI2, LOOSE_DECADES, MEASURED_COVERAGE, VERDICTS, Problem,
                                         profile_parameters, rise_levels)
from scalingrheo.models import ScalingModel
from scalingrheo.data import load_flow_curves
from scalingrheo.synthetic import make_flow_curves, paper_truth, ragged_stress_grid


# -- the profile machinery on a problem with a known answer --------------------------------------
@dataclass
class _LineDesign:
    x: np.ndarray
    y: np.ndarray
    s: np.ndarray


class _Line:
    """y = a + b x: a linear model, whose profile chi-square is exactly a parabola."""

    names = ["a", "b"]

    def residual(self, theta, d):
        return (d.y - theta[0] - theta[1] * d.x) / d.s

    def residual_jacobian(self, theta, d):
        return -np.stack([np.ones_like(d.x), d.x], axis=1) / d.s[:, None]


def test_profile_interval_of_a_linear_model_is_the_exact_one():
    rng = np.random.default_rng(1)
    x = np.linspace(0, 1, 40)
    s = np.full(x.size, 0.1)
    d = _LineDesign(x, 1.0 + 2.0 * x + s * rng.standard_normal(x.size), s)
    problem = Problem(_Line(), d, np.array([-np.inf, -np.inf]), np.array([np.inf, np.inf]), np.array([True, True]))
    A = np.stack([np.ones_like(x), x], axis=1) / s[:, None]
    theta = np.linalg.lstsq(A, d.y / s, rcond=None)[0]
    cov = np.linalg.inv(A.T @ A)
    profiles = profile_parameters(problem, theta, problem.chisqr(theta), scale=1.0)
    for j, name in enumerate(("a", "b")):
        half = np.sqrt(DELTA_CHI2["95"] * cov[j, j])
        lo, hi = profiles[name].interval_95
        # the inner fits stop at a relative chi-square change of 1e-4 (PROFILE_TOL): 1e-3 of the half-width is ample
        assert lo == pytest.approx(theta[j] - half, abs=1e-3 * half) and hi == pytest.approx(theta[j] + half, abs=1e-3 * half)
        assert profiles[name].verdict == "determined"


def test_profile_with_an_estimated_scale_gives_the_t_interval():
    """With the error scale estimated from the residuals (n - p = 8), the profile interval of a linear
    model is the exact t interval: the rise over scale is F(1, n - p) distributed, not chi-square(1)."""
    from scipy import stats

    rng = np.random.default_rng(4)
    x = np.linspace(0, 1, 10)
    s = np.ones(x.size)                     # unit weights: the scale is the residual variance
    d = _LineDesign(x, 1.0 + 2.0 * x + 0.1 * rng.standard_normal(x.size), s)
    dof = x.size - 2
    problem = Problem(_Line(), d, np.array([-np.inf, -np.inf]), np.array([np.inf, np.inf]), np.array([True, True]),
                      dof=dof)
    A = np.stack([np.ones_like(x), x], axis=1)
    theta = np.linalg.lstsq(A, d.y, rcond=None)[0]
    chi2 = problem.chisqr(theta)
    scale = chi2 / dof
    profiles = profile_parameters(problem, theta, chi2, scale=scale)
    cov = np.linalg.inv(A.T @ A) * scale
    for j, name in enumerate(("a", "b")):
        half = stats.t.ppf(0.975, dof) * np.sqrt(cov[j, j])
        lo, hi = profiles[name].interval_95
        # as above: 1e-3 of the half-width covers the inner fits' tolerance; the t quantile (2.31) and the
        # normal one (1.96) differ by 18 %, far outside it
        assert lo == pytest.approx(theta[j] - half, abs=1e-3 * half) and hi == pytest.approx(theta[j] + half, abs=1e-3 * half)
    assert rise_levels(2.0, None)["95"] == pytest.approx(2.0 * DELTA_CHI2["95"], rel=1e-12)
    assert rise_levels(1.0, 10**7)["95"] == pytest.approx(DELTA_CHI2["95"], rel=1e-4)   # F(1, inf) = chi-square(1)


class _FlatSteep:
    """Residuals (a, 3 a^3, b - a/2): the profile of a (b follows a/2) is a^2 + 9 a^6, flat and then steep."""

    names = ["a", "b"]

    def residual(self, theta, d):
        a, b = theta
        return np.array([a, 3.0 * a ** 3, b - 0.5 * a])

    def residual_jacobian(self, theta, d):
        a, _ = theta
        return np.array([[1.0, 0.0], [9.0 * a ** 2, 0.0], [-0.5, 1.0]])


def test_an_interval_end_of_a_profile_that_is_not_parabolic_is_placed_at_the_crossing(monkeypatch):
    """The covariance step (1) lands at a rise of 10; read across that bracket in sqrt(rise) the end would be
    at 0.62 instead of the root 0.839 of a^2 + 9 a^6 = 3.84."""
    import scalingrheo.identifiability as identifiability
    from scipy.optimize import brentq

    problem = Problem(_FlatSteep(), None, np.array([-np.inf, -np.inf]), np.array([np.inf, np.inf]), np.array([True, True]))
    theta = np.zeros(2)
    root = {k: brentq(lambda a: a * a + 9 * a ** 6 - DELTA_CHI2[k], 0.0, 2.0) for k in ("68", "95")}
    pr = profile_parameters(problem, theta, 0.0, scale=1.0)["a"]
    for k, interval in (("68", pr.interval_68), ("95", pr.interval_95)):
        assert interval[0] == pytest.approx(-root[k], rel=0.02) and interval[1] == pytest.approx(root[k], rel=0.02), k
    monkeypatch.setattr(identifiability, "PROFILE_POLISH", False)
    fast = profile_parameters(problem, theta, 0.0, scale=1.0)["a"]
    assert fast.interval_95[1] < 0.85 * root["95"]          # the interpolation alone: the failure this guards against


# -- the shipped synthetic set ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def shipped():
    flow, _ = load_flow_curves(synthetic=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = fit_collapse(flow)
    return flow, fit, caught


def test_shipped_synthetic_truth_inside_the_95_intervals_or_flagged(shipped):
    flow, fit, _ = shipped
    truth = json.loads(flow.attrs["provenance"])["params"]
    ident = fit.identifiability
    assert set(truth) == set(fit.parameter_names)
    for name, value in truth.items():
        lo, hi = ident.interval_95[name]
        verdict = ident.verdicts[name]
        assert verdict in VERDICTS
        assert lo is None or value >= lo, (name, value, lo, verdict)
        assert hi is None or value <= hi, (name, value, hi, verdict)
    # the common scale of C (geometric mean of the C_i), profiled over everything else and the C ratios
    c_scale = ident.derived["C_scale"]
    true_scale = np.exp(np.mean([np.log(truth[n]) for n in fit.model.anisotropy_names]))
    lo, hi = c_scale["interval_95"]
    assert (lo is None or lo <= true_scale) and (hi is None or true_scale <= hi)


def test_shipped_synthetic_second_minimum_is_found_and_said(shipped):
    """Two minima 0.7 apart in chi-square (delta about 5 and about 1.4): both are reported, with a warning."""
    _, fit, caught = shipped
    minima = fit.identifiability.minima
    assert len(minima) >= 2
    deltas = [m["params"]["delta"] for m in minima]
    assert min(deltas) < 2.0 < max(deltas)
    assert all(m["delta_chisqr"] <= fit.identifiability.margin for m in minima)
    assert any(issubclass(w.category, IdentifiabilityWarning) and "other minim" in str(w.message) for w in caught)
    # delta is therefore not reported as known on both sides
    assert fit.verdict("delta") != "determined"
    table = fit.table()
    assert {"interval_95_lower", "interval_95_upper", "verdict"} <= set(table.columns)


def test_sloppy_modes_and_ensemble(shipped):
    _, fit, _ = shipped
    sloppy = fit.identifiability.sloppy
    assert set(sloppy["kind"]) == {"stiff", "sloppy"}
    stiff = sloppy.loc[sloppy["kind"] == "stiff", "eigenvalue"].min()
    assert stiff > sloppy.loc[sloppy["kind"] == "sloppy", "eigenvalue"].max()
    draws = fit.ensemble(50, seed=3)
    assert len(draws) == 50 and list(draws.columns) == fit.parameter_names and draws.attrs["source"] == "profile"
    for name in fit.parameter_names:
        lo, hi = fit.bounds[name]
        assert draws[name].between(lo, hi).all()
    # the undetermined delta is spread over its range, not pinned at the best value
    assert draws["delta"].std() > 0.5


def test_precision_says_how_loosely_a_determined_parameter_is_known(shipped):
    """A is bounded on both sides on the shipped synthetic set, but only within a factor of about 2400:
    its verdict stays ``determined`` (the FIT.json contract), its precision says more than a decade and a
    warning says it is an order of magnitude only."""
    _, fit, caught = shipped
    ident = fit.identifiability
    table = fit.table()
    for name in fit.parameter_names:
        entry = ident.precision[name]
        lo, hi = ident.interval_95[name]
        if lo is None or hi is None:
            assert entry["value"] is None and np.isnan(table.loc[name, "precision"])
            continue
        assert entry["measure"] == "decades"           # every parameter of this model is positive
        assert entry["value"] == pytest.approx(np.log10(hi / lo), rel=1e-12)
        assert entry["loose"] == (entry["value"] > LOOSE_DECADES)
        assert table.loc[name, "precision"] == pytest.approx(entry["value"], rel=1e-12)
    assert fit.verdict("A") == "determined" and ident.precision["A"]["loose"]
    assert not ident.precision["phi0"]["loose"] and not ident.precision["sigma0"]["loose"]
    said = [str(w.message) for w in caught if issubclass(w.category, IdentifiabilityWarning)]
    loose = [m for m in said if "determined only loosely" in m.lower()]
    assert len(loose) == 1 and "A (" in loose[0] and "phi0 (" not in loose[0]


def test_mcmc_converges_on_the_shipped_synthetic_set():
    """With the default settings (mcmc=True) the chain holds the parameters the data do not determine,
    runs until it is 50 autocorrelation times long, and its 95 % intervals agree with the profile
    intervals of the same problem (the held parameters fixed at the same values)."""
    flow, _ = load_flow_curves(synthetic=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = fit_collapse(flow, mcmc=True)
    info = fit.mcmc_info
    assert info["converged_50_tau"] and info["steps"] - info["burn"] > 50 * info["max_autocorr_steps"]
    assert info["verdict"].startswith("The MCMC chain has converged")
    assert not any("MCMC chain has NOT converged" in str(w.message) for w in caught)
    free = [n for n in fit.parameter_names if fit.vary[n]]
    assert set(info["held"]) | set(info["parameters"]) == set(free) and not set(info["held"]) & set(info["parameters"])
    for name in free:
        assert (name in info["held"]) == (fit.verdict(name) not in ("determined",))
    assert "delta" in info["held"] and "held fixed at the best fit because the data do not determine" in info["held_reason"]
    assert "sampled:" in fit.uncertainty and "log-uniform" in info["prior"]
    # a chain conditional on held parameters is not the default ensemble (it leaves out their uncertainty)
    assert fit.ensemble(10).attrs["source"] != "mcmc" and fit.ensemble(10, source="mcmc").attrs["source"] == "mcmc"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        same = fit_collapse(flow, fixed=info["held"], initial=fit.params)
    for name in info["parameters"]:
        lo, hi = same.identifiability.interval_95[name]
        a, b = info["interval_95"][name]
        width = np.log(hi / lo)
        # posterior (flat prior in ln value) and profile coincide for a quadratic chi-square; beyond it they differ
        # by the shape of the valley (measured: up to 0.22 of the width on this set). The Monte Carlo error of a
        # 2.5 % quantile with ~2800 independent draws is ~0.015 widths. 0.3 widths leaves room for both.
        assert abs(np.log(a / lo)) < 0.3 * width and abs(np.log(b / hi)) < 0.3 * width, (name, (a, b), (lo, hi))


def test_collapse_result_keeps_the_verdicts(shipped, tmp_path):
    from data_schema import read_dataset

    _, fit, _ = shipped
    path = write_dataset(fit.to_dataset(), tmp_path / "fit.nc")
    ds = read_dataset(path, "collapse_result")
    assert [str(v) for v in ds["verdict"].values] == [fit.verdict(n) for n in fit.parameter_names]
    info = json.loads(ds.attrs["identifiability"])
    assert len(info["minima"]) == len(fit.identifiability.minima)


# -- hard cases ------------------------------------------------------------------------------------
PHIS = (0.50, 0.53, 0.55, 0.56)


@pytest.fixture(scope="module")
def passive():
    model, p = paper_truth("per_phi", phis=PHIS, perturbation=None)
    flow = make_flow_curves(p, model, phis=PHIS, sigma_star=ragged_stress_grid(PHIS, 14, 1e-2, 1e2, seed=5),
                            noise=0.03, seed=6)
    return flow, model, p


def test_parameter_at_a_bound_is_flagged(passive):
    flow, _, _ = passive
    with pytest.warns(IdentifiabilityWarning, match="at a bound: beta"):
        fit = fit_collapse(flow, fixed={"w": 1.0}, bounds={"beta": (0.5, 0.8)}, starts=1)
    assert fit.verdict("beta") == "at_bound" and fit.params["beta"] == pytest.approx(0.8)


def test_singular_covariance_is_said(passive):
    """A curve measured only far below the onset: its C has no effect on any residual (a zero Jacobian column)."""
    flow, _, _ = passive
    low = flow.copy(deep=True)
    on = low["phi"].values == 0.50
    # sigma* < 3e-3: ln f = -(sigma0/sigma*)^beta < -80, below the clip of ln x, so d residual/d C_0 = 0 exactly
    low["sigma_star"].values[on] = np.geomspace(1e-5, 3e-3, on.sum())
    low["eta_r"].values[on] = 26.0 * (1 + 0.03 * np.random.default_rng(0).standard_normal(on.sum()))
    with pytest.warns(IdentifiabilityWarning, match="singular"):
        fit = fit_collapse(low, fixed={"w": 1.0}, starts=1)
    assert fit.verdict("C_0") != "determined"
    assert not np.isfinite(fit.stderr["C_0"]) or fit.identifiability.condition > 1e14


def test_non_monotone_C_is_recovered():
    """C(phi) peaked in the middle of the phi range (as in real data): the fit keeps the peak where it is."""
    model = ScalingModel("ramaswamy", "per_phi", None, phis=PHIS)
    p = {"sigma0": 0.25, "beta": 1.0, "phi0": 0.64, "F0": 0.5, "A": 0.25, "delta": 1.48, "w": 1.0,
         "C_0": 0.08, "C_1": 0.09, "C_2": 0.07, "C_3": 0.06}
    flow = make_flow_curves(p, model, phis=PHIS, sigma_star=ragged_stress_grid(PHIS, 16, 1e-2, 1e2, seed=1),
                            noise=0.02, seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        fit = fit_collapse(flow, fixed={"w": 1.0}, starts=1)
    C = [fit.params[f"C_{i}"] for i in range(4)]
    assert int(np.argmax(C)) == 1
    for i in range(4):
        # each 95 % interval misses its truth 1 time in 20; twice its half-width (about 4 sigma) is missed
        # about once in 15000, so the test does not hang on the noise draw
        lo, hi = fit.identifiability.interval_95[f"C_{i}"]
        assert fit.verdict(f"C_{i}") == "determined"
        assert abs(fit.params[f"C_{i}"] - p[f"C_{i}"]) < (hi - lo)


# -- the screening search of the multistart ---------------------------------------------------------
#: A set of the calibration benchmark (benchmarks/bench_calibration.py, seed 0): six curves far from
#: x_c (x at most 0.57), 9 ragged stresses, 4 % noise. Without the screening every start and every
#: profile of the fit ended near chi-square 316 (C_i run to 0 and into jamming, sigma0 to 1e-7,
#: beta to 10), against 14.4 for a fit started at the truth.
FAR_PHIS = (0.50, 0.505, 0.515, 0.52, 0.53, 0.535)
FAR_TRUTH = {"sigma0": 0.3695, "beta": 1.1349, "phi0": 0.6574, "F0": 0.8011, "delta": 1.2038, "w": 1.8004,
             "A": 0.1691, "C_0": 0.0521, "C_1": 0.0546, "C_2": 0.0597, "C_3": 0.0622, "C_4": 0.0673, "C_5": 0.0698}


def _far_set(noise=0.04):
    model = ScalingModel("ramaswamy", "per_phi", None, phis=FAR_PHIS)
    return model, make_flow_curves(FAR_TRUTH, model, phis=FAR_PHIS, sigma_star=ragged_stress_grid(FAR_PHIS, 9, 1e-2, 1e2, seed=0),
                                   noise=noise, seed=0)


def test_the_screening_profiles_C_out_exactly_where_the_shared_parameters_are_right():
    """With the box shrunk onto the truth (noise-free data), the grid search of each C_i lands on the truth."""
    import scalingrheo.collapse as collapse

    model, flow = _far_set(noise=0.0)
    names = list(model.parameter_names)
    ev = collapse._Evaluator(model, names)
    phi = np.asarray(flow["phi"].values, float)
    d = collapse._Design(phi, np.log(np.asarray(flow["sigma_star"].values, float)), None,
                         np.log(np.asarray(flow["eta_r"].values, float)), np.full(phi.size, 0.04),
                         np.searchsorted(np.array(FAR_PHIS), phi), None, None)
    tight = {n: (FAR_TRUTH[n] * (1 - 1e-9), FAR_TRUTH[n] * (1 + 1e-9)) for n in names}
    starts = collapse._screened_starts(ev, d, np.array(FAR_PHIS), FAR_TRUTH, tight, {}, seed=0, samples=8, keep=1)
    assert len(starts) == 1
    label, theta = starts[0]
    C = theta[[names.index(f"C_{i}") for i in range(len(FAR_PHIS))]]
    # the last grid steps by 0.03 in ln(x at the top point): C within half a step, 1.5 %
    np.testing.assert_allclose(C, [FAR_TRUTH[f"C_{i}"] for i in range(len(FAR_PHIS))], rtol=0.016)
    assert float(label.split("chi-square ")[1].split()[0]) < 1.0       # noise-free: the profiled chi-square is near 0


def test_the_fit_leaves_a_wrong_valley_that_every_local_start_shares():
    """The hard case above: the fit reaches the valley of the truth, and every truth is covered or flagged."""
    model, flow = _far_set()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        fit = fit_collapse(flow)
        from_truth = fit_collapse(flow, initial=FAR_TRUTH, identify=False)
    assert fit.chisqr < from_truth.chisqr + 1.0
    assert fit.chisqr < 3.0 * fit.n_data          # not the 316 of the wrong valley (n_data is about 50)
    ident = fit.identifiability
    for n, v in FAR_TRUTH.items():
        if ident.verdicts[n] == "determined":
            lo, hi = ident.interval_95[n]
            # a 95 % interval misses 1 time in 20; at twice its half-width, about once in 15000
            half = 0.5 * (hi - lo)
            assert lo - half <= v <= hi + half, n


#: Set 3 of the calibration benchmark (benchmarks/bench_calibration.py): six phi, an activity scan, the
#: data stopping at x = 0.76 x_c. Its sigma0 profile, solved only to the fast tolerance, rose through the
#: 95 % level at 0.131 where the constrained minimum is 0.7 above the best fit (the level is 4.9): the
#: stated interval [0.073, 0.131] missed the truth 0.1331 though the data allow it.
SLOPPY_PHIS = (0.50, 0.51, 0.515, 0.56, 0.565, 0.575)
SLOPPY_TRUTH = {"sigma0": 0.133138, "beta": 1.28766, "phi0": 0.624547, "F0": 0.480492, "delta": 1.92344, "w": 1.20288,
                "A": 0.247099, "sigma_a0": 157.291, "alpha": 3.91253, "C_0": 0.0292998, "C_1": 0.0304101,
                "C_2": 0.0309652, "C_3": 0.0359614, "C_4": 0.0365166, "C_5": 0.0376268}


def _calibration_set(phis, truth, n_stresses, seed):
    """A set of the calibration benchmark's design with an activity scan (benchmarks/bench_calibration.py)."""
    model = ScalingModel("ramaswamy", "per_phi", "stretched_exp", phis=phis)
    return make_flow_curves(truth, model, phis=phis, sigma_star=ragged_stress_grid(phis, n_stresses, 1e-2, 1e2, seed=seed),
                            sigma_a_star=[0.0, 25.0, 50.0, 100.0, 150.0, 200.0], noise=0.04, seed=seed)


def test_an_interval_end_is_where_the_solved_profile_reaches_the_level():
    """The profile points that set an interval end are solved to their minimum, not where the steps get small."""
    flow = _calibration_set(SLOPPY_PHIS, SLOPPY_TRUTH, 12, seed=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        fit = fit_collapse(flow, seed=3)
        ident = fit.identifiability
        lo, hi = ident.interval_95["sigma0"]
        level = ident.levels["95"]
        start = {k: v for k, v in fit.params.items() if k != "sigma0"}
        rise = {v: fit_collapse(flow, initial=start, fixed={"sigma0": v}, identify=False).chisqr - fit.chisqr
                for v in (SLOPPY_TRUTH["sigma0"], hi)}
    assert ident.verdicts["sigma0"] == "determined"
    assert rise[SLOPPY_TRUTH["sigma0"]] < 0.5 * level      # the data allow the truth ...
    assert lo < SLOPPY_TRUTH["sigma0"] < hi                 # ... and the interval says so
    assert rise[hi] > 0.8 * level                           # its end is where the minimised rise reaches the level


def test_no_thickening_and_one_stress_are_refused(passive, tmp_path):
    flow, _, _ = passive
    flat = flow.copy(deep=True)
    flat["eta_r"].values[:] = 0.5 * (0.64 - flat["phi"].values) ** -2.0     # Newtonian: no rise with stress
    with pytest.raises(CollapseFitError, match="no curve thickens"):
        fit_collapse(flat)
    one = flow.copy(deep=True)
    one["sigma_star"].values[:] = 1.0
    with pytest.raises(CollapseFitError, match="one stress"):
        fit_collapse(one)
    path = write_dataset(flat, tmp_path / "flat.nc")
    assert main(["fit", str(path), "-o", str(tmp_path / "flat_fit.nc"), "--no-figures"]) == 2


def test_data_without_error_bars_are_judged_by_their_own_scatter(passive):
    # without eta_r_err every point has unit weight (s = 1): a rise of 3 "error bars" would be a factor e^3;
    # the refusal then compares the rise with the scatter between neighbouring points instead
    flow, _, _ = passive
    bare = flow.drop_vars("eta_r_err")
    assert fit_collapse(bare, identify=False).n_data > 0          # thickens: fitted, not refused
    flat = bare.copy(deep=True)
    flat["eta_r"].values[:] = 0.5 * (0.64 - flat["phi"].values) ** -2.0   # Newtonian, no error bars
    with pytest.raises(CollapseFitError, match="no curve thickens"):
        fit_collapse(flat, identify=False)


def test_a_chi_square_the_error_bars_do_not_allow_is_said(passive):
    """Error bars 10 times too small make the reduced chi-square about 100: a warning says the intervals are
    then less reliable than stated; with the right error bars (reduced chi-square near 1) nothing is said."""
    flow, _, _ = passive
    tight = flow.copy(deep=True)
    tight["eta_r_err"].values[:] = tight["eta_r_err"].values / 10.0
    for data, expect in ((flow, False), (tight, True)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            fit = fit_collapse(data, fixed={"w": 1.0}, identify=False)
        said = any("the error bars" in str(w.message) and "reduced chi-square" in str(w.message) for w in caught)
        assert said == expect, (fit.redchi, expect)


def test_fix_outside_its_bound_is_refused(passive):
    flow, _, _ = passive
    with pytest.raises(CollapseFitError, match="outside the parameter's bounds: phi0 = 0.5"):
        fit_collapse(flow, fixed={"phi0": 0.5})        # below the data: they would be isotropically jammed


def test_fit_json_contract(passive, tmp_path, capsys):
    flow, _, _ = passive
    data = write_dataset(flow, tmp_path / "flow.nc")
    out = tmp_path / "FIT.nc"
    assert main(["fit", str(data), "-o", str(out), "--fix", "w=1", "--no-figures", "--starts", "1"]) == 0
    captured = capsys.readouterr()
    assert "95 % interval" in captured.out and "verdict" in captured.out
    payload = json.loads(out.with_suffix(".json").read_text())
    names = ScalingModel("ramaswamy", "per_phi", None, phis=PHIS).parameter_names
    assert set(payload["parameters"]) == set(names)
    for name, entry in payload["parameters"].items():
        assert entry["verdict"] in VERDICTS and isinstance(entry["value"], float)
        interval = entry["interval_95"]
        assert interval is None or (len(interval) == 2 and all(v is None or isinstance(v, float) for v in interval))
        if entry["verdict"] == "determined":
            assert interval[0] <= entry["value"] <= interval[1]
            # the precision of a positive parameter: decades spanned by the 95 % interval
            assert entry["precision"]["measure"] == "decades"
            assert entry["precision"]["value"] == pytest.approx(np.log10(interval[1] / interval[0]), rel=1e-9)
        if entry["verdict"] in ("not_determined", "fixed"):
            assert interval is None
    assert payload["parameters"]["w"]["verdict"] == "fixed" and payload["parameters"]["w"]["precision"] is None
    assert "calibration" not in payload        # the calibrated levels are opt-in (--calibrate K)
    assert "factor" in captured.out and "precision" in captured.out
    # how far to trust the intervals: their measured coverage, said with every fit
    assert "How far to trust the intervals" in captured.out and "docs/benchmarks/calibration.md" in captured.out
    m = MEASURED_COVERAGE["standard"]
    assert f"covered the truth {100 * m['95']:.0f} % of the time" in captured.out
    # a failing fit leaves no stale FIT.json beside the old FIT.nc
    assert main(["fit", str(data), "-o", str(out), "--fix", "phi0=0.3", "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert "phi0 = 0.3" in err and len(err.strip().splitlines()) == 1
    assert not out.with_suffix(".json").exists()


def test_the_coverage_the_fit_states_is_the_one_the_benchmark_page_measured():
    # the sentence printed with every fit quotes docs/benchmarks/calibration.md: the two must agree
    page = (Path(__file__).parents[1] / "docs" / "benchmarks" / "calibration.md").read_text()
    for entry in MEASURED_COVERAGE.values():
        assert f"{entry['95']:.3f} (95 %) and {entry['68']:.2f} (68 %)" in page, entry
        assert entry["measured"] in page


def test_mcmc_reports_autocorrelation_and_convergence(passive):
    flow, _, _ = passive
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = fit_collapse(flow, fixed={"w": 1.0}, starts=1, mcmc={"steps": 300, "burn": 100, "hold": "none"}, bootstrap=5)
    info = fit.mcmc_info
    tau = info["max_autocorr_steps"]
    assert np.isfinite(tau) and tau > 0 and set(info["autocorr_steps"]) == set(info["parameters"])
    assert info["converged_50_tau"] == bool(300 - 100 > 50 * tau)
    said = [str(w.message) for w in caught if issubclass(w.category, IdentifiabilityWarning)]
    assert info["converged_50_tau"] or any("MCMC chain has NOT converged" in m for m in said)
    assert "autocorrelation time" in fit.uncertainty
    # the bootstrap accounts for every replicate and keeps only the used ones
    b = fit.bootstrap_info
    assert b["used"] + b["failed"] + b["runaway"] == 5 and len(fit.bootstrap_samples) == b["used"]
    draws = fit.ensemble(20, source="mcmc")
    assert len(draws) == 20 and draws.attrs["source"] == "mcmc"


def test_scale_coordinates_jacobian_matches_finite_differences(shipped):
    """The C-scale profile runs in coordinates (ln scale, deviations): its chain-rule Jacobian is checked."""
    from scalingrheo.collapse import _Design, _Evaluator
    from scalingrheo.identifiability import _ScaleCoordinates

    flow, fit, _ = shipped
    model = fit.model
    ev = _Evaluator(model, model.parameter_names)
    phi = flow["phi"].values
    d = _Design(phi, np.log(flow["sigma_star"].values), flow["sigma_a_star"].values, np.log(flow["eta_r"].values),
                np.full(phi.size, 0.04), model.phi_index(phi), None, None)
    group = [model.parameter_names.index(n) for n in model.anisotropy_names]
    coords = _ScaleCoordinates(ev, group)
    theta = np.array([fit.params[n] for n in model.parameter_names])
    z = coords.from_theta(theta)
    assert np.allclose(coords.to_theta(z), theta, rtol=1e-12)
    J = -coords.log_eta_grad(z, d) / d.s[:, None]
    h = 1e-6
    for j in range(z.size):
        step = np.zeros(z.size)
        step[j] = h * max(1.0, abs(z[j]))
        fd = (coords.residual(z + step, d) - coords.residual(z - step, d)) / (2 * step[j])
        # central differences are accurate to ~h^2 times the third derivative: 1e-5 of the column's size is ample
        assert np.allclose(J[:, j], fd, rtol=1e-4, atol=1e-5 * max(1.0, np.abs(fd).max())), coords.names[j]


#: Set 167 of the calibration benchmark (benchmarks/bench_calibration.py): six phi, an activity scan, the data
#: stopping at x = 0.60 x_c. Its staged fit ends at chi-square 4937; a start at w = 0.1 reaches 3400, and from
#: there each redone profile finds a lower minimum again (2629, 769, then the truth's valley at 70.8).
WALKING_PHIS = (0.505, 0.54, 0.555, 0.56, 0.565, 0.57)
WALKING_TRUTH = {"sigma0": 0.42387927804543024, "beta": 1.43588228630614, "phi0": 0.6322426223114453,
                 "F0": 0.7038916387694624, "delta": 1.9088815133472328, "w": 1.3727629785882411,
                 "A": 0.1690446292276181, "sigma_a0": 130.59994512515343, "alpha": 2.512915129140458,
                 "C_0": 0.026587281311618326, "C_1": 0.032478448851748117, "C_2": 0.035003234940375175,
                 "C_3": 0.035844830303250856, "C_4": 0.036686425666126524, "C_5": 0.037528021029002205}


def test_the_fit_moves_on_while_its_profiles_find_lower_minima():
    """Each move to a lower minimum that a profile found redoes the profiles, and the fit follows them on until
    they find none (up to PROFILE_MOVES times): with two moves at most this set ended at 765, not at the 70.8 of
    the fit started at the truth."""
    flow = _calibration_set(WALKING_PHIS, WALKING_TRUTH, 14, seed=167)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        fit = fit_collapse(flow, seed=167)
        from_truth = fit_collapse(flow, initial=WALKING_TRUTH, identify=False)
    assert fit.chisqr < from_truth.chisqr + 1.0
    assert fit.chisqr < 3.0 * fit.n_data
