"""The on-disk store of a sweep: its directory layout, manifests, per-point status, locks and checks.

::

    out_dir/sweep.toml                    the sweep, as last run
    out_dir/manifest.json                 every state point of the last sweep: index, id, replica, config
    out_dir/manifests/<key>.json          the manifest of every sweep ever run into the directory (what
                                          scalingrheo collect reads)
    out_dir/manifests/<key>.toml          ... and its sweep file (<key>: a hash of the manifest)
    out_dir/points/<id>/run.nc            the RUN dataset (written atomically, last)
    out_dir/points/<id>/checkpoint.npz    the runner's checkpoint while a point is running
    out_dir/points/<id>/status.json       pending / running / done / failed (+ error, traceback,
                                          and for done points the sha256 of run.nc)

A point is finished only when its run.nc has the checksum its status recorded (or, for a status
without one, when the file reads as a valid RUN dataset): a file changed after it was written is
not counted as done, whatever its size and mtime.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import socket
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from data_schema import RUN, atomic_write_bytes, read_dataset
from data_schema.io import file_sha256
from simulator.sweep.grid import StatePoint, Sweep

__all__ = [
    "CHECKPOINT_FILE", "LOCK_FILE", "MANIFEST_FILE", "MANIFESTS_DIR", "POINTS_DIR", "RUN_FILE", "STATES",
    "STATUS_FILE", "SWEEP_FILE", "holder_is_gone", "lock_holder", "point_state", "prepare_sweep_dir", "read_manifest",
    "read_status", "remove_temporaries", "run_is_current", "runner_name", "sweep_status",
]

RUN_FILE = "run.nc"
STATUS_FILE = "status.json"
CHECKPOINT_FILE = "checkpoint.npz"
LOCK_FILE = ".lock"
MANIFEST_FILE = "manifest.json"
MANIFESTS_DIR = "manifests"
SWEEP_FILE = "sweep.toml"
POINTS_DIR = "points"

STATES = ("pending", "running", "interrupted", "done", "failed")
"""States a status.json records. ``interrupted``: its worker was stopped (SIGTERM) while running it."""

def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    atomic_write_bytes(path, (json.dumps(data, indent=1, sort_keys=True) + "\n").encode())


def read_status(point_dir: str | os.PathLike) -> dict[str, Any]:
    """The point's status.json, or ``{"state": "pending"}`` if it has none (or it is unreadable)."""
    path = Path(point_dir) / STATUS_FILE
    try:
        status = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        return {"state": "pending"}
    return status if isinstance(status, dict) and status.get("state") in STATES else {"state": "pending"}


def _run_is_valid(path: Path) -> bool:
    if not path.exists():
        return False
    try:
        read_dataset(path, kind=RUN.name)
    except Exception:  # any unreadable or invalid file counts as not finished
        return False
    return True


def run_is_current(point_dir: str | os.PathLike, status: Mapping[str, Any] | None = None) -> str:
    """Whether a point's run.nc is the one its status recorded: ``"current"``, ``"missing"`` or ``"changed"``.

    ``"changed"``: the status recorded a checksum and the file no longer has it (edited, corrupted
    or replaced since it was written, whatever its size and mtime say). A status without a checksum
    (a point the worker finished but could not record) falls back to reading the file: a valid RUN
    dataset is current, anything else changed.
    """
    point_dir = Path(point_dir)
    run = point_dir / RUN_FILE
    if not run.exists():
        return "missing"
    status = read_status(point_dir) if status is None else status
    recorded = status.get("run_sha256") if status.get("state") == "done" else None
    if recorded:
        return "current" if file_sha256(run) == recorded else "changed"
    return "current" if _run_is_valid(run) else "changed"


def _is_finished(point_dir: Path, status: Mapping[str, Any] | None = None) -> bool:
    """Whether the point has a complete run.nc with the content it was written with."""
    return run_is_current(point_dir, status) == "current"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def holder_is_gone(record: Mapping[str, Any]) -> bool:
    """Whether the process named by a status or lock record (``host``, ``pid``) is known to be dead.

    Only a process on this host can be checked; one elsewhere is assumed alive.
    """
    pid, host = record.get("pid"), record.get("host")
    return isinstance(pid, int) and host == socket.gethostname() and not _pid_alive(pid)


