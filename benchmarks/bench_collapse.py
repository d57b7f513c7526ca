"""Benchmarks of the collapse fit: speed, error against data size and noise, and error-bar coverage.

Run (from the repository root; single-threaded BLAS, see docs/benchmarks/collapse.md)::

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_collapse.py timing
    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_collapse.py scaling
    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_collapse.py coverage --seeds 200 --bootstrap 30

Each part prints a Markdown table and writes its raw numbers as JSON under ``--out``
(default ``scratch/collapse/bench``); the coverage study checkpoints after every seed and resumes.
"""

from __future__ import annotations

import argparse
import json
import os
import time
import warnings
from pathlib import Path
from unittest import mock

import numpy as np
from tqdm.auto import tqdm

from data_schema import atomic_write_bytes
import scalingrheo.collapse as collapse
import scalingrheo.identifiability as identifiability
from scalingrheo.collapse import fit_collapse
from scalingrheo.synthetic import make_flow_curves, paper_truth, ragged_stress_grid

SCAN = [10, 30, 50, 75, 100, 125, 150, 175, 200, 250, 300, 400]
SHARED = ("sigma0", "beta", "sigma_a0", "alpha", "phi0", "F0", "A", "delta", "w")


def design(n_phi: int, n_sigma: int, noise: float, seed: int, scan=SCAN):
    """Paper-like synthetic data: phi in 0.50 ... 0.575, ragged sigma* grids with inf, activity scans at 7.29."""
    phis = tuple(np.round(np.linspace(0.50, 0.575, n_phi), 5))
    model, p = paper_truth("per_phi", phis=phis)
    ds = make_flow_curves(p, model, phis=phis, sigma_star=ragged_stress_grid(phis, n_sigma, include_inf=True, seed=seed),
                          sigma_a_star=scan, noise=noise, seed=seed)
    return ds, model, p


def _write(out: Path, name: str, payload) -> None:
    atomic_write_bytes(out / name, json.dumps(payload, indent=1, default=float).encode())


def _timed(call, repeat: int):
    walls, cpus, out = [], [], None
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        out = call()
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    return out, walls, cpus


