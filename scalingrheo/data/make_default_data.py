"""Make the flow-curve sets shipped with scalingrheo from sweeps of the bundled simulator.

Two sets, made in three stages (the sweep files are in ``scalingrheo/data/sweeps/``; every command
runs from the repository root):

1. passive flow curves, sigma_a* = 0, seven repulsion strengths f_r per phi (sigma* ~ 0.005 to inf)::

       scalingrheo sweep scalingrheo/data/sweeps/default_flow_curves.toml -o scratch/default_sweep/flow --workers 2

2. activity scans at sigma* = 7.29 (the paper's Fig. 1b). sigma* is an output of a rate-controlled
   run, so the f_r that puts each phi at 7.29 is read off stage 1 (f_r = eta_r(7.29)/7.29, with
   ln eta_r interpolated in 1/sigma* between the two runs that bracket it), and written as a sweep
   file with one f_r per phi (``zip = ["phi", "f_r"]``)::

       python -m scalingrheo.data.make_default_data plan-activity scratch/default_sweep/flow --phi 0.50 0.54 0.56
       scalingrheo sweep scalingrheo/data/sweeps/default_activity.toml -o scratch/default_sweep/activity --workers 2

   Stages 1 and 2 make the activity set ``flow_curves_activity.nc`` (every run's steady state:
   MSER-5 transient, blocking errors; with provenance: sweep files, commands, N, strains, wall time)::

       python -m scalingrheo.data.make_default_data build scratch/default_sweep/flow scratch/default_sweep/activity

3. orthogonal-superposition (OSP) scans at N = 500, the perturbation that dethickens in our own
   simulations (activity thickens them)::

       scalingrheo sweep scalingrheo/data/sweeps/default_osp.toml -o scratch/default_sweep/osp --workers 2

   The default set ``flow_curves_default.nc`` is passive points with the OSP scans, whose
   perturbation is Gamma_dot = gamma_osp omega_osp / shear_rate. It was first made with the passive
   points of the activity set (now those of the N = 1000 curves below)::

       python -m scalingrheo.data.make_default_data build-osp scratch/default_sweep/osp

   A sweep run over several sittings whose earlier directories were not kept grows the set from
   the set itself (its OSP points that the new directories did not run again are kept, and the
   provenance says which)::

       python -m scalingrheo.data.make_default_data build-osp NEW_SWEEP_DIR --previous scalingrheo/data/flow_curves_default.nc

The passive flow curves at N = 1000 (``sweeps/passive_N1000.toml``, stage 1 at the paper's N, and
``sweeps/passive_N1000_packings.toml``, two more packings at the frictional end) ran over several
sittings; their runs are kept as files (``docs/benchmarks/data/passive_N1000*/``, with the wall
times of the sweeps' status files). They make the shipped passive set
``flow_curves_passive_N1000.nc``, and the scans of the default set join it without being run again
(``build-osp`` without sweep directories; the default set's passive points are these since
2026-12-25)::

       scalingrheo sweep scalingrheo/data/sweeps/passive_N1000.toml -o scratch/passive_N1000 --workers 2
       scalingrheo sweep scalingrheo/data/sweeps/passive_N1000_packings.toml -o scratch/passive_N1000_packings --workers 2
       python -m scalingrheo.data.make_default_data build-passive docs/benchmarks/data/passive_N1000/*.nc docs/benchmarks/data/passive_N1000_packings/*.nc --sweep-file scalingrheo/data/sweeps/passive_N1000.toml scalingrheo/data/sweeps/passive_N1000_packings.toml --wall-times docs/benchmarks/data/passive_N1000/wall_times.json docs/benchmarks/data/passive_N1000_packings/wall_times.json -o scalingrheo/data/flow_curves_passive_N1000.nc
       python -m scalingrheo.data.make_default_data build-osp --previous scalingrheo/data/flow_curves_default.nc --passive scalingrheo/data/flow_curves_passive_N1000.nc

Deterministic: the simulator reproduces every run from its seed, so the commands remake the files
(apart from their ``created`` attribute) on any machine with the same code.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from collections import defaultdict
from pathlib import Path

import numpy as np
import xarray as xr

from data_schema import FLOW_CURVES, RUN, read_dataset, write_dataset
from scalingrheo.importers.collect import collect_run, collect_runs, find_runs

__all__ = ["ACTIVE_SIGMA_STAR", "SIGMA_A_STAR", "build_activity_flow_curves", "build_osp_flow_curves",
           "build_passive_flow_curves",
           "f_r_for_sigma_star", "osp_note", "plan_activity"]

HERE = Path(__file__).parent
SWEEPS = HERE / "sweeps"
FILENAME = "flow_curves_default.nc"
ACTIVITY_FILENAME = "flow_curves_activity.nc"
#: Stress of the activity scans (the paper's Fig. 1b).
ACTIVE_SIGMA_STAR = 7.29
#: Active stresses of the scans (0: the passive point at the scan's f_r).
SIGMA_A_STAR = (0.0, 20.0, 50.0, 100.0, 200.0)
ACTIVITY = SWEEPS / "default_activity.toml"
COMMANDS = (
    "scalingrheo sweep scalingrheo/data/sweeps/default_flow_curves.toml -o scratch/default_sweep/flow --workers 2",
    "python -m scalingrheo.data.make_default_data plan-activity scratch/default_sweep/flow --phi 0.50 0.54 0.56",
    "scalingrheo sweep scalingrheo/data/sweeps/default_activity.toml -o scratch/default_sweep/activity --workers 2",
    "python -m scalingrheo.data.make_default_data build scratch/default_sweep/flow scratch/default_sweep/activity",
)
#: The commands of stage 3, after those of stages 1 and 2.
OSP_COMMANDS = (
    "scalingrheo sweep scalingrheo/data/sweeps/default_osp.toml -o scratch/default_sweep/osp --workers 2",
    "python -m scalingrheo.data.make_default_data build-osp scratch/default_sweep/osp",
)
#: The commands of the N = 1000 passive flow curves (stage 1 at the paper's N): the sweep, the set made
#: from the runs kept in the repository, and the default set with that set's passive points.
PASSIVE_N1000_COMMANDS = (
    "scalingrheo sweep scalingrheo/data/sweeps/passive_N1000.toml -o scratch/passive_N1000 --workers 2",
    "scalingrheo sweep scalingrheo/data/sweeps/passive_N1000_packings.toml -o scratch/passive_N1000_packings --workers 2",
    "python -m scalingrheo.data.make_default_data build-passive docs/benchmarks/data/passive_N1000/*.nc "
    "docs/benchmarks/data/passive_N1000_packings/*.nc "
    "--sweep-file scalingrheo/data/sweeps/passive_N1000.toml scalingrheo/data/sweeps/passive_N1000_packings.toml "
    "--wall-times docs/benchmarks/data/passive_N1000/wall_times.json docs/benchmarks/data/passive_N1000_packings/wall_times.json "
    "-o scalingrheo/data/flow_curves_passive_N1000.nc",
    "python -m scalingrheo.data.make_default_data build-osp --previous scalingrheo/data/flow_curves_default.nc "
    "--passive scalingrheo/data/flow_curves_passive_N1000.nc",
)


def osp_note(provenance: dict) -> str:
    """Why the default set's perturbation is orthogonal superposition, and at which N each stage ran.

    Stored in the set as ``perturbation_note`` (the report prints it).

    Parameters
    ----------
    provenance : dict
        The set's provenance, as :func:`build_osp_flow_curves` writes it (its ``N_by_stage``:
        the particle numbers of the passive flow curves and of the OSP scans).

    Returns
    -------
    str
    """
    n = {stage: ", ".join(map(str, values)) for stage, values in provenance["N_by_stage"].items()}
    if provenance.get("twins_kept"):
        twins = ("both runs are kept (the OSP run is the Gamma_dot = 0 point of its scan; the provenance "
                 "attribute lists both)")
    else:
        twins = f"the N = {n['osp scans']} run is kept (the provenance attribute lists both)"
    return ("the perturbation of these data is orthogonal superposition (OSP), Gamma_dot = gamma_osp omega_osp / "
            "shear_rate, not activity: in our simulations of the model activity thickens (eta_r and n_fc rise with "
            "sigma_a* under every variant we tried; docs/validation.md section 4.5 and the activity set "
            f"flow_curves_activity.nc), while OSP dethickens (section 6), so g is fitted to OSP scans. The OSP scans "
            f"are at N = {n['osp scans']}, the passive flow curves at N = {n['passive flow curves']}; where both N ran "
            f"the same state point {twins}")


def f_r_for_sigma_star(sigma_star, eta_r, target: float, force_unit: float = 1.0) -> float:
    """The repulsion f_r at which a passive flow curve sits at ``target`` sigma*.

    At sigma* the rate-controlled run has f_r = eta_r(sigma*) eta_f shear_rate a^2 / sigma*, so
    only eta_r at the target is needed. It is interpolated linearly in ln eta_r against 1/sigma*
    between the two neighbouring runs (in sigma*) that bracket the target, so that sigma* = inf
    (1/sigma* = 0, the f_r = 0 run) can be one end: the onset f = exp(-sigma0/sigma*) is smooth in
    1/sigma*. The first bracket from the low-stress end is used.

    Parameters
    ----------
    sigma_star, eta_r : array_like
        Steady sigma* (inf allowed) and eta_r of the runs of one flow curve.
    target : float
        sigma* wanted.
    force_unit : float
        eta_f shear_rate a^2 of the runs (1 in the simulator's default units).

    Raises
    ------
    ValueError
        If no neighbouring pair brackets the target (the message gives the sigma* range).
    """
    s = np.asarray(sigma_star, float)
    eta = np.asarray(eta_r, float)
    keep = (s > 0) & ~np.isnan(s) & np.isfinite(eta) & (eta > 0)
    s, eta = s[keep], eta[keep]
    order = np.argsort(s)
    u, ln_eta = 1.0 / s[order], np.log(eta[order])
    u_target = 1.0 / target
    for k in range(u.size - 1):
        if u[k + 1] <= u_target <= u[k]:
            t = (u_target - u[k]) / (u[k + 1] - u[k]) if u[k + 1] != u[k] else 0.0
            eta_target = math.exp(ln_eta[k] + t * (ln_eta[k + 1] - ln_eta[k]))
            return float(eta_target * force_unit / target)
    raise ValueError(f"sigma* = {target} is not bracketed by the runs (sigma* from {s.min():.3g} to {s.max():.3g}); "
                     "add f_r values (or the f_r = 0 run) to the flow-curve sweep")


def _passive_curves(stage1_dir) -> dict[float, list[tuple[float, float, float, float]]]:
    """(f_r, sigma*, eta_r, eta_f shear_rate a^2) of every valid passive run of a sweep directory, by phi."""
    curves: dict[float, list[tuple[float, float, float, float]]] = defaultdict(list)
    for path, source in find_runs(stage1_dir):
        run = read_dataset(path, kind=RUN.name)
        if float(run.attrs["f_a"]) != 0.0:
            continue
        point = collect_run(run, source)
        if point.valid:
            unit = float(run.attrs["eta_f"]) * float(run.attrs["shear_rate"]) * float(run.attrs["a"]) ** 2
            curves[round(point.phi, 6)].append((float(run.attrs["f_r"]), point.steady["sigma_star"].mean,
                                                point.steady["eta_r"].mean, unit))
    return dict(sorted(curves.items()))


def plan_activity(stage1_dir, output=ACTIVITY, target: float = ACTIVE_SIGMA_STAR,
                  sigma_a_star=SIGMA_A_STAR, base=None, only_phi=None) -> str:
    """Write the stage-2 sweep file: at each phi of stage 1, the f_r for sigma* = ``target``.

    N, strain, replicas and ``[config]`` are those of the stage-1 sweep file ``base`` (default:
    the one in the sweep directory, ``stage1_dir/sweep.toml``). ``only_phi``: scan only these volume
    fractions (default: every phi of stage 1). Returns the TOML text (also written to ``output``,
    atomically).
    """
    import tomllib

    from data_schema import atomic_write_bytes

    base = tomllib.loads(Path(base or Path(stage1_dir) / "sweep.toml").read_text())
    phis, f_rs, lines = [], [], []
    curves = _passive_curves(stage1_dir)
    if only_phi is not None:
        missing = [p for p in only_phi if round(p, 6) not in curves]
        if missing:
            raise ValueError(f"no passive runs at phi = {missing} in {stage1_dir} (it has {sorted(curves)})")
        curves = {p: curves[p] for p in sorted(round(p, 6) for p in only_phi)}
    for phi, runs in curves.items():
        f_r, s, eta, unit = zip(*runs)
        value = float(f"{f_r_for_sigma_star(s, eta, target, unit[0]):.3g}")
        phis.append(phi)
        f_rs.append(value)
        lines.append(f"#   phi = {phi}: f_r = {value} from " + ", ".join(
            f"(f_r {a:g}: sigma* {b:.3g}, eta_r {e:.3g})" for a, b, e, _ in sorted(runs, reverse=True)))
    grid = base["grid"]
    config = "\n".join(f"{k} = {json.dumps(v)}" for k, v in base["config"].items())
    text = "\n".join([
        f"# Stage 2 of the shipped default dataset: activity scans at sigma* = {target} (the paper's Fig. 1b).",
        "# Written by `python -m scalingrheo.data.make_default_data plan-activity <stage-1 sweep dir>`: the f_r of",
        f"# each phi puts its passive run at sigma* = {target}: f_r = eta_r({target}) / {target}, ln eta_r",
        "# interpolated in 1/sigma* between the stage-1 runs that bracket it:",
        *lines,
        'name = "default_activity"',
        "",
        "[grid]",
        f"phi = {json.dumps(phis)}",
        f"f_r = {json.dumps(f_rs)}",
        'zip = ["phi", "f_r"]',
        f"sigma_a_star = {json.dumps([float(v) for v in sigma_a_star])}",
        f"N = {grid['N']}",
        f"strain = {grid['strain']}",
        "",
        "[replicas]",
        f"count = {base['replicas']['count']}",
        f"base_seed = {base['replicas']['base_seed']}",
        "",
        "[config]",
        config,
        "",
    ])
    atomic_write_bytes(Path(output), text.encode())
    return text


def _sweep_costs(dirs) -> dict:
    """Wall time per point from the sweeps' status files (seconds; as run, on whatever machine)."""
    times = []
    for d in dirs:
        for status in sorted(Path(d).glob("points/*/status.json")):
            entry = json.loads(status.read_text())
            if entry.get("state") == "done" and entry.get("elapsed_s"):
                times.append(float(entry["elapsed_s"]))
    if not times:
        return {}
    return {"points": len(times), "wall_s_total": round(sum(times), 1), "wall_s_median": round(float(np.median(times)), 1)}


def build_activity_flow_curves(sweep_dirs) -> xr.Dataset:
    """The activity flow-curve set from the stage-1 and stage-2 sweep directories (module docstring).

    Every run becomes one point (replicas are not merged); jammed or broken runs stay in with
    ``valid = False``. The ``provenance`` attribute records the sweep files, the commands, N and
    strains, the steady-state settings and the wall time of the sweeps.
    """
    flow, provenance = _collect_sweeps(sweep_dirs, COMMANDS)
    return _simulated_set(flow, provenance, "inertial DEM")


def _simulated_set(flow: xr.Dataset, provenance: dict, what: str) -> xr.Dataset:
    """The collected runs as a FLOW_CURVES set, its origin (``what``, N, strains) and provenance attached."""
    attrs = {k: v for k, v in flow.attrs.items() if k not in ("schema", "schema_version")}
    attrs["origin"] = (f"scalingrheo simulator ({what}, N = {', '.join(map(str, provenance['N']))}, "
                       f"{', '.join(f'{s:g}' for s in provenance['strain'])} strain units per point)")
    attrs["provenance"] = json.dumps(provenance)
    data = {name: flow[name].values for name in flow.data_vars}
    return FLOW_CURVES.build(data, attrs)


def build_passive_flow_curves(runs, commands=PASSIVE_N1000_COMMANDS, sweep_file=None, wall_times=None) -> xr.Dataset:
    """A passive flow-curve set (sigma_a* = 0, no orthogonal superposition) from runs or sweep directories.

    The set that ``build-osp --passive`` joins to the OSP scans, when the passive flow curves ran
    apart from stages 1 and 2 (the N = 1000 curves, whose runs are kept in the repository as run
    files: their sweep directories did not outlive the sittings).

    Parameters
    ----------
    runs : sequence of path-like
        Run files and/or sweep directories.
    commands : sequence of str
        The commands that made the set, for its provenance.
    sweep_file : path-like or sequence of path-like, optional
        The sweep file(s) the runs came from (kept run files have none beside them), for the provenance.
    wall_times : path-like or sequence of path-like, optional
        JSON ``{run file name: {"elapsed_s": seconds, "resumed": bool}}`` (the sweeps' status files,
        copied when the runs were kept), for the provenance's cost; several files are joined.

    Replicas of a state point (more packings run later, with other seeds) stay separate points,
    with distinct replica indices, as in every simulated set of the package.

    Raises
    ------
    ValueError
        If a run has activity or orthogonal superposition.
    """
    flow, provenance = _collect_sweeps(runs, commands)
    for name in ("sigma_a_star", "perturbation"):
        value = np.asarray(flow[name].values, float) if name in flow else np.zeros(0)
        if np.any(value != 0):
            k = int(np.flatnonzero(value != 0)[0])
            raise ValueError(f"{flow['source'].values[k]}: not a passive run ({name} = {value[k]:g})")
    if sweep_file is not None:
        provenance["sweep_files"] = {Path(f).stem: Path(f).read_text() for f in _paths(sweep_file)}
    if wall_times is not None:
        times = {}
        for f in _paths(wall_times):
            times.update(json.loads(Path(f).read_text()))
        names = {Path(str(x)).name for x in np.asarray(flow["source"].values, str)}
        seconds = [float(v["elapsed_s"]) for k, v in times.items() if k in names]
        if seconds:
            provenance["cost"] = {"points": len(seconds), "wall_s_total": round(sum(seconds), 1),
                                  "wall_s_median": round(float(np.median(seconds)), 1),
                                  "resumed": sorted(k for k, v in times.items() if k in names and v.get("resumed"))}
    return _simulated_set(flow, provenance, f"passive flow curves, {', '.join(provenance['integrator'])} DEM")


def _paths(one_or_more) -> list:
    """A path, or a sequence of them, as a list."""
    return [one_or_more] if isinstance(one_or_more, (str, Path)) else list(one_or_more)


def _collect_sweeps(sweep_dirs, commands) -> tuple[xr.Dataset, dict]:
    """Every run of the sweep directories as one point, and the provenance of the runs."""
    sweep_dirs = [Path(d) for d in sweep_dirs]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # short-run warnings are kept in the provenance by collect
        flow = collect_runs(sweep_dirs)
    runs, strains = [], set()
    for path, _ in find_runs(sweep_dirs):
        run = read_dataset(path, kind=RUN.name)
        runs.append(run.attrs)
        strains.add(round(float(run["strain"].values[-1]), 6))
    collected = json.loads(flow.attrs["provenance"])
    collected["inputs"] = [str(d) for d in sweep_dirs]  # relative, as given: no machine paths
    provenance = {
        "simulated": True,
        "commands": list(commands),
        "sweep_files": {d.name: (d / "sweep.toml").read_text() for d in sweep_dirs if (d / "sweep.toml").exists()},
        "N": sorted({int(a["N"]) for a in runs}),
        "strain": sorted(strains),
        "integrator": sorted({str(a["integrator"]) for a in runs}),
        "stokes_number": sorted({float(a["stokes_number"]) for a in runs}),
        "k_n": sorted({float(a["k_n"]) for a in runs}),
        "mu_p": sorted({float(a["mu_p"]) for a in runs}),
        "code_version": sorted({str(a.get("code_version", "")) for a in runs}),
        "cost": _sweep_costs(sweep_dirs),
        "collect": collected,
    }
    return flow, provenance


def _previous_scans(previous) -> tuple[Path, xr.Dataset, dict, np.ndarray]:
    """An earlier default set, its provenance, and the indices of its OSP-sweep points.

    Those are the points whose source lies under a sweep directory that the set, or a set it grew
    from, collected (its passive points came from the set given as ``passive``).
    """
    path = Path(previous)
    prev = read_dataset(path, kind=FLOW_CURVES.name)
    prev_prov = json.loads(prev.attrs.get("provenance", "{}"))
    if prev.attrs.get("perturbation_name") != "osp_rate" or "collect" not in prev_prov:
        raise ValueError(f"{path}: not a default set made by build-osp (no OSP perturbation or no provenance of its sweeps)")
    inputs, earlier_build = [], prev_prov
    while earlier_build:              # the sweep directories of that set and of the sets it grew from
        inputs += earlier_build.get("collect", {}).get("inputs", [])
        earlier_build = earlier_build.get("previous")
    prefixes = tuple(sorted({Path(i).name + "/" for i in inputs}))
    source = np.asarray(prev["source"].values, dtype=str)
    scans = np.flatnonzero([s.startswith(prefixes) for s in source]) if prefixes else np.array([], int)
    return path, prev, prev_prov, scans


def _scan_cost(provenance: dict) -> dict:
    """The cost of a default set's OSP scans alone (sets made before ``cost_by_stage`` counted only them)."""
    return provenance.get("cost_by_stage", {}).get("osp scans", provenance.get("cost", {}))


def _joined_cost(*costs) -> dict:
    """The points and wall time of several costs (empty or None ones left out) together."""
    costs = [c for c in costs if c]
    return {"points": sum(c["points"] for c in costs), "wall_s_total": round(sum(c["wall_s_total"] for c in costs), 1)}


def _twin_record(state: tuple[float, float], a: xr.Dataset, i: int, a_role: str, b: xr.Dataset, j: int,
                 b_role: str) -> dict:
    """Both runs of a twin (point i of ``a``, point j of ``b``) at one state point, named by their roles."""
    record = {"phi": state[0], "gamma_dot_star": state[1], a_role: str(a["source"].values[i]), b_role: str(b["source"].values[j])}
    for name in ("eta_r", "eta_r_err"):
        record[f"{name}_{a_role}"] = float(a[name].values[i])
        record[f"{name}_{b_role}"] = float(b[name].values[j])
    return record


def _scans_of_previous(previous) -> tuple[xr.Dataset, dict]:
    """The OSP-sweep points of an earlier default set alone, with the provenance of their sweeps.

    To join the same scans to another passive set (``build-osp --previous SET --passive OTHER`` without
    sweep directories). The provenance is the earlier set's, less what belonged to its passive points,
    and names the set (``rebuilt_from``).
    """
    path, prev, prev_prov, scans = _previous_scans(previous)
    if scans.size == 0:
        raise ValueError(f"{path}: no point from an OSP sweep")
    flow_osp = prev.isel(point=scans)
    flow_osp.attrs["created"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    provenance = {k: v for k, v in prev_prov.items()
                  if k not in ("passive_from", "replaced", "twins_kept", "N_by_stage", "cost_by_stage")}
    provenance["N"] = prev_prov.get("N_by_stage", {}).get("osp scans", prev_prov.get("N", []))
    provenance["cost"] = _scan_cost(prev_prov)
    provenance["rebuilt_from"] = {"file": path.name, "created": prev.attrs.get("created", ""),
                                  "passive_from": prev_prov.get("passive_from", {}).get("file", "")}
    return flow_osp, provenance


def _join_previous(flow_osp: xr.Dataset, provenance: dict, previous) -> tuple[xr.Dataset, dict]:
    """Add the OSP-sweep points of an earlier default set that the new sweeps did not run again.

    A stage-3 sweep runs over several sittings, and its directories need not outlive them: the
    default set it made holds every collected point. Its OSP points (the sources under the sweep
    directories its provenance names) join the new runs, unless a new run has the same source (the
    same state point id, so the same config and seed: the new run is kept). The provenance records
    the earlier set (``previous``: file, created, the points kept from it) and joins its N, strains,
    settings and costs to the new ones.
    """
    path, prev, prev_prov, scans = _previous_scans(previous)
    if "perturbation" not in flow_osp:
        # the new sweeps ran only Gamma_dot = 0 points: collect names their (zero) perturbation sigma_a_star
        active = np.asarray(flow_osp["sigma_a_star"].values, float) if "sigma_a_star" in flow_osp else np.zeros(0)
        if np.any(active != 0):
            raise ValueError("the new sweeps hold runs with activity: not a stage-3 (OSP) sweep")
        flow_osp = flow_osp.drop_vars("sigma_a_star", errors="ignore")
        flow_osp["perturbation"] = ("point", np.zeros(flow_osp.sizes["point"]), dict(prev["perturbation"].attrs))
        flow_osp.attrs["perturbation_name"] = "osp_rate"
    source = np.asarray(prev["source"].values, dtype=str)
    new = set(np.asarray(flow_osp["source"].values, dtype=str))
    take = np.array([k for k in scans if source[k] not in new], int)
    if take.size:
        names = list(flow_osp.data_vars)
        missing = [n for n in names if n not in prev]
        if missing:
            raise ValueError(f"{path}: its points lack {', '.join(missing)}, which the new runs have")
        data = {n: np.concatenate([np.asarray(flow_osp[n].values, dtype=object if flow_osp[n].dtype == object else None),
                                   np.asarray(prev[n].values[take], dtype=object if flow_osp[n].dtype == object else None)])
                for n in names}
        flow_osp = xr.Dataset({n: ("point", v, dict(flow_osp[n].attrs)) for n, v in data.items()}, attrs=dict(flow_osp.attrs))
    for key in ("N", "strain", "integrator", "stokes_number", "k_n", "mu_p", "code_version"):
        earlier = prev_prov.get("N_by_stage", {}).get("osp scans") if key == "N" else prev_prov.get(key)
        if take.size and earlier:
            provenance[key] = sorted(set(provenance[key]) | set(earlier))
    if take.size:
        provenance["sweep_files"] = {**prev_prov.get("sweep_files", {}), **provenance["sweep_files"]}
        if provenance.get("cost") or _scan_cost(prev_prov):
            provenance["cost"] = _joined_cost(provenance.get("cost"), _scan_cost(prev_prov))
    provenance["previous"] = {"file": path.name, "created": prev.attrs.get("created", ""),
                              "kept": [str(s) for s in source[take]], "collect": prev_prov.get("collect", {}),
                              "previous": prev_prov.get("previous")}
    return flow_osp, provenance


def build_osp_flow_curves(osp_dirs, passive=None, previous=None) -> xr.Dataset:
    """The default flow-curve set: the passive points of a passive set and the OSP scans (stage 3).

    The perturbation of the set is the OSP rate Gamma_dot (0 at the passive points). Where the OSP
    sweep ran a passive state point (the same phi and f_r at Gamma_dot = 0) that the passive set
    also has (twins), the rule follows N. If the OSP sweep ran at the larger N, its run replaces
    the other (``replaced`` in the provenance). If the passive curves ran at the larger N, both
    stay: the OSP run is its scan's Gamma_dot = 0 point, and the passive point is the better
    measurement (``twins_kept``). Either list gives both eta_r, so the finite-size difference is
    on record.

    Parameters
    ----------
    osp_dirs : sequence of path-like
        Stage-3 sweep directories (runs with orthogonal superposition, no activity).
    passive : path-like, optional
        The set whose passive points (sigma_a* = 0) join the scans: the activity set (the default,
        ``flow_curves_activity.nc``) or a passive set from :func:`build_passive_flow_curves`.
    previous : path-like, optional
        An earlier default set made by this function: its OSP-sweep points that the sweeps given
        here did not run again are kept (:func:`_join_previous`), so that a sweep run over several
        sittings, whose directories were not kept, can grow the set. Without ``osp_dirs`` its
        OSP points alone make the scans, joined to the passive points of ``passive``
        (:func:`_scans_of_previous`): the same scans with other passive flow curves.

    Raises
    ------
    ValueError
        If the OSP sweeps hold no run with a non-zero Gamma_dot, or there are neither sweeps nor
        an earlier set.
    """
    osp_dirs = list(osp_dirs)
    if osp_dirs:
        flow_osp, provenance = _collect_sweeps(osp_dirs, COMMANDS + OSP_COMMANDS)
        if previous is not None:
            flow_osp, provenance = _join_previous(flow_osp, provenance, previous)
    elif previous is not None:
        flow_osp, provenance = _scans_of_previous(previous)
    else:
        raise ValueError("no OSP sweep directory and no earlier default set (--previous): no scans to build from")
    if flow_osp.attrs.get("perturbation_name") != "osp_rate":
        raise ValueError(f"{', '.join(map(str, osp_dirs))}: no run with orthogonal superposition (osp_rate > 0)")
    passive_path = Path(passive) if passive is not None else HERE / ACTIVITY_FILENAME
    base = read_dataset(passive_path, kind=FLOW_CURVES.name)
    whole_base = "sigma_a_star" not in base or bool(np.all(np.asarray(base["sigma_a_star"].values, float) == 0))
    if "sigma_a_star" in base:
        base = base.isel(point=np.flatnonzero(np.asarray(base["sigma_a_star"].values, float) == 0))
    base_provenance = json.loads(base.attrs["provenance"])
    keep_both = min(base_provenance["N"]) > max(provenance["N"])     # the passive curves ran at the larger N

    def state(ds, k) -> tuple[float, float]:     # (phi, gamma_dot_star): the control parameters of a point
        return round(float(ds["phi"].values[k]), 6), float(f"{float(ds['gamma_dot_star'].values[k]):.6g}")

    unperturbed = {state(flow_osp, k): k for k in range(flow_osp.sizes["point"])
                   if float(flow_osp["perturbation"].values[k]) == 0}
    keep, replaced, twins_kept = [], [], []
    for k in range(base.sizes["point"]):
        twin = unperturbed.get(state(base, k))
        if twin is None:
            keep.append(k)
        elif keep_both:
            keep.append(k)
            twins_kept.append(_twin_record(state(base, k), base, k, "passive", flow_osp, twin, "scan"))
        else:
            replaced.append(_twin_record(state(base, k), base, k, "removed", flow_osp, twin, "kept"))
    base = base.isel(point=keep)
    names = [n for n in flow_osp.data_vars if n != "perturbation"]
    data = {n: np.concatenate([np.asarray(base[n].values, dtype=object if flow_osp[n].dtype == object else None),
                               np.asarray(flow_osp[n].values)]) for n in names}
    data["perturbation"] = np.concatenate([np.zeros(base.sizes["point"]), flow_osp["perturbation"].values])
    # the settings, commands and (where every point of the passive set is used) costs of both stages
    for key in ("integrator", "stokes_number", "k_n", "mu_p", "code_version"):
        provenance[key] = sorted(set(provenance.get(key, [])) | set(base_provenance.get(key, [])))
    provenance["commands"] = list(dict.fromkeys(list(provenance.get("commands", [])) + list(base_provenance.get("commands", []))))
    scan_cost, passive_cost = provenance.get("cost") or {}, (base_provenance.get("cost") if whole_base else None) or {}
    provenance["cost_by_stage"] = {"osp scans": scan_cost, "passive flow curves": passive_cost}
    if scan_cost or passive_cost:
        provenance["cost"] = _joined_cost(scan_cost, passive_cost)
    provenance.update({
        "N": sorted(set(provenance["N"]) | set(base_provenance["N"])),
        "N_by_stage": {"passive flow curves": base_provenance["N"], "osp scans": provenance["N"]},
        "strain": sorted(set(provenance["strain"]) | set(base_provenance["strain"])),
        "passive_from": {"file": passive_path.name, "provenance": base_provenance},
        "replaced": replaced,
        "twins_kept": twins_kept,
    })
    attrs = {
        "origin": (f"scalingrheo simulator (inertial DEM; passive flow curves at N = {', '.join(map(str, base_provenance['N']))}, "
                   f"orthogonal-superposition scans at N = {', '.join(map(str, provenance['N_by_stage']['osp scans']))}; "
                   f"{', '.join(f'{s:g}' for s in provenance['strain'])} strain units per point)"),
        "created": flow_osp.attrs["created"],
        "provenance": json.dumps(provenance),
        "perturbation_name": "osp_rate",
        "perturbation_note": osp_note(provenance),
    }
    variable_attrs = {"perturbation": dict(flow_osp["perturbation"].attrs)}
    return FLOW_CURVES.build(data, attrs, variable_attrs=variable_attrs)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m scalingrheo.data.make_default_data",
                                     description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="step", required=True)
    plan = sub.add_parser("plan-activity", help="write the stage-2 sweep file from the stage-1 sweep directory")
    plan.add_argument("stage1", help="stage-1 sweep directory (passive flow curves)")
    plan.add_argument("--phi", type=float, nargs="+", default=None, help="scan only these phi (default: all of stage 1)")
    plan.add_argument("-o", "--output", default=str(ACTIVITY), help=f"sweep file to write (default {ACTIVITY.relative_to(HERE.parent.parent)})")
    build = sub.add_parser("build", help="collect the sweeps of stages 1 and 2 into the shipped activity set")
    build.add_argument("sweeps", nargs="+", help="sweep directories (stage 1 and stage 2)")
    build.add_argument("-o", "--output", default=str(HERE / ACTIVITY_FILENAME),
                       help=f"where to write (default scalingrheo/data/{ACTIVITY_FILENAME})")
    passive = sub.add_parser("build-passive", help="a passive flow-curve set from run files or sweep directories "
                                                   "(the N = 1000 curves, for build-osp --passive)")
    passive.add_argument("runs", nargs="+", help="run files and/or sweep directories, all passive")
    passive.add_argument("--sweep-file", nargs="+", default=None, help="the sweep file(s) the runs came from (for the provenance)")
    passive.add_argument("--wall-times", nargs="+", default=None,
                         help="JSON file(s) {run file name: {elapsed_s, resumed}} of the runs (for the provenance's cost)")
    passive.add_argument("-o", "--output", required=True, help="where to write")
    osp = sub.add_parser("build-osp", help="the shipped default set: the activity set's passive points and the OSP scans")
    osp.add_argument("sweeps", nargs="*", help="stage-3 sweep directories (orthogonal superposition); none: the scans "
                                               "of --previous alone, joined to the passive points of --passive")
    osp.add_argument("--passive", default=str(HERE / ACTIVITY_FILENAME),
                     help=f"the set whose passive points join the scans (default scalingrheo/data/{ACTIVITY_FILENAME})")
    osp.add_argument("--previous", default=None,
                     help="an earlier default set: keep its OSP points that these sweeps did not run again "
                          "(to grow the set from a sweep run over several sittings)")
    osp.add_argument("-o", "--output", default=str(HERE / FILENAME), help=f"where to write (default scalingrheo/data/{FILENAME})")
    args = parser.parse_args(argv)
    try:
        return _run(args)
    except (ValueError, FileNotFoundError) as error:
        print(f"make_default_data {args.step}: {error}", file=sys.stderr)
        return 2


def _run(args) -> int:
    if args.step == "plan-activity":
        print(plan_activity(args.stage1, args.output, only_phi=args.phi))
        print(f"wrote {args.output}")
        return 0
    if args.step == "build-osp":
        flow = build_osp_flow_curves(args.sweeps, args.passive, args.previous)
        provenance = json.loads(flow.attrs["provenance"])
        for r in provenance["replaced"]:
            print(f"phi = {r['phi']:g}, gamma_dot* = {r['gamma_dot_star']:g}: the OSP sweep's run ({r['kept']}, eta_r = "
                  f"{r['eta_r_kept']:.4g} +- {r['eta_r_err_kept']:.2g}) replaces {r['removed']} (eta_r = "
                  f"{r['eta_r_removed']:.4g} +- {r['eta_r_err_removed']:.2g})")
        for r in provenance["twins_kept"]:
            print(f"phi = {r['phi']:g}, gamma_dot* = {r['gamma_dot_star']:g}: both kept, the passive point {r['passive']} "
                  f"(eta_r = {r['eta_r_passive']:.4g} +- {r['eta_r_err_passive']:.2g}, larger N) and the scan's "
                  f"Gamma_dot = 0 run {r['scan']} (eta_r = {r['eta_r_scan']:.4g} +- {r['eta_r_err_scan']:.2g})")
    elif args.step == "build-passive":
        flow = build_passive_flow_curves(args.runs, sweep_file=args.sweep_file, wall_times=args.wall_times)
    else:
        flow = build_activity_flow_curves(args.sweeps)
    path = write_dataset(flow, args.output)
    valid = int(np.asarray(flow["valid"].values, bool).sum())
    print(f"wrote {path}: {flow.sizes['point']} points ({valid} valid), {path.stat().st_size / 1e3:.0f} kB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
