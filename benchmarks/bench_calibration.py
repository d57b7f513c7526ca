"""Calibration of the collapse fit's intervals: how often the stated 68 % and 95 % intervals cover the truth.

Synthetic flow-curve sets are drawn from known truths (``scalingrheo.synthetic``) with realistic
spans: 4 to 6 volume fractions, data that stop short of x_c (the largest x of the data drawn
between 0.5 and 0.9), 4 % noise, ragged stress grids, half of the sets with an activity
perturbation. Each is fitted with the defaults of :func:`scalingrheo.collapse.fit_collapse`
(staged workflow, profiles, multistart) and, per parameter, it is recorded whether the truth lies
inside the 68 % and 95 % intervals and which verdict the parameter got.

Run (from the repository root)::

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_calibration.py --n 200 --jobs 2

``--no-screening`` switches the multistart's screening search off, ``--no-polish`` the solving-on of
the profile points at the interval ends (for side-by-side runs). ``--rise-at-truth`` reads the
records under ``--out`` and refits each determined onset, perturbation, phi0 and F0 with it held at
its truth: it prints how often an exact profile would cover (the rise at the truth below the level)
next to how often the stated intervals did, and the quantiles of the statistic against F(1, n - p).
``--calibrate K`` fits with ``fit_collapse(..., calibrate=K)``: the determined shared parameters get
levels calibrated by K parametric-bootstrap replicates of their profile statistic (about K x 0.5 s
more CPU per set); the levels used are recorded per parameter.

It prints a Markdown table (coverage per parameter: over all sets with an open side counting as
covering, over the ``determined`` ones only, and how many were not determined) and writes the raw
records as JSON under ``--out`` (default ``scratch/calibration``), resuming from them.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

SHARED = ("sigma0", "beta", "sigma_a0", "alpha", "phi0", "F0", "A", "delta", "w")
SCAN = [0.0, 25.0, 50.0, 100.0, 150.0, 200.0]


def draw_truth(rng: np.random.Generator):
    """A random truth near the paper's values, and the design of its data set."""
    from scalingrheo.models import ScalingModel

    n_phi = int(rng.integers(4, 7))
    phis = tuple(np.round(np.sort(rng.choice(np.arange(0.50, 0.5751, 0.005), n_phi, replace=False)), 3))
    perturbed = bool(rng.random() < 0.5)
    p = {"sigma0": float(np.exp(rng.uniform(np.log(0.1), np.log(0.6)))), "beta": float(rng.uniform(0.7, 1.5)),
         "phi0": float(rng.uniform(0.62, 0.66)), "F0": float(np.exp(rng.uniform(np.log(0.3), np.log(1.0)))),
         "delta": float(rng.uniform(1.2, 2.6)), "w": float(rng.uniform(0.6, 2.0))}
    p["A"] = p["F0"] * float(np.exp(rng.uniform(np.log(0.2), np.log(1.0))))
    if perturbed:
        p["sigma_a0"] = float(np.exp(rng.uniform(np.log(80.0), np.log(200.0))))
        p["alpha"] = float(rng.uniform(2.0, 4.0))
    # C rising with phi; scaled so that the largest x of the data (sigma* = inf, largest phi) is x_top < 1
    slope = float(rng.uniform(0.0, 1.0))
    shape = 1.0 + slope * (np.asarray(phis) - phis[0]) / 0.075
    x_top = float(rng.uniform(0.5, 0.9))
    gap = p["phi0"] - np.asarray(phis)
    scale = x_top / np.max(shape / gap)
    for i, c in enumerate(shape * scale):
        p[f"C_{i}"] = float(c)
    model = ScalingModel("ramaswamy", "per_phi", "stretched_exp" if perturbed else None, phis=phis)
    return model, p, {"n_phi": n_phi, "perturbed": perturbed, "x_top": x_top}


def make_set(seed: int):
    """Set ``seed`` of the design: (flow-curve dataset, truth, design)."""
    from scalingrheo.synthetic import make_flow_curves, ragged_stress_grid

    rng = np.random.default_rng(seed)
    model, p, design = draw_truth(rng)
    phis = model.phis
    flow = make_flow_curves(p, model, phis=phis, sigma_star=ragged_stress_grid(phis, int(rng.integers(9, 15)), 1e-2, 1e2,
                                                                              seed=seed),
                            sigma_a_star=SCAN if design["perturbed"] else None, noise=0.04, seed=seed)
    return flow, p, design


