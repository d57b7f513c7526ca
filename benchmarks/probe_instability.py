"""How the inertial integrator's instability check separates stable from unstable time steps (run on demand).

    python benchmarks/probe_instability.py [--multiples 1 1.5 2 3 5 7] [--strain 0.02]

For six small state points (N = 40-60: dilute, dense, frictionless, jammed without repulsion,
strongly active) and dt = multiple × the default ``max_time_step``, steps one step at a time with
the check off (``REVERSAL_STEPS`` not applied: the run goes on whatever happens) and records the
longest run of consecutive net-force reversals of any particle, the step at which some particle
first reached :data:`~simulator.integrators.inertial.REVERSAL_STEPS`, and the largest net force
over force_scale. Then runs :func:`simulator.simulate` at the same dt (check on) and prints what it
gives: eta_r of each sample, or the error.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from simulator import SimulationConfig, SimulationError, make_packing, simulate
from simulator.integrators.inertial import REVERSAL_COSINE, REVERSAL_FLOOR_OVERLAP, REVERSAL_STEPS, InertialVerlet
from simulator.state import make_system

CASES = {
    "phi 0.50": dict(N=40, phi=0.5, f_r=2.0, seed=4),
    "phi 0.45": dict(N=40, phi=0.45, f_r=2.0, seed=1),
    "phi 0.58": dict(N=40, phi=0.58, f_r=2.0, seed=4),
    "phi 0.60, f_r 0": dict(N=60, phi=0.60, f_r=0.0, seed=1),
    "phi 0.56, mu_p 0": dict(N=40, phi=0.56, f_r=2.0, mu_p=0.0, seed=2),
    "phi 0.56, sigma_a* 200": dict(N=40, phi=0.56, f_r=1.0, f_a=200 * 6 * math.pi, seed=2),
}


def reversal_runs(config: SimulationConfig, strain: float) -> tuple[int, int | None, float]:
    """Longest reversal run, first step with a run of REVERSAL_STEPS (or None), max |F_i| / force_scale."""
    packing = make_packing(config.N, config.phi, seed=config.seed)
    system = make_system(config, packing.position, packing.radius, packing.box_length)
    integrator = InertialVerlet()
    integrator.prepare(system)
    floor = config.normal_stiffness * REVERSAL_FLOOR_OVERLAP * float(system.radius.min())
    runs = np.zeros(config.N, int)
    previous = system.force.copy()
    longest, first, largest = 0, None, 0.0
    for step in range(int(strain / config.time_step)):
        integrator.reversals[:] = 0  # keep the kernel's own check from stopping the probe
        status, _ = integrator.advance(system, 1, 1.0)
        if status != 0:
            break
        force = system.force
        now, before = np.linalg.norm(force, axis=1), np.linalg.norm(previous, axis=1)
        reversed_ = ((force * previous).sum(axis=1) < REVERSAL_COSINE * now * before) & (np.minimum(now, before) > floor)
        runs = np.where(reversed_, runs + 1, 0)
        longest = max(longest, int(runs.max()))
        if first is None and runs.max() >= REVERSAL_STEPS:
            first = step + 1
        largest = max(largest, float(now.max()) / config.force_scale)
        previous = force.copy()
    return longest, first, largest


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--multiples", type=float, nargs="+", default=[1, 1.5, 2, 3, 5, 7])
    parser.add_argument("--strain", type=float, default=0.02)
    args = parser.parse_args(argv)
    print("| state point | dt / default | longest reversal run | first step with a run of "
          f"{REVERSAL_STEPS} | max F_i / force_scale | simulate (check on) |")
    print("|---|---|---|---|---|---|")
    for name, kw in CASES.items():
        base = SimulationConfig(strain=args.strain, sample_every=0.01, **kw)
        for multiple in args.multiples:
            config = base.replace(dt=multiple * base.max_time_step)
            longest, first, largest = reversal_runs(config, args.strain)
            try:
                ds = simulate(config, progress=False)
                outcome = "eta_r " + ", ".join(f"{v:.1f}" for v in ds["eta_r"].values)
            except SimulationError as err:
                text = str(err)
                outcome = ("stopped: unstable" if "unstable" in text else "stopped: overlap") + \
                    " at strain " + text.split("at strain ")[1].split()[0].rstrip(";")
            print(f"| {name} | {multiple:g} | {longest} | {first if first is not None else '-'} | {largest:.3g} | {outcome} |",
                  flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
