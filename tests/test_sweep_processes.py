"""A sweep owns its processes: workers die with the parent, a lost worker fails only its own point,
a corrupt checkpoint restarts its point, temporaries and stale locks do not outlive their writers."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from data_schema import read_dataset
from simulator.checkpoint import CorruptCheckpointError, load_checkpoint
from simulator.config import SimulationConfig
from simulator.sweep import POINTS_DIR, PointTask, Sweep, point_state, read_status, run_point, run_sweep, sweep_status
from simulator.sweep.store import _point_lock
from test_sweep_resilience import CLI, SWEEP, states
from test_sweep_runners import ar1_runner, crash_once_runner, lost_worker_runner

TESTS = Path(__file__).parent
GONE_WITHIN_S = 5.0  # PR_SET_PDEATHSIG acts at once; the fallback thread polls every 0.5 s


def children_of(pid: int) -> set[int]:
    """Pids whose parent is ``pid`` (from /proc)."""
    out = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.add(int(entry.name))
    return out


def alive(pid: int) -> bool:
    """Running (a zombie waiting for its reaper counts as gone)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def small_sweep(**changes) -> Sweep:
    base = dict(phi=(0.5, 0.54), gamma_dot_star=(0.1, 1.0, 10.0), N=(20,), strain=(1.0,), replicas=1,
                settings={"sample_every": 0.01, "checkpoint_every": 0.25}, name="processes")
    base.update(changes)
    return Sweep(**base)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the process table from /proc")
