"""Sweeps: many simulations over a grid of state points, run in parallel, resumable and content-addressed.

The package is four layers, each importing only the ones before it:

* :mod:`simulator.sweep.grid`: the description (:class:`Sweep`, from TOML or Python), its state
  points (:class:`StatePoint`) and their content-hashed ids (:func:`point_id`);
* :mod:`simulator.sweep.store`: the sweep directory (manifests, per-point status, checksums,
  locks, clean-up of temporary files);
* :mod:`simulator.sweep.execute`: running one point in a worker (:func:`run_point`) and all of
  them on an executor (:func:`run_sweep`), with workers that die with their parent;
* :mod:`simulator.sweep.cluster`: dask executors, dask-jobqueue clusters and Slurm job arrays.

The public names of all four are importable from here (``from simulator.sweep import Sweep,
run_sweep``). The layout of a sweep directory and what a rerun does are described in
docs/sweeps.md.
"""

from simulator.sweep.cluster import dask_executor, jobqueue_cluster, slurm_script
from simulator.sweep.execute import (
    PointOutcome, PointTask, SweepReport, default_runner, load_runner, run_point, run_sweep,
)
from simulator.sweep.grid import GRID_KEYS, StatePoint, Sweep, SweepError, point_id
from simulator.sweep.store import (
    CHECKPOINT_FILE, LOCK_FILE, MANIFEST_FILE, MANIFESTS_DIR, POINTS_DIR, RUN_FILE, STATUS_FILE, SWEEP_FILE,
    point_state, prepare_sweep_dir, read_manifest, read_status, runner_name, sweep_status,
)

__all__ = [
    "CHECKPOINT_FILE", "GRID_KEYS", "LOCK_FILE", "MANIFEST_FILE", "MANIFESTS_DIR", "POINTS_DIR", "RUN_FILE",
    "STATUS_FILE", "SWEEP_FILE", "PointOutcome", "PointTask", "StatePoint", "Sweep", "SweepError", "SweepReport",
    "dask_executor", "default_runner", "jobqueue_cluster", "load_runner", "point_id", "point_state",
    "prepare_sweep_dir", "read_manifest", "read_status", "run_point", "run_sweep",
    "runner_name", "slurm_script", "sweep_status",
]
