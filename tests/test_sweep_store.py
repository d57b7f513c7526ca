"""The sweep directory: run.nc checksums, every sweep's manifest, file modes from the umask, a full disk."""

from __future__ import annotations

import errno
import json
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import data_schema.io
from data_schema import atomic_write_bytes, read_dataset, write_dataset
from scalingrheo.cli import main
from scalingrheo.importers.collect import IncompleteSweepWarning, collect_runs, sweep_points
from simulator.sweep import POINTS_DIR, Sweep, point_state, read_status, run_sweep, sweep_status
from test_sweep_runners import ar1_runner

TESTS = Path(__file__).parent
CLI = [sys.executable, "-c", "import sys; from scalingrheo.cli import main; sys.exit(main())"]


def small_sweep(**changes) -> Sweep:
    base = dict(phi=(0.5,), gamma_dot_star=(0.1, 1.0), N=(20,), strain=(1.0,), replicas=1,
                settings={"sample_every": 0.01, "checkpoint_every": 0.25}, name="store")
    base.update(changes)
    return Sweep(**base)


def _change_one_value_in_place(path: Path, value: float) -> None:
    """Overwrite one stored float64 of a run.nc with another, keeping the file's size and mtime."""
    before = path.stat()
    data = bytearray(path.read_bytes())
    old = struct.pack("<d", value)
    assert data.count(old) >= 1, "the value is stored as raw little-endian float64 (no compression)"
    data = data.replace(old, struct.pack("<d", value * 1.5))  # in every variable that holds it (sigma_xy too)
    with open(path, "r+b") as fh:  # in place: same inode, same size
        fh.write(bytes(data))
    os.utime(path, ns=(before.st_atime_ns, before.st_mtime_ns))
    after = path.stat()
    assert (after.st_size, after.st_mtime_ns) == (before.st_size, before.st_mtime_ns)


@pytest.mark.filterwarnings("ignore::scalingrheo.steady.ShortRunWarning")
def test_a_run_changed_without_changing_size_or_mtime_is_not_done(tmp_path):
    sweep = small_sweep()
    assert run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False).ok
    changed, kept = sweep.state_points()
    run = tmp_path / POINTS_DIR / changed.id / "run.nc"
    value = float(read_dataset(run)["eta_r"].values[17])
    _change_one_value_in_place(run, value)
    assert float(read_dataset(run, kind="run")["eta_r"].values[17]) == value * 1.5  # still a valid run: only the checksum tells
    assert point_state(tmp_path, changed) == "pending" and point_state(tmp_path, kept) == "done"
    assert sweep_status(tmp_path) == {"pending": [changed.index], "done": [kept.index]}
    with pytest.warns(IncompleteSweepWarning, match=f"1 run file.*changed since the sweep wrote them.*points/{changed.id}"):
        ds = collect_runs(tmp_path)
    assert list(ds["source"].values) == [f"{tmp_path.name}/points/{kept.id}/run.nc"]
    assert json.loads(ds.attrs["provenance"])["points_changed"] == [f"{tmp_path}/points/{changed.id}"]
    report = run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False)
    assert [o.id for o in report.done] == [changed.id] and [o.id for o in report.skipped] == [kept.id]
    assert float(read_dataset(run)["eta_r"].values[17]) == value  # recomputed: the same run again


@pytest.mark.filterwarnings("ignore::scalingrheo.steady.ShortRunWarning")
def test_two_sweep_files_in_one_directory_keep_both_manifests(tmp_path):
    first, second = small_sweep(name="first"), small_sweep(phi=(0.54,), name="second")
    assert run_sweep(first, tmp_path, runner=ar1_runner, progress=False).ok
    assert run_sweep(second, tmp_path, runner=ar1_runner, progress=False).ok
    assert len(list((tmp_path / "manifests").glob("*.json"))) == 2
    assert len(list((tmp_path / "manifests").glob("*.toml"))) == 2
    ds = collect_runs(tmp_path)
    want = [f"{tmp_path.name}/points/{p.id}/run.nc" for p in first.state_points() + second.state_points()]
    assert list(ds["source"].values) == want  # the first sweep's points first, none dropped
    again = run_sweep(first, tmp_path, runner=ar1_runner, progress=False)
    assert len(again.skipped) == 2 and len(list((tmp_path / "manifests").glob("*.json"))) == 2