def point_state(out_dir: str | os.PathLike, point: StatePoint) -> str:
    """``done`` (current run.nc), ``failed``, ``checkpointed`` (can resume) or ``pending``."""
    point_dir = Path(out_dir) / POINTS_DIR / point.id
    if _is_finished(point_dir):
        return "done"
    if read_status(point_dir)["state"] == "failed":
        return "failed"
    if (point_dir / CHECKPOINT_FILE).exists():
        return "checkpointed"
    return "pending"


STALE_TEMPORARY_S = 600.0
"""A temporary file of the sweep directory itself older than this is a killed writer's (its writes take well under a second)."""


def remove_temporaries(directory: str | os.PathLike, older_than_s: float = 0.0) -> list[Path]:
    """Delete the temporary files (``.*.tmp``) killed writers left in a directory; returns them.

    In a point directory call it while holding the point's lock (no live writer is there); in a
    shared directory give ``older_than_s``, so that another process's write in progress is kept.
    """
    removed = []
    now = time.time()
    for tmp in Path(directory).glob(".*.tmp"):
        try:
            if older_than_s and now - tmp.stat().st_mtime < older_than_s:
                continue
            tmp.unlink()
        except FileNotFoundError:  # its writer finished or another cleaner was first
            continue
        removed.append(tmp)
    return removed


@contextlib.contextmanager
def _point_lock(point_dir: Path) -> Iterator[bool]:
    """Hold an exclusive lock on the point while running it; yields False if a live process holds it.

    The lock is an flock on ``.lock``, which the kernel drops when its holder dies (even by
    SIGKILL), so a killed sweep never leaves a point locked; the file records the holder's host
    and pid for the messages. Where flock is not available (some network filesystems), the lock
    is the exclusive creation of ``.lock.pid``, and a lock whose holder on this host is dead is
    stale and taken over (PID liveness). Two sweeps (or two Slurm tasks) on the same directory
    cannot run one point twice.
    """
    try:
        import fcntl
    except ImportError:  # not POSIX
        fcntl = None
    me = {"host": socket.gethostname(), "pid": os.getpid()}
    fd = os.open(point_dir / LOCK_FILE, os.O_CREAT | os.O_RDWR, 0o666)
    try:
        try:
            if fcntl is None:
                raise OSError("no flock")
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        except OSError:  # flock unsupported here: fall back to a pid file
            with _pid_file_lock(point_dir / (LOCK_FILE + ".pid"), me) as locked:
                yield locked
            return
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(me).encode(), 0)
        try:
            yield True
        finally:
            os.ftruncate(fd, 0)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


@contextlib.contextmanager
def _pid_file_lock(path: Path, me: Mapping[str, Any]) -> Iterator[bool]:
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        except FileExistsError:
            try:
                holder = json.loads(path.read_text())
            except (OSError, ValueError):
                holder = {}
            if not holder_is_gone(holder):
                yield False
                return
            path.unlink(missing_ok=True)  # stale: its holder died
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(json.dumps(dict(me)))
        try:
            yield True
        finally:
            path.unlink(missing_ok=True)
        return
    yield False


def lock_holder(point_dir: str | os.PathLike) -> str:
    """Who holds a point's lock, as a phrase ("held by pid 123 on node7"), from what the lock file records."""
    for name in (LOCK_FILE, LOCK_FILE + ".pid"):
        try:
            holder = json.loads((Path(point_dir) / name).read_text())
        except (OSError, ValueError):
            continue
        if isinstance(holder, dict) and "pid" in holder:
            return f"held by pid {holder['pid']} on {holder.get('host', '?')}"
    return "held by another process"


