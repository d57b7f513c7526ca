"""Making the shipped default dataset from sweeps (scalingrheo.data.make_default_data), and the file itself."""

from __future__ import annotations

import json
import math
from importlib import resources

import numpy as np
import pytest

from data_schema import FLOW_CURVES, read_dataset
from scalingrheo.data.make_default_data import (
    COMMANDS, build_default_flow_curves, f_r_for_sigma_star, plan_activity,
)
from scalingrheo.data import DEFAULT_DATA
from simulator.sweep import Sweep, run_sweep
from test_sweep_runners import ar1_runner, toy_steady


def test_f_r_comes_from_eta_r_interpolated_in_inverse_stress_including_sigma_inf():
    # eta_r = 10 exp(2 / sigma*): ln eta_r is linear in 1/sigma*, so the interpolation is exact,
    # also in the last bracket whose upper end is sigma* = inf (1/sigma* = 0)
    s = np.array([0.5, 1.0, 4.0, math.inf])
    eta = 10 * np.exp(2 / s)
    for target in (0.7, 2.0, 7.29):
        expected = 10 * math.exp(2 / target) / target
        assert f_r_for_sigma_star(s, eta, target) == pytest.approx(expected, rel=1e-12)
        assert f_r_for_sigma_star(s[::-1], eta[::-1], target, force_unit=3.0) == pytest.approx(3 * expected, rel=1e-12)
    with pytest.raises(ValueError, match="not bracketed.*add f_r values"):
        f_r_for_sigma_star(s, eta, 0.1)
    with pytest.raises(ValueError, match="not bracketed"):
        f_r_for_sigma_star(s[:3], eta[:3], 7.29)


def test_two_stage_sweeps_give_a_valid_set_with_the_scans_at_the_target(tmp_path):
    stage1 = Sweep(phi=(0.50, 0.56), f_r=(3000.0, 300.0, 100.0, 30.0, 10.0, 3.0, 0.0), N=(20,), strain=(1.0,),
                   settings={"sample_every": 0.01, "checkpoint_every": 0.5}, base_seed=1, name="stage1")
    assert run_sweep(stage1, tmp_path / "flow", runner=ar1_runner, progress=False).ok
    text = plan_activity(tmp_path / "flow", tmp_path / "activity.toml", target=7.29, sigma_a_star=(0.0, 100.0))
    stage2 = Sweep.from_toml(tmp_path / "activity.toml")
    assert stage2.zip == ("phi", "f_r") and stage2.settings["sample_every"] == 0.01 and stage2.N == (20,)
    for point in stage2.state_points():
        if point.config.f_a == 0:
            # the toy runner's exact sigma* at the planned f_r is near 7.29 (log-linear interpolation
            # between neighbours a factor ~3 apart, rounded to 3 digits)
            assert toy_steady(point.config)[1] == pytest.approx(7.29, rel=0.15)
    assert "phi = 0.5: f_r =" in text
    only = plan_activity(tmp_path / "flow", tmp_path / "only.toml", target=7.29, only_phi=[0.56])
    assert Sweep.from_toml(tmp_path / "only.toml").phi == (0.56,) and "phi = 0.5:" not in only
    with pytest.raises(ValueError, match=r"no passive runs at phi = \[0.6\]"):
        plan_activity(tmp_path / "flow", tmp_path / "bad.toml", only_phi=[0.6])
    assert run_sweep(stage2, tmp_path / "activity", runner=ar1_runner, progress=False).ok
    flow = build_default_flow_curves([tmp_path / "flow", tmp_path / "activity"])
    FLOW_CURVES.validate(flow)
    assert flow.sizes["point"] == 14 + 4
    prov = json.loads(flow.attrs["provenance"])
    assert prov["simulated"] is True and prov["commands"] == list(COMMANDS)
    assert prov["N"] == [20] and prov["strain"] == [1.0]
    assert set(prov["sweep_files"]) == {"flow", "activity"} and "zip" in prov["sweep_files"]["activity"]
    assert prov["cost"]["points"] == 18
    assert prov["collect"]["inputs"] == [str(tmp_path / "flow"), str(tmp_path / "activity")]  # as given, not resolved
    assert "n_fc" in flow and np.isinf(flow["sigma_star"].values).sum() == 2
    source = flow["source"].values.astype(str)
    assert sum(x.startswith("flow/points/") for x in source) == 14 and sum(x.startswith("activity/points/") for x in source) == 4


def test_shipped_default_set_is_simulator_output_small_and_complete():
    path = resources.files("scalingrheo.data").joinpath(DEFAULT_DATA)
    with resources.as_file(path) as real:
        assert real.stat().st_size < 5e6
        flow = read_dataset(real, "flow_curves")
    prov = json.loads(flow.attrs["provenance"])
    assert prov["simulated"] is True and not prov.get("synthetic")
    assert "simulator" in flow.attrs["origin"]
    phi, s, sa = (np.asarray(flow[n].values, dtype=float) for n in ("phi", "sigma_star", "sigma_a_star"))
    assert phi.min() == pytest.approx(0.50) and phi.max() == pytest.approx(0.565)
    assert np.isinf(s).sum() == np.unique(phi).size                     # sigma* = inf on every curve
    assert s[np.isfinite(s)].min() < 0.02
    assert sa.max() == pytest.approx(200)
    assert np.all(np.isfinite(flow["n_fc"].values)) and np.all(flow["n_fc_err"].values >= 0)
    # stage 2: at three phi a scan up to sigma_a* = 200 whose passive point sits near sigma* = 7.29
    # (the f_r was interpolated from stage 1; a 3-strain run's sigma* scatters by tens of per cent)
    source = flow["source"].values.astype(str)
    scan = np.char.startswith(source, "activity/")
    assert np.unique(phi[scan]).tolist() == pytest.approx([0.50, 0.54, 0.56])
    passive_scan = scan & (sa == 0)
    assert np.all(np.abs(np.log(s[passive_scan] / 7.29)) < np.log(2.0)), s[passive_scan]
