"""From runs to a flow-curve set: the steady state of every run becomes one point.

``collect_runs`` reads RUN datasets (a sweep directory, run files, or both), averages each over
its steady state (:mod:`scalingrheo.steady`) and builds a FLOW_CURVES dataset ready for
``scalingrheo fit``: per run ``phi``, ``sigma_star`` (the measured mean; it is an output of a
rate-controlled run), ``sigma_a_star`` (an input, from the run's attributes), ``eta_r`` and
``n_fc`` with correlation-aware standard errors, the ``replica`` index and the ``source``.

Runs with orthogonal superposition (the ``osp_rate`` attribute, Gamma_dot = gamma_osp omega_osp /
shear_rate) make a set whose perturbation is Gamma_dot instead: ``perturbation`` = ``osp_rate``
(0 for the plain shear runs among them) with ``perturbation_name = "osp_rate"``, and no
``sigma_a_star``. A set has one perturbation, so OSP runs are not collected together with active
runs (``f_a > 0``): that is refused in one sentence naming a run of each.

Runs that did not give a meaningful viscosity (negative, NaN or huge ``eta_r``: jammed or blown-up
runs) or stress stay in the set with ``valid = False`` and a ``flag`` saying why, judged and worded
as imported points are (:func:`scalingrheo.flags.point_flags`). Replicas are separate
points unless ``merge_replicas`` asks for their inverse-variance average.

A sweep directory contributes the points of every sweep run into it (its kept manifests) whose
run.nc is the one the sweep wrote (the sha256 recorded in the point's status). Points without a
run yet, and runs changed since they were written, are left out with one
:class:`IncompleteSweepWarning` sentence per directory naming them (and listed in the
``provenance`` attribute).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from data_schema import FLOW_CURVES, RUN, read_dataset
from data_schema.io import file_sha256
from data_schema.flow_curves import MAX_VALID_VISCOSITY
from scalingrheo.flags import HUGE_VISCOSITY, point_flags
from scalingrheo.steady import ShortRunWarning, SteadyState, steady_state_of_run

__all__ = [
    "CollectedRun", "ETA_R_MAX", "IncompleteSweepWarning", "SweepPoints", "collect_run", "collect_runs", "find_runs",
    "merge_replica_points", "sweep_points",
]

# Above this a "viscosity" is a jammed run's number, not a flow-curve point: the same bound as
# for imported points (scalingrheo.flags).
ETA_R_MAX = HUGE_VISCOSITY
VARIABLES = ("eta_r", "sigma_star", "n_fc")
# Run attributes that define a state point apart from its seed: runs equal in all of these are
# replicas of one another.
STATE_ATTRS = ("phi", "N", "f_r", "f_a", "mu_p", "shear_rate", "eta_f", "a", "radius_ratio",
               "debye_length", "tau_p", "stokes_number", "integrator", "k_n", "k_t", "osp_amplitude", "osp_frequency")


@dataclass(frozen=True)
class CollectedRun:
    """The steady state of one run, before it becomes a flow-curve point.

    Attributes
    ----------
    source : str
        Where the run came from (path relative to the sweep directory, or as given).
    phi, sigma_a_star : float
        From the run's attributes.
    steady : dict of str to SteadyState
        ``eta_r``, ``sigma_star`` and ``n_fc``.
    replica : int or None
        From the run's ``replica`` attribute (sweeps write it); None if absent.
    seed : int
    gamma_dot_star : float
        6 pi eta_f a^2 shear_rate / f_r from the run's attributes (inf for f_r = 0; NaN if they
        are missing): the control parameter, shared by the points of a perturbation scan.
    key : tuple
        The state point without the seed (see ``STATE_ATTRS``).
    flag : str
        Why the point is not valid ("" if it is).
    osp_rate : float
        Orthogonal superposition rate Gamma_dot from the run's attributes (0 without OSP).
    """

    source: str
    phi: float
    sigma_a_star: float
    steady: dict[str, SteadyState]
    replica: int | None
    seed: int
    key: tuple
    flag: str
    code_version: str = ""
    gamma_dot_star: float = math.nan
    osp_rate: float = 0.0

    @property
    def valid(self) -> bool:
        return not self.flag


class IncompleteSweepWarning(UserWarning):
    """Points of a sweep directory were left out: not run yet, or their run.nc changed since it was written."""


class DuplicateRunWarning(UserWarning):
    """The same run was given twice (a copy of a run file and its sweep directory, say): it is counted once."""


def run_fingerprint(ds: xr.Dataset) -> str:
    """What makes two run datasets the same run: the state point, the seed and the eta_r series, bit for bit.

    Replicas of a state point differ in their seed (or, with the same seed, in their trajectory); a copy
    of one run does not, and counting it twice would double its weight in a fit (and in a replica
    mean) without adding data.
    """
    digest = hashlib.sha256()
    digest.update(json.dumps([_plain(ds.attrs.get(name)) for name in (*STATE_ATTRS, "seed", "dt")]).encode())
    if "eta_r" in ds:
        digest.update(np.ascontiguousarray(ds["eta_r"].values, dtype=float).tobytes())
    return digest.hexdigest()


@dataclass(frozen=True)
class SweepPoints:
    """The state points of a sweep directory, by whether their run.nc can be collected.

    Attributes
    ----------
    directory : Path
    current : list of (Path, str)
        ``(run.nc, "points/<id>/run.nc")`` of every point whose run.nc is the one its status
        recorded (its sha256), in the order of the sweeps' manifests.
    missing : list of str
        ``points/<id>`` of points without a run.nc (not run yet, running or failed).
    changed : list of str
        ``points/<id>`` of points whose run.nc no longer has the checksum its status recorded
        (or, without a recorded checksum, does not read as a run).
    n_points : int
        Distinct state points in all the directory's manifests.
    """

    directory: Path
    current: list[tuple[Path, str]]
    missing: list[str]
    changed: list[str]
    n_points: int

    def warning(self) -> str:
        """One plain sentence per kind of left-out point ("" if none is)."""
        parts = []
        if self.missing:
            parts.append(f"{self.directory}: {len(self.missing)} of {self.n_points} state point(s) have no finished run "
                         f"yet and are left out: {_listed(self.missing)}; run the sweep again to finish them")
        if self.changed:
            parts.append(f"{self.directory}: {len(self.changed)} run file(s) changed since the sweep wrote them (the "
                         f"checksum in status.json differs) and are left out: {_listed(self.changed)}; "
                         "run the sweep again to recompute them")
        return "\n".join(parts)


def _listed(paths: Sequence[str], limit: int = 5) -> str:
    shown = ", ".join(paths[:limit])
    return shown + (f" and {len(paths) - limit} more" if len(paths) > limit else "")


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not a readable sweep file ({err})") from None


def sweep_points(directory: str | os.PathLike) -> SweepPoints:
    """The points of a sweep directory (one with ``manifest.json``) and whether each can be collected.

    Every sweep run into the directory counts: the manifests kept in ``manifests/`` and the last
    one, ``manifest.json``; a point in several of them counts once.
    """
    directory = Path(directory)
    paths = sorted((directory / "manifests").glob("*.json"), key=lambda p: (p.stat().st_mtime_ns, p.name))
    manifests = [_read_json(p) for p in paths] + [_read_json(directory / "manifest.json")]
    entries: dict[str, str] = {}
    for manifest in manifests:
        try:
            for entry in sorted(manifest["points"], key=lambda e: e["index"]):
                entries.setdefault(entry["id"], entry["path"])
        except (KeyError, TypeError):
            raise ValueError(f"{directory}: a manifest without a list of points with index, id and path") from None
    current, missing, changed = [], [], []
    for point in entries.values():
        run = directory / point / "run.nc"
        if not run.exists():
            missing.append(point)
            continue
        status_path = directory / point / "status.json"
        status = _read_json(status_path) if status_path.exists() else {}
        recorded = status.get("run_sha256") if isinstance(status, dict) and status.get("state") == "done" else None
        if recorded is not None and file_sha256(run) != recorded:
            changed.append(point)
        elif recorded is None and not _readable_run(run):
            changed.append(point)
        else:
            current.append((run, f"{point}/run.nc"))
    return SweepPoints(directory, current, missing, changed, len(entries))


def _readable_run(path: Path) -> bool:
    try:
        read_dataset(path, kind=RUN.name)
    except Exception:  # unreadable or not a valid run: not collected
        return False
    return True


def find_runs(inputs: str | os.PathLike | Iterable[str | os.PathLike]) -> list[tuple[Path, str]]:
    """``(path, source)`` of every run in a sweep directory, run file, or a list of them.

    A sweep directory contributes the finished points of its manifests (:func:`sweep_points`:
    every sweep run into it, points whose run.nc still has its recorded checksum), in index
    order; a directory without a manifest contributes every ``**/run.nc`` below it. The source
    of a run in a directory is its path from the directory's parent, so it starts with the
    directory's name as given (``osp/points/<id>/run.nc`` for ``scratch/osp``, a symbolic
    link keeping its own name), one input or several: it says which sweep a point came from.
    A file is taken as it is, its source the path given.
    """
    return [run for item in _inputs(inputs) for run in _find(item)[0]]


def _inputs(inputs: str | os.PathLike | Iterable[str | os.PathLike]) -> list[str | os.PathLike]:
    return [inputs] if isinstance(inputs, (str, os.PathLike)) else list(inputs)


def _find(item: str | os.PathLike) -> tuple[list[tuple[Path, str]], SweepPoints | None]:
    path = Path(item)
    if path.is_dir():
        name = Path(os.path.abspath(path)).name    # ".", "..", "osp/" named; a link by itself, not its target
        prefix = f"{name}/" if name else ""
        if (path / "manifest.json").exists():
            points = sweep_points(path)
            return [(run, prefix + source) for run, source in points.current], points
        return [(run, prefix + str(run.relative_to(path))) for run in sorted(path.rglob("run.nc"))], None
    if path.exists():
        return [(path, str(item))], None
    raise FileNotFoundError(f"no such run file or sweep directory: {path}")


def _read_run(path: Path) -> xr.Dataset:
    try:
        return read_dataset(path, kind=RUN.name)
    except (OSError, ValueError) as err:  # truncated, not netCDF, another kind, or breaks the schema
        raise ValueError(f"{path}: not a readable run file ({type(err).__name__}: {str(err).splitlines()[0]})") from None


def collect_run(ds: xr.Dataset, source: str, *, discard: None | str | float = "auto", eta_r_max: float = ETA_R_MAX) -> CollectedRun:
    """The steady state of one RUN dataset and whether it is a valid flow-curve point.

    The point is flagged (:func:`scalingrheo.flags.point_flags`) when the mean ``eta_r`` is NaN,
    ``<= 0`` or above ``eta_r_max``, or the mean ``sigma_star`` is NaN or ``<= 0``.

    Parameters
    ----------
    ds : xarray.Dataset
        A run (any source).
    source : str
        Its name in the flow-curve set.
    discard : "auto", float or None
        Transient handling, as in :func:`scalingrheo.steady.steady_state` (float: a strain).
    eta_r_max : float
        Larger mean relative viscosities are flagged as jammed.
    """
    steady = steady_state_of_run(ds, VARIABLES, discard, warn=False)
    flags = point_flags(steady["eta_r"].mean, steady["sigma_star"].mean, eta_r_max)
    attrs = ds.attrs
    key = tuple(_plain(attrs.get(name)) for name in STATE_ATTRS)
    return CollectedRun(
        source=source, phi=float(attrs["phi"]), sigma_a_star=float(attrs["sigma_a_star"]), steady=steady,
        replica=int(attrs["replica"]) if "replica" in attrs else None, seed=int(attrs["seed"]), key=key,
        flag="; ".join(flags), code_version=str(attrs.get("code_version", "")),
        gamma_dot_star=_gamma_dot_star(attrs), osp_rate=float(attrs.get("osp_rate", 0.0)),
    )


def _gamma_dot_star(attrs) -> float:
    try:
        f_r = float(attrs["f_r"])
        unit = 6 * math.pi * float(attrs["eta_f"]) * float(attrs["a"]) ** 2 * float(attrs["shear_rate"])
    except (KeyError, TypeError, ValueError):
        return math.nan
    return math.inf if f_r == 0 else unit / f_r


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    return round(value, 12) if isinstance(value, float) else value


def _replica_indices(runs: Sequence[CollectedRun]) -> list[int]:
    """The run's own replica attribute, or its seed's rank among runs of the same state point.

    The seed's rank also where the attribute does not tell the runs of one state point apart: runs
    of two sweeps (more packings run later, with other seeds) can both be replica 0 of their sweep.
    """
    members: dict[tuple, list[CollectedRun]] = {}
    for r in runs:
        members.setdefault(r.key, []).append(r)
    by_seed = set()
    for key, group in members.items():
        own = [r.replica for r in group]
        if None in own or len(set(own)) < len(own):
            by_seed.add(key)
    return [sorted({m.seed for m in members[r.key]}).index(r.seed) if r.key in by_seed else r.replica for r in runs]


def _weighted(means: np.ndarray, errs: np.ndarray) -> tuple[float, float]:
    """Inverse-variance mean of replicas; the error is scaled up by the Birge ratio when the
    replicas scatter more than their error bars say (then the error bars were too small)."""
    k = means.size
    if k == 1:
        return float(means[0]), float(errs[0])
    if np.all(np.isfinite(means)) and np.all(means == means[0]):
        return float(means[0]), float(np.sqrt(1.0 / np.sum(1.0 / errs**2))) if np.all(errs > 0) else 0.0
    if not (np.all(np.isfinite(errs)) and np.all(errs > 0)):
        return float(np.mean(means)), float(np.std(means, ddof=1) / math.sqrt(k))
    w = 1.0 / errs**2
    mean = float(np.sum(w * means) / np.sum(w))
    err = float(math.sqrt(1.0 / np.sum(w)))
    chi2_red = float(np.sum(w * (means - mean) ** 2) / (k - 1))
    return mean, err * math.sqrt(max(chi2_red, 1.0))


def merge_replica_points(runs: Sequence[CollectedRun]) -> list[dict[str, Any]]:
    """One row per state point: the replicas' inverse-variance means (valid replicas only)."""
    groups: dict[tuple, list[CollectedRun]] = {}
    for r in runs:
        groups.setdefault(r.key, []).append(r)
    rows = []
    for members in groups.values():
        valid = [m for m in members if m.valid]
        use = valid or members
        row: dict[str, Any] = {"phi": use[0].phi, "sigma_a_star": use[0].sigma_a_star, "gamma_dot_star": use[0].gamma_dot_star,
                               "osp_rate": use[0].osp_rate}
        for name in VARIABLES:
            means = np.array([m.steady[name].mean for m in use])
            errs = np.array([m.steady[name].stderr for m in use])
            if name == "sigma_star" and np.all(np.isinf(means)):
                row[name], row[f"{name}_err"] = float(means[0]), math.nan
            else:
                row[name], row[f"{name}_err"] = _weighted(means, errs)
        row["valid"] = bool(valid)
        row["flag"] = "" if valid else " | ".join(f"{m.source}: {m.flag}" for m in members)
        row["source"] = "+".join(m.source for m in use)
        rows.append(row)
    return rows


