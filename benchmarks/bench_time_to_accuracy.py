"""CPU time to an eta_r with a 5 % standard error, per numerical setting, against LAMMPS (run on demand).

    python benchmarks/bench_time_to_accuracy.py run [--N 1000] [--strain 2.5] [--scenes inf high low]
                                                    [--settings st0.1 st0.01 st0.03] [--seeds 1 2 3]
                                                    [--out scratch/tta]
    python -m benchmarks.bench_time_to_accuracy lammps [--N 1000] [--strain 0.01] [--out scratch/tta]
                                                       [--settings st0.01] [--also od od2e-3]
    python benchmarks/bench_time_to_accuracy.py report [--out scratch/tta] [--target 0.05] [--reference st0.01]

The scene is the one of the simulator benchmark against LAMMPS (docs/benchmarks/lammps.md): phi = 0.56,
radii a and 1.4 a, mu_p = 1, passive, one packing (seed 1). Three stress levels, set by the repulsion
f_r (sigma* is an outcome of a rate-controlled run; ``report`` prints the sigma* reached):

* ``low``  f_r = 800: the frictionless branch, sigma* ~ 0.04;
* ``high`` f_r = 90: the thickened branch, sigma* ~ 7;
* ``inf``  f_r = 0: sigma* = inf.

``run`` shears each (scene, setting) for ``--strain`` from the packing, checkpointed (a killed run
resumes where it stopped; rerunning skips what is done), and stores the run dataset and the CPU
seconds of the process that advanced it (``time.process_time``; compilation is taken out by a warm-up
run first). A setting is a Stokes number and a k_n (``SETTINGS``): at St = 0.01 with the default rules these are
the package's defaults; a larger St gives a larger step and, through the default stiffness rule,
softer contacts, so its bias is measured against St = 0.01 on the same scene.

``report`` takes the steady part of each run (MSER-5 transient, blocked standard error, as a
sweep does; ``scalingrheo.steady``) and derives

* CPU per strain unit;
* the strain a run needs for a standard error of ``--target`` of eta_r: transient + window
  (stderr / (target eta_r))^2, since the variance of a mean falls as 1/strain;
* the CPU time to that error bar;
* the bias of each setting against St = 0.01 on the same scene, with its combined standard error.

``run --seeds`` shears each (scene, setting) from several packings (``seed`` of the configuration;
files ``{scene}_{setting}_N{N}s{seed}``, seed 1 without the suffix). ``report`` then also averages
eta_r over the packings, with the standard error from their scatter, which needs no blocking: near
phi_J^mu one run's blocked error is too small when its slow jamming excursions are longer than a
block (the column "scatter / blocked error" says by how much), and a bias between two settings is
only measured when it stands out of the scatter between packings.

``lammps`` times LAMMPS (``lmp`` from the Debian package, one core) on the sigma* = inf scene for a
short window at the dt of each setting, and our inertial integrator on the same window, one after the
other in one process: the cost per strain side by side at equal settings; ``--also`` times our
overdamped settings on the same window right after (LAMMPS has no overdamped integrator). LAMMPS cannot run the
finite-sigma* scenes with our repulsion (``yukawa/colloid`` grows into overlap, ours is capped), so
its cost there is taken from the sigma* = inf scene, which has one pair style fewer and so is a
lower bound.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import itertools
import json
import resource
import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr

from scalingrheo.steady import steady_state_of_run
from simulator import SimulationConfig, simulate
from simulator.checkpoint import load_checkpoint
from simulator.config import OVERLAP_TARGET, REFERENCE_STOKES_NUMBER

PHI = 0.56
SCENES = {"low": 800.0, "high": 90.0, "inf": 0.0}
"""f_r of each stress level (sigma* ~ 0.04, ~7, inf at phi = 0.56, N >= 500)."""
K_N_REFERENCE = SimulationConfig(phi=PHI, N=100, f_r=0.0, mu_p=1.0).normal_stiffness
"""The default k_n at St = 0.01 (4.16e7): the free stiffness of the lubrication-limited step."""
def _soft_k_n(stokes_number: float) -> float:
    """k_n of the default rule before 2026-12-17, whose free stiffness fell as 1/St above St = 0.01:
    max(stress rule, 4.16e7 x 0.01 / St) (1.39e7 at St = 0.03, 1.03e7 at 0.1 for these scenes)."""
    stress_rule = SimulationConfig(phi=PHI, N=100, f_r=0.0, mu_p=1.0).force_scale / OVERLAP_TARGET
    return max(stress_rule, K_N_REFERENCE * REFERENCE_STOKES_NUMBER / stokes_number)


SETTINGS = {
    "st0.01": {"stokes_number": 0.01}, "st0.03": {"stokes_number": 0.03, "k_n": _soft_k_n(0.03)},
    "st0.1": {"stokes_number": 0.1, "k_n": _soft_k_n(0.1)},
    "st0.03stiff": {"stokes_number": 0.03, "k_n": K_N_REFERENCE},
    "st0.1stiff": {"stokes_number": 0.1, "k_n": K_N_REFERENCE},
    "od": {"integrator": "overdamped", "stokes_number": 0.0},
    "odnew": {"integrator": "overdamped", "stokes_number": 0.0},
    "odnew1e-4": {"integrator": "overdamped", "stokes_number": 0.0},
    "odnew1e-3": {"integrator": "overdamped", "stokes_number": 0.0},
    "odnew2e-3": {"integrator": "overdamped", "stokes_number": 0.0},
    "odnewtol1e-6": {"integrator": "overdamped", "stokes_number": 0.0},
}
"""The numerical settings (SimulationConfig fields) compared. ``st*``: the inertial integrator at that
Stokes number. ``st0.03`` and ``st0.1`` have the contacts of the default rule as it was (the free
stiffness fell as 1/St: softer contacts at larger St); the ``stiff`` settings keep the St = 0.01
contacts, which is what the default rule now does above St = 0.01, so that inertia and softness can
be told apart. dt follows the default rule (the smallest explicit limit). ``od``: the overdamped
integrator (St = 0, the limit the inertial runs approach), with its default k_n (the same contacts
as St = 0.01) and adaptive substeps; ``odnew`` the same with sliding contacts linearised across
their direction (``sliding_tangent=True``), ``odnew1e-4`` ... ``odnew2e-3`` that with substeps of
at most 1e-4 ... 2e-3 a of relative displacement, and ``odnewtol1e-6`` that with a CG tolerance 100 times
tighter (:data:`INTEGRATOR_OPTIONS`)."""

INTEGRATOR_OPTIONS = {"odnew": {"sliding_tangent": True},
                      "odnew1e-4": {"sliding_tangent": True, "max_displacement": 1e-4},
                      "odnew1e-3": {"sliding_tangent": True, "max_displacement": 1e-3},
                      "odnew2e-3": {"sliding_tangent": True, "max_displacement": 2e-3},
                      "odnewtol1e-6": {"sliding_tangent": True, "tolerance": 1e-6}}
"""Integrator options of a setting (not configuration fields: ``simulate`` builds its integrator with
the defaults, so :func:`run` hands these to it while that setting runs)."""
REFERENCE = "st0.01"
"""The package's default, against which the bias of the other settings is measured."""


