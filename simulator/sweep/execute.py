"""Running the points of a sweep: one point in a worker (:func:`run_point`), all of them (:func:`run_sweep`).

:func:`run_sweep` runs the points on any :class:`concurrent.futures.Executor` (a local process
pool by default, a dask cluster through :func:`simulator.sweep.dask_executor`). A rerun skips
points whose ``run.nc`` is current, resumes points that have a checkpoint and, only when asked
(``retry_failed``), reruns failed ones.

The runner is any top-level (picklable) callable
``runner(config, *, checkpoint_path=None, progress=True) -> xarray.Dataset`` returning a RUN
dataset; the default is :func:`simulator.simulate`. A sweep run with ``threads`` > 1 passes
``threads=`` to the runner too (the numba threads of each point; not part of any id).
"""

from __future__ import annotations

import concurrent.futures as cf
from concurrent.futures.process import BrokenProcessPool
import importlib
import inspect
import multiprocessing
import os
import secrets
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from data_schema import write_dataset
from simulator.config import SimulationConfig
from simulator.sweep.grid import StatePoint, Sweep, select_points
from simulator.sweep.store import (
    CHECKPOINT_FILE, POINTS_DIR, RUN_FILE, STATUS_FILE, _is_finished, _now, _point_lock, _write_json, file_sha256,
    holder_is_gone, lock_holder, point_state, prepare_sweep_dir, read_status, remove_temporaries, runner_name,
)
from simulator.threads import check_threads

__all__ = ["PointOutcome", "PointTask", "SweepReport", "default_runner", "load_runner", "run_point", "run_sweep"]

@dataclass(frozen=True)
class PointTask:
    """What a worker needs to run one point (picklable).

    ``run_token`` names the round of :func:`run_sweep` that submitted it (recorded in the status),
    so that a point left running by a lost worker is told from one left by an earlier sweep.
    """

    point: StatePoint
    point_dir: str
    runner: Callable[..., Any]
    progress: bool = False
    threads: int = 1
    run_token: str = ""


@dataclass(frozen=True)
class PointOutcome:
    """The result of one point of a sweep run.

    Attributes
    ----------
    index, id : int, str
        The state point.
    state : {"done", "failed", "skipped", "busy"}
        ``skipped``: already done before this run; ``busy``: another process holds the point.
    resumed : bool
        The runner was given an existing checkpoint.
    error : str
        The error text of a failed point, who holds a busy one (empty otherwise).
    elapsed : float
        Wall time of the run in seconds (0 if it did not run).
    """

    index: int
    id: str
    state: str
    resumed: bool = False
    error: str = ""
    elapsed: float = 0.0


def run_point(task: PointTask) -> PointOutcome:
    """Run one state point in the current process and write its files. The sweep's worker.

    Exceptions of the runner are recorded in status.json (state "failed", error text and
    traceback) and returned as a failed outcome, so one bad point never stops a sweep; so are
    failures to write (a full disk), as far as the status can still be written. Temporary files
    a killed writer left behind are removed first. A checkpoint the runner cannot read
    (:class:`simulator.checkpoint.CorruptCheckpointError`) is set aside as
    ``checkpoint.npz.corrupt`` and the point restarts from the beginning (its status says so
    under ``restarted``). The finished point's status records the sha256 of its run.nc.
    """
    point, point_dir = task.point, Path(task.point_dir)
    point_dir.mkdir(parents=True, exist_ok=True)
    run_path, checkpoint = point_dir / RUN_FILE, point_dir / CHECKPOINT_FILE
    with _point_lock(point_dir) as locked:
        if not locked:
            return PointOutcome(point.index, point.id, "busy", error=lock_holder(point_dir))
        remove_temporaries(point_dir)
        previous = read_status(point_dir)
        if _is_finished(point_dir, previous):
            if previous.get("state") != "done":  # finished by a worker that died before saying so
                _record(point_dir, {**previous, "state": "done", "run_sha256": file_sha256(run_path)})
            return PointOutcome(point.index, point.id, "skipped")
        status = {
            "state": "running", "id": point.id, "index": point.index, "replica": point.replica,
            "attempts": int(previous.get("attempts", 0)) + 1, "started": _now(),
            "host": socket.gethostname(), "pid": os.getpid(), "resumed": checkpoint.exists(),
            "runner": runner_name(task.runner), "run_token": task.run_token,
        }
        start = time.perf_counter()
        global _CURRENT
        _CURRENT = (point_dir, status)
        try:
            _write_json(point_dir / STATUS_FILE, status)
            ds = _run_runner(task, checkpoint, status)
            write_dataset(ds, run_path)
            checkpoint.unlink(missing_ok=True)
            status.update(state="done", finished=_now(), elapsed_s=time.perf_counter() - start,
                          run_sha256=file_sha256(run_path))
            _write_json(point_dir / STATUS_FILE, status)
        except Exception as err:  # recorded, not raised: the other points go on
            elapsed = time.perf_counter() - start
            text = f"{type(err).__name__}: {err}"
            status.update(state="failed", finished=_now(), elapsed_s=elapsed, error=text, traceback=traceback.format_exc())
            text += _record(point_dir, status)
            return PointOutcome(point.index, point.id, "failed", status["resumed"], text, elapsed)
        finally:
            _CURRENT = None
        return PointOutcome(point.index, point.id, "done", status["resumed"], "", status["elapsed_s"])


