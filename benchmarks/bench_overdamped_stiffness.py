"""Cost of the overdamped integrator against the contact stiffness k_n, and its preconditioner's knobs.

Run (docs/benchmarks/integrators.md):

    python benchmarks/bench_overdamped_stiffness.py [N] [strain]
    python benchmarks/bench_overdamped_stiffness.py compare [--N 150] [--strain 0.05] [--repeat 2]

Without ``compare``: the same packing and state point (phi = 0.56, f_r = 90, passive, mu_p = 1) at
the default k_n (the inertial default, 4.16e7) and at 1e7 (the stress rule alone), from the same
start, with the default integrator. Prints the wall time, the mean eta_r after the first third of
the strain, the largest overlap, and where the cost goes: substeps per unit strain (the
displacement bound) and CG iterations per substep (the conditioning of the resistance matrix with
the contacts' stiffness linearised into it).

``compare``: the variants of :data:`VARIANTS` (the default solver and its DILU knobs) side by side,
at k_n = 4.16e7 and 1e7
and f_r = 90 and 800. Each state point starts from one packing sheared ``--warmup`` strain with the
default integrator; every variant then runs ``--strain`` from a copy of that state, ``--repeat``
times in turn (variants interleaved, so that a change of the machine's load hits all of them), and
the fastest repeat is kept. Times are CPU seconds of this process (``time.process_time``: the
machine is shared, and the wall time of a run that waits for a core says little), wall seconds
beside them. The inertial integrator (St = 0.01, the same k_n) is sheared ``--warmup`` strain from
the same packing and then timed over ``--inertial-steps`` steps in each round (after the
overdamped variants), scaled to a unit strain. Compilation is not timed. The 1-minute load
average is printed per state point.

The solvers the default replaced (block Jacobi with and without deflation, symmetric Gauss–Seidel,
DILU set up at every solve, explicit contacts) are no longer in the simulator; their measurements
are in docs/benchmarks/integrators.md. To time them again, run ``compare`` in a git worktree of a
revision that has them (``git worktree add /tmp/old b805333``; ``PYTHONPATH=/tmp/old``).
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import time
import warnings

import numpy as np

from simulator import SimulationConfig, measure
from simulator.integrators.inertial import InertialVerlet
from simulator.integrators.overdamped.stepper import W_ITERATIONS, W_REFRESHES, W_RESTICKS, W_SUBSTEPS, W_UNCONVERGED, OverdampedImplicit
from simulator.run import initial_system

VARIANTS = {
    "DILU + deflation, adaptive set-up (default)": dict(),
    "sliding contacts linearised across e (sliding_tangent=True)": dict(sliding_tangent=True),
    "linearised across e, max_displacement 1e-3": dict(sliding_tangent=True, max_displacement=1e-3),
    "linearised across e, max_displacement 2e-3": dict(sliding_tangent=True, max_displacement=2e-3),
    "DILU coupling every pair (strong = 0)": dict(strong=0.0),
    "DILU set up at a coefficient change of 2x": dict(refresh_change=2.0),
}
"""Label -> OverdampedImplicit options; the first (the default) is the reference of the speed-up column."""

STATE_POINTS = [(None, 90.0), (1.0e7, 90.0), (None, 800.0), (1.0e7, 800.0)]
"""(k_n, f_r): None is the default stiffness (4.16e7 at phi = 0.56)."""


def _config(N: int, k_n, f_r: float, **kw) -> SimulationConfig:
    base = dict(phi=0.56, N=N, f_r=f_r, strain=1.0, seed=3, integrator="overdamped", stokes_number=0.0, k_n=k_n,
                sample_every=0.01)
    base.update(kw)
    return SimulationConfig(**base)


def stiffness(N: int = 150, strain: float = 0.3) -> None:
    warnings.simplefilter("ignore")
    print("| k_n | wall time (s) | s / strain | eta_r (last 2/3) | largest overlap / a | substeps / strain | CG its / substep | unconverged solves |")
    print("|---|---|---|---|---|---|---|---|")
    for k_n in (None, 1.0e7):
        config = _config(N, k_n, 90.0, strain=strain)
        system = initial_system(config)
        integrator = OverdampedImplicit()
        integrator.prepare(system)
        integrator.advance(system, 1, config.max_overlap_abort)   # compile outside the timing
        integrator.work[:] = 0
        steps_per_sample = int(round(config.sample_every / (config.shear_rate * system.dt)))
        samples = int(round(strain / config.sample_every))
        eta, overlap = [], 0.0
        start = time.perf_counter()
        for _ in range(samples):
            measure.reset_accumulators(system)
            integrator.advance(system, steps_per_sample, config.max_overlap_abort)
            row = measure.sample(system, config)
            eta.append(row["eta_r"])
            overlap = max(overlap, row["max_overlap"])
        elapsed = time.perf_counter() - start
        sub, its = integrator.work[W_SUBSTEPS], integrator.work[W_ITERATIONS]
        print(f"| {config.normal_stiffness:.3g}{' (default)' if k_n is None else ''} | {elapsed:.1f} | "
              f"{elapsed / strain:.0f} | {np.nanmean(eta[len(eta) // 3:]):.4g} | {overlap:.4f} | {sub / strain:.0f} | "
              f"{its / max(sub, 1):.1f} | {int(integrator.work[W_UNCONVERGED])} |", flush=True)


def _timed(run) -> tuple[float, float]:
    cpu, wall = time.process_time(), time.perf_counter()
    run()
    return time.process_time() - cpu, time.perf_counter() - wall


def _inertial_run(config: SimulationConfig, warmup: float):
    """InertialVerlet at St = 0.01 and the same k_n, sheared ``warmup`` strain from the same packing."""
    inertial = config.replace(integrator="inertial", stokes_number=0.01, k_n=config.normal_stiffness)
    system = initial_system(inertial)
    integrator = InertialVerlet()
    integrator.advance(system, max(1, int(round(warmup / (inertial.shear_rate * system.dt)))), inertial.max_overlap_abort)
    return inertial, system, integrator


def compare(N: int, strain: float, warmup: float, repeat: int, inertial_steps: int) -> None:
    warnings.simplefilter("ignore")
    print(f"N = {N}, {strain} strain per run after {warmup} strain of warm-up, fastest of {repeat}; CPU s / strain "
          "(wall s / strain)")
    print("| k_n | f_r | solver | CPU s / strain (wall) | vs the default | vs inertial | CG its / substep | "
          "CG its / solve | re-solves / substep | solves / set-up | unconverged |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for k_n, f_r in STATE_POINTS:
        config = _config(N, k_n, f_r)
        base = initial_system(config)
        warm = OverdampedImplicit()
        warm.advance(base, max(1, int(round(warmup / (config.shear_rate * base.dt)))), config.max_overlap_abort)
        steps = max(1, int(round(strain / (config.shear_rate * base.dt))))
        done = steps * base.dt * config.shear_rate
        cost = {name: [] for name in VARIANTS}
        work = {}
        inertial_config, inertial_base, _ = _inertial_run(config, warmup)
        inertial_cost = []
        for _ in range(repeat):
            for name, options in VARIANTS.items():
                system = copy.deepcopy(base)
                integrator = OverdampedImplicit(**options)
                integrator.prepare(system)
                cpu, wall = _timed(lambda: integrator.advance(system, steps, config.max_overlap_abort))
                cost[name].append((cpu / done, wall / done))
                work[name] = integrator.work.copy()
            system = copy.deepcopy(inertial_base)
            integrator = InertialVerlet()
            integrator.prepare(system)
            cpu, _ = _timed(lambda: integrator.advance(system, inertial_steps, inertial_config.max_overlap_abort))
            inertial_cost.append(cpu / (inertial_steps * system.dt * inertial_config.shear_rate))
        inertial = min(inertial_cost)
        load = os.getloadavg()[0]
        reference = min(cost[next(iter(VARIANTS))])[0]
        for name in VARIANTS:
            cpu, wall = min(cost[name])
            w = work[name]
            sub = max(int(w[W_SUBSTEPS]), 1)
            solves = sub + int(w[W_RESTICKS])
            print(f"| {config.normal_stiffness:.3g} | {f_r:g} | {name} | {cpu:.1f} ({wall:.1f}) | {reference / cpu:.2f}x | "
                  f"{inertial / cpu:.2f}x | {w[W_ITERATIONS] / sub:.1f} | {w[W_ITERATIONS] / solves:.1f} | "
                  f"{w[W_RESTICKS] / sub:.2f} | {solves / max(int(w[W_REFRESHES]), 1):.1f} | {int(w[W_UNCONVERGED])} |",
                  flush=True)
        print(f"| {config.normal_stiffness:.3g} | {f_r:g} | inertial St 0.01 ({inertial_steps} steps) | {inertial:.1f} | "
              f"| 1 | | | | | |   load {load:.2f}", flush=True)


def main(argv: list[str]) -> None:
    if argv and argv[0] == "compare":
        p = argparse.ArgumentParser(prog="bench_overdamped_stiffness.py compare")
        p.add_argument("--N", type=int, default=150)
        p.add_argument("--strain", type=float, default=0.05)
        p.add_argument("--warmup", type=float, default=0.02)
        p.add_argument("--repeat", type=int, default=2)
        p.add_argument("--inertial-steps", type=int, default=5000)
        args = p.parse_args(argv[1:])
        compare(args.N, args.strain, args.warmup, args.repeat, args.inertial_steps)
    else:
        p = argparse.ArgumentParser(prog="bench_overdamped_stiffness.py",
                                    description="cost against k_n (see the module docstring); "
                                                "'compare' as the first argument times the solver's knobs")
        p.add_argument("N", type=int, nargs="?", help="number of particles (default: the function's)")
        p.add_argument("strain", type=float, nargs="?", help="strain per run (default: the function's)")
        args = p.parse_args(argv)
        stiffness(*(() if args.N is None else (args.N,)), *(() if args.strain is None else (args.strain,)))


if __name__ == "__main__":
    main(sys.argv[1:])