@pytest.mark.filterwarnings("ignore::scalingrheo.steady.ShortRunWarning")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_workers_die_with_the_parent_and_a_rerun_resumes(tmp_path, sig):
    sweep_file = tmp_path / "sweep.toml"
    sweep_file.write_text(SWEEP)
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]),
               CHEAP_RUNNER_SLEEP="0.3")
    proc = subprocess.Popen([*CLI, "sweep", str(sweep_file), "-o", str(out), "--runner", "test_sweep_runners:slow_ar1_runner",
                             "--workers", "2", "--no-progress"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    workers: set[int] = set()
    try:
        deadline = time.monotonic() + 90
        while not ("running" in states(out).values() and len(children_of(proc.pid)) >= 2):
            assert proc.poll() is None, f"the sweep ended before it could be killed: {proc.stderr.read().decode()}"
            assert time.monotonic() < deadline, "no point started in 90 s"
            time.sleep(0.05)
        workers = children_of(proc.pid)
        os.kill(proc.pid, sig)  # the parent alone, by its pid: not the process group
        proc.wait(timeout=30)
        deadline = time.monotonic() + GONE_WITHIN_S
        while any(alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not [w for w in workers if alive(w)], f"pool workers outlived their parent by {GONE_WITHIN_S} s"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for w in workers:  # a failed test leaves no orphans either
            if alive(w):
                os.kill(w, signal.SIGKILL)
    sweep = Sweep.from_toml(sweep_file)
    report = run_sweep(sweep, out, runner=ar1_runner, progress=False, max_workers=2)
    assert report.ok and not report.busy
    assert len(report.done) + len(report.skipped) == len(sweep.state_points())
    assert not list(out.rglob(".*.tmp"))


WATCHED_CHILD = """
import multiprocessing, os, sys, time
from simulator.sweep import execute

def child(parent):
    os.dup2(os.open(os.devnull, os.O_WRONLY), 1)  # not holding the test's pipe open
    sys.platform = "darwin"  # as where there is no prctl: only the watching thread
    execute._init_worker(parent)
    time.sleep(60)

if __name__ == "__main__":
    worker = multiprocessing.get_context("fork").Process(target=child, args=(os.getpid(),))
    worker.start()
    print(worker.pid, flush=True)
    time.sleep(0.5)
    os._exit(0)  # the parent dies without a word to its child
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the process table from /proc; forks")
def test_without_prctl_the_watching_thread_ends_an_orphaned_worker(tmp_path):
    script = tmp_path / "orphan.py"
    script.write_text(WATCHED_CHILD)
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    child = int(done.stdout.split()[0])
    try:
        deadline = time.monotonic() + GONE_WITHIN_S
        while alive(child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not alive(child), f"the orphaned worker is still running {GONE_WITHIN_S} s after its parent died"
    finally:
        if alive(child):
            os.kill(child, signal.SIGKILL)


@pytest.mark.filterwarnings("ignore::scalingrheo.steady.ShortRunWarning")
def test_a_lost_worker_fails_only_its_own_point(tmp_path):
    sweep = small_sweep()
    points = sweep.state_points()
    (lost,) = [p for p in points if p.config.phi > 0.52 and p.config.gamma_dot_star > 5]
    report = run_sweep(sweep, tmp_path, runner=lost_worker_runner, progress=False, max_workers=2)
    assert [o.id for o in report.failed] == [lost.id]
    assert "died while running it" in report.failed[0].error
    assert {o.id for o in report.done} == {p.id for p in points} - {lost.id}
    status = read_status(tmp_path / POINTS_DIR / lost.id)
    assert status["state"] == "failed" and "BrokenProcessPool" in status["error"]
    for p in points:
        if p.id != lost.id:
            read_dataset(tmp_path / POINTS_DIR / p.id / "run.nc", kind="run")
    # the failure is its own: retried with a runner that does not kill itself, it runs
    again = run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False, max_workers=2, retry_failed=True)
    assert again.ok and [o.id for o in again.done] == [lost.id]


def _corrupt(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # truncated, as by a full disk or a copy cut short


def test_a_corrupt_checkpoint_is_set_aside_and_the_point_restarts_on_retry(tmp_path):
    sweep = small_sweep(phi=(0.5,), gamma_dot_star=(1.0,))
    (p,) = sweep.state_points()
    point_dir = tmp_path / POINTS_DIR / p.id
    assert run_sweep(sweep, tmp_path, runner=crash_once_runner, progress=False).failed
    _corrupt(point_dir / "checkpoint.npz")
    kept = run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False)
    assert kept.failed and point_state(tmp_path, p) == "failed"  # failed stays failed without retry_failed
    report = run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False, retry_failed=True)
    assert report.ok and len(report.done) == 1 and not report.resumed
    status = read_status(point_dir)
    assert status["state"] == "done" and "CorruptCheckpointError" in status["restarted"]
    assert (point_dir / "checkpoint.npz.corrupt").exists() and not (point_dir / "checkpoint.npz").exists()
    ds = read_dataset(point_dir / "run.nc", kind="run")
    assert ds.attrs["resumed_from"] == 0.0  # from the beginning, not from the broken file
    np.testing.assert_array_equal(ds["eta_r"].values, ar1_runner(p.config)["eta_r"].values)


@pytest.mark.parametrize("content", [b"", b"PK\x03\x04 truncated", b"not a zip file at all"])
def test_unreadable_simulator_checkpoints_are_corrupt(tmp_path, content):
    path = tmp_path / "checkpoint.npz"
    path.write_bytes(content)
    with pytest.raises(CorruptCheckpointError, match="not a readable simulator checkpoint"):
        load_checkpoint(path, SimulationConfig(N=20, phi=0.5))


def test_temporaries_of_a_killed_writer_are_removed_on_resume(tmp_path):
    sweep = small_sweep(phi=(0.5,), gamma_dot_star=(1.0,))
    (p,) = sweep.state_points()
    assert run_sweep(sweep, tmp_path, runner=crash_once_runner, progress=False).failed
    point_dir = tmp_path / POINTS_DIR / p.id
    left = [point_dir / ".run.nc.12345.abcd.tmp", point_dir / ".checkpoint.npz.12345.ef01.tmp"]
    for tmp in left:
        tmp.write_bytes(b"half a file")
    stale, fresh = tmp_path / ".manifest.json.12345.abcd.tmp", tmp_path / ".manifest.json.67890.abcd.tmp"
    for tmp in (stale, fresh):
        tmp.write_bytes(b"{")
    hour_ago = stale.stat().st_mtime - 3600
    os.utime(stale, (hour_ago, hour_ago))  # a killed sweep's; the fresh one may be another sweep's, writing now
    report = run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False, retry_failed=True)
    assert report.ok and len(report.resumed) == 1
    assert not any(tmp.exists() for tmp in left) and not stale.exists() and fresh.exists()


def test_a_point_left_running_by_a_dead_process_is_not_busy(tmp_path):
    sweep = small_sweep(phi=(0.5,), gamma_dot_star=(1.0,))
    (p,) = sweep.state_points()
    assert run_sweep(sweep, tmp_path, runner=crash_once_runner, progress=False).failed
    point_dir = tmp_path / POINTS_DIR / p.id
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    status = {**read_status(point_dir), "state": "running", "host": socket.gethostname(), "pid": dead.pid}
    (point_dir / "status.json").write_text(json.dumps(status))
    assert sweep_status(tmp_path) == {"checkpointed": [0]}  # not "running": its process is gone
    report = run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False)
    assert report.ok and len(report.resumed) == 1 and not report.busy


def test_the_pid_file_lock_takes_over_from_a_dead_holder(tmp_path, monkeypatch):
    import fcntl

    def no_flock(fd, op):
        raise OSError(38, "Function not implemented")  # a filesystem without flock

    monkeypatch.setattr(fcntl, "flock", no_flock)
    sweep = small_sweep(phi=(0.5,), gamma_dot_star=(1.0,))
    (p,) = sweep.state_points()
    point_dir = tmp_path / POINTS_DIR / p.id
    point_dir.mkdir(parents=True)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (point_dir / ".lock.pid").write_text(json.dumps({"host": socket.gethostname(), "pid": dead.pid}))
    assert run_point(PointTask(p, str(point_dir), ar1_runner)).state == "done"  # stale: taken over
    assert not (point_dir / ".lock.pid").exists()
    with _point_lock(point_dir) as mine:  # a live holder (this process) keeps it
        assert mine
        (point_dir / "run.nc").unlink()
        assert run_point(PointTask(p, str(point_dir), ar1_runner)).state == "busy"
