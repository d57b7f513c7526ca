"""The sweep machinery with the real simulator (tiny runs: N = 30, strain 0.08)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import simulator
from data_schema import read_dataset
from scalingrheo.importers.collect import collect_runs
from simulator.sweep import POINTS_DIR, Sweep, default_runner, read_status, run_sweep

SETTINGS = {"sample_every": 0.02, "checkpoint_every": 0.04}


def tiny_sweep() -> Sweep:
    return Sweep(phi=(0.5,), gamma_dot_star=(1.0,), N=(30,), strain=(0.08,), replicas=2, settings=SETTINGS, name="tiny")


def test_default_runner_is_the_simulator():
    assert default_runner() is simulator.simulate


def test_a_tiny_real_sweep_runs_resumes_and_collects(tmp_path):
    sweep = tiny_sweep()
    points = sweep.state_points()
    # Point 1 was interrupted: the simulator left a checkpoint at strain 0.04 in its directory.
    interrupted = tmp_path / POINTS_DIR / points[1].id
    interrupted.mkdir(parents=True)
    simulator.simulate(points[1].config.replace(strain=0.04), checkpoint_path=interrupted / "checkpoint.npz", progress=False)
    assert (interrupted / "checkpoint.npz").exists()

    report = run_sweep(sweep, tmp_path, progress=False, max_workers=2)  # default runner: simulator.simulate
    assert report.ok and len(report.done) == 2
    assert [o.id for o in report.resumed] == [points[1].id]
    for p in points:
        run = read_dataset(tmp_path / POINTS_DIR / p.id / "run.nc", kind="run")
        assert run.attrs["code_version"] == simulator.CODE_VERSION and run.attrs["point_id"] == p.id
        assert run.attrs["seed"] == p.config.seed and run.attrs["f_r"] == pytest.approx(6 * math.pi)
        assert run["strain"].values[-1] == pytest.approx(0.08)
        assert read_status(tmp_path / POINTS_DIR / p.id)["runner"] == "simulator.run:simulate"
    # The resumed run is the uninterrupted one, bit for bit.
    straight = simulator.simulate(points[1].config, progress=False)
    resumed = read_dataset(interrupted / "run.nc")
    np.testing.assert_array_equal(resumed["sigma_xy"].values, straight["sigma_xy"].values)

    with pytest.warns(UserWarning):  # four samples are far too short to be steady
        flow = collect_runs(tmp_path)
    assert flow.sizes["point"] == 2 and list(flow["replica"].values) == [0, 1]
    # sigma* = eta_r gamma_dot* / (6 pi) holds sample by sample, so for the means too.
    np.testing.assert_allclose(flow["sigma_star"].values, flow["eta_r"].values / (6 * math.pi), rtol=1e-12)
    assert flow["eta_r"].values[0] != flow["eta_r"].values[1]  # replicas differ by seed