def _run_runner(task: PointTask, checkpoint: Path, status: dict[str, Any]):
    """The runner's dataset for the task's point; a corrupt checkpoint is set aside and the point restarted."""
    # runners without a threads parameter keep working at the default of one thread
    options = {"threads": task.threads} if task.threads != 1 else {}
    try:
        ds = task.runner(task.point.config, checkpoint_path=checkpoint, progress=task.progress, **options)
    except Exception as err:
        if not (_is_corrupt_checkpoint(err) and checkpoint.exists()):
            raise
        checkpoint.replace(checkpoint.with_name(CHECKPOINT_FILE + ".corrupt"))
        status.update(resumed=False, restarted=f"{type(err).__name__}: {err}; set aside as {CHECKPOINT_FILE}.corrupt")
        _write_json(checkpoint.parent / STATUS_FILE, status)
        ds = task.runner(task.point.config, checkpoint_path=checkpoint, progress=task.progress, **options)
    return ds.assign_attrs(point_id=task.point.id, replica=task.point.replica)


def _record(point_dir: Path, status: dict[str, Any]) -> str:
    """Write a status; on failure (a full disk) say so instead of raising: ``""`` or a note for the error text."""
    try:
        _write_json(point_dir / STATUS_FILE, status)
    except OSError as err:
        return f" (its status could not be written: {err})"
    return ""


def _is_corrupt_checkpoint(err: BaseException) -> bool:
    from simulator.checkpoint import CorruptCheckpointError

    return isinstance(err, CorruptCheckpointError)


# ---------------------------------------------------------------------------------------------
# Pool workers: they die with the sweep that started them
# ---------------------------------------------------------------------------------------------

_CURRENT: tuple[Path, dict[str, Any]] | None = None  # the point this worker is running, for the SIGTERM handler
PR_SET_PDEATHSIG = 1  # linux/prctl.h
PARENT_POLL_S = 0.5


def _init_worker(parent_pid: int) -> None:
    """Initializer of the sweep's own pool workers: tie their life to the sweep process.

    On Linux the kernel sends the worker SIGKILL when its parent dies, however it dies
    (``prctl(PR_SET_PDEATHSIG)``); elsewhere, and as a fallback, a thread polls the parent pid.
    SIGTERM (the pool terminating its workers after one was lost) marks the point being run
    ``interrupted`` before the worker exits, so that it resumes rather than counting as lost.
    """
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: the thread below still watches
            pass
    if os.getppid() != parent_pid:  # the parent died before the above took effect
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True, name="sweep-parent-watch").start()
    signal.signal(signal.SIGTERM, _on_sigterm)


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def _on_sigterm(signum, frame) -> None:
    current = _CURRENT
    if current is not None:
        point_dir, status = current
        _record(point_dir, {**status, "state": "interrupted", "finished": _now()})
    os._exit(128 + signum)