def one(seed: int, calibrate: int = 0, screening: bool = True, polish: bool = True) -> dict:
    """Draw, make, fit and score one set (with ``calibrate`` replicates of the calibrated levels).

    ``screening=False`` switches off the screening search of the multistart (``SCREEN_STARTS = 0``),
    ``polish=False`` the solving-on of the profile points at the interval ends
    (``identifiability.PROFILE_POLISH``), for side-by-side runs. Each record also holds the
    chi-square of a fit started at the truth (``identify=False``): a default fit that ends above it
    has missed the truth's valley.
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import scalingrheo.collapse as collapse
    from scalingrheo.collapse import CollapseFitError, fit_collapse

    if not screening:
        collapse.SCREEN_STARTS = 0
    if not polish:
        import scalingrheo.identifiability as identifiability

        identifiability.PROFILE_POLISH = False

    flow, p, design = make_set(seed)
    t = time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            fit = fit_collapse(flow, seed=seed, calibrate=calibrate)
        except CollapseFitError as err:
            return {"seed": seed, **design, "error": str(err)}
    cpu = time.process_time() - t
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from_truth = fit_collapse(flow, seed=seed, initial={k: v for k, v in p.items() if k in fit.params}, identify=False)
    ident = fit.identifiability
    cal = ident.calibration
    out = {"seed": seed, **design, "n_points": fit.n_data, "n_varys": fit.n_varys, "scale": ident.scale, "cpu_s": cpu,
           "chisqr": float(fit.chisqr), "chisqr_from_truth": float(from_truth.chisqr), "screening": screening,
           "minima": len(ident.minima), "delta_chisqr_minima": [m["delta_chisqr"] for m in ident.minima],
           "levels": ident.levels, "calibration": None if cal is None else cal.to_json(),
           "regions_95": ident.regions_95(), "params": {}}
    truth = dict(p)
    names = [n for n in SHARED if n in fit.params] + list(fit.model.anisotropy_names)
    for n in names:
        lo95, hi95 = ident.interval_95[n]
        lo68, hi68 = ident.interval_68[n]
        v = truth[n]
        out["params"][n] = {
            "truth": v, "value": fit.params[n], "verdict": ident.verdicts[n], "method": ident.method[n],
            "interval_68": [lo68, hi68], "interval_95": [lo95, hi95], "bounds": list(fit.bounds[n]),
            "in68": bool((lo68 is None or v >= lo68) and (hi68 is None or v <= hi68)),
            "in95": bool((lo95 is None or v >= lo95) and (hi95 is None or v <= hi95)),
        }
    c = ident.derived.get("C_scale")
    if c:
        true_scale = float(np.exp(np.mean([np.log(truth[n]) for n in fit.model.anisotropy_names])))
        cover = lambda iv: bool((iv[0] is None or true_scale >= iv[0]) and (iv[1] is None or true_scale <= iv[1]))  # noqa: E731
        out["params"]["C_scale"] = {"truth": true_scale, "value": c["value"], "verdict": c["verdict"], "method": "profile",
                                    "interval_68": c["interval_68"], "interval_95": c["interval_95"],
                                    "in68": cover(c["interval_68"]), "in95": cover(c["interval_95"])}
    return out


POOLED = ("sigma0", "beta", "sigma_a0", "alpha", "phi0", "F0")


def rise_at_truth(record: dict) -> list[dict]:
    """The profile statistic at the truth of each determined pooled parameter of one record.

    The parameter is held at its truth and everything else refitted (``fit_collapse(..., fixed=...)``),
    once started from the truth and once from the record's best fit; the lower chi-square counts.
    The rise over the best fit is what an exact profile would compare with the level: below it, the
    interval should contain the truth.
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from scalingrheo.collapse import fit_collapse

    flow, p, _ = make_set(record["seed"])
    best = {k: v["value"] for k, v in record["params"].items() if k != "C_scale"}
    out = []
    for n in POOLED:
        q = record["params"].get(n)
        if not q or q["verdict"] != "determined":
            continue
        chi2 = []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for start in (p, best):
                init = {k: v for k, v in start.items() if k in best and k != n}
                chi2.append(float(fit_collapse(flow, seed=record["seed"], initial=init, fixed={n: p[n]}, identify=False).chisqr))
        out.append({"seed": record["seed"], "name": n, "rise": min(chi2) - record["chisqr"], "scale": record["scale"],
                    "dof": record["n_points"] - record["n_varys"], "minima": record["minima"], "levels": record["levels"],
                    "in68": q["in68"], "in95": q["in95"]})
    return out


