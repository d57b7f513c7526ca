"""Cluster plumbing: a dask executor for :func:`simulator.sweep.run_sweep`, dask-jobqueue clusters, Slurm job arrays."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import os
import re
import shlex
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from simulator.sweep.execute import _takes_threads, load_runner
from simulator.sweep.grid import Sweep
from simulator.sweep.store import SWEEP_FILE, _now, point_state, prepare_sweep_dir

__all__ = ["dask_executor", "jobqueue_cluster", "slurm_script"]

@contextlib.contextmanager
def dask_executor(
    scheduler: str | None = None,
    *,
    local_cluster: bool = False,
    n_workers: int | None = None,
    processes: bool = True,
    jobqueue: Mapping[str, Any] | None = None,
) -> Iterator[cf.Executor]:
    """A concurrent.futures executor backed by dask.distributed (imported only here).

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``).
    local_cluster : bool
        Start a LocalCluster of ``n_workers`` single-threaded workers (threads if not ``processes``).
    n_workers : int, optional
        Workers of a LocalCluster, or jobs of a jobqueue cluster.
    processes : bool
        LocalCluster workers are processes (default) or threads of this process.
    jobqueue : mapping, optional
        ``{"kind": "slurm" | "pbs", **cluster_kwargs}`` for a dask-jobqueue cluster
        (``cores``, ``memory``, ``walltime``, ``queue``…); needs the ``dask-jobqueue`` package.

    Yields
    ------
    concurrent.futures.Executor
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise RuntimeError("dask.distributed is not installed: pip install 'scalingrheo[distributed]'") from None
    choices = sum([scheduler is not None, local_cluster, jobqueue is not None])
    if choices != 1:
        raise ValueError("give exactly one of a scheduler address, local_cluster=True or a jobqueue configuration")
    cluster = None
    if local_cluster:
        cluster = LocalCluster(n_workers=n_workers or (os.cpu_count() or 1), threads_per_worker=1, processes=processes, dashboard_address=None)
    elif jobqueue is not None:
        cluster = jobqueue_cluster(jobqueue)
        cluster.scale(jobs=n_workers or 1)
    client = Client(cluster if cluster is not None else scheduler)
    try:
        yield client.get_executor()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def jobqueue_cluster(jobqueue: Mapping[str, Any]):
    """A dask-jobqueue cluster (not yet scaled) from ``{"kind": "slurm" | "pbs", **cluster_kwargs}``.

    ``cluster_kwargs`` go to ``SLURMCluster``/``PBSCluster`` (``cores``, ``memory``,
    ``walltime``, ``queue``...); ``cluster.job_script()`` shows the batch script its jobs will use.
    """
    options = dict(jobqueue)
    kind = options.pop("kind", "slurm")
    classes = {"slurm": "SLURMCluster", "pbs": "PBSCluster"}
    if kind not in classes:
        raise ValueError(f"jobqueue kind {kind!r}: expected one of {sorted(classes)}")
    try:
        import dask_jobqueue
    except ImportError:
        raise RuntimeError("dask-jobqueue is not installed: pip install 'scalingrheo[distributed]'") from None
    options.setdefault("scheduler_options", {"dashboard_address": None})
    return getattr(dask_jobqueue, classes[kind])(**options)


# ---------------------------------------------------------------------------------------------
# Slurm
# ---------------------------------------------------------------------------------------------

def slurm_script(
    sweep: Sweep,
    out_dir: str | os.PathLike,
    *,
    partition: str | None = None,
    time_limit: str = "24:00:00",
    cpus_per_task: int = 1,
    mem: str | None = None,
    account: str | None = None,
    max_concurrent: int | None = None,
    retry_failed: bool = False,
    runner: str | None = None,
    command: str = "scalingrheo",
    setup: Sequence[str] = (),
) -> str:
    """A Slurm job-array script with one task per unfinished state point.

    The sweep directory is prepared (sweep.toml, manifest, statuses) so that every task reads the
    same copy. Task k runs ``scalingrheo sweep OUT/sweep.toml -o OUT --only INDEX --workers 1`` for
    the k-th unfinished point (with ``--threads`` = ``cpus_per_task`` when that is more than one and
    the runner takes threads); a resubmitted script picks up what is still missing.

    Parameters
    ----------
    sweep : Sweep
    out_dir : path-like
    partition, account : str, optional
        ``#SBATCH --partition`` / ``--account``.
    time_limit : str
        ``#SBATCH --time`` per task (a point), ``HH:MM:SS`` or ``D-HH:MM:SS``.
    cpus_per_task : int
        Cores per point: the numba threads of its run (``--threads``).
    mem : str, optional
        ``#SBATCH --mem`` (``4G``).
    max_concurrent : int, optional
        At most this many tasks at once (``--array=0-K%M``).
    retry_failed : bool
        Include failed points (and pass ``--retry-failed``).
    runner : str, optional
        ``module:function`` to pass as ``--runner``.
    command : str
        How to call the CLI on the nodes (default ``scalingrheo``; any shell words, e.g. a venv's
        ``/path/to/venv/bin/scalingrheo``).
    setup : sequence of str
        Shell lines run before the command (``module load …``, ``source venv/bin/activate``).

    Returns
    -------
    str
        The script text.
    """
    out = Path(out_dir).resolve()
    loaded = load_runner(runner) if runner else None
    points = prepare_sweep_dir(sweep, out, loaded)
    (out / "slurm").mkdir(exist_ok=True)  # Slurm opens --output before the script runs
    wanted = ("pending", "checkpointed") + (("failed",) if retry_failed else ())
    todo = [p.index for p in points if point_state(out, p) in wanted]
    if not todo:
        raise ValueError(f"every state point of {out} is done{'' if retry_failed else ' or failed (use retry_failed to rerun failures)'}: nothing to submit")
    array = f"0-{len(todo) - 1}" + (f"%{max_concurrent}" if max_concurrent else "")
    lines = [
        "#!/bin/bash",
        f"#SBATCH --job-name={re.sub(r'[^A-Za-z0-9_.-]', '_', sweep.name)}",
        f"#SBATCH --array={array}",
        "#SBATCH --ntasks=1",
        f"#SBATCH --cpus-per-task={cpus_per_task}",
        f"#SBATCH --time={time_limit}",
        f"#SBATCH --output={out}/slurm/%A_%a.out",
    ]
    if partition:
        lines.append(f"#SBATCH --partition={partition}")
    if account:
        lines.append(f"#SBATCH --account={account}")
    if mem:
        lines.append(f"#SBATCH --mem={mem}")
    cmd = [*shlex.split(command), "sweep", str(out / SWEEP_FILE), "-o", str(out), "--only", '"${POINTS[$SLURM_ARRAY_TASK_ID]}"', "--workers", "1", "--no-progress"]
    if cpus_per_task > 1 and (loaded is None or _takes_threads(loaded)):
        cmd += ["--threads", str(cpus_per_task)]
    if retry_failed:
        cmd.append("--retry-failed")
    if runner:
        cmd += ["--runner", runner]
    quoted = " ".join(c if c.startswith('"$') else shlex.quote(c) for c in cmd)
    lines += [
        "",
        f"# {len(todo)} unfinished state point(s) of sweep {sweep.name!r} ({len(points)} in all); made {_now()}",
        "set -euo pipefail",
        f"mkdir -p {shlex.quote(str(out / 'slurm'))}",
        *setup,
        "export NUMBA_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}",
        f"POINTS=({' '.join(str(i) for i in todo)})",
        quoted,
    ]
    return "\n".join(lines) + "\n"