# ---------------------------------------------------------------------------------------------
# Runners
# ---------------------------------------------------------------------------------------------

def default_runner() -> Callable[..., Any]:
    """:func:`simulator.simulate`, imported when first needed."""
    import simulator

    try:
        return simulator.simulate
    except AttributeError:
        raise RuntimeError("simulator.simulate is not available in this installation; pass a runner") from None


def load_runner(spec: str) -> Callable[..., Any]:
    """The runner named ``module:function`` (e.g. ``simulator:simulate``)."""
    module, sep, name = spec.partition(":")
    if not sep or not module or not name:
        raise ValueError(f"runner {spec!r}: expected 'module:function', e.g. 'simulator:simulate'")
    obj: Any = importlib.import_module(module)
    for part in name.split("."):
        obj = getattr(obj, part)
    if not callable(obj):
        raise ValueError(f"runner {spec!r} is not callable")
    return obj


def _warm_up(runner: Callable[..., Any], config: SimulationConfig) -> None:
    """Compile the runner's kernels once in this process, before forking the pool's workers.

    A runner may offer ``runner.warm_up()``. For :func:`simulator.simulate` (whose numba kernels
    compile on first call, or load from numba's disk cache) a tiny run of the first point's
    settings with few particles and one sample of strain does it. Forked workers inherit the
    compiled code. Failures are ignored: warming up only saves time.
    """
    hook = getattr(runner, "warm_up", None)
    try:
        if callable(hook):
            hook()
        elif runner_name(runner) == "simulator.run:simulate":
            runner(config.replace(N=min(config.N, 40), strain=config.sample_every, checkpoint_every=config.sample_every),
                   checkpoint_path=None, progress=False)
    except Exception:  # a warm-up problem shows up again, with its message, in the real runs
        pass


def _takes_threads(runner: Callable[..., Any]) -> bool:
    """Whether ``runner`` accepts a ``threads`` keyword (a runner without a signature is given the benefit of the doubt)."""
    try:
        parameters = inspect.signature(runner).parameters.values()
    except (TypeError, ValueError):
        return True
    return any(p.name == "threads" or p.kind is p.VAR_KEYWORD for p in parameters)


def _check_threads_option(runner: Callable[..., Any], threads: int) -> int:
    """``threads`` as an int >= 1; a runner must take a ``threads`` argument for more than one.

    The upper bound (the cores numba sees) is checked where the point runs, which may be another machine.
    """
    threads = check_threads(threads, local=False)
    if threads > 1 and not _takes_threads(runner):
        raise ValueError(f"threads = {threads}: the runner {runner_name(runner)} takes no threads argument; "
                         "run it with threads = 1 (--threads 1)")
    return threads


# ---------------------------------------------------------------------------------------------
# Running
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SweepReport:
    """What a call of :func:`run_sweep` did.

    Attributes
    ----------
    out_dir : Path
    outcomes : tuple of PointOutcome
        One per selected point, in index order.
    """

    out_dir: Path
    outcomes: tuple[PointOutcome, ...]

    def _with(self, state: str) -> list[PointOutcome]:
        return [o for o in self.outcomes if o.state == state]

    @property
    def done(self) -> list[PointOutcome]:
        """Points run to completion in this call."""
        return self._with("done")

    @property
    def skipped(self) -> list[PointOutcome]:
        """Points that were already finished."""
        return self._with("skipped")

    @property
    def failed(self) -> list[PointOutcome]:
        """Points that failed (in this call, or earlier and not retried)."""
        return self._with("failed")

    @property
    def busy(self) -> list[PointOutcome]:
        """Points another process was running."""
        return self._with("busy")

    @property
    def resumed(self) -> list[PointOutcome]:
        """Points that continued from a checkpoint."""
        return [o for o in self.outcomes if o.resumed]

    @property
    def ok(self) -> bool:
        """Every selected point is finished."""
        return all(o.state in ("done", "skipped") for o in self.outcomes)

    def summary(self) -> str:
        text = (f"{len(self.outcomes)} point(s): {len(self.done)} run, {len(self.skipped)} already done, "
                f"{len(self.failed)} failed, {len(self.busy)} busy elsewhere, {len(self.resumed)} resumed from a checkpoint")
        for o in self.failed:
            text += f"\n  failed: point {o.index} ({o.id}): {o.error.splitlines()[0] if o.error else '?'}"
        for o in self.busy:
            text += f"\n  busy: point {o.index} ({o.id}): {o.error}"
        return text


