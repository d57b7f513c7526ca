"""CPU time per unit strain of both integrators in two source trees, side by side (run on demand).

    python benchmarks/bench_before_after.py BEFORE_TREE AFTER_TREE [--N 250] [--strain 0.02] [--rounds 5] [--f-r 90]

Each round runs, for each integrator, one fresh process per tree (alternating which tree goes
first), so that a change in the machine's load hits both alike. A process builds the same state
(phi = 0.56, f_r = 90 or ``--f-r``, mu_p = 1, seed 1, the default k_n), compiles and warms up on 0.01 strain,
then measures the CPU time of ``--strain`` strain. It uses only the public names that both trees
have (``simulator.SimulationConfig``, ``make_packing``, ``simulator.state.make_system``,
``simulator.integrators.integrator_for``). Numba's cache goes to ``scratch/bench_before_after/``
and no bytecode is written, so the trees themselves are left untouched. Prints one JSON line per
process and a Markdown table: the median CPU seconds per strain of each tree and their ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

WORKER = r"""
import json, sys, time
from simulator import SimulationConfig, make_packing
from simulator import measure
from simulator.integrators import integrator_for
from simulator.state import make_system

integrator_name, N, strain, f_r = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
kw = dict(phi=0.56, N=N, f_r=f_r, mu_p=1.0, seed=1, sample_every=0.01)
if integrator_name == "overdamped":
    kw.update(integrator="overdamped", stokes_number=0.0, dt=0.01)
config = SimulationConfig(**kw)
packing = make_packing(config.N, config.phi, config.radius_ratio, config.seed, config.a)
system = make_system(config, packing.position, packing.radius, packing.box_length)
integrator = integrator_for(config.integrator)
integrator.prepare(system)
steps = config.steps_per_sample
measure.reset_accumulators(system)
integrator.advance(system, steps, config.max_overlap_abort)  # compile and warm up: 0.01 strain
samples = round(strain / config.sample_every)
cpu = 0.0
for _ in range(samples):
    measure.reset_accumulators(system)
    start = time.process_time()
    status, _ = integrator.advance(system, steps, config.max_overlap_abort)
    cpu += time.process_time() - start
    assert status == 0, status
eta = measure.sample(system, config)["eta_r"]
print(json.dumps({"integrator": integrator_name, "cpu_seconds_per_strain": cpu / strain, "eta_r_last": eta}))
"""


def _run(tree: Path, integrator: str, N: int, strain: float, f_r: float) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1", MPLBACKEND="Agg",
               NUMBA_CACHE_DIR=str(ROOT / "scratch" / "bench_before_after" / tree.name))
    out = subprocess.run([sys.executable, "-c", WORKER, integrator, str(N), str(strain), str(f_r)], env=env, cwd=str(tree),
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--N", type=int, default=250)
    parser.add_argument("--strain", type=float, default=0.02)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--integrators", nargs="+", default=["inertial", "overdamped"])
    parser.add_argument("--f-r", type=float, default=90.0, help="the repulsion (0: sigma* = inf)")
    args = parser.parse_args(argv)
    trees = {"before": args.before.resolve(), "after": args.after.resolve()}
    times: dict[tuple[str, str], list[float]] = {}
    for r in range(args.rounds):
        for integrator in args.integrators:
            order = ("before", "after") if r % 2 == 0 else ("after", "before")
            for label in order:
                record = _run(trees[label], integrator, args.N, args.strain, args.f_r)
                record.update(tree=label, round=r)
                print(json.dumps(record), flush=True)
                times.setdefault((integrator, label), []).append(record["cpu_seconds_per_strain"])
    print("\n| integrator | before: median CPU s / strain | after | after / before | rounds |")
    print("|---|---|---|---|---|")
    for integrator in args.integrators:
        before = statistics.median(times[(integrator, "before")])
        after = statistics.median(times[(integrator, "after")])
        print(f"| {integrator} | {before:.3g} | {after:.3g} | {after / before:.3f} | {args.rounds} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
