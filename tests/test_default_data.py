"""Making the shipped default dataset from sweeps (scalingrheo.data.make_default_data), and the file itself."""

from __future__ import annotations

import json
import math
import re
import warnings
from importlib import resources

import numpy as np
import pytest

from data_schema import FLOW_CURVES, read_dataset
from scalingrheo.data.make_default_data import (
    COMMANDS, OSP_COMMANDS, build_activity_flow_curves, build_osp_flow_curves, build_passive_flow_curves,
    f_r_for_sigma_star, main, osp_note, plan_activity,
)
from scalingrheo.data import ACTIVITY_DATA, DEFAULT_DATA, PASSIVE_N1000_DATA, SHIPPED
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
    flow = build_activity_flow_curves([tmp_path / "flow", tmp_path / "activity"])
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


def test_osp_scans_join_the_passive_points_and_replace_their_twins(tmp_path):
    # stage 1 and 2 as above (toy runner), then an OSP sweep whose Gamma_dot = 0 points repeat two of
    # stage 1's state points (phi, f_r) at a larger N
    stage1 = Sweep(phi=(0.50, 0.56), f_r=(300.0, 30.0, 0.0), N=(20,), strain=(1.0,),
                   settings={"sample_every": 0.01, "checkpoint_every": 0.5}, base_seed=1, name="stage1")
    assert run_sweep(stage1, tmp_path / "flow", runner=ar1_runner, progress=False).ok
    # stage 2 at an f_r of its own, as the shipped one (f_r for sigma* = 7.29): at a stage-1 f_r its
    # sigma_a* = 0 run would be stage 1's run again (same seed), which collect counts once
    stage2 = Sweep(phi=(0.56,), f_r=(22.0,), sigma_a_star=(0.0, 100.0), N=(20,), strain=(1.0,),
                   settings={"sample_every": 0.01, "checkpoint_every": 0.5}, base_seed=1, name="stage2")
    assert run_sweep(stage2, tmp_path / "activity", runner=ar1_runner, progress=False).ok
    activity = build_activity_flow_curves([tmp_path / "flow", tmp_path / "activity"])
    path = tmp_path / "activity.nc"
    activity.to_netcdf(path)
    osp = Sweep(phi=(0.56,), f_r=(0.0,), osp_rate=(0.0, 3.0, 10.0), N=(40,), strain=(1.0,),
                settings={"sample_every": 0.005, "checkpoint_every": 0.5, "osp_frequency": 100.0}, base_seed=1, name="osp")
    assert run_sweep(osp, tmp_path / "osp", runner=ar1_runner, progress=False).ok

    flow = build_osp_flow_curves([tmp_path / "osp"], passive=path)
    FLOW_CURVES.validate(flow)
    assert flow.attrs["perturbation_name"] == "osp_rate"
    assert "sigma_a_star" not in flow
    source = flow["source"].values.astype(str)
    pert = flow["perturbation"].values
    # 6 + 1 passive points of the activity set (its sigma_a* = 100 point is left out), one of them
    # (phi 0.56, f_r 0) replaced by the OSP sweep's Gamma_dot = 0 run; 3 OSP points
    assert flow.sizes["point"] == 7 - 1 + 3
    assert sorted(pert.tolist()) == [0.0] * 7 + [3.0, 10.0]
    assert sum(x.startswith("osp/points/") for x in source) == 3
    prov = json.loads(flow.attrs["provenance"])
    assert prov["commands"] == list(COMMANDS + OSP_COMMANDS)
    assert prov["N"] == [20, 40] and prov["N_by_stage"] == {"passive flow curves": [20], "osp scans": [40]}
    # the note names the N of this build (from its provenance), not those of the shipped set
    note = flow.attrs["perturbation_note"]
    assert note == osp_note(prov)
    assert "The OSP scans are at N = 40, the passive flow curves at N = 20;" in note and "N = 500" not in note
    assert "N = 1, 2, the passive flow curves at N = 3;" in osp_note({"N_by_stage": {"passive flow curves": [3],
                                                                                     "osp scans": [1, 2]}})
    (twin,) = prov["replaced"]
    assert twin["phi"] == 0.56 and math.isinf(twin["gamma_dot_star"]) and twin["kept"].startswith("osp/points/")
    assert twin["removed"] not in source and twin["kept"] in source
    assert prov["passive_from"]["file"] == "activity.nc" and prov["passive_from"]["provenance"]["N"] == [20]
    # the toy's g lowers eta_r with Gamma_dot at sigma* = inf, as OSP does in the simulator
    scan = np.char.startswith(source, "osp/")
    eta = flow["eta_r"].values[scan][np.argsort(pert[scan])]
    assert eta[0] > eta[1] > eta[2]
    with pytest.raises(ValueError, match="no run with orthogonal superposition"):
        build_osp_flow_curves([tmp_path / "flow"], passive=path)