def run_sweep(
    sweep: Sweep,
    out_dir: str | os.PathLike,
    executor: cf.Executor | None = None,
    runner: Callable[..., Any] | None = None,
    progress: bool = True,
    *,
    max_workers: int | None = None,
    retry_failed: bool = False,
    only: Iterable[int | str] | None = None,
    threads: int = 1,
) -> SweepReport:
    """Run (or finish) every state point of a sweep.

    Parameters
    ----------
    sweep : Sweep
    out_dir : path-like
        The sweep directory (created; an existing one is resumed).
    executor : concurrent.futures.Executor, optional
        Where the points run (a dask ``Client.get_executor()`` works too). Default: a local
        process pool of ``max_workers`` workers, or this process when ``max_workers == 1``.
        The local pool's workers die with this process however it dies, and a lost worker
        fails only the point it was running (the others run on a fresh pool).
    runner : callable, optional
        ``runner(config, *, checkpoint_path, progress) -> RUN dataset``; top-level and picklable.
        Default :func:`simulator.simulate`.
    progress : bool
        A progress bar over the points (and the runner's own bar when running in-process).
    max_workers : int, optional
        Workers of the default pool (default: the number of CPUs).
    retry_failed : bool
        Run points that failed before again (default: keep them failed and report them).
    only : iterable of int or str, optional
        Run only these state points (indices or ids).
    threads : int
        Numba threads of each point (default 1), passed to the runner as ``threads=`` when > 1.
        ``max_workers`` × ``threads`` should not exceed the cores. The runs are the same bit for
        bit with any number, and ids do not depend on it.

    Returns
    -------
    SweepReport
    """
    from tqdm.auto import tqdm

    runner = runner or default_runner()
    threads = _check_threads_option(runner, threads)
    out = Path(out_dir)
    points = prepare_sweep_dir(sweep, out, runner)
    selected = select_points(points, only)
    outcomes: dict[int, PointOutcome] = {}
    todo: list[StatePoint] = []
    for p in selected:
        state = point_state(out, p)
        if state == "done":
            outcomes[p.index] = PointOutcome(p.index, p.id, "skipped")
        elif state == "failed" and not retry_failed:
            error = read_status(out / POINTS_DIR / p.id).get("error", "")
            outcomes[p.index] = PointOutcome(p.index, p.id, "failed", error=f"(earlier run; retry with retry_failed) {error}")
        else:
            todo.append(p)

    if todo:
        bar = tqdm(total=len(selected), initial=len(selected) - len(todo), desc=f"sweep {sweep.name}", unit="point", disable=not progress)

        def record(outcome: PointOutcome) -> None:
            outcomes[outcome.index] = outcome
            bar.update()
            if outcome.state == "failed":
                bar.write(f"point {outcome.index} ({outcome.id}) failed: {outcome.error.splitlines()[0] if outcome.error else '?'}")

        def task(p: StatePoint, token: str = "", serial: bool = False) -> PointTask:
            return PointTask(p, str(out / POINTS_DIR / p.id), runner, progress=serial and progress and len(todo) == 1,
                             threads=threads, run_token=token)

        try:
            if executor is None and (max_workers == 1 or len(todo) == 1):
                for p in todo:
                    record(run_point(task(p, serial=True)))
            elif executor is not None:
                _run_on(executor, todo, task, out, record)
            else:
                _run_on_own_pool(todo, task, out, record, runner, max_workers or os.cpu_count() or 1, threads)
        finally:
            bar.close()
    return SweepReport(out, tuple(outcomes[p.index] for p in selected))