def config_for(scene: str, setting: str, N: int, strain: float, seed: int = 1,
               sample_every: float = 0.01) -> SimulationConfig:
    return SimulationConfig(phi=PHI, N=N, f_r=SCENES[scene], mu_p=1.0, seed=seed, strain=strain,
                            sample_every=sample_every, **SETTINGS[setting],
                            checkpoint_every=max(0.1, sample_every))


def _cpu_of_children() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _warm_up(settings) -> None:
    """Compile (or load from the cache) the kernels of these settings, so that no timed run pays for it."""
    for integrator in sorted({SETTINGS[s].get("integrator", "inertial") for s in settings}):
        for f_r in (0.0, 90.0):
            simulate(SimulationConfig(phi=0.5, N=40, f_r=f_r, mu_p=1.0, strain=0.01, sample_every=0.01,
                                      integrator=integrator, stokes_number=0.0 if integrator == "overdamped" else 0.01),
                     progress=False)


@contextlib.contextmanager
def _integrator_options(options: dict):
    """While active, ``simulate`` builds its integrator with these options (e.g. max_displacement)."""
    import simulator.run as run_module

    plain = run_module.integrator_for
    if options:
        run_module.integrator_for = functools.partial(plain, **options)
    try:
        yield
    finally:
        run_module.integrator_for = plain


