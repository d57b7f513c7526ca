"""Synthetic flow curves made from known scaling parameters, for tests, benchmarks and tutorials.

:func:`make_flow_curves` evaluates a :class:`~scalingrheo.models.ScalingModel` on ragged grids
(each volume fraction has its own stresses), adds log-normal noise and an optional systematic
volume-fraction error, and returns a valid ``flow_curves`` dataset. :func:`paper_truth` gives a
realistic model and parameter set built from the values of Bhowmik & Ness.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from datetime import datetime, timezone

import numpy as np
import xarray as xr

from data_schema import FLOW_CURVES
from scalingrheo.models import ScalingModel

#: Frictional jamming point at sigma* = inf, sigma_a* = 0 chosen for :func:`paper_truth` (the
#: literature value for this bidisperse mixture at mu_p = 1 is 0.58-0.59, docs/model.md section 4).
PAPER_PHI_MU = 0.58
#: Isotropic jamming point of :func:`paper_truth` (docs/model.md: phi_J^0 ~ 0.64-0.66).
PAPER_PHI0 = 0.64
#: Paper's C(phi) = 7.51 phi - 2.85, in the paper's own normalization of x.
PAPER_C1, PAPER_C0 = 7.51, -2.85
#: The x_c of the paper's normalization implied by the two choices above:
#: x_c = C_paper(phi_mu)/(phi0 - phi_mu), so that phi_J(inf, 0) = phi_mu.
PAPER_X_C = (PAPER_C1 * PAPER_PHI_MU + PAPER_C0) / (PAPER_PHI0 - PAPER_PHI_MU)
#: Volume fractions studied in the paper (0.50 ... 0.565).
PAPER_PHIS = tuple(np.round(np.arange(0.50, 0.5651, 0.005), 3))


def paper_truth(anisotropy: str = "linear", phis: Sequence[float] | None = None,
                perturbation: str | None = "stretched_exp") -> tuple[ScalingModel, dict[str, float]]:
    """A realistic model and parameter set built from the paper's fitted values.

    Parameters
    ----------
    anisotropy : {"linear", "per_phi"}
        ``"linear"``: C = c1 phi + c0. ``"per_phi"``: the same line evaluated at ``phis`` and
        stored as ``C_0, C_1, ...``.
    phis : sequence of float, optional
        Volume fractions for ``per_phi`` (default :data:`PAPER_PHIS`, 0.50 ... 0.565).
    perturbation : {"stretched_exp", None}
        With or without the active-stress factor g.

    Returns
    -------
    (ScalingModel, dict)
        Crossover "ramaswamy", parameters in the x_c = 1 gauge.

    Notes
    -----
    From the paper: sigma0 = 0.25, beta = 1 (f in sigma*), sigma_a0 = 125, alpha = 3.2,
    delta = 1.48 and C = 7.51 phi - 2.85 in the paper's normalization of x. The paper prints
    neither phi0 nor x_c, so they are chosen here: phi0 = 0.64 (docs/model.md, phi_J^0 ~ 0.64-0.66)
    and x_c such that the frictional jamming point at sigma* = inf is phi_mu = 0.58
    (literature 0.58-0.59), i.e. x_c = C_paper(0.58)/(0.64 - 0.58) = :data:`PAPER_X_C` ~ 25.1.
    Then every phi in 0.50 ... 0.565 is below jamming at every stress (x <= 0.74 at phi = 0.565).
    In the x_c = 1 gauge C is divided by that x_c. The crossover amplitudes are not in the paper:
    F0 = 0.5 gives eta_r ~ 25 at phi = 0.5 in the lubricated (low-stress) state, typical of
    simulations of frictionless spheres; A = 0.25 puts the crossover xi0 = (A/F0)^(1/(delta-2))
    at ~3.8 (x ~ 0.21), inside the range of the data; w = 1 is a smooth crossover.
    """
    if perturbation not in (None, "stretched_exp"):
        raise ValueError(f"perturbation must be 'stretched_exp' or None, got {perturbation!r}")
    params = {"sigma0": 0.25, "beta": 1.0}
    if perturbation == "stretched_exp":
        params.update(sigma_a0=125.0, alpha=3.2)
    params["phi0"] = PAPER_PHI0
    c1, c0 = PAPER_C1 / PAPER_X_C, PAPER_C0 / PAPER_X_C
    if anisotropy == "linear":
        model = ScalingModel("ramaswamy", "linear", perturbation)
        params.update(c1=c1, c0=c0)
    elif anisotropy == "per_phi":
        phis = tuple(float(p) for p in (PAPER_PHIS if phis is None else phis))
        model = ScalingModel("ramaswamy", "per_phi", perturbation, phis=phis)
        params.update({f"C_{i}": c1 * p + c0 for i, p in enumerate(phis)})
    else:
        raise ValueError(f"anisotropy must be 'linear' or 'per_phi', got {anisotropy!r}")
    params.update(F0=0.5, A=0.25, delta=1.48, w=1.0)
    return model, params


def ragged_stress_grid(phis: Sequence[float], n: int, low: float = 1e-3, high: float = 1e2, *,
                       seed: int = 0, include_inf: bool = False) -> list[np.ndarray]:
    """One log-spaced sigma* grid per volume fraction, each shifted and trimmed differently.

    Parameters
    ----------
    phis : sequence of float
        The volume fractions (only their number matters).
    n : int
        Points per grid (before trimming 0-2 points from either end at random).
    low, high : float
        Range of sigma* (dimensionless).
    seed : int
        Random seed of the shifts.
    include_inf : bool
        Append sigma* = inf (no repulsion) to every grid.

    Returns
    -------
    list of numpy.ndarray
    """
    rng = np.random.default_rng(seed)
    grids = []
    step = np.log(high / low) / max(n - 1, 1)
    for _ in phis:
        base = np.log(low) + step * (np.arange(n) + rng.uniform(-0.4, 0.4))
        cut_lo, cut_hi = rng.integers(0, 3, size=2)
        grid = np.exp(base[cut_lo:n - cut_hi])
        if include_inf:
            grid = np.append(grid, np.inf)
        grids.append(grid)
    return grids


def _per_phi_grids(sigma_star, phis: np.ndarray) -> list[np.ndarray]:
    if isinstance(sigma_star, Mapping):
        return [np.asarray(sigma_star[p], dtype=float) for p in phis]
    arr = sigma_star
    if isinstance(arr, np.ndarray) and arr.ndim == 1 and arr.dtype != object:
        return [arr.astype(float)] * len(phis)
    items = list(arr)
    if items and np.ndim(items[0]) == 0:
        return [np.asarray(items, dtype=float)] * len(phis)
    if len(items) != len(phis):
        raise ValueError(f"sigma_star has {len(items)} grids for {len(phis)} volume fractions; give one grid per phi")
    return [np.asarray(g, dtype=float) for g in items]


def make_flow_curves(
    params: Mapping[str, float],
    model: ScalingModel,
    *,
    phis: Sequence[float],
    sigma_star,
    sigma_a_star: Sequence[float] | None = None,
    active_sigma_star: Sequence[float] | float = (7.29,),
    noise: float = 0.04,
    phi_err: float = 0.0,
    seed: int = 0,
    drop_jammed: bool = True,
    active_rise: float | None = None,
    replicas: int = 1,
    stress_scale: float | None = None,
    eta_solvent: float | None = None,
) -> xr.Dataset:
    """Flow curves from known scaling parameters, with realistic noise, as a ``flow_curves`` dataset.

    Parameters
    ----------
    params : mapping
        Parameters of ``model`` (x_c = 1 gauge).
    model : ScalingModel
        The scaling form. For ``per_phi`` its ``phis`` must contain ``phis``.
    phis : sequence of float
        Volume fractions (dimensionless).
    sigma_star : array, sequence of arrays, or mapping phi -> array
        Stresses sigma* (dimensionless; ``inf`` allowed): one grid for all phi, one grid per phi
        (ragged), or a mapping.
    sigma_a_star : sequence of float, optional
        Active stresses sigma_a* for the activity scans. ``None``: no perturbation axis at all (the
        dataset has no ``sigma_a_star`` variable). Otherwise the passive curves get
        sigma_a* = 0 and, at each stress of ``active_sigma_star``, one point per value.
    active_sigma_star : float or sequence of float
        Stresses at which the sigma_a* scans are made (paper: 7.29).
    noise : float
        Relative noise of eta_r: each value is multiplied by exp(noise * N(0, 1)); ``eta_r_err`` is
        set to ``noise * eta_r``.
    phi_err : float
        Standard deviation of a systematic error of each sample's volume fraction: the data of a
        curve are computed at ``phi + N(0, phi_err)`` but reported at the nominal ``phi`` with
        ``phi_err`` recorded (0 means no error and no ``phi_err`` variable).
    seed : int
        Random seed.
    drop_jammed : bool
        Leave out points where the model is jammed (x >= x_c or phi >= phi0). If False they are
        kept with ``valid = False``, ``flag = "shear jammed"`` or ``"isotropically jammed"`` and
        ``eta_r = 1e15``, as a jammed simulation would report them.
    active_rise : float, optional
        If given, the viscosity of the activity scans is multiplied by
        ``1 + (sigma_a*/active_rise)^2``: the rise past the minimum that the paper sees and that
        the collapse does not describe (tests the monotone-branch selection).
    replicas : int
        Independent noisy repeats of every point (``replica`` = 0, 1, ...).
    stress_scale : float, optional
        If given (Pa per unit sigma*), the dataset has ``sigma`` in Pa and ``eta`` in Pa s
        instead of sigma* and eta_r; needs ``eta_solvent``.
    eta_solvent : float, optional
        Solvent viscosity in Pa s (with ``stress_scale``).

    Returns
    -------
    xarray.Dataset
        A valid ``flow_curves`` dataset; points sorted by phi, then sigma_a*, then sigma*.
    """
    rng = np.random.default_rng(seed)
    phis = np.asarray(phis, dtype=float)
    grids = _per_phi_grids(sigma_star, phis)
    active = np.atleast_1d(np.asarray(active_sigma_star, dtype=float))
    true_phi_of = {p: p + (rng.normal(0.0, phi_err) if phi_err > 0 else 0.0) for p in phis}

    rows_phi, rows_sigma, rows_sa = [], [], []
    for p, grid in zip(phis, grids):
        rows_phi.append(np.full(grid.size, p))
        rows_sigma.append(grid)
        rows_sa.append(np.zeros(grid.size))
        if sigma_a_star is not None:
            sa = np.asarray(sigma_a_star, dtype=float)
            sa = sa[sa > 0]
            for s in active:
                rows_phi.append(np.full(sa.size, p))
                rows_sigma.append(np.full(sa.size, s))
                rows_sa.append(sa)
    phi = np.concatenate(rows_phi)
    sigma = np.concatenate(rows_sigma)
    sa = np.concatenate(rows_sa)
    if replicas > 1:
        phi, sigma, sa = (np.tile(a, replicas) for a in (phi, sigma, sa))
    replica = np.repeat(np.arange(replicas), phi.size // replicas)
    order = np.lexsort((sigma, sa, phi))
    phi, sigma, sa, replica = phi[order], sigma[order], sa[order], replica[order]

    true_phi = np.array([true_phi_of[p] for p in phi])
    model_phi = phi if model.anisotropy == "per_phi" else true_phi
    if model.anisotropy == "per_phi":
        # C belongs to the nominal sample; the phi error acts through phi0 - phi only.
        sa_or_none = sa if sigma_a_star is not None else None
        x = np.exp(model.log_f(params, sigma, sa_or_none) + model.log_g(params, sa_or_none))
        x = x * model.C(params, model_phi) / (params["phi0"] - true_phi)
        x = np.where(params["phi0"] - true_phi > 0, x, np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            eta_true = model.F(params, x) / (params["phi0"] - true_phi) ** 2
        eta_true = np.where(params["phi0"] - true_phi > 0, eta_true, np.inf)
    else:
        x = model.x(params, true_phi, sigma, sa if sigma_a_star is not None else None)
        eta_true = model.eta_r(params, true_phi, sigma, sa if sigma_a_star is not None else None)
    if active_rise is not None:
        eta_true = eta_true * (1.0 + (sa / active_rise) ** 2)

    jammed = ~np.isfinite(eta_true)
    eta_r = eta_true * np.exp(noise * rng.standard_normal(phi.size))
    flag = np.where(true_phi >= params["phi0"], "isotropically jammed", np.where(jammed, "shear jammed", ""))
    keep = ~jammed if drop_jammed else np.ones(phi.size, bool)
    eta_r = np.where(jammed, 1e15, eta_r)
    eta_r_err = np.where(jammed, np.nan, noise * eta_r)

    data = {
        "phi": phi[keep],
        "valid": ~jammed[keep],
        "flag": flag[keep],
        "source": np.array([f"synthetic seed {seed}"] * int(keep.sum())),
    }
    if replicas > 1:
        data["replica"] = replica[keep]
    if stress_scale is not None:
        if eta_solvent is None:
            raise ValueError("stress_scale (Pa) needs eta_solvent (Pa s) to express eta in Pa s")
        data["sigma"] = sigma[keep] * stress_scale
        data["eta"] = eta_r[keep] * eta_solvent
        data["eta_err"] = eta_r_err[keep] * eta_solvent
    else:
        data["sigma_star"] = sigma[keep]
        data["eta_r"] = eta_r[keep]
        data["eta_r_err"] = eta_r_err[keep]
    if sigma_a_star is not None:
        data["sigma_a_star"] = sa[keep]
    if phi_err > 0:
        data["phi_err"] = np.full(int(keep.sum()), phi_err)
    provenance = {
        "generator": "scalingrheo.synthetic.make_flow_curves", "model": json.loads(model.to_json()),
        "params": {k: float(v) for k, v in params.items()}, "noise": noise, "phi_err": phi_err, "seed": seed,
        "active_rise": active_rise, "true_phi": {str(p): float(t) for p, t in true_phi_of.items()},
    }
    attrs = {"origin": "scalingrheo.synthetic", "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
             "provenance": json.dumps(provenance)}
    return FLOW_CURVES.build(data, attrs)
