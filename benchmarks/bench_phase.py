"""Speed and memory of the phase diagram (run on demand, not in CI).

    python benchmarks/bench_phase.py [grid] [repeats]
    python benchmarks/bench_phase.py lines [points] [repeats]
    python benchmarks/bench_phase.py bands [members] [stresses] [repeats]

``grid`` (default): times :func:`scalingrheo.phase.phase_diagram` without an ensemble on a grid x
grid (sigma*, phi) grid at one sigma_a*, for the four model kinds that take different code paths:
linear C with the closed-form phi_J and the asymptote (the paper's functions), linear C with the
full crossover (DST edge found on a fixed x grid and refined by regula falsi), per-phi C (PCHIP
interpolation, phi_J by regula falsi in every monotone piece) and the onset-shift perturbation.

``lines``: :func:`scalingrheo.phase.dst_boundary` on ``points`` stresses (default 10^6), each
model kind.

``bands``: :func:`scalingrheo.phase.ensemble_bands` (median, 68 % and 95 % bands of phi_J,
phi_dst and phi_mu) for ``members`` parameter sets (default 200) on ``stresses`` stresses (default
5000), members x stresses line points in all, and one ``phase_diagram`` with the same ensemble on
a 300 x 300 grid.

Every case prints the best of ``repeats`` wall times (after a warm-up), and the peak of the memory
Python allocated during one more run (``tracemalloc``: NumPy's arrays included) together with the
process's peak resident set size (``resource.getrusage``, which also counts the interpreter and
the imported libraries).
"""

from __future__ import annotations

import resource
import sys
import time
import tracemalloc

import numpy as np

from scalingrheo.models import ScalingModel
from scalingrheo.phase import dst_boundary, ensemble_bands, paper_model, phase_diagram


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
        ("per-phi C (PCHIP, root finding), full crossover", per_phi, p_per_phi),
        ("onset shift, full crossover", onset, p_onset),
    ], x_c


def measure(run, repeats: int) -> tuple[str, float, float]:
    """Best wall time and the CPU time of that run ("1.23 s (CPU 1.01 s)"), tracemalloc peak (MB)
    and process peak RSS so far (MB). On a shared machine the CPU time is the steadier number."""
    run()
    times = []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        run()
        times.append((time.perf_counter() - t0, time.process_time() - c0))
    tracemalloc.start()
    run()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0      # kB on Linux
    wall, cpu = min(times)
    return f"{wall:.3f} s (CPU {cpu:.3f} s)", peak / 1e6, rss


def ensemble(params: dict, n: int, seed: int = 0) -> list[dict]:
    """A spread around ``params``: 2 % in sigma0 and C, 0.004 in phi0, 0.1 in delta, a factor 2 in w."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        z = rng.standard_normal(5)
        p = dict(params)
        p["sigma0"] *= np.exp(0.02 * z[0])
        p["phi0"] += 0.004 * z[1]
        p["delta"] += 0.1 * z[2]
        if "w" in p:
            p["w"] *= np.exp(0.7 * z[3])
        for name in p:
            if name in ("c1", "c0") or name.startswith("C_"):
                p[name] *= np.exp(0.02 * z[4])
        out.append(p)
    return out


def main_grid(grid: int = 1000, repeats: int = 5) -> None:
    runs, _ = cases()
    print(f"phase_diagram (no ensemble) on a {grid} x {grid} grid, one sigma_a* = 150, best of {repeats} (after one warm-up)")
    print("| model | grid | best time | tracemalloc peak | peak RSS |")
    print("|---|---|---|---|---|")
    for name, model, params in runs:
        best, peak, rss = measure(lambda: phase_diagram((model, params), 150.0, grid=grid, ensemble=None), repeats)
        print(f"| {name} | {grid} x {grid} | {best} | {peak:.0f} MB | {rss:.0f} MB |")


def main_lines(points: int = 10**6, repeats: int = 3) -> None:
    runs, _ = cases()
    sigma = np.logspace(-3, 3, points)
    print(f"dst_boundary (full crossover where the model has it) on {points} stresses, sigma_a* = 150, best of {repeats}")
    print("| model | points | best time | tracemalloc peak | peak RSS |")
    print("|---|---|---|---|---|")
    for name, model, params in runs:
        best, peak, rss = measure(lambda: dst_boundary(model, params, sigma, 150.0), repeats)
        print(f"| {name} | {points} | {best} | {peak:.0f} MB | {rss:.0f} MB |")


def main_bands(members: int = 200, stresses: int = 5000, repeats: int = 3) -> None:
    runs, _ = cases()
    sigma = np.logspace(-2, 3, stresses)
    print(f"ensemble_bands: {members} members x {stresses} stresses = {members * stresses} line points, sigma_a* = 150, "
          f"best of {repeats}; then phase_diagram with the same ensemble on a 300 x 300 grid")
    print("| model | what | best time | tracemalloc peak | peak RSS |")
    print("|---|---|---|---|---|")
    for name, model, params in runs:
        draws = ensemble(params, members)
        best, peak, rss = measure(lambda: ensemble_bands(model, draws, sigma, 150.0), repeats)
        print(f"| {name} | bands, {members} x {stresses} | {best} | {peak:.0f} MB | {rss:.0f} MB |")
        best, peak, rss = measure(lambda: phase_diagram((model, params), 150.0, grid=300, ensemble=draws), 1)
        print(f"| {name} | diagram 300 x 300, {members} members | {best} | {peak:.0f} MB | {rss:.0f} MB |")


if __name__ == "__main__":
    args = sys.argv[1:]
    if args and args[0] == "lines":
        main_lines(*(int(a) for a in args[1:3]))
    elif args and args[0] == "bands":
        main_bands(*(int(a) for a in args[1:4]))
    else:
        main_grid(*(int(a) for a in args[:2]))
