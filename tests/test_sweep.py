"""Sweep descriptions, state-point ids, run_sweep bookkeeping and the Slurm script."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import socket
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from data_schema import read_dataset
from simulator.config import SimulationConfig
from simulator.sweep import (
    POINTS_DIR, Sweep, SweepError, point_id, point_state, prepare_sweep_dir, read_status,
    run_point, run_sweep, slurm_script, sweep_status,
)
from simulator.sweep import PointTask
from simulator.sweep.store import _point_lock
from test_sweep_runners import ar1_runner, crash_once_runner, failing_runner

TOML = """\
name = "toy"
[grid]
phi = [0.50, 0.54]
gamma_dot_star = [0.1, 1.0, inf]
sigma_a_star = {start = 0, stop = 100, num = 2}
N = 20
strain = 2

[replicas]
count = 2
base_seed = 7

[config]
sample_every = 0.01
checkpoint_every = 0.5
mu_p = 0.5
"""


def write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def small_sweep(**changes) -> Sweep:
    base = dict(phi=(0.5, 0.54), gamma_dot_star=(0.1, 1.0), N=(20,), strain=(2.0,), replicas=2,
                settings={"sample_every": 0.01, "checkpoint_every": 0.5}, name="small")
    base.update(changes)
    return Sweep(**base)


# -- the description ---------------------------------------------------------------------------

def test_toml_gives_the_cartesian_product_with_dimensionless_knobs(tmp_path):
    sweep = Sweep.from_toml(write(tmp_path, TOML))
    points = sweep.state_points()
    assert len(points) == 2 * 3 * 2 * 2
    assert [p.index for p in points] == list(range(len(points)))
    for p in points:
        c = p.config
        assert (c.N, c.strain, c.mu_p, c.sample_every) == (20, 2.0, 0.5, 0.01)
        assert c.seed == 7 + p.replica
        assert c.gamma_dot_star in (pytest.approx(0.1), pytest.approx(1.0), math.inf)
        assert c.sigma_a_star in (pytest.approx(0.0, abs=1e-12), pytest.approx(100.0))
    inf_points = [p for p in points if math.isinf(p.config.gamma_dot_star)]
    assert len(inf_points) == 8 and all(p.config.f_r == 0.0 for p in inf_points)
    # 6 pi eta_f a^2 shear_rate / f_r with the unit defaults
    assert points[0].config.f_r == pytest.approx(6 * math.pi / 0.1)
    assert points[2].config.f_a == pytest.approx(100 * 6 * math.pi)
    # replica fastest, then the last axis
    assert points[0].config.replace(seed=8) == points[1].config


def test_explicit_seeds_set_the_replicas(tmp_path):
    text = TOML.replace("count = 2\nbase_seed = 7", "seeds = [11, 5, 42]")
    points = Sweep.from_toml(write(tmp_path, text)).state_points()
    assert len(points) == 2 * 3 * 2 * 3
    assert [p.config.seed for p in points[:3]] == [11, 5, 42]
    assert [p.replica for p in points[:3]] == [0, 1, 2]


def test_toml_errors_name_key_and_line_and_are_all_collected(tmp_path):
    text = TOML.replace("N = 20", "N = 20\nmu_p = 1.0\ntemperature = 3").replace("mu_p = 0.5", "mu_p = 0.5\nseed = 4\nbogus = 1")
    with pytest.raises(SweepError) as info:
        Sweep.from_toml(write(tmp_path, text))
    message = str(info.value)
    lines = text.splitlines()
    expect = {
        "[grid] mu_p": lines.index("mu_p = 1.0") + 1,
        "[grid] temperature": lines.index("temperature = 3") + 1,
        "[config] seed": lines.index("seed = 4") + 1,
        "[config] bogus": lines.index("bogus = 1") + 1,
    }
    for key, line in expect.items():
        assert f"sweep.toml:{line} {key}" in message, message
    assert "shared setting goes in [config]" in message  # mu_p is a config field, not an axis
    assert len(info.value.problems) == 4


@pytest.mark.parametrize(
    "change, needle",
    [
        (("gamma_dot_star = [0.1, 1.0, inf]", "gamma_dot_star = [0.1]\nf_r = [1.0]"), "f_r / gamma_dot_star"),
        (("phi = [0.50, 0.54]", "phi = [0.50, 0.70]"), "phi = 0.7"),
        (("phi = [0.50, 0.54]", "phi = [0.50, 0.50]"), "repeats values"),
        (("phi = [0.50, 0.54]", 'phi = ["half"]'), "[grid] phi"),
        (("gamma_dot_star = [0.1, 1.0, inf]", "gamma_dot_star = [0.0]"), "gamma_dot_star"),
        (("count = 2", "count = 0"), "[replicas] count"),
        (("sigma_a_star = {start = 0, stop = 100, num = 2}", "sigma_a_star = {start = 0, stop = 100}"), "sigma_a_star"),
        (("[config]", "[config]\nintegrator = 'leapfrog'"), "integrator"),
    ],
)
def test_toml_errors(tmp_path, change, needle):
    with pytest.raises(SweepError) as info:
        Sweep.from_toml(write(tmp_path, TOML.replace(*change)))
    assert needle in str(info.value)


def test_zipped_axes_pair_instead_of_crossing(tmp_path):
    # one f_r per phi (e.g. each phi's f_r for sigma* = 7.29), crossed with the activity axis
    text = TOML.replace("gamma_dot_star = [0.1, 1.0, inf]", 'f_r = [7.5, 60.0]\nzip = ["phi", "f_r"]')
    sweep = Sweep.from_toml(write(tmp_path, text))
    points = sweep.state_points()
    assert len(points) == 2 * 2 * 2                      # (phi, f_r) pairs x sigma_a x replicas
    pairs = [(p.config.phi, p.config.f_r) for p in points]
    assert set(pairs) == {(0.50, 7.5), (0.54, 60.0)}
    assert pairs[:4] == [(0.50, 7.5)] * 4               # the pair is the outer axis, replica fastest
    assert [p.config.sigma_a_star for p in points[:4]] == pytest.approx([0, 0, 100, 100], abs=1e-12)
    again = Sweep.from_mapping(tomllib.loads(dataclasses.replace(sweep, source_text=None).to_toml()))
    assert [p.id for p in again.state_points()] == [p.id for p in points]
    # the same points as the crossed grid restricted to the pairs: ids do not know about zip
    crossed = Sweep.from_toml(write(tmp_path, text.replace('zip = ["phi", "f_r"]', ""), "crossed.toml"))
    wanted = {p.id for p in crossed.state_points() if (p.config.phi, p.config.f_r) in {(0.50, 7.5), (0.54, 60.0)}}
    assert wanted == {p.id for p in points}


@pytest.mark.parametrize("zip_line, needle", [
    ('zip = ["phi", "f_r"]\nf_r = [1.0]', "different lengths"),
    ('zip = ["phi", "f_a"]\nf_r = [1.0, 2.0]', "which the grid does not set"),
    ('zip = ["phi", "temperature"]\nf_r = [1.0, 2.0]', "not grid axes"),
    ('zip = ["phi"]\nf_r = [1.0, 2.0]', "two or more"),
    ('zip = "phi"\nf_r = [1.0, 2.0]', "a list of axis names"),
])
def test_zip_errors_are_clear(tmp_path, zip_line, needle):
    text = TOML.replace("gamma_dot_star = [0.1, 1.0, inf]", zip_line)
    with pytest.raises(SweepError) as info:
        Sweep.from_toml(write(tmp_path, text))
    assert needle in str(info.value)


def test_grid_key_lines_are_reported(tmp_path):
    text = TOML.replace("phi = [0.50, 0.54]", "phi = [0.50, 0.50]")
    with pytest.raises(SweepError) as info:
        Sweep.from_toml(write(tmp_path, text))
    line = text.splitlines().index("phi = [0.50, 0.50]") + 1
    assert f"sweep.toml:{line} [grid] phi" in str(info.value)


def test_not_toml_and_missing_file(tmp_path):
    with pytest.raises(SweepError, match="not valid TOML"):
        Sweep.from_toml(write(tmp_path, "phi = [0.5"))
    with pytest.raises(FileNotFoundError):
        Sweep.from_toml(tmp_path / "absent.toml")


def test_python_sweep_round_trips_through_toml(tmp_path):
    sweep = small_sweep(sigma_a_star=(0.0, 50.0), seeds=(3, 9), gamma_dot_star=(0.1, math.inf))
    again = Sweep.from_toml(write(tmp_path, sweep.to_toml()))
    assert again == sweep
    assert [p.id for p in again.state_points()] == [p.id for p in sweep.state_points()]


# -- ids ---------------------------------------------------------------------------------------

def test_ids_are_sha256_of_canonical_json():
    config = SimulationConfig(phi=0.5, N=20, strain=2.0, seed=3)
    payload = {"config": {k: (float(v) if isinstance(v, int) and k not in ("N", "seed") else v)
                          for k, v in config.to_dict().items()}, "replica": 1}
    expected = hashlib.sha256(json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:16]
    assert point_id(config, 1) == expected


def test_ids_are_stable_across_processes():
    sweep = small_sweep()
    here = [p.id for p in sweep.state_points()]
    code = ("import json; from simulator.sweep import Sweep; "
            "s = Sweep(phi=(0.5, 0.54), gamma_dot_star=(0.1, 1.0), N=(20,), strain=(2.0,), replicas=2, "
            "settings={'sample_every': 0.01, 'checkpoint_every': 0.5}, name='other'); "
            "print(json.dumps([p.id for p in s.state_points()]))")
    env = dict(os.environ, PYTHONHASHSEED="12345")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert json.loads(out.stdout) == here  # the sweep's name is not part of a point


def test_ids_distinct_for_replicas_and_shared_across_grids():
    points = small_sweep(replicas=3).state_points()
    ids = [p.id for p in points]
    assert len(set(ids)) == len(ids)
    # The same state point reached through another grid has the same id.
    other = small_sweep(phi=(0.54,), replicas=3).state_points()
    assert {p.id for p in other} <= set(ids)
    # strain = 2 (int) and 2.0 name the same run.
    c = SimulationConfig(phi=0.5, N=20, strain=2)
    assert point_id(c, 0) == point_id(c.replace(strain=2.0), 0)


def test_same_seed_different_replica_index_is_a_different_point():
    c = SimulationConfig(phi=0.5, N=20)
    assert point_id(c, 0) != point_id(c, 1)
    assert point_id(c, 0) != point_id(c.replace(seed=1), 0)


@settings(max_examples=60, deadline=None)
@given(phi=st.floats(0.05, 0.64), f_r=st.floats(1e-3, 1e3), seed=st.integers(0, 2**31), replica=st.integers(0, 50))
def test_id_survives_a_dict_round_trip(phi, f_r, seed, replica):
    c = SimulationConfig(phi=phi, N=20, f_r=f_r, seed=seed)
    again = SimulationConfig.from_dict(json.loads(json.dumps(c.to_dict())))
    assert point_id(again, replica) == point_id(c, replica)
    assert point_id(c.replace(seed=seed + 1), replica) != point_id(c, replica)


# -- running -----------------------------------------------------------------------------------

def test_run_sweep_writes_the_layout_and_skips_on_rerun(tmp_path):
    sweep = small_sweep(phi=(0.5,))
    report = run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False, max_workers=2)
    points = sweep.state_points()
    assert report.ok and len(report.done) == len(points)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert [e["id"] for e in manifest["points"]] == [p.id for p in points]
    assert Sweep.from_toml(tmp_path / "sweep.toml") == sweep
    mtimes = {}
    for p in points:
        d = tmp_path / POINTS_DIR / p.id
        ds = read_dataset(d / "run.nc", kind="run")
        assert ds.attrs["point_id"] == p.id and ds.attrs["replica"] == p.replica
        assert ds.attrs["seed"] == p.config.seed and ds.attrs["phi"] == p.config.phi
        assert read_status(d)["state"] == "done"
        assert not (d / "checkpoint.npz").exists()
        mtimes[p.id] = (d / "run.nc").stat().st_mtime_ns
    again = run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False, max_workers=2)
    assert len(again.skipped) == len(points) and not again.done
    assert {p.id: (tmp_path / POINTS_DIR / p.id / "run.nc").stat().st_mtime_ns for p in points} == mtimes


def test_failed_points_are_recorded_and_do_not_stop_the_others(tmp_path):
    sweep = small_sweep()  # phi = 0.54 fails in failing_runner
    report = run_sweep(sweep, tmp_path, runner=failing_runner, progress=False, max_workers=2)
    failing = [p for p in sweep.state_points() if p.config.phi > 0.52]
    assert {o.id for o in report.failed} == {p.id for p in failing}
    assert len(report.done) == len(sweep.state_points()) - len(failing)
    for p in failing:
        status = read_status(tmp_path / POINTS_DIR / p.id)
        assert status["state"] == "failed" and "FloatingPointError: overlap blew up" in status["error"]
        assert "Traceback" in status["traceback"] and status["attempts"] == 1
    # Without retry_failed nothing reruns (attempts stay 1); with it, the points are run again.
    again = run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False, max_workers=1)
    assert len(again.failed) == len(failing) and not again.done
    assert all(read_status(tmp_path / POINTS_DIR / p.id)["attempts"] == 1 for p in failing)
    retried = run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False, max_workers=1, retry_failed=True)
    assert retried.ok and {o.id for o in retried.done} == {p.id for p in failing}
    assert all(read_status(tmp_path / POINTS_DIR / p.id)["attempts"] == 2 for p in failing)


def test_a_checkpointed_point_resumes_and_matches_an_uninterrupted_run(tmp_path):
    sweep = small_sweep(phi=(0.5,), gamma_dot_star=(1.0,), replicas=1)
    first = run_sweep(sweep, tmp_path / "a", runner=crash_once_runner, progress=False, max_workers=1)
    (p,) = sweep.state_points()
    assert first.failed and point_state(tmp_path / "a", p) == "failed"
    assert (tmp_path / "a" / POINTS_DIR / p.id / "checkpoint.npz").exists()
    second = run_sweep(sweep, tmp_path / "a", runner=crash_once_runner, progress=False, retry_failed=True)
    assert second.ok and len(second.resumed) == 1
    resumed = read_dataset(tmp_path / "a" / POINTS_DIR / p.id / "run.nc")
    assert resumed.attrs["resumed_from"] > 0
    straight = ar1_runner(p.config)
    np.testing.assert_array_equal(resumed["eta_r"].values, straight["eta_r"].values)


def test_only_runs_the_selected_points(tmp_path):
    sweep = small_sweep()
    points = sweep.state_points()
    report = run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False, only=[3, points[5].id])
    assert [o.index for o in report.outcomes] == [3, 5] and report.ok
    status = sweep_status(tmp_path)
    assert status["done"] == [3, 5] and len(status["pending"]) == len(points) - 2
    with pytest.raises(ValueError, match="no such state point"):
        run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False, only=[999])


def test_a_point_held_by_another_process_is_not_run_twice(tmp_path):
    sweep = small_sweep()
    p = sweep.state_points()[0]
    prepare_sweep_dir(sweep, tmp_path)
    point_dir = tmp_path / POINTS_DIR / p.id
    with _point_lock(point_dir) as mine:
        assert mine
        outcome = run_point(PointTask(p, str(point_dir), ar1_runner))
    assert outcome.state == "busy" and not (point_dir / "run.nc").exists()
    assert outcome.error == f"held by pid {os.getpid()} on {socket.gethostname()}"
    assert run_point(PointTask(p, str(point_dir), ar1_runner)).state == "done"


def test_a_broken_run_file_is_not_taken_as_finished(tmp_path):
    sweep = small_sweep(phi=(0.5,), gamma_dot_star=(1.0,), replicas=1)
    run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False)
    (p,) = sweep.state_points()
    (tmp_path / POINTS_DIR / p.id / "run.nc").write_bytes(b"not netcdf")
    assert point_state(tmp_path, p) != "done"
    report = run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False)
    assert len(report.done) == 1
    read_dataset(tmp_path / POINTS_DIR / p.id / "run.nc", kind="run")


# -- Slurm -------------------------------------------------------------------------------------

def test_slurm_script_is_an_array_over_unfinished_points(tmp_path):
    sweep = small_sweep()
    points = sweep.state_points()
    run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False, only=[0, 2])
    run_sweep(sweep, tmp_path, runner=failing_runner, progress=False, only=[points[-1].index])  # phi 0.54: fails
    text = slurm_script(sweep, tmp_path, partition="short", time_limit="02:00:00", cpus_per_task=4, mem="2G",
                        max_concurrent=3, runner="test_sweep_runners:ar1_runner", setup=["module load python"])
    todo = [p.index for p in points if p.index not in (0, 2, points[-1].index)]
    lines = text.splitlines()
    sbatch = {line.split("=")[0]: line.split("=", 1)[1] for line in lines if line.startswith("#SBATCH")}
    assert lines[0] == "#!/bin/bash"
    assert sbatch["#SBATCH --array"] == f"0-{len(todo) - 1}%3"
    assert sbatch["#SBATCH --partition"] == "short" and sbatch["#SBATCH --time"] == "02:00:00"
    assert sbatch["#SBATCH --cpus-per-task"] == "4" and sbatch["#SBATCH --mem"] == "2G"
    assert sbatch["#SBATCH --output"] == f"{tmp_path.resolve()}/slurm/%A_%a.out"
    assert (tmp_path / "slurm").is_dir()
    assert f"POINTS=({' '.join(map(str, todo))})" in lines
    command = lines[-1]
    assert command.startswith(f"scalingrheo sweep {tmp_path.resolve()}/sweep.toml -o {tmp_path.resolve()}")
    assert '--only "${POINTS[$SLURM_ARRAY_TASK_ID]}"' in command and "--runner test_sweep_runners:ar1_runner" in command
    assert "--retry-failed" not in command
    assert lines.index("module load python") < lines.index(command)
    # Failed points join the array only when asked.
    with_failed = slurm_script(sweep, tmp_path, retry_failed=True)
    assert f"#SBATCH --array=0-{len(todo)}" in with_failed and "--retry-failed" in with_failed


def test_slurm_script_task_runs_its_point_through_the_cli(tmp_path):
    sweep = small_sweep(phi=(0.5,), replicas=1)
    text = slurm_script(sweep, tmp_path, runner="test_sweep_runners:ar1_runner",
                        command=f"{sys.executable} -c 'import sys; from scalingrheo.cli import main; sys.exit(main())'")
    # Execute the script body as array task 1 with bash (no Slurm needed).
    env = dict(os.environ, SLURM_ARRAY_TASK_ID="1", SLURM_CPUS_PER_TASK="1", PYTHONPATH=str(Path(__file__).parent))
    subprocess.run(["bash", "-c", text], env=env, check=True, capture_output=True, text=True, timeout=120)
    assert sweep_status(tmp_path) == {"done": [1], "pending": [0]}


def test_slurm_script_refuses_a_finished_sweep(tmp_path):
    sweep = small_sweep(phi=(0.5,), gamma_dot_star=(1.0,), replicas=1)
    run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False)
    with pytest.raises(ValueError, match="nothing to submit"):
        slurm_script(sweep, tmp_path)


# -- the command line ----------------------------------------------------------------------------

def test_sweep_cli_status_slurm_and_exit_codes(tmp_path, capsys):
    from scalingrheo.cli import main

    sweep_file = write(tmp_path, small_sweep().to_toml())
    out = tmp_path / "out"
    runner = ["--runner", "test_sweep_runners:failing_runner", "--no-progress"]
    assert main(["sweep", str(sweep_file), "-o", str(out), "--workers", "1", *runner]) == 1  # phi 0.54 fails
    text = capsys.readouterr().out
    assert "4 run" in text and "4 failed" in text and "FloatingPointError" in text
    assert main(["sweep", str(sweep_file), "-o", str(out), "--status"]) == 0
    status = capsys.readouterr().out
    assert "done: 4" in status and "failed: 4" in status
    script = tmp_path / "job.sh"
    assert main(["sweep", str(sweep_file), "-o", str(out), "--slurm-script", str(script), "--retry-failed", "--partition", "p1"]) == 0
    assert "#SBATCH --array=0-3" in script.read_text() and "#SBATCH --partition=p1" in script.read_text()
    bad = write(tmp_path, TOML.replace("phi = [0.50, 0.54]", "phi = [0.50, 0.50]"), "bad.toml")
    assert main(["sweep", str(bad), "-o", str(out)]) == 2
    assert "bad.toml:3 [grid] phi" in capsys.readouterr().err
