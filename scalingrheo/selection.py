"""Which flow-curve points enter the collapse fit, and why the others do not.

A :class:`Selection` is a small, serializable recipe. ``apply(ds)`` returns a boolean mask and a
reason per point (empty where selected), so that every left-out point can be shown and explained
(the collapse-result dataset stores both).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

import numpy as np
import xarray as xr

from data_schema import perturbation_name, stress_name, viscosity_name

#: Keys a user exclusion rule may contain. A rule is a box of points to leave out: every key of
#: the rule must match (AND). ``<name>`` matches equal values (1e-9 for phi, relative 1e-9 for
#: stresses), ``<name>_min`` values >= it, ``<name>_max`` values <= it; ``index`` lists point
#: positions in the dataset; ``source`` and ``replica`` match exactly.
RULE_VARIABLES = ("phi", "sigma_star", "sigma", "sigma_a_star", "perturbation", "eta_r", "eta")

#: Reasons, in the order they are checked (the first that applies is reported).
REASONS = ("invalid", "shear jammed", "not finite", "excluded by rule", "rising branch", "too few points")


def _rule_mask(ds: xr.Dataset, rule: Mapping, number: int) -> np.ndarray:
    n = ds.sizes["point"]
    hit = np.ones(n, dtype=bool)
    if not rule:
        raise ValueError(f"selection rule {number} is empty; give keys such as {{'phi': 0.5}} or {{'index': [3]}}")
    for key, value in rule.items():
        if key == "index":
            idx = np.atleast_1d(np.asarray(value, dtype=int))
            bad = (idx < 0) | (idx >= n)
            if bad.any():
                raise ValueError(f"selection rule {number}: index {idx[bad].tolist()} outside 0..{n - 1}")
            sel = np.zeros(n, dtype=bool)
            sel[idx] = True
            hit &= sel
            continue
        if key in ("source", "replica"):
            if key not in ds:
                raise ValueError(f"selection rule {number}: the dataset has no {key!r} variable")
            hit &= np.isin(ds[key].values, np.atleast_1d(value))
            continue
        name, _, bound = key.rpartition("_") if key.endswith(("_min", "_max")) else (key, "", "")
        if name not in RULE_VARIABLES:
            allowed = ", ".join([*RULE_VARIABLES, *(f"{v}_min" for v in RULE_VARIABLES), *(f"{v}_max" for v in RULE_VARIABLES), "index", "source", "replica"])
            raise ValueError(f"selection rule {number}: unknown key {key!r}; allowed keys: {allowed}")
        if name not in ds:
            raise ValueError(f"selection rule {number}: key {key!r} but the dataset has no {name!r} variable")
        v = np.asarray(ds[name].values, dtype=float)
        with np.errstate(invalid="ignore"):
            if bound == "min":
                hit &= v >= float(value)
            elif bound == "max":
                hit &= v <= float(value)
            else:
                targets = np.atleast_1d(np.asarray(value, dtype=float))
                tol = 1e-9 if name == "phi" else np.where(np.isfinite(targets), 1e-9 * np.abs(targets), 0.0)
                hit &= np.any(np.abs(v[:, None] - targets[None, :]) <= tol, axis=1) | np.isin(v, targets)
    return hit


def scan_labels(ds: xr.Dataset) -> np.ndarray:
    """The perturbation scan each point of a flow-curve set belongs to, as an integer label.

    A scan is the set of points at one phi and replica and one stress condition, at several
    perturbation levels. The stress condition is ``gamma_dot_star`` when the set has it (a
    rate-controlled simulation fixes the rate and *measures* sigma*, which then differs from point
    to point along a scan) and the stress otherwise (rheometer data at a set stress). Labels are
    0, 1, ... in order of first appearance; -1 for points with a NaN key or without a perturbation
    axis.
    """
    n = ds.sizes["point"]
    if perturbation_name(ds) is None:
        return np.full(n, -1, dtype=np.int64)
    phi = np.round(np.asarray(ds["phi"].values, dtype=float), 9)
    control = np.asarray(ds["gamma_dot_star"].values if "gamma_dot_star" in ds else ds[stress_name(ds)].values, dtype=float)
    replica = np.asarray(ds["replica"].values, dtype=float) if "replica" in ds else np.zeros(n)
    keys = np.stack([phi, control, replica], axis=1)
    labels = np.full(n, -1, dtype=np.int64)
    good = ~np.isnan(keys).any(axis=1)
    if good.any():
        _, first, inverse = np.unique(keys[good], axis=0, return_index=True, return_inverse=True)
        rank = np.argsort(np.argsort(first))      # number the scans in order of first appearance
        labels[good] = rank[inverse.reshape(-1)]
    return labels


@dataclass
class Selection:
    """Rules that choose the points of a flow-curve set that the collapse is fitted to.

    Parameters
    ----------
    use_invalid : bool
        Also use points with ``valid = False`` (default False: they are meaningless-but-real
        values such as jammed runs).
    drop_shear_jammed : bool
        Leave out points whose ``flag`` says they are jammed (contains "jam"), even when
        ``use_invalid`` is True.
    monotone_branch : bool
        On each curve of fixed (phi, stress, replica) scanned in the perturbation, keep the points
        where the viscosity stays constant or falls with the perturbation, i.e. up to the
        minimum, as the paper does (docs/model.md section 4); points after the minimum whose
        viscosity exceeds the minimum by more than ``tolerance`` (relative), and all points after
        the first such one, are left out ("rising branch").
    tolerance : float
        Relative tolerance of "constant" for ``monotone_branch`` (0.05 = 5 %, of the order of
        the noise of a simulation point).
    exclude : list of dict
        User rules: each dict describes points to leave out, e.g. ``{"phi": 0.5}``,
        ``{"sigma_star_max": 0.02}`` (all points with sigma* <= 0.02), ``{"phi": 0.56,
        "sigma_a_star_min": 200}`` (keys combine with AND), ``{"index": [3, 17]}``; see
        :data:`RULE_VARIABLES`.
    min_points_per_curve : int
        Volume fractions left with fewer selected points than this are dropped entirely
        ("too few points"). Default 1 keeps every curve; the fit warns about thin curves.

    Notes
    -----
    Points with a non-finite or non-positive stress or viscosity (NaN, inf viscosity, negative
    values) are never selected ("not finite"); ``sigma* = inf`` is a real stress and is kept.
    """

    use_invalid: bool = False
    drop_shear_jammed: bool = True
    monotone_branch: bool = True
    tolerance: float = 0.05
    exclude: list = field(default_factory=list)
    min_points_per_curve: int = 1

    def apply(self, ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray]:
        """Choose the points of ``ds`` to fit.

        Parameters
        ----------
        ds : xarray.Dataset
            A ``flow_curves`` dataset.

        Returns
        -------
        mask : numpy.ndarray of bool
            True where the point is used.
        reasons : numpy.ndarray of str
            Why each point is left out (one of :data:`REASONS`), "" where selected.
        """
        n = ds.sizes["point"]
        reasons = np.full(n, "", dtype=object)

        def mark(where: np.ndarray, why: str) -> None:
            reasons[where & (reasons == "")] = why

        stress = np.asarray(ds[stress_name(ds)].values, dtype=float)
        eta = np.asarray(ds[viscosity_name(ds)].values, dtype=float)
        phi = np.asarray(ds["phi"].values, dtype=float)
        pert = perturbation_name(ds)
        sa = np.asarray(ds[pert].values, dtype=float) if pert else np.zeros(n)
        with np.errstate(invalid="ignore"):
            finite = (np.isfinite(eta) & (eta > 0) & ~np.isnan(stress) & (stress > 0)
                      & np.isfinite(phi) & np.isfinite(sa) & (sa >= 0))
        valid = np.asarray(ds["valid"].values, dtype=bool)
        flags = np.asarray(ds["flag"].values, dtype=str) if "flag" in ds else np.full(n, "")
        jammed = np.char.find(np.char.lower(flags.astype(str)), "jam") >= 0
        if not self.use_invalid:
            mark(~valid, "invalid")
        if self.drop_shear_jammed:
            mark(jammed, "shear jammed")
        mark(~finite, "not finite")
        for number, rule in enumerate(self.exclude):
            mark(_rule_mask(ds, rule, number), "excluded by rule")
        if self.monotone_branch and pert is not None:
            mark(self._rising(scan_labels(ds), sa, eta, reasons == ""), "rising branch")
        if self.min_points_per_curve > 1:
            ok = reasons == ""
            for p in np.unique(phi[ok]):
                on = ok & (np.abs(phi - p) <= 1e-9)
                if on.sum() < self.min_points_per_curve:
                    mark(on, "too few points")
        mask = reasons == ""
        return mask, reasons.astype(str)

    def _rising(self, scans, sa, eta, ok) -> np.ndarray:
        """Points past the minimum of the viscosity along each perturbation scan."""
        rising = np.zeros(sa.size, dtype=bool)
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            return rising
        _, group = np.unique(scans[idx], return_inverse=True)
        group = group.reshape(-1)
        log_tol = np.log1p(self.tolerance)
        sizes = np.bincount(group)
        order = np.argsort(group, kind="stable")
        starts = np.concatenate([[0], np.cumsum(sizes)])
        for g in np.flatnonzero(sizes >= 2):        # a single point is no scan
            members = idx[order[starts[g]:starts[g + 1]]]
            levels, where = np.unique(sa[members], return_inverse=True)
            if levels.size < 2:
                continue
            # duplicated points at one level: the level's mean log viscosity decides
            mean_log = np.bincount(where, weights=np.log(eta[members])) / np.bincount(where)
            i_min = int(np.argmin(mean_log))
            above = np.flatnonzero(mean_log[i_min + 1:] - mean_log[i_min] > log_tol)
            if above.size:
                first = i_min + 1 + above[0]
                rising[members[where >= first]] = True
        return rising

    def to_json(self) -> str:
        """The selection as JSON (stored in the collapse result's ``selection`` attribute)."""
        return json.dumps(asdict(self), default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))

    @classmethod
    def from_json(cls, text: str) -> "Selection":
        """Inverse of :meth:`to_json`."""
        return cls(**json.loads(text))
