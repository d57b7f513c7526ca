"""Runs of a sweep become one flow-curve set; jammed runs are flagged, replicas kept or merged."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from data_schema import FLOW_CURVES, read_dataset, write_dataset
from scalingrheo.cli import main
from scalingrheo.importers.collect import (DuplicateRunWarning, IncompleteSweepWarning, collect_run, collect_runs,
                                          find_runs, merge_replica_points)
from simulator.config import SimulationConfig
from simulator.sweep import Sweep, run_sweep
from test_sweep_runners import ar1_runner, toy_steady



@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    sweep = Sweep(phi=(0.55,), gamma_dot_star=(0.05, 2.0, math.inf), sigma_a_star=(0.0, 150.0), N=(20,),
                  strain=(12.0,), replicas=2, settings={"sample_every": 0.01, "checkpoint_every": 4.0}, name="collect")
    assert run_sweep(sweep, out, runner=ar1_runner, progress=False, max_workers=2).ok
    return out, sweep, collect_runs(out)


def test_every_run_becomes_a_point_with_the_toy_values(sweep_dir):
    out, sweep, ds = sweep_dir
    FLOW_CURVES.validate(ds)
    points = sweep.state_points()
    assert ds.sizes["point"] == len(points)
    assert list(ds["source"].values) == [f"{out.name}/points/{p.id}/run.nc" for p in points]
    assert list(ds["replica"].values) == [p.replica for p in points]
    assert ds["valid"].values.all()
    for k, p in enumerate(points):
        eta_r, sigma_star, n_fc = toy_steady(p.config)
        assert ds["phi"].values[k] == p.config.phi
        assert ds["sigma_a_star"].values[k] == pytest.approx(p.config.sigma_a_star)
        # pulls of the steady means against the exact toy values (noise 5 % with rho = 0.8)
        assert abs(ds["eta_r"].values[k] - eta_r) < 5 * ds["eta_r_err"].values[k]
        if math.isinf(sigma_star):
            assert math.isinf(ds["sigma_star"].values[k])
        else:
            assert ds["sigma_star"].values[k] == pytest.approx(ds["eta_r"].values[k] * p.config.gamma_dot_star / (6 * math.pi))
        assert abs(ds["n_fc"].values[k] - n_fc) < 5 * ds["n_fc_err"].values[k] + 1e-12
    provenance = json.loads(ds.attrs["provenance"])
    assert provenance["points_without_run"] == [] and provenance["merge_replicas"] is False


def test_sources_name_the_directory_whether_one_input_or_several(sweep_dir, tmp_path, monkeypatch):
    # one rule: a run's source is its path from the parent of the directory given
    out, sweep, ds = sweep_dir
    alone = [source for _, source in find_runs(out)]
    assert alone == list(ds["source"].values) and all(s.startswith(f"{out.name}/points/") for s in alone)
    link = tmp_path / "osp"                       # a link keeps the name it was given, not its target's
    link.symlink_to(out, target_is_directory=True)
    tail = [s.removeprefix(f"{out.name}/") for s in alone]
    assert [source for _, source in find_runs(link)] == [f"osp/{t}" for t in tail]
    assert [source for _, source in find_runs([out, link])] == alone + [f"osp/{t}" for t in tail]
    monkeypatch.chdir(out)
    assert [source for _, source in find_runs(".")] == alone
    loose = tmp_path / "loose" / "a"              # no manifest: every run.nc below, the same rule
    loose.mkdir(parents=True)
    (loose / "run.nc").write_bytes((out / tail[0]).read_bytes())
    assert find_runs(tmp_path / "loose") == [(loose / "run.nc", "loose/a/run.nc")]
    assert find_runs(loose / "run.nc") == [(loose / "run.nc", str(loose / "run.nc"))]   # a file: its path as given


def test_replica_errors_are_consistent_with_replica_scatter(sweep_dir):
    out, _, ds = sweep_dir
    eta, err = ds["eta_r"].values, ds["eta_r_err"].values
    # Replicas 0 and 1 of each state point are adjacent. Their difference over its error should
    # scatter like a unit normal: check the mean square is of order one.
    z = (eta[0::2] - eta[1::2]) / np.hypot(err[0::2], err[1::2])
    assert 0.3 < np.mean(z**2) < 2.5


def test_merging_replicas_is_the_inverse_variance_mean(sweep_dir):
    out, sweep, separate = sweep_dir
    merged = collect_runs(out, merge_replicas=True)
    FLOW_CURVES.validate(merged)
    assert merged.sizes["point"] == separate.sizes["point"] // 2 and "replica" not in merged
    for k in range(merged.sizes["point"]):
        m = separate["eta_r"].values[2 * k: 2 * k + 2]
        e = separate["eta_r_err"].values[2 * k: 2 * k + 2]
        w = 1 / e**2
        mean = np.sum(w * m) / np.sum(w)
        chi2 = np.sum(w * (m - mean) ** 2)
        assert merged["eta_r"].values[k] == pytest.approx(mean)
        assert merged["eta_r_err"].values[k] == pytest.approx(np.sqrt(1 / np.sum(w)) * np.sqrt(max(chi2, 1.0)))
        assert merged["source"].values[k] == "+".join(separate["source"].values[2 * k: 2 * k + 2])


def _variant(tmp_path: Path, name: str, scale: float, seed: int = 0, drop_replica: bool = True) -> Path:
    ds = ar1_runner(SimulationConfig(phi=0.52, N=20, strain=6.0, seed=seed))
    ds = ds.assign(eta_r=ds["eta_r"] * scale, sigma_star=ds["sigma_star"] * abs(scale))
    if drop_replica:
        ds.attrs.pop("replica", None)
    return write_dataset(ds, tmp_path / name)


def test_jammed_and_broken_runs_are_flagged_not_dropped(tmp_path):
    paths = [_variant(tmp_path, "ok.nc", 1.0), _variant(tmp_path, "negative.nc", -1.0),
             _variant(tmp_path, "huge.nc", 1e15)]
    ds = collect_runs(paths)
    assert list(ds["valid"].values) == [True, False, False]
    assert ds["flag"].values[0] == ""
    # The same texts as for imported points (scalingrheo.flags).
    assert ds["flag"].values[1].startswith("eta_r <= 0 (")
    assert ds["flag"].values[2].startswith("eta_r > 1e+08 (")
    assert list(ds["source"].values) == [str(p) for p in paths]
    # A flagged set still writes and reads back.
    write_dataset(ds, tmp_path / "flow.nc")
    assert read_dataset(tmp_path / "flow.nc", kind="flow_curves")["valid"].sum() == 1
    assert not collect_runs(paths[:1] + [_variant(tmp_path, "high.nc", 1e10)], eta_r_max=1e12)["flag"].values[1]
    # 1e15 can never be a valid flow-curve point: a larger threshold is refused, not applied
    with pytest.raises(ValueError, match=r"eta_r_max = 1e\+20: expected a threshold in \(0, 1e\+12\]"):
        collect_runs(paths, eta_r_max=1e20)


def test_a_run_given_twice_is_counted_once_and_said(sweep_dir, tmp_path):
    # a kept copy of a finished run beside its sweep directory is one run, not two replicas
    out, sweep, ds = sweep_dir
    first = out / ds["source"].values[0].removeprefix(f"{out.name}/")
    copy = tmp_path / "kept" / "00_copy.nc"
    copy.parent.mkdir()
    copy.write_bytes(first.read_bytes())
    with pytest.warns(DuplicateRunWarning, match=r"1 run\(s\) given twice, each counted once: .*00_copy.nc \(the same run as"):
        both = collect_runs([out, copy])
    assert both.sizes["point"] == ds.sizes["point"]
    np.testing.assert_array_equal(both["eta_r"].values, ds["eta_r"].values)
    assert len(json.loads(both.attrs["provenance"])["duplicate_runs"]) == 1
    # the same state point and seed with another trajectory is a second run (kept, numbered as a replica)
    a = _variant(tmp_path, "a.nc", 1.0, seed=3)
    b = _variant(tmp_path, "b.nc", 1.01, seed=3)
    assert collect_runs([a, b]).sizes["point"] == 2
    with pytest.warns(DuplicateRunWarning):
        assert collect_runs([a, a]).sizes["point"] == 1


def test_replicas_without_attribute_are_numbered_by_seed(tmp_path):
    paths = [_variant(tmp_path, f"s{seed}.nc", 1.0, seed=seed) for seed in (9, 4, 6)]
    ds = collect_runs(paths)
    assert list(ds["replica"].values) == [2, 0, 1]


def test_merging_leaves_out_invalid_replicas(tmp_path):
    good = _variant(tmp_path, "good.nc", 1.0, seed=1)
    bad = _variant(tmp_path, "bad.nc", -1.0, seed=2)
    ds = collect_runs([good, bad], merge_replicas=True)
    assert ds.sizes["point"] == 1 and bool(ds["valid"].values[0])
    single = collect_runs([good])
    assert ds["eta_r"].values[0] == pytest.approx(single["eta_r"].values[0])
    only_bad = collect_runs([bad], merge_replicas=True)
    assert not only_bad["valid"].values[0] and "bad.nc" in only_bad["flag"].values[0]


def test_merge_of_identical_means_keeps_the_error(tmp_path):
    run = ar1_runner(SimulationConfig(phi=0.5, N=20, strain=6.0))
    a = collect_run(run, "a")
    b = collect_run(run.assign_attrs(seed=1), "b")
    (row,) = merge_replica_points([a, b])
    assert row["eta_r"] == a.steady["eta_r"].mean
    assert row["eta_r_err"] == pytest.approx(a.steady["eta_r"].stderr / math.sqrt(2))


def test_unfinished_points_are_listed_and_an_empty_input_is_an_error(tmp_path):
    sweep = Sweep(phi=(0.5,), gamma_dot_star=(0.1, 1.0), N=(20,), strain=(3.0,), settings={"sample_every": 0.01})
    run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False, only=[0])
    missing_id = sweep.state_points()[1].id
    with pytest.warns(IncompleteSweepWarning, match=f"1 of 2 state point.*left out: points/{missing_id}"):
        ds = collect_runs(tmp_path)
    assert ds.sizes["point"] == 1
    missing = json.loads(ds.attrs["provenance"])["points_without_run"]
    assert missing == [f"{tmp_path}/points/{sweep.state_points()[1].id}"]
    with pytest.raises(ValueError, match="no runs found"):
        collect_runs(tmp_path / "points" / sweep.state_points()[1].id)
    with pytest.raises(FileNotFoundError):
        collect_runs(tmp_path / "nowhere")


def test_collect_cli_writes_a_flow_curve_set(sweep_dir, tmp_path, capsys):
    out, sweep, _ = sweep_dir
    target = tmp_path / "flow.nc"
    assert main(["collect", str(out), "-o", str(target), "--no-progress", "--discard", "1.0"]) == 0
    assert f"{len(sweep.state_points())} point(s)" in capsys.readouterr().out
    ds = read_dataset(target, kind="flow_curves")
    assert ds.sizes["point"] == len(sweep.state_points())
    assert json.loads(ds.attrs["provenance"])["discard"] == 1.0
    assert main(["collect", str(out), "-o", str(target), "--discard", "soon"]) == 2
    assert "--discard: 'soon'" in capsys.readouterr().err


def test_runs_of_two_sweeps_at_one_state_point_get_distinct_replica_indices(tmp_path):
    # more packings run later in a sweep of their own: each sweep numbers its runs from replica 0, so
    # the seeds' rank tells the runs of one state point apart (and the attribute is used where it does)
    def run(name, seed, replica):
        ds = ar1_runner(SimulationConfig(phi=0.52, N=20, strain=6.0, seed=seed)).assign_attrs(replica=replica)
        return write_dataset(ds, tmp_path / name)

    first, later = run("seed1.nc", 1, 0), [run("seed3.nc", 3, 0), run("seed2.nc", 2, 0)]
    assert list(collect_runs([first, *later])["replica"].values) == [0, 2, 1]
    # runs whose own indices differ keep them
    assert list(collect_runs([first, run("own.nc", 7, 4)])["replica"].values) == [0, 4]
