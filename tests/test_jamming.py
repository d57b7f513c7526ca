"""The jamming-divergence fit eta_r = A (phi_J - phi)^-n (scalingrheo.jamming)."""

import numpy as np
import pytest

from scalingrheo.jamming import DivergenceFitError, fit_jamming_divergence

PHI = np.array([0.50, 0.53, 0.55, 0.56, 0.565, 0.57])


def law(phi, A, phi_J, n=2.0):
    return A * (phi_J - phi) ** (-n)


def test_exact_data_give_the_parameters_back():
    fit = fit_jamming_divergence(PHI, law(PHI, 0.3, 0.585))
    assert fit.phi_J == pytest.approx(0.585, abs=1e-9)
    assert fit.A == pytest.approx(0.3, rel=1e-7)
    assert fit.exponent == 2.0 and fit.exponent_err == 0.0
    assert np.allclose(fit.predict(PHI), law(PHI, 0.3, 0.585))
    assert np.isnan(fit.predict([0.59])[0])


def test_free_exponent_is_recovered():
    fit = fit_jamming_divergence(PHI, law(PHI, 0.5, 0.64, 2.2), free_exponent=True)
    assert fit.exponent == pytest.approx(2.2, abs=1e-6)
    assert fit.phi_J == pytest.approx(0.64, abs=1e-7)


def test_error_bars_cover_the_truth_at_the_stated_rate():
    # 5 % log-normal noise with the errors given: the 1-sigma interval of phi_J must cover the
    # truth in about 68 % of data sets (2 parameters, 6 points: exact for a linear model, close here).
    rng = np.random.default_rng(3)
    hits_phi, hits_A = 0, 0
    trials = 300
    for _ in range(trials):
        eta = law(PHI, 0.3, 0.585) * np.exp(0.05 * rng.standard_normal(PHI.size))
        fit = fit_jamming_divergence(PHI, eta, 0.05 * eta)
        hits_phi += abs(fit.phi_J - 0.585) < fit.phi_J_err
        hits_A += abs(fit.A - 0.3) < fit.A_err
    assert 0.58 < hits_phi / trials < 0.80
    assert 0.58 < hits_A / trials < 0.80


def test_unweighted_errors_come_from_the_scatter():
    rng = np.random.default_rng(1)
    eta = law(PHI, 0.3, 0.585) * np.exp(0.1 * rng.standard_normal(PHI.size))
    fit = fit_jamming_divergence(PHI, eta)
    small = fit_jamming_divergence(PHI, law(PHI, 0.3, 0.585) * np.exp(0.01 * rng.standard_normal(PHI.size)))
    assert fit.phi_J_err > 3 * small.phi_J_err > 0


def test_phi_J_stays_above_the_densest_point_even_for_a_falling_viscosity():
    fit = fit_jamming_divergence(PHI, law(PHI, 0.3, 0.585)[::-1])
    assert fit.phi_J > PHI.max()


@pytest.mark.parametrize("eta, match", [
    ([1.0, -2.0, 3.0], r"index \[1\]"),
    ([1.0, np.inf, 3.0], r"index \[1\]"),
])
def test_bad_viscosities_are_named(eta, match):
    with pytest.raises(DivergenceFitError, match=match):
        fit_jamming_divergence([0.5, 0.52, 0.54], eta)


def test_too_few_points_is_a_clear_error():
    with pytest.raises(DivergenceFitError, match="at least 2 distinct phi"):
        fit_jamming_divergence([0.5, 0.5], [10.0, 11.0])
    with pytest.raises(DivergenceFitError, match="at least 3 distinct phi"):
        fit_jamming_divergence([0.5, 0.52], [10.0, 11.0], free_exponent=True)
