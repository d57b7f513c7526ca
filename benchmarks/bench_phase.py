"""Speed of the phase diagram on large grids (run on demand, not in CI).

    python benchmarks/bench_phase.py [grid] [repeats]

Times :func:`scalingrheo.phase.phase_diagram` on a grid x grid (sigma*, phi) grid at one sigma_a*,
for the four model kinds that take different code paths: linear C with the closed-form phi_J and
the asymptote (the paper's functions), linear C with the full crossover (DST edge found on a fixed
x grid and refined by bisection), per-phi C (PCHIP interpolation, phi_J by bisection) and the
onset-shift perturbation. Prints the best of ``repeats`` runs (the first run of each is a warm-up).
"""

from __future__ import annotations

import sys
import time

from scalingrheo.models import ScalingModel
from scalingrheo.phase import paper_model, phase_diagram


def cases():
    paper, p_paper, _ = paper_model()
    x_c = p_paper["x_c"]
    c1, c0 = p_paper["c1"], p_paper["c0"]
    crossover = {"F0": 0.5, "A": 0.25, "delta": 1.48, "w": 1.0}
    base = {"sigma0": 0.25, "beta": 1.0, "phi0": 0.64}
    linear = ScalingModel("ramaswamy", "linear", "stretched_exp")
    p_linear = {**base, "sigma_a0": 125.0, "alpha": 3.2, "c1": c1, "c0": c0, **crossover}
    phis = (0.50, 0.51, 0.52, 0.53, 0.54, 0.55, 0.56)
    per_phi = ScalingModel("ramaswamy", "per_phi", "stretched_exp", phis=phis)
    p_per_phi = {**base, "sigma_a0": 125.0, "alpha": 3.2, **{f"C_{i}": c1 * q + c0 for i, q in enumerate(phis)}, **crossover}
    onset = ScalingModel("ramaswamy", "linear", "onset_shift")
    p_onset = {**base, "k_onset": 0.002, "c1": c1, "c0": c0, **crossover}
    return [
        ("paper: linear C, asymptote (closed-form phi_J)", paper, p_paper),
        ("linear C, full crossover", linear, p_linear),
        ("per-phi C (PCHIP, bisection), full crossover", per_phi, p_per_phi),
        ("onset shift, full crossover", onset, p_onset),
    ], x_c


def main(grid: int = 1000, repeats: int = 5) -> None:
    runs, _ = cases()
    print(f"phase_diagram on a {grid} x {grid} grid, one sigma_a* = 150, best of {repeats} (after one warm-up)")
    print("| model | grid | best time | points/s |")
    print("|---|---|---|---|")
    for name, model, params in runs:
        phase_diagram((model, params), 150.0, grid=grid)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            phase_diagram((model, params), 150.0, grid=grid)
            times.append(time.perf_counter() - t0)
        best = min(times)
        print(f"| {name} | {grid} x {grid} | {best:.3f} s | {grid * grid / best:.2e} |")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