def _run_on(executor: cf.Executor, todo: list[StatePoint], task, out: Path, record) -> None:
    """Run the points on a given executor; a task that raises (its worker lost) fails only its point."""
    futures = {executor.submit(run_point, task(p)): p for p in todo}
    for future in cf.as_completed(futures):
        p = futures[future]
        try:
            outcome = future.result()
        except Exception as err:  # the worker itself died (killed, out of memory, unpicklable)
            outcome = _record_lost_worker(out / POINTS_DIR / p.id, p, err)
        record(outcome)


MAX_POOL_RESTARTS = 3
"""Rounds in a row that may lose a worker without telling whose point it was, before the rest fail."""


def _run_on_own_pool(todo: list[StatePoint], task, out: Path, record, runner, workers: int, threads: int) -> None:
    """Run the points on a local process pool whose workers die with this process.

    When a worker is lost (killed, out of memory), the pool breaks and terminates the others.
    Only the lost worker's point fails: it is the one whose status this round marked running
    and that no live process holds. Points its siblings were running (marked interrupted) and
    points not yet started run again on a fresh pool, resuming from their checkpoints.
    """
    _warm_up(runner, todo[0].config)
    # Forked workers start with the compiled kernels. Threaded ones are spawned: numba's
    # OpenMP threads do not survive a fork of a process that has used them (simulator.threads).
    fork = sys.platform.startswith("linux") and threads == 1
    context = multiprocessing.get_context("fork" if fork else "spawn")
    fruitless = 0
    while todo:
        token = secrets.token_hex(8)
        executor = cf.ProcessPoolExecutor(min(workers, len(todo)), mp_context=context,
                                          initializer=_init_worker, initargs=(os.getpid(),))
        broken: list[tuple[StatePoint, BaseException]] = []
        interrupted = False
        try:
            futures = {executor.submit(run_point, task(p, token)): p for p in todo}
            for future in cf.as_completed(futures):
                p = futures[future]
                try:
                    outcome = future.result()
                except BrokenProcessPool as err:
                    broken.append((p, err))
                    continue
                except Exception as err:  # e.g. a result that cannot be pickled
                    outcome = _record_lost_worker(out / POINTS_DIR / p.id, p, err)
                record(outcome)
        except KeyboardInterrupt:
            # Ctrl-C reaches the workers too (same process group); their points keep
            # status "running" and their checkpoints, so the next run resumes them.
            interrupted = True
            raise
        finally:
            executor.shutdown(wait=not interrupted, cancel_futures=True)
        todo, lost = [], 0
        for p, err in broken:
            point_dir = out / POINTS_DIR / p.id
            status = read_status(point_dir)
            if _is_finished(point_dir, status):
                record(_record_lost_worker(point_dir, p, err))
            elif status.get("state") == "running" and status.get("run_token") == token and holder_is_gone(status):
                lost += 1
                record(_record_lost_worker(point_dir, p, err, note="its worker process died while running it"))
            else:
                todo.append(p)
        fruitless = 0 if lost else fruitless + 1
        if todo and fruitless >= MAX_POOL_RESTARTS:
            for p in todo:
                record(_record_lost_worker(out / POINTS_DIR / p.id, p, RuntimeError(
                    f"the worker pool broke {MAX_POOL_RESTARTS} times in a row without a point to blame")))
            return


def _record_lost_worker(point_dir: Path, point: StatePoint, err: BaseException, note: str = "") -> PointOutcome:
    status = read_status(point_dir)
    if _is_finished(point_dir, status):  # the worker died after finishing its point
        if status.get("state") != "done":
            _record(point_dir, {**status, "state": "done", "run_sha256": file_sha256(point_dir / RUN_FILE)})
        return PointOutcome(point.index, point.id, "done")
    text = f"{type(err).__name__}: {err}" + (f" ({note})" if note else "")
    status.update(state="failed", id=point.id, index=point.index, finished=_now(), error=text,
                  traceback="".join(traceback.format_exception(err)))
    text += _record(point_dir, status)
    return PointOutcome(point.index, point.id, "failed", error=text)
