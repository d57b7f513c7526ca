"""The scaling pieces: limits of the crossover form, gauge invariance, and edge values."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scalingrheo.models import (ScalingModel, asymptote_F, crossover_F, log_cardy_H, onset_f,
                                perturbation_g, to_gauge, wyart_cates_F)


@given(F0=st.floats(0.1, 10), A=st.floats(0.01, 10), delta=st.floats(1.05, 3.5), w=st.floats(0.3, 5))
@settings(max_examples=60, deadline=None)
def test_crossover_has_both_limits(F0, A, delta, w):
    if abs(delta - 2) < 0.05:
        delta += 0.1
    xi0 = (A / F0) ** (1 / (delta - 2))
    far, near = xi0 * 1e7, xi0 * 1e-7
    assert np.exp(log_cardy_H(far, F0, A, delta, w)) == pytest.approx(F0 * far**-2, rel=1e-3)
    assert np.exp(log_cardy_H(near, F0, A, delta, w)) == pytest.approx(A * near**-delta, rel=1e-3)


def test_crossover_F_ends():
    x = np.array([-0.5, 0.0, 1e-12, 1 - 1e-9, 1.0, 2.0, np.nan])
    F = crossover_F(x, 2.0, 0.5, 1.5, 1.0)
    assert F[0] == F[1] == 2.0
    assert F[2] == pytest.approx(2.0, rel=1e-9)
    assert F[3] == pytest.approx(0.5 * 1e-9**-1.5, rel=1e-6)
    assert np.isinf(F[4]) and np.isinf(F[5])
    assert np.isnan(F[6])
    assert float(crossover_F(0.5, 2.0, 0.5, 1.5, 1.0)) == pytest.approx(float(crossover_F(np.array([0.5]), 2.0, 0.5, 1.5, 1.0)[0]))


def test_asymptotes_take_scalars_and_arrays():
    assert float(asymptote_F(0.5, 1.0, 2.0)) == 4.0
    assert np.isinf(asymptote_F(1.0, 1.0, 2.0))
    np.testing.assert_array_equal(wyart_cates_F(np.array([0.0, 0.5, 3.0]), 2.0), [2.0, 8.0, np.inf])


def test_f_and_g_at_their_edges():
    with np.errstate(divide="raise", over="raise", invalid="raise"):  # underflow to 0 is the answer
        assert onset_f(np.inf, 0.25, 1.0) == 1.0
        assert onset_f(0.0, 0.25, 1.0) == 0.0
        assert onset_f(1e-300, 0.25, 0.75) == 0.0
        assert perturbation_g(0.0, 125.0, 3.2) == 1.0
        assert perturbation_g(1e6, 125.0, 3.2) == 0.0


def test_gauge_change_leaves_viscosity_unchanged():
    model = ScalingModel(crossover="asymptote", anisotropy="linear", perturbation="stretched_exp")
    p = {"sigma0": 0.25, "beta": 1.0, "sigma_a0": 125.0, "alpha": 3.2, "phi0": 0.64, "c1": 0.3, "c0": -0.11, "A": 0.4, "delta": 1.5}
    phi = np.array([0.5, 0.55, 0.56])
    sigma = np.array([0.1, 1.0, 10.0])
    sigma_a = np.array([0.0, 50.0, 150.0])
    x_c = 25.0
    q = to_gauge(p, model, x_c)
    x = model.x(p, phi, sigma, sigma_a)
    x_gauged = np.exp(model.log_f(q, sigma) + model.log_g(q, sigma_a)) * model.C(q, phi) / (q["phi0"] - phi)
    np.testing.assert_allclose(x_gauged, x_c * x)
    eta_gauged = q["A"] * (x_c - x_gauged) ** -q["delta"] / (q["phi0"] - phi) ** 2
    np.testing.assert_allclose(eta_gauged, model.eta_r(p, phi, sigma, sigma_a), rtol=1e-12)


def test_model_knows_its_parameters_and_round_trips():
    model = ScalingModel(anisotropy="per_phi", phis=(0.5, 0.55), perturbation=None)
    assert model.parameter_names == ["sigma0", "beta", "phi0", "C_0", "C_1", "F0", "A", "delta", "w"]
    assert ScalingModel.from_json(model.to_json()) == model
    with pytest.raises(ValueError, match="not among the model's volume fractions"):
        model.C({"C_0": 1.0, "C_1": 2.0}, [0.52])
    with pytest.raises(ValueError, match="needs the volume fractions"):
        ScalingModel(anisotropy="per_phi")


def test_jammed_states_are_infinite_not_nan():
    model = ScalingModel(crossover="wyart_cates", anisotropy="linear", perturbation=None)
    p = {"sigma0": 0.25, "beta": 1.0, "phi0": 0.64, "c1": 0.0, "c0": 0.06, "F0": 1.0}
    eta = model.eta_r(p, np.array([0.6, 0.64, 0.7, 0.5]), np.array([1e3, 1.0, 1.0, 1e-3]))
    assert np.isinf(eta[:3]).all()
    assert np.isfinite(eta[3])