def timing(args) -> None:
    load = os.getloadavg()[0]
    ds, model, p = design(28, 40, 0.04, seed=1)
    n_points, n_par = ds.sizes["point"], len(model.parameter_names)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit_collapse(ds, identify=False)  # warm-up (imports, caches)
        fit, walls, cpus = _timed(lambda: fit_collapse(ds, identify=False), args.repeat)
        fit_i, walls_i, cpus_i = _timed(lambda: fit_collapse(ds), args.repeat)
        # the same without the multistart's screening search, side by side
        with mock.patch.object(collapse, "SCREEN_STARTS", 0):
            fit_n, walls_n, cpus_n = _timed(lambda: fit_collapse(ds), args.repeat)
        # and without the polish of the profile points that set the interval ends
        with mock.patch.object(identifiability, "PROFILE_POLISH", False):
            fit_p, walls_p, cpus_p = _timed(lambda: fit_collapse(ds), args.repeat)
        # and without the multistart's starts at other crossover widths w
        with mock.patch.object(collapse, "W_STARTS", ()):
            fit_w, walls_w, cpus_w = _timed(lambda: fit_collapse(ds), args.repeat)
        t_boot = t_mcmc = float("nan")
        fit_b = fit_m = None
        if args.bootstrap:
            t = time.perf_counter()
            fit_b = fit_collapse(ds, bootstrap=args.bootstrap, seed=2, identify=False)
            t_boot = time.perf_counter() - t
        if args.mcmc_steps:
            t = time.perf_counter()
            fit_m = fit_collapse(ds, mcmc={"steps": args.mcmc_steps}, seed=3, identify=False)
            t_mcmc = time.perf_counter() - t
    rows = {
        "points": n_points, "parameters": n_par, "fit_s_median": float(np.median(walls)), "fit_s_min": float(np.min(walls)),
        "fit_s_max": float(np.max(walls)), "fit_cpu_s_median": float(np.median(cpus)),
        "fit_identify_s_median": float(np.median(walls_i)), "fit_identify_cpu_s_median": float(np.median(cpus_i)),
        "fit_identify_no_screening_s_median": float(np.median(walls_n)),
        "fit_identify_no_screening_cpu_s_median": float(np.median(cpus_n)),
        "fit_identify_no_polish_s_median": float(np.median(walls_p)),
        "fit_identify_no_polish_cpu_s_median": float(np.median(cpus_p)),
        "fit_identify_no_w_starts_s_median": float(np.median(walls_w)),
        "fit_identify_no_w_starts_cpu_s_median": float(np.median(cpus_w)), "chisqr_identify_no_w_starts": fit_w.chisqr,
        "intervals_95": fit_i.identifiability.interval_95, "intervals_95_no_polish": fit_p.identifiability.interval_95,
        "chisqr_identify": fit_i.chisqr, "chisqr_identify_no_screening": fit_n.chisqr,
        "minima": len(fit_i.identifiability.minima), "verdicts": fit_i.identifiability.verdicts,
        "load_average": load, "nfev_final_pass": fit.nfev, "redchi": fit.redchi, "success": fit.success,
        "bootstrap_replicates": args.bootstrap, "bootstrap_s": t_boot, "mcmc_steps": args.mcmc_steps,
        "mcmc_walkers": fit_m.mcmc_info["walkers"] if fit_m else None, "mcmc_s": t_mcmc,
        "mcmc_acceptance": fit_m.mcmc_info["acceptance"] if fit_m else None,
        "mcmc_max_tau": fit_m.mcmc_info["max_autocorr_steps"] if fit_m else None,
        "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS", "default"),
        "stderr": {n: [fit.stderr[n], fit_b.stderr_bootstrap[n] if fit_b else float("nan"),
                       fit_m.stderr_mcmc[n] if fit_m else float("nan")] for n in SHARED},
    }
    _write(Path(args.out), "timing.json", rows)
    print(f"| points | parameters | fit alone (staged), wall (median of {args.repeat}) | CPU | fit + profiles + multistart, wall | CPU | "
          f"bootstrap x{args.bootstrap} | MCMC {rows['mcmc_walkers']} walkers x {args.mcmc_steps} |")
    print("|---|---|---|---|---|---|---|---|")
    print(f"| {n_points} | {n_par} | {rows['fit_s_median']:.2f} s (min {rows['fit_s_min']:.2f}, max {rows['fit_s_max']:.2f}) | "
          f"{rows['fit_cpu_s_median']:.2f} s | {rows['fit_identify_s_median']:.2f} s | {rows['fit_identify_cpu_s_median']:.2f} s | "
          f"{t_boot:.1f} s | {t_mcmc:.1f} s |")
    print(f"\n1-minute load average at the start: {rows['load_average']:.1f}; minima within the margin: {rows['minima']}")
    print(f"without the screening search: {rows['fit_identify_no_screening_s_median']:.2f} s wall, "
          f"{rows['fit_identify_no_screening_cpu_s_median']:.2f} s CPU (chi-square {fit_n.chisqr:.6g}, "
          f"with it {fit_i.chisqr:.6g}); CPU ratio {rows['fit_identify_cpu_s_median'] / rows['fit_identify_no_screening_cpu_s_median']:.2f}")
    print(f"without the profile polish: {rows['fit_identify_no_polish_s_median']:.2f} s wall, "
          f"{rows['fit_identify_no_polish_cpu_s_median']:.2f} s CPU; CPU ratio "
          f"{rows['fit_identify_cpu_s_median'] / rows['fit_identify_no_polish_cpu_s_median']:.2f}")
    print(f"without the w starts: {rows['fit_identify_no_w_starts_s_median']:.2f} s wall, "
          f"{rows['fit_identify_no_w_starts_cpu_s_median']:.2f} s CPU (chi-square {fit_w.chisqr:.6g}); CPU ratio "
          f"{rows['fit_identify_cpu_s_median'] / rows['fit_identify_no_w_starts_cpu_s_median']:.2f}")
    for n in SHARED:
        a, b = fit_i.identifiability.interval_95.get(n), fit_p.identifiability.interval_95.get(n)
        if a != b:
            print(f"  {n}: 95 % interval {a} (polished) against {b}")
    print("\n| parameter | covariance | bootstrap | MCMC |\n|---|---|---|---|")
    for n, (a, b, c) in rows["stderr"].items():
        print(f"| {n} | {a:.3g} | {b:.3g} | {c:.3g} |")
    if fit_m:
        print(f"\nMCMC acceptance {rows['mcmc_acceptance']:.2f}, max autocorrelation time {rows['mcmc_max_tau']:.0f} steps")


