"""Physics validation runs of the simulator and their figures (run on demand, not a test).

    python benchmarks/validate_simulator.py run [NAME ...]   # state points, one after another
    python benchmarks/validate_simulator.py plot             # docs/figures/validation_*.png + table

Runs go to scratch/sim/validation/<name>.nc with checkpoints beside them (an interrupted queue
resumes). Steady-state means discard the first ``TRANSIENT`` strain and use block averages
(``BLOCKS`` blocks) for the standard error, so that correlation in time is respected.
"""

from __future__ import annotations

import math
import sys
import time
import traceback
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parents[1] / "scratch" / "sim" / "validation"
FIGURES = Path(__file__).resolve().parents[1] / "docs" / "figures"
TRANSIENT = 1.0
BLOCKS = 5


def runs():
    from simulator import SimulationConfig

    # the St and dt variants keep the default k_n of St = 0.01 (the free-stiffness rule would halve it at St = 0.02)
    base_dt = SimulationConfig(phi=0.54).time_step
    k_n = SimulationConfig(phi=0.54).normal_stiffness
    return [
        # dt / St check at a calm state point, then the phi = 0.56 flow curve, then a noisier dt / St check
        ("dtst045_default", dict(N=100, phi=0.45, f_r=1.0, strain=2.0)),
        ("dtst045_st002", dict(N=100, phi=0.45, f_r=1.0, strain=2.0, stokes_number=0.02, k_n=k_n)),
        ("dtst045_halfdt", dict(N=100, phi=0.45, f_r=1.0, strain=2.0, dt=base_dt / 2)),
        ("phi056_fr0_mu1", dict(N=200, phi=0.56, f_r=0.0, strain=2.5)),
        ("phi056_fr10_mu1", dict(N=200, phi=0.56, f_r=10.0, strain=2.5)),
        ("phi056_fr100_mu1", dict(N=200, phi=0.56, f_r=100.0, strain=2.5)),
        ("phi056_fr0_mu0", dict(N=200, phi=0.56, f_r=0.0, mu_p=0.0, strain=2.5)),
        ("phi056_fr1000_mu1", dict(N=200, phi=0.56, f_r=1000.0, strain=2.5)),
        # activity at the repulsion whose passive sigma* is of order the paper's 7.29
        ("phi056_fr100_sa20", dict(N=200, phi=0.56, f_r=100.0, f_a=20 * 6 * math.pi, strain=2.5)),
        ("phi056_fr100_sa100", dict(N=200, phi=0.56, f_r=100.0, f_a=100 * 6 * math.pi, strain=2.5)),
        # stiffness convergence near phi_J^mu: three times the default k_n (dt shrinks with it)
        ("phi056_fr0_mu1_kn3", dict(N=200, phi=0.56, f_r=0.0, strain=2.5, k_n=3 * k_n)),
        ("dtst_default", dict(N=100, phi=0.54, f_r=1.0, strain=3.0)),
        ("dtst_st002", dict(N=100, phi=0.54, f_r=1.0, strain=3.0, stokes_number=0.02, k_n=k_n)),
        ("dtst_halfdt", dict(N=100, phi=0.54, f_r=1.0, strain=3.0, dt=base_dt / 2)),
    ]


def run(names: list[str]) -> None:
    from data_schema import write_dataset
    from simulator import SimulationConfig, simulate

    for name, kw in runs():
        if (names and name not in names) or (OUT / f"{name}.nc").exists():
            continue
        config = SimulationConfig(seed=1, sample_every=0.01, checkpoint_every=0.25, **kw)
        t0 = time.time()
        print(f"== {name}: {config}", flush=True)
        try:
            ds = simulate(config, checkpoint_path=OUT / f"{name}.npz", progress=True)
            write_dataset(ds, OUT / f"{name}.nc")
            print(f"== {name} done in {time.time() - t0:.0f} s", flush=True)
        except Exception:
            traceback.print_exc()


def steady(values: np.ndarray, strain: np.ndarray) -> tuple[float, float]:
    """Mean after the transient and its block-average standard error."""
    keep = values[strain > TRANSIENT]
    blocks = np.array_split(keep, BLOCKS)
    means = np.array([b.mean() for b in blocks])
    return float(keep.mean()), float(means.std(ddof=1) / np.sqrt(BLOCKS))