def run(args) -> None:
    args.out.mkdir(parents=True, exist_ok=True)
    _warm_up(args.settings)
    for scene, seed, setting in itertools.product(args.scenes, args.seeds, args.settings):
        name = run_name(scene, setting, args.N, seed)
        done, ckpt, log = args.out / f"{name}.nc", args.out / f"{name}.ckpt.npz", args.out / f"{name}.cpu.jsonl"
        if done.exists():
            print(f"{name}: done already", flush=True)
            continue
        config = config_for(scene, setting, args.N, args.strain, seed=seed)
        start_strain = 0.0
        if ckpt.exists():
            _, series = load_checkpoint(ckpt, config)
            start_strain = len(series["strain"]) * config.sample_every
        print(f"{name}: dt = {config.time_step:.3g}, k_n = {config.normal_stiffness:.3g}, "
              f"from strain {start_strain:g} to {args.strain:g}", flush=True)
        cpu0, wall0 = time.process_time(), time.perf_counter()
        with _integrator_options(INTEGRATOR_OPTIONS.get(setting, {})):
            ds = simulate(config, checkpoint_path=ckpt, progress=not args.no_progress)
        record = {"strain_from": start_strain, "strain_to": args.strain, "cpu": time.process_time() - cpu0,
                  "wall": time.perf_counter() - wall0}
        with log.open("a") as fh:
            fh.write(json.dumps(record) + "\n")
        ds.to_netcdf(done)
        ckpt.unlink(missing_ok=True)
        print(f"{name}: {record['cpu'] / (args.strain - start_strain):.1f} CPU s per strain", flush=True)


def run_name(scene: str, setting: str, N: int, seed: int = 1) -> str:
    """File stem of a run: ``{scene}_{setting}_N{N}``, with ``s{seed}`` after it for a packing other than seed 1."""
    return f"{scene}_{setting}_N{N}" + ("" if seed == 1 else f"s{seed}")


def _parse_name(name: str) -> tuple[str, str, int, int]:
    scene, setting, label = name.split("_")
    n_label, _, seed = label[1:].partition("s")
    return scene, setting, int(n_label), int(seed) if seed else 1


def _cpu_per_strain(log: Path) -> float:
    """CPU seconds per strain of the invocations that completed (a killed one left no record)."""
    records = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    return sum(r["cpu"] for r in records) / sum(r["strain_to"] - r["strain_from"] for r in records)


def _bias(row: dict, ref: dict) -> tuple[float, float]:
    """eta_r of ``row`` over that of ``ref``, minus 1, and its standard error from both errors."""
    return (row["eta_r"] / ref["eta_r"] - 1.0,
            float(np.hypot(row["eta_r_err"], ref["eta_r_err"] * row["eta_r"] / ref["eta_r"]) / ref["eta_r"]))


def summarise(out: Path, target: float, reference_setting: str = REFERENCE) -> list[dict]:
    rows = []
    for path in sorted(out.glob("*_N*.nc")):
        name = path.name[:-len(".nc")]
        scene, setting, N, seed = _parse_name(name)
        ds = xr.load_dataset(path)
        steady = steady_state_of_run(ds, ("eta_r", "n_fc", "sigma_star", "sigma_xy", "pressure"), warn=False)
        eta = steady["eta_r"]
        window = float(ds.strain.values[-1]) - eta.discard_strain
        strain_needed = eta.discard_strain + window * (eta.stderr / (target * eta.mean)) ** 2
        cpu = _cpu_per_strain(out / f"{name}.cpu.jsonl")
        rows.append({"scene": scene, "setting": setting, "N": N, "seed": seed, "St": SETTINGS[setting]["stokes_number"],
                     "dt": float(ds.attrs["dt"]) if ds.attrs.get("integrator") == "inertial" else np.nan, "k_n": float(ds.attrs.get("k_n", np.nan)),
                     "strain": float(ds.strain.values[-1]), "discard": eta.discard_strain, "eta_r": eta.mean,
                     "eta_r_err": eta.stderr, "n_blocks": eta.n_blocks, "n_fc": steady["n_fc"].mean,
                     "n_fc_err": steady["n_fc"].stderr, "sigma_star": steady["sigma_star"].mean,
                     "stress_ratio": steady["sigma_xy"].mean / steady["pressure"].mean,
                     "cpu_per_strain": cpu, "strain_needed": strain_needed, "cpu_needed": cpu * strain_needed,
                     "max_overlap": float(np.nanmax(ds["max_overlap"].values)) if "max_overlap" in ds else np.nan})
    reference = {(r["scene"], r["N"], r["seed"]): r for r in rows if r["setting"] == reference_setting}
    for r in rows:
        ref = reference.get((r["scene"], r["N"], r["seed"]))
        if ref is None:
            r["bias"] = r["bias_err"] = np.nan
            continue
        r["bias"], r["bias_err"] = _bias(r, ref)
    return rows