def scaling(args) -> None:
    names = ("phi0", "sigma0", "delta", "sigma_a0")
    cases = [("n_sigma", n, 0.04) for n in (6, 12, 24, 48)] + [("noise", 24, s) for s in (0.01, 0.02, 0.04, 0.08)]
    rows = []
    for kind, n_sigma, noise in tqdm(cases, desc="scaling"):
        errs, errbars, npts = {n: [] for n in names}, {n: [] for n in names}, []
        for seed in range(args.seeds):
            ds, model, p = design(16, n_sigma, noise, seed=100 + seed)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                fit = fit_collapse(ds)
            npts.append(fit.n_data)
            for n in names:
                errs[n].append(abs(fit.params[n] - p[n]))
                errbars[n].append(fit.stderr[n])
        rows.append({"vary": kind, "n_sigma": n_sigma, "noise": noise, "points": float(np.mean(npts)),
                     **{f"{n}_rms_error": float(np.sqrt(np.mean(np.square(errs[n])))) for n in names},
                     **{f"{n}_median_stderr": float(np.nanmedian(errbars[n])) for n in names}})
    _write(Path(args.out), "scaling.json", rows)
    head = " | ".join(f"{n}: rms error / median stderr" for n in names)
    print(f"| stresses per phi | noise | points | {head} |")
    print("|---|---|---|" + "---|" * len(names))
    for r in rows:
        cells = " | ".join(f"{r[f'{n}_rms_error']:.2g} / {r[f'{n}_median_stderr']:.2g}" for n in names)
        print(f"| {r['n_sigma']} | {r['noise']} | {r['points']:.0f} | {cells} |")


def coverage(args) -> None:
    out = Path(args.out)
    path = out / "coverage.json"
    done = json.loads(path.read_text()) if path.exists() else {}
    for seed in tqdm(range(args.seeds), desc="coverage"):
        if str(seed) in done:
            continue
        ds, model, p = design(args.n_phi, args.n_sigma, 0.04, seed=1000 + seed, scan=[10, 50, 100, 150, 200, 300])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = fit_collapse(ds, bootstrap=args.bootstrap, seed=seed)
        done[str(seed)] = {"success": fit.success, "redchi": fit.redchi,
                           **{n: [fit.params[n] - p[n], fit.stderr[n], fit.stderr_bootstrap[n]] for n in SHARED}}
        _write(out, "coverage.json", done)
    runs = list(done.values())
    print(f"{len(runs)} seeds, {args.n_phi} phis x {args.n_sigma} stresses + activity scans, noise 4 %, "
          f"bootstrap {args.bootstrap} replicates; fraction of seeds with |value - truth| <= 1 (2) error bar(s)\n")
    print("| parameter | covariance 1 sigma | covariance 2 sigma | bootstrap 1 sigma | bootstrap 2 sigma | std of (value - truth)/stderr |")
    print("|---|---|---|---|---|---|")
    for n in SHARED:
        d = np.array([r[n] for r in runs], dtype=float)
        ok = np.isfinite(d[:, 1]) & np.isfinite(d[:, 2])
        pull_c = np.abs(d[ok, 0] / d[ok, 1])
        pull_b = np.abs(d[ok, 0] / d[ok, 2])
        width = np.std(d[ok, 0] / d[ok, 1])
        print(f"| {n} | {np.mean(pull_c <= 1):.2f} | {np.mean(pull_c <= 2):.2f} | {np.mean(pull_b <= 1):.2f} | "
              f"{np.mean(pull_b <= 2):.2f} | {width:.2f} |")
    print(f"\nconverged: {np.mean([r['success'] for r in runs]):.2f}; median redchi {np.median([r['redchi'] for r in runs]):.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("part", choices=("timing", "scaling", "coverage"))
    parser.add_argument("--out", default="scratch/collapse/bench")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--bootstrap", type=int, default=100)
    parser.add_argument("--mcmc-steps", type=int, default=2000)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--n-phi", type=int, default=16)
    parser.add_argument("--n-sigma", type=int, default=12)
    args = parser.parse_args()
    Path(args.out).mkdir(parents=True, exist_ok=True)
    {"timing": timing, "scaling": scaling, "coverage": coverage}[args.part](args)


if __name__ == "__main__":
    main()
