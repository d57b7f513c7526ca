"""Iterating f_r until the measured sigma* hits a target, on the toy runner whose flow curve is known."""

from __future__ import annotations

import math

import pytest

from simulator.config import SimulationConfig
from scalingrheo.targeting import TargetWarning, find_f_r_for_sigma_star
from test_sweep_runners import ar1_runner, toy_eta_r, toy_steady


@pytest.mark.parametrize("phi, sigma_a_star, start_f_r", [(0.55, 0.0, 1.0), (0.5, 150.0, 1e-3), (0.58, 60.0, 50.0)])
def test_reaches_the_paper_sigma_star(phi, sigma_a_star, start_f_r):
    target = 7.29
    config = SimulationConfig.from_sigma_a_star(sigma_a_star, phi=phi, N=20, strain=8.0, f_r=start_f_r)
    result = find_f_r_for_sigma_star(config, target, ar1_runner, tol=0.02, max_iter=12)
    assert result.converged
    assert abs(math.log(result.sigma_star / target)) <= math.log1p(0.02)
    # sigma* = eta_r gamma_dot*/(6 pi) and f_r = 6 pi / gamma_dot* give f_r = eta_r(sigma*) / sigma*
    # in code units: the exact answer of the toy flow curve.
    exact = toy_eta_r(phi, target, config.sigma_a_star) / target
    assert result.f_r == pytest.approx(exact, rel=0.05)
    assert result.config.f_r == result.f_r and result.config.strain == config.strain
    assert toy_steady(result.config)[1] == pytest.approx(target, rel=0.05)
    assert len(result.history) <= 12 and result.history[0][0] == pytest.approx(start_f_r)


def test_short_trial_runs_and_infinite_target():
    config = SimulationConfig(phi=0.5, N=20, strain=50.0)
    calls = []

    def counting_runner(c, *, checkpoint_path=None, progress=True):
        calls.append(c.strain)
        return ar1_runner(c)

    result = find_f_r_for_sigma_star(config, 0.5, counting_runner, tol=0.03, strain=6.0)
    assert result.converged and set(calls) == {6.0} and result.config.strain == 50.0
    assert find_f_r_for_sigma_star(config, math.inf, counting_runner).f_r == 0.0
    with pytest.raises(ValueError, match="target"):
        find_f_r_for_sigma_star(config, -1.0, counting_runner)


def test_gives_up_with_a_warning():
    config = SimulationConfig(phi=0.5, N=20, strain=6.0, f_r=1e4)
    with pytest.warns(TargetWarning, match="not reached"):
        result = find_f_r_for_sigma_star(config, 7.29, ar1_runner, tol=0.001, max_iter=2)
    assert not result.converged and len(result.history) == 2
