"""Sweeps: many simulations over a grid of state points, run in parallel, resumable and content-addressed.

A :class:`Sweep` (written as a TOML file or built in Python) lists values of ``phi``, of the rate
knob (``f_r`` or its dimensionless form ``gamma_dot_star``), of the activity (``f_a`` or
``sigma_a_star``), of ``N`` and ``strain``, a number of stochastic replicas and the settings every
run shares. Its state points are the Cartesian product; each gets an id hashed from its content
(the whole :class:`~simulator.config.SimulationConfig`, seed included, and the replica index), so a
point's files never depend on its position in a grid and replicas are never confused.

:func:`run_sweep` runs the points on any :class:`concurrent.futures.Executor` (a local process
pool by default, a dask cluster through :func:`dask_executor`) and lays the results out as::

    out_dir/sweep.toml                    the sweep, as run
    out_dir/manifest.json                 every state point: index, id, replica, config
    out_dir/points/<id>/run.nc            the RUN dataset (written atomically, last)
    out_dir/points/<id>/checkpoint.npz    the runner's checkpoint while a point is running
    out_dir/points/<id>/status.json       pending / running / done / failed (+ error, traceback)

A rerun skips points whose ``run.nc`` is valid, resumes points that have a checkpoint and, only
when asked (``retry_failed``), reruns failed ones. :func:`slurm_script` writes a job array that
runs the unfinished points one per task.

The runner is any top-level (picklable) callable
``runner(config, *, checkpoint_path=None, progress=True) -> xarray.Dataset`` returning a RUN
dataset; the default is :func:`simulator.simulate`. A sweep run with ``threads`` > 1 passes
``threads=`` to the runner too (the numba threads of each point; not part of any id).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import hashlib
import importlib
import inspect
import itertools
import json
import math
import multiprocessing
import os
import re
import shlex
import socket
import sys
import time
import tomllib
import traceback
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from data_schema import RUN, atomic_write_bytes, read_dataset, write_dataset
from data_schema.errors import Problem
from simulator.config import ConfigError, SimulationConfig
from simulator.threads import check_threads

__all__ = [
    "PointOutcome", "StatePoint", "Sweep", "SweepError", "SweepReport",
    "dask_executor", "default_runner", "load_runner", "point_id", "point_state", "prepare_sweep_dir",
    "read_manifest", "run_point", "run_sweep", "runner_name", "slurm_script", "sweep_status",
]

# Keys of [grid] that are sweep axes; each takes a list, a scalar or a {start, stop, num} table.
GRID_KEYS = ("phi", "f_r", "gamma_dot_star", "f_a", "sigma_a_star", "N", "strain")
# Settings a sweep fixes itself and that [config] must therefore not set.
_SET_BY_SWEEP = {"phi", "f_r", "f_a", "N", "strain", "seed"}
_CONFIG_FIELDS = {f.name: f for f in dataclasses.fields(SimulationConfig)}

RUN_FILE = "run.nc"
STATUS_FILE = "status.json"
CHECKPOINT_FILE = "checkpoint.npz"
LOCK_FILE = ".lock"
MANIFEST_FILE = "manifest.json"
SWEEP_FILE = "sweep.toml"
POINTS_DIR = "points"
ID_LENGTH = 16  # hex digits of sha256: 64 bits, no collision in any sweep we will ever run

STATES = ("pending", "running", "done", "failed")


class SweepError(ValueError):
    """A sweep description is invalid. Lists every problem, each naming the key (and TOML line).

    Parameters
    ----------
    source : str
        The file (or "Sweep(...)" for one built in Python).
    problems : list of Problem
    """

    def __init__(self, source: str, problems: list[Problem]):
        self.source = str(source)
        self.problems = list(problems)
        lines = [f"{len(self.problems)} problem(s) in sweep {self.source}:"]
        lines += [f"  - {p}" for p in self.problems]
        super().__init__("\n".join(lines))


# ---------------------------------------------------------------------------------------------
# The sweep description
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class StatePoint:
    """One run of a sweep.

    Attributes
    ----------
    index : int
        Position in the sweep's Cartesian order (replica fastest). Stable for a given sweep file;
        used by ``--only`` and Slurm job arrays.
    id : str
        Content hash of the configuration and replica (:func:`point_id`); names the point's
        directory. The same physics in another sweep gets the same id.
    replica : int
        Replica index, 0-based. Replicas differ by seed and are never merged.
    config : SimulationConfig
        What to run.
    """

    index: int
    id: str
    replica: int
    config: SimulationConfig

    def describe(self) -> dict[str, Any]:
        """The manifest entry: index, id, replica, the dimensionless knobs and the config."""
        c = self.config
        return {
            "index": self.index, "id": self.id, "replica": self.replica, "seed": c.seed,
            "phi": c.phi, "gamma_dot_star": _json_float(c.gamma_dot_star), "sigma_a_star": c.sigma_a_star,
            "path": f"{POINTS_DIR}/{self.id}", "config": _canonical_config(c),
        }


@dataclass(frozen=True)
class Sweep:
    """A grid of state points and the settings they share.

    Exactly one of ``f_r`` and ``gamma_dot_star`` may be given (neither: the config default
    ``f_r``), and at most one of ``f_a`` and ``sigma_a_star`` (neither: passive, ``f_a = 0``).
    ``gamma_dot_star = inf`` means ``f_r = 0`` (sigma* = inf).

    Parameters
    ----------
    phi : sequence of float
        Volume fractions.
    f_r : sequence of float, optional
        Repulsion amplitudes (code force, ``eta_f shear_rate a^2``).
    gamma_dot_star : sequence of float, optional
        Dimensionless rates 6 pi eta_f a^2 shear_rate / f_r.
    f_a : sequence of float, optional
        Active force amplitudes (code force).
    sigma_a_star : sequence of float, optional
        Dimensionless active stresses f_a / (6 pi eta_f shear_rate a^2).
    N : sequence of int
        Particle numbers.
    strain : sequence of float
        Total strains.
    replicas : int
        Replicas per state point (set to ``len(seeds)`` when ``seeds`` is given).
    base_seed : int
        Replica r gets seed ``base_seed + r``.
    seeds : sequence of int, optional
        Explicit seeds, one per replica.
    settings : mapping
        Other :class:`SimulationConfig` fields, shared by every run (``mu_p``, ``stokes_number``…).
    zip : sequence of str, optional
        Grid axes taken together instead of crossed (TOML: ``zip = ["phi", "f_r"]`` in
        ``[grid]``): they must have equal lengths, and their k-th values form one combination.
        For state points chosen per phi, such as the f_r that puts each phi at a target sigma*.
    name : str
        A label for logs, manifests and Slurm job names.
    source_text : str, optional
        The TOML text the sweep was read from, copied verbatim into the output directory.
    """

    phi: tuple[float, ...]
    f_r: tuple[float, ...] | None = None
    gamma_dot_star: tuple[float, ...] | None = None
    f_a: tuple[float, ...] | None = None
    sigma_a_star: tuple[float, ...] | None = None
    N: tuple[int, ...] = (1000,)
    strain: tuple[float, ...] = (10.0,)
    replicas: int = 1
    base_seed: int = 0
    seeds: tuple[int, ...] | None = None
    settings: Mapping[str, Any] = field(default_factory=dict)
    zip: tuple[str, ...] = ()
    name: str = "sweep"
    source_text: str | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        for key in GRID_KEYS:
            value = getattr(self, key)
            if value is not None and not isinstance(value, tuple):
                object.__setattr__(self, key, tuple(np.atleast_1d(value).tolist()))
        if self.seeds is not None:
            object.__setattr__(self, "seeds", tuple(self.seeds))
            object.__setattr__(self, "replicas", len(self.seeds))
        object.__setattr__(self, "settings", dict(self.settings))
        object.__setattr__(self, "zip", (self.zip,) if isinstance(self.zip, str) else tuple(self.zip))
        problems = self.problems()
        if problems:
            raise SweepError(f"{self.name!r}", problems)

    # -- reading and writing ---------------------------------------------------------------
    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> "Sweep":
        """Read a sweep file; every problem is reported with its key and line.

        The file has a top-level ``name``, a ``[grid]`` table of axes, an optional
        ``[replicas]`` table (``count``, ``base_seed`` or ``seeds``) and an optional ``[config]``
        table of shared :class:`SimulationConfig` settings (see docs/sweeps.md).
        """
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"no such sweep file: {path}")
        text = path.read_text()
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise SweepError(str(path), [Problem(str(path), f"is not valid TOML: {err}", "")]) from None
        return cls.from_mapping(data, source=str(path), text=text)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, source: str = "<mapping>", text: str | None = None) -> "Sweep":
        """Build a sweep from the parsed TOML structure (``from_toml`` without the file)."""
        problems: list[Problem] = []

        def where(table: str | None, key: str) -> str:
            line = _locate(text, table, key) if text else None
            qualified = f"[{table}] {key}" if table else key
            return f"{source}:{line} {qualified}" if line else f"{source} {qualified}"

        known_top = {"name", "description", "grid", "replicas", "config"}
        for key in sorted(set(data) - known_top):
            problems.append(Problem(where(None, key), "is not a sweep key", f"one of {sorted(known_top)}"))
        kwargs: dict[str, Any] = {"source_text": text}
        if "name" in data:
            if isinstance(data["name"], str) and data["name"]:
                kwargs["name"] = data["name"]
            else:
                problems.append(Problem(where(None, "name"), f"is {data['name']!r}", "a non-empty string"))

        grid = data.get("grid")
        if not isinstance(grid, Mapping):
            problems.append(Problem(f"{source} [grid]", "is missing" if grid is None else "is not a table", "a [grid] table with at least phi"))
            grid = {}
        if "zip" in grid:
            value = grid["zip"]
            if isinstance(value, list) and all(isinstance(v, str) for v in value):
                kwargs["zip"] = tuple(value)
            else:
                problems.append(Problem(where("grid", "zip"), f"is {value!r}", 'a list of axis names, e.g. zip = ["phi", "f_r"]'))
        for key in sorted(set(grid) - set(GRID_KEYS) - {"zip"}):
            hint = " (a shared setting goes in [config])" if key in _CONFIG_FIELDS else ""
            problems.append(Problem(where("grid", key), f"is not a grid axis{hint}", f"one of {list(GRID_KEYS)}"))
        for key in GRID_KEYS:
            if key in grid:
                try:
                    kwargs[key] = _axis_values(grid[key], integer=(key == "N"))
                except ValueError as err:
                    problems.append(Problem(where("grid", key), str(err), "a number, a list of numbers or {start, stop, num[, spacing]}"))

        replicas = data.get("replicas", {})
        if not isinstance(replicas, Mapping):
            problems.append(Problem(where(None, "replicas"), "is not a table", "[replicas] with count and base_seed, or seeds"))
            replicas = {}
        for key in sorted(set(replicas) - {"count", "base_seed", "seeds"}):
            problems.append(Problem(where("replicas", key), "is not a replicas key", "count, base_seed or seeds"))
        for key, target in (("count", "replicas"), ("base_seed", "base_seed")):
            if key in replicas:
                value = replicas[key]
                if isinstance(value, bool) or not isinstance(value, int):
                    problems.append(Problem(where("replicas", key), f"is {value!r}", "an integer"))
                else:
                    kwargs[target] = value
        if "seeds" in replicas:
            seeds = replicas["seeds"]
            if not isinstance(seeds, list) or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
                problems.append(Problem(where("replicas", "seeds"), f"is {seeds!r}", "a list of integers"))
            else:
                kwargs["seeds"] = tuple(seeds)
                if "count" in replicas and replicas["count"] != len(seeds):
                    problems.append(Problem(where("replicas", "count"), f"is {replicas['count']} but {len(seeds)} seeds are given", "count = len(seeds), or leave count out"))

        settings = data.get("config", {})
        if not isinstance(settings, Mapping):
            problems.append(Problem(where(None, "config"), "is not a table", "[config] with SimulationConfig settings"))
            settings = {}
        kwargs["settings"] = dict(settings)
        kwargs.setdefault("phi", ())

        try:
            sweep = cls(**kwargs)
        except SweepError as err:
            # Re-attach the lines: the dataclass checks know the keys, the file knows where they are.
            known = {p.where for p in problems}
            problems += [q for q in (_relocate(p, where) for p in err.problems) if q.where not in known]
            raise SweepError(source, problems) from None
        if problems:
            raise SweepError(source, problems)
        return sweep

    def to_toml(self) -> str:
        """The sweep as TOML text (the original text when it was read from a file)."""
        if self.source_text is not None:
            return self.source_text
        lines = [f"name = {_toml_value(self.name)}", "", "[grid]"]
        for key in GRID_KEYS:
            value = getattr(self, key)
            if value is not None:
                lines.append(f"{key} = {_toml_value(list(value))}")
        if self.zip:
            lines.append("zip = [" + ", ".join(f'"{k}"' for k in self.zip) + "]")
        lines += ["", "[replicas]"]
        if self.seeds is not None:
            lines.append(f"seeds = {_toml_value(list(self.seeds))}")
        else:
            lines += [f"count = {self.replicas}", f"base_seed = {self.base_seed}"]
        lines += ["", "[config]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in sorted(self.settings.items()) if v is not None]
        return "\n".join(lines) + "\n"

    # -- validation ------------------------------------------------------------------------
    def problems(self) -> list[Problem]:
        """Every problem of this sweep (empty if it is valid); ``where`` names the key."""
        out: list[Problem] = []
        if not self.phi:
            out.append(Problem("[grid] phi", "is empty", "at least one volume fraction"))
        for a, b in (("f_r", "gamma_dot_star"), ("f_a", "sigma_a_star")):
            if getattr(self, a) is not None and getattr(self, b) is not None:
                out.append(Problem(f"[grid] {a} / {b}", "both are given", f"{a} or {b}, not both"))
        for key in GRID_KEYS:
            value = getattr(self, key)
            if value is None:
                continue
            if len(value) == 0:
                out.append(Problem(f"[grid] {key}", "is empty", "at least one value"))
            if len(set(value)) != len(value) and key not in self.zip:
                out.append(Problem(f"[grid] {key}", f"repeats values {value}", "distinct values (replicas go in [replicas])"))
            for v in value:
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    out.append(Problem(f"[grid] {key}", f"has {v!r}", "numbers"))
                    break
                if key == "gamma_dot_star" and not v > 0:
                    out.append(Problem("[grid] gamma_dot_star", f"has {v!r}", "values > 0 (inf for f_r = 0)"))
                    break
                if key in ("sigma_a_star", "f_r", "f_a") and not (v >= 0 and math.isfinite(v)):
                    out.append(Problem(f"[grid] {key}", f"has {v!r}", "finite values >= 0"))
                    break
                if key == "N" and (not isinstance(v, int) or v < 2):
                    out.append(Problem("[grid] N", f"has {v!r}", "integers >= 2"))
                    break
        out += self._zip_problems()
        if self.seeds is not None:
            if len(self.seeds) == 0 or len(set(self.seeds)) != len(self.seeds) or any(s < 0 for s in self.seeds):
                out.append(Problem("[replicas] seeds", f"is {list(self.seeds)}", "distinct integers >= 0"))
        elif not (isinstance(self.replicas, int) and self.replicas >= 1):
            out.append(Problem("[replicas] count", f"is {self.replicas!r}", "an integer >= 1"))
        if not (isinstance(self.base_seed, int) and self.base_seed >= 0):
            out.append(Problem("[replicas] base_seed", f"is {self.base_seed!r}", "an integer >= 0"))
        for key in sorted(self.settings):
            if key not in _CONFIG_FIELDS:
                out.append(Problem(f"[config] {key}", "is not a SimulationConfig setting", f"one of {sorted(set(_CONFIG_FIELDS) - _SET_BY_SWEEP)}"))
            elif key in _SET_BY_SWEEP:
                table = "[replicas] (base_seed or seeds)" if key == "seed" else "[grid]"
                out.append(Problem(f"[config] {key}", "is set by the sweep", f"{key} in {table}"))
        if out:
            return out
        # Every state point must make a valid config; report each distinct complaint once.
        seen: dict[str, None] = {}
        for combo in self._combinations():
            try:
                self._config(*combo, seed=self._seed_list()[0])
            except (ConfigError, TypeError) as err:
                text = str(err).replace("invalid simulation configuration:\n  - ", "").replace("\n  - ", "; ")
                seen.setdefault(text, None)
        out += [Problem("state point", text, "settings SimulationConfig accepts") for text in seen]
        return out

    def _zip_problems(self) -> list[Problem]:
        if not self.zip:
            return []
        out = []
        unknown = [k for k in self.zip if k not in GRID_KEYS]
        unset = [k for k in self.zip if k in GRID_KEYS and getattr(self, k) is None and k not in ("N", "strain")]
        if unknown:
            out.append(Problem("[grid] zip", f"names {unknown}, not grid axes", f"names from {list(GRID_KEYS)}"))
        if unset:
            out.append(Problem("[grid] zip", f"names {unset}, which the grid does not set", "axes given in [grid]"))
        if len(set(self.zip)) != len(self.zip) or len(self.zip) < 2:
            out.append(Problem("[grid] zip", f"is {list(self.zip)}", "two or more distinct axis names"))
        if out:
            return out
        lengths = {k: len(getattr(self, k)) for k in self.zip}
        if len(set(lengths.values())) != 1:
            out.append(Problem("[grid] zip", f"pairs axes of different lengths {lengths}", "axes of equal length"))
        else:
            pairs = list(zip(*(getattr(self, k) for k in self.zip)))
            if len(set(pairs)) != len(pairs):
                out.append(Problem("[grid] zip", f"repeats combinations of {list(self.zip)}", "distinct combinations (replicas go in [replicas])"))
        return out

    # -- the state points ------------------------------------------------------------------
    def _seed_list(self) -> tuple[int, ...]:
        return self.seeds if self.seeds is not None else tuple(self.base_seed + r for r in range(self.replicas))

    def _combinations(self) -> Iterator[tuple]:
        """(phi, rate, activity, N, strain) tuples: the product of the axes, zipped ones together."""
        rate_key = "gamma_dot_star" if self.gamma_dot_star is not None else ("f_r" if self.f_r is not None else None)
        activity_key = "sigma_a_star" if self.sigma_a_star is not None else ("f_a" if self.f_a is not None else None)
        keys = ("phi", rate_key, activity_key, "N", "strain")
        # Neither rate axis: the config default f_r (None); neither activity axis: passive.
        axes = [self.phi, getattr(self, rate_key) if rate_key else (None,),
                getattr(self, activity_key) if activity_key else (0.0,), self.N, self.strain]
        zipped = [i for i, k in enumerate(keys) if k is not None and k in self.zip]
        if not zipped:
            return itertools.product(*axes)
        # One combined axis at the place of the first zipped one; the others drop out.
        combined = list(zip(*(axes[i] for i in zipped)))
        factors = [combined if i == zipped[0] else axes[i] for i in range(len(keys)) if i == zipped[0] or i not in zipped]

        def expand():
            for combo in itertools.product(*factors):
                values: list[Any] = [None] * len(keys)
                j = 0
                for i in range(len(keys)):
                    if i == zipped[0]:
                        for z, value in zip(zipped, combo[j]):
                            values[z] = value
                        j += 1
                    elif i not in zipped:
                        values[i] = combo[j]
                        j += 1
                yield tuple(values)

        return expand()

    def _config(self, phi, rate, activity, N, strain, *, seed: int) -> SimulationConfig:
        kwargs = {k: v for k, v in self.settings.items()}
        kwargs.update(phi=float(phi), N=int(N), strain=float(strain), seed=int(seed))
        kwargs = _normalise_numbers(kwargs)
        config = SimulationConfig(**kwargs)
        if self.gamma_dot_star is not None:
            config = SimulationConfig.from_gamma_dot_star(float(rate), **config.to_dict())
        elif rate is not None:
            config = config.replace(f_r=float(rate))
        if self.sigma_a_star is not None:
            config = SimulationConfig.from_sigma_a_star(float(activity), **config.to_dict())
        else:
            config = config.replace(f_a=float(activity))
        return config

    def state_points(self) -> list[StatePoint]:
        """The Cartesian product of the axes, replica fastest, each with its config and id."""
        points = []
        seeds = self._seed_list()
        for combo in self._combinations():
            for replica, seed in enumerate(seeds):
                config = self._config(*combo, seed=seed)
                points.append(StatePoint(len(points), point_id(config, replica), replica, config))
        return points


def _axis_values(value: Any, *, integer: bool = False) -> tuple:
    """A grid axis from a scalar, a list or a {start, stop, num, spacing} table."""
    if isinstance(value, Mapping):
        unknown = set(value) - {"start", "stop", "num", "spacing"}
        if unknown or not {"start", "stop", "num"} <= set(value):
            raise ValueError(f"is the table {dict(value)}")
        spacing = value.get("spacing", "linear")
        num = value["num"]
        if not isinstance(num, int) or num < 1:
            raise ValueError(f"has num = {num!r} (expected an integer >= 1)")
        start, stop = float(value["start"]), float(value["stop"])
        if spacing == "linear":
            values = np.linspace(start, stop, num)
        elif spacing == "log":
            if start <= 0 or stop <= 0:
                raise ValueError(f"has log spacing from {start} to {stop} (expected positive ends)")
            values = np.geomspace(start, stop, num)
        else:
            raise ValueError(f"has spacing = {spacing!r} (expected 'linear' or 'log')")
        # Round-trip through repr-stable floats so ids do not depend on accumulated rounding.
        values = [float(f"{v:.12g}") for v in values]
        return tuple(int(round(v)) for v in values) if integer else tuple(values)
    items = value if isinstance(value, list) else [value]
    for v in items:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"has {v!r}")
        if integer and not (isinstance(v, int) or float(v).is_integer()):
            raise ValueError(f"has {v!r} (expected integers)")
    return tuple(int(v) for v in items) if integer else tuple(float(v) for v in items)


def _locate(text: str | None, table: str | None, key: str) -> int | None:
    """1-based line of ``key = ...`` inside ``[table]`` (None: top level) of a TOML text."""
    if not text:
        return None
    current = None
    pattern = re.compile(rf"^\s*(?:{re.escape(key)}|\"{re.escape(key)}\")\s*=")
    for number, line in enumerate(text.splitlines(), start=1):
        header = re.match(r"^\s*\[\s*([^\]]+?)\s*\]", line)
        if header:
            current = header.group(1)
            if table is None and current == key:
                return number
            continue
        if current == table and pattern.match(line):
            return number
    return None


def _relocate(problem: Problem, where: Callable[[str | None, str], str]) -> Problem:
    match = re.match(r"^\[(\w+)\] (\w+)$", problem.where)
    if match:
        return Problem(where(match.group(1), match.group(2)), problem.what, problem.expected)
    return problem


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        if math.isnan(value):
            return "nan"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


# ---------------------------------------------------------------------------------------------
# State-point ids
# ---------------------------------------------------------------------------------------------

def _normalise_numbers(d: Mapping[str, Any]) -> dict[str, Any]:
    """Integers given for float fields become floats, so ``strain = 1`` and ``1.0`` are one point."""
    out = {}
    for key, value in d.items():
        spec = _CONFIG_FIELDS.get(key)
        if spec is not None and "float" in str(spec.type) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        out[key] = value
    return out


def _json_float(x: float) -> float | str:
    return x if math.isfinite(x) else ("inf" if x > 0 else ("-inf" if x < 0 else "nan"))


def _canonical_config(config: SimulationConfig) -> dict[str, Any]:
    return {k: (_json_float(v) if isinstance(v, float) else v) for k, v in _normalise_numbers(config.to_dict()).items()}


def point_id(config: SimulationConfig, replica: int) -> str:
    """The id of a state point: the first 16 hex digits of sha256 of its canonical JSON.

    The JSON holds every field of ``config`` (seed included; integers given for float fields
    count as floats) and the replica index, with sorted keys and no whitespace, so the id does
    not depend on Python's hash seed, the dict order or the grid the point came from.
    """
    payload = {"config": _canonical_config(config), "replica": int(replica)}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:ID_LENGTH]


# ---------------------------------------------------------------------------------------------
# Per-point files
# ---------------------------------------------------------------------------------------------

def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    atomic_write_bytes(path, (json.dumps(data, indent=1, sort_keys=True) + "\n").encode())


def read_status(point_dir: str | os.PathLike) -> dict[str, Any]:
    """The point's status.json, or ``{"state": "pending"}`` if it has none (or it is unreadable)."""
    path = Path(point_dir) / STATUS_FILE
    try:
        status = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return {"state": "pending"}
    return status if status.get("state") in STATES else {"state": "pending"}


