"""Cost and accuracy of the overdamped integrator against the contact stiffness k_n.

Run: python benchmarks/bench_overdamped_stiffness.py [N] [strain]   (docs/benchmarks/integrators.md)

The same packing and state point (phi = 0.56, f_r = 90, passive, mu_p = 1) at the default k_n
(the inertial default, 4.16e7) and at 1e7 (the stress rule alone), from the same start. Prints the
wall time, the mean eta_r after the first third of the strain, the largest overlap, and where the
cost goes: substeps per unit strain (the displacement bound) and CG iterations per substep (the
conditioning of the resistance matrix with the contacts' stiffness linearised into it).
"""

from __future__ import annotations

import sys
import time
import warnings

import numpy as np

from simulator import SimulationConfig, measure
from simulator.overdamped import W_ITERATIONS, W_SUBSTEPS, W_UNCONVERGED, OverdampedImplicit
from simulator.run import initial_system


def main(N: int = 150, strain: float = 0.3) -> None:
    warnings.simplefilter("ignore")
    print("| k_n | wall time (s) | s / strain | eta_r (last 2/3) | largest overlap / a | substeps / strain | CG its / substep | unconverged solves |")
    print("|---|---|---|---|---|---|---|---|")
    for k_n in (None, 1.0e7):
        config = SimulationConfig(phi=0.56, N=N, f_r=90.0, strain=strain, seed=3, integrator="overdamped",
                                  stokes_number=0.0, k_n=k_n, sample_every=0.01)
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


if __name__ == "__main__":
    main(*(int(sys.argv[1]),) if len(sys.argv) > 1 else (), *(float(sys.argv[2]),) if len(sys.argv) > 2 else ())