def test_an_earlier_default_set_keeps_the_osp_points_a_new_sweep_did_not_rerun(tmp_path):
    # a stage-3 sweep in two sittings whose first directory is gone: the set made after the first
    # sitting holds its points, and the second build keeps those the second sweep did not rerun
    stage1 = Sweep(phi=(0.56,), f_r=(30.0, 0.0), N=(20,), strain=(1.0,),
                   settings={"sample_every": 0.01, "checkpoint_every": 0.5}, base_seed=1, name="stage1")
    assert run_sweep(stage1, tmp_path / "flow", runner=ar1_runner, progress=False).ok
    passive = tmp_path / "activity.nc"
    build_activity_flow_curves([tmp_path / "flow"]).to_netcdf(passive)
    settings = {"sample_every": 0.005, "checkpoint_every": 0.5, "osp_frequency": 100.0}
    first = Sweep(phi=(0.56,), f_r=(0.0,), osp_rate=(0.0, 3.0), N=(40,), strain=(1.0,), settings=settings,
                  base_seed=1, name="osp")
    assert run_sweep(first, tmp_path / "one" / "osp", runner=ar1_runner, progress=False).ok
    earlier = build_osp_flow_curves([tmp_path / "one" / "osp"], passive=passive)
    earlier_path = tmp_path / "default_1.nc"
    earlier.to_netcdf(earlier_path)
    # the second sitting reruns Gamma_dot = 3 (same state point id) and adds 10, at phi 0.56 and f_r 30
    second = Sweep(phi=(0.56,), f_r=(0.0, 30.0), osp_rate=(3.0, 10.0), N=(40,), strain=(1.0,), settings=settings,
                   base_seed=1, name="osp")
    assert run_sweep(second, tmp_path / "two" / "osp", runner=ar1_runner, progress=False).ok
    flow = build_osp_flow_curves([tmp_path / "two" / "osp"], passive=passive, previous=earlier_path)
    FLOW_CURVES.validate(flow)
    source = flow["source"].values.astype(str)
    earlier_source = earlier["source"].values.astype(str)
    assert len(set(source)) == source.size                       # the rerun point is there once
    osp = np.char.startswith(source, "osp/")
    assert osp.sum() == 2 + 4 - 1                                # first sitting's 2, second's 4, one shared
    prov = json.loads(flow.attrs["provenance"])
    (kept,) = prov["previous"]["kept"]                           # only the Gamma_dot = 0 point is taken from before
    k = int(np.flatnonzero(source == kept)[0])
    assert flow["perturbation"].values[k] == 0 and kept in earlier_source
    j = int(np.flatnonzero(earlier_source == kept)[0])
    assert flow["eta_r"].values[k] == earlier["eta_r"].values[j]  # its numbers come over unchanged
    assert prov["previous"]["file"] == "default_1.nc"
    assert prov["N_by_stage"]["osp scans"] == [40] and flow.attrs["perturbation_note"] == osp_note(prov)
    assert prov["cost_by_stage"]["osp scans"]["points"] == 2 + 4       # the scans of both sittings, counted once
    assert prov["cost"]["points"] == 2 + 4 + 2                          # and the two passive runs
    # the twin rule still holds: the f_r = 0 passive point of the activity set was replaced in the first build,
    # and is replaced again by the kept Gamma_dot = 0 run
    assert len(prov["replaced"]) == 1 and prov["replaced"][0]["kept"] == kept
    with pytest.raises(ValueError, match="not a default set made by build-osp"):
        build_osp_flow_curves([tmp_path / "two" / "osp"], passive=passive, previous=passive)
    # a sitting that ran only Gamma_dot = 0 points (collected without a perturbation variable) joins too
    third = Sweep(phi=(0.56,), f_r=(30.0,), osp_rate=(0.0,), N=(40,), strain=(1.0,), settings=settings,
                  base_seed=1, name="osp")
    assert run_sweep(third, tmp_path / "three" / "osp", runner=ar1_runner, progress=False).ok
    again = build_osp_flow_curves([tmp_path / "three" / "osp"], passive=passive, previous=earlier_path)
    assert again.attrs["perturbation_name"] == "osp_rate" and "sigma_a_star" not in again
    assert np.char.startswith(again["source"].values.astype(str), "osp/").sum() == 2 + 1
    with pytest.raises(ValueError, match="no run with orthogonal superposition"):
        build_osp_flow_curves([tmp_path / "three" / "osp"], passive=passive)