def _run_is_valid(path: Path) -> bool:
    if not path.exists():
        return False
    try:
        read_dataset(path, kind=RUN.name)
    except Exception:  # any unreadable or invalid file counts as not finished
        return False
    return True


def _is_finished(point_dir: Path, status: Mapping[str, Any] | None = None) -> bool:
    """Whether the point has a complete, valid run.nc.

    Fast path: status.json says done and recorded the size and mtime of the run.nc it wrote, and
    the file still has them (run.nc is written atomically before the status, so such a file is
    complete). Otherwise the file is read and validated against the RUN schema.
    """
    run = point_dir / RUN_FILE
    try:
        stat = run.stat()
    except FileNotFoundError:
        return False
    status = read_status(point_dir) if status is None else status
    if status.get("state") == "done" and status.get("run_bytes") == stat.st_size and status.get("run_mtime_ns") == stat.st_mtime_ns:
        return True
    return _run_is_valid(run)


def point_state(out_dir: str | os.PathLike, point: StatePoint) -> str:
    """``done`` (valid run.nc), ``failed``, ``checkpointed`` (can resume) or ``pending``."""
    point_dir = Path(out_dir) / POINTS_DIR / point.id
    if _is_finished(point_dir):
        return "done"
    if read_status(point_dir)["state"] == "failed":
        return "failed"
    if (point_dir / CHECKPOINT_FILE).exists():
        return "checkpointed"
    return "pending"


