"""The threaded pair forces of the inertial integrator against the serial loop (run on demand, not a test).

    python benchmarks/bench_parallel.py run [--N 250 1000 4000] [--steps 500] [--repeats 3] [--threads 2]
    python benchmarks/bench_parallel.py report [--write docs/benchmarks/parallel.md]

``run``: for each N a packing at phi = 0.56, f_r = 90, mu_p = 1 (k_n = 1e7, St = 0.01, seed 1: the
settings of the cost-against-N table of docs/benchmarks/integrators.md), sheared for 0.002 strain
so that contacts form. From copies of that one state, three variants of
:class:`simulator.integrators.inertial.InertialVerlet` run the same ``--steps`` steps:

* ``scatter 1``: the default on one thread, the serial pair loop with the stress summed by chunks;
* ``gather 1``: the two-pass gather (``simulator.integrators.pair_sums``) on one thread (serial compilation);
* ``gather T``: the gather on ``--threads`` threads, the default for more than one.

They are timed in turn, ``--repeats`` rounds (scatter 1, gather 1, gather T, scatter 1, ...), each
after a two-step call that compiles it, so compilation is not timed. Every measurement is appended
as a JSON line to ``--out``/parallel.jsonl with the load average (1, 5, 15 min) at its end. The
variants must end in the same state (the script checks positions and velocities bit for bit, and
records it). The wait policy of the OpenMP threads is the simulator's default (``PASSIVE``) unless
``OMP_WAIT_POLICY`` is set; run once more with ``OMP_WAIT_POLICY=ACTIVE`` to compare.

``report`` prints the Markdown table of the latest run of each (N, threads, wait policy): the
median wall time per unit strain of each variant (compilation excluded), the medians of their
ratios to ``scatter 1`` within a round, and for ``gather 1`` the same ratio of CPU time (which other
jobs on the machine disturb less than wall time); ``--write FILE`` puts it into
FILE between the lines ``<!-- bench_parallel: begin -->`` and ``<!-- bench_parallel: end -->``.
The serial loop of the time before threads (the ``old`` column of the table published in
docs/benchmarks/parallel.md) is no longer in the simulator; to compare with it, or with any
earlier revision, time the same scene in checkouts of both with ``benchmarks/bench_before_after.py
BEFORE AFTER``.
"""

from __future__ import annotations

import argparse
import copy
import datetime
import json
import math
import os
import statistics
import subprocess
import time
from pathlib import Path

import numpy as np

from simulator.config import SimulationConfig
from simulator.integrators.inertial import InertialVerlet
from simulator.packing import make_packing
from simulator.state import System, make_system
from simulator.threads import WAIT_POLICY

ROOT = Path(__file__).resolve().parents[1]
PHI = 0.56
F_R = 90.0
K_N = 1e7
WARMUP_STRAIN = 0.002
BEGIN = "<!-- bench_parallel: begin -->"
END = "<!-- bench_parallel: end -->"


def _config(N: int) -> SimulationConfig:
    return SimulationConfig(phi=PHI, N=N, f_r=F_R, mu_p=1.0, seed=1, sample_every=0.01, k_n=K_N)


def sheared_state(N: int) -> System:
    """The common start: a packing sheared for WARMUP_STRAIN with the default integrator."""
    config = _config(N)
    packing = make_packing(config.N, config.phi, config.radius_ratio, config.seed, config.a)
    system = make_system(config, packing.position, packing.radius, packing.box_length)
    integrator = InertialVerlet()
    integrator.prepare(system)
    integrator.advance(system, int(WARMUP_STRAIN / system.dt), config.max_overlap_abort)
    return system


def _commit() -> str:
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "simulator"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def run(args) -> None:
    args.out.mkdir(parents=True, exist_ok=True)
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    policy = os.environ.get("OMP_WAIT_POLICY", f"{WAIT_POLICY} (default)")
    variants = (("scatter 1", dict(threads=1)),
                ("gather 1", dict(threads=1, pair_sum="gather")), (f"gather {args.threads}", dict(threads=args.threads)))
    for N in args.N:
        base = sheared_state(N)
        abort = _config(N).max_overlap_abort
        ends = {}
        for repeat in range(args.repeats):
            for label, options in variants:
                system = copy.deepcopy(base)
                integrator = InertialVerlet(**options)
                integrator.advance(system, 2, abort)  # compiles (or loads) the kernel, untimed
                start, cpu_start = time.perf_counter(), time.process_time()
                status, _ = integrator.advance(system, args.steps, abort)
                seconds, cpu_seconds = time.perf_counter() - start, time.process_time() - cpu_start
                if status != 0:
                    raise RuntimeError(f"N = {N}, {label}: integrator status {status}")
                ends[label] = (system.pos.copy(), system.vel.copy())
                per_step = seconds / args.steps
                record = {
                    "kind": "parallel", "run": started, "commit": _commit(), "N": N, "variant": label,
                    "threads": integrator.threads, "pair_sum": integrator.pair_sum_used, "repeat": repeat,
                    "steps": args.steps, "seconds": seconds, "cpu_seconds": cpu_seconds, "ms_per_step": 1e3 * per_step,
                    "s_per_strain": per_step / system.dt, "cpu_s_per_strain": cpu_seconds / args.steps / system.dt,
                    "dt": system.dt, "pairs": int(system.nlist.n_pairs[0]),
                    "load": list(os.getloadavg()), "cores": os.cpu_count(), "wait_policy": policy,
                }
                with open(args.out / "parallel.jsonl", "a") as fh:
                    fh.write(json.dumps(record) + "\n")
                print(f"N = {N} {label:>10}: {record['ms_per_step']:.3f} ms/step, {record['s_per_strain']:.0f} s/strain "
                      f"(CPU {record['cpu_s_per_strain']:.0f}), load {record['load'][0]:.2f}", flush=True)
        reference = ends["scatter 1"]
        same = all(np.array_equal(p, reference[0]) and np.array_equal(v, reference[1]) for p, v in ends.values())
        with open(args.out / "parallel.jsonl", "a") as fh:
            fh.write(json.dumps({"kind": "check", "run": started, "N": N, "same_trajectory": same}) + "\n")
        print(f"N = {N}: the variants end in the same state bit for bit: {same}", flush=True)
        if not same:
            raise RuntimeError(f"N = {N}: the variants' trajectories differ")


