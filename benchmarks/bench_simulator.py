"""Cost of the simulator per step and per strain unit (run on demand, not a test).

    python benchmarks/bench_simulator.py [--N 100 250 1000] [--phi 0.56] [--steps 3000]

For each N: a packing, a short warm-up (so compilation and the start-up are excluded), then
``--steps`` steps timed with the neighbour list rebuilt as the run needs. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import time

from simulator import SimulationConfig
from simulator.integrators import integrator_for
from simulator.run import initial_system


def bench(N: int, phi: float, f_r: float, mu_p: float, steps: int) -> dict:
    config = SimulationConfig(N=N, phi=phi, f_r=f_r, mu_p=mu_p, seed=1)
    system = initial_system(config)
    integrator = integrator_for(config.integrator)
    # warm up past the first contacts: 0.02 strain
    integrator.advance(system, int(0.02 / system.dt), config.max_overlap_abort)
    start = time.perf_counter()
    integrator.advance(system, steps, config.max_overlap_abort)
    elapsed = time.perf_counter() - start
    per_step = elapsed / steps
    return {"N": N, "phi": phi, "f_r": f_r, "mu_p": mu_p, "dt": system.dt, "pairs": int(system.nlist.n_pairs[0]),
            "ms_per_step": 1e3 * per_step, "s_per_strain": per_step / (system.dt * config.shear_rate)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--N", type=int, nargs="+", default=[100, 250, 1000])
    parser.add_argument("--phi", type=float, default=0.56)
    parser.add_argument("--f-r", type=float, default=0.0)
    parser.add_argument("--mu-p", type=float, default=1.0)
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args()
    print("| N | phi | f_r | mu_p | dt | pairs in list | ms / step | s / strain unit |")
    print("|---|---|---|---|---|---|---|---|")
    for n in args.N:
        r = bench(n, args.phi, args.f_r, args.mu_p, args.steps)
        print(f"| {r['N']} | {r['phi']} | {r['f_r']:g} | {r['mu_p']:g} | {r['dt']:.3g} | {r['pairs']} | "
              f"{r['ms_per_step']:.3f} | {r['s_per_strain']:.0f} |", flush=True)


if __name__ == "__main__":
    main()
