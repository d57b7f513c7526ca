"""Does one g(Gamma_dot) act at every stress? The f·g product form tested on OSP scans at finite sigma*.

The scaling form (docs/model.md section 4) lets the perturbation enter only through the product
f(sigma) g(Gamma_dot): the g that the sigma* = inf scans fix must also describe the scans at a finite
stress. This script fits the collapse without the finite-sigma* OSP points (every other point of the
set: the passive flow curves and the sigma* = inf scans), predicts the held-out points from that fit
with a band from a bootstrap of that fit over whole phi curves, and fits again with every point to compare g's parameters.
It prints a table per held-out point and draws the figure of docs/validation.md section 6.2:

    python benchmarks/probe_osp_product_form.py                      # the shipped default set
    python benchmarks/probe_osp_product_form.py --data FLOW.nc --out FIG.png
"""

from __future__ import annotations

import argparse
import json
import math
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from data_schema import read_dataset  # noqa: E402
from scalingrheo.collapse import fit_collapse  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
G_PARAMETERS = ("sigma_a0", "alpha")


def _fit(flow, keep: np.ndarray, seed: int, bootstrap: int = 0, initial: dict | None = None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fit_collapse(flow.isel(point=np.flatnonzero(keep)), seed=seed, bootstrap=bootstrap, initial=initial)


def _interval(fit, name: str) -> str:
    lo, hi = fit.identifiability.interval_95[name]
    show = lambda v: "open" if v is None else f"{v:.3g}"  # noqa: E731
    return f"{fit.params[name]:.3g} [{show(lo)}, {show(hi)}] ({fit.verdict(name)})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(ROOT / "scalingrheo/data/flow_curves_default.nc"))
    parser.add_argument("--source", default="osp/", help="the OSP sweep's points: sources that start with this")
    parser.add_argument("--out", default=str(ROOT / "docs/figures/validation_osp_product_form.png"))
    parser.add_argument("--bootstrap", type=int, default=100,
                        help="bootstrap replicates (over whole phi curves) of the fit that predicts: its band")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--other-start", default='{"sigma_a0": 2.0, "alpha": 2.0}',
                        help="JSON initial values of a second fit without the held-out points (another minimum; "
                             "'' for none)")
    args = parser.parse_args()
    flow = read_dataset(args.data, kind="flow_curves")
    if flow.attrs.get("perturbation_name") != "osp_rate":
        raise SystemExit(f"{args.data}: not a set of OSP scans (perturbation_name is not osp_rate)")
    source = np.asarray(flow["source"].values, dtype=str)
    rate = np.asarray(flow["perturbation"].values, float)
    phi = np.asarray(flow["phi"].values, float)
    control = np.asarray(flow["gamma_dot_star"].values, float)
    held = np.char.startswith(source, args.source) & np.isfinite(control) & (rate > 0)
    valid = np.asarray(flow["valid"].values, bool)
    held &= valid
    if not held.any():
        raise SystemExit(f"{args.data}: no OSP point at a finite sigma* (f_r > 0) with Gamma_dot > 0 to hold out")
    without = _fit(flow, ~held, args.seed, args.bootstrap)
    everything = _fit(flow, np.ones(rate.size, bool), args.seed)

    sigma = np.asarray(flow["sigma_star"].values, float)
    eta = np.asarray(flow["eta_r"].values, float)
    err = np.asarray(flow["eta_r_err"].values, float)
    idx = np.flatnonzero(held)
    idx = idx[np.lexsort((rate[idx], phi[idx]))]   # by phi, then Gamma_dot
    predicted = without.predict(phi[idx], sigma[idx], rate[idx])
    draws = without.ensemble(args.bootstrap, seed=args.seed, source="bootstrap")
    band = np.array([without.model.eta_r(dict(row), phi[idx], sigma[idx], rate[idx])
                     for _, row in draws.iterrows()])
    lo, hi = np.nanpercentile(np.where(np.isfinite(band), band, np.nan), [2.5, 97.5], axis=0)
    # the same stresses without the perturbation: how much of the fall the product form puts on g
    passive = without.predict(phi[idx], sigma[idx], np.zeros(idx.size))

    print(f"data: {args.data}; {idx.size} held-out points (OSP, finite sigma*, Gamma_dot > 0)")
    print(f"fit without them: reduced chi-square {without.redchi:.3g}; with them: {everything.redchi:.3g}")
    for name in G_PARAMETERS:
        if name in without.params:
            print(f"{name}: without {_interval(without, name)}; with every point {_interval(everything, name)}")
    print("\n| phi | f_r | Gamma_dot | sigma* | eta_r (data) | predicted (95 % band) | g = 1 at that sigma* | "
          "ln(data/predicted) / error |")
    print("|---|---|---|---|---|---|---|---|")
    z = np.log(eta[idx] / predicted) / (err[idx] / eta[idx])
    for j, k in enumerate(idx):
        f_r = 6 * math.pi / control[k]
        print(f"| {phi[k]:g} | {f_r:.3g} | {rate[k]:g} | {sigma[k]:.3g} | {eta[k]:.4g} ± {err[k]:.2g} | "
              f"{predicted[j]:.4g} [{lo[j]:.4g}, {hi[j]:.4g}] | {passive[j]:.4g} | {z[j]:+.1f} |")
    print(f"\nmedian data/predicted: {np.exp(np.median(np.log(eta[idx] / predicted))):.3g}; "
          f"inside the 95 % band: {int(np.sum((eta[idx] >= lo) & (eta[idx] <= hi)))} of {idx.size}")

    # what the other minima of the fit without them predict: the minima it lists within its margin, and
    # the fit from another start
    listed = without.identifiability.minima or [{"delta_chisqr": 0.0, "params": without.params}]
    rows = [("the fit" if m["delta_chisqr"] == 0 else f"listed by it, +{m['delta_chisqr']:.3g}",
             without.chisqr + m["delta_chisqr"], {**without.params, **m["params"]}) for m in listed]
    if args.other_start:
        other = _fit(flow, ~held, args.seed, initial=json.loads(args.other_start))
        rows.append((f"from {args.other_start}", other.chisqr, dict(other.params)))
    print("\n| minimum of the fit without them | chi-square | sigma_a0 | alpha | delta | w | worst data/predicted |")
    print("|---|---|---|---|---|---|---|")
    for label, chisqr, values in rows:
        here = without.model.eta_r(values, phi[idx], sigma[idx], rate[idx])
        worst = float(np.exp(np.max(np.abs(np.log(eta[idx] / here)))))
        shown = " | ".join(f"{values[n]:.3g}" if n in values else "-" for n in ("sigma_a0", "alpha", "delta", "w"))
        print(f"| {label} | {chisqr:.1f} | {shown} | {worst:.3g} |")

    fig, ax = plt.subplots(figsize=(9.0, 4.4), constrained_layout=True)
    scans = sorted({(phi[k], control[k]) for k in idx})
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, max(1, len(scans))))
    for (p, g), colour in zip(scans, colours):
        scan = np.flatnonzero(np.char.startswith(source, args.source) & (phi == p) & (control == g) & valid)
        scan = scan[np.argsort(rate[scan])]
        shown = np.where(rate[scan] > 0, rate[scan], 0.3)
        ax.errorbar(shown, eta[scan], yerr=err[scan], fmt="o", color=colour, capsize=2,
                    label=f"φ = {p:g}, f_r = {6 * math.pi / g:.3g}: data")
        mine = [j for j, k in enumerate(idx) if phi[k] == p and control[k] == g]
        order = np.argsort(rate[idx][mine])
        pick = np.asarray(mine)[order]
        ax.plot(rate[idx][pick], predicted[pick], "-", color=colour, label=f"φ = {p:g}: predicted from the other points (95 % band)")
        ax.fill_between(rate[idx][pick], lo[pick], hi[pick], color=colour, alpha=0.2, lw=0)
        ax.plot(rate[idx][pick], passive[pick], ":", color=colour, label=f"φ = {p:g}: the same fit with g = 1")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$\dot\Gamma = \gamma_{osp}\,\omega_{osp}/\dot\gamma$  ($\dot\Gamma$ = 0 drawn at 0.3)")
    ax.set_ylabel("η_r")
    ax.set_title(r"OSP at finite $\sigma^*$: held out, predicted by $f(\sigma^*)\,g(\dot\Gamma)$", fontsize=10)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
