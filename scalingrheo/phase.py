"""Phase diagrams from a scaling collapse: jamming lines and the DST region in the sigma*-phi plane.

Everything follows the scaling form of docs/model.md, in the x_c = 1 gauge (C absorbs the scale):

* the frictional jamming line phi_J(sigma, sigma_a) solves x(phi_J) = x_c, i.e.
  f g C(phi_J) = x_c (phi0 - phi_J). For linear C = c1 phi + c0 this is the closed form
  phi_J = (x_c phi0 - c0 f g)/(x_c + c1 f g) (the paper's Eq. 0); otherwise a vectorized root search
  (regula falsi, :func:`false_position`) in every piece where C/(phi0 - phi) is monotone;
* phi_mu = phi_J(sigma -> inf, sigma_a = 0) (f = g = 1);
* DST where d ln eta_r / d ln sigma > 1 at fixed phi and sigma_a. With eta_r = F(x)/(phi0 - phi)^2,
  d ln eta_r/d ln sigma = (d ln F/d ln x)(d ln f/d ln sigma) and d ln f/d ln sigma = beta
  (sigma0/sigma)^beta = -beta ln f (also with the onset shift sigma0 -> sigma0 + k sigma_a);
  d ln F/d ln x is analytic for every crossover form;
* with the asymptote F = A (x_c - x)^-delta the condition is delta x/(x_c - x) beta (sigma0/sigma)^beta
  > 1. The paper's Eq. 2 carries a minus sign in front (it writes -delta ... df/dsigma > 1, which
  can never hold since df/dsigma > 0); that sign is a typo, and it is dropped here.

Regions on a (sigma*, phi) grid, as integer codes (:data:`REGION_CODES`):
isotropic jamming (phi >= phi0), shear jamming (x >= x_c below phi0), DST (the inequality holds,
x < x_c), DST possible (with an ensemble of parameter sets: some members, but fewer than
:data:`DST_DETERMINED`, have DST there) and continuous thickening elsewhere.

Every root. Where C(phi)/(phi0 - phi) is not monotone in phi (a per-phi C of real data, a quadratic
C) x = x_c can have several roots at one stress: the fluid jams, flows again at larger phi and jams
again. :func:`phi_at_x` with ``roots="all"`` returns every root (found by splitting
[phi_min, phi0] into the pieces on which C/(phi0 - phi) is monotone on a fine grid and bisecting
in each); phi_J is the lowest. The diagram keeps all roots (``phi_J_roots``) and names every
jammed island, a shear-jammed region cut off from isotropic jamming by flowing states
(``jammed_islands``).

Uncertainty. With an ensemble of parameter sets (draws from a fit's covariance, bootstrap or MCMC;
:func:`ensemble_from_covariance` draws from a collapse_result dataset's covariance) the diagram
carries the median and the 68 % and 95 % bands of phi_J, phi_mu and the DST boundary, and the share
of the members that have DST in every cell; DST is coded only where at least 95 % of them do.

C(phi) for a continuous phi comes from :func:`scalingrheo.anisotropy.anisotropy_function` (PCHIP
between the fitted phis for ``per_phi``); the diagram records how in its ``anisotropy_note``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import pandas as pd
import xarray as xr
from scipy import ndimage, special

from scalingrheo.anisotropy import InterpolatedAnisotropy, anisotropy_function
from scalingrheo.models import ScalingModel, model_from_result, paper_parameters

__all__ = [
    "BAND_QUANTILES",
    "DST_DETERMINED",
    "REGION_CODES",
    "InterpolatedAnisotropy",
    "JammedIslandWarning",
    "PhaseDiagram",
    "PhaseDiagramError",
    "anisotropy_function",
    "bisect",
    "dln_eta_dln_sigma",
    "dln_F_dln_x",
    "dst_boundary",
    "ensemble_bands",
    "ensemble_from_covariance",
    "false_position",
    "monotone_brackets",
    "paper_model",
    "phase_diagram",
    "phi_at_x",
    "phi_J",
    "phi_mu",
]

CONTINUOUS, DST, SHEAR_JAMMING, ISOTROPIC_JAMMING, DST_POSSIBLE = 0, 1, 2, 3, 4
REGION_CODES: dict[int, str] = {
    CONTINUOUS: "continuous shear thickening",
    DST: "discontinuous shear thickening",
    SHEAR_JAMMING: "shear jamming",
    ISOTROPIC_JAMMING: "isotropic jamming",
    DST_POSSIBLE: "DST possible (not determined)",
}
#: Share of the ensemble members that must have DST in a cell for it to be coded DST.
DST_DETERMINED = 0.95
#: Quantiles of the bands: the 95 % and 68 % central intervals and the median.
BAND_QUANTILES = (0.025, 0.16, 0.5, 0.84, 0.975)


# --------------------------------------------------------------------------------------------
# root finding on arrays
# --------------------------------------------------------------------------------------------
def bisect(fun: Callable[[np.ndarray], np.ndarray], lo, hi, *, tol: float = 1e-13, max_iter: int = 200) -> np.ndarray:
    """Vectorized bisection: a root of ``fun`` in every bracket [lo, hi] at once.

    Parameters
    ----------
    fun : callable
        Elementwise function of an array with the broadcast shape of ``lo`` and ``hi``.
    lo, hi : array_like
        Brackets; ``fun(lo)`` and ``fun(hi)`` must differ in sign (or be zero).
    tol : float
        Absolute width at which to stop.
    max_iter : int

    Returns
    -------
    numpy.ndarray
        The roots; NaN where the bracket holds no sign change.

    Notes
    -----
    One function evaluation per iteration for all brackets together: 45 iterations reach 1e-13
    on a unit interval, so thousands of roots cost about as much as 45 array operations.
    """
    lo, hi = np.broadcast_arrays(np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))
    lo, hi = lo.copy(), hi.copy()
    f_lo, f_hi = fun(lo), fun(hi)
    root = np.full(lo.shape, np.nan)
    exact_lo, exact_hi = f_lo == 0, f_hi == 0
    bracketed = (np.sign(f_lo) * np.sign(f_hi) < 0)
    for _ in range(max_iter):
        if not bracketed.any() or np.max(np.where(bracketed, hi - lo, 0.0)) <= tol:
            break
        mid = 0.5 * (lo + hi)
        f_mid = fun(mid)
        same = np.sign(f_mid) == np.sign(f_lo)
        lo = np.where(bracketed & same, mid, lo)
        f_lo = np.where(bracketed & same, f_mid, f_lo)
        hi = np.where(bracketed & ~same, mid, hi)
    root[bracketed] = 0.5 * (lo + hi)[bracketed]
    root[exact_hi] = hi[exact_hi]
    root[exact_lo] = lo[exact_lo]
    return root


def false_position(fun: Callable[..., np.ndarray], lo, hi, args: Sequence = (), *, tol: float = 1e-15,
                   max_iter: int = 100, f_lo=None, f_hi=None) -> np.ndarray:
    """Vectorized regula falsi (Illinois variant): a root of ``fun`` in every bracket [lo, hi].

    Like :func:`bisect`, but each step moves to where the chord crosses zero, and the value at an
    end kept twice in a row is halved (Illinois), so a smooth function converges superlinearly
    (about 6-10 evaluations for a narrow bracket instead of 45 halvings). Converged points leave
    the working set, so the cost is set by the typical point, not the slowest.

    Parameters
    ----------
    fun : callable
        ``fun(x, *args)``, elementwise; called on subsets of the points.
    lo, hi : array_like
        Brackets (1-D, same length); ``fun(lo)`` and ``fun(hi)`` must differ in sign (or be zero).
    args : sequence of array_like
        Per-point arguments of ``fun``, each of the length of ``lo`` (subset with it).
    tol : float
        A point is done when its bracket is this narrow (or spans two floats) or its last step
        moved less than this.
    max_iter : int
    f_lo, f_hi : array_like, optional
        ``fun`` at the ends, when the caller has them already.

    Returns
    -------
    numpy.ndarray
        The roots; NaN where the bracket holds no sign change.
    """
    lo = np.array(lo, dtype=float, ndmin=1)
    hi = np.array(hi, dtype=float, ndmin=1)
    args = [np.asarray(a, dtype=float) for a in args]
    f_lo = fun(lo, *args) if f_lo is None else np.array(f_lo, dtype=float, ndmin=1)
    f_hi = fun(hi, *args) if f_hi is None else np.array(f_hi, dtype=float, ndmin=1)
    root = np.full(lo.shape, np.nan)
    root[f_hi == 0] = hi[f_hi == 0]
    root[f_lo == 0] = lo[f_lo == 0]
    idx = np.flatnonzero(np.sign(f_lo) * np.sign(f_hi) < 0)
    lo, hi, f_lo, f_hi = lo[idx], hi[idx], f_lo[idx], f_hi[idx]
    args = [a[idx] for a in args]
    kept_lo = np.zeros(idx.size, dtype=bool)         # which end the last step kept
    kept_hi = np.zeros(idx.size, dtype=bool)
    guess = np.full(idx.size, np.nan)               # no step yet: the first never counts as converged
    for _ in range(max_iter):
        if idx.size == 0:
            break
        with np.errstate(invalid="ignore", divide="ignore"):
            new = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        # a chord that rounds onto an end (a root within an ulp of it) steps one float inside
        np.clip(new, np.nextafter(lo, hi), np.nextafter(hi, lo), out=new)
        bad = np.isnan(new)
        if bad.any():
            new[bad] = 0.5 * (lo[bad] + hi[bad])
        step = np.abs(new - guess)
        guess = new
        f_new = fun(guess, *args)
        move_lo = np.signbit(f_new) == np.signbit(f_lo)
        move_hi = ~move_lo
        np.copyto(lo, guess, where=move_lo)
        np.copyto(f_lo, f_new, where=move_lo)
        np.copyto(hi, guess, where=move_hi)
        np.copyto(f_hi, f_new, where=move_hi)
        # Illinois: halve the value at an end kept twice in a row
        f_hi[move_lo & kept_hi] *= 0.5
        f_lo[move_hi & kept_lo] *= 0.5
        kept_hi, kept_lo = move_lo, move_hi
        # done: a zero, a bracket or a step below tol, or a bracket of adjacent floats
        width = hi - lo
        done = (f_new == 0) | (width <= tol) | (step <= tol) | (width <= 2.0 * np.spacing(np.abs(hi)))
        if done.any():
            root[idx[done]] = guess[done]
            keep = ~done
            idx, lo, hi, f_lo, f_hi, kept_lo, kept_hi, guess = (
                a[keep] for a in (idx, lo, hi, f_lo, f_hi, kept_lo, kept_hi, guess))
            args = [a[keep] for a in args]
    root[idx] = guess
    return root


# --------------------------------------------------------------------------------------------
# jamming lines
# --------------------------------------------------------------------------------------------
def _check_perturbation(model: ScalingModel, sigma_a) -> None:
    if sigma_a is None:
        return
    sigma_a = np.asarray(sigma_a, dtype=float)
    if model.perturbation is None and np.any(sigma_a != 0):
        raise ValueError(
            f"the model has no perturbation axis (perturbation=None: it was fitted without sigma_a_star), "
            f"so it cannot predict sigma_a_star = {np.unique(sigma_a[sigma_a != 0])[:5].tolist()}; "
            "use sigma_a_star = 0, or fit a model with a perturbation (stretched_exp or onset_shift)")


def _log_q(model: ScalingModel, params: Mapping[str, float], sigma, sigma_a) -> np.ndarray:
    """ln(f g): the stress- and perturbation-dependent factor of x."""
    _check_perturbation(model, sigma_a)
    sa = None if model.perturbation is None else (0.0 if sigma_a is None else sigma_a)
    return model.log_f(params, sigma, sa) + model.log_g(params, sa)


#: Grid points on [phi_min, phi0] on which C(phi)/(phi0 - phi) is split into monotone pieces.
PHI_SCAN_POINTS = 4097


def monotone_brackets(C: Callable, phi_min: float, phi0: float, n: int = PHI_SCAN_POINTS) -> np.ndarray:
    """The pieces of [phi_min, phi0] on which C(phi)/(phi0 - phi) is monotone, from a grid of ``n`` points.

    x = f g C(phi)/(phi0 - phi) reaches a target at most once in each piece, so bisection in
    every piece finds every root. A wiggle narrower than the grid spacing
    ((phi0 - phi_min)/(n - 1)) is not resolved.

    Returns
    -------
    numpy.ndarray, shape (m, 2)
        [lower, upper] of each piece, in increasing phi; m = 1 where the ratio is monotone.
    """
    grid = np.linspace(float(phi_min), float(phi0), int(n))
    gap = phi0 - grid
    c = np.asarray(C(grid), dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(gap > 0, c / gap, np.sign(c[-1]) * np.inf)
    with np.errstate(invalid="ignore"):
        step = np.sign(np.diff(s))
    step[~np.isfinite(step)] = 0.0
    # a flat cell continues the previous direction
    nonzero = np.flatnonzero(step)
    if nonzero.size == 0:
        return np.array([[grid[0], grid[-1]]])
    fill = np.maximum.accumulate(np.where(step != 0, np.arange(step.size), 0))
    step = np.where(step != 0, step, step[np.maximum(fill, nonzero[0])])
    turns = np.flatnonzero(step[1:] != step[:-1]) + 1          # grid indices of the extrema
    edges = np.concatenate([[0], turns, [grid.size - 1]])
    return np.column_stack([grid[edges[:-1]], grid[edges[1:]]])


def phi_at_x(
    model: ScalingModel,
    params: Mapping[str, float],
    x_target,
    sigma,
    sigma_a=None,
    *,
    method: str = "auto",
    phi_min: float = 0.0,
    C: Callable | None = None,
    roots: str = "lowest",
    brackets: np.ndarray | None = None,
) -> np.ndarray:
    """The volume fraction at which the scaling variable x reaches ``x_target`` (x_c = 1 gauge).

    Solves f(sigma) g(sigma_a) C(phi) = x_target (phi0 - phi) for phi in [phi_min, phi0].

    Parameters
    ----------
    model, params : ScalingModel and mapping
        Parameters in the x_c = 1 gauge.
    x_target : array_like
        Target x (1 for phi_J); broadcast with ``sigma`` and ``sigma_a``.
    sigma : array_like
        Dimensionless stress sigma* (``inf`` allowed: f = 1).
    sigma_a : array_like, optional
        Perturbation (sigma_a*); None or 0 for none.
    method : {"auto", "closed_form", "bisection"}
        "auto" uses the closed form for linear C (C/(phi0 - phi) is then monotone: one root at
        most) and bisection otherwise.
    phi_min : float
        Lower end of the search.
    C : callable, optional
        C(phi); default :func:`anisotropy_function`.
    roots : {"lowest", "all"}
        "lowest": the smallest root. "all": every root, one per monotone piece of
        C/(phi0 - phi) (:func:`monotone_brackets`), along a last axis, NaN-padded and in
        increasing phi (a piece without a root gives NaN).
    brackets : ndarray, optional
        ``monotone_brackets(C, phi_min, phi0)`` when the caller has it already (it depends on
        the parameters only, not on the stress).

    Returns
    -------
    numpy.ndarray
        phi, shape of the broadcast inputs (plus a last axis of length m for ``roots="all"``);
        phi0 where f g = 0 (no frictional contacts: only isotropic jamming); NaN where
        [phi_min, phi0] holds no root (x >= x_target already at phi_min, or x never reaches it).
    """
    if roots not in ("lowest", "all"):
        raise ValueError(f"roots must be 'lowest' or 'all', got {roots!r}")
    q = np.exp(_log_q(model, params, sigma, sigma_a))
    x_target = np.asarray(x_target, dtype=float)
    q, x_target = np.broadcast_arrays(q, x_target)
    phi0 = params["phi0"]
    if method == "auto":
        method = "closed_form" if model.anisotropy == "linear" else "bisection"
    if method == "closed_form":
        if model.anisotropy != "linear":
            raise ValueError(f"the closed form for phi_J needs linear C(phi); this model has {model.anisotropy!r}")
        c1, c0 = params["c1"], params["c0"]
        with np.errstate(divide="ignore", invalid="ignore"):
            root = (x_target * phi0 - c0 * q) / (x_target + c1 * q)
        # The residual q C(phi) - x (phi0 - phi) is linear in phi and equals q C(phi0) at phi0: a
        # jamming point below phi0 needs C(phi0) > 0 and a rising residual. Decide on that, not on
        # the root itself, which round-off puts a few ulp above phi0 when f g is tiny.
        has_root = (c1 * phi0 + c0 > 0) & (x_target + c1 * q > 0)
        out = np.where(q == 0, phi0, np.where(has_root, np.minimum(root, phi0), np.nan))
        return out[..., None] if roots == "all" else out
    if method != "bisection":
        raise ValueError(f"method must be 'auto', 'closed_form' or 'bisection', got {method!r}")
    C = anisotropy_function(model, params)[0] if C is None else C

    def residual(phi, q_, x_):
        return q_ * C(phi) - x_ * (phi0 - phi)

    pieces = monotone_brackets(C, phi_min, phi0) if brackets is None else brackets
    q_flat, x_flat = q.ravel(), x_target.ravel()
    found = []
    for lo, hi in pieces:
        # to tol = 0 (until the chord stops moving): near phi0 (small f g) phi0 - phi_J is tiny
        # and needs every digit; the residual is smooth, so a few chords get there
        root = false_position(residual, np.full(q_flat.shape, lo), np.full(q_flat.shape, hi), (q_flat, x_flat), tol=0.0)
        root = root.reshape(q.shape)
        if found:   # a root on the grid point between two pieces is found by both
            root = np.where(root == found[-1], np.nan, root)
        found.append(np.where(q == 0, phi0 if not found else np.nan, root))
    every = np.stack(found, axis=-1)
    return every if roots == "all" else np.fmin.reduce(every, axis=-1)   # the pieces are in increasing phi


def phi_J(model: ScalingModel, params: Mapping[str, float], sigma, sigma_a=None, **kwargs) -> np.ndarray:
    """Frictional (shear) jamming volume fraction phi_J(sigma*, sigma_a*): x(phi_J) = x_c.

    See :func:`phi_at_x` for the parameters; for linear C this is
    (x_c phi0 - c0 f g)/(x_c + c1 f g) with x_c = 1. Where x = x_c has several roots (C/(phi0 - phi)
    not monotone) this is the lowest; ``roots="all"`` gives every one.
    """
    return phi_at_x(model, params, 1.0, sigma, sigma_a, **kwargs)


def phi_mu(model: ScalingModel, params: Mapping[str, float], **kwargs) -> float:
    """phi_J at sigma* -> inf without perturbation (f = g = 1): the frictional jamming point (lowest root)."""
    return float(phi_J(model, params, np.inf, 0.0 if model.perturbation else None, **kwargs))


# --------------------------------------------------------------------------------------------
# the DST criterion
# --------------------------------------------------------------------------------------------
def dln_F_dln_x(model: ScalingModel, params: Mapping[str, float], x, *, asymptote: bool = False) -> np.ndarray:
    """d ln F / d ln x of the model's crossover function (x_c = 1 gauge), analytically.

    * asymptote A (1 - x)^-delta: delta x/(1 - x); Wyart-Cates: 2x/(1 - x);
    * Ramaswamy/Barth form, F = H(xi)/x^2 with xi = 1/x - 1:
      d ln F/d ln x = -s(xi)/(1 - x) - 2 with s = d ln H/d ln xi = -delta + (delta - 2) E,
      E = expit(2 w u); rearranged to [(delta - 2)(1 - E) + 2x]/(1 - x), which has no cancellation
      as x -> 0.

    Parameters
    ----------
    model, params
    x : array_like
        Scaling variable (x_c = 1 gauge).
    asymptote : bool
        Use the near-x_c asymptote with the model's delta (2 for Wyart-Cates) whatever the crossover.

    Returns
    -------
    numpy.ndarray
        0 for x <= 0, inf for x >= 1.
    """
    x = np.asarray(x, dtype=float)
    inside = (x > 0) & (x < 1)
    xs = np.where(inside, x, 0.5)
    delta = 2.0 if model.crossover == "wyart_cates" else params["delta"]
    if asymptote or model.crossover != "ramaswamy":
        out = delta * xs / (1.0 - xs)
    else:
        F0, A, w = params["F0"], params["A"], params["w"]
        d2 = delta - 2.0
        if abs(d2) < 1e-9:  # as in models.log_cardy_H
            d2 = 1e-9
        log_xi = np.log1p(-xs) - np.log(xs)
        u = log_xi - (np.log(A) - np.log(F0)) / d2
        one_minus_E = special.expit(-2.0 * w * u)
        out = ((delta - 2.0) * one_minus_E + 2.0 * xs) / (1.0 - xs)
    out = np.where(inside, out, np.where(x >= 1, np.inf, 0.0))
    return np.where(np.isnan(x), np.nan, out)


def _stress_exponent(model: ScalingModel, params: Mapping[str, float], sigma, sigma_a) -> np.ndarray:
    """d ln f/d ln sigma = beta (sigma0_eff/sigma)^beta = -beta ln f (inf at sigma = 0, 0 at inf)."""
    return -params["beta"] * model.log_f(params, sigma, None if model.perturbation is None else sigma_a)


def dln_eta_dln_sigma(model: ScalingModel, params: Mapping[str, float], phi, sigma, sigma_a=None,
                      *, asymptote: bool = False, C: Callable | None = None) -> np.ndarray:
    """d ln eta_r / d ln sigma* at fixed phi and sigma_a* = (d ln F/d ln x)(d ln f/d ln sigma).

    Parameters
    ----------
    model, params
    phi, sigma, sigma_a : array_like
        Broadcast together. sigma_a None or 0 for none.
    asymptote : bool
        Use F = A (x_c - x)^-delta instead of the full crossover (the paper's Eq. 2, sign fixed).
    C : callable, optional
        C(phi) for a continuous phi (default :func:`anisotropy_function`).

    Returns
    -------
    numpy.ndarray
        Dimensionless; 0 where f = 0 (sigma -> 0, no frictional contacts), inf where jammed.
    """
    C = anisotropy_function(model, params)[0] if C is None else C
    phi = np.asarray(phi, dtype=float)
    log_q = _log_q(model, params, sigma, sigma_a)
    gap = params["phi0"] - phi
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(gap > 0, np.exp(log_q) * C(phi) / gap, np.inf)
    D = dln_F_dln_x(model, params, x, asymptote=asymptote)
    k = _stress_exponent(model, params, sigma, sigma_a)
    with np.errstate(invalid="ignore"):
        slope = D * k
    return np.where((D == 0) | (k == 0), 0.0, slope)  # 0 * inf: f -> 0 faster than (sigma0/sigma)^beta grows


# a fixed grid in xi = 1/x - 1 from 1e-10 to 1e10, for the DST edge of a non-monotone d ln F/d ln x
_XI_GRID = np.logspace(10, -10, 4001)
_X_GRID = 1.0 / (1.0 + _XI_GRID)
_LOG_XI_GRID = np.log(_XI_GRID)


def _x_dst_edge(model: ScalingModel, params: Mapping[str, float], k: np.ndarray, asymptote: bool) -> np.ndarray:
    """Lower edge in x of the DST band that ends at x_c: the largest x < 1 with D(x) k = 1.

    Parameters
    ----------
    k : ndarray
        d ln f/d ln sigma at each stress.

    Returns
    -------
    ndarray
        x_edge in (0, 1]; 1 where k = 0 (no DST), the bottom of the grid if D k > 1 all the way down.

    Notes
    -----
    d ln F/d ln x of the full form can dip below 0 (F non-monotone for small A/F0), so the edge is
    located on a fixed grid of x first and refined by bisection inside its grid cell. The grid
    point is found without an (n, grid) table: D k <= 1 is D <= 1/k for k > 0, and the largest
    grid point with D_j <= t is the last one whose suffix minimum min_{i >= j} D_i is <= t; the
    suffix minimum is non-decreasing, so one ``searchsorted`` per stress finds it (the suffix
    maximum for k < 0). Memory is O(n + grid).
    """
    k = np.asarray(k, dtype=float)
    if asymptote or model.crossover != "ramaswamy":
        delta = 2.0 if model.crossover == "wyart_cates" else params["delta"]
        with np.errstate(over="ignore"):
            return 1.0 / (1.0 + delta * k)  # delta x/(1 - x) = 1/k
    D = dln_F_dln_x(model, params, _X_GRID)
    flat = k.ravel()
    j = np.full(flat.shape, -1, dtype=np.int64)
    with np.errstate(divide="ignore"):
        t = 1.0 / flat
    rising, falling = flat > 0, flat < 0
    suffix_min = np.minimum.accumulate(D[::-1])[::-1]
    suffix_max = np.maximum.accumulate(D[::-1])[::-1]
    j[rising] = np.searchsorted(suffix_min, t[rising], side="right") - 1
    j[falling] = np.searchsorted(-suffix_max, -t[falling], side="right") - 1
    has = j >= 0
    j = np.clip(j, 0, _X_GRID.size - 2)

    # refine in u = ln xi, xi = 1/x - 1, on ln(D k): near x_c D ~ 1/xi, a straight line in these
    # variables, so the chords converge in a few steps (D <= 0 is floored: its logarithm is only
    # needed for its sign there)
    delta, w = params["delta"], params["w"]
    d2 = delta - 2.0 if abs(delta - 2.0) >= 1e-9 else 1e-9     # as in dln_F_dln_x
    u0 = (np.log(params["A"]) - np.log(params["F0"])) / d2

    def log_residual(u, log_k):
        # dln_F_dln_x written in u: x = 1/(1 + e^u), 1 - x = e^u/(1 + e^u), so
        # D = [(delta - 2)(1 - E)(1 + e^u) + 2] e^-u with 1 - E = expit(-2 w (u - u0))
        D_u = ((delta - 2.0) * special.expit(-2.0 * w * (u - u0)) * (1.0 + np.exp(u)) + 2.0) * np.exp(-u)
        return np.log(np.maximum(D_u, 1e-300)) + log_k

    with np.errstate(invalid="ignore", divide="ignore"):
        log_k = np.log(np.where(rising, flat, 1.0))
        u = false_position(log_residual, _LOG_XI_GRID[j + 1], _LOG_XI_GRID[j], (log_k,), tol=1e-13,
                           f_lo=np.log(np.maximum(D[j + 1], 1e-300)) + log_k, f_hi=np.log(np.maximum(D[j], 1e-300)) + log_k)
        edge_u = 1.0 / (1.0 + np.exp(u))
        # k < 0 (not reached by an onset f, whose exponent is positive): the linear residual
        edge_x = false_position(lambda x, k_: dln_F_dln_x(model, params, x) * k_ - 1.0, _X_GRID[j[falling]],
                                _X_GRID[j[falling] + 1], (flat[falling],), tol=1e-15) if falling.any() else None
    edge = edge_u
    if edge_x is not None:
        edge[falling] = edge_x
    edge = np.where(np.isnan(edge), _X_GRID[j + 1], edge)
    edge = np.where(has, edge, _X_GRID[0])
    edge = np.where(flat == 0, 1.0, edge)
    return edge.reshape(k.shape)


def dst_boundary(model: ScalingModel, params: Mapping[str, float], sigma, sigma_a=None, *,
                 asymptote: bool = False, **kwargs) -> np.ndarray:
    """Lower boundary phi_DST(sigma*, sigma_a*) of the DST region that lies below phi_J.

    DST holds for phi_DST < phi < phi_J. The criterion depends on phi only through x, so the edge
    is an x value per stress (closed form for the asymptote: x = 1/(1 + delta k),
    k = d ln f/d ln sigma) turned into phi with :func:`phi_at_x`.

    Parameters
    ----------
    model, params, sigma, sigma_a
        As for :func:`phi_J`.
    asymptote : bool
        Use the near-x_c asymptote (the paper's Eq. 3, sign fixed).
    **kwargs
        Passed to :func:`phi_at_x`.

    Returns
    -------
    numpy.ndarray
        phi_DST; equal to phi_J where there is no DST (sigma* = inf).
    """
    _check_perturbation(model, sigma_a)
    sa = None if model.perturbation is None else (0.0 if sigma_a is None else np.asarray(sigma_a, dtype=float))
    k = _stress_exponent(model, params, sigma, sa)
    k = np.broadcast_to(k, np.broadcast_shapes(np.shape(k), np.shape(sigma), np.shape(0.0 if sa is None else sa)))
    x_edge = _x_dst_edge(model, params, k, asymptote)
    return phi_at_x(model, params, x_edge, sigma, sigma_a, **kwargs)


# --------------------------------------------------------------------------------------------
# the diagram
# --------------------------------------------------------------------------------------------
class PhaseDiagramError(ValueError):
    """An ensemble or diagram request that cannot be honoured (bad parameter draws, no covariance)."""


class JammedIslandWarning(UserWarning):
    """The diagram has a shear-jammed region cut off from isotropic jamming by flowing states."""


class PhaseDiagram:
    """Regions and lines of the sigma*-phi phase diagram at one or more sigma_a*.

    Attributes (read-only)
    ----------------------
    regions : xarray.DataArray
        int8 codes, dims (perturbation, stress, phi); the legend is in ``attrs["legend"]``
        and in CF ``flag_values``/``flag_meanings``. The stress and perturbation dimensions are
        named as in the fitted data: ``sigma_star`` (or ``sigma`` in Pa) and ``sigma_a_star`` (or
        ``perturbation``).
    region_names : dict
        Code -> name of every region (:data:`REGION_CODES`).
    lines : xarray.Dataset
        phi_J, phi_dst (full crossover) and phi_dst_asymptote (the lowest root of each), dims
        (perturbation, stress); ``phi_J_roots`` and ``phi_dst_roots`` with every root along
        ``root`` (NaN-padded). With an ensemble also ``phi_J_band``, ``phi_dst_band`` (dim
        ``quantile`` first, :data:`BAND_QUANTILES`) and ``phi_mu_band`` (dim ``quantile``).
    dst_fraction : xarray.DataArray or None
        Share of the ensemble members with DST in each cell (None without an ensemble).
    ensemble_size : int
        Members of the ensemble (0 without one).
    jammed_islands : pandas.DataFrame
        One row per jammed island (a shear-jammed region of the grid not connected to isotropic
        jamming, i.e. with flowing states between it and phi0): perturbation level, stress and
        phi extent, cells. Empty when there is none.
    stress_name, perturbation_name : str
        Those dimension names.
    phi0, phi_mu, x_c : float
        Isotropic and frictional jamming points (phi_mu the lowest root), and the critical
        scaling variable of the reported gauge.
    phi_mu_roots : numpy.ndarray
        Every root of x = x_c at sigma* -> inf, sigma_a* = 0.
    assumed : str
        Which numbers were assumed rather than fitted (empty for a fit).
    anisotropy_note, crossover_note, uncertainty_note : str
        How C(phi) was evaluated, which F(x) gave the DST criterion, and where the DST and the
        bands come from.
    """

    def __init__(self, regions: xr.DataArray, lines: xr.Dataset, *, phi0, phi_mu, x_c, assumed, anisotropy_note,
                 crossover_note, phi_mu_roots=(), dst_fraction: xr.DataArray | None = None, ensemble_size: int = 0,
                 uncertainty_note: str = "", jammed_islands: pd.DataFrame | None = None):
        self._regions = regions
        self._lines = lines
        self._phi0, self._phi_mu, self._x_c = float(phi0), float(phi_mu), float(x_c)
        self._phi_mu_roots = np.asarray(phi_mu_roots, dtype=float)
        self._assumed = assumed
        self._anisotropy_note = anisotropy_note
        self._crossover_note = crossover_note
        self._uncertainty_note = uncertainty_note
        self._dst_fraction = dst_fraction
        self._ensemble_size = int(ensemble_size)
        self._islands = jammed_islands if jammed_islands is not None else _jammed_islands(regions)
        self._regions.values.setflags(write=False)
        for name in lines.data_vars:
            lines[name].values.setflags(write=False)
        if dst_fraction is not None:
            dst_fraction.values.setflags(write=False)

    regions = property(lambda self: self._regions)
    lines = property(lambda self: self._lines)
    phi0 = property(lambda self: self._phi0)
    phi_mu = property(lambda self: self._phi_mu)
    phi_mu_roots = property(lambda self: self._phi_mu_roots.copy())
    x_c = property(lambda self: self._x_c)
    assumed = property(lambda self: self._assumed)
    anisotropy_note = property(lambda self: self._anisotropy_note)
    crossover_note = property(lambda self: self._crossover_note)
    uncertainty_note = property(lambda self: self._uncertainty_note)
    dst_fraction = property(lambda self: self._dst_fraction)
    ensemble_size = property(lambda self: self._ensemble_size)
    jammed_islands = property(lambda self: self._islands.copy())
    perturbation_name = property(lambda self: self._regions.dims[0])
    stress_name = property(lambda self: self._regions.dims[1])
    region_names = property(lambda self: dict(REGION_CODES))

    @property
    def sigma_a_star(self) -> np.ndarray:
        """The perturbation levels, one diagram each (sigma_a*, or the named perturbation)."""
        return self._regions[self.perturbation_name].values

    @property
    def stress(self) -> np.ndarray:
        """The stress axis (sigma*, or sigma in Pa)."""
        return self._regions[self.stress_name].values

    @property
    def has_bands(self) -> bool:
        """Whether the diagram carries ensemble bands."""
        return "phi_J_band" in self._lines

    def fractions(self) -> pd.DataFrame:
        """Share of the grid in each region, per perturbation level (rows) and region (columns)."""
        codes = self._regions.values
        data = {name: (codes == code).mean(axis=(1, 2)) for code, name in REGION_CODES.items()}
        return pd.DataFrame(data, index=pd.Index(self.sigma_a_star, name=self.perturbation_name))

    def to_dataset(self) -> xr.Dataset:
        """Regions, lines, bands and the DST share of the ensemble in one dataset (for netCDF)."""
        ds = self._lines.copy()
        ds["regions"] = self._regions
        if self._dst_fraction is not None:
            ds["dst_fraction"] = self._dst_fraction
        ds.attrs.update({"phi0": self._phi0, "phi_mu": self._phi_mu, "phi_mu_roots": self._phi_mu_roots, "x_c": self._x_c,
                         "assumed": self._assumed, "anisotropy_note": self._anisotropy_note,
                         "crossover_note": self._crossover_note, "uncertainty_note": self._uncertainty_note,
                         "ensemble_size": self._ensemble_size, "jammed_islands": self.islands_sentence(),
                         "description": "sigma*-phi phase diagram from a scaling collapse (scalingrheo.phase)"})
        return ds

    def lines_frame(self) -> pd.DataFrame:
        """The lowest-root lines as a long table: perturbation, stress, phi_J, phi_dst, phi_dst_asymptote."""
        names = ["phi_J", "phi_dst", "phi_dst_asymptote"]
        return self._lines[names].to_dataframe()[names].reset_index()

    def islands_sentence(self) -> str:
        """A plain sentence naming the jammed islands, or an empty string."""
        if self._islands.empty:
            return ""
        parts = [f"{self.perturbation_name} = {r.level:g}: phi {r.phi_low:.4g}-{r.phi_high:.4g} at "
                 f"{self.stress_name} {r.stress_low:.3g}-{r.stress_high:.3g}" for r in self._islands.itertuples()]
        return (f"The diagram has {len(parts)} jammed island(s), shear-jammed regions with flowing states between them "
                f"and phi0 (x = x_c has several roots there): {'; '.join(parts)}.")

    def plot(self, ax=None, sigma_a_star: float | None = None, **kwargs):
        """Draw one diagram (see :func:`scalingrheo.plotting.plot_phase_diagram`); returns the Axes."""
        from scalingrheo.plotting import plot_phase_diagram

        return plot_phase_diagram(self, ax=ax, sigma_a_star=sigma_a_star, **kwargs)

    def _repr_png_(self) -> bytes:
        from scalingrheo.plotting import figure_png, plot_phase_diagrams

        return figure_png(plot_phase_diagrams(self))

    def __repr__(self) -> str:
        text = (f"PhaseDiagram(phi0={self._phi0:.4g}, phi_mu={self._phi_mu:.4g}, x_c={self._x_c:.4g}, "
                f"{self.perturbation_name}={self.sigma_a_star.tolist()}, grid={self.stress.size}x{self._regions.sizes['phi']}, "
                f"ensemble={self._ensemble_size})")
        islands = self.islands_sentence()
        return f"{text}\n{islands}" if islands else text


def _jammed_islands(regions: xr.DataArray) -> pd.DataFrame:
    """Shear-jammed components of each diagram that touch no isotropically jammed cell."""
    rows = []
    phi = regions["phi"].values
    stress = regions[regions.dims[1]].values
    for i, level in enumerate(regions[regions.dims[0]].values):
        codes = regions.values[i]
        labels, n = ndimage.label((codes == SHEAR_JAMMING) | (codes == ISOTROPIC_JAMMING))
        for lab in range(1, n + 1):
            cells = labels == lab
            if (codes[cells] == ISOTROPIC_JAMMING).any():
                continue
            rows_, cols = np.nonzero(cells)
            rows.append({"level": float(level), "stress_low": float(stress[rows_.min()]), "stress_high": float(stress[rows_.max()]),
                         "phi_low": float(phi[cols.min()]), "phi_high": float(phi[cols.max()]), "cells": int(cells.sum())})
    return pd.DataFrame(rows, columns=["level", "stress_low", "stress_high", "phi_low", "phi_high", "cells"])


_AXIS_ATTRS = {
    "sigma_star": {"long_name": "dimensionless shear stress", "units": "1"},
    "sigma": {"long_name": "shear stress", "units": "Pa"},
    "sigma_a_star": {"long_name": "dimensionless active stress", "units": "1"},
    "perturbation": {"long_name": "perturbation level"},
}


def _resolve(source) -> tuple[ScalingModel, dict[str, float], float, str, str, dict]:
    """Model, parameters, reported x_c, stress and perturbation names, perturbation attrs."""
    if isinstance(source, xr.Dataset):
        if source.attrs.get("schema") != "collapse_result":
            raise ValueError(f"phase_diagram needs a collapse_result dataset; this one has schema {source.attrs.get('schema')!r}")
        model, params = model_from_result(source)
        stress = "sigma" if "sigma" in source else "sigma_star"
        pert = "perturbation" if "perturbation" in source else "sigma_a_star"
        pert_attrs = dict(_AXIS_ATTRS[pert])
        if pert == "perturbation" and "units" in source["perturbation"].attrs:
            pert_attrs["units"] = source["perturbation"].attrs["units"]
        return model, params, float(source.attrs.get("x_c", 1.0)), stress, pert, pert_attrs
    try:
        model, params = source[:2]
    except (TypeError, ValueError):
        raise TypeError("source must be a collapse_result dataset or a (ScalingModel, params) pair") from None
    if not isinstance(model, ScalingModel):
        raise TypeError(f"source[0] must be a ScalingModel, got {type(model).__name__}")
    return model, dict(params), float(params.get("x_c", 1.0)), "sigma_star", "sigma_a_star", dict(_AXIS_ATTRS["sigma_a_star"])


# --------------------------------------------------------------------------------------------
# ensembles of parameter sets
# --------------------------------------------------------------------------------------------
def ensemble_from_covariance(result: xr.Dataset, n: int = 200, *, seed: int = 0, max_batches: int = 50) -> pd.DataFrame:
    """Parameter sets drawn from a collapse_result dataset's covariance (a Gaussian at the optimum).

    The varied parameters are drawn from the normal distribution with the stored standard errors
    and correlations; draws outside the fit's bounds are rejected (so a parameter the data do
    not determine spreads over its whole allowed range); fixed parameters keep their value.

    Parameters
    ----------
    result : xarray.Dataset
        A collapse_result dataset with ``value``, ``stderr``, ``correlation``, ``vary``,
        ``lower`` and ``upper``.
    n : int
        Number of draws.
    seed : int
        Seed of the random generator (the same seed gives the same draws).
    max_batches : int
        Batches of ``n`` candidate draws tried before giving up.

    Returns
    -------
    pandas.DataFrame
        One row per draw, one column per parameter (x_c = 1 gauge).

    Raises
    ------
    PhaseDiagramError
        Without a finite covariance (a singular fit), or when fewer than ``n`` draws fall inside
        the bounds after ``max_batches`` batches.
    """
    if result.attrs.get("schema") != "collapse_result":
        raise PhaseDiagramError(f"ensemble_from_covariance needs a collapse_result dataset; this one has schema "
                                f"{result.attrs.get('schema')!r}")
    missing = [v for v in ("value", "stderr", "correlation") if v not in result]
    if missing:
        raise PhaseDiagramError(f"the collapse result has no {', '.join(missing)}: no covariance to draw an ensemble from")
    names = [str(p) for p in result["parameter"].values]
    value = np.asarray(result["value"].values, dtype=float)
    err = np.asarray(result["stderr"].values, dtype=float)
    vary = np.asarray(result["vary"].values, dtype=bool) if "vary" in result else np.isfinite(err) & (err > 0)
    lower = np.asarray(result["lower"].values, dtype=float) if "lower" in result else np.full(value.size, -np.inf)
    upper = np.asarray(result["upper"].values, dtype=float) if "upper" in result else np.full(value.size, np.inf)
    corr = np.asarray(result["correlation"].values, dtype=float)
    bad = [nm for nm, e, v in zip(names, err, vary) if v and not (np.isfinite(e) and e >= 0)]
    if bad:
        raise PhaseDiagramError(f"the collapse result's covariance is not finite (stderr of {', '.join(bad)} is not a number): "
                                "no ensemble can be drawn from it; use bootstrap or profile draws instead")
    free = np.flatnonzero(vary)
    c = corr[np.ix_(free, free)]
    c = np.where(np.isfinite(c), c, 0.0)
    np.fill_diagonal(c, 1.0)
    cov = c * np.outer(err[free], err[free])
    rng = np.random.default_rng(seed)
    kept: list[np.ndarray] = []
    for _ in range(max_batches):
        draws = rng.multivariate_normal(value[free], cov, size=n, method="eigh", check_valid="ignore")
        inside = np.all((draws >= lower[free]) & (draws <= upper[free]), axis=1)
        kept.append(draws[inside])
        if sum(len(k) for k in kept) >= n:
            break
    draws = np.concatenate(kept)[:n]
    if len(draws) < n:
        raise PhaseDiagramError(f"only {len(draws)} of {n * max_batches} draws from the covariance fall inside the fit's "
                                "bounds: the Gaussian is no description of these errors; use bootstrap or profile draws")
    table = np.tile(value, (n, 1))
    table[:, free] = draws
    return pd.DataFrame(table, columns=names)


def _members(ensemble, params: Mapping[str, float]) -> list[dict[str, float]]:
    """Parameter dicts of an ensemble (list of mappings or DataFrame), missing names from ``params``."""
    if isinstance(ensemble, pd.DataFrame):
        rows = ensemble.to_dict("records")
    else:
        try:
            rows = [dict(r) for r in ensemble]
        except (TypeError, ValueError):
            raise PhaseDiagramError("ensemble must be a pandas DataFrame (one row per draw) or a list of parameter "
                                    f"dicts, got {type(ensemble).__name__}") from None
    if len(rows) < 2:
        raise PhaseDiagramError(f"an ensemble needs at least 2 parameter sets, got {len(rows)}")
    if not any(name in rows[0] for name in params):
        raise PhaseDiagramError(f"the ensemble's columns {sorted(map(str, rows[0]))[:8]} name none of the model's "
                                f"parameters {sorted(params)[:8]}")
    members = []
    for i, row in enumerate(rows):
        member = dict(params)
        for name, v in row.items():
            if name not in params:
                continue
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise PhaseDiagramError(f"ensemble member {i}: {name} = {v!r} is not a number") from None
            if not np.isfinite(v):
                raise PhaseDiagramError(f"ensemble member {i}: {name} = {v} is not finite")
            member[name] = v
        members.append(member)
    return members


def _bands(values: np.ndarray, need: float = DST_DETERMINED) -> np.ndarray:
    """Quantiles :data:`BAND_QUANTILES` over axis 0; NaN where fewer than ``need`` of the members are finite."""
    if np.isfinite(values).all():
        q = np.quantile(values, BAND_QUANTILES, axis=0)
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # all-NaN slices: NaN, as wanted
            q = np.nanquantile(values, BAND_QUANTILES, axis=0)
    enough = np.isfinite(values).mean(axis=0) >= need
    return np.where(enough, q, np.nan)


# --------------------------------------------------------------------------------------------
# the diagram
# --------------------------------------------------------------------------------------------
def _cells(model: ScalingModel, params: Mapping[str, float], C: Callable, sigma_star, sigma_a, phi):
    """Isotropic, shear-jammed and DST masks on the grid (n_a, n_sigma, n_phi) for one parameter set."""
    sa = sigma_a[:, None] if model.perturbation is not None else None
    log_q = np.broadcast_to(_log_q(model, params, sigma_star[None, :], sa), (sigma_a.size, sigma_star.size))
    k = np.broadcast_to(_stress_exponent(model, params, sigma_star[None, :], sa), log_q.shape)
    gap = params["phi0"] - phi
    with np.errstate(divide="ignore", invalid="ignore"):
        shape_phi = np.where(gap > 0, C(phi) / gap, np.inf)                 # C/(phi0 - phi), (n_phi,)
        x = np.exp(log_q)[..., None] * shape_phi[None, None, :]
    iso = np.broadcast_to(gap <= 0, x.shape)
    jammed = ~iso & (x >= 1.0)
    D = dln_F_dln_x(model, params, x)
    with np.errstate(invalid="ignore"):
        slope = np.where((D == 0) | (k[..., None] == 0), 0.0, D * k[..., None])
    dst = ~iso & ~jammed & (slope > 1.0)
    return iso, jammed, dst, k


def _lines(model: ScalingModel, params: Mapping[str, float], C: Callable, sigma_star, sigma_a, k, *, roots: str,
           asymptote: bool = True):
    """phi_J, the full-crossover and (if ``asymptote``) the asymptote DST boundaries on (n_a, n_sigma),
    and phi_mu (the lowest root at f = g = 1)."""
    shape = k.shape
    sig2 = np.broadcast_to(sigma_star[None, :], shape)
    sa2 = None if model.perturbation is None else np.broadcast_to(sigma_a[:, None], shape)
    pieces = None if model.anisotropy == "linear" else monotone_brackets(C, 0.0, params["phi0"])
    kw = {"C": C, "brackets": pieces}
    # phi_J and phi_dst in one root search: the targets 1 and x_edge stacked on a leading axis
    targets = np.stack([np.ones(shape), _x_dst_edge(model, params, k, False)])
    both = phi_at_x(model, params, targets, np.broadcast_to(sig2, targets.shape),
                    None if sa2 is None else np.broadcast_to(sa2, targets.shape), roots=roots, **kw)
    line_J, line_dst = both[0], both[1]
    line_asym = phi_at_x(model, params, _x_dst_edge(model, params, k, True), sig2, sa2, **kw) if asymptote else None
    mu = float(phi_at_x(model, params, 1.0, np.inf, 0.0 if model.perturbation else None, **kw))
    return line_J, line_dst, line_asym, mu


def ensemble_bands(model: ScalingModel, members, sigma_star, sigma_a_star=0.0) -> xr.Dataset:
    """Median and 68 %/95 % bands of phi_J and the DST boundary over an ensemble, on a stress axis.

    The lines only (no region grid): for each member phi_J(sigma*, sigma_a*) and phi_dst (lowest
    roots), then the quantiles :data:`BAND_QUANTILES` over the members. Cost and memory grow as
    members x stresses x perturbation levels.

    Parameters
    ----------
    model : ScalingModel
    members : pandas.DataFrame or list of mapping
        Parameter sets (x_c = 1 gauge), one per member; each must name every model parameter.
    sigma_star : array_like
        Stresses.
    sigma_a_star : float or array_like

    Returns
    -------
    xarray.Dataset
        ``phi_J_band`` and ``phi_dst_band``, dims (quantile, sigma_a_star, sigma_star), and
        ``phi_mu_band``, dim (quantile,). A quantile is NaN where fewer than 95 % of the members
        have a root.
    """
    sigma_star = np.atleast_1d(np.asarray(sigma_star, dtype=float))
    sigma_a = np.atleast_1d(np.asarray(sigma_a_star, dtype=float))
    _check_perturbation(model, sigma_a)
    first = members.iloc[0].to_dict() if isinstance(members, pd.DataFrame) else dict(members[0])
    members = _members(members, first)
    J = np.empty((len(members), sigma_a.size, sigma_star.size))
    dst = np.empty_like(J)
    mu = np.empty(len(members))
    sa = sigma_a[:, None] if model.perturbation is not None else None
    for m, p in enumerate(members):
        C = anisotropy_function(model, p)[0]
        k = np.broadcast_to(_stress_exponent(model, p, sigma_star[None, :], sa), J.shape[1:])
        J[m], dst[m], _, mu[m] = _lines(model, p, C, sigma_star, sigma_a, k, roots="lowest", asymptote=False)
    dims = ("quantile", "sigma_a_star", "sigma_star")
    coords = {"quantile": list(BAND_QUANTILES), "sigma_a_star": sigma_a, "sigma_star": sigma_star}
    return xr.Dataset({"phi_J_band": (dims, _bands(J)), "phi_dst_band": (dims, _bands(dst)),
                       "phi_mu_band": (("quantile",), _bands(mu))}, coords=coords,
                      attrs={"ensemble_size": len(members)})


def phase_diagram(
    source,
    sigma_a_star: float | Sequence[float] = 0.0,
    *,
    sigma_star=None,
    phi=None,
    grid: int = 400,
    sigma_star_range: tuple[float, float] | None = None,
    phi_range: tuple[float, float] | None = None,
    x_c: float | None = None,
    assumed: str = "",
    ensemble="auto",
) -> PhaseDiagram:
    """Compute the sigma*-phi phase diagram of a collapse, fully vectorized.

    Parameters
    ----------
    source : xarray.Dataset or (ScalingModel, mapping)
        A collapse_result dataset, or a model and its parameters (x_c = 1 gauge).
    sigma_a_star : float or sequence of float
        Perturbation level(s) sigma_a* (or of the fitted data's named perturbation, in its units);
        one diagram each. Non-zero values need a model with a perturbation.
    sigma_star, phi : array_like, optional
        Grid axes; default ``grid`` log-spaced stresses in ``sigma_star_range`` (default
        sigma0 [1e-2, 1e3]) and ``grid`` volume fractions in ``phi_range`` (default
        [phi_mu - 0.08, phi0 + 0.02]). Stresses are in the units of the fitted data (sigma*, or
        Pa for data given as sigma); the dimensions are named accordingly.
    grid : int
        Points per axis for the default axes.
    x_c : float, optional
        Reported gauge, for labels only (default: the dataset's x_c attribute, or 1).
    assumed : str
        What was assumed rather than fitted; shown on the figure.
    ensemble : pandas.DataFrame, list of mapping, "covariance", "auto" or None
        Parameter sets (x_c = 1 gauge; one row or dict per draw, names missing from a draw take
        the best-fit value), e.g. bootstrap or MCMC draws, or ``"covariance"`` for 200 draws from
        a collapse_result dataset's covariance (:func:`ensemble_from_covariance`). ``"auto"``
        (default): ``"covariance"`` for a collapse_result dataset whose covariance is finite,
        None otherwise. With an ensemble, DST is coded only where at least
        :data:`DST_DETERMINED` of the members have d ln eta_r/d ln sigma* > 1, "DST possible"
        where some do, and the lines get bands. The jamming regions stay those of the best fit
        (``source``). Without one (None) DST is that of the best fit alone, and the diagram's
        ``uncertainty_note`` says so.

    Returns
    -------
    PhaseDiagram

    Raises
    ------
    PhaseDiagramError
        For an ensemble that cannot be used (see :func:`ensemble_from_covariance`).
    """
    model, params, source_x_c, stress_name, pert_name, pert_attrs = _resolve(source)
    x_c = source_x_c if x_c is None else float(x_c)
    sigma_a = np.atleast_1d(np.asarray(sigma_a_star, dtype=float))
    _check_perturbation(model, sigma_a)
    no_ensemble = "no ensemble"
    if isinstance(ensemble, str):
        if ensemble not in ("auto", "covariance"):
            raise PhaseDiagramError(f"ensemble must be a DataFrame, a list of parameter dicts, 'covariance', 'auto' or None, "
                                    f"got {ensemble!r}")
        if not isinstance(source, xr.Dataset):
            if ensemble == "covariance":
                raise PhaseDiagramError("ensemble='covariance' needs a collapse_result dataset as the source")
            ensemble = None
        elif ensemble == "covariance":
            ensemble = ensemble_from_covariance(source)
        else:
            try:
                ensemble = ensemble_from_covariance(source)
            except PhaseDiagramError as err:
                no_ensemble = f"no ensemble: {err}"
                ensemble = None
    members = None if ensemble is None else _members(ensemble, params)
    C, anisotropy_note = anisotropy_function(model, params)
    phi0 = params["phi0"]
    mu_roots = phi_J(model, params, np.inf, 0.0 if model.perturbation else None, C=C, roots="all")
    mu_roots = mu_roots[np.isfinite(mu_roots)]
    phi_m = float(mu_roots[0]) if mu_roots.size else np.nan
    if sigma_star is None:
        lo, hi = sigma_star_range if sigma_star_range is not None else (params["sigma0"] * 1e-2, params["sigma0"] * 1e3)
        sigma_star = np.logspace(np.log10(lo), np.log10(hi), grid)
    if phi is None:
        start = phi_m - 0.08 if np.isfinite(phi_m) else phi0 - 0.15   # phi_mu is NaN if x never reaches x_c
        lo, hi = phi_range if phi_range is not None else (max(start, 0.01), min(phi0 + 0.02, 0.99))
        phi = np.linspace(lo, hi, grid)
    sigma_star = np.asarray(sigma_star, dtype=float)
    phi = np.asarray(phi, dtype=float)

    iso, jammed, dst, k = _cells(model, params, C, sigma_star, sigma_a, phi)
    codes = np.full(iso.shape, CONTINUOUS, dtype=np.int8)
    dst_share = None
    if members is None:
        codes[dst] = DST
        uncertainty_note = f"DST from the best fit alone ({no_ensemble}): whether it exists is not tested"
    else:
        count = np.zeros(iso.shape, dtype=np.int32)
        J = np.empty((len(members),) + k.shape)
        edge = np.empty_like(J)
        mu = np.empty(len(members))
        for m, p in enumerate(members):
            C_m = anisotropy_function(model, p)[0]
            _, _, dst_m, k_m = _cells(model, p, C_m, sigma_star, sigma_a, phi)
            count += dst_m
            J[m], edge[m], _, mu[m] = _lines(model, p, C_m, sigma_star, sigma_a, k_m, roots="lowest", asymptote=False)
        dst_share = count / len(members)
        free = ~iso & ~jammed
        codes[free & (dst_share >= DST_DETERMINED)] = DST
        codes[free & (dst_share > 0) & (dst_share < DST_DETERMINED)] = DST_POSSIBLE
        uncertainty_note = (f"DST where at least {DST_DETERMINED * 100:g} % of {len(members)} parameter sets have "
                            "d ln eta/d ln sigma > 1, 'possible' where some do; bands: 68 % and 95 % of the ensemble")
    codes[jammed] = SHEAR_JAMMING
    codes[iso] = ISOTROPIC_JAMMING

    legend = "; ".join(f"{c}: {n}" for c, n in REGION_CODES.items())
    axis_attrs = {pert_name: pert_attrs, stress_name: _AXIS_ATTRS[stress_name], "phi": {"long_name": "volume fraction", "units": "1"}}
    coords = {pert_name: (pert_name, sigma_a, axis_attrs[pert_name]), stress_name: (stress_name, sigma_star, axis_attrs[stress_name]),
              "phi": ("phi", phi, axis_attrs["phi"])}
    dims3 = (pert_name, stress_name, "phi")
    regions = xr.DataArray(codes, dims=dims3, coords=coords, name="regions",
                           attrs={"long_name": "phase-diagram region", "legend": legend,
                                  "flag_values": np.array(list(REGION_CODES), dtype=np.int8),
                                  "flag_meanings": " ".join(n.replace(" ", "_").replace("(", "").replace(")", "")
                                                            for n in REGION_CODES.values())})

    roots_J, roots_dst, line_asym, _ = _lines(model, params, C, sigma_star, sigma_a, k, roots="all")
    line_coords = {pert_name: coords[pert_name], stress_name: coords[stress_name]}
    dims = (pert_name, stress_name)

    lines = xr.Dataset({
        "phi_J": xr.DataArray(np.fmin.reduce(roots_J, axis=-1), dims=dims, coords=line_coords,
                              attrs={"long_name": "shear jamming volume fraction phi_J(sigma*, sigma_a*) (lowest root of x = x_c)",
                                     "units": "1"}),
        "phi_dst": xr.DataArray(np.fmin.reduce(roots_dst, axis=-1), dims=dims, coords=line_coords,
                                attrs={"long_name": "lower boundary of DST (full crossover function)", "units": "1"}),
        "phi_dst_asymptote": xr.DataArray(line_asym, dims=dims, coords=line_coords,
                                          attrs={"long_name": "lower boundary of DST (asymptote delta x/(x_c-x) beta (sigma0/sigma)^beta = 1)", "units": "1"}),
        "phi_J_roots": xr.DataArray(roots_J, dims=dims + ("root",), coords=line_coords,
                                    attrs={"long_name": "every root of x = x_c, one per monotone piece of C/(phi0 - phi), NaN-padded",
                                           "units": "1"}),
        "phi_dst_roots": xr.DataArray(roots_dst, dims=dims + ("root",), coords=line_coords,
                                      attrs={"long_name": "every root of x = x_dst edge (full crossover), NaN-padded", "units": "1"}),
    })
    share = None
    if members is not None:
        band_coords = {"quantile": ("quantile", list(BAND_QUANTILES), {"long_name": "quantile over the ensemble"}), **line_coords}
        lines["phi_J_band"] = xr.DataArray(_bands(J), dims=("quantile",) + dims, coords=band_coords,
                                           attrs={"long_name": "phi_J over the ensemble (quantiles)", "units": "1"})
        lines["phi_dst_band"] = xr.DataArray(_bands(edge), dims=("quantile",) + dims, coords=band_coords,
                                             attrs={"long_name": "DST boundary (full crossover) over the ensemble (quantiles)",
                                                    "units": "1"})
        lines["phi_mu_band"] = xr.DataArray(_bands(mu), dims=("quantile",), coords={"quantile": band_coords["quantile"]},
                                            attrs={"long_name": "phi_mu over the ensemble (quantiles)", "units": "1"})
        share = xr.DataArray(dst_share.astype(np.float32), dims=dims3, coords=coords, name="dst_fraction",
                             attrs={"long_name": "share of the ensemble members with d ln eta/d ln sigma > 1", "units": "1"})
    crossover_note = {"ramaswamy": "DST from the full crossover F(x)", "asymptote": "DST from the asymptote F = A (x_c - x)^-delta",
                      "wyart_cates": "DST from Wyart-Cates F = F0 (1 - x/x_c)^-2"}[model.crossover]
    if model.crossover != "wyart_cates":
        crossover_note += f", delta = {params['delta']:.3g}"
    diagram = PhaseDiagram(regions, lines, phi0=phi0, phi_mu=phi_m, x_c=x_c, assumed=assumed, anisotropy_note=anisotropy_note,
                           crossover_note=crossover_note, phi_mu_roots=mu_roots, dst_fraction=share,
                           ensemble_size=0 if members is None else len(members), uncertainty_note=uncertainty_note)
    if diagram.islands_sentence():
        warnings.warn(diagram.islands_sentence(), JammedIslandWarning, stacklevel=2)
    return diagram


def paper_model(phi0: float = 0.64, phi_mu: float = 0.58, x_c: float | None = None, delta: float = 1.48,
                ) -> tuple[ScalingModel, dict[str, float], float]:
    """The paper's fitted functions as a model, with the phi0 and x_c the paper does not print.

    Bhowmik & Ness give sigma0 = 0.25, beta = 1, sigma_a0 = 125, alpha = 3.2 and C = 7.51 phi - 2.85
    (in their own normalization of x), and delta = 1.48, but neither phi0 nor x_c. Here phi0 is
    chosen (default 0.64, frictionless jamming of this mixture) and x_c either given or set so
    that phi_J(sigma -> inf, 0) = phi_mu (default 0.58, the frictional jamming point from the
    literature): x_c = C(phi_mu)/(phi0 - phi_mu). The crossover is the asymptote
    F = (x_c - x)^-delta the paper uses for its DST boundary (its amplitude does not enter).

    Returns
    -------
    (ScalingModel, dict, float)
        The model, its parameters in the x_c = 1 gauge (C divided by x_c; ``x_c`` included for
        reference) and x_c in the paper's normalization.
    """
    p = paper_parameters()
    if x_c is None:
        x_c = (p["c1"] * phi_mu + p["c0"]) / (phi0 - phi_mu)
    if not x_c > 0:
        raise ValueError(f"x_c = {x_c:g} is not positive: choose phi_mu with C(phi_mu) > 0 and phi_mu < phi0")
    params = {"sigma0": p["sigma0"], "beta": p["beta"], "sigma_a0": p["sigma_a0"], "alpha": p["alpha"],
              "phi0": phi0, "c1": p["c1"] / x_c, "c0": p["c0"] / x_c, "A": 1.0, "delta": delta, "x_c": x_c}
    model = ScalingModel(crossover="asymptote", anisotropy="linear", perturbation="stretched_exp")
    return model, params, float(x_c)