def _read(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def table(records: list[dict]) -> str:
    """Markdown table of the latest run of each (N, threads, wait policy).

    Times are medians over the rounds; ratios are medians of the ratios within a round (measured a
    few seconds apart), which a load that drifts between rounds disturbs less.
    """
    checks = {(r["run"], r["N"]): r["same_trajectory"] for r in records if r["kind"] == "check"}
    timings = [r for r in records if r["kind"] == "parallel"]
    threads_of = {}
    for r in timings:
        threads_of[r["run"]] = max(threads_of.get(r["run"], 1), r["threads"])
    latest: dict[tuple, str] = {}
    for r in timings:
        key = (r["N"], threads_of[r["run"]], r["wait_policy"])
        latest[key] = max(latest.get(key, r["run"]), r["run"])
    lines = [
        "| N | pairs | T | OpenMP wait policy | scatter 1 (s/strain) | gather 1 | gather T "
        "| gather 1 / scatter 1 | gather T / scatter 1 | CPU: gather 1 / scatter 1 "
        "| load (1 min) | same trajectory | run (UTC), commit |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (N, threads, policy), run in sorted(latest.items()):
        rows = [r for r in timings if r["run"] == run and r["N"] == N]
        labels = ("scatter 1", "gather 1", f"gather {threads}")
        rounds, cpu = {}, {}
        for r in rows:
            rounds.setdefault(r["repeat"], {})[r["variant"]] = r["s_per_strain"]
            cpu.setdefault(r["repeat"], {})[r["variant"]] = r.get("cpu_s_per_strain", math.nan)
        complete = [k for k, t in rounds.items() if all(label in t for label in labels)]
        if not complete:
            continue
        median = [statistics.median(rounds[k][label] for k in complete) for label in labels]

        def ratio(a: str, b: str, times: dict = rounds) -> float:
            return statistics.median(times[k][a] / times[k][b] for k in complete)

        loads = [r["load"][0] for r in rows]
        lines.append(
            f"| {N} | {rows[0]['pairs']} | {threads} | {policy} | " + " | ".join(f"{m:.0f}" for m in median) + " | "
            f"{ratio('gather 1', 'scatter 1'):.2f} | {ratio(labels[2], 'scatter 1'):.2f} | "
            f"{ratio('gather 1', 'scatter 1', cpu):.2f} | "
            f"{min(loads):.1f}–{max(loads):.1f} | {checks.get((run, N), '?')} | "
            f"{run}, {rows[0]['commit']} |")
    return "\n".join(lines)


def report(args) -> None:
    text = table(_read(args.out / "parallel.jsonl"))
    print(text)
    if args.write:
        doc = Path(args.write)
        old = doc.read_text()
        if BEGIN not in old or END not in old:
            raise SystemExit(f"{doc}: no {BEGIN} ... {END} lines to put the table between")
        head, rest = old.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        doc.write_text(f"{head}{BEGIN}\n{text}\n{END}{tail}")
        print(f"wrote the table into {doc}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=ROOT / "scratch" / "parallel", help="where parallel.jsonl is kept")
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run")
    r.add_argument("--N", type=int, nargs="+", default=[250, 1000, 4000])
    r.add_argument("--steps", type=int, default=500, help="timed steps per measurement")
    r.add_argument("--repeats", type=int, default=3, help="rounds of the three variants")
    r.add_argument("--threads", type=int, default=2, help="threads of the threaded variant")
    r.set_defaults(func=run)
    p = sub.add_parser("report")
    p.add_argument("--write", metavar="FILE", help="put the table into FILE between the bench_parallel marker lines")
    p.set_defaults(func=report)
    args = parser.parse_args()
    args.func(args)


if __name__ == "__main__":
    main()
