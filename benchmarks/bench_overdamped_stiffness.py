"""Cost and accuracy of the overdamped integrator against the contact stiffness k_n.

Run: python benchmarks/bench_overdamped_stiffness.py [N] [strain]   (docs/benchmarks/integrators.md)

The same packing and state point (phi = 0.56, f_r = 90, passive, mu_p = 1) at the default k_n
(the inertial default, 4.16e7) and at 1e7 (the stress rule alone); prints wall time, the mean eta_r
after the first 0.1 strain, and the largest overlap.
"""

from __future__ import annotations

import sys
import time
import warnings

from simulator import SimulationConfig, simulate


def main(N: int = 150, strain: float = 0.3) -> None:
    warnings.simplefilter("ignore")
    print("| k_n | wall time (s) | eta_r | largest overlap / a |")
    print("|---|---|---|---|")
    for k_n in (None, 1.0e7):
        config = SimulationConfig(phi=0.56, N=N, f_r=90.0, strain=strain, seed=3, integrator="overdamped",
                                  stokes_number=0.0, k_n=k_n)
        start = time.perf_counter()
        run = simulate(config, progress=False)
        elapsed = time.perf_counter() - start
        late = run.strain > 0.1
        print(f"| {config.normal_stiffness:.3g}{' (default)' if k_n is None else ''} | {elapsed:.1f} | "
              f"{float(run.eta_r[late].mean()):.1f} | {float(run.max_overlap.max()):.4f} |")


if __name__ == "__main__":
    main(*(int(sys.argv[1]),) if len(sys.argv) > 1 else (), *(float(sys.argv[2]),) if len(sys.argv) > 2 else ())