def plot() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from data_schema import read_dataset

    FIGURES.mkdir(parents=True, exist_ok=True)
    found = {name: read_dataset(OUT / f"{name}.nc") for name, _ in runs() if (OUT / f"{name}.nc").exists()}
    print("| run | N | phi | mu_p | f_r | St | dt | eta_r | sigma* | contact number | n_fc | largest overlap / a |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = {}
    for name, ds in found.items():
        strain = ds["strain"].values
        eta, eta_err = steady(ds["eta_r"].values, strain)
        z, z_err = steady(ds["contact_number"].values, strain)
        nfc, _ = steady(ds["n_fc"].values, strain)
        f_r = ds.attrs["f_r"]
        sig = eta / f_r if f_r > 0 else np.inf
        sig_err = eta_err / f_r if f_r > 0 else 0.0
        rows[name] = dict(eta=eta, eta_err=eta_err, sigma=sig, sigma_err=sig_err, z=z, ds=ds)
        print(f"| {name} | {ds.attrs['N']} | {ds.attrs['phi']} | {ds.attrs['mu_p']:g} | {f_r:g} | {ds.attrs['stokes_number']:g} | "
              f"{ds.attrs['dt']:.3g} | {eta:.4g} ± {eta_err:.2g} | {sig:.3g} | {z:.2f} ± {z_err:.2f} | {nfc:.2f} | "
              f"{float(ds['max_overlap'].max()):.3g} |")
    # time series of every run
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, r in rows.items():
        if not name.startswith("phi056"):
            continue
        ds = r["ds"]
        axes[0].plot(ds["strain"], ds["eta_r"], lw=0.7, label=name)
        axes[1].plot(ds["strain"], ds["contact_number"], lw=0.7)
    axes[0].set_yscale("log")
    axes[0].set_ylabel(r"$\eta_r$ (mean over each 0.01 strain)")
    axes[1].set_ylabel("contacts per particle")
    axes[1].set_xlabel(r"strain $\gamma$")
    for ax in axes:
        ax.axvline(TRANSIENT, color="k", lw=0.5, ls=":")
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(FIGURES / "validation_timeseries.png", dpi=120)
    # dt / St independence: the eta_r time series of the three variants overlaid, per state point
    groups = [g for g in (("dtst045_default", "dtst045_halfdt", "dtst045_st002"),
                          ("dtst_default", "dtst_halfdt", "dtst_st002")) if g[0] in rows]
    if groups:
        fig, axes = plt.subplots(1, len(groups), figsize=(5.5 * len(groups), 3.6), squeeze=False)
        for ax, group in zip(axes[0], groups):
            for n, style in zip(group, ("-", "--", ":")):
                if n not in rows:
                    continue
                ds = rows[n]["ds"]
                label = (f"St = {ds.attrs['stokes_number']:g}, dt = {ds.attrs['dt']:.2g}: "
                         f"$\\eta_r$ = {rows[n]['eta']:.4g} ± {rows[n]['eta_err']:.2g}")
                ax.plot(ds["strain"], ds["eta_r"], style, lw=1, label=label)
            ds = rows[group[0]]["ds"]
            ax.set_title(f"$\\phi$ = {ds.attrs['phi']:g}, $f_r$ = {ds.attrs['f_r']:g}, $\\mu_p$ = {ds.attrs['mu_p']:g}, N = {ds.attrs['N']}", fontsize=9)
            ax.set_xlabel(r"strain $\gamma$")
            ax.set_ylabel(r"$\eta_r$ (mean over each 0.01 strain)")
            ax.axvline(TRANSIENT, color="k", lw=0.5, ls=":")
            ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(FIGURES / "validation_dt_stokes.png", dpi=120)
    # flow curve at phi = 0.56
    flow = [n for n in rows if n.startswith("phi056") and n.endswith("mu1")]
    if flow:
        fig, ax = plt.subplots(figsize=(5, 3.8))
        finite = [n for n in flow if np.isfinite(rows[n]["sigma"])]
        finite.sort(key=lambda n: rows[n]["sigma"])
        ax.errorbar([rows[n]["sigma"] for n in finite], [rows[n]["eta"] for n in finite],
                    xerr=[rows[n]["sigma_err"] for n in finite], yerr=[rows[n]["eta_err"] for n in finite],
                    fmt="o-", capsize=3, label=r"$\mu_p$ = 1")
        for n, style, label in (("phi056_fr0_mu1", "C0", r"$\mu_p$ = 1, $\sigma^*=\infty$"),
                                ("phi056_fr0_mu0", "C3", r"$\mu_p$ = 0, $\sigma^*=\infty$")):
            if n in rows:
                ax.axhspan(rows[n]["eta"] - rows[n]["eta_err"], rows[n]["eta"] + rows[n]["eta_err"], color=style, alpha=0.3)
                ax.axhline(rows[n]["eta"], color=style, lw=1, label=label)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(3e-3, 3e2)
        ax.set_xlabel(r"$\sigma^* = \sigma_{xy} a^2 / f^r$")
        ax.set_ylabel(r"$\eta_r$")
        ax.set_title(r"$\phi$ = 0.56, N = 200, St = 0.01", fontsize=9)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(FIGURES / "validation_flow_curve.png", dpi=120)
    # activity at fixed repulsion
    active = [n for n in ("phi056_fr100_mu1", "phi056_fr100_sa20", "phi056_fr100_sa100") if n in rows]
    if len(active) > 1:
        fig, ax = plt.subplots(figsize=(5, 3.6))
        sa = [max(rows[n]["ds"].attrs["sigma_a_star"], 1.0) for n in active]
        ax.errorbar(sa, [rows[n]["eta"] for n in active], yerr=[rows[n]["eta_err"] for n in active], fmt="o-", capsize=3)
        for x, n in zip(sa, active):
            ax.annotate(f"$\\sigma^*$ = {rows[n]['sigma']:.3g}", (x, rows[n]["eta"]), fontsize=7,
                        xytext=(4, 4), textcoords="offset points")
        ax.set_xscale("log")
        ax.set_xlabel(r"$\sigma^*_a$ (passive run plotted at 1)")
        ax.set_ylabel(r"$\eta_r$")
        ax.set_title(r"$\phi$ = 0.56, $f_r$ = 100, $\mu_p$ = 1, N = 200", fontsize=9)
        fig.tight_layout()
        fig.savefig(FIGURES / "validation_activity.png", dpi=120)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "plot":
        plot()
    elif len(sys.argv) > 1 and sys.argv[1] == "run":
        run(sys.argv[2:])
    else:
        print(__doc__)