def test_the_scans_of_an_earlier_set_join_passive_curves_kept_as_run_files(tmp_path, capsys):
    # the passive curves remade at a larger N in sittings whose sweep directories are gone (their runs
    # kept as files), joined to the OSP scans of the default set without rerunning them
    settings = {"sample_every": 0.01, "checkpoint_every": 0.5}
    stage1 = Sweep(phi=(0.56,), f_r=(30.0, 0.0), N=(20,), strain=(1.0,), settings=settings, base_seed=1, name="stage1")
    assert run_sweep(stage1, tmp_path / "flow", runner=ar1_runner, progress=False).ok
    activity = tmp_path / "activity.nc"
    build_activity_flow_curves([tmp_path / "flow"]).to_netcdf(activity)
    osp = Sweep(phi=(0.56,), f_r=(0.0,), osp_rate=(0.0, 3.0), N=(40,), strain=(1.0,),
                settings={**settings, "sample_every": 0.005, "osp_frequency": 100.0}, base_seed=1, name="osp")
    assert run_sweep(osp, tmp_path / "osp", runner=ar1_runner, progress=False).ok
    earlier = build_osp_flow_curves([tmp_path / "osp"], passive=activity)
    earlier_path = tmp_path / "default_1.nc"
    earlier.to_netcdf(earlier_path)

    big = Sweep(phi=(0.50, 0.56), f_r=(30.0, 0.0), N=(80,), strain=(1.0,), settings=settings, base_seed=1, name="big")
    assert run_sweep(big, tmp_path / "big", runner=ar1_runner, progress=False).ok
    kept = tmp_path / "kept"
    kept.mkdir()
    times = {}
    for k, status in enumerate(sorted((tmp_path / "big" / "points").glob("*/status.json"))):
        name = f"{k:02d}.nc"
        (kept / name).write_bytes((status.parent / "run.nc").read_bytes())
        times[name] = {"elapsed_s": 10.0 + k, "resumed": k == 1}
    (kept / "wall_times.json").write_text(json.dumps(times))
    (tmp_path / "big.toml").write_text(big.to_toml())
    # a second packing of one point, from a sweep of its own (its replica attribute is 0 as well)
    more = Sweep(phi=(0.56,), f_r=(30.0,), N=(80,), strain=(1.0,), settings=settings, seeds=(2,), name="more")
    assert run_sweep(more, tmp_path / "more", runner=ar1_runner, progress=False).ok
    (tmp_path / "more.toml").write_text(more.to_toml())
    (kept / "more").mkdir()
    (kept / "more" / "m0.nc").write_bytes(next((tmp_path / "more" / "points").glob("*/run.nc")).read_bytes())
    (kept / "more" / "wall_times.json").write_text(json.dumps({"m0.nc": {"elapsed_s": 4.0, "resumed": False}}))
    runs = sorted(kept.glob("*.nc")) + [kept / "more" / "m0.nc"]
    passive = build_passive_flow_curves(runs, commands=("make it",), sweep_file=[tmp_path / "big.toml", tmp_path / "more.toml"],
                                        wall_times=[kept / "wall_times.json", kept / "more" / "wall_times.json"])
    FLOW_CURVES.validate(passive)
    prov = json.loads(passive.attrs["provenance"])
    assert prov["N"] == [80] and prov["commands"] == ["make it"] and "N = 80" in passive.attrs["origin"]
    assert prov["cost"] == {"points": 5, "wall_s_total": 50.0, "wall_s_median": 11.0, "resumed": ["01.nc"]}
    assert list(prov["sweep_files"]) == ["big", "more"] and "phi" in prov["sweep_files"]["big"]
    # the two packings of (0.56, f_r 30) are two points, replicas 0 and 1
    pair = (passive["phi"].values == 0.56) & np.isclose(passive["gamma_dot_star"].values, 6 * math.pi / 30)
    assert sorted(passive["replica"].values[pair].tolist()) == [0, 1]
    passive_path = tmp_path / "passive_80.nc"
    passive.to_netcdf(passive_path)

    flow = build_osp_flow_curves([], passive=passive_path, previous=earlier_path)
    FLOW_CURVES.validate(flow)
    source = flow["source"].values.astype(str)
    earlier_source = earlier["source"].values.astype(str)
    scans = np.char.startswith(source, "osp/")
    # the scans come over unchanged, every one of them
    assert sorted(source[scans]) == sorted(earlier_source[np.char.startswith(earlier_source, "osp/")])
    for k in np.flatnonzero(scans):
        j = int(np.flatnonzero(earlier_source == source[k])[0])
        assert flow["eta_r"].values[k] == earlier["eta_r"].values[j]
    # the passive points are all five N = 80 runs: the one the scans also ran at Gamma_dot = 0 (phi 0.56,
    # f_r 0) stays beside the scan's run, because it ran at the larger N (the N = 20 twin was replaced)
    assert (~scans).sum() == 5 and all(x.startswith(str(kept)) for x in source[~scans])
    assert not any(x.startswith("flow/") for x in source)
    prov = json.loads(flow.attrs["provenance"])
    assert prov["N_by_stage"] == {"passive flow curves": [80], "osp scans": [40]} and prov["N"] == [40, 80]
    note = flow.attrs["perturbation_note"]
    assert "The OSP scans are at N = 40, the passive flow curves at N = 80;" in note and "both runs are kept" in note
    assert prov["replaced"] == []
    (twin,) = prov["twins_kept"]
    assert twin["phi"] == 0.56 and math.isinf(twin["gamma_dot_star"])
    assert twin["passive"].startswith(str(kept)) and twin["scan"].startswith("osp/points/")
    assert twin["passive"] in source and twin["scan"] in source
    assert prov["rebuilt_from"]["file"] == "default_1.nc" and prov["rebuilt_from"]["passive_from"] == "activity.nc"
    # the commands and costs of both stages: the scans' sweep (2 runs) and the 5 passive runs
    assert prov["commands"] == list(COMMANDS + OSP_COMMANDS) + ["make it"]
    assert prov["cost"]["points"] == 2 + 5
    assert prov["passive_from"]["file"] == "passive_80.nc"

    with pytest.raises(ValueError, match="not a passive run"):
        build_passive_flow_curves([tmp_path / "osp"])
    with pytest.raises(ValueError, match="no scans to build from"):
        build_osp_flow_curves([], passive=passive_path)
    with pytest.raises(ValueError, match="not a default set made by build-osp"):
        build_osp_flow_curves([], passive=passive_path, previous=passive_path)
    # the command line: one sentence and exit code 2
    capsys.readouterr()
    assert main(["build-osp", "--passive", str(passive_path), "-o", str(tmp_path / "x.nc")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no scans to build from" in err and not (tmp_path / "x.nc").exists()


def test_shipped_activity_set_is_simulator_output_small_and_complete():
    path = resources.files("scalingrheo.data").joinpath(ACTIVITY_DATA)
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


def test_shipped_default_set_has_osp_scans_that_dethicken():
    with resources.as_file(resources.files("scalingrheo.data").joinpath(DEFAULT_DATA)) as real:
        assert real.stat().st_size < 5e6
        flow = read_dataset(real, "flow_curves")
    prov = json.loads(flow.attrs["provenance"])
    assert prov["simulated"] is True and flow.attrs["perturbation_name"] == "osp_rate"
    assert flow.attrs["perturbation_note"] == osp_note(prov) and prov["N_by_stage"]["osp scans"] == [500]
    assert "sigma_a_star" not in flow
    # the passive points come from a set shipped beside it; every one of them is here, or replaced by an
    # OSP-sweep run of the same state point (only where that run has the larger N)
    assert prov["passive_from"]["file"] in SHIPPED.values()
    with resources.as_file(resources.files("scalingrheo.data").joinpath(prov["passive_from"]["file"])) as real:
        passive_set = read_dataset(real, "flow_curves")
    source = flow["source"].values.astype(str)
    passive = passive_set["source"].values.astype(str)
    if "sigma_a_star" in passive_set:
        passive = passive[passive_set["sigma_a_star"].values == 0]
    replaced = {r["removed"]: r["kept"] for r in prov["replaced"]}
    assert all((s in source) != (s in replaced) for s in passive)
    assert all(k in source for k in replaced.values())
    assert all(t["passive"] in source and t["scan"] in source for t in prov["twins_kept"])
    # the OSP scans dethicken: at each (phi, gamma_dot*) with a scan, the viscosity and the frictional
    # contacts at the largest Gamma_dot lie below their Gamma_dot = 0 values by more than 2 combined
    # standard errors; at least two volume fractions have a scan of three or more levels
    phi, gds, pert = (np.asarray(flow[n].values, float) for n in ("phi", "gamma_dot_star", "perturbation"))
    eta, eta_err, n_fc, n_fc_err = (np.asarray(flow[n].values, float) for n in ("eta_r", "eta_r_err", "n_fc", "n_fc_err"))
    osp = np.char.startswith(source, "osp/")
    replica = np.asarray(flow["replica"].values, int)
    scans = {(p, g, r) for p, g, r in zip(phi[osp & (pert > 0)], gds[osp & (pert > 0)], replica[osp & (pert > 0)])}
    assert len({r for _, _, r in scans}) >= 2                   # the scans ran with two seeds or more
    long_scans = 0
    for p, g, r in scans:                                          # each seed's scan on its own
        here = osp & (phi == p) & (gds == g) & (replica == r)
        base, top = np.flatnonzero(here & (pert == 0)), np.flatnonzero(here & (pert == pert[here].max()))
        assert base.size == 1 and top.size == 1, (p, g, r)
        (b,), (t,) = base, top
        assert eta[b] - eta[t] > 2 * math.hypot(eta_err[b], eta_err[t]), (p, g, eta[b], eta[t])
        assert n_fc[b] - n_fc[t] > 2 * math.hypot(n_fc_err[b], n_fc_err[t]), (p, g, n_fc[b], n_fc[t])
        long_scans += np.unique(pert[here]).size >= 3
    assert long_scans >= 2


def test_shipped_passive_curves_at_n1000_are_the_default_sets_passive_points():
    """The N = 1000 passive flow curves (sweeps passive_N1000.toml and passive_N1000_packings.toml, runs kept in
    docs/benchmarks/data/): every state point of stage 1, more packings at the frictional end, and the passive
    points of the default set."""
    with resources.as_file(resources.files("scalingrheo.data").joinpath(PASSIVE_N1000_DATA)) as real:
        assert real.stat().st_size < 1e6
        flow = read_dataset(real, "flow_curves")
    prov = json.loads(flow.attrs["provenance"])
    assert prov["simulated"] is True and prov["N"] == [1000] and prov["integrator"] == ["inertial"]
    assert set(prov["sweep_files"]) == {"passive_N1000", "passive_N1000_packings"}
    phi, s = (np.asarray(flow[n].values, float) for n in ("phi", "sigma_star"))
    gds, replica = np.asarray(flow["gamma_dot_star"].values, float), np.asarray(flow["replica"].values, int)
    assert np.all(flow["valid"].values) and "perturbation" not in flow and np.all(flow["sigma_a_star"].values == 0)
    # stage 1's 5 phi x 7 f_r with packing 0, each curve from sigma* < 0.02 to inf
    first = replica == 0
    assert first.sum() == 35 and np.unique(phi[first]).tolist() == pytest.approx([0.50, 0.54, 0.55, 0.56, 0.565])
    for p in np.unique(phi):
        curve = first & (phi == p)
        assert np.isinf(s[curve]).sum() == 1 and s[curve][np.isfinite(s[curve])].min() < 0.02
    # the later packings (replicas 1, 2, ...) only at the packing sweep's state points, numbered without gaps
    later = [(round(float(a), 6), float(f"{b:.6g}")) for a, b in zip(phi[~first], gds[~first])]
    planned = {(a, float(f"{6 * math.pi / f if f else math.inf:.6g}")) for a in (0.55, 0.56, 0.565) for f in (30, 10, 0)}
    assert later and set(later) <= planned
    for a, b in set(later):
        here = np.isclose(phi, a) & (np.isclose(gds, b, rtol=1e-5) | (np.isinf(gds) & math.isinf(b)))
        assert sorted(replica[here].tolist()) == list(range(here.sum()))
    # the default set's passive points are these
    with resources.as_file(resources.files("scalingrheo.data").joinpath(DEFAULT_DATA)) as real:
        default = json.loads(read_dataset(real, "flow_curves").attrs["provenance"])
    assert default["passive_from"]["file"] == PASSIVE_N1000_DATA and default["N_by_stage"]["passive flow curves"] == [1000]


def _finite_stress_osp_scans():
    """The shipped default set and the mask of its OSP scan points at finite stress (f_r = 30) with Gamma_dot > 0."""
    with resources.as_file(resources.files("scalingrheo.data").joinpath(DEFAULT_DATA)) as real:
        flow = read_dataset(real, "flow_curves")
    source = flow["source"].values.astype(str)
    gds, pert = (np.asarray(flow[n].values, float) for n in ("gamma_dot_star", "perturbation"))
    held = np.char.startswith(source, "osp/") & np.isfinite(gds) & (pert > 0) & flow["valid"].values.astype(bool)
    return flow, held


def test_shipped_osp_scans_at_finite_stress_follow_the_product_form():
    """The scaling form lets OSP act only through f(sigma*) g(Gamma_dot): one g must describe the scans at
    sigma* = inf and those at f_r = 30 together with the passive curves (docs/validation.md section 6.2).

    The f_r = 30 scans are in the fit here, but no parameter is theirs alone: C(phi) is fixed by the passive
    curves, f by the stresses of every curve, g by the scans at sigma* = inf as much as by these. (Held out,
    they are not predicted by a determined fit: the next test.)"""
    from scalingrheo.collapse import fit_collapse

    flow, held = _finite_stress_osp_scans()
    phi, gds, pert = (np.asarray(flow[n].values, float) for n in ("phi", "gamma_dot_star", "perturbation"))
    assert np.unique(phi[held]).size >= 2 and held.sum() >= 6       # two or more phi, a scan of >= 3 levels each
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_collapse(flow)
    assert fit.model.perturbation is not None
    assert fit.verdict("sigma_a0") == "determined" and fit.verdict("alpha") == "determined"
    eta, sigma = flow["eta_r"].values[held], flow["sigma_star"].values[held]
    with_g = fit.predict(phi[held], sigma, pert[held])
    without_g = fit.predict(phi[held], sigma, np.zeros(held.sum()))
    log_g, log_1 = np.log(eta / with_g), np.log(eta / without_g)
    # at every scanned state point (phi, gamma_dot*, Gamma_dot) the packings lie nearer the product form than
    # g = 1, in their mean (one packing's scatter, up to a factor 1.3 at phi = 0.56, is as large as g's effect at
    # Gamma_dot = 1), every point lies within a factor 1.5 of it, and OSP has lowered eta_r below g = 1 by more
    # than a factor 1.5 at the largest level
    states = np.unique(np.stack([phi[held], gds[held], pert[held]]), axis=1).T
    assert states.shape[0] < held.sum()                              # two packings or more per state point
    for p, g, level in states:
        here = (phi[held] == p) & (gds[held] == g) & (pert[held] == level)
        assert abs(log_g[here].mean()) < abs(log_1[here].mean()), (p, level, eta[here], with_g[here], without_g[here])
    assert np.all(np.abs(log_g) < np.log(1.5)), (eta, with_g)
    top = pert[held] == pert[held].max()
    assert np.all(np.abs(log_1[top]) > np.log(1.5)), (eta[top], without_g[top])


def test_without_the_finite_stress_scans_the_fit_says_it_does_not_determine_the_crossover():
    """Held out, the f_r = 30 scans would test the product form only if the rest of the set determined the fit's
    prediction there. It does not: the fit without them has several minima of nearly the same chi-square, whose
    predictions at phi = 0.56 differ by a factor 1.5 and more (docs/validation.md section 6.2), and the crossover
    width w is not determined at any of the ones we know (at its bound at chi-square 449.8, open at 439.2 and
    401.9). So the check is that the fit says so, not which minimum it reports."""
    from scalingrheo.collapse import fit_collapse

    flow, held = _finite_stress_osp_scans()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = fit_collapse(flow.isel(point=np.flatnonzero(~held)))
    assert fit.verdict("w") != "determined"
    # the multistart also starts at w = 0.1 and 10 (collapse.W_STARTS); from the guess w = 1 alone it ended at
    # 449.8, with delta and w at their bounds and no other minimum listed
    assert fit.chisqr < 449.0
    # and says it on the console, naming w
    said = [str(c.message) for c in caught]
    assert any(re.search(r"(not determined by these data|at a bound|bounded on one side only).*\bw\b", m, re.I)
               for m in said), said
