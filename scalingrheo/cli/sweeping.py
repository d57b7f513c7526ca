"""``scalingrheo sweep``: run a sweep of simulations; ``scalingrheo collect``: turn its runs into flow curves."""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from scalingrheo.cli import options


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep", help="run (or resume) every state point of a sweep file",
        description="Run the state points of SWEEP.toml into DIR. A rerun skips finished points, resumes "
                    "checkpointed ones and keeps failed ones failed unless --retry-failed.",
    )
    p.add_argument("sweep_file", help="the sweep description (TOML; see docs/sweeps.md)")
    p.add_argument("-o", "--out", required=True, help="sweep directory (created or resumed)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=options.integer(1), help="local worker processes (default: all cores; 1 runs in this process)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="run on a dask.distributed scheduler (tcp://host:8786)")
    where.add_argument("--local-cluster", action="store_true", help="run on a dask LocalCluster (--cluster-workers of them)")
    p.add_argument("--cluster-workers", type=options.integer(1), help="workers of the --local-cluster (default: all cores)")
    p.add_argument("--threads", type=options.integer(1), default=1,
                   help="numba threads per point (default 1; keep workers x threads <= cores); runs are the same bit for bit with any number")
    p.add_argument("--retry-failed", action="store_true", help="run failed points again")
    p.add_argument("--only", metavar="INDEX[,INDEX...]", help="run only these state points (indices or ids from manifest.json)")
    p.add_argument("--runner", metavar="MODULE:FUNCTION", help="the simulation function (default simulator:simulate)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--status", action="store_true", help="print how many points are done, failed or pending and exit")
    slurm = p.add_argument_group("Slurm job array (write a script instead of running)")
    slurm.add_argument("--slurm-script", metavar="FILE", help="write a job-array script with one task per unfinished point")
    slurm.add_argument("--partition", help="#SBATCH --partition")
    slurm.add_argument("--time", default="24:00:00", help="#SBATCH --time per point (default 24:00:00)")
    slurm.add_argument("--cpus-per-task", type=options.integer(1), default=1, help="cores per point, which its task uses as --threads (default 1)")
    slurm.add_argument("--mem", help="#SBATCH --mem, e.g. 4G")
    slurm.add_argument("--account", help="#SBATCH --account")
    slurm.add_argument("--max-concurrent", type=options.integer(1), help="at most this many array tasks at once")
    slurm.add_argument("--setup", action="append", default=[], metavar="LINE", help="shell line run before the command (repeatable)")
    p.set_defaults(func=run_sweep_command)

    c = sub.add_parser(
        "collect", help="average every run of a sweep into a flow-curve set",
        description="Steady-state means (MSER-5 transient, blocking error bars) of every run become one "
                    "FLOW_CURVES point each; jammed runs stay in with valid = False. Sweep points without a "
                    "finished run, or whose run.nc changed since it was written, are left out with a warning.",
    )
    c.add_argument("inputs", nargs="+", help="sweep directories and/or run .nc files")
    c.add_argument("-o", "--out", required=True, help="flow-curve set to write (.nc)")
    c.add_argument("--merge-replicas", action="store_true", help="average replicas of a state point (off: one point per run)")
    c.add_argument("--discard", default="auto", type=options.discard_rule, help="'auto' (MSER-5), 'none', or a strain below which samples are dropped")
    c.add_argument("--eta-r-max", type=options.number(low=0.0, high=1e12, low_open=True, what="a viscosity in (0, 1e12]"), default=None, help="flag runs with a larger mean eta_r as jammed (default 1e8)")
    c.add_argument("--require-complete", action="store_true",
                   help="exit 1 without writing if a sweep has points without a finished run or runs changed since "
                        "they were written (default: leave them out with a warning line)")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.set_defaults(func=run_collect_command)


def run_sweep_command(args: argparse.Namespace) -> int:
    from simulator.sweep import (Sweep, dask_executor, load_runner, run_sweep, slurm_script, sweep_status)

    sweep = Sweep.from_toml(args.sweep_file)
    if args.status:
        for state, indices in sorted(sweep_status(args.out).items()):
            print(f"{state:>12}: {len(indices)}")
        return 0
    if args.slurm_script:
        text = slurm_script(
            sweep, args.out, partition=args.partition, time_limit=args.time, cpus_per_task=args.cpus_per_task,
            mem=args.mem, account=args.account, max_concurrent=args.max_concurrent,
            retry_failed=args.retry_failed, runner=args.runner, setup=args.setup,
        )
        Path(args.slurm_script).write_text(text)
        n = text.count("\n")  # for the message only
        print(f"wrote {args.slurm_script} ({n} lines); submit with: sbatch {args.slurm_script}")
        return 0
    runner = load_runner(args.runner) if args.runner else None
    only = [item for item in args.only.split(",") if item.strip()] if args.only else None
    progress = not args.no_progress
    if args.scheduler or args.local_cluster:
        with dask_executor(args.scheduler, local_cluster=args.local_cluster, n_workers=args.cluster_workers) as executor:
            report = run_sweep(sweep, args.out, executor, runner, progress, retry_failed=args.retry_failed, only=only,
                               threads=args.threads)
    else:
        report = run_sweep(sweep, args.out, None, runner, progress, max_workers=args.workers, retry_failed=args.retry_failed, only=only,
                           threads=args.threads)
    print(report.summary())
    return 0 if report.ok else 1


def run_collect_command(args: argparse.Namespace) -> int:
    from data_schema import write_dataset
    from scalingrheo.importers.collect import ETA_R_MAX, IncompleteSweepWarning, collect_runs

    if args.discard == "auto":
        discard = "auto"
    elif args.discard.lower() == "none":
        discard = None
    else:
        try:
            discard = float(args.discard)
        except ValueError:
            raise ValueError(f"--discard {args.discard!r}: expected 'auto', 'none' or a strain") from None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = collect_runs(args.inputs, discard=discard, merge_replicas=args.merge_replicas,
                          eta_r_max=args.eta_r_max if args.eta_r_max is not None else ETA_R_MAX,
                          progress=not args.no_progress)
    for w in caught:
        for line in str(w.message).splitlines():
            print(f"warning: {line}", file=sys.stderr)
    if args.require_complete and any(issubclass(w.category, IncompleteSweepWarning) for w in caught):
        print(f"scalingrheo collect: {args.out} not written: the sweep is incomplete (--require-complete)", file=sys.stderr)
        return 1
    write_dataset(ds, args.out)
    valid = ds["valid"].values
    print(f"wrote {args.out}: {valid.size} point(s), {int(valid.sum())} valid")
    for source, flag in zip(ds["source"].values[~valid], ds["flag"].values[~valid]):
        print(f"  invalid: {source}: {flag}")
    return 0