@dataclass(frozen=True)
class PointTask:
    """What a worker needs to run one point (picklable)."""

    point: StatePoint
    point_dir: str
    runner: Callable[..., Any]
    progress: bool = False
    threads: int = 1


@dataclass(frozen=True)
class PointOutcome:
    """The result of one point of a sweep run.

    Attributes
    ----------
    index, id : int, str
        The state point.
    state : {"done", "failed", "skipped", "busy"}
        ``skipped``: already done before this run; ``busy``: another process holds the point.
    resumed : bool
        The runner was given an existing checkpoint.
    error : str
        The error text of a failed point (empty otherwise).
    elapsed : float
        Wall time of the run in seconds (0 if it did not run).
    """

    index: int
    id: str
    state: str
    resumed: bool = False
    error: str = ""
    elapsed: float = 0.0


@contextlib.contextmanager
def _point_lock(point_dir: Path) -> Iterator[bool]:
    """Hold an exclusive flock on the point while running it; yields False if someone else holds it.

    The kernel drops the lock when its holder dies (even by SIGKILL), so a killed sweep never
    leaves a point locked. Two sweeps (or two Slurm tasks) on the same directory cannot run one
    point twice.
    """
    try:
        import fcntl
    except ImportError:  # not POSIX: no locking, points are still written atomically
        yield True
        return
    fd = os.open(point_dir / LOCK_FILE, os.O_CREAT | os.O_RDWR, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def run_point(task: PointTask) -> PointOutcome:
    """Run one state point in the current process and write its files. The sweep's worker.

    Exceptions of the runner are recorded in status.json (state "failed", error text and
    traceback) and returned as a failed outcome, so one bad point never stops a sweep.
    """
    point, point_dir = task.point, Path(task.point_dir)
    point_dir.mkdir(parents=True, exist_ok=True)
    run_path, checkpoint = point_dir / RUN_FILE, point_dir / CHECKPOINT_FILE
    with _point_lock(point_dir) as locked:
        if not locked:
            return PointOutcome(point.index, point.id, "busy")
        previous = read_status(point_dir)
        if _is_finished(point_dir, previous):
            return PointOutcome(point.index, point.id, "skipped")
        resumed = checkpoint.exists()
        status = {
            "state": "running", "id": point.id, "index": point.index, "replica": point.replica,
            "attempts": int(previous.get("attempts", 0)) + 1, "started": _now(),
            "host": socket.gethostname(), "pid": os.getpid(), "resumed": resumed,
            "runner": runner_name(task.runner),
        }
        _write_json(point_dir / STATUS_FILE, status)
        start = time.perf_counter()
        try:
            # runners without a threads parameter keep working at the default of one thread
            options = {"threads": task.threads} if task.threads != 1 else {}
            ds = task.runner(point.config, checkpoint_path=checkpoint, progress=task.progress, **options)
            ds = ds.assign_attrs(point_id=point.id, replica=point.replica)
            write_dataset(ds, run_path)
        except Exception as err:  # recorded, not raised: the other points go on
            elapsed = time.perf_counter() - start
            text = f"{type(err).__name__}: {err}"
            status.update(state="failed", finished=_now(), elapsed_s=elapsed, error=text, traceback=traceback.format_exc())
            _write_json(point_dir / STATUS_FILE, status)
            return PointOutcome(point.index, point.id, "failed", resumed, text, elapsed)
        elapsed = time.perf_counter() - start
        checkpoint.unlink(missing_ok=True)
        stat = run_path.stat()
        status.update(state="done", finished=_now(), elapsed_s=elapsed, run_bytes=stat.st_size, run_mtime_ns=stat.st_mtime_ns)
        _write_json(point_dir / STATUS_FILE, status)
        return PointOutcome(point.index, point.id, "done", resumed, "", elapsed)


# ---------------------------------------------------------------------------------------------
# Runners
# ---------------------------------------------------------------------------------------------

def default_runner() -> Callable[..., Any]:
    """:func:`simulator.simulate`, imported when first needed."""
    import simulator

    try:
        return simulator.simulate
    except AttributeError:
        raise RuntimeError("simulator.simulate is not available in this installation; pass a runner") from None


def runner_name(runner: Callable[..., Any]) -> str:
    """``module:qualname`` of a runner (what :func:`load_runner` reads back)."""
    return f"{getattr(runner, '__module__', '?')}:{getattr(runner, '__qualname__', repr(runner))}"


def load_runner(spec: str) -> Callable[..., Any]:
    """The runner named ``module:function`` (e.g. ``simulator:simulate``)."""
    module, sep, name = spec.partition(":")
    if not sep or not module or not name:
        raise ValueError(f"runner {spec!r}: expected 'module:function', e.g. 'simulator:simulate'")
    obj: Any = importlib.import_module(module)
    for part in name.split("."):
        obj = getattr(obj, part)
    if not callable(obj):
        raise ValueError(f"runner {spec!r} is not callable")
    return obj


def _warm_up(runner: Callable[..., Any], config: SimulationConfig) -> None:
    """Compile the runner's kernels once in this process, before forking the pool's workers.

    A runner may offer ``runner.warm_up()``. For :func:`simulator.simulate` (whose numba kernels
    compile on first call, or load from numba's disk cache) a tiny run of the first point's
    settings with few particles and one sample of strain does it. Forked workers inherit the
    compiled code. Failures are ignored: warming up only saves time.
    """
    hook = getattr(runner, "warm_up", None)
    try:
        if callable(hook):
            hook()
        elif runner_name(runner) == "simulator.run:simulate":
            runner(config.replace(N=min(config.N, 40), strain=config.sample_every, checkpoint_every=config.sample_every),
                   checkpoint_path=None, progress=False)
    except Exception:  # a warm-up problem shows up again, with its message, in the real runs
        pass


def _takes_threads(runner: Callable[..., Any]) -> bool:
    """Whether ``runner`` accepts a ``threads`` keyword (a runner without a signature is given the benefit of the doubt)."""
    try:
        parameters = inspect.signature(runner).parameters.values()
    except (TypeError, ValueError):
        return True
    return any(p.name == "threads" or p.kind is p.VAR_KEYWORD for p in parameters)


def _check_threads_option(runner: Callable[..., Any], threads: int) -> int:
    """``threads`` as an int >= 1; a runner must take a ``threads`` argument for more than one.

    The upper bound (the cores numba sees) is checked where the point runs, which may be another machine.
    """
    threads = check_threads(threads, local=False)
    if threads > 1 and not _takes_threads(runner):
        raise ValueError(f"threads = {threads}: the runner {runner_name(runner)} takes no threads argument; "
                         "run it with threads = 1 (--threads 1)")
    return threads


# ---------------------------------------------------------------------------------------------
# The sweep directory
# ---------------------------------------------------------------------------------------------

def prepare_sweep_dir(sweep: Sweep, out_dir: str | os.PathLike, runner: Callable[..., Any] | None = None) -> list[StatePoint]:
    """Create out_dir with sweep.toml, manifest.json and a status file per new point.

    Existing point directories are kept: ids are content hashes, so a changed sweep reuses the
    points it shares with the old one.
    """
    out = Path(out_dir)
    (out / POINTS_DIR).mkdir(parents=True, exist_ok=True)
    points = sweep.state_points()
    atomic_write_bytes(out / SWEEP_FILE, sweep.to_toml().encode())
    manifest = {
        "name": sweep.name, "sweep_file": SWEEP_FILE, "n_points": len(points),
        "runner": runner_name(runner) if runner is not None else "simulator:simulate",
        "points": [p.describe() for p in points],
    }
    _write_json(out / MANIFEST_FILE, manifest)
    for p in points:
        point_dir = out / POINTS_DIR / p.id
        point_dir.mkdir(exist_ok=True)
        if not (point_dir / STATUS_FILE).exists():
            _write_json(point_dir / STATUS_FILE, {"state": "pending", "id": p.id, "index": p.index, "replica": p.replica, "attempts": 0})
    return points


def read_manifest(out_dir: str | os.PathLike) -> dict[str, Any]:
    """The manifest of a sweep directory."""
    path = Path(out_dir) / MANIFEST_FILE
    if not path.exists():
        raise FileNotFoundError(f"{out_dir} is not a sweep directory: no {MANIFEST_FILE}")
    return json.loads(path.read_text())


def sweep_status(out_dir: str | os.PathLike) -> dict[str, list[int]]:
    """Point indices of a sweep directory by state (done, failed, checkpointed, pending, running)."""
    manifest = read_manifest(out_dir)
    out: dict[str, list[int]] = {}
    for entry in manifest["points"]:
        point_dir = Path(out_dir) / entry["path"]
        status = read_status(point_dir)
        if _is_finished(point_dir, status):
            state = "done"
        else:
            state = status["state"]
            if state != "failed" and (point_dir / CHECKPOINT_FILE).exists():
                state = "checkpointed"
            elif state == "done":  # status says done but the file is gone or broken
                state = "pending"
        out.setdefault(state, []).append(entry["index"])
    return out


def _select(points: Sequence[StatePoint], only: Iterable[int | str] | None) -> list[StatePoint]:
    if only is None:
        return list(points)
    by_index = {p.index: p for p in points}
    by_id = {p.id: p for p in points}
    chosen, unknown = [], []
    for key in only:
        text = str(key).strip()
        if text.isdigit() and int(text) in by_index:
            chosen.append(by_index[int(text)])
        elif text in by_id:
            chosen.append(by_id[text])
        else:
            unknown.append(text)
    if unknown:
        raise ValueError(f"--only {', '.join(unknown)}: no such state point (indices 0..{len(points) - 1} or ids from manifest.json)")
    return chosen


# ---------------------------------------------------------------------------------------------
# Running
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SweepReport:
    """What a call of :func:`run_sweep` did.

    Attributes
    ----------
    out_dir : Path
    outcomes : tuple of PointOutcome
        One per selected point, in index order.
    """

    out_dir: Path
    outcomes: tuple[PointOutcome, ...]

    def _with(self, state: str) -> list[PointOutcome]:
        return [o for o in self.outcomes if o.state == state]

    @property
    def done(self) -> list[PointOutcome]:
        """Points run to completion in this call."""
        return self._with("done")

    @property
    def skipped(self) -> list[PointOutcome]:
        """Points that were already finished."""
        return self._with("skipped")

    @property
    def failed(self) -> list[PointOutcome]:
        """Points that failed (in this call, or earlier and not retried)."""
        return self._with("failed")

    @property
    def busy(self) -> list[PointOutcome]:
        """Points another process was running."""
        return self._with("busy")

    @property
    def resumed(self) -> list[PointOutcome]:
        """Points that continued from a checkpoint."""
        return [o for o in self.outcomes if o.resumed]

    @property
    def ok(self) -> bool:
        """Every selected point is finished."""
        return all(o.state in ("done", "skipped") for o in self.outcomes)

    def summary(self) -> str:
        text = (f"{len(self.outcomes)} point(s): {len(self.done)} run, {len(self.skipped)} already done, "
                f"{len(self.failed)} failed, {len(self.busy)} busy elsewhere, {len(self.resumed)} resumed from a checkpoint")
        for o in self.failed:
            text += f"\n  failed: point {o.index} ({o.id}): {o.error.splitlines()[0] if o.error else '?'}"
        return text


def run_sweep(
    sweep: Sweep,
    out_dir: str | os.PathLike,
    executor: cf.Executor | None = None,
    runner: Callable[..., Any] | None = None,
    progress: bool = True,
    *,
    max_workers: int | None = None,
    retry_failed: bool = False,
    only: Iterable[int | str] | None = None,
    threads: int = 1,
) -> SweepReport:
    """Run (or finish) every state point of a sweep.

    Parameters
    ----------
    sweep : Sweep
    out_dir : path-like
        The sweep directory (created; an existing one is resumed).
    executor : concurrent.futures.Executor, optional
        Where the points run (a dask ``Client.get_executor()`` works too). Default: a local
        process pool of ``max_workers`` workers, or this process when ``max_workers == 1``.
    runner : callable, optional
        ``runner(config, *, checkpoint_path, progress) -> RUN dataset``; top-level and picklable.
        Default :func:`simulator.simulate`.
    progress : bool
        A progress bar over the points (and the runner's own bar when running in-process).
    max_workers : int, optional
        Workers of the default pool (default: the number of CPUs).
    retry_failed : bool
        Run points that failed before again (default: keep them failed and report them).
    only : iterable of int or str, optional
        Run only these state points (indices or ids).
    threads : int
        Numba threads of each point (default 1), passed to the runner as ``threads=`` when > 1.
        ``max_workers`` × ``threads`` should not exceed the cores. The runs are the same bit for
        bit with any number, and ids do not depend on it.

    Returns
    -------
    SweepReport
    """
    from tqdm.auto import tqdm

    runner = runner or default_runner()
    threads = _check_threads_option(runner, threads)
    out = Path(out_dir)
    points = prepare_sweep_dir(sweep, out, runner)
    selected = _select(points, only)
    outcomes: dict[int, PointOutcome] = {}
    todo: list[StatePoint] = []
    for p in selected:
        state = point_state(out, p)
        if state == "done":
            outcomes[p.index] = PointOutcome(p.index, p.id, "skipped")
        elif state == "failed" and not retry_failed:
            error = read_status(out / POINTS_DIR / p.id).get("error", "")
            outcomes[p.index] = PointOutcome(p.index, p.id, "failed", error=f"(earlier run; retry with retry_failed) {error}")
        else:
            todo.append(p)

    def tasks(serial: bool) -> Iterator[PointTask]:
        for p in todo:
            yield PointTask(p, str(out / POINTS_DIR / p.id), runner, progress=serial and progress and len(todo) == 1,
                            threads=threads)

    if todo:
        bar = tqdm(total=len(selected), initial=len(selected) - len(todo), desc=f"sweep {sweep.name}", unit="point", disable=not progress)
        try:
            serial = executor is None and (max_workers == 1 or len(todo) == 1)
            if serial:
                for task in tasks(True):
                    outcome = run_point(task)
                    outcomes[outcome.index] = outcome
                    bar.update()
            else:
                own = executor is None
                if own:
                    _warm_up(runner, todo[0].config)
                    workers = max_workers or os.cpu_count() or 1
                    # Forked workers start with the compiled kernels. Threaded ones are spawned: numba's
                    # OpenMP threads do not survive a fork of a process that has used them (simulator.threads).
                    fork = sys.platform.startswith("linux") and threads == 1
                    context = multiprocessing.get_context("fork" if fork else "spawn")
                    executor = cf.ProcessPoolExecutor(workers, mp_context=context)
                interrupted = False
                try:
                    futures = {executor.submit(run_point, task): task.point for task in tasks(False)}
                    for future in cf.as_completed(futures):
                        p = futures[future]
                        try:
                            outcome = future.result()
                        except Exception as err:  # the worker itself died (killed, out of memory, unpicklable)
                            outcome = _record_lost_worker(out / POINTS_DIR / p.id, p, err)
                        outcomes[p.index] = outcome
                        bar.update()
                        if outcome.state == "failed":
                            bar.write(f"point {p.index} ({p.id}) failed: {outcome.error.splitlines()[0] if outcome.error else '?'}")
                except KeyboardInterrupt:
                    # Ctrl-C reaches the workers too (same process group); their points keep
                    # status "running" and their checkpoints, so the next run resumes them.
                    interrupted = True
                    raise
                finally:
                    if own:
                        executor.shutdown(wait=not interrupted, cancel_futures=True)
        finally:
            bar.close()
    return SweepReport(out, tuple(outcomes[p.index] for p in selected))


def _record_lost_worker(point_dir: Path, point: StatePoint, err: BaseException) -> PointOutcome:
    status = read_status(point_dir)
    if _is_finished(point_dir, status):  # the worker died after finishing its point
        return PointOutcome(point.index, point.id, "done")
    text = f"{type(err).__name__}: {err}"
    status.update(state="failed", id=point.id, index=point.index, finished=_now(), error=text,
                  traceback="".join(traceback.format_exception(err)))
    _write_json(point_dir / STATUS_FILE, status)
    return PointOutcome(point.index, point.id, "failed", error=text)


@contextlib.contextmanager
def dask_executor(
    scheduler: str | None = None,
    *,
    local_cluster: bool = False,
    n_workers: int | None = None,
    processes: bool = True,
    jobqueue: Mapping[str, Any] | None = None,
) -> Iterator[cf.Executor]:
    """A concurrent.futures executor backed by dask.distributed (imported only here).

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``).
    local_cluster : bool
        Start a LocalCluster of ``n_workers`` single-threaded workers (threads if not ``processes``).
    n_workers : int, optional
        Workers of a LocalCluster, or jobs of a jobqueue cluster.
    processes : bool
        LocalCluster workers are processes (default) or threads of this process.
    jobqueue : mapping, optional
        ``{"kind": "slurm" | "pbs", **cluster_kwargs}`` for a dask-jobqueue cluster
        (``cores``, ``memory``, ``walltime``, ``queue``…); needs the ``dask-jobqueue`` package.

    Yields
    ------
    concurrent.futures.Executor
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise RuntimeError("dask.distributed is not installed: pip install 'scalingrheo[distributed]'") from None
    choices = sum([scheduler is not None, local_cluster, jobqueue is not None])
    if choices != 1:
        raise ValueError("give exactly one of a scheduler address, local_cluster=True or a jobqueue configuration")
    cluster = None
    if local_cluster:
        cluster = LocalCluster(n_workers=n_workers or (os.cpu_count() or 1), threads_per_worker=1, processes=processes, dashboard_address=None)
    elif jobqueue is not None:
        cluster = jobqueue_cluster(jobqueue)
        cluster.scale(jobs=n_workers or 1)
    client = Client(cluster if cluster is not None else scheduler)
    try:
        yield client.get_executor()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def jobqueue_cluster(jobqueue: Mapping[str, Any]):
    """A dask-jobqueue cluster (not yet scaled) from ``{"kind": "slurm" | "pbs", **cluster_kwargs}``.

    ``cluster_kwargs`` go to ``SLURMCluster``/``PBSCluster`` (``cores``, ``memory``,
    ``walltime``, ``queue``...); ``cluster.job_script()`` shows the batch script its jobs will use.
    """
    options = dict(jobqueue)
    kind = options.pop("kind", "slurm")
    classes = {"slurm": "SLURMCluster", "pbs": "PBSCluster"}
    if kind not in classes:
        raise ValueError(f"jobqueue kind {kind!r}: expected one of {sorted(classes)}")
    try:
        import dask_jobqueue
    except ImportError:
        raise RuntimeError("dask-jobqueue is not installed: pip install 'scalingrheo[distributed]'") from None
    options.setdefault("scheduler_options", {"dashboard_address": None})
    return getattr(dask_jobqueue, classes[kind])(**options)


# ---------------------------------------------------------------------------------------------
# Slurm
# ---------------------------------------------------------------------------------------------

def slurm_script(
    sweep: Sweep,
    out_dir: str | os.PathLike,
    *,
    partition: str | None = None,
    time_limit: str = "24:00:00",
    cpus_per_task: int = 1,
    mem: str | None = None,
    account: str | None = None,
    max_concurrent: int | None = None,
    retry_failed: bool = False,
    runner: str | None = None,
    command: str = "scalingrheo",
    setup: Sequence[str] = (),
) -> str:
    """A Slurm job-array script with one task per unfinished state point.

    The sweep directory is prepared (sweep.toml, manifest, statuses) so that every task reads the
    same copy. Task k runs ``scalingrheo sweep OUT/sweep.toml -o OUT --only INDEX --workers 1`` for
    the k-th unfinished point (with ``--threads`` = ``cpus_per_task`` when that is more than one and
    the runner takes threads); a resubmitted script picks up what is still missing.

    Parameters
    ----------
    sweep : Sweep
    out_dir : path-like
    partition, account : str, optional
        ``#SBATCH --partition`` / ``--account``.
    time_limit : str
        ``#SBATCH --time`` per task (a point), ``HH:MM:SS`` or ``D-HH:MM:SS``.
    cpus_per_task : int
        Cores per point: the numba threads of its run (``--threads``).
    mem : str, optional
        ``#SBATCH --mem`` (``4G``).
    max_concurrent : int, optional
        At most this many tasks at once (``--array=0-K%M``).
    retry_failed : bool
        Include failed points (and pass ``--retry-failed``).
    runner : str, optional
        ``module:function`` to pass as ``--runner``.
    command : str
        How to call the CLI on the nodes (default ``scalingrheo``; any shell words, e.g. a venv's
        ``/path/to/venv/bin/scalingrheo``).
    setup : sequence of str
        Shell lines run before the command (``module load …``, ``source venv/bin/activate``).

    Returns
    -------
    str
        The script text.
    """
    out = Path(out_dir).resolve()
    loaded = load_runner(runner) if runner else None
    points = prepare_sweep_dir(sweep, out, loaded)
    (out / "slurm").mkdir(exist_ok=True)  # Slurm opens --output before the script runs
    wanted = ("pending", "checkpointed") + (("failed",) if retry_failed else ())
    todo = [p.index for p in points if point_state(out, p) in wanted]
    if not todo:
        raise ValueError(f"every state point of {out} is done{'' if retry_failed else ' or failed (use retry_failed to rerun failures)'}: nothing to submit")
    array = f"0-{len(todo) - 1}" + (f"%{max_concurrent}" if max_concurrent else "")
    lines = [
        "#!/bin/bash",
        f"#SBATCH --job-name={re.sub(r'[^A-Za-z0-9_.-]', '_', sweep.name)}",
        f"#SBATCH --array={array}",
        "#SBATCH --ntasks=1",
        f"#SBATCH --cpus-per-task={cpus_per_task}",
        f"#SBATCH --time={time_limit}",
        f"#SBATCH --output={out}/slurm/%A_%a.out",
    ]
    if partition:
        lines.append(f"#SBATCH --partition={partition}")
    if account:
        lines.append(f"#SBATCH --account={account}")
    if mem:
        lines.append(f"#SBATCH --mem={mem}")
    cmd = [*shlex.split(command), "sweep", str(out / SWEEP_FILE), "-o", str(out), "--only", '"${POINTS[$SLURM_ARRAY_TASK_ID]}"', "--workers", "1", "--no-progress"]
    if cpus_per_task > 1 and (loaded is None or _takes_threads(loaded)):
        cmd += ["--threads", str(cpus_per_task)]
    if retry_failed:
        cmd.append("--retry-failed")
    if runner:
        cmd += ["--runner", runner]
    quoted = " ".join(c if c.startswith('"$') else shlex.quote(c) for c in cmd)
    lines += [
        "",
        f"# {len(todo)} unfinished state point(s) of sweep {sweep.name!r} ({len(points)} in all); made {_now()}",
        "set -euo pipefail",
        f"mkdir -p {shlex.quote(str(out / 'slurm'))}",
        *setup,
        "export NUMBA_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}",
        f"POINTS=({' '.join(str(i) for i in todo)})",
        quoted,
    ]
    return "\n".join(lines) + "\n"
