"""Both codes from the identical start state for a few steps: do they compute the same stress?

    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python -m benchmarks.lammps.first_steps --N 250 --steps 1 10 100

(Run it with ``python -m`` from the repository root, so that this checkout's ``simulator`` is imported.)
``--rotation-scale 1 2.667`` adds our runs with the rotational ("pump") couple at those multiples of
the Jeffrey–Onishi coefficient (see ``bench_lammps.run_ours``).

Over a few steps the trajectories cannot have diverged, so a difference in eta_r (or its contact and
lubrication parts) is a difference of the models or of their set-up, not of chaos.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from benchmarks.lammps.bench_lammps import run_lammps, run_ours
from simulator import SimulationConfig, make_packing, simulate


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--N", type=int, default=250)
    parser.add_argument("--phi", type=float, default=0.56)
    parser.add_argument("--steps", type=int, nargs="+", default=[1, 10, 100])
    parser.add_argument("--workdir", default="scratch/lammps_first_steps")
    parser.add_argument("--rotation-scale", type=float, nargs="*", default=[],
                        help="also run ours with the pump couple at these multiples of its coefficient")
    args = parser.parse_args(argv)
    base = SimulationConfig(phi=args.phi, N=args.N, f_r=0.0, mu_p=1.0, integrator="inertial", seed=0)
    dt = base.time_step
    packing = make_packing(args.N, args.phi, base.radius_ratio, base.seed, base.a)
    print("| steps | code | eta_r | contact | lubrication |")
    print("|---|---|---|---|---|")
    for n in args.steps:
        # one sample of n steps with the same dt (sample_every = n dt keeps dt unchanged)
        config = base.replace(sample_every=n * dt, strain=n * dt, k_n=base.normal_stiffness, dt=dt)
        assert np.isclose(config.time_step, dt)
        workdir = Path(args.workdir) / f"n{n}"
        workdir.mkdir(parents=True, exist_ok=True)
        s = run_lammps(workdir, config, packing, n, n)["series"]
        run = simulate(config, progress=False)
        print(f"| {n} | LAMMPS | {s['v_eta_r'][-1]:.5g} | {s['v_eta_contact'][-1]:.5g} | {s['v_eta_lub_pairs'][-1]:.5g} |")
        print(f"| {n} | ours | {float(run.eta_r[-1]):.5g} | {float(run.sigma_xy_contact[-1]):.5g} | {float(run.sigma_xy_lubrication[-1]):.5g} |")
        for scale in args.rotation_scale:
            run = run_ours(config.replace(lubrication_rotation=True), scale)["run"]
            print(f"| {n} | ours + pump x{scale:g} | {float(run.eta_r[-1]):.5g} | {float(run.sigma_xy_contact[-1]):.5g} | "
                  f"{float(run.sigma_xy_lubrication[-1]):.5g} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