@pytest.mark.filterwarnings("ignore::scalingrheo.steady.ShortRunWarning")
def test_collect_names_the_missing_points_and_can_require_a_complete_sweep(tmp_path, capsys):
    sweep = small_sweep(gamma_dot_star=(0.1, 1.0, 10.0))
    points = sweep.state_points()
    run_sweep(sweep, tmp_path / "sweep", runner=ar1_runner, progress=False, only=[0])
    target = tmp_path / "flow.nc"
    assert main(["collect", str(tmp_path / "sweep"), "-o", str(target), "--no-progress"]) == 0
    err = capsys.readouterr().err
    line = next(line for line in err.splitlines() if "no finished run" in line)
    assert line.startswith("warning: ") and "2 of 3 state point(s)" in line
    assert f"points/{points[1].id}" in line and f"points/{points[2].id}" in line
    assert read_dataset(target).sizes["point"] == 1
    target.unlink()
    assert main(["collect", str(tmp_path / "sweep"), "-o", str(target), "--no-progress", "--require-complete"]) == 1
    assert "incomplete" in capsys.readouterr().err and not target.exists()
    points_found = sweep_points(tmp_path / "sweep")
    assert (len(points_found.current), len(points_found.missing), points_found.n_points) == (1, 2, 3)


def test_a_truncated_run_file_given_to_collect_is_one_clear_error(tmp_path, capsys):
    run = tmp_path / "run.nc"
    write_dataset(ar1_runner(small_sweep().state_points()[0].config), run)
    run.write_bytes(run.read_bytes()[:1000])
    assert main(["collect", str(run), "-o", str(tmp_path / "flow.nc"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"{run}: not a readable run file" in err


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_files_are_written_with_the_users_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        atomic_write_bytes(tmp_path / "bytes.bin", b"x")
        run_sweep(small_sweep(gamma_dot_star=(1.0,)), tmp_path / "sweep", runner=ar1_runner, progress=False)
    finally:
        os.umask(old)
    files = [tmp_path / "bytes.bin", *(tmp_path / "sweep").rglob("*.json"), *(tmp_path / "sweep").rglob("*.toml"),
             *(tmp_path / "sweep").rglob("run.nc")]
    assert len(files) >= 6
    assert {f.name: oct(f.stat().st_mode & 0o777) for f in files} == {f.name: oct(mode) for f in files}


class _FullDisk:
    """``data_schema.io``'s view of ``os`` with a disk that fills up while writing run files: the
    first ``write`` to a run.nc temporary writes half and raises ENOSPC."""

    def __init__(self, failures: int):
        self.failures = failures
        self.run_fds: set[int] = set()

    def __getattr__(self, name):
        return getattr(os, name)

    def open(self, path, flags, mode=0o777):
        fd = os.open(path, flags, mode)
        if Path(path).name.startswith(".run.nc."):
            self.run_fds.add(fd)
        return fd

    def fdopen(self, fd, *args, **kwargs):
        fh = os.fdopen(fd, *args, **kwargs)
        if fd in self.run_fds and self.failures > 0:
            self.failures -= 1
            disk = self

            class Filling:
                def __enter__(self):
                    return self

                def __exit__(self, *exc):
                    fh.close()

                def write(self, data):
                    fh.write(bytes(data)[: len(data) // 2])
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

                def __getattr__(self, name):
                    return getattr(fh, name)

            disk.run_fds.discard(fd)
            return Filling()
        return fh


@pytest.mark.filterwarnings("ignore::scalingrheo.steady.ShortRunWarning")
def test_a_full_disk_fails_its_point_cleanly_and_the_other_points_run(tmp_path, monkeypatch):
    sweep = small_sweep(gamma_dot_star=(0.1, 1.0, 10.0))
    full = _FullDisk(failures=1)
    monkeypatch.setattr(data_schema.io, "os", full)
    report = run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False, max_workers=1)
    first, *rest = sweep.state_points()
    assert [o.id for o in report.failed] == [first.id] and "No space left on device" in report.failed[0].error
    assert [o.id for o in report.done] == [p.id for p in rest]  # the remaining points ran
    assert not (tmp_path / POINTS_DIR / first.id / "run.nc").exists()
    assert not list(tmp_path.rglob("*.tmp"))  # the half-written temporary is gone
    status = read_status(tmp_path / POINTS_DIR / first.id)
    assert status["state"] == "failed" and "No space left on device" in status["error"]
    monkeypatch.undo()
    again = run_sweep(sweep, tmp_path, runner=ar1_runner, progress=False, retry_failed=True)
    assert again.ok and [o.id for o in again.done] == [first.id]


def _mount_tmpfs(where: Path, size: str) -> None:
    where.mkdir()
    if not hasattr(os, "geteuid") or os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a small tmpfs needs root and mount(8); the fault-injecting writer covers the code path")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)], capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"mount -t tmpfs is not permitted here ({done.stderr.strip()}); the fault-injecting writer covers the code path")


@pytest.mark.filterwarnings("ignore::scalingrheo.steady.ShortRunWarning")
def test_a_sweep_on_a_really_full_disk_ends_with_a_report_not_a_crash(tmp_path):
    disk = tmp_path / "disk"
    _mount_tmpfs(disk, "1m")
    try:
        sweep_file = tmp_path / "sweep.toml"
        # 20 strain / 0.01 = 2000 samples of ~24 variables: ~0.4 MB per run.nc, so a 1 MB disk holds two
        sweep_file.write_text('name = "full"\n[grid]\nphi = [0.5]\ngamma_dot_star = [0.1, 0.3, 1.0, 3.0, 10.0]\n'
                              'N = 20\nstrain = 20.0\n[config]\nsample_every = 0.01\ncheckpoint_every = 5.0\n')
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]))
        done = subprocess.run([*CLI, "sweep", str(sweep_file), "-o", str(disk / "out"), "--runner",
                               "test_sweep_runners:ar1_runner", "--workers", "1", "--no-progress"],
                              env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 1, f"exit {done.returncode} (negative: killed by a signal): {done.stderr[-2000:]}"
        assert "Traceback" not in done.stderr
        assert "5 point(s)" in done.stdout and "No space left on device" in done.stdout
        runs = list((disk / "out" / POINTS_DIR).glob("*/run.nc"))
        assert 1 <= len(runs) < 5
        for run in runs:  # what was written is whole
            read_dataset(run, kind="run")
        assert not list((disk / "out").rglob("*.tmp"))
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def test_write_dataset_builds_the_file_in_memory_before_writing(tmp_path, monkeypatch):
    ds = ar1_runner(small_sweep().state_points()[0].config)
    calls = []
    real = data_schema.io.atomic_write_bytes
    monkeypatch.setattr(data_schema.io, "atomic_write_bytes", lambda path, data: calls.append(bytes(data)) or real(path, data))
    write_dataset(ds, tmp_path / "run.nc")
    assert len(calls) == 1 and calls[0][:8] == b"\x89HDF\r\n\x1a\n"  # one finished HDF5 file, written once
    xr.testing.assert_identical(read_dataset(tmp_path / "run.nc"), ds)
    np.testing.assert_array_equal(read_dataset(tmp_path / "run.nc")["eta_r"].values, ds["eta_r"].values)
