"""Fit the universal scaling collapse to flow curves.

:func:`fit_collapse` fits

    ln eta_r = ln F(x) - 2 ln(phi0 - phi),    x = f(sigma) C(phi) g(sigma_a)/(phi0 - phi),

(docs/model.md, gauge x_c = 1) to the selected points of a ``flow_curves`` dataset with an
lmfit :class:`~lmfit.Minimizer` (method ``least_squares``). Residuals are in ln eta, divided by
the per-point error of :class:`ErrorModel`. The result is a :class:`CollapseFit` with read-only
attributes, covariance, bootstrap and MCMC error bars, and ``to_dataset()`` for the
``collapse_result`` schema. By default the fit is staged (phi0 first, then the onset, then C and
the crossover, then everything) and followed by an identifiability analysis
(:mod:`scalingrheo.identifiability`): profile intervals, a verdict per parameter, the other minima
and the sloppy combinations, with a warning for whatever the data leave open.

Numerics
--------
The model is evaluated in logarithms from ln x, so f underflowing (sigma -> 0), sigma = inf and
g -> 0 need no special cases: ln x is clipped below at :data:`LOG_X_MIN` (x ~ 1e-26, where
F = F0 to 1e-26). Where the parameters make a finite data point jammed the prediction is not
inf but a large finite number that keeps growing the deeper the point is jammed, so the optimizer
sees a slope back to the physical region:

* beyond x_max = 1 - :data:`X_JAM_EPS`, ln F is continued linearly in ln x with the slope it has at
  x_max (delta x_max/(1 - x_max)), i.e. continuous with a continuous derivative;
* below phi0 - phi = :data:`GAP_MIN`, ln(phi0 - phi) is continued linearly in phi0 - phi with the
  slope it has at GAP_MIN.

Residuals that are still not finite (which would need infinite parameters) are replaced by
+-1e10 as a last guard, so a result never holds a silent NaN.

The fit runs with single-threaded OpenBLAS (restored afterwards): its matrices are tall and thin,
and threaded BLAS on a busy machine made it 30-40 times slower (docs/benchmarks/collapse.md).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field

import lmfit
import numpy as np
from threadpoolctl import threadpool_limits
import pandas as pd
import xarray as xr

from data_schema import COLLAPSE_RESULT, FLOW_CURVES, perturbation_name, stress_name, viscosity_name
from scalingrheo.model_pieces import X_JAM_EPS, GuessContext, OneHot  # noqa: F401  (X_JAM_EPS: see the module notes)
from scalingrheo.identifiability import Identifiability, Problem, assess, at_bound, multistart, spread_starts
from scalingrheo.models import ScalingModel, to_gauge
from scalingrheo.selection import Selection, scan_labels

#: phi0 - phi below which ln(phi0 - phi) is continued linearly.
GAP_MIN = 1e-6
#: ln x is clipped below at this value (x ~ 1e-26: F = F0 to machine precision).
LOG_X_MIN = -60.0
#: Curves with fewer selected points than this trigger a :class:`FewPointsWarning`.
MIN_POINTS_PER_CURVE = 3
#: Residual put in place of a non-finite one (last guard; never reached for finite parameters).
RESIDUAL_GUARD = 1e10

#: Exponent of F = F0 (1 - x)^-delta used for the grid search of the initial C.
GUESS_DELTA = 1.5
#: Evaluations allowed in one least-squares pass.
MAX_NFEV = 1000
#: Extra passes, alternating the parameter scaling, when the polished fit has not converged.
RETRIES = 4
#: Starting values of delta for the final stage when delta is neither given nor fixed.
DELTA_STARTS = (1.2, 1.6, 2.5)
#: Starting values of the crossover width w for the multistart, with the guess's delta and each of
#: :data:`DELTA_STARTS`, when w is free (its guess, 1, is a convention, not a measurement).
W_STARTS = (0.1, 10.0)

#: Parameter sets drawn by the screening search of the multistart (:func:`_screened_starts`).
SCREEN_SAMPLES = 512
#: Of those, the cheapest distinct ones that become starts of the multistart.
SCREEN_STARTS = 12
#: Points per curve the screening evaluates at most (evenly spread over the curve's stresses).
SCREEN_POINTS_PER_CURVE = 12
#: Refinements of the per-curve grid search of C in the screening (each narrows the step four-fold).
SCREEN_REFINE = 2
#: Rounds of the screening that draw again around its best sets, in a box a quarter as wide each time.
SCREEN_ZOOMS = 2
#: Each positive shared parameter is drawn log-uniformly within this factor of its data-derived guess.
SCREEN_FACTOR = 5.0

WORKFLOWS = ("staged", "joint")



def _mcmc_moves():
    """emcee moves of the sampler: differential evolution with snooker updates.

    On the shipped synthetic set (two minima 0.7 apart in chi-square, 15 parameters) they gave an
    autocorrelation time of about 155 steps, against about 160 for half stretch, half DE.
    """
    import emcee

    return [(emcee.moves.DEMove(), 0.8), (emcee.moves.DESnookerMove(), 0.2)]


LOSSES = ("linear", "soft_l1", "huber", "cauchy")


class FewPointsWarning(UserWarning):
    """A volume fraction has too few selected points to pin its own parameters (C_i)."""


class IdentifiabilityWarning(UserWarning):
    """The data do not determine part of the fit (a bound, a singular covariance, other minima, no convergence)."""


class CollapseFitError(ValueError):
    """The collapse cannot be fitted as asked (too little data, unidentifiable parameters)."""


# --------------------------------------------------------------------------------------------
# BLAS threads
# --------------------------------------------------------------------------------------------
def _one_blas_thread(func):
    """Run ``func`` with single-threaded BLAS (threadpoolctl), then restore the thread counts.

    The fit's linear algebra is on tall, thin matrices (points x parameters): threaded OpenBLAS
    gains nothing there and, on a busy machine, made a 1400-point fit 30-40 times slower
    (docs/benchmarks/collapse.md).
    """
    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with threadpool_limits(limits=1, user_api="blas"):
            return func(*args, **kwargs)
    return wrapper


# --------------------------------------------------------------------------------------------
# error model
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ErrorModel:
    """The standard error of ln eta at each point, three terms added in quadrature.

    s_i^2 = (eta_err_i/eta_i)^2 + floor^2 + (2 dphi_i/(phi0 - phi_i))^2

    Parameters
    ----------
    floor : float
        Relative error floor (dimensionless; 0.02 = 2 %), for model error and underestimated
        error bars.
    dphi : float, optional
        Uncertainty of the volume fraction for every point (dimensionless). ``None``: the
        dataset's ``phi_err`` where present, else 0. The term is the isotropic-branch
        sensitivity d ln eta/d phi = 2/(phi0 - phi), evaluated at the current phi0 and held fixed
        during one least-squares pass (then the fit is repeated once with the updated phi0), so
        that the weights cannot be inflated by moving phi0.
    use_measurement : bool
        Use the dataset's ``eta_r_err`` (or ``eta_err``). Missing or NaN errors count as 0.
    scale_covar : bool
        Scale the covariance by the reduced chi-square (lmfit's default). Keep True unless the
        error bars are known to be right.

    Notes
    -----
    Where all three terms are zero (no error bars, no floor, no phi error) the point gets the
    median s of the others; if every s is zero the fit is unweighted (s = 1, residuals in ln eta)
    and the covariance is always scaled.

    A sample's volume-fraction error shifts its whole curve; added per point in quadrature it is
    treated as independent between points, so the covariance error bars then understate its
    effect on phi0 and C. The bootstrap over whole phi curves accounts for it.
    """

    floor: float = 0.0
    dphi: float | None = None
    use_measurement: bool = True
    scale_covar: bool = True

    def log_sigma(self, eta, eta_err, phi, phi_err, phi0: float) -> np.ndarray:
        """Standard error of ln eta (dimensionless) at each point.

        Parameters
        ----------
        eta, eta_err : numpy.ndarray
            Viscosity and its standard error (any consistent units); ``eta_err`` may be None.
        phi, phi_err : numpy.ndarray
            Volume fraction and its uncertainty (``phi_err`` may be None).
        phi0 : float
            Current isotropic jamming point.
        """
        eta = np.asarray(eta, dtype=float)
        var = np.full(eta.shape, self.floor**2)
        if self.use_measurement and eta_err is not None:
            rel = np.asarray(eta_err, dtype=float) / eta
            var += np.where(np.isfinite(rel), rel, 0.0) ** 2
        dphi = phi_err if self.dphi is None else np.full(eta.shape, self.dphi)
        if dphi is not None:
            dphi = np.where(np.isfinite(dphi), dphi, 0.0)
            gap = np.maximum(phi0 - np.asarray(phi, dtype=float), GAP_MIN)
            var += (2.0 * dphi / gap) ** 2
        s = np.sqrt(var)
        if not np.any(s > 0):
            return np.ones_like(s)
        return np.where(s > 0, s, np.median(s[s > 0]))

    def unweighted(self, eta_err, phi_err) -> bool:
        """True when no error information exists (the fit then runs unweighted)."""
        return (self.floor == 0 and (not self.use_measurement or eta_err is None or not np.any(np.isfinite(eta_err) & (eta_err > 0)))
                and (self.dphi in (None, 0) and (phi_err is None or not np.any(np.nan_to_num(phi_err) > 0))))

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self))


# --------------------------------------------------------------------------------------------
# the model in logarithms, vectorized over points and (for MCMC) over parameter sets
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Design:
    """The selected points as arrays, in the form the residual needs."""

    phi: np.ndarray
    log_sigma: np.ndarray        # ln sigma (inf for sigma = inf)
    sigma_a: np.ndarray | None   # perturbation level, None if the model has none
    y: np.ndarray                # ln eta (the fitted viscosity)
    s: np.ndarray                # standard error of ln eta
    index: np.ndarray            # position of each point's phi in model.phis
    eta_err: np.ndarray | None
    phi_err: np.ndarray | None

    def subset(self, rows: np.ndarray) -> "_Design":
        take = lambda a: None if a is None else a[rows]  # noqa: E731
        return _Design(self.phi[rows], self.log_sigma[rows], take(self.sigma_a), self.y[rows], self.s[rows],
                       self.index[rows], take(self.eta_err), take(self.phi_err))

    def with_s(self, s: np.ndarray) -> "_Design":
        return dataclasses.replace(self, s=s)


class _Evaluator:
    """ln eta of a model for a parameter vector ``theta`` (shape (nparam,) or (k, nparam)).

    A generic loop over the model's pieces (:mod:`scalingrheo.model_pieces`): the onset stress
    sigma0 + sigma_a(P) and ln f, ln g, ln C, the gap phi0 - phi, and ln F of ln x. Each piece
    gives its value and its gradient with respect to its own parameters; the chain rule is here.
    A piece may add residual rows (the smoothness penalty of ``per_phi``): :meth:`residual` and
    :meth:`residual_jacobian` append them after the data rows.
    """

    def __init__(self, model: ScalingModel, names: list[str]):
        self.model = model
        self.names = list(names)
        self.pos = {n: i for i, n in enumerate(self.names)}
        self.onset, self.perturbation = model.pieces["onset"], model.pieces["perturbation"]
        self.anisotropy, self.crossover = model.pieces["anisotropy"], model.pieces["crossover"]
        c_names = model.anisotropy_names
        self.c_pos = np.array([self.pos[n] for n in c_names]) if self.anisotropy.tabulated else None

    def _params(self, theta: np.ndarray) -> dict:
        """``{name: value}``: floats for one vector, (k, 1) columns for k vectors."""
        if theta.ndim == 1:
            return {n: theta[i] for n, i in self.pos.items()}
        return {n: theta[..., i, None] for n, i in self.pos.items()}

    @staticmethod
    def _log_gap(gap):
        """ln(phi0 - phi), continued linearly in phi0 - phi below GAP_MIN."""
        return np.where(gap > GAP_MIN, np.log(np.maximum(gap, GAP_MIN)), np.log(GAP_MIN) + (gap - GAP_MIN) / GAP_MIN)

    def _C(self, p, d: _Design):
        return self.anisotropy.C(p, d.phi, d.index)

    def log_x_parts(self, p: Mapping, d: _Design) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ln f + ln g, ln C and ln(phi0 - phi): ln x is their sum minus the last, unclipped."""
        with np.errstate(over="ignore", divide="ignore", invalid="ignore", under="ignore"):
            sigma0 = p["sigma0"]
            log_g = 0.0
            if d.sigma_a is not None:
                sigma0 = sigma0 + self.perturbation.shift(p, d.sigma_a)
                log_g = self.perturbation.log_g(p, d.sigma_a)
            log_f = self.onset.log_f(p, d.log_sigma, sigma0)
            log_C = np.log(np.maximum(self._C(p, d), 1e-300))
            log_gap = self._log_gap(p["phi0"] - d.phi)
            return log_f + log_g, log_C, log_gap

    def log_eta(self, theta: np.ndarray, d: _Design) -> np.ndarray:
        p = self._params(theta)
        log_fg, log_C, log_gap = self.log_x_parts(p, d)
        with np.errstate(over="ignore", divide="ignore", invalid="ignore", under="ignore"):
            lx = log_fg + log_C - log_gap
            lx = np.where(np.isnan(lx), LOG_X_MIN, np.maximum(lx, LOG_X_MIN))
            log_F = self.crossover.log_F(p, lx)
        return log_F - 2.0 * log_gap

    def log_eta_grad(self, theta: np.ndarray, d: _Design) -> np.ndarray:
        """d ln eta/d theta, shape (npoints, nparam), for one parameter vector (analytic)."""
        p = self._params(np.asarray(theta, dtype=float))
        J = np.zeros((d.phi.size, len(self.names)))
        with np.errstate(over="ignore", divide="ignore", invalid="ignore", under="ignore"):
            sigma0 = p["sigma0"]
            log_g, dlx_g, shift_grad = 0.0, {}, {}
            if d.sigma_a is not None:
                sigma0 = sigma0 + self.perturbation.shift(p, d.sigma_a)
                log_g = self.perturbation.log_g(p, d.sigma_a)
                dlx_g = self.perturbation.log_g_grad(p, d.sigma_a)
                shift_grad = self.perturbation.shift_grad(p, d.sigma_a)
            log_f = self.onset.log_f(p, d.log_sigma, sigma0)
            d_sigma0, dlx = self.onset.log_f_grad(p, d.log_sigma, sigma0)      # d lx / d parameter
            dlx = {"sigma0": d_sigma0, **dlx}
            one_hot_shift = shift_grad if isinstance(shift_grad, OneHot) else None
            if one_hot_shift is not None:
                shift_grad = {}
            for n, v in shift_grad.items():
                dlx[n] = d_sigma0 * v
            dlx.update(dlx_g)
            C = self._C(p, d)
            inv_C = np.where(C > 1e-300, 1.0 / C, 0.0)
            log_C = np.log(np.maximum(C, 1e-300))
            gap = p["phi0"] - d.phi
            open_gap = gap > GAP_MIN
            log_gap = self._log_gap(gap)
            dlog_gap = np.where(open_gap, 1.0 / np.maximum(gap, GAP_MIN), 1.0 / GAP_MIN)
            lx_raw = log_f + log_g + log_C - log_gap
            live = lx_raw > LOG_X_MIN                              # below the clip ln x is flat
            lx = np.where(live, lx_raw, LOG_X_MIN)
            D, dF = self.crossover.log_F_grad(p, lx)               # d lnF/d lx and d lnF/d crossover parameter
            D = np.where(live, D, 0.0)
            for n, v in dlx.items():
                J[:, self.pos[n]] = D * v
            if one_hot_shift is not None:
                self._fill_one_hot(J, one_hot_shift, D * d_sigma0)
            D_inv_C = D * inv_C
            C_grad = self.anisotropy.C_grad(p, d.phi, d.index)
            if isinstance(C_grad, OneHot):
                self._fill_one_hot(J, C_grad, D_inv_C)
            else:
                for n, v in C_grad.items():
                    J[:, self.pos[n]] = D_inv_C * v
            J[:, self.pos["phi0"]] = -(D + 2.0) * dlog_gap
            for n, v in dF.items():
                J[:, self.pos[n]] += v
        return np.nan_to_num(J, nan=0.0, posinf=RESIDUAL_GUARD, neginf=-RESIDUAL_GUARD)

    def _fill_one_hot(self, J: np.ndarray, grad: OneHot, values: np.ndarray) -> None:
        """J[i, column of grad's parameter at point i] = values[i] (points with index -1 keep 0)."""
        columns = np.array([self.pos[n] for n in grad.names])
        values = np.broadcast_to(values, J.shape[:1])
        if grad.index.min(initial=0) >= 0:
            J[np.arange(J.shape[0]), columns[grad.index]] = values
        else:
            rows = np.flatnonzero(grad.index >= 0)
            J[rows, columns[grad.index[rows]]] = values[rows]

    def residual(self, theta: np.ndarray, d: _Design) -> np.ndarray:
        """Weighted residuals (y - ln eta)/s, then the pieces' penalty rows (one parameter vector)."""
        r = (d.y - self.log_eta(theta, d)) / d.s
        r = np.nan_to_num(r, nan=RESIDUAL_GUARD, posinf=RESIDUAL_GUARD, neginf=-RESIDUAL_GUARD)
        extra = self.anisotropy.penalty(self._params(np.asarray(theta, dtype=float)))
        return r if extra is None else np.concatenate([r, np.nan_to_num(extra, nan=RESIDUAL_GUARD)])

    def residual_jacobian(self, theta: np.ndarray, d: _Design) -> np.ndarray:
        """d residual/d theta, shape (rows of :meth:`residual`, nparam)."""
        J = -self.log_eta_grad(theta, d) / d.s[:, None]
        grads = self.anisotropy.penalty_grad(self._params(np.asarray(theta, dtype=float)))
        if not grads:
            return J
        P = np.zeros((next(iter(grads.values())).size, len(self.names)))
        for n, v in grads.items():
            P[:, self.pos[n]] = v
        return np.vstack([J, P])


# --------------------------------------------------------------------------------------------
# initial guesses and bounds
# --------------------------------------------------------------------------------------------
def _curves(d: _Design, nphi: int) -> list[np.ndarray]:
    return [np.flatnonzero(d.index == i) for i in range(nphi)]


def _guess_phi0_F0(d: _Design, phis: np.ndarray, curves, fixed: Mapping) -> tuple[float, float]:
    """phi0 and F0 from the lowest viscosity of each curve: eta^(-1/2) = (phi0 - phi)/sqrt(F0)."""
    eta_lo = np.array([np.exp(d.y[c].min()) for c in curves])
    max_phi = phis.max()
    if "phi0" in fixed:
        phi0 = float(fixed["phi0"])
    else:
        phi0 = np.nan
        if phis.size >= 2:
            b, a = np.polyfit(phis, eta_lo ** -0.5, 1)
            if b < 0:
                phi0 = -a / b
        if not np.isfinite(phi0) or phi0 <= max_phi + 1e-4 or phi0 > 1:
            # the finite viscosity at max(phi) says phi0 lies above it, probably close
            spacing = np.diff(phis).min() if phis.size >= 2 else 0.02
            phi0 = min(max_phi + max(0.002, 0.5 * spacing), 0.5 * (max_phi + 1))
    F0 = float(np.median(eta_lo * np.maximum(phi0 - phis, GAP_MIN) ** 2))
    return float(phi0), F0


def _guess_C(d: _Design, curves, phi0: float, F0: float, log_fg: np.ndarray) -> tuple[np.ndarray, float]:
    """C of each curve by a grid search of the Wyart-Cates residual, and the summed best cost.

    For each curve, 41 values of C spanning x_max = 1e-3 ... 1 - 1e-4 at its most thickened point
    are tried at once (vectorized); jammed predictions cost as if off by 50 error bars.
    """
    fractions = np.concatenate([np.geomspace(1e-3, 0.9, 30), 1.0 - np.geomspace(0.1, 1e-4, 11)])
    nphi = len(curves)
    gap = np.maximum(phi0 - d.phi, GAP_MIN)
    log_fg_gap = log_fg - np.log(gap)
    if d.sigma_a is not None:
        # g is only guessed: where a curve has passive points (sigma_a = 0), C comes from them alone
        passive = d.sigma_a == 0
        n_passive = np.bincount(d.index, weights=passive.astype(float), minlength=nphi)
        use = passive | (n_passive[d.index] < 2)
        log_fg_gap = np.where(use, log_fg_gap, -np.inf)
    top = np.full(nphi, -np.inf)
    np.maximum.at(top, d.index, log_fg_gap)
    has_top = np.isfinite(top)
    top_pt = np.where(has_top, top, 0.0)[d.index]
    with np.errstate(invalid="ignore"):
        lx = np.log(fractions)[:, None] + (log_fg_gap - top_pt)[None, :]           # (trial, point)
    x = np.exp(np.maximum(np.nan_to_num(lx, nan=LOG_X_MIN), LOG_X_MIN))
    model = np.log(F0) - GUESS_DELTA * np.log1p(-np.minimum(x, 1 - 1e-12)) - 2.0 * np.log(gap)
    r2 = np.where(x < 1, ((d.y - model) / d.s) ** 2, 2500.0)
    if d.sigma_a is not None:
        r2 = np.where(use[None, :], r2, 0.0)
    K = fractions.size
    slot = (np.arange(K)[:, None] * nphi + d.index[None, :]).ravel()
    cost = np.bincount(slot, weights=r2.ravel(), minlength=K * nphi).reshape(K, nphi)
    best = np.argmin(cost, axis=0)
    C = fractions[best] * np.exp(np.minimum(-np.where(has_top, top, 0.0), 700.0))
    median_gap = np.array([np.median(gap[c]) if c.size else 0.1 for c in curves])
    C = np.where(has_top, C, 0.1 * median_gap)
    total = float(np.sum(cost[best, np.arange(nphi)][has_top]))
    return C, total


def _screened_starts(ev: _Evaluator, d: _Design, phis: np.ndarray, centre: Mapping[str, float],
                     bounds: Mapping[str, tuple[float, float]], fixed: Mapping[str, float], seed: int,
                     samples: int = SCREEN_SAMPLES, keep: int = SCREEN_STARTS) -> list[tuple[str, np.ndarray]]:
    """Starts for the multistart from a global screening of the shared parameters, C profiled out.

    Every local pass of the fit starts from the data-derived guess or near an optimum already
    found. Where those lie in a wrong valley (C_i run to 0 or into jamming, delta or sigma0 to a
    bound) no pass leaves it: in the calibration benchmark 24 of 200 default fits ended up to
    hundreds of chi-square units above the minimum that a fit started at the truth reached
    (docs/benchmarks/calibration.md). So the shared parameters (every free one but the anisotropy
    coefficients) are screened on a box: phi0 from 0.02 below to 0.03 above ``centre`` (and above
    the data), sigma0 log-uniform over the measured stresses (a factor 3 beyond them), every other
    positive parameter log-uniform within a factor :data:`SCREEN_FACTOR` of ``centre``. ``samples``
    sets are drawn from a scrambled Sobol sequence, then :data:`SCREEN_ZOOMS` rounds draw half as
    many around the best eight so far, in a box a quarter as wide each round. A set costs the sum
    over curves of the best chi-square over that curve's C_i, by a grid search with the full model
    (21 values putting x at the curve's most thickened point from 1e-3 to 1 - 1e-4, then
    :data:`SCREEN_REFINE` grids of 9, each four times finer, around the best: C to 1.5 %), on at most
    :data:`SCREEN_POINTS_PER_CURVE` points per curve spread over its stresses (a ranking, not the
    fit: the starts are refitted on every point). The ``keep`` cheapest sets that
    differ from each other (by more than 0.05 in the unit cube of the box), with their C fitted
    to the anisotropy form when that is not per-phi, are returned as ``(label, theta)``.
    """
    from scipy.stats import qmc

    model, names = ev.model, ev.names
    anis = set(model.anisotropy_names)
    values = {n: float(fixed.get(n, centre[n])) for n in names}
    finite_sigma = np.exp(d.log_sigma[np.isfinite(d.log_sigma)])
    box = {}                                  # name -> (low, high, log-uniform)
    for n in names:
        if n in fixed or n in anis:
            continue
        lo, hi = bounds[n]
        v = values[n]
        if n == "phi0":
            box[n] = (max(lo, float(phis.max()) + 10 * GAP_MIN, v - 0.02), min(hi, v + 0.03), False)
        elif n == "sigma0" and finite_sigma.size:
            q_lo, q_hi = np.quantile(finite_sigma, [0.05, 0.95])
            box[n] = (max(q_lo / 3, lo, 1e-300), min(q_hi * 3, hi), True)
        elif v > 0 and lo >= 0:
            box[n] = (max(v / SCREEN_FACTOR, lo, 1e-300), min(v * SCREEN_FACTOR, hi), True)
    drawn = [n for n in box if box[n][1] > box[n][0]]
    if not drawn or samples < 1 or keep < 1:
        return []
    columns = [names.index(n) for n in drawn]

    def to_theta(unit):
        theta = np.tile(np.array([values[n] for n in names]), (unit.shape[0], 1))
        for j, n in enumerate(drawn):
            a, b, log = box[n]
            theta[:, columns[j]] = np.exp(np.log(a) + unit[:, j] * np.log(b / a)) if log else a + unit[:, j] * (b - a)
        return theta

    # at most SCREEN_POINTS_PER_CURVE points per curve, evenly spread over its stresses (and levels)
    rows_kept = []
    for i in range(phis.size):
        c = np.flatnonzero(d.index == i)
        c = c[np.lexsort((d.sigma_a[c] if d.sigma_a is not None else np.zeros(c.size), d.log_sigma[c]))]
        if c.size > SCREEN_POINTS_PER_CURVE:
            c = c[np.unique(np.round(np.linspace(0, c.size - 1, SCREEN_POINTS_PER_CURVE)).astype(int))]
        rows_kept.append(c)
    d = d.subset(np.sort(np.concatenate(rows_kept)))
    fractions = np.log(np.concatenate([np.geomspace(1e-3, 0.9, 15), 1.0 - np.geomspace(0.1, 1e-4, 6)]))
    nphi = phis.size
    onehot = np.zeros((d.phi.size, nphi))
    onehot[np.arange(d.phi.size), d.index] = 1.0
    chunk = max(1, int(4e6 // (fractions.size * max(d.phi.size, 1))))    # about 32 MB per temporary

    def screen(theta):
        """Each set's chi-square with every C_i at its best, and those ln C_i."""
        cost, log_C = np.empty(theta.shape[0]), np.empty((theta.shape[0], nphi))
        with np.errstate(over="ignore", divide="ignore", invalid="ignore", under="ignore"):
            for start in range(0, theta.shape[0], chunk):
                rows = slice(start, start + chunk)
                p = ev._params(theta[rows])
                log_fg, _, log_gap = ev.log_x_parts(p, d)
                base = np.broadcast_to(np.nan_to_num(log_fg - log_gap, nan=LOG_X_MIN, posinf=-LOG_X_MIN),
                                       (theta[rows].shape[0], d.phi.size))
                top = np.full((base.shape[0], nphi), -np.inf)
                for i in range(nphi):
                    top[:, i] = base[:, d.index == i].max(axis=1)
                top = np.where(np.isfinite(top), top, 0.0)
                shifted = (base - top[:, d.index])[None]

                def curve_cost(log_frac):                 # (trial, set, curve) -> chi-square of each curve
                    lx = np.maximum(log_frac[:, :, d.index] + shifted, LOG_X_MIN)
                    r2 = ((d.y - ev.crossover.log_F(p, lx) + 2.0 * log_gap) / d.s) ** 2
                    return np.nan_to_num(r2, nan=RESIDUAL_GUARD, posinf=RESIDUAL_GUARD) @ onehot

                log_frac = np.broadcast_to(fractions[:, None, None], (fractions.size, *top.shape))
                step = np.max(np.abs(np.diff(fractions)))
                for _ in range(1 + SCREEN_REFINE):
                    per_curve = curve_cost(log_frac)
                    best = np.argmin(per_curve, axis=0)
                    at_best = np.take_along_axis(log_frac, best[None], axis=0)[0]
                    # the next grid around the best value, never past x = 1 - 1e-4 at the top point
                    log_frac = np.minimum(at_best[None] + np.linspace(-step, step, 9)[:, None, None], fractions[-1])
                    step /= 4.0
                cost[rows] = np.take_along_axis(per_curve, best[None], axis=0)[0].sum(axis=1)
                log_C[rows] = at_best - top
        return np.where(np.isfinite(cost), cost, np.inf), log_C

    def distinct_best(unit, cost, n, apart):
        chosen = []
        for k in np.argsort(cost):
            if not np.isfinite(cost[k]) or len(chosen) == n:
                break
            if all(np.max(np.abs(unit[k] - unit[c])) > apart for c in chosen):
                chosen.append(int(k))
        return chosen

    sobol = qmc.Sobol(len(drawn), scramble=True, seed=seed)
    unit = sobol.random(int(samples))
    cost, log_C = screen(to_theta(unit))
    width = 1.0
    for _ in range(SCREEN_ZOOMS):
        width /= 4.0
        parents = distinct_best(unit, cost, 8, width)
        if not parents:
            break
        draw = sobol.random(max(1, int(samples) // 2))
        child = np.clip(unit[np.array(parents)][np.arange(draw.shape[0]) % len(parents)] + (draw - 0.5) * width, 0.0, 1.0)
        c_cost, c_log_C = screen(to_theta(child))
        unit, cost, log_C = np.vstack([unit, child]), np.concatenate([cost, c_cost]), np.vstack([log_C, c_log_C])
    theta = to_theta(unit)
    out = []
    for rank, k in enumerate(distinct_best(unit, cost, keep, 0.05)):
        t = theta[k].copy()
        C = np.exp(log_C[k])
        if ev.anisotropy.tabulated:
            coef = dict(zip(model.anisotropy_names, C))
        else:
            ctx = GuessContext(phis=phis, sigma_a=d.sigma_a, sigma_a_half=1.0, known={}, values={}, C=C)
            coef = ev.anisotropy.guess(ctx)
        for n, v in coef.items():
            if n in names and n not in fixed:
                lo, hi = bounds[n]
                t[names.index(n)] = float(np.clip(v, lo, hi))
        out.append((f"screened {rank} (chi-square {cost[k]:.4g} with C by grid)", t))
    return out


def _guess_sigma_a0(d: _Design) -> float:
    """The perturbation at which ln eta has fallen half way to its minimum, over the scans."""
    if d.sigma_a is None or not np.any(d.sigma_a > 0):
        return 1.0
    halves = []
    scanned = np.flatnonzero(d.sigma_a > 0)
    keys = np.stack([d.phi[scanned], d.log_sigma[scanned]], axis=1)
    _, group = np.unique(keys, axis=0, return_inverse=True)
    group = group.reshape(-1)
    sizes = np.bincount(group)
    for g in np.flatnonzero(sizes >= 2):
        # the scan with its passive point (sigma_a = 0 at the same phi and stress), if there is one
        on = scanned[group == g]
        passive = np.flatnonzero((d.sigma_a == 0) & (d.phi == d.phi[on[0]]) & (d.log_sigma == d.log_sigma[on[0]]))
        c = np.concatenate([passive, on])
        if np.unique(d.sigma_a[c]).size < 3:
            continue
        order = c[np.argsort(d.sigma_a[c])]
        y = d.y[order]
        if y[0] - y.min() < 0.05:
            continue
        below = np.flatnonzero(y <= 0.5 * (y[0] + y.min()))
        halves.append(d.sigma_a[order][below[0]])
    if halves:
        return float(np.median(halves))
    return float(np.median(d.sigma_a[d.sigma_a > 0]))


def _default_bounds(model: ScalingModel, phis: np.ndarray) -> dict[str, tuple[float, float]]:
    """Each piece's default bounds, and max(phi) <= phi0 <= 1."""
    b = {"phi0": (float(phis.max()), 1.0), **model.default_bounds()}
    return {n: b[n] for n in model.parameter_names}


def _initial_guess(d: _Design, model: ScalingModel, phis: np.ndarray, known: Mapping[str, float]) -> dict[str, float]:
    """Starting values from the data alone (x_c = 1 gauge); ``known`` (user initial/fixed) wins.

    phi0 and F0 come from the lowest viscosities; then the onset and perturbation pieces guess
    (a multiplicative g is applied during the scan of sigma0, an additive onset shift is not);
    sigma0 is scanned with every C_i chosen by a grid search; last, the anisotropy piece fits its
    form to those C_i, the additive perturbation scales its shift to sigma0, and the crossover
    starts from F0.
    """
    nphi = phis.size
    curves = _curves(d, nphi)
    phi0, F0 = _guess_phi0_F0(d, phis, curves, known)
    phi0 = float(known.get("phi0", phi0))
    F0 = float(known.get("F0", F0))
    pieces = model.pieces
    ctx = GuessContext(phis=phis, sigma_a=d.sigma_a, sigma_a_half=1.0, known=dict(known),
                       values={"phi0": phi0, "F0": F0})
    if d.sigma_a is not None:
        ctx.sigma_a_half = float(known.get("sigma_a0", _guess_sigma_a0(d)))

    def guess_piece(kind: str) -> None:
        piece = pieces[kind]
        ctx.values.update(piece.guess(ctx))
        ctx.values.update({n: float(known[n]) for n in piece.parameter_names if n in known})

    guess_piece("onset")
    if not pieces["perturbation"].additive:
        guess_piece("perturbation")
    log_g = np.zeros(d.phi.size)
    if d.sigma_a is not None:
        log_g = log_g + pieces["perturbation"].log_g(ctx.values, d.sigma_a)

    finite_sigma = np.exp(d.log_sigma[np.isfinite(d.log_sigma)])
    if "sigma0" in known:
        coarse = np.array([float(known["sigma0"])])
    elif finite_sigma.size:
        # the onset lies inside the measured stresses; quantiles ignore extreme outliers (1e-300)
        lo, hi = np.quantile(finite_sigma, [0.05, 0.95])
        coarse = np.geomspace(lo / 3, hi * 3, 13)
    else:
        coarse = np.array([1.0])

    def score(sigma0: float):
        log_f = pieces["onset"].log_f(ctx.values, d.log_sigma, sigma0)
        C, cost = _guess_C(d, curves, phi0, F0, log_f + log_g)
        return cost, C

    scored = [(score(s0), s0) for s0 in coarse]
    (cost, C), sigma0 = min(scored, key=lambda t: t[0][0])
    if coarse.size > 1:
        # refine between the neighbours of the best coarse value
        step = np.log(coarse[1] / coarse[0])
        fine = np.exp(np.log(sigma0) + np.linspace(-step, step, 9))
        (cost, C), sigma0 = min([(score(s0), s0) for s0 in fine] + [((cost, C), sigma0)], key=lambda t: t[0][0])
    ctx.values["sigma0"] = float(sigma0)
    ctx.C = C
    guess_piece("anisotropy")
    if pieces["perturbation"].additive:
        guess_piece("perturbation")
    guess_piece("crossover")
    return ctx.values


# --------------------------------------------------------------------------------------------
# one least-squares pass
# --------------------------------------------------------------------------------------------
def _make_params(names, values, bounds, fixed) -> lmfit.Parameters:
    params = lmfit.Parameters()
    for n in names:
        lo, hi = bounds[n]
        v = float(fixed.get(n, values[n]))
        if n in fixed:
            lo, hi = min(lo, v), max(hi, v)    # lmfit would clip a fixed value silently
        else:
            # a start on a bound stalls the trust region; start just inside
            span = hi - lo if np.isfinite(hi - lo) else max(abs(v), 1.0)
            v = float(np.clip(v, lo + 1e-9 * span if np.isfinite(lo) else v, hi - 1e-9 * span if np.isfinite(hi) else v))
        params.add(n, value=v, min=lo, max=hi, vary=n not in fixed)
    return params


def _least_squares(ev: _Evaluator, d: _Design, params: lmfit.Parameters, loss: str, scale_covar: bool,
                   max_nfev: int | None = None, analytic: bool = True, tol: float = 1e-8,
                   x_scale="jac") -> lmfit.minimizer.MinimizerResult:
    """One scipy least_squares (trust region reflective) pass through lmfit, analytic Jacobian by default."""
    names = ev.names

    def residual(pars: lmfit.Parameters) -> np.ndarray:
        theta = np.array([pars[n].value for n in names])
        return ev.residual(theta, d)

    vary = [i for i, n in enumerate(names) if params[n].vary]

    def jacobian(pars: lmfit.Parameters) -> np.ndarray:
        theta = np.array([pars[n].value for n in names])
        return ev.residual_jacobian(theta, d)[:, vary]

    mini = lmfit.Minimizer(residual, params, scale_covar=scale_covar)
    # a pass that crawls (a start deep in the jammed continuation) is cut short; a typical pass
    # with the analytic Jacobian needs 30-150 evaluations. lmfit takes square roots of the covariance's
    # diagonal, negative where it is singular; the fit says that in its own words (no covariance error)
    with np.errstate(invalid="ignore"):
        return mini.minimize(method="least_squares", loss=loss, x_scale=x_scale, max_nfev=max_nfev or MAX_NFEV,
                             ftol=tol, xtol=tol, gtol=tol,
                             jac=jacobian if analytic else "2-point")


# --------------------------------------------------------------------------------------------
# the result
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class CollapseFit:
    """A fitted scaling collapse. All attributes are read-only.

    Attributes
    ----------
    model : ScalingModel
        The fitted form (x_c = 1 gauge); for ``per_phi`` its ``phis`` are the fitted volume
        fractions and ``C_i`` belongs to ``model.phis[i]``.
    params, stderr, stderr_bootstrap, stderr_mcmc : dict
        Best-fit values and standard errors by name (NaN for fixed parameters;
        ``stderr_bootstrap``/``stderr_mcmc`` are None when not computed).
    correlation : pandas.DataFrame
        Correlation matrix of the parameters (NaN rows/columns for fixed ones).
    vary : dict of bool; bounds : dict of (lower, upper)
    mask, reasons : numpy.ndarray
        Per point of the input dataset: used in the fit, and why not.
    x, F, residuals : numpy.ndarray
        Per point of the input dataset: scaling variable, eta_r (phi0 - phi)^2, weighted residual
        in ln eta (NaN where not used).
    log_error : numpy.ndarray
        Per point: the standard error of ln eta from the error model (NaN where not used).
    chisqr, redchi, aic, bic : float; n_data, n_varys : int; success : bool
        Fit statistics of the final pass (lmfit definitions).
    """

    model: ScalingModel
    params: dict
    stderr: dict
    stderr_bootstrap: dict | None
    stderr_mcmc: dict | None
    correlation: pd.DataFrame
    vary: dict
    bounds: dict
    selection: Selection
    mask: np.ndarray
    reasons: np.ndarray
    x: np.ndarray
    F: np.ndarray
    residuals: np.ndarray
    log_error: np.ndarray
    chisqr: float
    redchi: float
    aic: float
    bic: float
    n_data: int
    n_varys: int
    success: bool
    message: str
    uncertainty: str
    error_model: ErrorModel
    loss: str
    flow: xr.Dataset = field(repr=False)
    eta_solvent: float | None = None
    x_c_report: float | None = None
    nfev: int = 0
    bootstrap_samples: np.ndarray | None = field(default=None, repr=False)
    mcmc_samples: np.ndarray | None = field(default=None, repr=False)
    mcmc_info: dict | None = None
    identifiability: Identifiability | None = field(default=None, repr=False)
    workflow: str = "staged"
    warnings: tuple = ()
    bootstrap_info: dict | None = None

    @property
    def parameter_names(self) -> list[str]:
        return list(self.params)

    def plot(self, ax=None, **kwargs):
        """Draw the collapse F against x (see :func:`scalingrheo.plotting.plot_collapse_fit`); returns the Axes."""
        from scalingrheo.plotting import plot_collapse_fit

        return plot_collapse_fit(self, ax=ax, **kwargs)

    def _repr_png_(self) -> bytes:
        import matplotlib.pyplot as plt

        from scalingrheo.plotting import figure_png

        fig, ax = plt.subplots(figsize=(5.5, 4.2))
        self.plot(ax=ax)
        return figure_png(fig)

    def table(self) -> pd.DataFrame:
        """Parameters as a table.

        Columns: value, stderr (covariance), bootstrap, mcmc (when run), relative error, and from the
        identifiability analysis ``interval_95_lower``/``interval_95_upper`` (NaN on a side the data
        do not bound), ``interval_method`` (profile or covariance), ``precision`` with
        ``precision_measure`` (the 95 % interval's width: "decades", log10(upper/lower), for positive
        parameters, "relative_width", (upper - lower)/|value|, otherwise; NaN where open; see
        :func:`scalingrheo.identifiability.precision`), ``verdict`` (one of
        :data:`scalingrheo.identifiability.VERDICTS`) and ``level_95`` (the chi-square rise that defines
        the 95 % interval: calibrated per parameter with ``calibrate=K``); then vary and the bounds.
        """
        names = self.parameter_names
        df = pd.DataFrame({"value": [self.params[n] for n in names], "stderr": [self.stderr[n] for n in names]}, index=names)
        df["bootstrap"] = [self.stderr_bootstrap[n] for n in names] if self.stderr_bootstrap else np.nan
        if self.stderr_mcmc:
            df["mcmc"] = [self.stderr_mcmc[n] for n in names]
        with np.errstate(divide="ignore", invalid="ignore"):
            df["relative error"] = df["stderr"] / df["value"].abs()
        ident = self.identifiability
        if ident is not None:
            side = lambda n, k: np.nan if ident.interval_95[n][k] is None else ident.interval_95[n][k]  # noqa: E731
            df["interval_95_lower"] = [side(n, 0) for n in names]
            df["interval_95_upper"] = [side(n, 1) for n in names]
            df["interval_method"] = [ident.method[n] for n in names]
            prec = [ident.precision.get(n) or {} for n in names]
            df["precision"] = [np.nan if p.get("value") is None else p["value"] for p in prec]
            df["precision_measure"] = [p.get("measure", "") for p in prec]
            df["verdict"] = [ident.verdicts[n] for n in names]
            # the chi-square rise that defines each 95 % interval (a calibrated one where fit with calibrate=K)
            df["level_95"] = [ident.profiles[n].levels["95"] if n in ident.profiles else
                              (ident.levels.get("95", np.nan) if self.vary[n] else np.nan) for n in names]
        df["vary"] = [self.vary[n] for n in names]
        df["lower"] = [self.bounds[n][0] for n in names]
        df["upper"] = [self.bounds[n][1] for n in names]
        df.index.name = "parameter"
        return df

    def ensemble(self, n: int = 200, *, seed: int = 0, source: str = "auto") -> pd.DataFrame:
        """``n`` parameter sets that the data allow, for propagating the fit's uncertainty (phase diagrams).

        Parameters
        ----------
        n : int
            Number of parameter sets.
        seed : int
            Seed of the draws.
        source : {"auto", "mcmc", "bootstrap", "profile"}
            "mcmc": draws from the chain (parameters the chain held keep their best-fit values; "auto" uses
            only a converged chain that held nothing, since a chain conditional on held parameters
            leaves out their uncertainty); "bootstrap":
            draws from the replicates that did not run away; "profile": draws from the minima within
            the chi-square margin, their covariance, and uniform over the profile ranges of the
            parameters that are not determined
            (:func:`scalingrheo.identifiability.profile_draws`). "auto": the first available of a
            converged MCMC chain that held no parameter, a bootstrap with at least 20 replicates used, the profiles.

        Returns
        -------
        pandas.DataFrame
            One row per parameter set, one column per parameter (x_c = 1 gauge); ``attrs["source"]``
            says where they came from.
        """
        from scalingrheo.identifiability import profile_draws

        names = self.parameter_names
        rng = np.random.default_rng(seed)
        if source == "auto":
            if (self.mcmc_samples is not None and self.mcmc_info and self.mcmc_info.get("converged_50_tau")
                    and not self.mcmc_info.get("held")):
                source = "mcmc"
            elif self.bootstrap_samples is not None and len(self.bootstrap_samples) >= 20:
                source = "bootstrap"
            else:
                source = "profile"
        if source == "mcmc":
            if self.mcmc_samples is None:
                raise CollapseFitError("no MCMC chain: fit with mcmc=... first")
            chain = self.mcmc_samples[rng.integers(0, len(self.mcmc_samples), size=n)]
            var = self.mcmc_info["parameters"]
            out = pd.DataFrame([self.params] * n, columns=names)
            for j, v in enumerate(var):
                out[v] = chain[:, j]
        elif source == "bootstrap":
            if self.bootstrap_samples is None or not len(self.bootstrap_samples):
                raise CollapseFitError("no bootstrap replicates: fit with bootstrap=... first")
            pick = self.bootstrap_samples[rng.integers(0, len(self.bootstrap_samples), size=n)]
            out = pd.DataFrame(pick, columns=names)
            out = out.fillna({k: self.params[k] for k in names})   # C of curves a replicate did not draw
        elif source == "profile":
            if self.identifiability is None:
                raise CollapseFitError("no identifiability analysis: fit with identify=True")
            out = profile_draws(self.identifiability, self.params, self.bounds, n, seed)
        else:
            raise CollapseFitError(f"source must be auto, mcmc, bootstrap or profile, got {source!r}")
        out.attrs["source"] = source
        return out

    @property
    def verdicts(self) -> dict[str, str]:
        """``{parameter: verdict}`` for every parameter of the model (see :meth:`verdict`)."""
        return {n: self.verdict(n) for n in self.parameter_names}

    def verdict(self, name: str) -> str:
        """The identifiability verdict of one parameter ("fixed" when held, "not assessed" without identify)."""
        if not self.vary[name]:
            return "fixed"
        return self.identifiability.verdicts[name] if self.identifiability is not None else "not assessed"

    def predict(self, phi, sigma, sigma_a=None) -> np.ndarray:
        """Predicted viscosity, in the units of the fitted data.

        Parameters
        ----------
        phi : array_like
            Volume fraction (for ``per_phi``, one of ``model.phis``).
        sigma : array_like
            Stress in the units of the data (sigma* or Pa); ``inf`` allowed.
        sigma_a : array_like, optional
            Perturbation level (same units as the data); None means none (g = 1).

        Returns
        -------
        numpy.ndarray
            eta_r (or eta in Pa s when the data gave eta) broadcast over the inputs; inf where the
            model is jammed.
        """
        if sigma_a is None or self.model.perturbation is None:
            phi, sigma = np.broadcast_arrays(np.asarray(phi, dtype=float), np.asarray(sigma, dtype=float))
            sa = None
        else:
            phi, sigma, sa = np.broadcast_arrays(np.asarray(phi, dtype=float), np.asarray(sigma, dtype=float),
                                                 np.asarray(sigma_a, dtype=float))
        shape = phi.shape
        # models.py's crossover assigns into arrays: evaluate on 1-d copies and restore the shape
        flat = lambda a: None if a is None else np.array(a, dtype=float).reshape(-1)  # noqa: E731
        eta_r = self.model.eta_r(self.params, flat(phi), flat(sigma), flat(sa)).reshape(shape)
        return eta_r * (self.eta_solvent or 1.0)

    def parameters_in_gauge(self, x_c: float) -> dict[str, float]:
        """Parameters in the normalization where the critical scaling variable is ``x_c`` (models.to_gauge)."""
        return to_gauge(self.params, self.model, x_c)

    def to_dataset(self) -> xr.Dataset:
        """The fit as a valid ``collapse_result`` dataset (x_c attribute: ``x_c_report`` or 1)."""
        names = self.parameter_names
        flow = self.flow
        data = {
            "parameter": names, "parameter_b": names,
            "value": [self.params[n] for n in names],
            "stderr": [self.stderr[n] for n in names],
            "vary": [self.vary[n] for n in names],
            "lower": [self.bounds[n][0] for n in names],
            "upper": [self.bounds[n][1] for n in names],
            "correlation": self.correlation.loc[names, names].to_numpy(),
            "phi": flow["phi"].values,
            "selected": self.mask, "exclusion": self.reasons,
            "x": self.x, "F": self.F, "residual": self.residuals,
        }
        if perturbation_name(flow) is not None:
            data["scan"] = scan_labels(flow)
        if self.stderr_bootstrap:
            data["stderr_bootstrap"] = [self.stderr_bootstrap[n] for n in names]
        if self.stderr_mcmc:
            data["stderr_mcmc"] = [self.stderr_mcmc[n] for n in names]
        ident = self.identifiability
        if ident is not None:
            for level, ints in (("68", ident.interval_68), ("95", ident.interval_95)):
                for k, side in enumerate(("lower", "upper")):
                    data[f"interval_{level}_{side}"] = [np.nan if ints[n][k] is None else ints[n][k] for n in names]
            data["verdict"] = [ident.verdicts[n] for n in names]
            data["interval_method"] = [ident.method[n] for n in names]
        variable_attrs = {}
        for name in (stress_name(flow), viscosity_name(flow), perturbation_name(flow)):
            if name is not None:
                data[name] = flow[name].values
        if "perturbation" in flow:
            variable_attrs["perturbation"] = {"units": flow["perturbation"].attrs.get("units", "1")}
        source = flow.encoding.get("source") or f"{flow.attrs.get('origin', 'unknown')} ({flow.attrs.get('created', '')})"
        attrs = {
            "model": self.model.to_json(), "selection": self.selection.to_json(), "uncertainty": self.uncertainty,
            "source_data": str(source), "n_data": int(self.n_data), "n_varys": int(self.n_varys),
            "chisqr": float(self.chisqr), "redchi": float(self.redchi), "aic": float(self.aic), "bic": float(self.bic),
            "success": bool(self.success), "x_c": float(self.x_c_report if self.x_c_report is not None else 1.0),
            "error_model": self.error_model.to_json(), "loss": self.loss,
        }
        if self.eta_solvent is not None:
            attrs["eta_solvent"] = float(self.eta_solvent)
        if self.mcmc_info:
            attrs["mcmc"] = json.dumps(self.mcmc_info, default=float)
        if ident is not None:
            from scalingrheo.results import jsonable

            attrs["identifiability"] = json.dumps(jsonable(ident.to_json()), allow_nan=False)
        attrs["warnings"] = json.dumps(list(self.warnings))
        return COLLAPSE_RESULT.build(data, attrs, variable_attrs=variable_attrs)


# --------------------------------------------------------------------------------------------
# the collapse transform
# --------------------------------------------------------------------------------------------
def to_collapse(params: Mapping[str, float], model: ScalingModel, phi, sigma, eta_r, sigma_a=None) -> tuple[np.ndarray, np.ndarray]:
    """Map data to the master-curve plane: (phi, sigma, sigma_a, eta_r) -> (x, F).

    Parameters
    ----------
    params : mapping
        Model parameters (x_c = 1 gauge).
    model : ScalingModel
    phi, sigma, eta_r : array_like
        Volume fraction, stress (sigma*, or Pa with sigma0 in Pa; ``inf`` allowed) and relative
        viscosity.
    sigma_a : array_like, optional
        Perturbation level (None: g = 1).

    Returns
    -------
    x, F : numpy.ndarray
        x = f C g/(phi0 - phi) (inf at or above phi0) and F = eta_r (phi0 - phi)^2.
    """
    phi = np.asarray(phi, dtype=float)
    x = model.x(params, phi, sigma, sigma_a)
    F = np.asarray(eta_r, dtype=float) * (params["phi0"] - phi) ** 2
    return x, F


def from_collapse(params: Mapping[str, float], phi, F) -> np.ndarray:
    """Inverse of the viscosity part of :func:`to_collapse`: eta_r = F/(phi0 - phi)^2 (inf at or above phi0)."""
    phi = np.asarray(phi, dtype=float)
    gap = params["phi0"] - phi
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.asarray(F, dtype=float) / gap**2
    return np.where(gap > 0, out, np.inf)


# --------------------------------------------------------------------------------------------
# the fit
# --------------------------------------------------------------------------------------------
def _prepare(flow: xr.Dataset, mask: np.ndarray, eta_solvent: float | None):
    stress = np.asarray(flow[stress_name(flow)].values, dtype=float)
    eta_name = viscosity_name(flow)
    eta = np.asarray(flow[eta_name].values, dtype=float)
    err_name = f"{eta_name}_err"
    eta_err = np.asarray(flow[err_name].values, dtype=float) if err_name in flow else None
    if eta_name == "eta" and eta_solvent is not None:
        if not eta_solvent > 0:
            raise CollapseFitError(f"eta_solvent must be a positive viscosity in Pa s, got {eta_solvent!r}")
        eta = eta / eta_solvent
        eta_err = None if eta_err is None else eta_err / eta_solvent
    pert = perturbation_name(flow)
    sa = np.asarray(flow[pert].values, dtype=float) if pert else None
    phi_err = np.asarray(flow["phi_err"].values, dtype=float) if "phi_err" in flow else None
    return stress, eta, eta_err, sa, phi_err


#: A curve "thickens" when ln eta rises with stress, above its lowest value at smaller stresses,
#: by more than this many error bars (or 5 %).
THICKENING_SIGMAS = 3.0


def _refuse_degenerate(d: _Design, phis: np.ndarray, model: ScalingModel, fixed: Mapping[str, float],
                       unweighted: bool = False) -> None:
    """Refuse data from which the onset cannot be fitted: one stress only, or no curve that thickens.

    Held onset parameters (``sigma0`` and ``beta`` both fixed) lift the refusal. For data without
    error bars (``unweighted``: every s is 1, a unit weight rather than an error) the scatter of
    ln eta is estimated from the differences between neighbouring points of each curve instead.
    """
    if "sigma0" in fixed and "beta" in fixed:
        return
    finite = np.isfinite(d.log_sigma)
    if np.unique(np.round(d.log_sigma[finite], 9)).size < 2:
        raise CollapseFitError("every selected point is at one stress: the onset (sigma0, beta) and the crossover cannot "
                               "be determined; fit flow curves over a range of stresses, or fix sigma0 and beta")
    passive = np.ones(d.phi.size, bool) if d.sigma_a is None else d.sigma_a == 0
    curves = []
    for i in range(phis.size):
        c = np.flatnonzero((d.index == i) & passive & finite)
        if c.size >= 2:
            curves.append(c[np.argsort(d.log_sigma[c], kind="stable")])
    if unweighted and curves:
        # robust scatter of ln eta: the median absolute neighbour difference (a trend only inflates it)
        steps = np.concatenate([np.abs(np.diff(d.y[c])) for c in curves])
        scatter = 1.4826 * float(np.median(steps)) / np.sqrt(2.0)
    rises = []
    for c in curves:
        # the largest rise of ln eta above its lowest value at smaller stresses (thinning, then thickening, counts)
        y = d.y[c]
        s = scatter if unweighted else float(np.median(d.s[c]))
        rises.append(np.max(y - np.minimum.accumulate(y)) / max(s * THICKENING_SIGMAS, 0.05))
    if rises and max(rises) < 1.0:
        raise CollapseFitError("no curve thickens: the viscosity does not rise with stress by more than "
                               f"{THICKENING_SIGMAS:g} error bars (or 5 %) at any volume fraction, so the onset stress, "
                               "C(phi) and the crossover are not determined by these data; fix sigma0 and beta to fit the rest")


def _retry(ev, d, res, loss, scale_covar, stages):
    """Up to RETRIES more passes, alternating unit and Jacobian scaling, while the fit has not converged."""
    for attempt in range(RETRIES):
        if res.success:
            break
        # a stall in a narrow valley (points within ~1e-4 of x_c): Jacobian scaling adapts the
        # trust region to the steepest directions; alternating with unit scaling lets the others move
        scale = 1.0 if attempt % 2 == 0 else "jac"
        retry = _least_squares(ev, d, res.params, loss, scale_covar, x_scale=scale)
        if retry.chisqr > res.chisqr:
            break
        res = retry
        stages.append(f"retried (x_scale {scale})")
    return res


def _best_of_delta_starts(ev, d, values, all_bounds, fixed, known, loss, scale_covar, stages, label):
    """One pass per delta start (DELTA_STARTS) with a loose tolerance; the best one, polished."""
    names = ev.names
    starts = [values]
    if "delta" in names and "delta" not in known and "delta" not in fixed:
        # the exponent is the one strongly non-linear direction (several local minima when the data
        # stay far from x_c): start on both sides of the Wyart-Cates value 2 and keep the best
        starts = [dict(values, delta=d0) for d0 in DELTA_STARTS]
    res = None
    for start in starts:
        trial = _least_squares(ev, d, _make_params(names, start, all_bounds, fixed), loss, scale_covar,
                               tol=1e-5 if len(starts) > 1 else 1e-8)
        if res is None or trial.chisqr < res.chisqr:
            res = trial
    if len(starts) > 1:
        tried = ", ".join(f"{start['delta']:g}" for start in starts)
        stages.append(f"{label} (delta started at {tried})")
    else:  # one start (delta known, fixed, or absent: wyart_cates has none)
        stages.append(label)
    if len(starts) > 1 or not res.success:
        res = _least_squares(ev, d, res.params, loss, scale_covar)
        stages.append("polished")
    return res


def _joint_fit(ev, d, guess, all_bounds, fixed, known, loss, scale_covar):
    """Every parameter free at once from the data-derived guesses (``workflow="joint"``)."""
    stages = []
    res = _best_of_delta_starts(ev, d, dict(guess), all_bounds, fixed, known, loss, scale_covar, stages,
                                ev.model.crossover)
    return _retry(ev, d, res, loss, scale_covar, stages), stages


def _low_stress_phi0_F0(d: _Design, phis: np.ndarray, known: Mapping[str, float]) -> dict[str, float]:
    """phi0 and F0 from the frictionless divergence: ln eta = ln F0 - 2 ln(phi0 - phi) at the lowest stresses.

    Per curve the points at its lowest stress (without perturbation when there is one) are used;
    nothing is returned with fewer than two curves or when phi0 (or F0) is given.
    """
    from scipy.optimize import least_squares

    rows = []
    for i in range(phis.size):
        c = np.flatnonzero((d.index == i) & np.isfinite(d.log_sigma) & ((d.sigma_a == 0) if d.sigma_a is not None else True))
        if c.size:
            rows.append(c[d.log_sigma[c] <= d.log_sigma[c].min() + 1e-9])
    if len(rows) < 2 or ("phi0" in known and "F0" in known):
        return {}
    rows = np.concatenate(rows)
    phi, y, s = d.phi[rows], d.y[rows], d.s[rows]
    lo = phis.max() + GAP_MIN
    phi0_in, F0_in = known.get("phi0"), known.get("F0")

    def split(v):
        phi0 = phi0_in if phi0_in is not None else lo + np.exp(v[0])
        return phi0, (F0_in if F0_in is not None else np.exp(v[-1]))

    def resid(v):
        phi0, F0 = split(v)
        return (y - np.log(F0) + 2.0 * np.log(phi0 - phi)) / s

    phi0_g = phi0_in if phi0_in is not None else phis.max() + 0.05
    F0_g = F0_in if F0_in is not None else float(np.median(np.exp(y) * (phi0_g - phi) ** 2))
    v0 = ([] if phi0_in is not None else [np.log(phi0_g - lo)]) + ([] if F0_in is not None else [np.log(F0_g)])
    fit = least_squares(resid, np.array(v0), method="lm" if len(v0) <= len(rows) else "trf")
    phi0, F0 = split(fit.x)
    if not (np.isfinite(phi0) and phi0 <= 1.0 and np.isfinite(F0) and F0 > 0):
        return {}
    return {"phi0": float(phi0), "F0": float(F0)}


def _low_stress_start(d: _Design, phis: np.ndarray, known: Mapping[str, float]) -> dict[str, float]:
    """phi0 and F0 from the low-stress divergence (:func:`_low_stress_phi0_F0`), those the user did not give."""
    return {k: v for k, v in _low_stress_phi0_F0(d, phis, known).items() if k not in known}


def _staged_fit(ev, d, model, phis, guess, all_bounds, fixed, known, loss, scale_covar):
    """The staged workflow (``workflow="staged"``): the parameters in the order the data fix them.

    (1) phi0 and F0 from the low-stress (frictionless) divergence; (2) sigma0, beta, C and the
    perturbation with phi0, F0 and the crossover held; (3) C and the crossover with sigma0 and
    beta held; (4) a joint polish of everything. Parameters given by the user (``initial``,
    ``fixed``) keep their values as starts or holds throughout.
    """
    names = ev.names
    stages = []
    values = dict(guess)
    low = _low_stress_start(d, phis, known)
    if low:
        values.update(low)
        stages.append(f"phi0 {values['phi0']:.4g} and F0 from the lowest stresses")
        # the guesses again from that phi0 and F0 (the crossover's A starts at F0)
        values.update(_initial_guess(d, model, phis, {**known, "phi0": values["phi0"], "F0": values.get("F0", guess.get("F0", 1.0))}))
        values.update(low)
        values.update(known)
    crossover = [n for n in ("F0", "A", "delta", "w") if n in names]
    hold = {n: values[n] for n in ["phi0", *crossover] if n not in fixed}
    res = _least_squares(ev, d, _make_params(names, values, all_bounds, {**fixed, **hold}), loss, scale_covar)
    values.update({n: float(res.params[n].value) for n in names})
    stages.append("onset, C and perturbation with phi0 and the crossover held")
    hold = {n: values[n] for n in ("sigma0", "beta", "phi0") if n in names and n not in fixed}
    res = _best_of_delta_starts(ev, d, values, all_bounds, {**fixed, **hold}, known, loss, scale_covar, stages,
                                "C and crossover with the onset and phi0 held")
    values.update({n: float(res.params[n].value) for n in names})
    res = _least_squares(ev, d, _make_params(names, values, all_bounds, fixed), loss, scale_covar)
    stages.append("joint polish")
    return _retry(ev, d, res, loss, scale_covar, stages), stages



@_one_blas_thread
def fit_collapse(
    flow: xr.Dataset,
    model: ScalingModel | None = None,
    *,
    crossover: str = "ramaswamy",
    anisotropy: str = "per_phi",
    perturbation: str | None = "auto",
    initial: Mapping[str, float] | None = None,
    fixed: Mapping[str, float] | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    selection: Selection | None = None,
    error_model: ErrorModel | None = None,
    loss: str = "linear",
    bootstrap: int = 0,
    mcmc: bool | int | Mapping = 0,
    seed: int = 0,
    progress: bool = False,
    x_c_report: float | None = None,
    eta_solvent: float | None = None,
    workflow: str = "staged",
    identify: bool = True,
    starts: int = 4,
    profile_all: int = 0,
    smoothness: float = 0.0,
    calibrate: int = 0,
) -> CollapseFit:
    """Fit the scaling collapse to a flow-curve set.

    Parameters
    ----------
    flow : xarray.Dataset
        A ``flow_curves`` dataset: ``sigma_star``/``eta_r`` or ``sigma`` (Pa)/``eta`` (Pa s),
        optionally ``sigma_a_star`` or ``perturbation``.
    model : ScalingModel, optional
        The form to fit. Default: built from ``crossover``, ``anisotropy`` and ``perturbation``.
        For ``per_phi`` the volume fractions are always those of the selected points (sorted),
        so ``C_i`` belongs to the i-th smallest fitted phi.
    crossover : {"ramaswamy", "asymptote", "wyart_cates"}
    anisotropy : {"per_phi", "linear", "quadratic"}
    perturbation : {"auto", None, "stretched_exp", "onset_shift"}
        "auto": no perturbation variable, or all selected levels zero -> no g (and no g
        parameters); otherwise "stretched_exp".
    initial : dict, optional
        Starting values that replace the data-derived guesses.
    fixed : dict, optional
        Parameters held at the given values (e.g. ``{"C_0": 0.05}``, ``{"delta": 1.48}``).
    bounds : dict of (lower, upper), optional
        Replace the default bounds (sigma0, sigma_a0, C_i, F0, A >= 0; 0.05 <= beta, delta <= 10;
        max(phi) <= phi0 <= 1; ...).
    selection : Selection, optional
        Which points to fit (default :class:`Selection()`).
    error_model : ErrorModel, optional
        Weights of the residuals (default :class:`ErrorModel()`: measurement errors, phi_err).
    loss : {"linear", "soft_l1", "huber", "cauchy"}
        scipy least_squares loss on the weighted residuals (f_scale = 1, i.e. one error bar).
    bootstrap : int
        Bootstrap replicates over whole phi curves (0: none).
    mcmc : bool, int or dict
        ``True``: an emcee chain with the defaults :data:`MCMC_DEFAULTS` (run until converged, at most
        20000 steps; the parameters the data do not determine held at the best fit); an int: that
        many steps; a dict: any of ``steps`` (int or "auto"), ``max_steps``, ``check_every``,
        ``walkers``, ``burn``, ``thin``, ``hold`` ("undetermined", "none" or a list of names).
        0/False: none. See :func:`_mcmc`.
    seed : int
        Seed of bootstrap and MCMC.
    progress : bool
        tqdm progress bars for bootstrap and MCMC.
    x_c_report : float, optional
        x_c of the normalization to report in ``to_dataset()`` (the attribute ``x_c``); the fit
        itself is always in the x_c = 1 gauge.
    eta_solvent : float, optional
        Solvent viscosity in Pa s, for data given as ``eta`` (Pa s): the fit then uses
        eta_r = eta/eta_solvent. Without it eta is fitted as it is, and F0 and A carry units of
        Pa s (an overall viscosity scale is exactly degenerate with F0 and A, so a separate free
        scale would not be identifiable). phi0, C, f, g and delta are the same either way.
    workflow : {"staged", "joint"}
        "staged" (default): the parameters in the order the data fix them (see Notes);
        "joint": every parameter free at once from the data-derived guesses.
    identify : bool
        Run the identifiability analysis (default True): a multistart search, profile chi-squares
        of the shared parameters, 68 %/95 % intervals and a verdict per parameter, the sloppy
        combinations (:mod:`scalingrheo.identifiability`). Its result is ``fit.identifiability``,
        in ``fit.table()`` and in ``to_dataset()``. False: covariance only, verdicts "not assessed".
    starts : int
        Spread starting points of the multistart, besides the data-derived guesses and their
        variants with other delta and w (:data:`DELTA_STARTS`, :data:`W_STARTS`); default 4.
        ``starts=0`` also switches the screening search off.
    profile_all : int
        Profile every parameter, the per-phi C_i too, when there are at most this many free
        parameters (default 0: the C_i get covariance intervals, hulled over the minima within the
        margin; profiles of the shared parameters cost far less than of 25 C_i).
    smoothness : float
        With ``anisotropy="per_phi"`` and no ``model``: the penalty lambda of
        :class:`~scalingrheo.models.ScalingModel` (lambda x the second difference of ln C; default 0).
    calibrate : int
        Replicates of a parametric bootstrap that calibrates the profile levels per parameter
        (default 0: the chi-square(1) or F(1, n - p) levels). The shared parameters that are
        ``determined`` get the 68 % and 95 % quantiles of their profile statistic over K synthetic
        sets drawn from the best fit as levels (:func:`scalingrheo.identifiability.calibrate_levels`;
        it costs K x (1 + their number) refits); ``fit.identifiability.calibration`` says which
        levels were used. At least 100 for a stable 95 % level (fewer is said in a warning).

    Returns
    -------
    CollapseFit

    Raises
    ------
    CollapseFitError
        No usable points, more free parameters than points, ``per_phi`` with a single volume
        fraction while neither ``C_0`` nor ``phi0`` is fixed (then C and phi0 are degenerate), a
        fixed value outside its bounds (phi0 below the data), every point at one stress, or data
        in which no curve thickens (the onset and the crossover are then not in the data).
    lmfit / schema errors
        For an invalid dataset (:class:`data_schema.SchemaError`).

    Warns
    -----
    FewPointsWarning
        A fitted volume fraction has fewer than :data:`MIN_POINTS_PER_CURVE` points.
    IdentifiabilityWarning
        One plain sentence each: a singular covariance, a parameter at a bound, parameters not
        determined or bounded on one side only, other minima within the chi-square margin, a
        lower minimum found by the multistart or a profile, a 95 % region that is not connected,
        the calibrated levels used (and too few replicates for them), runaway bootstrap replicates,
        an MCMC chain that has not converged. The same sentences are in ``fit.warnings``.

    Notes
    -----
    Guesses from the data: phi0 and F0 from the lowest viscosity of each curve (eta^-1/2 linear
    in phi), sigma_a0 from the half-way drop of the activity scans, and sigma0 from a scan (13
    values over the measured stresses, then 9 around the best) in which, for each value, every
    C_i is chosen by a vectorized grid search of the Wyart-Cates residual.

    The staged workflow then runs: (1) phi0 and F0 from the low-stress (frictionless)
    divergence, ln eta = ln F0 - 2 ln(phi0 - phi) at the lowest stress of each curve; (2) sigma0,
    beta, C and the perturbation with phi0 and the crossover held; (3) C and the crossover with
    sigma0, beta and phi0 held, from three starting values of delta (:data:`DELTA_STARTS`, both
    sides of the singular delta = 2 of the Ramaswamy form), the best one polished; (4) a joint
    polish of everything. The joint workflow runs (3) with every parameter free. If a pass has
    not converged (a narrow valley carved by points within ~1e-4 of x_c), up to :data:`RETRIES`
    more passes alternate unit and Jacobian parameter scaling; when the phi error term is used,
    one more pass reweights at the new phi0. Each pass uses the analytic Jacobian
    (:meth:`_Evaluator.log_eta_grad`) and at most :data:`MAX_NFEV` evaluations.

    The identifiability analysis refits from the guesses (with each delta start) and from
    ``starts`` spread points; every distinct minimum within chi-square 3.84 x scale of the best is
    kept (scale: the reduced chi-square when the error scale is estimated, ErrorModel.scale_covar,
    else 1), and the fit moves to the lowest one found (also by a profile). Then a screening
    search (:func:`_screened_starts`: 1024 sets of the shared parameters over a wide box, each with
    its C_i profiled out by a grid search) gives :data:`SCREEN_STARTS` more starts; where one of
    them reaches a lower minimum, the analysis is redone from there and a warning says so. The
    verdicts come from the profiles of the final optimum, merged with those started from the other
    minima. The stages are listed at the end of ``uncertainty``.
    """
    FLOW_CURVES.validate(flow)
    if workflow not in WORKFLOWS:
        raise CollapseFitError(f"workflow must be one of {WORKFLOWS}, got {workflow!r}")
    if loss not in LOSSES:
        raise ValueError(f"loss must be one of {LOSSES}, got {loss!r}")
    if int(calibrate) < 0 or (calibrate and not identify):
        raise CollapseFitError(f"calibrate = {calibrate!r}: the calibration replicates must be >= 0 and need the "
                               "identifiability analysis (identify=True, not --no-identify)")
    if mcmc:
        _mcmc_options(mcmc)      # a bad option is refused before the fit runs
    selection = selection or Selection()
    error_model = error_model or ErrorModel()
    initial, fixed = dict(initial or {}), dict(fixed or {})
    mask, reasons = selection.apply(flow)
    rows = np.flatnonzero(mask)
    if rows.size == 0:
        counts = pd.Series(reasons).value_counts().to_dict()
        raise CollapseFitError(f"no point is left to fit after the selection (reasons: {counts}); relax the Selection")
    stress, eta, eta_err, sa_all, phi_err = _prepare(flow, mask, eta_solvent)
    phi_all = np.asarray(flow["phi"].values, dtype=float)
    phis = np.unique(np.round(phi_all[rows], 9))

    if model is None:
        if perturbation == "auto":
            perturbation = None if sa_all is None or not np.any(sa_all[rows] > 0) else "stretched_exp"
        model = ScalingModel(crossover, anisotropy, perturbation, phis=tuple(phis) if anisotropy == "per_phi" else (),
                             smoothness=smoothness)
    model = model.for_data(phis, None if sa_all is None else sa_all[rows])
    if model.perturbation is not None and sa_all is None:
        raise CollapseFitError(f"the model has perturbation {model.perturbation!r} but the dataset has no sigma_a_star or perturbation variable")
    if model.perturbation is not None and model.pieces["perturbation"].parameter_names:
        levels = np.unique(np.where(np.isfinite(sa_all[rows]), sa_all[rows], 0.0))
        if levels.size == 1:
            # one level everywhere: g (or the onset shift) is a constant that C(phi) or sigma0 absorbs
            raise CollapseFitError(
                f"the perturbation ({perturbation_name(flow)}) is {levels[0]:g} at every selected point: the parameters of "
                f"{model.perturbation!r} cannot be told apart from C(phi) and the onset; fit without a perturbation "
                "(perturbation=None, scalingrheo fit --perturbation none) or with several levels")

    names = model.parameter_names
    unknown = [k for k in (*initial, *fixed, *(bounds or {})) if k not in names]
    if unknown:
        raise CollapseFitError(f"unknown parameter(s) {sorted(set(unknown))} for this model; its parameters are {names}")
    if phis.size == 1:
        c_fixed = all(n in fixed for n in model.anisotropy_names)
        if not (c_fixed or ("phi0" in fixed and model.anisotropy == "per_phi")):
            raise CollapseFitError(
                f"only one volume fraction (phi = {phis[0]:g}) is left to fit: C(phi) and phi0 are then degenerate "
                f"(only C/(phi0 - phi) enters). Fix C (fixed={{'{model.anisotropy_names[0]}': ...}}) or phi0, or fit more volume fractions")
    index = model.phi_index(phi_all[rows]) if model.anisotropy == "per_phi" else np.searchsorted(phis, np.round(phi_all[rows], 9))
    counts = np.bincount(index, minlength=phis.size)
    thin = phis[counts < MIN_POINTS_PER_CURVE]
    if thin.size:
        warnings.warn(f"volume fraction(s) {thin.tolist()} have fewer than {MIN_POINTS_PER_CURVE} selected points; "
                      f"their C is poorly determined. Add points or drop them (Selection(exclude=[{{'phi': ...}}]))",
                      FewPointsWarning, stacklevel=2)

    sa = None if model.perturbation is None else np.where(np.isfinite(sa_all[rows]), sa_all[rows], 0.0)
    with np.errstate(divide="ignore"):
        log_sigma = np.log(stress[rows])
    err_rows = None if eta_err is None else eta_err[rows]
    perr_rows = None if phi_err is None else phi_err[rows]
    d = _Design(phi_all[rows], log_sigma, sa, np.log(eta[rows]), np.ones(rows.size), index, err_rows, perr_rows)

    known = {**initial, **fixed}
    # provisional weights without the phi term (phi0 is not known yet) for the guesses
    d = d.with_s(error_model.log_sigma(np.exp(d.y), err_rows, d.phi, None, np.inf))
    guess = _initial_guess(d, model, phis, known)
    guess.update(known)
    d = d.with_s(error_model.log_sigma(np.exp(d.y), err_rows, d.phi, perr_rows, guess["phi0"]))
    all_bounds = _default_bounds(model, phis)
    for k, v in (bounds or {}).items():
        all_bounds[k] = (float(v[0]), float(v[1]))
    outside = [f"{k} = {v:g} (bounds [{all_bounds[k][0]:g}, {all_bounds[k][1]:g}])" for k, v in fixed.items()
               if not all_bounds[k][0] <= float(v) <= all_bounds[k][1]]
    if outside:
        raise CollapseFitError(f"fixed value(s) outside the parameter's bounds: {'; '.join(outside)}"
                               + ("; phi0 below the largest fitted phi puts data beyond the isotropic jamming point"
                                  if any(s.startswith("phi0 ") for s in outside) else ""))
    n_varys = sum(n not in fixed for n in names)
    if rows.size <= n_varys:
        raise CollapseFitError(f"{rows.size} points for {n_varys} free parameters; fix parameters or add data")
    _refuse_degenerate(d, phis, model, fixed, unweighted=error_model.unweighted(err_rows, perr_rows))
    scale_covar = error_model.scale_covar or error_model.unweighted(err_rows, perr_rows)

    ev = _Evaluator(model, names)
    if workflow == "staged":
        res, stages = _staged_fit(ev, d, model, phis, guess, all_bounds, fixed, known, loss, scale_covar)
    else:
        res, stages = _joint_fit(ev, d, guess, all_bounds, fixed, known, loss, scale_covar)
    uses_dphi = error_model.dphi not in (None, 0) or (error_model.dphi is None and perr_rows is not None and np.any(np.nan_to_num(perr_rows) > 0))
    if uses_dphi:
        d = d.with_s(error_model.log_sigma(np.exp(d.y), err_rows, d.phi, perr_rows, res.params["phi0"].value))
        res = _least_squares(ev, d, res.params, loss, scale_covar)
        stages.append("reweighted")

    scale = float(res.redchi) if scale_covar and np.isfinite(res.redchi) and res.redchi > 0 else 1.0
    # "{scale:.4g}" is filled in by assess(): the scale follows the optimum when the fit moves to a lower minimum
    scale_note = ("chi-square rises scaled by the reduced chi-square {scale:.4g} (the error scale is estimated "
                  f"from the residuals: ErrorModel.scale_covar or no error bars), with the levels of F(1, {rows.size - n_varys}) "
                  "in place of chi-square(1) (the profile analogue of a t interval)" if scale_covar else
                  "chi-square rises not scaled (the error bars are taken as absolute: ErrorModel(scale_covar=False))")
    vector = lambda values: np.array([float(values[n]) for n in names])  # noqa: E731
    problem = Problem(ev, d, vector({n: all_bounds[n][0] if n not in fixed else min(all_bounds[n][0], fixed[n]) for n in names}),
                      vector({n: all_bounds[n][1] if n not in fixed else max(all_bounds[n][1], fixed[n]) for n in names}),
                      np.array([n not in fixed for n in names]), loss,
                      rows.size - n_varys if scale_covar else None)
    ident = None
    if identify:
        theta0 = vector({n: res.params[n].value for n in names})
        # the data-derived guesses, every parameter free from there (the joint workflow's start), and the
        # delta starts on the other side of the Wyart-Cates value 2
        more = [("data-derived guess", vector(guess))]
        delta_starts = list(DELTA_STARTS) if "delta" in names and "delta" not in fixed else []
        more += [(f"data-derived guess with delta = {d0:g}", vector(dict(guess, delta=d0))) for d0 in delta_starts]
        if "w" in names and "w" not in fixed:
            # each w start with the guess's delta (no delta given) and with each delta start
            more += [(f"data-derived guess with w = {w0:g}" + (f", delta = {d0:g}" if d0 is not None else ""),
                      vector(dict(guess, w=w0, **({"delta": d0} if d0 is not None else {}))))
                     for w0 in W_STARTS for d0 in [None] + delta_starts]
        if initial:
            more.append(("data-derived guess without the given initial values",
                         vector({**_initial_guess(d, model, phis, fixed), **fixed})))
        more += spread_starts(problem, theta0, int(starts), seed)
        profile_names = [n for n in names if n not in model.anisotropy_names or n_varys <= profile_all]
        groups = ({"C_scale": [names.index(n) for n in model.anisotropy_names]}
                  if model.anisotropy == "per_phi" and not any(n in fixed for n in model.anisotropy_names) else None)
        judge = functools.partial(assess, problem, scale_note=scale_note, profile_names=profile_names, scale_groups=groups,
                                  calibrate_names=[n for n in profile_names if n not in model.anisotropy_names], seed=seed)
        # the screening box is centred on the guesses, with phi0 and F0 from the lowest stresses (as the staged fit)
        centre = {**guess, **_low_stress_start(d, phis, known)}
        if "A" in centre and "A" not in known and "F0" in centre:
            centre["A"] = centre["F0"]
        screened = _screened_starts(ev, d, phis, centre, all_bounds, fixed, seed, keep=SCREEN_STARTS if starts else 0)
        # the multistart and the profiles' walk-on from the fit, then the screened starts as a second
        # opinion: where one of them reaches a lower minimum, the analysis is redone from there (with
        # every start), so that the screening can only lower the reported chi-square
        theta1, chi1, ident = judge(theta0, float(res.chisqr), scale, starts=more, calibrate=0 if screened else int(calibrate))
        if screened:
            lower = multistart(problem, screened, np.inf)
            if lower and lower[0].chisqr < chi1 - 1e-3 * max(chi1 / problem.dof if problem.dof else 1.0, 1e-300):
                note = (f"the screening search ({lower[0].start}) reached a lower chi-square than the fit's own "
                        f"multistart and profiles ({lower[0].chisqr:.6g} against {chi1:.6g}); the analysis was redone from there.")
                chi_s = lower[0].chisqr
                theta1, chi1, ident = judge(lower[0].theta, float(chi_s), chi_s / problem.dof if problem.dof else 1.0,
                                            starts=[("fit", theta1)] + more + screened, calibrate=int(calibrate))
                ident.warnings.insert(0, note)
            elif calibrate:
                theta1, chi1, ident = judge(theta1, float(chi1), chi1 / problem.dof if problem.dof else 1.0,
                                            starts=more + screened, calibrate=int(calibrate))
        if chi1 < res.chisqr:
            res = _least_squares(ev, d, _make_params(names, dict(zip(names, theta1)), all_bounds, fixed), loss, scale_covar)
            stages.append("moved to a lower minimum found by the multistart, a profile or the screening search")
            # the polish from there can stall in the same narrow valleys as the first fit did
            res = _retry(ev, d, res, loss, scale_covar, stages)
        messages = list(ident.warnings)
    else:
        messages = []
        if res.covar is None and n_varys:
            messages.append("the covariance is singular: no covariance error bars (identify=True says which parameters the data fix).")
        on_bound = [n for n in names if n not in fixed and at_bound(float(res.params[n].value), *all_bounds[n])]
        if on_bound:
            messages.append(f"parameter(s) at a bound: {', '.join(on_bound)}; their value is set by the bound, not by the data.")
    best = {n: float(res.params[n].value) for n in names}
    stderr = {n: (float(res.params[n].stderr) if res.params[n].vary and res.params[n].stderr is not None else np.nan) for n in names}
    corr_arr = np.full((len(names), len(names)), np.nan)
    pos = {n: i for i, n in enumerate(names)}
    for n in names:
        if res.params[n].vary and (res.covar is not None or res.params[n].correl is not None):
            corr_arr[pos[n], pos[n]] = 1.0
            for m2, c in (res.params[n].correl or {}).items():
                corr_arr[pos[n], pos[m2]] = c
    # lmfit leaves ``correl`` None on a parameter whose stderr it could not estimate while the others
    # still list their correlation with it: complete the matrix from its transpose (it is symmetric).
    corr_arr = np.where(np.isnan(corr_arr), corr_arr.T, corr_arr)
    corr_arr = 0.5 * (corr_arr + corr_arr.T)     # lmfit's rounding leaves ~1e-6 asymmetries at ill-conditioned optima
    corr = pd.DataFrame(corr_arr, index=names, columns=names)
    uncertainty = [f"covariance: lmfit least_squares Jacobian at the optimum{', scaled by redchi' if scale_covar else ''}"
                   f" ({'available' if res.covar is not None else 'not available: singular'})"]

    theta = np.array([best[n] for n in names])
    boot_std, boot_samples = None, None
    if bootstrap:
        boot_std, boot_samples, boot_info = _bootstrap(ev, d, res.params, phis.size, int(bootstrap), loss, scale_covar,
                                                       seed, progress, ident)
        uncertainty.append(f"bootstrap over whole phi curves (resampled with replacement, refitted from the optimum): "
                           f"{boot_info['used']} of {bootstrap} replicates used ({boot_info['failed']} failed, "
                           f"{boot_info['runaway']} runaway excluded); std with ddof=1")
        if boot_info["failed"] or boot_info["runaway"]:
            messages.append(f"bootstrap: {boot_info['failed']} of {bootstrap} replicates failed and {boot_info['runaway']} ran away "
                            f"(a parameter at a bound or far outside its profile interval: {', '.join(boot_info['runaway_parameters']) or '-'}); "
                            "they are excluded from the bootstrap spread.")
    mcmc_std, mcmc_samples, mcmc_info = None, None, None
    if mcmc:
        redchi = res.redchi if scale_covar else 1.0
        mcmc_std, mcmc_samples, mcmc_info = _mcmc(ev, d, res.params, mcmc, redchi, seed, progress, problem, ident)
        held = mcmc_info["held_reason"] or "nothing held"
        uncertainty.append(f"MCMC (emcee {mcmc_info['walkers']} walkers x {mcmc_info['steps']} steps, burn {mcmc_info['burn']}, "
                           f"thin {mcmc_info['thin']}; sampled: {', '.join(mcmc_info['parameters'])}, in ln(value) for positive "
                           f"parameters; {held}; prior {mcmc_info['prior']}; Gaussian likelihood of the weighted residuals"
                           f"{' divided by redchi' if scale_covar else ''}): posterior std; integrated autocorrelation time up "
                           f"to {mcmc_info['max_autocorr_steps']:.3g} steps, "
                           f"{'converged' if mcmc_info['converged_50_tau'] else 'NOT converged'} (chain after burn-in > 50 tau)")
        if not mcmc_info["converged_50_tau"]:
            messages.append(mcmc_info["verdict"])
    misfit = _misfit_sentence(float(res.chisqr), rows.size - n_varys, not error_model.unweighted(err_rows, perr_rows))
    if misfit:
        messages.append(misfit)
    for message in messages:
        warnings.warn(message[0].upper() + message[1:], IdentifiabilityWarning, stacklevel=3)

    # every input point: x, F and residuals
    x_all, F_all, r_all = _per_point(model, best, phi_all, stress, sa_all, eta, mask, ev.residual(theta, d), rows)
    s_all = np.full(phi_all.size, np.nan)
    s_all[rows] = d.s
    stat = lambda v: float(v) if v is not None and np.isfinite(v) else float("nan")  # noqa: E731
    return CollapseFit(
        model=model, params=best, stderr=stderr, stderr_bootstrap=boot_std, stderr_mcmc=mcmc_std, correlation=corr,
        vary={n: bool(res.params[n].vary) for n in names}, bounds={n: all_bounds[n] for n in names},
        selection=selection, mask=_readonly(mask), reasons=_readonly(np.asarray(reasons, dtype=str)),
        x=_readonly(x_all), F=_readonly(F_all), residuals=_readonly(r_all), log_error=_readonly(s_all),
        chisqr=stat(res.chisqr), redchi=stat(res.redchi), aic=stat(res.aic), bic=stat(res.bic),
        n_data=int(res.ndata), n_varys=int(res.nvarys), success=bool(res.success), message=str(res.message),
        uncertainty="; ".join(uncertainty) + f"; stages: {' -> '.join(stages)}", error_model=error_model, loss=loss,
        flow=flow, eta_solvent=eta_solvent, x_c_report=x_c_report, nfev=int(res.nfev),
        bootstrap_samples=boot_samples, mcmc_samples=mcmc_samples, mcmc_info=mcmc_info, identifiability=ident,
        workflow=workflow, warnings=tuple(messages), bootstrap_info=boot_info if bootstrap else None,
    )


#: A fit whose chi-square is this improbable for its degrees of freedom (given error bars) gets a warning.
MISFIT_P_VALUE = 1e-3


def _misfit_sentence(chisqr: float, dof: int, weighted: bool) -> str:
    """A plain sentence when the chi-square is far above what the error bars allow (p < :data:`MISFIT_P_VALUE`).

    In the calibration benchmark (docs/benchmarks/calibration.md) the sets whose fit ended with a
    reduced chi-square above 1.5 on 4 % noise sat in a wrong minimum (in the three we checked, a fit
    started from the truth reached a chi-square 4 to 13 times lower), and their intervals covered
    the truth far less often than stated.
    Without error bars the chi-square has no absolute scale and nothing is said.
    """
    from scipy.stats import chi2

    if not weighted or dof <= 0 or not np.isfinite(chisqr):
        return ""
    p = float(chi2.sf(chisqr, dof))
    if p >= MISFIT_P_VALUE:
        return ""
    return (f"the reduced chi-square is {chisqr / dof:.3g} ({dof} degrees of freedom; probability {p:.1g} if the model and "
            "the error bars were right): the model does not describe these data within their error bars, the error bars "
            "are too small, or the fit sits in a wrong minimum (try workflow='joint', more starts or initial values). "
            "The intervals are scaled by it and are then less reliable than stated.")


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


def _per_point(model, p, phi, stress, sa, eta, mask, r_sel, rows):
    n = phi.size
    x = np.full(n, np.nan)
    sa_use = None if model.perturbation is None else np.where(np.isfinite(sa), np.maximum(sa, 0.0), 0.0)
    known = model.covers(phi, sa_use)
    with np.errstate(all="ignore"):
        x[known] = model.x(p, phi[known], np.where(stress[known] > 0, stress[known], np.nan),
                           None if sa_use is None else sa_use[known])
        F = eta * (p["phi0"] - phi) ** 2
    r = np.full(n, np.nan)
    r[rows] = r_sel[: rows.size]    # the data rows; a smoothness penalty's rows follow them
    return x, F, r


def _bootstrap(ev, d, params, nphi, n_boot, loss, scale_covar, seed, progress, ident=None):
    """Refit to whole phi curves resampled with replacement; std over the replicates that did not run away.

    A replicate runs away when a varied parameter ends on a bound it was not on at the optimum, or
    (with an identifiability analysis) lies farther from the optimum than 5 times its 95 % profile
    interval's half-width on that side. Failed and runaway replicates are counted in the returned
    info and left out of the spread (and of the returned samples).
    """
    from tqdm.auto import tqdm

    rng = np.random.default_rng(seed)
    curves = _curves(d, nphi)
    names = ev.names
    samples = np.full((n_boot, len(names)), np.nan)
    c_names = ev.model.anisotropy_names if ev.model.anisotropy == "per_phi" else []
    for b in tqdm(range(n_boot), disable=not progress, desc="bootstrap"):
        pick = rng.integers(0, nphi, size=nphi)
        if np.unique(pick).size < 2 and params["phi0"].vary:
            continue
        rows = np.concatenate([curves[i] for i in pick])
        pb = params.copy()
        for i, n in enumerate(c_names):
            if i not in pick:
                pb[n].vary = False
        try:
            res = _least_squares(ev, d.subset(rows), pb, loss, scale_covar)
        except (ValueError, np.linalg.LinAlgError):
            continue
        if not res.success:
            continue
        samples[b] = [res.params[n].value for n in names]
        for i, n in enumerate(c_names):
            if i not in pick:
                samples[b, names.index(n)] = np.nan
    ok = np.any(np.isfinite(samples), axis=1)
    runaway = np.zeros(n_boot, dtype=bool)
    culprits = set()
    for j, n in enumerate(names):
        if not params[n].vary:
            continue
        best, lo, hi = params[n].value, params[n].min, params[n].max
        col = samples[:, j]
        bad = np.zeros(n_boot, dtype=bool)
        if not at_bound(best, lo, hi):
            bad |= np.array([np.isfinite(v) and at_bound(v, lo, hi) for v in col])
        if ident is not None and ident.verdicts.get(n) == "determined":
            a, b_ = ident.interval_95[n]
            with np.errstate(invalid="ignore"):
                bad |= (col < best - 5 * (best - a)) | (col > best + 5 * (b_ - best))
        bad &= ok
        if bad.any():
            culprits.add(n)
        runaway |= bad
    use = ok & ~runaway
    std = {}
    for j, n in enumerate(names):
        col = samples[use, j]
        col = col[np.isfinite(col)]
        std[n] = float(np.std(col, ddof=1)) if params[n].vary and col.size >= 2 else np.nan
    info = {"requested": n_boot, "failed": int(n_boot - ok.sum()),
            "runaway": int(runaway.sum()), "used": int(use.sum()), "runaway_parameters": sorted(culprits)}
    return std, samples[use], info


#: Defaults of ``fit_collapse(mcmc=True)`` (see :func:`_mcmc`).
MCMC_DEFAULTS = {"steps": "auto", "max_steps": 20000, "check_every": 500, "walkers": None, "burn": None, "thin": 1,
                 "hold": "undetermined"}
#: A chain is converged when its length after burn-in exceeds this many integrated autocorrelation times.
MCMC_TAU_FACTOR = 50
#: Verdicts whose parameters ``hold="undetermined"`` holds at the best fit (their posterior is open or
#: set by the box bounds: the chain would wander over the prior).
MCMC_HELD_VERDICTS = ("not_determined", "lower_bound_only", "upper_bound_only", "at_bound")


def _mcmc_options(mcmc) -> dict:
    """The MCMC settings: ``True`` -> :data:`MCMC_DEFAULTS`, an int -> that many steps, a dict -> its keys."""
    if mcmc is True:
        given = {}
    elif isinstance(mcmc, Mapping):
        given = dict(mcmc)
    else:
        given = {"steps": int(mcmc)}
    unknown = sorted(set(given) - set(MCMC_DEFAULTS))
    if unknown:
        raise CollapseFitError(f"unknown MCMC option(s) {unknown}; the options are {sorted(MCMC_DEFAULTS)}")
    opts = {**MCMC_DEFAULTS, **given}
    if opts["steps"] != "auto" and not (isinstance(opts["steps"], (int, np.integer)) and opts["steps"] > 0):
        raise CollapseFitError(f"MCMC steps must be a positive whole number or 'auto', got {opts['steps']!r}")
    return opts


def _mcmc_held(opts: dict, var: list[str], ident) -> tuple[list[str], str]:
    """Which varied parameters the chain holds at the best fit, and why (a sentence)."""
    hold = opts["hold"]
    if hold in (None, "none"):
        return [], ""
    if hold == "undetermined":
        if ident is None:
            return [], "nothing held (no identifiability analysis: identify=False)"
        held = [n for n in var if ident.verdicts.get(n) in MCMC_HELD_VERDICTS]
        why = ("the data do not determine it (its profile is open on a side or it sits on a bound)" if len(held) == 1 else
               "the data do not determine them (their profiles are open on a side or they sit on a bound)")
    else:
        held = [str(n) for n in ([hold] if isinstance(hold, str) else hold)]
        bad = [n for n in held if n not in var]
        if bad:
            raise CollapseFitError(f"MCMC hold: {bad} are not free parameters of this fit (free: {var})")
        why = "asked (mcmc hold=...)"
    if not held:
        return [], ""
    if len(held) == len(var):
        return [], "nothing held (every free parameter would be)"
    listed = held[0] if len(held) == 1 else f"{', '.join(held[:-1])} and {held[-1]}"
    return held, f"{listed} {'is' if len(held) == 1 else 'are'} held fixed at the best fit because {why}"


def _mcmc(ev, d, params, mcmc, redchi, seed, progress, problem=None, ident=None):
    """Posterior of the parameters the data determine, with emcee; sampled in log coordinates.

    Parameters a chain cannot explore (by default those whose verdict is not ``determined``: the
    posterior of a parameter whose profile is open on a side is set by the box bounds, and the
    chain then random-walks over the prior, which made the autocorrelation time 500-800 steps on
    the shipped sets) are held at the best fit and said so; the chain is then a posterior
    conditional on them. The others are sampled in ln(value) for positive parameters and linearly
    otherwise, with a prior flat in those coordinates (log-uniform for positive parameters) within
    the bounds and within a factor of 1000 of the optimum where a bound is open. The walkers start
    from a Gaussian ball with the covariance of the sampled parameters (held ones fixed) at the
    best fit. With ``steps="auto"`` (the default) the chain runs in blocks of ``check_every`` steps
    until its length after burn-in (a third of it) exceeds :data:`MCMC_TAU_FACTOR` times the largest
    integrated autocorrelation time, or ``max_steps``.

    Returns
    -------
    (std, chain, info)
        Posterior standard deviations by name (NaN for fixed and held parameters), the flat chain
        of the sampled parameters after burn-in (values, not logs), and ``info``: walkers, steps,
        burn, thin, acceptance, ``autocorr_steps``, ``max_autocorr_steps``, ``slowest``,
        ``converged_50_tau``, ``prior``, ``parameters`` (sampled), ``held`` (name -> value),
        ``held_reason``, ``interval_95`` (2.5 and 97.5 percentiles of the chain), ``verdict`` (a
        plain sentence).
    """
    import emcee
    from tqdm.auto import tqdm

    from scalingrheo.identifiability import _positive, covariance

    opts = _mcmc_options(mcmc)
    names = ev.names
    free = [n for n in names if params[n].vary]
    held, held_reason = _mcmc_held(opts, free, ident)
    var = [n for n in free if n not in held]
    ndim = len(var)
    auto = opts["steps"] == "auto"
    steps = int(opts["max_steps"] if auto else opts["steps"])
    block = int(opts["check_every"]) if auto else steps
    walkers = int(opts["walkers"] or max(4 * ndim, 48))
    walkers += walkers % 2
    thin = int(opts["thin"])
    theta0 = np.array([params[n].value for n in names])
    var_pos = np.array([names.index(n) for n in var])
    lo = np.array([params[n].min for n in var])
    hi = np.array([params[n].max for n in var])
    logc = (lo >= 0) & (theta0[var_pos] > 0)
    z0 = np.where(logc, np.log(np.where(logc, theta0[var_pos], 1.0)), theta0[var_pos])
    with np.errstate(divide="ignore"):
        zlo = np.where(logc, np.maximum(np.log(np.maximum(lo, 0.0)), z0 - np.log(1e3)), lo)
        zhi = np.where(logc, np.minimum(np.log(hi), z0 + np.log(1e3)), hi)
    # a profiled parameter's prior ends where its profile stopped: beyond that the profile chi-square has risen past
    # 1.2 x the 95 % level (the profile already excludes it); otherwise a plateau far out in a box bound (w on the
    # shipped simulator set, 100 times the prior volume of the peak) holds posterior mass the chain cannot mix into
    truncated = []
    for j, n in enumerate(var):
        pr = ident.profiles.get(n) if ident is not None else None
        if pr is None or not len(pr.values):
            continue
        a, b = pr.walked if None not in pr.walked else (float(np.min(pr.values)), float(np.max(pr.values)))
        za, zb = (np.log(a) if a > 0 else -np.inf, np.log(b)) if logc[j] else (a, b)
        zlo[j], zhi[j] = max(zlo[j], za), min(zhi[j], zb)
        truncated.append(n)
    redchi = redchi if np.isfinite(redchi) and redchi > 0 else 1.0
    spread = np.where(logc, 0.1, 1e-3 * np.maximum(np.abs(z0), 1e-3))
    cov = np.diag(spread**2)
    if problem is not None:
        # the covariance of the sampled parameters with the held ones fixed (the conditional one)
        sub = type(problem)(problem.ev, problem.d, problem.lower, problem.upper,
                            problem.vary & np.isin(np.array(names), var), problem.loss)
        _, c, _ = covariance(sub, theta0, redchi, _positive(sub, theta0))
        good = np.isfinite(np.diag(c))
        cov[np.ix_(good, good)] = c[np.ix_(good, good)] + np.diag((1e-6 * np.maximum(np.abs(z0[good]), 1e-6)) ** 2)
    rng = np.random.default_rng(seed)
    start = rng.multivariate_normal(z0, cov, size=walkers, method="eigh")
    start = np.clip(start, np.where(np.isfinite(zlo), zlo + 1e-9, -np.inf), np.where(np.isfinite(zhi), zhi - 1e-9, np.inf))

    def log_prob(z: np.ndarray) -> np.ndarray:
        theta = np.repeat(theta0[None, :], z.shape[0], axis=0)
        theta[:, var_pos] = np.where(logc, np.exp(np.minimum(z, 700.0)), z)
        inside = np.all((z >= zlo) & (z <= zhi), axis=1)
        r = (d.y - ev.log_eta(theta, d)) / d.s
        lp = -0.5 * np.sum(r**2, axis=1) / redchi
        return np.where(inside & np.isfinite(lp), lp, -np.inf)

    sampler = emcee.EnsembleSampler(walkers, ndim, log_prob, vectorize=True, moves=_mcmc_moves())
    sampler.random_state = np.random.RandomState(seed).get_state()
    tau = np.full(ndim, np.nan)
    state, done = start, 0
    bar = tqdm(total=steps, disable=not progress, desc="MCMC (stops when converged)" if auto else "MCMC")
    while done < steps:
        n = min(block, steps - done)
        with np.errstate(invalid="ignore", over="ignore"):  # -inf - -inf for walkers proposed outside the bounds
            state = sampler.run_mcmc(state, n)
        done += n
        bar.update(n)
        burn = int(opts["burn"]) if opts["burn"] is not None else done // 3
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # emcee warns when the chain is short for tau; we report tau anyway
            tau = sampler.get_autocorr_time(tol=0, discard=burn) if done - burn > 50 else np.full(ndim, np.nan)
        if auto and np.all(np.isfinite(tau)) and done - burn > MCMC_TAU_FACTOR * np.max(tau):
            break
    bar.close()
    zchain = sampler.get_chain(discard=burn, thin=thin, flat=True)
    chain = np.where(logc, np.exp(np.minimum(zchain, 700.0)), zchain)
    std = {n: np.nan for n in names}
    for j, n in enumerate(var):
        std[n] = float(np.std(chain[:, j], ddof=1))
    finite = np.isfinite(tau)
    tau_max = float(np.nanmax(tau)) if finite.any() else float("nan")
    converged = bool(finite.all() and done - burn > MCMC_TAU_FACTOR * tau_max)
    slowest = var[int(np.nanargmax(tau))] if finite.any() else ""
    verdict = (f"The MCMC chain has converged: {done - burn} steps after burn-in, {(done - burn) / tau_max:.0f} times the "
               f"longest autocorrelation time ({tau_max:.3g} steps, {slowest})." if converged else
               f"The MCMC chain has NOT converged: {done - burn} steps after burn-in against {MCMC_TAU_FACTOR} x the "
               f"autocorrelation time {tau_max:.3g} (slowest: {slowest}); its spread is not a posterior. Run more steps.")
    prior = ("flat in ln(value) (log-uniform) for positive parameters and flat in value otherwise, within the bounds, "
             "a factor of 1000 of the optimum and, for the profiled parameters"
             f"{' (' + ', '.join(truncated) + ')' if truncated else ' (none)'}, the range their profile walked "
             "(out to a chi-square rise of 1.2 x the 95 % level)")
    pct = np.percentile(chain, [2.5, 97.5], axis=0) if len(chain) else np.full((2, ndim), np.nan)
    info = {"walkers": walkers, "steps": done, "burn": burn, "thin": thin, "steps_rule": "auto" if auto else "fixed",
            "acceptance": float(np.mean(sampler.acceptance_fraction)),
            "autocorr_steps": {n: float(t) for n, t in zip(var, tau)},
            "max_autocorr_steps": tau_max, "slowest": slowest, "converged_50_tau": converged,
            "prior": prior, "prior_range": {n: [float(np.exp(a)) if lc else float(a), float(np.exp(b)) if lc else float(b)]
                                            for n, a, b, lc in zip(var, zlo, zhi, logc)},
            "parameters": var, "held": {n: float(params[n].value) for n in held},
            "held_reason": held_reason, "interval_95": {n: [float(pct[0, j]), float(pct[1, j])] for j, n in enumerate(var)},
            "verdict": verdict}
    return std, chain, info