def report(args) -> None:
    rows = summarise(args.out, args.target, args.reference)
    lammps = [json.loads(line) for line in (args.out / "lammps.jsonl").read_text().splitlines()] \
        if (args.out / "lammps.jsonl").exists() else []
    print(f"| scene | setting | N | dt | k_n | strain | sigma* | eta_r | n_fc | max overlap | bias vs {args.reference} | "
          f"CPU s / strain | strain to {args.target:.0%} | CPU s to {args.target:.0%} |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in sorted(rows, key=lambda r: (r["scene"], r["N"], r["St"], r["setting"], r["seed"])):
        label = r["setting"] if r["seed"] == 1 else f"{r['setting']} (seed {r['seed']})"
        bias = "reference" if r["setting"] == args.reference else (
            "n/a" if np.isnan(r["bias"]) else f"{r['bias']:+.1%} ± {r['bias_err']:.1%}")
        print(f"| {r['scene']} | {label} | {r['N']} | {r['dt']:.3g} | {r['k_n']:.3g} | {r['strain']:g} "
              f"(transient {r['discard']:.2f}) | {r['sigma_star']:.3g} | {r['eta_r']:.4g} ± {r['eta_r_err']:.2g} "
              f"({r['n_blocks']} blocks) | {r['n_fc']:.3g} ± {r['n_fc_err']:.2g} | {r['max_overlap']:.3g} | {bias} | "
              f"{r['cpu_per_strain']:.1f} | {r['strain_needed']:.3g} | {r['cpu_needed']:.3g} |")
    for entry in lammps:
        if "window_of" in entry:
            print(f"  ours {entry['setting']} on that window: {entry['ours_cpu_per_strain']:.1f} CPU s per strain; "
                  f"LAMMPS / ours {entry['lammps_cpu_per_strain'] / entry['ours_cpu_per_strain']:.2f}")
            continue
        print(f"\nLAMMPS, N = {entry['N']}, St = {entry['St']:g}, dt = {entry['dt']:.3g}, {entry['strain']:g} strain: "
              f"{entry['lammps_cpu_per_strain']:.1f} CPU s per strain; ours (inertial, same window) "
              f"{entry['ours_cpu_per_strain']:.1f}: ratio {entry['lammps_cpu_per_strain'] / entry['ours_cpu_per_strain']:.2f}")
    best_ratios(rows, lammps, args.target)
    across_seeds(rows, args.reference)


def _over_packings(runs: list[dict], key: str) -> dict:
    """``{key: mean, key_err: standard error from the scatter}`` of one quantity over runs from independent packings."""
    values = np.array([r[key] for r in runs])
    return {key: float(values.mean()), f"{key}_err": float(values.std(ddof=1) / np.sqrt(len(values)))}


def across_seeds(rows: list[dict], reference_setting: str = REFERENCE) -> list[dict]:
    """Per (scene, setting, N) run from two packings or more: the mean eta_r over the packings, with the
    standard error from their scatter (independent runs: no blocking needed), and that against the
    mean of the runs' own blocked errors (a ratio above 1 says the blocked errors are too small);
    the mean n_fc and stress ratio sigma_xy / P (the macroscopic friction coefficient: whether a
    setting mobilises friction differently or only sits nearer jamming); the bias against the
    reference setting from these means. Printed and returned."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["scene"], r["setting"], r["N"]), []).append(r)
    out = []
    for (scene, setting, N), runs in sorted(groups.items()):
        if len(runs) < 2:
            continue
        blocked = float(np.sqrt(np.mean([r["eta_r_err"] ** 2 for r in runs])) / np.sqrt(len(runs)))
        out.append({"scene": scene, "setting": setting, "N": N, "seeds": sorted(r["seed"] for r in runs),
                    **_over_packings(runs, "eta_r"), "blocked_err": blocked,
                    **_over_packings(runs, "n_fc"), **_over_packings(runs, "stress_ratio"),
                    "per_seed": {r["seed"]: round(r["eta_r"], 1) for r in runs}})
    if not out:
        return out
    reference = {(g["scene"], g["N"]): g for g in out if g["setting"] == reference_setting}
    print(f"\nAcross packings (mean of the runs of each seed, standard error from their scatter; "
          f"bias against {reference_setting}):")
    print("| scene | setting | N | seeds | eta_r per seed | mean eta_r | scatter / blocked error | n_fc | "
          "sigma_xy / P | bias |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for g in out:
        ref = reference.get((g["scene"], g["N"]))
        if ref is None or ref is g:
            g["bias"] = g["bias_err"] = np.nan
            bias = "reference" if ref is g else "n/a"
        else:
            g["bias"], g["bias_err"] = _bias(g, ref)
            bias = f"{g['bias']:+.1%} ± {g['bias_err']:.1%}"
        per_seed = ", ".join(f"{v:g}" for _, v in sorted(g["per_seed"].items()))
        print(f"| {g['scene']} | {g['setting']} | {g['N']} | {', '.join(map(str, g['seeds']))} | {per_seed} | "
              f"{g['eta_r']:.4g} ± {g['eta_r_err']:.2g} | {g['eta_r_err'] / g['blocked_err']:.2f} | "
              f"{g['n_fc']:.3f} ± {g['n_fc_err']:.2g} | {g['stress_ratio']:.3f} ± {g['stress_ratio_err']:.1g} | {bias} |")
    return out


def best_ratios(rows: list[dict], lammps: list[dict], target: float) -> None:
    """Per scene: the cheapest setting whose bias is below the target error bar, against LAMMPS at St = 0.01
    (the runs from the packing of seed 1).

    LAMMPS's CPU per strain is our St = 0.01 run's (long, steady) times the LAMMPS / ours ratio of
    the side-by-side window at St = 0.01: the window is short and shares the machine with other runs,
    so its ratio is the measurement, not its absolute seconds.
    """
    rows = [r for r in rows if r["seed"] == 1]
    ratio = {e["N"]: e["lammps_cpu_per_strain"] / e["ours_cpu_per_strain"] for e in lammps
             if e.get("setting", REFERENCE) == REFERENCE and "window_of" not in e}
    print(f"\nPer scene, the cheapest setting whose |bias| + its standard error stays below {target:.0%}, and the "
          f"cheapest of any bias (LAMMPS at St 0.01: our St 0.01 CPU per strain x the side-by-side ratio, for the "
          f"strain the St 0.01 run needs):")
    for scene in SCENES:
        for N in sorted({r["N"] for r in rows if r["scene"] == scene}):
            mine = [r for r in rows if r["scene"] == scene and r["N"] == N]
            ref = next((r for r in mine if r["setting"] == REFERENCE), None)
            if ref is None:
                continue
            ok = [r for r in mine if r is ref or (np.isfinite(r["bias"]) and abs(r["bias"]) + r["bias_err"] < target)]
            best = min(ok, key=lambda r: r["cpu_needed"])
            cheapest = min(mine, key=lambda r: r["cpu_needed"])
            line = f"  {scene}, N = {N}: {best['setting']} ({best['cpu_needed']:.3g} CPU s to {target:.0%})"
            if cheapest is not best:
                line += f"; cheapest {cheapest['setting']} ({cheapest['cpu_needed']:.3g} s, bias {cheapest['bias']:+.0%})"
            if N in ratio:
                lammps_cpu = ratio[N] * ref["cpu_per_strain"] * ref["strain_needed"]
                line += f"; LAMMPS {lammps_cpu:.3g} CPU s, ratio {lammps_cpu / best['cpu_needed']:.1f}"
            print(line)


def run_lammps_side_by_side(args) -> None:
    """LAMMPS and ours on the sigma* = inf scene, short window, at the dt of each setting."""
    from benchmarks.lammps.bench_lammps import run_lammps
    from simulator import make_packing

    args.out.mkdir(parents=True, exist_ok=True)
    _warm_up(args.settings)
    for setting in args.settings:
        if SETTINGS[setting].get("integrator", "inertial") != "inertial":
            raise SystemExit(f"lammps: {setting} is not an inertial setting; LAMMPS integrates inertial dynamics")
        config = config_for("inf", setting, args.N, args.strain, sample_every=args.strain / 5)
        packing = make_packing(config.N, config.phi, seed=config.seed, radius_ratio=config.radius_ratio)
        steps = config.steps_per_sample * config.n_samples
        workdir = args.out / f"lammps_{setting}_N{args.N}"
        workdir.mkdir(parents=True, exist_ok=True)
        cpu0 = _cpu_of_children()
        lmp = run_lammps(workdir, config, packing, steps, config.steps_per_sample)
        lammps_cpu = _cpu_of_children() - cpu0
        cpu0 = time.process_time()
        simulate(config, progress=False)
        ours_cpu = time.process_time() - cpu0
        entry = {"N": args.N, "St": SETTINGS[setting]["stokes_number"], "setting": setting, "dt": config.time_step, "k_n": config.normal_stiffness,
                 "strain": args.strain, "steps": steps, "lammps_cpu": lammps_cpu, "lammps_loop": lmp["loop_time"],
                 "lammps_cpu_per_strain": lammps_cpu / args.strain, "ours_cpu": ours_cpu,
                 "ours_cpu_per_strain": ours_cpu / args.strain, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
        with (args.out / "lammps.jsonl").open("a") as fh:
            fh.write(json.dumps(entry) + "\n")
        print(f"St {entry['St']:g}: LAMMPS {entry['lammps_cpu_per_strain']:.1f}, ours {entry['ours_cpu_per_strain']:.1f} "
              f"CPU s per strain (ratio {lammps_cpu / ours_cpu:.2f})", flush=True)
        # our other integrators on the same window, right after (LAMMPS has no overdamped integrator)
        for other in args.also:
            other_config = config_for("inf", other, args.N, args.strain, sample_every=args.strain / 5)
            cpu0 = time.process_time()
            with _integrator_options(INTEGRATOR_OPTIONS.get(other, {})):
                simulate(other_config, progress=False)
            other_cpu = time.process_time() - cpu0
            extra = {"N": args.N, "setting": other, "window_of": setting, "strain": args.strain,
                     "ours_cpu_per_strain": other_cpu / args.strain, "lammps_cpu_per_strain": entry["lammps_cpu_per_strain"],
                     "date": entry["date"]}
            with (args.out / "lammps.jsonl").open("a") as fh:
                fh.write(json.dumps(extra) + "\n")
            print(f"  {other} on the same window: {extra['ours_cpu_per_strain']:.1f} CPU s per strain "
                  f"(LAMMPS St {entry['St']:g} / {other} = {lammps_cpu / other_cpu:.2f})", flush=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("run", "lammps", "report"):
        p = sub.add_parser(name)
        p.add_argument("--out", type=Path, default=Path("scratch/tta"))
        p.add_argument("--N", type=int, default=1000)
        p.add_argument("--settings", nargs="+", default=["st0.1", "st0.01", "st0.03"], choices=list(SETTINGS))
        p.add_argument("--target", type=float, default=0.05, help="relative standard error aimed at")
    sub.choices["run"].add_argument("--strain", type=float, default=2.5)
    sub.choices["run"].add_argument("--scenes", nargs="+", default=["inf", "high", "low"], choices=list(SCENES))
    sub.choices["run"].add_argument("--no-progress", action="store_true")
    sub.choices["run"].add_argument("--seeds", nargs="+", type=int, default=[1],
                                    help="packing seeds: independent runs of each (scene, setting); default 1")
    sub.choices["lammps"].add_argument("--strain", type=float, default=0.01)
    sub.choices["lammps"].add_argument("--also", nargs="*", default=[], choices=[k for k, v in SETTINGS.items()
                                                                              if v.get("integrator") == "overdamped"],
                                       help="overdamped settings timed on the same window after ours")
    sub.choices["report"].add_argument("--reference", default=REFERENCE, choices=list(SETTINGS),
                                       help=f"the setting the biases are measured against (default {REFERENCE})")
    args = parser.parse_args(argv)
    {"run": run, "lammps": run_lammps_side_by_side, "report": report}[args.command](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