def runner_name(runner: Callable[..., Any]) -> str:
    """``module:qualname`` of a runner (what :func:`simulator.sweep.load_runner` reads back)."""
    return f"{getattr(runner, '__module__', '?')}:{getattr(runner, '__qualname__', repr(runner))}"


# ---------------------------------------------------------------------------------------------
# The sweep directory
# ---------------------------------------------------------------------------------------------

def prepare_sweep_dir(sweep: Sweep, out_dir: str | os.PathLike, runner: Callable[..., Any] | None = None) -> list[StatePoint]:
    """Create out_dir with sweep.toml, the manifests and a status file per new point.

    Temporary files of the directory itself left by a killed sweep (older than
    :data:`STALE_TEMPORARY_S`) are removed; those of a point are removed when it next runs.

    ``manifest.json`` describes this sweep; ``manifests/<key>.json`` (with its sweep file beside
    it) keeps it for good, so that a second sweep run into the same directory adds its manifest
    instead of replacing the first one's. Existing point directories are kept: ids are content
    hashes, so a changed sweep reuses the points it shares with the old one.
    """
    out = Path(out_dir)
    (out / POINTS_DIR).mkdir(parents=True, exist_ok=True)
    for directory in (out, out / MANIFESTS_DIR):
        remove_temporaries(directory, older_than_s=STALE_TEMPORARY_S)
    points = sweep.state_points()
    text = sweep.to_toml()
    manifest = {
        "name": sweep.name, "sweep_file": SWEEP_FILE, "n_points": len(points),
        "runner": runner_name(runner) if runner is not None else "simulator:simulate",
        "points": [{**p.describe(), "path": f"{POINTS_DIR}/{p.id}"} for p in points],
    }
    key = hashlib.sha256(json.dumps(manifest, sort_keys=True).encode()).hexdigest()[:16]
    kept = out / MANIFESTS_DIR
    kept.mkdir(exist_ok=True)
    if not (kept / f"{key}.json").exists():  # kept as first written: the order of the sweeps stays
        atomic_write_bytes(kept / f"{key}.toml", text.encode())
        _write_json(kept / f"{key}.json", {**manifest, "sweep_file": f"{MANIFESTS_DIR}/{key}.toml"})
    atomic_write_bytes(out / SWEEP_FILE, text.encode())
    _write_json(out / MANIFEST_FILE, manifest)
    for p in points:
        point_dir = out / POINTS_DIR / p.id
        point_dir.mkdir(exist_ok=True)
        if not (point_dir / STATUS_FILE).exists():
            _write_json(point_dir / STATUS_FILE, {"state": "pending", "id": p.id, "index": p.index, "replica": p.replica, "attempts": 0})
    return points


def read_manifest(out_dir: str | os.PathLike) -> dict[str, Any]:
    """The manifest of the sweep last run into a sweep directory."""
    path = Path(out_dir) / MANIFEST_FILE
    if not path.exists():
        raise FileNotFoundError(f"{out_dir} is not a sweep directory: no {MANIFEST_FILE}")
    try:
        return json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not a readable sweep manifest ({err})") from None


def sweep_status(out_dir: str | os.PathLike) -> dict[str, list[int]]:
    """Point indices of the last sweep in a directory by state (done, failed, checkpointed, pending, running).

    A point whose status says running but whose process on this host is dead counts as
    checkpointed (with a checkpoint) or pending; one whose run.nc changed since it was written
    counts as pending.
    """
    manifest = read_manifest(out_dir)
    out: dict[str, list[int]] = {}
    for entry in manifest["points"]:
        point_dir = Path(out_dir) / entry["path"]
        status = read_status(point_dir)
        if _is_finished(point_dir, status):
            state = "done"
        else:
            state = status["state"]
            if state == "interrupted" or (state == "running" and holder_is_gone(status)):
                state = "pending"
            if state != "failed" and (point_dir / CHECKPOINT_FILE).exists():
                state = "checkpointed"
            elif state == "done":  # status says done but the file is gone or changed
                state = "pending"
        out.setdefault(state, []).append(entry["index"])
    return out
