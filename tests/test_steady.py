"""The steady-state estimator against AR(1) series whose mean and variance of the mean are known exactly."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import lfilter

from scalingrheo.steady import (
    ShortRunWarning, blocking_levels, mser_truncation, steady_state, steady_state_of_run,
)


def ar1(rho: float, n: int, m: int, seed: int, mean: float = 0.0) -> np.ndarray:
    """m stationary AR(1) series x_t = rho x_{t-1} + e_t (unit innovations), started in equilibrium."""
    rng = np.random.default_rng(seed)
    kicks = rng.normal(size=(m, n))
    x0 = rng.normal(size=m) / math.sqrt(1 - rho**2)
    x = lfilter([1.0], [1.0, -rho], kicks, axis=1) + x0[:, None] * rho ** np.arange(1, n + 1)
    return mean + x


def variance_of_mean(rho: float, n: int) -> float:
    """Exact Var(mean of n samples) of the stationary AR(1) with unit innovations."""
    k = np.arange(1, n)
    return (1 / (1 - rho**2)) / n * (1 + 2 * np.sum((1 - k / n) * rho**k))


def test_error_bars_cover_the_true_mean_68_percent_of_the_time():
    # 400 series of 4096 samples with rho = 0.9 (tau_int = 9.5 samples, ~215 independent samples).
    # With error bars from ~32 blocks, |mean - mu| < stderr holds with probability
    # P(|t_31| < 1) = 0.675 if the error were unbiased; the binomial scatter over 400 series is
    # 0.023, so [0.60, 0.76] is -3 to +3.5 standard deviations around it, allowing the residual
    # ~5 % bias of blocking at the chosen level.
    rho, n, m, mu = 0.9, 4096, 400, 3.0
    series = ar1(rho, n, m, seed=11, mean=mu)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ShortRunWarning)  # long runs: no warning expected
        results = [steady_state(x, discard=None) for x in series]
    means = np.array([r.mean for r in results])
    errs = np.array([r.stderr for r in results])
    coverage = np.mean(np.abs(means - mu) < errs)
    assert 0.60 <= coverage <= 0.76, coverage
    # The error bars themselves: mean of stderr^2 against the exact variance of the mean.
    ratio = np.mean(errs**2) / variance_of_mean(rho, n)
    assert 0.85 <= ratio <= 1.15, ratio
    # tau_int in samples: exact (1 + rho) / (2 (1 - rho)) = 9.5 (for n -> inf).
    assert np.median([r.tau_int for r in results]) == pytest.approx(9.5, rel=0.15)


def test_naive_error_would_fail_the_same_coverage():
    # The control: the uncorrelated formula std/sqrt(n) covers far less than 68 % here.
    series = ar1(0.9, 4096, 200, seed=5)
    naive = series.std(axis=1, ddof=1) / math.sqrt(4096)
    assert np.mean(np.abs(series.mean(axis=1)) < naive) < 0.35


def test_uncorrelated_series_give_the_textbook_error():
    series = ar1(0.0, 2000, 200, seed=2)
    results = [steady_state(x, discard=None) for x in series]
    ratio = np.mean([r.stderr**2 for r in results]) / (1 / 2000)
    assert ratio == pytest.approx(1.0, abs=0.1)
    assert np.median([r.n_effective for r in results]) == pytest.approx(2000, rel=0.15)


def test_a_transient_of_known_length_is_detected():
    rho, n, length = 0.9, 5000, 1000
    sigma_x = 1 / math.sqrt(1 - rho**2)
    t = np.arange(n)
    ramp = np.where(t < length, 8 * sigma_x * (1 - t / length), 0.0)  # linear decay to the steady value
    series = ar1(rho, n, 30, seed=7)
    discarded, pulls = [], []
    for x in series:
        r = steady_state(x + ramp, strain=0.01 * (t + 1), discard="auto")
        discarded.append(r.n_discarded)
        pulls.append(r.mean / r.stderr)
        assert r.discard_strain == pytest.approx(0.01 * (r.n_discarded + 1))
    # MSER stops where the remaining ramp is below the noise: near, and slightly before, its end.
    assert 0.6 * length <= np.median(discarded) <= 1.1 * length
    assert min(discarded) >= 0.5 * length and max(discarded) <= 1.3 * length
    # What is kept is steady: the means scatter about the true value like their error bars say.
    assert np.mean(np.abs(pulls) < 2.0) >= 0.8
    # Without discarding, the ramp biases the mean by far more than the steady error bar.
    r0 = steady_state(series[0] + ramp, discard=None, warn=False)
    assert abs(r0.mean) > 5 * math.sqrt(variance_of_mean(rho, n - length))


def test_stationary_series_lose_little_to_transient_detection():
    discarded = [steady_state(x).n_discarded for x in ar1(0.9, 5000, 30, seed=8)]
    assert np.median(discarded) < 0.05 * 5000


def test_a_transient_longer_than_half_the_run_warns():
    rho, n = 0.9, 2000
    t = np.arange(n)
    x = ar1(rho, n, 1, seed=3)[0] + np.where(t < 0.8 * n, 20 * (1 - t / (0.8 * n)), 0.0)
    with pytest.warns(ShortRunWarning, match="more than half the run"):
        r = steady_state(x)
    assert not r.steady


def test_a_short_run_warns_about_too_few_blocks():
    x = ar1(0.99, 300, 1, seed=4)[0]  # tau_int ~ 100 samples: about one independent block
    with pytest.warns(ShortRunWarning, match="shorter than 5 tau_int"):
        r = steady_state(x, discard=None)
    assert not r.steady and r.warnings


def test_explicit_discard_strain():
    strain = np.linspace(0.01, 10, 1000)
    x = np.where(strain < 2, 100.0, 1.0) + 0.01 * np.sin(np.arange(1000))
    r = steady_state(x, strain, discard=2.0)
    assert r.n_discarded == int(np.sum(strain < 2.0)) and r.discard_strain >= 2.0
    assert r.mean == pytest.approx(1.0, abs=1e-3)
    with pytest.raises(ValueError, match="leaves no samples"):
        steady_state(x, strain, discard=20.0)
    with pytest.warns(ShortRunWarning, match="more than half"):
        steady_state(x, strain, discard=8.0)


def test_constant_and_infinite_series():
    r = steady_state(np.full(100, 4.5), discard=None)
    assert (r.mean, r.stderr) == (4.5, 0.0)
    r = steady_state(np.full(100, np.inf))  # sigma_star of a run without repulsion
    assert r.mean == math.inf and math.isnan(r.stderr)
    with pytest.warns(ShortRunWarning, match="non-finite"):
        r = steady_state(np.r_[np.ones(50), np.nan, np.ones(50)], discard=None)
    assert math.isnan(r.mean)


def test_blocking_levels_against_brute_force():
    x = np.random.default_rng(0).normal(size=203)
    levels = blocking_levels(x)
    # Brute force: at level k, drop the oldest samples so that the rest pairs up at every level
    # above, then average consecutive blocks of 2^k.
    y = x.copy()
    for k, (n_k, s2, gamma) in enumerate(levels):
        blocks = y
        assert n_k == blocks.size
        dev = blocks - blocks.mean()
        assert s2 == pytest.approx(np.mean(dev**2), rel=1e-12)
        assert gamma == pytest.approx(np.sum(dev[:-1] * dev[1:]) / blocks.size, rel=1e-10, abs=1e-14)
        if y.size % 2:
            y = y[1:]
        y = np.array([(y[2 * i] + y[2 * i + 1]) / 2 for i in range(y.size // 2)])


def test_mser_against_brute_force():
    rng = np.random.default_rng(1)
    x = np.r_[np.linspace(5, 0, 100), np.zeros(400)] + rng.normal(size=500)
    d, _ = mser_truncation(x)
    z = x[: (x.size // 5) * 5].reshape(-1, 5).mean(axis=1)
    stats = [np.sum((z[k:] - z[k:].mean()) ** 2) / (z.size - k) ** 2 for k in range(z.size // 2 + 1)]
    assert d == 5 * int(np.argmin(stats))


@settings(max_examples=40, deadline=None)
@given(shift=st.floats(-1e3, 1e3), scale=st.floats(1e-3, 1e3), seed=st.integers(0, 10_000))
def test_affine_equivariance(shift, scale, seed):
    x = ar1(0.7, 600, 1, seed=seed)[0]
    a = steady_state(x, discard="auto", warn=False)
    b = steady_state(shift + scale * x, discard="auto", warn=False)
    assert b.n_discarded == a.n_discarded
    assert b.mean == pytest.approx(shift + scale * a.mean, rel=1e-9, abs=1e-9 * (abs(shift) + scale))
    assert b.stderr == pytest.approx(scale * a.stderr, rel=1e-6)
    assert b.tau_int == pytest.approx(a.tau_int, rel=1e-6)


def test_steady_state_of_run_uses_one_transient_for_all_variables(run_dataset):
    n = 3000
    strain = 0.01 * np.arange(1, n + 1)
    base = run_dataset.isel(time=[0] * n).assign_coords(strain=("time", strain))
    eta = 10 + ar1(0.8, n, 1, seed=1)[0] + 30 * np.exp(-strain / 0.5)
    n_fc = 2 + 0.1 * ar1(0.8, n, 1, seed=2)[0] + 2 * np.exp(-strain / 2.0)  # slower transient
    ds = base.assign(eta_r=("time", eta), sigma_star=("time", eta / 3), n_fc=("time", n_fc))
    res = steady_state_of_run(ds, ("eta_r", "sigma_star", "n_fc"))
    assert len({r.discard_strain for r in res.values()}) == 1
    assert res["eta_r"].discard_strain == pytest.approx(steady_state(n_fc, strain).discard_strain)
    assert res["sigma_star"].mean == pytest.approx(res["eta_r"].mean / 3)
    assert res["eta_r"].mean == pytest.approx(10, abs=4 * res["eta_r"].stderr)
    with pytest.raises(KeyError, match="no variable"):
        steady_state_of_run(ds, ("viscosity",))


# -- moved from the importers' own block average (the importers now use steady_state) ----------

def test_one_uncorrelated_series_gives_the_naive_error_and_no_warning():
    x = np.random.default_rng(0).normal(3.0, 2.0, 4096)
    r = steady_state(x, discard=None)
    assert r.mean == pytest.approx(x.mean())
    assert r.stderr == pytest.approx(x.std(ddof=1) / math.sqrt(x.size), rel=0.15)
    assert r.steady


def test_every_long_ar1_series_is_close_to_the_exact_error():
    # rho = 0.8, 2^14 samples (tau_int = 4.5 samples): each series, not only the ensemble, must
    # land near the exact error, while the naive one is three times too small.
    rho, n = 0.8, 2**14
    series = ar1(rho, n, 20, seed=8)
    exact = math.sqrt(variance_of_mean(rho, n))
    ratios = np.array([steady_state(x, discard=None, warn=False).stderr / exact for x in series])
    naive = series.std(axis=1) / math.sqrt(n) / exact
    assert np.all(naive < 0.4)
    assert 0.85 < np.median(ratios) < 1.15
    assert np.all((ratios > 0.6) & (ratios < 1.6)), ratios


def test_one_and_three_samples():
    one = steady_state([1.0], discard=None, warn=False)
    assert math.isnan(one.stderr) and any("only 1 sample" in w for w in one.warnings)
    short = steady_state([1.0, 2.0, 3.0], discard=None, warn=False)
    # One blocking level: the naive error is all there is, and the run is marked too short.
    assert short.stderr == pytest.approx(np.std([1.0, 2.0, 3.0], ddof=1) / math.sqrt(3)) and not short.steady
    assert any("only 3 independent block" in w for w in short.warnings)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False), min_size=2, max_size=300))
def test_mean_is_the_sample_mean_and_error_is_bounded(x):
    r = steady_state(x, discard=None, warn=False)
    assert r.mean == pytest.approx(np.mean(x), rel=1e-9, abs=1e-6)
    # never negative, never more than the spread of the data allows
    assert 0.0 <= r.stderr <= np.std(x) * math.sqrt(2) + 1e-9


def test_a_series_whose_block_means_are_equal_has_an_exact_mean():
    # 50, 51, 50, 51, ...: pairs average to 50.5 exactly, so the mean has no error at all
    # (this used to divide by zero).
    r = steady_state(50.0 + np.arange(40) % 2, discard=None, warn=False)
    assert r.mean == 50.5 and r.stderr == 0.0 and r.n_effective == math.inf