def rise_table(rises: list[dict]) -> str:
    """Stated coverage against the coverage an exact profile would give, and the statistic's quantiles."""
    from scipy import stats

    rows = ["| entries | | 68 % | 95 % |", "|---|---|---|---|"]
    for label, sel in (("all", lambda e: True), ("one minimum", lambda e: e["minima"] == 1),
                       ("several minima", lambda e: e["minima"] > 1)):
        es = [e for e in rises if sel(e)]
        if not es:
            continue
        stated = [np.mean([e[k] for e in es]) for k in ("in68", "in95")]
        exact = [np.mean([e["rise"] < e["levels"][k] for e in es]) for k in ("68", "95")]
        rows.append(f"| {label} ({len(es)}) | stated intervals | {stated[0]:.3f} | {stated[1]:.3f} |")
        rows.append(f"| | rise at the truth below the level | {exact[0]:.3f} | {exact[1]:.3f} |")
    t = np.array([e["rise"] / e["scale"] for e in rises])
    dof = np.median([e["dof"] for e in rises])
    q = np.quantile(t, [0.6827, 0.95])
    f = stats.f.ppf([0.6827, 0.95], 1, dof)
    rows.append("")
    rows.append(f"rise / scale at the truth: 68.27 % and 95 % quantiles {q[0]:.2f} and {q[1]:.2f}, against "
                f"{f[0]:.2f} and {f[1]:.2f} for F(1, {dof:.0f}) (the median n - p); rises below -0.01 (the fit above "
                f"the truth's valley): {sum(e['rise'] < -0.01 for e in rises)} entries")
    return "\n".join(rows)