def collect_runs(
    inputs: str | os.PathLike | Iterable[str | os.PathLike],
    *,
    discard: None | str | float = "auto",
    merge_replicas: bool = False,
    eta_r_max: float = ETA_R_MAX,
    progress: bool = False,
) -> xr.Dataset:
    """Build a FLOW_CURVES dataset from runs.

    Parameters
    ----------
    inputs : path-like or iterable of path-like
        Sweep directories (their finished points, in index order) and/or run files. A run given twice
        (the same state point, seed and eta_r series, :func:`run_fingerprint`: a kept copy of a run
        file and its sweep directory, say) is counted once, with a :class:`DuplicateRunWarning`.
    discard : "auto", float or None
        Start-up transient: MSER-5 detection, a strain below which to drop samples, or none.
    merge_replicas : bool
        Average the replicas of each state point (inverse-variance weights, Birge-scaled
        errors; invalid replicas left out). Off by default: replicas are separate points.
    eta_r_max : float
        Mean relative viscosities above this are flagged invalid (jammed), as are negative ones.
    progress : bool
        Show a progress bar over the runs.

    Returns
    -------
    xarray.Dataset
        A FLOW_CURVES dataset: phi, sigma_star, sigma_a_star, eta_r ± eta_r_err, n_fc ± n_fc_err,
        replica (unless merged), valid, flag, source. ``provenance`` (JSON) records the inputs,
        the settings, runs that look too short and sweep points without a run yet.
    """
    from tqdm.auto import tqdm

    if not 0 < eta_r_max <= MAX_VALID_VISCOSITY:
        raise ValueError(f"eta_r_max = {eta_r_max:g}: expected a threshold in (0, {MAX_VALID_VISCOSITY:g}] (above "
                         f"{MAX_VALID_VISCOSITY:g} no point is a valid flow-curve point)")
    inputs = _inputs(inputs)
    found, sweeps = [], []
    for item in inputs:
        runs_here, points = _find(item)
        found += runs_here
        sweeps += [points] if points is not None else []
    if not found:
        raise ValueError(f"no runs found in {', '.join(map(str, inputs))} (a sweep directory with finished points, or run .nc files)")
    for points in sweeps:
        if points.warning():
            warnings.warn(points.warning(), IncompleteSweepWarning, stacklevel=2)
    runs, seen, duplicates = [], {}, []
    for path, source in tqdm(found, desc="collect", unit="run", disable=not progress):
        ds = _read_run(path)
        fingerprint = run_fingerprint(ds)
        if fingerprint in seen:
            duplicates.append(f"{source} (the same run as {seen[fingerprint]})")
            continue
        seen[fingerprint] = source
        runs.append(collect_run(ds, source, discard=discard, eta_r_max=eta_r_max))
    if duplicates:
        warnings.warn(f"{len(duplicates)} run(s) given twice, each counted once: {duplicates[0]}"
                      + (f" and {len(duplicates) - 1} more (see the provenance attribute)" if len(duplicates) > 1 else ""),
                      DuplicateRunWarning, stacklevel=2)
    short = sorted({f"{r.source}: {w}" for r in runs for s in r.steady.values() for w in s.warnings})
    if short:
        warnings.warn(f"{len(short)} steady-state warning(s), e.g. {short[0]}; see the provenance attribute", ShortRunWarning, stacklevel=2)

    osp = _osp_perturbation(runs)
    if merge_replicas:
        rows = merge_replica_points(runs)
        names = ("phi", "sigma_a_star", "gamma_dot_star", "sigma_star", "eta_r", "eta_r_err", "n_fc", "n_fc_err", "valid",
                 "flag", "source", "osp_rate")
        data = {name: [row[name] for row in rows] for name in names}
    else:
        data = {
            "phi": [r.phi for r in runs],
            "sigma_a_star": [r.sigma_a_star for r in runs],
            "osp_rate": [r.osp_rate for r in runs],
            "gamma_dot_star": [r.gamma_dot_star for r in runs],
            "sigma_star": [r.steady["sigma_star"].mean for r in runs],
            "eta_r": [r.steady["eta_r"].mean for r in runs],
            "eta_r_err": [r.steady["eta_r"].stderr for r in runs],
            "n_fc": [r.steady["n_fc"].mean for r in runs],
            "n_fc_err": [r.steady["n_fc"].stderr for r in runs],
            "replica": _replica_indices(runs),
            "valid": [r.valid for r in runs],
            "flag": [r.flag for r in runs],
            "source": [r.source for r in runs],
        }
    osp_rates = data.pop("osp_rate")
    variable_attrs = {}
    if osp:
        del data["sigma_a_star"]            # one perturbation per set: Gamma_dot
        data["perturbation"] = osp_rates
        variable_attrs["perturbation"] = {"units": "1", "long_name": "orthogonal superposition rate "
                                          "gamma_osp omega_osp / shear_rate"}
    if np.isnan(np.asarray(data["gamma_dot_star"], dtype=float)).any():
        del data["gamma_dot_star"]          # runs without f_r / units: scans fall back to the stress
    versions = sorted({r.code_version for r in runs if r.code_version})
    provenance = {
        "command": "collect_runs", "inputs": [str(Path(i).resolve()) for i in inputs],
        "discard": discard, "eta_r_max": eta_r_max, "merge_replicas": merge_replicas,
        "steady_state": "MSER-5 transient, Flyvbjerg-Petersen blocking with Jonsson's plateau test (scalingrheo.steady)",
        "short_runs": short,
        "points_without_run": [f"{p.directory}/{point}" for p in sweeps for point in p.missing],
        "points_changed": [f"{p.directory}/{point}" for p in sweeps for point in p.changed],
        "duplicate_runs": duplicates,
    }
    attrs = {
        "origin": "scalingrheo simulator " + ", ".join(versions) if versions else "runs collected by scalingrheo",
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "provenance": json.dumps(provenance),
        **({"perturbation_name": "osp_rate"} if osp else {}),
    }
    return FLOW_CURVES.build(data, attrs, variable_attrs=variable_attrs)


def _osp_perturbation(runs: Sequence[CollectedRun]) -> bool:
    """Whether the set's perturbation is the OSP rate (some run has one); refuses OSP mixed with activity.

    Raises
    ------
    ValueError
        If the runs have both orthogonal superposition and activity (a flow-curve set has one perturbation).
    """
    osp = [r for r in runs if r.osp_rate > 0]
    if not osp:
        return False
    active = [r for r in runs if r.sigma_a_star > 0]
    if active:
        raise ValueError(f"the runs mix orthogonal superposition ({osp[0].source}: osp_rate = {osp[0].osp_rate:g}) with "
                         f"activity ({active[0].source}: sigma_a_star = {active[0].sigma_a_star:g}); a flow-curve set "
                         "has one perturbation, so collect them into separate sets")
    return True
