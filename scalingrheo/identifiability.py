"""What the data determine in a collapse fit: profiles, intervals, verdicts, other minima, sloppy modes.

The collapse model has directions that flow curves often do not fix (the onset stress against
beta, the crossover width w, the near-x_c amplitude A, delta when the data stop short of x_c; see
docs/model.md). A covariance error bar at one optimum then looks certain while another set of
parameters fits as well. This module says what the data do fix:

* :func:`profile_parameters` -- the profile chi-square of each parameter (chi-square minimised over
  all the others on a grid of the profiled one, warm-started from the neighbouring grid point,
  scipy ``least_squares`` with the analytic Jacobian), the 68 % and 95 % intervals where the
  profile rises by 1 and 3.84 (with an error scale estimated from the residuals: the reduced
  chi-square times the F(1, n - p) quantiles, :func:`rise_levels`), a verdict per parameter
  (:data:`VERDICTS`) and its :func:`precision`;
* :func:`multistart` -- fits from spread starting points, every distinct minimum within a stated
  chi-square margin of the best;
* :func:`sloppy_modes` -- eigenvectors of the Fisher information J^T J in log-parameters (linear
  for parameters that may be zero or negative): the stiffest combinations are what the data fix,
  the sloppiest what they leave free.

Everything works on the fit's evaluator (``log_eta``, ``residual``, ``residual_jacobian``, ``names``)
and design; it does not depend on the model's form.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

#: The verdicts a parameter can get.
VERDICTS = ("determined", "lower_bound_only", "upper_bound_only", "not_determined", "at_bound", "fixed")
#: chi-square rises that define the 68 % and 95 % intervals of one parameter (chi-square, 1 dof).
DELTA_CHI2 = {"68": 1.0, "95": 3.841458820694124}
#: Probability content of the two levels.
LEVEL_PROBABILITY = {"68": 0.6826894921370859, "95": 0.95}
#: How often the stated intervals covered the truth in the calibration benchmark
#: (docs/benchmarks/calibration.md; pooled over the onset, perturbation, phi0 and F0 where `determined`).
MEASURED_COVERAGE = {
    "standard": {"sets": 200, "95": 0.911, "68": 0.63, "measured": "2026-12-25"},
    "calibrated": {"sets": 200, "95": 0.952, "68": 0.70, "K": 40, "measured": "2026-12-25"},
}
#: Times at most that the fit moves to a lower chi-square found by its profiles (each move redoes them).
#: In the calibration benchmark two seeds needed 3 and 5 moves to reach the valley of the truth; until
#: 2026-12-25 the fit stopped after 2 (docs/benchmarks/calibration.md).
PROFILE_MOVES = 8
#: Grid of a profile: multiples of the step h (the covariance error, or a default) on each side.
PROFILE_STEPS = (1.0, 2.0, 3.5, 6.0, 10.0)
#: How far a profile walks at most: a factor of this in log coordinates (positive parameters).
LOG_SPAN = np.log(100.0)
#: How far a profile walks at most in phi0 (linear coordinate).
PHI0_SPAN = 0.05
#: Evaluations allowed per profile point (warm-started: typically 5-30 are used).
PROFILE_MAX_NFEV = 40
#: Relative tolerances of a profile point (a chi-square change of 1e-4 of its value is far below the 1 that matters).
PROFILE_TOL = 1e-4
#: The points that bracket a side's first crossing of each level are solved on to these evaluations
#: and tolerances before the interval end is read from them: in a sloppy valley the fast solve stops
#: where its steps become small, not at the minimum, and a rise left too high puts the end inside
#: values the data allow. Then secant steps in sqrt(rise) place points at the crossing until the
#: bracket spans at most PROFILE_CROSSING_SPREAD x sqrt(level) in sqrt(rise) (at most
#: PROFILE_CROSSING_STEPS, bisecting after two steps that moved the same end): a profile that is
#: flat and then steep is not parabolic, and an end interpolated across a wide bracket lands far
#: inside (docs/benchmarks/calibration.md, 2026-12-25).
#: PROFILE_POLISH = False: the fast solves and the interpolation only (as before), for side-by-side runs.
PROFILE_POLISH = True
PROFILE_POLISH_NFEV = 200
PROFILE_POLISH_TOL = 1e-7
PROFILE_CROSSING_STEPS = 4
PROFILE_CROSSING_SPREAD = 0.25
#: Other minima within the margin whose own profiles are merged into the intervals (at most).
MAX_BRANCHES = 2
#: Eigenvalues of J^T J below this fraction of the largest count as zero (singular directions).
SINGULAR_RCOND = 1e-14
#: A ``determined`` parameter whose 95 % interval spans more than this many decades (a factor of 10)
#: gets a warning: it is known only as an order of magnitude.
LOOSE_DECADES = 1.0
#: The same for a parameter reported linearly: a 95 % interval wider than this multiple of |value|.
LOOSE_RELATIVE = 2.0
#: A parameter is "at its bound" within this fraction of the bound's scale.
BOUND_TOL = 1e-6
#: Coarse grid points a profile side adds past its first crossing of the stop level, out to its span
#: or bound (geometric in the offset), so that a second valley below the level is found.
WALK_ON_STEPS = 2
#: Evaluations allowed per coarse walk-on point (it only has to tell whether the rise is below a level there).
WALK_ON_MAX_NFEV = 6
#: Bisections of the outer end of a second valley found by the coarse walk.
WALK_ON_BISECTIONS = 4
#: Fewer calibration replicates than this leave the 95 % quantile unstable (it rests on the K/20
#: largest statistics: 5 at K = 100); said in a warning.
CALIBRATION_MIN_REPLICATES = 100


@dataclass
class Problem:
    """A weighted least-squares problem: evaluator, design, bounds and which parameters vary.

    Parameters
    ----------
    ev : object
        The fit's evaluator (``names``, ``residual(theta, d)``, ``residual_jacobian(theta, d)``).
    d : object
        The fit's design (``s``: the standard error of each point's ln eta).
    lower, upper : numpy.ndarray
        Bounds per parameter (in ``ev.names`` order).
    vary : numpy.ndarray of bool
        Parameters the fit may move.
    loss : str
        scipy least_squares loss (chi-square below is 2 x its cost: the plain chi-square for "linear").
    dof : int, optional
        Residual degrees of freedom n - p when the chi-square scale is estimated from the residuals
        (the interval levels then come from the F(1, n - p) distribution, :func:`rise_levels`); None
        when the error bars are absolute.
    """

    ev: object
    d: object
    lower: np.ndarray
    upper: np.ndarray
    vary: np.ndarray
    loss: str = "linear"
    dof: int | None = None

    @property
    def names(self) -> list[str]:
        return list(self.ev.names)

    def chisqr(self, theta: np.ndarray) -> float:
        return float(np.sum(self.ev.residual(theta, self.d) ** 2))

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """d residual/d theta for all parameters (rows of the residual, penalty rows included, x nparam)."""
        return self.ev.residual_jacobian(theta, self.d)

    def solve(self, theta: np.ndarray, free: np.ndarray, max_nfev: int = 1000, tol: float = 1e-8):
        """Minimise over the parameters ``free`` (bool mask) from ``theta``; returns (theta, chi2, ok)."""
        theta = np.array(theta, dtype=float)
        idx = np.flatnonzero(free)
        if idx.size == 0:
            return theta, self.chisqr(theta), True
        lo, hi = self.lower[idx], self.upper[idx]
        span = np.where(np.isfinite(hi - lo), hi - lo, np.maximum(np.abs(theta[idx]), 1.0))
        x0 = np.clip(theta[idx], np.where(np.isfinite(lo), lo + 1e-9 * span, -np.inf),
                     np.where(np.isfinite(hi), hi - 1e-9 * span, np.inf))

        def fun(x):
            t = theta.copy()
            t[idx] = x
            return self.ev.residual(t, self.d)

        def jac(x):
            t = theta.copy()
            t[idx] = x
            return self.ev.residual_jacobian(t, self.d)[:, idx]

        with np.errstate(all="ignore"):
            res = least_squares(fun, x0, jac=jac, bounds=(lo, hi), method="trf", loss=self.loss, x_scale="jac",
                                max_nfev=max_nfev, ftol=tol, xtol=tol, gtol=tol)
        out = theta.copy()
        out[idx] = res.x
        return out, float(2.0 * res.cost), bool(res.status > 0)


def rise_levels(scale: float, dof: int | None = None) -> dict[str, float]:
    """The chi-square rises of the 68 % and 95 % profile intervals.

    Parameters
    ----------
    scale : float
        The factor on the chi-square (the reduced chi-square when the error scale is estimated from
        the residuals, else 1).
    dof : int, optional
        Residual degrees of freedom n - p when ``scale`` is estimated from the same residuals; None
        when the error bars are taken as absolute.

    Returns
    -------
    dict
        ``{"68": rise, "95": rise}``: ``scale`` x the chi-square(1) quantile (1 and 3.84) with absolute
        error bars; with an estimated scale, ``scale`` x the F(1, n - p) quantile (the profile analogue
        of a t interval: the rise over the estimated variance is F-distributed), e.g. 4.41 instead of
        3.84 at n - p = 18 and 4.00 at n - p = 60.
    """
    if dof is None or not np.isfinite(dof) or dof <= 0:
        return {k: v * scale for k, v in DELTA_CHI2.items()}
    from scipy.stats import f as f_dist

    return {k: float(scale * f_dist.ppf(q, 1, dof)) for k, q in LEVEL_PROBABILITY.items()}


def _positive(problem: Problem, theta: np.ndarray) -> np.ndarray:
    """Parameters profiled and reported in log coordinates: lower bound >= 0 and a positive value."""
    return (problem.lower >= 0) & (theta > 0)


def at_bound(value: float, lo: float, hi: float) -> bool:
    """True when ``value`` sits on a finite bound (within :data:`BOUND_TOL` of the bound's scale)."""
    for b in (lo, hi):
        if np.isfinite(b) and abs(value - b) <= BOUND_TOL * max(abs(b), abs(hi - lo) if np.isfinite(hi - lo) else 1.0, 1e-12):
            return True
    return False


# --------------------------------------------------------------------------------------------
# profiles
# --------------------------------------------------------------------------------------------
@dataclass
class Profile:
    """The profile chi-square of one parameter.

    Attributes
    ----------
    name : str
    values, chisqr : numpy.ndarray
        Grid of the profiled parameter (sorted) and the chi-square minimised over the others there.
    interval_68, interval_95 : tuple
        (lower, upper) where the profile rises by 1 and 3.84 (times ``scale``); None on a side where
        it does not rise that far within the grid (the data do not bound the parameter there).
    verdict : str
        One of :data:`VERDICTS`.
    thetas : numpy.ndarray
        The full parameter vector at each grid point (for warm starts and draws).
    """

    name: str
    best: float
    values: np.ndarray
    chisqr: np.ndarray
    thetas: np.ndarray
    interval_68: tuple
    interval_95: tuple
    verdict: str
    reached: tuple = (None, None)      # how far the grid walked on each side
    hit_bound: tuple = (False, False)  # the walk stopped at a finite bound
    rise0: float = 0.0                 # chi-square of the start above the reference (0 for the best fit)
    scale: float = 1.0                 # factor on the levels
    levels: dict = field(default_factory=lambda: dict(DELTA_CHI2))  # chi-square rises of the 68/95 % intervals
    #: "68"/"95" -> sorted list of (lower, upper) where the profile is below the level (None: open);
    #: more than one region: the profile rises above the level between them (the interval is their hull)
    regions: dict = field(default_factory=dict)
    #: (lower, upper) of the grid out to the first point past 1.2 x the 95 % level beyond the last point
    #: below it on each side: the range the profile does not exclude (the coarse walk-on beyond is left out)
    walked: tuple = (None, None)


def _walked_end(xs, dchi, stop):
    """The grid value past the farthest point of a side (walk order) whose rise is at most ``stop``."""
    d = np.asarray(dchi)
    inside = np.flatnonzero(np.isfinite(d) & (d <= stop))
    i = int(inside[-1]) if inside.size else 0
    return float(xs[min(i + 1, len(xs) - 1)])


def _side_runs(xs, dchi, threshold):
    """Runs of a profile side (walking outwards from ``xs[0]``) where the rise is below ``threshold``.

    Returns a list of (start, end) in walk order, ``end`` None when the run reaches the end of the
    walk (the data do not bound the parameter there). The crossings are interpolated linearly in
    sqrt(rise), which is exact for a parabolic profile. A start already above the threshold (a side
    branch) gives no run: that branch adds nothing at this level.
    """
    if not dchi[0] < threshold:
        return []
    root = lambda v: np.sqrt(max(v, 0.0))  # noqa: E731
    target = np.sqrt(threshold)
    runs, inside, start = [], True, xs[0]
    prev_x, prev_r = xs[0], root(dchi[0])
    for x, dc in zip(xs[1:], dchi[1:]):
        if not np.isfinite(dc):
            continue
        r = root(dc)
        cross = x if r == prev_r else prev_x + (target - prev_r) / (r - prev_r) * (x - prev_x)
        if inside and r >= target:
            runs.append((start, cross))
            inside = False
        elif not inside and r < target:
            start, inside = cross, True
        prev_x, prev_r = x, r
    if inside:
        runs.append((start, None))
    return runs


def _regions(left, right, threshold):
    """Sorted (lower, upper) regions below ``threshold`` of a profile from its two sides (each (xs, dchi))."""
    lo_runs, hi_runs = _side_runs(*left, threshold), _side_runs(*right, threshold)
    if not lo_runs or not hi_runs:
        return []
    out = [(end, start) for start, end in reversed(lo_runs[1:])]
    out.append((lo_runs[0][1], hi_runs[0][1]))
    return out + hi_runs[1:]


def _union(regions):
    """Union of (lower, upper) regions (None: open), sorted."""
    key = lambda r: -np.inf if r[0] is None else r[0]  # noqa: E731
    out = []
    for lo, hi in sorted(regions, key=key):
        if out and (out[-1][1] is None or (lo is not None and lo <= out[-1][1])):
            prev = out[-1]
            out[-1] = (prev[0], None if prev[1] is None or hi is None else max(prev[1], hi))
        else:
            out.append((lo, hi))
    return out


def _hull(regions):
    """(lower, upper) of sorted regions; (None, None) when there are none."""
    return (regions[0][0], regions[-1][1]) if regions else (None, None)


def profile_one(problem: Problem, theta: np.ndarray, chi2_best: float, j: int, step: float, scale: float,
                log_coord: bool, steps=PROFILE_STEPS, levels: dict | None = None) -> Profile:
    """Profile parameter ``j`` on both sides of ``theta`` (see :func:`profile_parameters`).

    ``chi2_best`` is the reference of the rises: the global best, which is below the chi-square at
    ``theta`` when ``theta`` is another minimum (a side branch). ``levels`` replaces the rises of the
    68 % and 95 % intervals (default :func:`rise_levels`; a calibrated level, :func:`calibrate_levels`).

    Each side walks the grid ``steps`` x ``step`` until the rise passes 1.2 x the 95 % level, then on
    with :data:`WALK_ON_STEPS` coarse points out to the span or the bound: a second valley that dips
    below a level there becomes a region of its own (``Profile.regions``; its outer end refined by
    :data:`WALK_ON_BISECTIONS` bisections), and the interval is the hull of the regions. The grid
    points are solved fast; the bracket of each side's first crossing of each level is then solved
    to its minimum and tightened (:func:`_refine_crossing`, :data:`PROFILE_POLISH`).
    """
    lo, hi = problem.lower[j], problem.upper[j]
    best = theta[j]
    free = problem.vary.copy()
    free[j] = False
    to = (lambda u: np.exp(u)) if log_coord else (lambda u: u)  # noqa: E731
    u0 = np.log(best) if log_coord else best
    name = problem.names[j]
    cap = LOG_SPAN if log_coord or name.startswith("ln_") else (PHI0_SPAN if name == "phi0" else 50.0 * step)
    levels = dict(levels) if levels is not None else rise_levels(scale, problem.dof)
    stop = 1.2 * levels["95"]

    def point(off, sign, start, max_nfev=PROFILE_MAX_NFEV, polish=False):
        """The constrained fit at offset ``off`` on side ``sign``: (value, rise, theta, at the bound).

        ``polish``: solved to :data:`PROFILE_POLISH_TOL` (the points an interval end is read from).
        """
        u, hit = u0 + sign * off, False
        bound = lo if sign < 0 else hi
        ub = (np.log(bound) if bound > 0 else -np.inf) if log_coord else bound
        if np.isfinite(ub) and sign * (u - ub) >= 0:
            u, hit = ub, True
        v = float(to(u))
        t = start.copy()
        t[j] = v
        if polish:
            t, c, _ = problem.solve(t, free, max_nfev=PROFILE_POLISH_NFEV, tol=PROFILE_POLISH_TOL)
        else:
            t, c, _ = problem.solve(t, free, max_nfev=max_nfev, tol=PROFILE_TOL)
        return v, c - chi2_best, t, hit

    sides = {}
    for sign in (-1.0, 1.0):
        offsets = [g * step for g in steps if g * step < cap] + [cap]
        xs, dchi, thetas, offs = [best], [problem.chisqr(theta) - chi2_best], [theta.copy()], [0.0]
        start, hit = theta.copy(), False
        for k, off in enumerate(offsets):
            v, dc, t, hit = point(off, sign, start)
            if hit and at_bound(best, lo, hi) and abs(v - best) <= BOUND_TOL * max(abs(v), 1e-12):
                break
            xs.append(v)
            dchi.append(dc)
            thetas.append(t)
            offs.append(off)
            start = t
            if hit:
                break
            if dc > stop:
                # walk on, coarsely, to the span: a second valley below the level is not hidden
                if off < cap:
                    for off2 in np.geomspace(off, cap, WALK_ON_STEPS + 1)[1:]:
                        v, dc, t, hit = point(float(off2), sign, start, WALK_ON_MAX_NFEV)
                        xs.append(v)
                        dchi.append(dc)
                        thetas.append(t)
                        offs.append(float(off2))
                        start = t
                        if hit:
                            break
                break
        if PROFILE_POLISH:
            polished = {0.0}
            for thr in sorted(levels.values()):
                _refine_crossing(point, sign, xs, dchi, thetas, offs, thr, polished)
        _refine_far_valley(point, sign, xs, dchi, thetas, offs, levels["95"])
        sides[sign] = (np.array(xs), np.array(dchi), thetas, hit)
    xl, dl, tl, hl = sides[-1.0]
    xr, dr, tr, hr = sides[1.0]
    regions = {level: _regions((xl, dl), (xr, dr), thr) for level, thr in levels.items()}
    ints = {level: _hull(r) for level, r in regions.items()}
    verdict = _verdict(best, lo, hi, ints["95"])
    values = np.concatenate([xl[:0:-1], xr])
    chis = np.concatenate([dl[:0:-1], dr]) + chi2_best
    thetas = np.array(tl[:0:-1] + tr)
    return Profile(problem.names[j], float(best), values, chis, thetas, ints["68"], ints["95"], verdict,
                   (float(xl[-1]), float(xr[-1])), (hl, hr), float(dl[0]), float(scale), levels, regions,
                   (_walked_end(xl, dl, stop), _walked_end(xr, dr, stop)))


def _insert_point(xs, dchi, thetas, offs, off, v, dc, t):
    """Insert a profile point at offset ``off`` into a side's lists, keeping the offsets ascending (walk order)."""
    at = int(np.searchsorted(np.asarray(offs), off))
    offs.insert(at, off)
    xs.insert(at, v)
    dchi.insert(at, dc)
    thetas.insert(at, t)


def _refine_crossing(point, sign, xs, dchi, thetas, offs, threshold, polished):
    """Solve the bracket of a side's first crossing of ``threshold`` to its minimum and tighten it.

    The two points around the first crossing are solved on (``point(..., polish=True)``, from their
    own optimum) until both are polished, the crossing moving outwards where a polished rise falls
    below the threshold; then secant steps in sqrt(rise) (exact for a parabolic profile), each clipped
    to the middle 70 % of the bracket (a bisection after two steps that moved the same end) and
    started from its inner end, at most :data:`PROFILE_CROSSING_STEPS`, until the bracket spans at
    most :data:`PROFILE_CROSSING_SPREAD` x sqrt(threshold). The lists (walk order, offsets ascending) are changed in place; ``polished``
    holds the offsets already solved on.
    """
    target, steps, moved = np.sqrt(threshold), 0, []
    for _ in range(len(offs) + PROFILE_CROSSING_STEPS + 1):
        d = np.asarray(dchi)
        if not d[0] < threshold:
            return                               # a side branch that starts above: no crossing to place
        above = np.flatnonzero(np.isfinite(d) & (d >= threshold))
        if above.size == 0:
            return                               # open side
        k = int(above[0])
        inner = max(i for i in range(k) if np.isfinite(d[i]))
        rough = [i for i in (inner, k) if offs[i] not in polished]
        for i in rough:
            xs[i], dchi[i], thetas[i], _ = point(offs[i], sign, thetas[i], polish=True)
            polished.add(offs[i])
        if rough:
            continue
        ra, rb = np.sqrt(max(d[inner], 0.0)), np.sqrt(d[k])
        if rb - ra <= PROFILE_CROSSING_SPREAD * target or steps == PROFILE_CROSSING_STEPS:
            return
        a, b = offs[inner], offs[k]
        # a secant step; a bisection after two that moved the same end (regula falsi stalls on one side)
        frac = 0.5 if len(moved) >= 2 and moved[-1] == moved[-2] else float(np.clip((target - ra) / (rb - ra), 0.15, 0.85))
        off = a + frac * (b - a)
        v, dc, t, _ = point(off, sign, thetas[inner], polish=True)
        moved.append(dc < threshold)
        steps += 1
        polished.add(off)
        _insert_point(xs, dchi, thetas, offs, off, v, dc, t)


def _refine_far_valley(point, sign, xs, dchi, thetas, offs, level95):
    """Bisect the outer end of the farthest dip below ``level95`` that lies past a rise above it.

    The coarse walk-on places its points far apart; a second valley's outer crossing interpolated
    between them would be crude. The lists (walk order) are extended in place, kept in walk order.
    """
    d = np.asarray(dchi)
    above = np.flatnonzero(np.isfinite(d) & (d >= level95))
    if above.size == 0:
        return
    dips = [i for i in range(int(above[0]) + 1, len(d)) if np.isfinite(d[i]) and d[i] < level95]
    if not dips or dips[-1] == len(d) - 1:
        return                       # no second valley, or one that stays open to the end of the walk
    i = dips[-1]
    a, b, start = offs[i], offs[i + 1], thetas[i]
    extra = []
    for _ in range(WALK_ON_BISECTIONS):
        mid = 0.5 * (a + b)
        v, dc, t, _ = point(mid, sign, start)
        extra.append((mid, v, dc, t))
        if dc < level95:
            a, start = mid, t
        else:
            b = mid
    for mid, v, dc, t in extra:
        _insert_point(xs, dchi, thetas, offs, mid, v, dc, t)


def _verdict(best: float, lo: float, hi: float, interval_95: tuple) -> str:
    """The verdict from a 95 % interval: at_bound, determined, one side only, or not determined."""
    if at_bound(best, lo, hi):
        return "at_bound"
    lo95, hi95 = interval_95
    if lo95 is not None and hi95 is not None:
        return "determined"
    if lo95 is not None:
        return "lower_bound_only"
    if hi95 is not None:
        return "upper_bound_only"
    return "not_determined"


def merge_branches(main: Profile, branches: list[Profile], lo: float, hi: float) -> Profile:
    """Join the profile of the best fit with those started from other minima within the margin.

    A warm-started profile follows one valley; another minimum within the margin is a second
    valley. The regions below each level are the union of every branch's regions (a branch whose
    own minimum is above the level adds nothing), the interval is their hull (a side open in one
    branch is open in the hull); the verdict follows from the hull.
    """
    ints, regions = {}, {}
    for level, key in (("interval_68", "68"), ("interval_95", "95")):
        use = [main] + [br for br in branches if br.rise0 < br.levels[key]]
        regions[key] = _union([r for br in use for r in br.regions.get(key, [getattr(br, level)])])
        ints[level] = _hull(regions[key])
    values = np.concatenate([main.values] + [b.values for b in branches])
    chis = np.concatenate([main.chisqr] + [b.chisqr for b in branches])
    thetas = np.concatenate([main.thetas] + [b.thetas for b in branches])
    order = np.argsort(values, kind="stable")
    return Profile(main.name, main.best, values[order], chis[order], thetas[order], ints["interval_68"],
                   ints["interval_95"], _verdict(main.best, lo, hi, ints["interval_95"]),
                   (min([main.reached[0]] + [b.reached[0] for b in branches]), max([main.reached[1]] + [b.reached[1] for b in branches])),
                   main.hit_bound, main.rise0, main.scale, main.levels, regions,
                   (min([main.walked[0]] + [b.walked[0] for b in branches]), max([main.walked[1]] + [b.walked[1] for b in branches])))


def covariance(problem: Problem, theta: np.ndarray, scale: float, log_coord: np.ndarray):
    """Covariance of the varied parameters in the profile coordinates (log where ``log_coord``).

    Returns (cov, condition number); cov has NaN rows where J^T J is singular.
    """
    idx = np.flatnonzero(problem.vary)
    if idx.size == 0:
        return idx, np.zeros((0, 0)), 1.0
    J = problem.jacobian(theta)[:, idx]
    J = J * np.where(log_coord[idx], theta[idx], 1.0)[None, :]
    H = J.T @ J
    w, V = np.linalg.eigh(H)
    cond = float(w.max() / w.min()) if w.min() > 0 else np.inf
    null_level = w.max() * SINGULAR_RCOND
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_w = np.where(w > null_level, 1.0 / w, 0.0)
    cov = (V * inv_w) @ V.T * scale
    # directions with a vanishing eigenvalue (at the level of rounding): the parameters with a
    # sizeable share in them have no finite error
    null = V[:, w <= null_level]
    bad = np.any(np.abs(null) > 0.05, axis=1) if null.size else np.zeros(idx.size, bool)
    cov[bad, :] = np.nan
    cov[:, bad] = np.nan
    return idx, cov, cond


def profile_parameters(problem: Problem, theta: np.ndarray, chi2_best: float, scale: float,
                       which: list[str] | None = None, steps=PROFILE_STEPS,
                       levels: dict | None = None) -> dict[str, Profile]:
    """Profile chi-square, 68 %/95 % intervals and verdict of each varied parameter in ``which``.

    Parameters
    ----------
    problem : Problem
    theta : numpy.ndarray
        The best fit (all parameters, in ``problem.names`` order).
    chi2_best : float
        Its chi-square.
    scale : float
        Factor on the chi-square rises (the reduced chi-square when the error scale is estimated
        from the residuals, 1 when the error bars are taken as right).
    which : list of str, optional
        Parameters to profile (default: all varied ones).
    levels : dict, optional
        name -> ``{"68": rise, "95": rise}`` for parameters whose levels are not :func:`rise_levels`
        (calibrated ones, :func:`calibrate_levels`).

    Returns
    -------
    dict
        name -> :class:`Profile`.

    Notes
    -----
    Positive parameters are profiled in ln(value), the others linearly. The grid steps are
    :data:`PROFILE_STEPS` times the covariance error in that coordinate (0.1 in ln, 0.005 in phi0
    where the covariance gives none) out to a factor of 100 (ln) or 0.05 (phi0) or a bound; a
    side stops refining once the rise passes 1.2 x 3.84 x ``scale`` and walks on coarsely to its span
    (:func:`profile_one`). A side that never rises that far is open: the interval is None there.
    """
    names = problem.names
    log_coord = _positive(problem, theta)
    idx, cov, _ = covariance(problem, theta, scale, log_coord)
    err = np.full(len(names), np.nan)
    err[idx] = np.sqrt(np.abs(np.diag(cov)))
    out = {}
    for j, n in enumerate(names):
        if not problem.vary[j] or (which is not None and n not in which):
            continue
        default = 0.1 if log_coord[j] else (0.005 if n == "phi0" else max(0.1 * abs(theta[j]), 1e-3))
        step = err[j] if np.isfinite(err[j]) and err[j] > 0 else default
        step = float(min(step, LOG_SPAN / 4 if log_coord[j] else (PHI0_SPAN / 4 if n == "phi0" else step)))
        out[n] = profile_one(problem, theta, chi2_best, j, step, scale, bool(log_coord[j]), steps,
                             (levels or {}).get(n))
    return out


# --------------------------------------------------------------------------------------------
# calibrated levels: a parametric bootstrap of the profile statistic
# --------------------------------------------------------------------------------------------
#: Evaluations and tolerance of the refits of a calibration replicate (started at the generating values).
CALIBRATION_MAX_NFEV = 200
CALIBRATION_TOL = 1e-6


@dataclass
class Calibration:
    """Profile levels calibrated per parameter by a parametric bootstrap (:func:`calibrate_levels`).

    Attributes
    ----------
    replicates : int
        Replicates drawn.
    used : int
        Replicates whose refits all ended at a finite chi-square (the quantiles are over these).
    levels : dict
        name -> ``{"68": rise, "95": rise}``: the chi-square rises that define that parameter's
        intervals (in the data's chi-square, i.e. times the scale where it is estimated): the
        larger of the bootstrap quantile and the standard level (:func:`calibrate_levels`).
    quantiles : dict
        name -> ``{"68": rise, "95": rise}``: the bootstrap quantiles themselves.
    levels_95_range : dict
        name -> [lower, upper]: the 95 % level at the order statistics one binomial standard
        deviation either side of its rank (how far the level itself is uncertain with ``used``).
    default_levels : dict
        The levels they replace (:func:`rise_levels`).
    seed : int
    starts : int
        Starts of each replicate's free refit besides the generating values (the fit's multistart).
    """

    replicates: int
    used: int
    levels: dict
    levels_95_range: dict
    default_levels: dict
    seed: int
    starts: int = 0
    quantiles: dict = field(default_factory=dict)

    @property
    def raised(self) -> list[str]:
        """The parameters whose calibrated level is above the standard one at 68 % or 95 %."""
        return [n for n, lv in self.levels.items() if any(lv[k] > self.default_levels[k] for k in ("68", "95"))]

    def to_json(self) -> dict:
        return {"replicates": self.replicates, "used": self.used, "levels": self.levels, "quantiles": self.quantiles,
                "raised": self.raised, "levels_95_range": self.levels_95_range, "default_levels": self.default_levels,
                "seed": self.seed, "starts": self.starts}


def calibrate_levels(problem: Problem, theta: np.ndarray, chi2: float, scale: float, names: list[str],
                     replicates: int, seed: int = 0,
                     starts: list[tuple[str, np.ndarray]] | None = None) -> Calibration:
    """Levels of the profile intervals from a parametric bootstrap of the profile statistic.

    Each of ``replicates`` synthetic data sets is the best-fit model ``theta`` plus Gaussian noise
    with the data's own error bars (times sqrt(``scale``): the estimated error scale where the
    problem has ``dof``). It is refitted with everything free and, for each parameter of ``names``,
    with that parameter held at its generating value; the statistic is the rise of the chi-square
    between the two (over the replicate's own reduced chi-square when the scale is estimated, as
    for the data). Its 68.27 % and 95 % quantiles (times ``scale``) are that parameter's levels.
    For a linear model with Gaussian errors the statistic is exactly chi-square(1) (absolute error
    bars) or F(1, n - p) (estimated scale), the levels of :func:`rise_levels`; a nonlinear fit of
    few curves has a wider distribution, and its intervals then need higher levels to cover.

    A calibrated level never goes below the standard one: the quantile of K statistics is itself
    uncertain, and in the calibration benchmark (docs/benchmarks/calibration.md) the standard
    intervals cover less than nominal, never more, so a lower level would only lose coverage.

    The free refit of a replicate searches as the fit of the data did: from the generating values
    and from every start of ``starts`` (the fit's multistart starts and the other minima it found),
    keeping the lowest; each held refit starts from the generating values and from that lowest
    free optimum with the held parameter put back at its generating value. A replicate whose
    lowest minimum lies in another valley than the generating values then counts with the whole
    rise between the valleys, as a fit of real data that lands in another valley does. Without
    ``starts`` the refits start at the generating values only (a replicate never leaves their valley).

    Parameters
    ----------
    problem : Problem
        Its design ``d`` must be a dataclass with ``y`` (the fitted data) and ``s`` (their errors).
    theta, chi2 : numpy.ndarray, float
        The best fit and its chi-square.
    scale : float
        The chi-square scale of the intervals (1 with absolute error bars).
    names : list of str
        Parameters to calibrate.
    replicates : int
        Synthetic data sets (cost: 1 + len(names) refits each, started at the generating values;
        with ``starts`` len(starts) + 2 len(names) more).
    seed : int
    starts : list of (label, theta), optional
        Where the free refits of every replicate also start (the multistart of the fit).

    Returns
    -------
    Calibration
    """
    rng = np.random.default_rng(seed)
    cols = [problem.names.index(n) for n in names]
    d = problem.d
    n_data = len(d.y)
    predicted = d.y - d.s * problem.ev.residual(theta, d)[:n_data]
    sd = np.sqrt(scale) * np.asarray(d.s)
    stats = np.full((int(replicates), len(cols)), np.nan)
    for k in range(int(replicates)):
        rep = dataclasses.replace(problem, d=dataclasses.replace(d, y=predicted + sd * rng.standard_normal(n_data)))
        t_free, c_free, _ = rep.solve(theta, rep.vary, max_nfev=CALIBRATION_MAX_NFEV, tol=CALIBRATION_TOL)
        for _, start in starts or ():
            t, c, _ = rep.solve(start, rep.vary, max_nfev=CALIBRATION_MAX_NFEV, tol=CALIBRATION_TOL)
            if c < c_free:
                t_free, c_free = t, c
        held = []
        for j in cols:
            free = rep.vary.copy()
            free[j] = False
            t, c, _ = rep.solve(theta, free, max_nfev=CALIBRATION_MAX_NFEV, tol=CALIBRATION_TOL)
            if starts:
                other = t_free.copy()
                other[j] = theta[j]
                t2, c2, _ = rep.solve(other, free, max_nfev=CALIBRATION_MAX_NFEV, tol=CALIBRATION_TOL)
                if c2 < c:
                    t, c = t2, c2
            held.append((c, t))
        c_held = np.array([c for c, _ in held])
        if c_held.size and np.nanmin(c_held) < c_free:
            # the free refit stopped above a held one: refit from there (the free minimum is at most that)
            _, c2, _ = rep.solve(held[int(np.nanargmin(c_held))][1], rep.vary, max_nfev=CALIBRATION_MAX_NFEV,
                                 tol=CALIBRATION_TOL)
            c_free = min(c2, float(np.nanmin(c_held)))
        if not (np.isfinite(c_free) and np.all(np.isfinite(c_held))):
            continue
        rise = np.maximum(c_held - c_free, 0.0)
        if problem.dof is not None and problem.dof > 0:
            rise = rise / max(c_free / problem.dof, 1e-300)
        stats[k] = rise
    ok = stats[np.all(np.isfinite(stats), axis=1)]
    used = int(ok.shape[0])
    levels, quantiles, ranges = {}, {}, {}
    standard = rise_levels(scale, problem.dof)
    if used:
        q = {key: LEVEL_PROBABILITY[key] for key in ("68", "95")}
        half = np.sqrt(used * 0.95 * 0.05)
        for i, n in enumerate(names):
            col = np.sort(ok[:, i])
            # the p (K + 1)-th of the K sorted statistics ("weibull"): a new draw falls below it with
            # probability p, where the plain p-quantile (numpy's default) covers (p (K - 1) + 1)/(K + 1),
            # 0.928 in place of 0.95 at K = 40 (Davison and Hinkley, Bootstrap Methods, 1997, sec. 5.2)
            quantiles[n] = {key: float(scale * np.quantile(col, p, method="weibull")) for key, p in q.items()}
            levels[n] = {key: max(quantiles[n][key], standard[key]) for key in q}
            ranks = np.clip(np.round([0.95 * used - half, 0.95 * used + half]).astype(int) - 1, 0, used - 1)
            ranges[n] = [float(scale * col[r]) for r in ranks]
    return Calibration(int(replicates), used, levels, ranges, standard, int(seed), len(starts or ()), quantiles)


# --------------------------------------------------------------------------------------------
# multistart
# --------------------------------------------------------------------------------------------
@dataclass
class Minimum:
    """One local minimum found by :func:`multistart`."""

    theta: np.ndarray
    chisqr: float
    start: str
    n_starts: int = 1


def _distinct(a: Minimum, b_theta: np.ndarray, b_chi2: float, vary: np.ndarray) -> bool:
    """Two optima are distinct minima when their chi-squares differ (by 1e-6 relative) and a varied
    parameter differs by more than 1 % of the larger magnitude; a flat valley is one minimum."""
    if abs(a.chisqr - b_chi2) <= 1e-6 * max(1.0, abs(b_chi2)):
        return False
    x, y = a.theta[vary], b_theta[vary]
    size = np.maximum(np.abs(x), np.abs(y))
    return bool(np.any((np.abs(x - y) > 1e-2 * size) & (size > 1e-8)))


def multistart(problem: Problem, starts: list[tuple[str, np.ndarray]], margin: float) -> list[Minimum]:
    """Fit from every start; the distinct minima, best first, within ``margin`` of the best chi-square.

    Parameters
    ----------
    problem : Problem
    starts : list of (label, theta)
    margin : float
        Chi-square margin above the best within which a minimum is kept (the caller states it:
        3.84 x the chi-square scale by default).
    """
    found: list[Minimum] = []
    for label, t0 in starts:
        t, c, ok = problem.solve(t0, problem.vary, max_nfev=400, tol=1e-8)
        if not np.isfinite(c):
            continue
        for m in found:
            if not _distinct(m, t, c, problem.vary):
                m.n_starts += 1
                if c < m.chisqr:
                    m.theta, m.chisqr = t, c
                break
        else:
            found.append(Minimum(t, c, label))
    found.sort(key=lambda m: m.chisqr)
    if not found:
        return []
    return [m for m in found if m.chisqr <= found[0].chisqr + margin]


def spread_starts(problem: Problem, theta: np.ndarray, n: int, seed: int) -> list[tuple[str, np.ndarray]]:
    """Starts around ``theta``: the shared physical parameters moved in log by up to a factor of 3.

    The moved parameters are the non-anisotropy ones (onset, perturbation, crossover; phi0 by up to
    0.01 towards the data), deterministic for a given ``seed``.
    """
    rng = np.random.default_rng(seed)
    names = problem.names
    out = []
    movable = [j for j, nm in enumerate(names) if problem.vary[j] and not nm.startswith(("C_", "c0", "c1", "c2"))]
    for k in range(n):
        t = theta.copy()
        for j in movable:
            if names[j] == "phi0":
                t[j] = max(problem.lower[j] + 1e-4, theta[j] + rng.uniform(-0.01, 0.01))
            elif theta[j] > 0 and problem.lower[j] >= 0:
                t[j] = theta[j] * np.exp(rng.uniform(-np.log(3.0), np.log(3.0)))
            t[j] = float(np.clip(t[j], problem.lower[j], problem.upper[j]))
        out.append((f"spread {k}", t))
    return out


# --------------------------------------------------------------------------------------------
# sloppy modes
# --------------------------------------------------------------------------------------------
def sloppy_modes(problem: Problem, theta: np.ndarray, n: int = 3) -> pd.DataFrame:
    """Stiffest and sloppiest eigen-directions of the Fisher information in log-parameters.

    Returns
    -------
    pandas.DataFrame
        One row per mode (``kind`` "stiff"/"sloppy", ``eigenvalue`` of J^T J in the coordinates
        ln(value) for positive parameters and value otherwise, ``combination``: the components
        above 0.2 in size, e.g. "+0.71 ln(sigma0) -0.70 beta").
    """
    log_coord = _positive(problem, theta)
    idx = np.flatnonzero(problem.vary)
    if idx.size == 0:
        return pd.DataFrame(columns=["kind", "eigenvalue", "combination"])
    J = problem.jacobian(theta)[:, idx] * np.where(log_coord[idx], theta[idx], 1.0)[None, :]
    w, V = np.linalg.eigh(J.T @ J)
    names = problem.names
    label = [f"ln({names[j]})" if log_coord[j] else names[j] for j in idx]
    rows = []
    stiff = list(range(len(w) - 1, max(len(w) - 1 - n, -1), -1))
    sloppy = [k for k in range(min(n, len(w))) if k not in stiff]
    for kind, ks in (("stiff", stiff), ("sloppy", sloppy)):
        for k in ks:
            v = V[:, k] * np.sign(V[np.argmax(np.abs(V[:, k])), k])
            big = np.argsort(-np.abs(v))
            comb = " ".join(f"{v[i]:+.2f} {label[i]}" for i in big if abs(v[i]) >= 0.2)
            rows.append({"kind": kind, "eigenvalue": float(w[k]), "combination": comb})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------------------------
# the summary of one fit
# --------------------------------------------------------------------------------------------
@dataclass
class Identifiability:
    """What the data determine in a fit: profiles, verdicts, other minima, sloppy modes, warnings.

    Attributes
    ----------
    verdicts : dict
        name -> one of :data:`VERDICTS` (``fixed`` for held parameters).
    interval_68, interval_95 : dict
        name -> (lower, upper), None on an open side; from the profile, or from the covariance
        (Wald) for parameters not profiled (``method`` says which).
    method : dict
        name -> "profile", "covariance" or "fixed".
    profiles : dict
        name -> :class:`Profile`.
    minima : list of dict
        Distinct minima within ``margin`` of the best (chi-square, start, parameter values).
    margin : float
        The chi-square margin used for ``minima``.
    scale : float
        The factor on the chi-square rises (reduced chi-square, or 1).
    scale_note : str
        Plain sentence on the error model behind ``scale``.
    sloppy : pandas.DataFrame
        :func:`sloppy_modes`.
    condition : float
        Condition number of J^T J in the profile coordinates (inf: singular).
    warnings : list of str
        Plain sentences, also issued with :func:`warnings.warn`.
    levels : dict
        The chi-square rises of the 68 % and 95 % intervals (:func:`rise_levels`); a calibrated
        parameter has its own (``calibration.levels``).
    precision : dict
        name -> :func:`precision` of its 95 % interval (free parameters).
    calibration : Calibration, optional
        The calibrated levels (``assess(..., calibrate=K)``), None without.
    """

    verdicts: dict
    interval_68: dict
    interval_95: dict
    method: dict
    profiles: dict = field(repr=False)
    minima: list
    margin: float
    scale: float
    scale_note: str
    sloppy: pd.DataFrame
    condition: float
    warnings: list
    log_coordinates: dict = field(default_factory=dict)
    covariance_z: np.ndarray | None = field(default=None, repr=False)
    varied: list = field(default_factory=list)
    derived: dict = field(default_factory=dict)
    levels: dict = field(default_factory=dict)
    precision: dict = field(default_factory=dict)
    calibration: Calibration | None = None

    def regions_95(self) -> dict:
        """name -> the disjoint 95 % regions of each profiled parameter whose region is not connected."""
        return {n: pr.regions["95"] for n, pr in self.profiles.items() if len(pr.regions.get("95", [])) > 1}

    def to_json(self) -> dict:
        return {"verdicts": self.verdicts, "interval_68": self.interval_68, "interval_95": self.interval_95,
                "levels": self.levels, "precision": self.precision,
                "calibration": None if self.calibration is None else self.calibration.to_json(),
                "regions_95": self.regions_95(),
                "method": self.method, "minima": self.minima, "margin": self.margin, "scale": self.scale,
                "scale_note": self.scale_note, "sloppy": self.sloppy.to_dict(orient="records"),
                "condition": self.condition, "warnings": self.warnings, "derived": self.derived}


def precision(value: float, interval: tuple, log_coord: bool) -> dict:
    """How precisely a 95 % interval fixes a parameter.

    Returns
    -------
    dict
        ``measure``: "decades" for a positive parameter (log10 of upper/lower: 1 is a factor of 10),
        "relative_width" otherwise ((upper - lower)/|value|); ``value``: the number, None where an end
        is open; ``loose``: True when it exceeds :data:`LOOSE_DECADES` or :data:`LOOSE_RELATIVE`.
    """
    lo, hi = interval
    if log_coord:
        v = float(np.log10(hi / lo)) if lo is not None and hi is not None and lo > 0 else None
        return {"measure": "decades", "value": v, "loose": bool(v is not None and v > LOOSE_DECADES)}
    v = float((hi - lo) / abs(value)) if lo is not None and hi is not None and value != 0 else None
    return {"measure": "relative_width", "value": v, "loose": bool(v is not None and v > LOOSE_RELATIVE)}


def wald_interval(value: float, err: float, z: float, lo: float, hi: float, log_coord: bool):
    """Interval value +- z err (in ln for positive parameters), clipped to the bounds; None if err is not finite."""
    if not np.isfinite(err):
        return (None, None)
    if log_coord:
        a, b = value * np.exp(-z * err), value * np.exp(z * err)
    else:
        a, b = value - z * err, value + z * err
    return (float(max(a, lo)), float(min(b, hi)))


def assess(problem: Problem, theta: np.ndarray, chi2: float, scale: float, scale_note: str,
           starts: list[tuple[str, np.ndarray]], profile_names: list[str] | None = None,
           margin: float | None = None, scale_groups: dict | None = None, calibrate: int = 0,
           calibrate_names: list[str] | None = None, seed: int = 0) -> tuple[np.ndarray, float, Identifiability]:
    """Multistart, profiles, verdicts and sloppy modes of a fit; returns the (possibly better) optimum.

    Parameters
    ----------
    problem : Problem
    theta, chi2 : numpy.ndarray, float
        The optimum found by the fit and its chi-square.
    scale : float
        Factor on the chi-square rises and on the margin (reduced chi-square or 1).
    scale_note : str
        Which error model gives ``scale``, as a sentence for the result.
    starts : list of (label, theta)
        Further starting points for the multistart (the optimum itself is always one).
    profile_names : list of str, optional
        Parameters to profile (default all varied); the others get covariance (Wald) intervals.
    margin : float, optional
        Chi-square margin of the minima kept (default 3.84 x ``scale``).
    scale_groups : dict, optional
        label -> indices of positive parameters whose common scale is profiled
        (:func:`scale_profile`), e.g. ``{"C_scale": [indices of the C_i]}``.
    calibrate : int, optional
        Replicates of a parametric bootstrap of the profile statistic (:func:`calibrate_levels`;
        default 0: none). The profiled parameters of ``calibrate_names`` (default all profiled) that
        are ``determined`` with the standard levels are then profiled again with their calibrated
        levels, and their intervals and verdicts come from those.
    seed : int
        Seed of the calibration replicates.

    Returns
    -------
    (theta, chi2, Identifiability)
        When a start or a profile reaches a lower chi-square than the fit (by more than 1e-3 x
        ``scale``), the optimum moves there, the profiles are redone from it and a warning says so; a
        lower chi-square on the new profiles moves it again, up to :data:`PROFILE_MOVES` times.
    """
    given_margin = margin
    levels = rise_levels(scale, problem.dof)
    margin = levels["95"] if margin is None else margin
    notes = []

    def rescale(chi2_new):
        """With an estimated error scale (``problem.dof``), the scale, levels and margin follow the new optimum's
        chi-square: a fit that moved from a wrong minimum must not keep the inflated scale of that minimum."""
        nonlocal scale, levels, margin
        if problem.dof is None or not problem.dof > 0 or not chi2_new > 0:
            return
        scale = float(chi2_new / problem.dof)
        levels = rise_levels(scale, problem.dof)
        margin = levels["95"] if given_margin is None else given_margin

    minima = multistart(problem, [("fit", theta)] + list(starts), margin)
    if minima and minima[0].chisqr < chi2 - 1e-3 * scale:
        notes.append(f"a start ({minima[0].start}) reached a lower chi-square than the fit "
                     f"({minima[0].chisqr:.6g} against {chi2:.6g}); the lower minimum is reported.")
        theta, chi2 = minima[0].theta, minima[0].chisqr
        rescale(chi2)
        minima = [m for m in minima if m.chisqr <= chi2 + margin]
    profiles = profile_parameters(problem, theta, chi2, scale, profile_names)
    for _ in range(PROFILE_MOVES):
        lowest = min(((p.chisqr.min(), p) for p in profiles.values()), key=lambda t: t[0], default=(np.inf, None))
        if not lowest[0] < chi2 - 1e-3 * scale:
            break
        p = lowest[1]
        t0 = p.thetas[int(np.argmin(p.chisqr))]
        t, c, _ = problem.solve(t0, problem.vary)
        if not c < chi2:
            break
        notes.append(f"the profile of {p.name} found a lower chi-square ({c:.6g} against {chi2:.6g}); "
                     "the fit moved there and the profiles were redone.")
        theta, chi2 = t, c
        rescale(chi2)
        profiles = profile_parameters(problem, theta, chi2, scale, profile_names)
        minima = [m for m in multistart(problem, [("fit", theta)] + [(m.start, m.theta) for m in minima], margin)]
    names = problem.names

    def with_branches(found: dict, levels_by_name: dict | None = None) -> dict:
        """Merge into ``found`` the profiles started from the other minima within the margin."""
        for m in minima[1:1 + MAX_BRANCHES]:
            side = profile_parameters(problem, m.theta, chi2, scale, list(found), levels=levels_by_name)
            for n, pr in side.items():
                j = names.index(n)
                found[n] = merge_branches(found[n], [pr], problem.lower[j], problem.upper[j])
        return found

    profiles = with_branches(profiles)
    calibration = None
    if calibrate:
        chosen = [n for n in (calibrate_names if calibrate_names is not None else list(profiles))
                  if n in profiles and profiles[n].verdict == "determined"]
        searched = [(label, t) for label, t in starts] + [(m.start, m.theta) for m in minima[1:]]
        calibration = calibrate_levels(problem, theta, chi2, scale, chosen, int(calibrate), seed, starts=searched)
        raised = {n: calibration.levels[n] for n in calibration.raised}
        if raised:
            redo = profile_parameters(problem, theta, chi2, scale, list(raised), levels=raised)
            profiles.update(with_branches(redo, raised))
        notes.extend(calibration_sentences(calibration))
    log_coord = _positive(problem, theta)
    idx, cov, cond = covariance(problem, theta, scale, log_coord)
    err = np.full(len(names), np.nan)
    err[idx] = np.sqrt(np.abs(np.diag(cov)))
    branch_err = []
    for m in minima[1:1 + MAX_BRANCHES]:
        _, cov_m, _ = covariance(problem, m.theta, scale, _positive(problem, m.theta))
        e = np.full(len(names), np.nan)
        e[idx] = np.sqrt(np.abs(np.diag(cov_m)))
        branch_err.append(e)
    verdicts, i68, i95, method = {}, {}, {}, {}
    for j, n in enumerate(names):
        if not problem.vary[j]:
            verdicts[n], i68[n], i95[n], method[n] = "fixed", (None, None), (None, None), "fixed"
        elif n in profiles:
            pr = profiles[n]
            verdicts[n], i68[n], i95[n], method[n] = pr.verdict, pr.interval_68, pr.interval_95, "profile"
        else:
            # not profiled (the per-phi C): the covariance interval at each minimum within the margin, hulled
            lo, hi = problem.lower[j], problem.upper[j]
            for level, store in (("68", i68), ("95", i95)):
                z = float(np.sqrt(levels[level] / scale))    # 1 and 1.96, or the t quantiles with an estimated scale
                ends = [wald_interval(theta[j], err[j], z, lo, hi, bool(log_coord[j]))]
                for m, e in zip(minima[1:1 + MAX_BRANCHES], branch_err):
                    if m.chisqr - chi2 < levels[level]:
                        ends.append(wald_interval(m.theta[j], e[j], z, lo, hi, bool(log_coord[j])))
                store[n] = (None if any(a is None for a, _ in ends) else min(a for a, _ in ends),
                            None if any(b is None for _, b in ends) else max(b for _, b in ends))
            method[n] = "covariance"
            if at_bound(theta[j], lo, hi):
                verdicts[n] = "at_bound"
            elif i95[n][0] is None or (log_coord[j] and err[j] > 1.0):
                verdicts[n] = "not_determined"
            else:
                verdicts[n] = "determined"
    if not np.isfinite(cond) or cond > 1e14 or np.any(~np.isfinite(err[idx])):
        singular = [names[j] for j in idx if not np.isfinite(err[j])]
        notes.append("the covariance is singular (condition number "
                     f"{cond:.3g}); no finite covariance error for {', '.join(singular) or 'some combinations'}.")
    prec = {n: precision(theta[j], i95[n], bool(log_coord[j])) for j, n in enumerate(names) if problem.vary[j]}
    vague = [n for n in prec if verdicts[n] == "determined" and prec[n]["loose"]]
    if vague:
        said = [f"{n} (95 % interval [{i95[n][0]:.3g}, {i95[n][1]:.3g}], a factor of {i95[n][1] / i95[n][0]:.3g})"
                if prec[n]["measure"] == "decades" else
                f"{n} (95 % interval [{i95[n][0]:.3g}, {i95[n][1]:.3g}], {prec[n]['value']:.3g} times its value)"
                for n in vague]
        notes.append(f"determined only loosely: {', '.join(said)}; the data bound "
                     f"{'it' if len(vague) == 1 else 'them'} on both sides, but only as an order of magnitude, not as a value.")
    bounded = [n for n, v in verdicts.items() if v == "at_bound"]
    if bounded:
        notes.append(f"parameter(s) at a bound: {', '.join(bounded)}; their value is set by the bound, not by the data.")
    loose = [n for n, v in verdicts.items() if v == "not_determined"]
    if loose:
        notes.append(f"not determined by these data: {', '.join(loose)} (the profile chi-square does not rise to the 95 % "
                     f"level, {levels['95']:.3g}, on either side within the profiled range).")
    half = [f"{n} ({v.replace('_', ' ')})" for n, v in verdicts.items() if v in ("lower_bound_only", "upper_bound_only")]
    if half:
        notes.append(f"bounded on one side only: {', '.join(half)}.")
    for n, pr in profiles.items():
        parts = pr.regions.get("95", [])
        if len(parts) > 1 and problem.vary[names.index(n)]:
            said = " and ".join(f"[{_end(a)}, {_end(b)}]" for a, b in parts)
            notes.append(f"the 95 % region of {n} is not connected: {said} (the profile chi-square rises above the "
                         f"level between them); its interval is their hull [{_end(parts[0][0])}, {_end(parts[-1][1])}].")
    others = minima[1:]
    if others:
        m = others[0]
        diff = [names[j] for j in idx if abs(m.theta[j] - theta[j]) > 0.05 * max(abs(theta[j]), 1e-12)]
        notes.append(f"{len(others)} other {'minimum' if len(others) == 1 else 'minima'} within chi-square {margin:.3g} of the best "
                     f"(the nearest at +{m.chisqr - chi2:.3g}, differing in {', '.join(diff[:6]) or 'small amounts'}).")
    minima_out = [{"chisqr": float(m.chisqr), "delta_chisqr": float(m.chisqr - chi2), "start": m.start,
                   "n_starts": m.n_starts, "params": {n: float(v) for n, v in zip(names, m.theta)}} for m in minima]
    derived = {}
    if scale_groups:
        for label, group in scale_groups.items():
            prof = scale_profile(problem, theta, chi2, scale, group, [m.theta for m in minima[1:1 + MAX_BRANCHES]])
            if prof:
                derived[label] = prof
    ident = Identifiability(verdicts, i68, i95, method, profiles, minima_out, float(margin), float(scale),
                            scale_note.format(scale=scale),
                            sloppy_modes(problem, theta), cond, notes, {n: bool(v) for n, v in zip(names, log_coord)},
                            cov, [names[j] for j in idx], derived, levels, prec, calibration)
    return theta, chi2, ident


def _end(v) -> str:
    """An interval end as text ('-' where open)."""
    return "-" if v is None else f"{v:.4g}"


def coverage_sentence(ident: "Identifiability | None" = None) -> str:
    """How far the stated intervals of ``ident`` can be trusted: their measured coverage (:data:`MEASURED_COVERAGE`,
    the calibrated entry where a calibration raised a level), one sentence."""
    calibrated = ident is not None and ident.calibration is not None and bool(ident.calibration.raised)
    m = MEASURED_COVERAGE["calibrated" if calibrated else "standard"]
    how = (f"with calibrated levels (K = {m['K']}), over {m['sets']} synthetic sets" if calibrated
           else f"over {m['sets']} synthetic sets")
    return (f"How far to trust the intervals: {how} with known truths (docs/benchmarks/calibration.md, "
            f"{m['measured']}) the stated 95 % intervals of the onset, the perturbation, phi0 and F0, where determined, "
            f"covered the truth {100 * m['95']:.0f} % of the time and the 68 % intervals {100 * m['68']:.0f} % "
            "(those of the crossover's A and delta less often); read them as that much.")


def calibration_sentences(cal: Calibration) -> list[str]:
    """Plain sentences on a calibration: the levels used, and when they are not stable."""
    out = []
    if cal.levels:
        raised = cal.raised
        kept = [n for n in cal.levels if n not in raised]
        if raised:
            said = ", ".join(f"{n} {cal.levels[n]['95']:.3g}" for n in raised)
            out.append(f"intervals of {', '.join(raised)} from levels calibrated by {cal.used} parametric-bootstrap "
                       f"replicates: 95 % rise {said} (in place of {cal.default_levels['95']:.3g}).")
        if kept:
            out.append(f"calibration: the bootstrap quantiles of {', '.join(kept)} lie below the standard levels, "
                       "which are kept (a calibrated level never narrows an interval).")
    else:
        out.append("calibration: no determined profiled parameter to calibrate (or no replicate converged); "
                   "the standard levels are used.")
    if cal.used < CALIBRATION_MIN_REPLICATES:
        out.append(f"only {cal.used} calibration replicates: the 95 % level rests on the {cal.used * 0.05:.3g} largest "
                   f"statistics and is not stable; use at least {CALIBRATION_MIN_REPLICATES}.")
    if cal.used < cal.replicates:
        out.append(f"{cal.replicates - cal.used} of {cal.replicates} calibration replicates did not refit to a finite "
                   "chi-square and were left out.")
    return out


def profile_draws(ident: Identifiability, params: dict, bounds: dict, n: int, seed: int = 0) -> pd.DataFrame:
    """Parameter sets drawn from what the profiles and the covariance say (no refits).

    Each draw picks one of the minima within the margin (weight exp(-delta chi2/(2 scale))), then
    draws the varied parameters from the covariance there, in ln(value) for positive parameters;
    a parameter whose verdict is not ``determined`` is instead drawn uniformly (in its coordinate)
    over the range where its profile stays within the 95 % level (its profile range where open).
    Draws outside the bounds are redrawn. Fixed parameters keep their values.
    """
    rng = np.random.default_rng(seed)
    names = list(params)
    varied = ident.varied
    cov = np.nan_to_num(ident.covariance_z, nan=0.0) if ident.covariance_z is not None else np.zeros((len(varied),) * 2)
    minima = ident.minima or [{"delta_chisqr": 0.0, "params": params}]
    weights = np.exp(-0.5 * np.array([m["delta_chisqr"] for m in minima]) / max(ident.scale, 1e-12))
    weights /= weights.sum()
    logc = np.array([ident.log_coordinates.get(v, False) for v in varied])
    ranges = {}
    for v in varied:
        if ident.verdicts.get(v) in ("determined", "fixed"):
            continue
        pr = ident.profiles.get(v)
        if pr is not None:
            inside = pr.values[pr.chisqr - pr.chisqr.min() <= ident.levels.get("95", DELTA_CHI2["95"] * ident.scale)]
            ranges[v] = (inside.min(), inside.max()) if inside.size else (pr.values.min(), pr.values.max())
    rows = []
    while len(rows) < n:
        m = minima[rng.choice(len(minima), p=weights)]
        centre = np.array([m["params"][v] for v in varied])
        z0 = np.where(logc, np.log(np.where(logc, np.maximum(centre, 1e-300), 1.0)), centre)
        z = rng.multivariate_normal(z0, cov, method="eigh")
        draw = dict(m["params"])
        draw.update({v: float(np.exp(zz) if lc else zz) for v, zz, lc in zip(varied, z, logc)})
        for v, (a, b) in ranges.items():
            if ident.log_coordinates.get(v) and a > 0:
                draw[v] = float(np.exp(rng.uniform(np.log(a), np.log(b))))
            else:
                draw[v] = float(rng.uniform(a, b))
        if all(bounds[k][0] <= draw[k] <= bounds[k][1] for k in varied):
            rows.append({k: draw.get(k, params[k]) for k in names})
    return pd.DataFrame(rows, columns=names)


# --------------------------------------------------------------------------------------------
# the scale of C (a direction, not a parameter)
# --------------------------------------------------------------------------------------------
class _ScaleCoordinates:
    """The evaluator in coordinates where a group of positive parameters is (ln scale, deviations).

    C_i = exp(m + u_i) with u_n = -(u_1 + ... + u_{n-1}): m = mean ln C_i is the group's scale
    (their geometric mean is exp(m)); the other parameters are unchanged. ``names`` ends with
    ``ln_scale`` and the n - 1 deviations.
    """

    def __init__(self, ev, group: np.ndarray):
        self.ev = ev
        self.group = np.asarray(group)
        self.others = np.array([j for j in range(len(ev.names)) if j not in set(self.group.tolist())], dtype=int)
        k = self.group.size
        self.names = [ev.names[j] for j in self.others] + ["ln_scale"] + [f"u_{i}" for i in range(k - 1)]

    def to_theta(self, z: np.ndarray) -> np.ndarray:
        n_o = self.others.size
        theta = np.empty(len(self.ev.names))
        theta[self.others] = z[:n_o]
        u = z[n_o + 1:]
        theta[self.group] = np.exp(z[n_o] + np.append(u, -np.sum(u)))
        return theta

    def from_theta(self, theta: np.ndarray) -> np.ndarray:
        lc = np.log(theta[self.group])
        m = lc.mean()
        return np.concatenate([theta[self.others], [m], (lc - m)[:-1]])

    def residual(self, z, d):
        return self.ev.residual(self.to_theta(z), d)

    def residual_jacobian(self, z, d):
        theta = self.to_theta(z)
        return self._chain(self.ev.residual_jacobian(theta, d), theta)

    def log_eta_grad(self, z, d):
        theta = self.to_theta(z)
        return self._chain(self.ev.log_eta_grad(theta, d), theta)

    def _chain(self, G, theta):
        """A derivative with respect to theta (rows x parameters) in these coordinates."""
        n_o = self.others.size
        Gc = G[:, self.group] * theta[self.group][None, :]          # d ln eta / d ln C_i
        out = np.empty((G.shape[0], len(self.names)))
        out[:, :n_o] = G[:, self.others]
        out[:, n_o] = Gc.sum(axis=1)
        out[:, n_o + 1:] = Gc[:, :-1] - Gc[:, -1:]
        return out


def scale_profile(problem: Problem, theta: np.ndarray, chi2: float, scale: float, group: list[int],
                  branches: list[np.ndarray] = ()) -> dict:
    """Profile of the common scale of a group of positive parameters (the per-phi C_i).

    The scale is their geometric mean; the profile minimises the chi-square over every other
    parameter and over the ratios of the C_i at each value of it, from the best fit and from each of
    ``branches`` (other minima), merged. Returns a JSON-ready dict:
    ``value``, ``interval_68``, ``interval_95`` (None on an open side) and ``verdict``.
    """
    group = np.asarray(group)
    if group.size < 2 or not np.all(problem.vary[group]) or not np.all(theta[group] > 0):
        return {}
    coords = _ScaleCoordinates(problem.ev, group)
    lo = np.concatenate([problem.lower[coords.others], np.full(group.size, -np.inf)])
    hi = np.concatenate([problem.upper[coords.others], np.full(group.size, np.inf)])
    vary = np.concatenate([problem.vary[coords.others], np.ones(group.size, bool)])
    sub = Problem(coords, problem.d, lo, hi, vary, problem.loss, problem.dof)
    z = coords.from_theta(theta)
    j = coords.others.size
    idx, cov, _ = covariance(sub, z, scale, np.zeros(z.size, bool))
    pos = int(np.flatnonzero(idx == j)[0])
    err = float(np.sqrt(abs(cov[pos, pos]))) if np.isfinite(cov[pos, pos]) else np.nan
    step = err if np.isfinite(err) and err > 0 else 0.1
    pr = profile_one(sub, z, chi2, j, min(step, LOG_SPAN / 4), scale, False)
    # profiles started from the other minima within the margin, merged as for the parameters
    side = [profile_one(sub, coords.from_theta(t), chi2, j, min(step, LOG_SPAN / 4), scale, False) for t in branches]
    if side:
        pr = merge_branches(pr, side, -np.inf, np.inf)
    ends = lambda iv: [None if v is None else float(np.exp(v)) for v in iv]  # noqa: E731
    return {"value": float(np.exp(z[j])), "interval_68": ends(pr.interval_68), "interval_95": ends(pr.interval_95),
            "verdict": pr.verdict, "definition": "geometric mean of the per-phi C_i (x_c = 1 gauge), profiled"}