def table(records: list[dict]) -> str:
    rows = ["| parameter | sets | 68 % coverage (all) | 95 % coverage (all) | determined | 68 % (determined) | "
            "95 % (determined) | one side only | not determined | at bound |", "|---|---|---|---|---|---|---|---|---|---|"]
    ok = [r for r in records if "params" in r]
    names = [n for n in SHARED if any(n in r["params"] for r in ok)] + ["C_scale", "C_i (all)"]
    for n in names:
        if n == "C_i (all)":
            entries = [e for r in ok for k, e in r["params"].items() if k.startswith("C_") and k != "C_scale"]
        else:
            entries = [r["params"][n] for r in ok if n in r["params"]]
        if not entries:
            continue
        det = [e for e in entries if e["verdict"] == "determined"]
        frac = lambda es, key: f"{np.mean([e[key] for e in es]):.2f}" if es else "-"  # noqa: E731
        one_side = sum(e["verdict"] in ("lower_bound_only", "upper_bound_only") for e in entries)
        rows.append(f"| {n} | {len(entries)} | {frac(entries, 'in68')} | {frac(entries, 'in95')} | {len(det)} | "
                    f"{frac(det, 'in68')} | {frac(det, 'in95')} | {one_side} | "
                    f"{sum(e['verdict'] == 'not_determined' for e in entries)} | {sum(e['verdict'] == 'at_bound' for e in entries)} |")
    calibrated = [r for r in ok if r.get("calibration")]
    if calibrated:
        rows.append("")
        rows.append("| parameter | calibrated | 68 % coverage | 95 % coverage | median 95 % level / standard | range of the ratio |")
        rows.append("|---|---|---|---|---|---|")
        pooled = []
        for n in SHARED:
            ratio, entries = [], []
            for r in calibrated:
                lv = r["calibration"]["levels"].get(n)
                if lv is not None:
                    ratio.append(lv["95"] / r["calibration"]["default_levels"]["95"])
                    entries.append(r["params"][n])
            if not entries:
                continue
            pooled += entries
            rows.append(f"| {n} | {len(entries)} | {np.mean([e['in68'] for e in entries]):.2f} | "
                        f"{np.mean([e['in95'] for e in entries]):.2f} | {np.median(ratio):.2f} | "
                        f"{np.min(ratio):.2f}-{np.max(ratio):.2f} |")
        if pooled:
            k = len(pooled)
            c68, c95 = np.mean([e["in68"] for e in pooled]), np.mean([e["in95"] for e in pooled])
            rows.append(f"| all calibrated | {k} | {c68:.2f} (+- {np.sqrt(c68 * (1 - c68) / k):.2f}) | "
                        f"{c95:.2f} (+- {np.sqrt(c95 * (1 - c95) / k):.2f}) | | |")
    failed = len(records) - len(ok)
    cpu = [r["cpu_s"] for r in ok]
    rows.append("")
    rows.append(f"{len(ok)} sets fitted ({failed} refused by the fit); CPU per fit: median {np.median(cpu):.2f} s, "
                f"max {np.max(cpu):.2f} s; sets with more than one minimum within the margin: "
                f"{sum(r['minima'] > 1 for r in ok)}")
    above = [r for r in ok if "chisqr_from_truth" in r and r["chisqr"] > r["chisqr_from_truth"] + 1.0]
    if any("chisqr_from_truth" in r for r in ok):
        rows.append(f"sets whose fit ended more than 1 above the chi-square of a fit started at the truth: {len(above)}"
                    + (f" (seeds {', '.join(str(r['seed']) for r in above)})" if above else ""))
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=200, help="number of synthetic sets (default 200)")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--out", default="scratch/calibration", help="directory of the raw records")
    parser.add_argument("--no-screening", action="store_true",
                        help="switch off the screening search of the multistart (for a side-by-side run)")
    parser.add_argument("--no-polish", action="store_true",
                        help="switch off the solving-on of the profile points at the interval ends (side by side)")
    parser.add_argument("--rise-at-truth", action="store_true",
                        help="for the records under --out: refit each determined onset, perturbation, phi0 and F0 with "
                             "it held at the truth and compare the rise with the level (rise_at_truth.json, resumed)")
    parser.add_argument("--calibrate", type=int, default=0, metavar="K",
                        help="calibrate the profile levels with K parametric-bootstrap replicates per set (default 0: off)")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "records.json"
    records = {r["seed"]: r for r in json.loads(path.read_text())} if path.exists() else {}
    if args.rise_at_truth:
        rpath = out / "rise_at_truth.json"
        rises = {r["seed"]: r for r in json.loads(rpath.read_text())} if rpath.exists() else {}
        todo = [records[s] for s in range(args.first_seed, args.first_seed + args.n)
                if s in records and s not in rises and "params" in records[s]]
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            for rec, entries in zip(todo, pool.map(rise_at_truth, todo)):
                rises[rec["seed"]] = {"seed": rec["seed"], "entries": entries}
                tmp = rpath.with_suffix(".tmp")
                tmp.write_text(json.dumps(list(rises.values()), default=float))
                tmp.replace(rpath)
        print(rise_table([e for s in range(args.first_seed, args.first_seed + args.n) if s in rises
                          for e in rises[s]["entries"]]))
        return
    todo = [s for s in range(args.first_seed, args.first_seed + args.n) if s not in records]
    t = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for rec in pool.map(functools.partial(one, calibrate=args.calibrate, screening=not args.no_screening,
                                              polish=not args.no_polish), todo):
            records[rec["seed"]] = rec
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(list(records.values()), default=float))
            tmp.replace(path)
    wall = time.perf_counter() - t
    chosen = [records[s] for s in range(args.first_seed, args.first_seed + args.n)]
    print(table(chosen))
    print(f"\nwall time of this run: {wall:.0f} s for {len(todo)} new sets with {args.jobs} job(s)")


if __name__ == "__main__":
    main()
