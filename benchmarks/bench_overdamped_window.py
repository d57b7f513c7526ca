"""Accuracy of the overdamped integrator's settings over a short window, against its small-step limit.

Run (docs/benchmarks/integrators.md, "Sliding contacts linearised across their direction"):

    python benchmarks/bench_overdamped_window.py [--N 150] [--window 0.02] [--f-r 90 800 0]

For each f_r: one state (phi = 0.56, mu_p = 1, seed 3, an inertial St = 0.01 run of ``--warmup``
strain from the packing), then every variant of :data:`VARIANTS` for ``--window`` strain from a copy
of it, sampled every ``--every`` strain. The reference is the scheme with sliding contacts linearised
across their direction (``sliding_tangent=True``) at max_displacement 5e-5 and CG tolerance 1e-7; the
default scheme (explicit in the whole tangent plane) at those settings shows that both converge to one
limit. Printed per
variant: CG iterations and re-solves per substep, the window mean of eta_r, its relative error and
the largest relative error of a sample against the reference. Over a window this short the
trajectories of a dense frictional suspension stay close enough for a sample-by-sample comparison
at low stress; at sigma* ~ 3 and inf they start to drift apart within it, so the window mean is the
measure there, and only long runs measure a bias below about 1 % (benchmarks/bench_time_to_accuracy.py).
"""

from __future__ import annotations

import argparse
import copy
import warnings

import numpy as np

from simulator import SimulationConfig, measure
from simulator.integrators.inertial import InertialVerlet
from simulator.integrators.overdamped.stepper import W_ITERATIONS, W_RESTICKS, W_SUBSTEPS, OverdampedImplicit
from simulator.run import initial_system
from simulator.state import C_STEP

VARIANTS = {
    "reference: linearised across e, max_displacement 5e-5, tolerance 1e-7":
        dict(max_displacement=5e-5, tolerance=1e-7, sliding_tangent=True),
    "explicit (default scheme), 5e-5, 1e-7": dict(max_displacement=5e-5, tolerance=1e-7),
    "linearised across e, 5e-4": dict(sliding_tangent=True),
    "explicit (default: 5e-4)": dict(),
    "linearised across e, 1e-3": dict(sliding_tangent=True, max_displacement=1e-3),
    "explicit, 1e-3": dict(max_displacement=1e-3),
    "linearised across e, 2e-3": dict(sliding_tangent=True, max_displacement=2e-3),
    "linearised across e, 4e-3": dict(sliding_tangent=True, max_displacement=4e-3),
}
"""Label -> OverdampedImplicit options; the first is the reference."""


def start_state(N: int, f_r: float, warmup: float, every: float):
    """The overdamped configuration and a system carrying the state of an inertial warm-up run."""
    base = dict(phi=0.56, N=N, f_r=f_r, strain=1.0, seed=3, sample_every=every)
    inertial = SimulationConfig(**base, integrator="inertial", stokes_number=0.01)
    warm = initial_system(inertial)
    InertialVerlet().advance(warm, int(round(warmup / (inertial.shear_rate * warm.dt))), inertial.max_overlap_abort)
    config = SimulationConfig(**base, integrator="overdamped", stokes_number=0.0, k_n=inertial.normal_stiffness)
    system = initial_system(config)
    for name in ("pos", "vel", "omega", "disp", "image"):
        getattr(system, name)[:] = getattr(warm, name)
    system.nlist = warm.nlist
    system.counters[:] = 0
    # the warm-up's strain in outer steps: the Lees–Edwards shift of the positions (to one inertial step)
    system.counters[C_STEP] = int(round(warmup / every))
    return config, system


def window(config: SimulationConfig, state, options: dict, strain: float) -> dict:
    system = copy.deepcopy(state)
    integrator = OverdampedImplicit(**options)
    integrator.prepare(system)
    eta = []
    for _ in range(int(round(strain / config.sample_every))):
        measure.reset_accumulators(system)
        status = integrator.advance(system, config.steps_per_sample, config.max_overlap_abort)[0]
        if status != 0:
            raise RuntimeError(f"integrator status {status}")
        eta.append(measure.sample(system, config)["eta_r"])
    w = integrator.work
    return {"eta": np.array(eta), "its": w[W_ITERATIONS] / w[W_SUBSTEPS], "resolves": w[W_RESTICKS] / w[W_SUBSTEPS],
            "substeps": w[W_SUBSTEPS] / strain}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--N", type=int, default=150)
    p.add_argument("--window", type=float, default=0.02)
    p.add_argument("--every", type=float, default=0.001)
    p.add_argument("--warmup", type=float, default=0.1)
    p.add_argument("--f-r", type=float, nargs="+", default=[90.0, 800.0, 0.0])
    args = p.parse_args(argv)
    warnings.simplefilter("ignore")
    print("| f_r | variant | substeps / strain | CG its / substep | re-solves / substep | eta_r of the window | "
          "error of the mean | largest error of a sample |")
    print("|---|---|---|---|---|---|---|---|")
    for f_r in args.f_r:
        config, state = start_state(args.N, f_r, args.warmup, args.every)
        reference = None
        for label, options in VARIANTS.items():
            r = window(config, state, options, args.window)
            if reference is None:
                reference = r["eta"]
                errors = ("", "")
            else:
                errors = (f"{r['eta'].mean() / reference.mean() - 1:+.1e}", f"{np.abs(r['eta'] / reference - 1).max():.1e}")
            print(f"| {f_r:g} | {label} | {r['substeps']:.0f} | {r['its']:.1f} | {r['resolves']:.2f} | "
                  f"{r['eta'].mean():.2f} | {errors[0]} | {errors[1]} |", flush=True)


if __name__ == "__main__":
    main()
