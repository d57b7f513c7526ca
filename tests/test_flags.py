"""One verdict and one text for meaningless points, whether imported or collected from runs."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from scalingrheo.importers.collect import collect_run
from scalingrheo.flags import HUGE_VISCOSITY, point_flags, stress_flag, viscosity_flag
from simulator.config import SimulationConfig
from test_sweep_runners import ar1_runner


@pytest.mark.parametrize("eta_r, sigma_star, expected", [
    (10.0, 0.5, []),
    (10.0, math.inf, []),  # a run without repulsion (f_r = 0)
    (-3.2, 0.5, ["eta_r <= 0 (-3.2)"]),
    (0.0, 0.5, ["eta_r <= 0 (0)"]),
    (1e15, 0.5, ["eta_r > 1e+08 (1e+15)"]),
    (math.inf, 0.5, ["eta_r > 1e+08 (inf)"]),
    (math.nan, 0.5, ["eta_r is NaN"]),
    (10.0, -1.0, ["sigma_star <= 0 (-1)"]),
    (10.0, math.nan, ["sigma_star is NaN"]),
    (-1.0, 0.0, ["eta_r <= 0 (-1)", "sigma_star <= 0 (0)"]),
])
def test_point_flags(eta_r, sigma_star, expected):
    assert point_flags(eta_r, sigma_star) == expected


def test_only_sigma_star_may_be_infinite():
    assert stress_flag(math.inf, "sigma_star") == ""
    assert stress_flag(math.inf, "sigma") == "sigma is infinite"
    assert viscosity_flag(2.0, "eta", huge=1.0) == "eta > 1 (2)"


@given(st.floats(allow_nan=True, allow_infinity=True), st.floats(min_value=1e-300, max_value=1e300))
def test_a_point_is_valid_exactly_when_eta_r_is_in_range(eta_r, sigma_star):
    valid = not point_flags(eta_r, sigma_star)
    assert valid == (0 < eta_r <= HUGE_VISCOSITY)


def test_collected_runs_get_the_importers_texts():
    run = ar1_runner(SimulationConfig(phi=0.52, N=20, strain=6.0))
    bad = run.assign(eta_r=-run["eta_r"])
    collected = collect_run(bad, "bad.nc")
    assert not collected.valid
    means = {name: s.mean for name, s in collected.steady.items()}
    assert collected.flag == "; ".join(point_flags(means["eta_r"], means["sigma_star"]))
    assert collected.flag.startswith("eta_r <= 0 (")
