"""A sweep survives SIGKILL, and gives the same flow curves on a process pool and on dask."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from data_schema import read_dataset
from scalingrheo.importers.collect import collect_runs
from simulator.sweep import POINTS_DIR, Sweep, dask_executor, read_status, run_sweep
from test_sweep_runners import ar1_runner

TESTS = Path(__file__).parent
SWEEP = """\
name = "killme"
[grid]
phi = [0.53]
gamma_dot_star = [0.05, 0.5, 5.0]
N = 20
strain = 2.0
[replicas]
count = 2
[config]
sample_every = 0.01
checkpoint_every = 0.5
"""

CLI = [sys.executable, "-c", "import sys; from scalingrheo.cli import main; sys.exit(main())"]


def strip(ds: xr.Dataset) -> xr.Dataset:
    """A flow-curve set without what names the time and directory it was made in (the attributes,
    and the directory's name at the start of every source)."""
    out = ds.copy()
    for key in ("created", "provenance"):
        out.attrs.pop(key, None)
    source = out["source"].values.astype(str)
    assert len({s.partition("/")[0] for s in source}) == 1, source     # one directory collected
    return out.assign(source=out["source"].copy(data=np.array([s.partition("/")[2] for s in source], dtype=object)))


def states(out_dir: Path) -> dict[str, str]:
    return {d.name: read_status(d)["state"] for d in (out_dir / POINTS_DIR).iterdir()} if (out_dir / POINTS_DIR).exists() else {}


@pytest.mark.filterwarnings("ignore::scalingrheo.steady.ShortRunWarning")  # 2-strain toy runs
def test_sigkill_then_rerun_loses_and_recomputes_nothing(tmp_path):
    sweep_file = tmp_path / "sweep.toml"
    sweep_file.write_text(SWEEP)
    sweep = Sweep.from_toml(sweep_file)
    killed = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=str(TESTS), CHEAP_RUNNER_SLEEP="0.15")
    proc = subprocess.Popen(
        [*CLI, "sweep", str(sweep_file), "-o", str(killed), "--runner", "test_sweep_runners:slow_ar1_runner",
         "--workers", "2", "--no-progress"],
        env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 90
        while sum(s == "done" for s in states(killed).values()) < 2:
            assert proc.poll() is None, f"the sweep ended before it could be killed: {proc.stderr.read().decode()}"
            assert time.monotonic() < deadline, "no point finished in 90 s"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the CLI and its pool workers: the group we started
        proc.wait()
    n_points = len(sweep.state_points())
    before = states(killed)
    finished = {i for i, s in before.items() if s == "done"}
    assert 2 <= len(finished) < n_points
    # No corrupt file: every run.nc present is a complete, valid run.
    for run in (killed / POINTS_DIR).glob("*/run.nc"):
        read_dataset(run, kind="run")
    mtimes = {i: (killed / POINTS_DIR / i / "run.nc").stat().st_mtime_ns for i in finished}
    interrupted = {i for i, s in before.items() if s != "done" and (killed / POINTS_DIR / i / "checkpoint.npz").exists()}

    report = run_sweep(sweep, killed, runner=ar1_runner, progress=False, max_workers=2)
    assert report.ok
    assert {o.id for o in report.skipped} == finished  # finished points are not recomputed
    assert {o.id for o in report.done} == {p.id for p in sweep.state_points()} - finished
    assert {o.id for o in report.resumed} == interrupted
    assert {i: (killed / POINTS_DIR / i / "run.nc").stat().st_mtime_ns for i in finished} == mtimes

    fresh = tmp_path / "fresh"
    assert run_sweep(sweep, fresh, runner=ar1_runner, progress=False, max_workers=2).ok
    xr.testing.assert_identical(strip(collect_runs(killed)), strip(collect_runs(fresh)))


@pytest.mark.filterwarnings("ignore::scalingrheo.steady.ShortRunWarning")
def test_process_pool_and_dask_give_identical_flow_curves(tmp_path):
    sweep = Sweep(phi=(0.53,), gamma_dot_star=(0.1, 1.0), N=(20,), strain=(1.5,), replicas=2,
                  settings={"sample_every": 0.01}, name="pool-vs-dask")
    pool = run_sweep(sweep, tmp_path / "pool", runner=ar1_runner, progress=False, max_workers=2)
    with dask_executor(local_cluster=True, n_workers=2, processes=False) as executor:
        on_dask = run_sweep(sweep, tmp_path / "dask", executor, runner=ar1_runner, progress=False)
    assert pool.ok and on_dask.ok and len(on_dask.done) == len(sweep.state_points())
    manifest = json.loads((tmp_path / "dask" / "manifest.json").read_text())
    assert manifest["runner"] == "test_sweep_runners:ar1_runner"
    xr.testing.assert_identical(strip(collect_runs(tmp_path / "pool")), strip(collect_runs(tmp_path / "dask")))


def test_a_sweep_runs_on_an_existing_scheduler_by_address(tmp_path):
    from distributed import LocalCluster

    sweep = Sweep(phi=(0.53,), gamma_dot_star=(0.1, 1.0), N=(20,), strain=(1.5,), replicas=1,
                  settings={"sample_every": 0.01}, name="by-address")
    reference = run_sweep(sweep, tmp_path / "pool", runner=ar1_runner, progress=False, max_workers=1)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with dask_executor(cluster.scheduler_address) as executor:
            remote = run_sweep(sweep, tmp_path / "remote", executor, runner=ar1_runner, progress=False)
    assert reference.ok and remote.ok and len(remote.done) == 2
    xr.testing.assert_identical(strip(collect_runs(tmp_path / "pool")), strip(collect_runs(tmp_path / "remote")))


def test_jobqueue_configuration_becomes_a_slurm_job_script():
    from simulator.sweep import jobqueue_cluster

    cluster = jobqueue_cluster({"kind": "slurm", "cores": 2, "memory": "4GB", "walltime": "02:00:00", "queue": "short"})
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    assert "#SBATCH -p short" in script
    assert "#SBATCH -t 02:00:00" in script
    assert "--nthreads" in script or "--nworkers" in script
    with pytest.raises(ValueError, match="jobqueue kind 'lsf'"):
        jobqueue_cluster({"kind": "lsf"})
