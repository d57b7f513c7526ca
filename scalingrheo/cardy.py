"""The Cardy analysis of a scaling collapse: H = x^2 F against the distance to x_c.

With x = f C g/(phi0 - phi) and F = eta_r (phi0 - phi)^2 (docs/model.md section 4),

    H = x^2 F = eta_r (C f g)^2,        xi = |1/x - 1/x_c|,

and a collapse with the two critical points has H -> F0 xi^-2 far from x_c (isotropic jamming at
phi0, exponent 2) and H -> A xi^-delta near x_c (frictional jamming). On a log-log plot these are
two straight lines; the local slope d ln H / d ln xi goes from -2 to -delta. The near-x_c exponent
depends strongly on the assumed x_c (the paper reports 1.45-2.5 for small changes of x_c), so
:func:`cardy_analysis` also refits it for a range of x_c values.

Gauges. Collapse results store x in the x_c = 1 gauge. Reported in a gauge with critical value
``x_c`` (for instance the paper's), x -> x_c x, xi -> xi/x_c and H -> x_c^2 H: slopes do not change,
prefactors do. Everything this module returns is in the reported gauge, which is stated on every
result (``x_c``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import xarray as xr
from scipy import special, stats

from scalingrheo.models import ScalingModel, log_cardy_H, model_from_result

#: The near-x_c power law measures delta only if some point has xi x_c <= this (x >= x_c/2).
NEAR_XI_MAX = 1.0

__all__ = [
    "CardyAnalysis",
    "PowerLawFit",
    "cardy_analysis",
    "cardy_from_points",
    "cardy_H_slope",
    "fit_power_law",
    "local_slopes",
    "model_cardy_curve",
]


# --------------------------------------------------------------------------------------------
# the model's own Cardy curve
# --------------------------------------------------------------------------------------------
def cardy_H_slope(xi, F0: float, A: float, delta: float, w: float) -> np.ndarray:
    """Analytic local slope d ln H / d ln xi of the crossover form (x_c = 1 gauge).

    With u = ln xi - ln(A/F0)/(delta - 2), differentiating :func:`scalingrheo.models.log_cardy_H`
    gives ``-(delta+2)/2 + (delta-2)/2 tanh(w u)``, written here as
    ``-delta + (delta - 2) expit(2 w u)`` so that both limits (-delta for xi -> 0, -2 for
    xi -> inf) are reached without cancellation.

    Parameters
    ----------
    xi : array_like
        1/x - 1 > 0 (dimensionless).
    F0, A, delta, w : float
        Crossover parameters in the x_c = 1 gauge.

    Returns
    -------
    numpy.ndarray
        The slope, dimensionless.
    """
    xi = np.asarray(xi, dtype=float)
    d2 = delta - 2.0
    if abs(d2) < 1e-9:  # the same nudge as log_cardy_H, so the two stay consistent
        d2 = 1e-9
    with np.errstate(divide="ignore"):
        u = np.log(xi) - (np.log(A) - np.log(F0)) / d2
    return -delta + (delta - 2.0) * special.expit(2.0 * w * u)


def model_cardy_curve(model: ScalingModel, params: Mapping[str, float], xi, x_c: float = 1.0) -> np.ndarray:
    """H(xi) of a model, in the gauge where the critical scaling variable is ``x_c``.

    Parameters
    ----------
    model : ScalingModel
    params : mapping
        Parameters in the x_c = 1 gauge (as stored in a collapse result).
    xi : array_like
        |1/x - 1/x_c| in the reported gauge, > 0.
    x_c : float
        Reported gauge (1 for the internal one).

    Returns
    -------
    numpy.ndarray
        H = x^2 F in the reported gauge (H_reported = x_c^2 H_internal).
    """
    xi_internal = np.asarray(xi, dtype=float) * x_c
    if model.crossover == "ramaswamy":
        log_H = log_cardy_H(xi_internal, params["F0"], params["A"], params["delta"], params["w"])
    else:
        x = 1.0 / (1.0 + xi_internal)
        with np.errstate(divide="ignore"):
            log_H = 2.0 * np.log(x) + np.log(model.F(params, x))
    return np.exp(log_H + 2.0 * np.log(x_c))


# --------------------------------------------------------------------------------------------
# power laws and local slopes
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PowerLawFit:
    """A least-squares power law H = prefactor * xi^slope over a range of xi.

    Attributes
    ----------
    slope, slope_stderr : float
        The exponent and its standard error (OLS covariance in ln H vs ln xi).
    prefactor : float
        H at xi = 1 (reported gauge).
    log_prefactor_stderr : float
        Standard error of ln(prefactor).
    xi_range : tuple of float
        The fitted range (inclusive), reported gauge.
    n_points : int
        Points in the range.
    rms_residual : float
        Root-mean-square residual of ln H.
    automatic : bool
        The range was chosen automatically (an end decade of the data).
    """

    slope: float
    slope_stderr: float
    prefactor: float
    log_prefactor_stderr: float
    xi_range: tuple[float, float]
    n_points: int
    rms_residual: float
    automatic: bool

    def __call__(self, xi) -> np.ndarray:
        """The fitted power law at ``xi``."""
        return self.prefactor * np.power(np.asarray(xi, dtype=float), self.slope)


def fit_power_law(xi, H, xi_range: tuple[float, float] | None = None, *, automatic: bool = False) -> PowerLawFit:
    """Fit ln H = ln a + s ln xi by ordinary least squares, with standard errors.

    Parameters
    ----------
    xi, H : array_like
        Positive values (points with xi <= 0, H <= 0 or non-finite values are ignored).
    xi_range : (float, float), optional
        Inclusive range of xi to fit; all points if None.
    automatic : bool
        Only recorded on the result.

    Returns
    -------
    PowerLawFit
        NaN slope if fewer than 3 points are in range. With exactly 3 points or exact data the
        standard errors may be 0 (no scatter to estimate them from).
    """
    xi = np.asarray(xi, dtype=float)
    H = np.asarray(H, dtype=float)
    ok = np.isfinite(xi) & np.isfinite(H) & (xi > 0) & (H > 0)
    lo, hi = (xi[ok].min(initial=np.inf), xi[ok].max(initial=-np.inf)) if xi_range is None else xi_range
    ok &= (xi >= lo) & (xi <= hi)
    n = int(ok.sum())
    if n < 3:
        return PowerLawFit(np.nan, np.nan, np.nan, np.nan, (float(lo), float(hi)), n, np.nan, automatic)
    lx, lh = np.log(xi[ok]), np.log(H[ok])
    design = np.column_stack([np.ones(n), lx])
    coef, *_ = np.linalg.lstsq(design, lh, rcond=None)
    resid = lh - design @ coef
    dof = n - 2
    s2 = float(resid @ resid) / dof
    cov = s2 * np.linalg.inv(design.T @ design)
    return PowerLawFit(
        slope=float(coef[1]),
        slope_stderr=float(np.sqrt(cov[1, 1])),
        prefactor=float(np.exp(coef[0])),
        log_prefactor_stderr=float(np.sqrt(cov[0, 0])),
        xi_range=(float(lo), float(hi)),
        n_points=n,
        rms_residual=float(np.sqrt(np.mean(resid**2))),
        automatic=automatic,
    )


def local_slopes(xi, H, *, window_decades: float = 0.5, step_decades: float | None = None, min_points: int = 5) -> pd.DataFrame:
    """Robust local slopes d ln H / d ln xi in sliding windows of ln xi.

    Each window holds the points with |log10 xi - centre| <= window/2; its slope is the Theil-Sen
    estimate (median of pairwise slopes), which ignores a few stray points such as an imperfectly
    collapsed phi. Windows with fewer than ``min_points`` points are dropped.

    Parameters
    ----------
    xi, H : array_like
        Positive values (reported gauge).
    window_decades : float
        Width of a window in decades of xi.
    step_decades : float, optional
        Distance between window centres (default half a window).
    min_points : int
        Fewest points for a slope.

    Returns
    -------
    pandas.DataFrame
        Columns ``xi`` (geometric centre), ``slope``, ``slope_low``, ``slope_high`` (95 %
        Theil-Sen interval) and ``n_points``.
    """
    xi = np.asarray(xi, dtype=float)
    H = np.asarray(H, dtype=float)
    ok = np.isfinite(xi) & np.isfinite(H) & (xi > 0) & (H > 0)
    lx, lh = np.log10(xi[ok]), np.log10(H[ok])
    columns = ["xi", "slope", "slope_low", "slope_high", "n_points"]
    if lx.size < min_points:
        return pd.DataFrame(columns=columns)
    step = window_decades / 2 if step_decades is None else step_decades
    centres = np.arange(lx.min() + window_decades / 2, lx.max() - window_decades / 2 + step / 2, step)
    if centres.size == 0:
        centres = np.array([0.5 * (lx.min() + lx.max())])
    rows = []
    for c in centres:  # a few dozen windows; each Theil-Sen fit is already vectorized
        inside = np.abs(lx - c) <= window_decades / 2
        if inside.sum() < min_points or np.ptp(lx[inside]) == 0:
            continue
        slope, _, low, high = stats.theilslopes(lh[inside], lx[inside])
        rows.append((10.0**c, slope, low, high, int(inside.sum())))
    return pd.DataFrame(rows, columns=columns)


# --------------------------------------------------------------------------------------------
# the analysis
# --------------------------------------------------------------------------------------------
class CardyAnalysis:
    """Result of :func:`cardy_analysis`. All attributes are read-only and in the reported gauge.

    Attributes
    ----------
    x_c : float
        Critical scaling variable of the reported gauge.
    x, F, H, xi : numpy.ndarray
        Per point: scaling variable, F = eta_r (phi0 - phi)^2, H = x^2 F, xi = |1/x - 1/x_c|.
    above_x_c : numpy.ndarray of bool
        Points with x > x_c (beyond the divergence); plotted, never fitted.
    phi, sigma_a_star : numpy.ndarray
        Per point, for colouring (sigma_a_star may be None).
    far, near : PowerLawFit
        Power laws far from x_c (expected slope -2) and near it (slope -delta).
    delta : float
        -near.slope.
    delta_stderr : float
    slopes : pandas.DataFrame
        Robust local slopes (see :func:`local_slopes`).
    delta_vs_x_c : pandas.DataFrame
        The near-x_c exponent refitted for a range of assumed x_c (columns ``x_c``, ``delta``,
        ``delta_stderr``, ``n_points``, ``xi_low``, ``xi_high``).
    model, params : ScalingModel and dict, or None
        The collapse model, if known, for the model curve.
    """

    def __init__(self, *, x_c, x, F, phi, sigma_a_star, far, near, slopes, delta_vs_x_c, model, params, delta_verdict=None):
        self._x_c = float(x_c)
        self._delta_verdict = delta_verdict
        self._x = np.asarray(x, dtype=float)
        self._F = np.asarray(F, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            self._H = self._x**2 * self._F
            self._xi = np.abs(1.0 / self._x - 1.0 / self._x_c)
        self._phi = None if phi is None else np.asarray(phi, dtype=float)
        self._sigma_a = None if sigma_a_star is None else np.asarray(sigma_a_star, dtype=float)
        self._far, self._near = far, near
        self._slopes = slopes
        self._delta_vs_x_c = delta_vs_x_c
        self._model, self._params = model, (None if params is None else dict(params))
        for arr in (self._x, self._F, self._H, self._xi):
            arr.setflags(write=False)

    x_c = property(lambda self: self._x_c)
    x = property(lambda self: self._x)
    F = property(lambda self: self._F)
    H = property(lambda self: self._H)
    xi = property(lambda self: self._xi)
    phi = property(lambda self: self._phi)
    sigma_a_star = property(lambda self: self._sigma_a)
    far = property(lambda self: self._far)
    near = property(lambda self: self._near)
    slopes = property(lambda self: self._slopes.copy())
    delta_vs_x_c = property(lambda self: self._delta_vs_x_c.copy())
    model = property(lambda self: self._model)
    params = property(lambda self: None if self._params is None else dict(self._params))

    @property
    def above_x_c(self) -> np.ndarray:
        return self._x > self._x_c

    @property
    def delta_note(self) -> str | None:
        """Why delta is not determined (None when it is).

        Not determined when no fitted point comes within a factor of 2 of x_c: the "near" power law
        then measures the far branch (slope -2 exactly for F = F0, as for data that do not
        thicken); nor when the collapse fit's own verdict for delta (``collapse_delta_verdict`` of
        :meth:`summary`) is anything but determined or fixed.
        """
        if not self._near.xi_range[0] * self._x_c <= NEAR_XI_MAX:
            return (f"no point comes close to x_c (the nearest has xi x_c = {self._near.xi_range[0] * self._x_c:.3g} > "
                    f"{NEAR_XI_MAX:g}, x below x_c/2): the data do not reach the divergence")
        if self._delta_verdict not in (None, "determined", "fixed", "not assessed"):
            # the points' x come from the collapse fit: where its delta (and with it the crossover) is not fixed by
            # the data, the near-x_c slope measures the fit's choice, not the data's divergence
            return (f"the collapse fit does not determine delta (verdict: {self._delta_verdict.replace('_', ' ')}), so "
                    "the positions of the points near x_c are not determined either")
        return None

    @property
    def delta(self) -> float:
        """-near.slope, or NaN where :attr:`delta_note` says delta is not determined."""
        return float("nan") if self.delta_note else -self._near.slope

    @property
    def delta_stderr(self) -> float:
        return float("nan") if self.delta_note else self._near.slope_stderr

    def summary(self) -> dict:
        """Machine-readable summary: exponents, errors, ranges and delta(x_c)."""
        def fit_dict(fit: PowerLawFit) -> dict:
            return {"slope": fit.slope, "slope_stderr": fit.slope_stderr, "prefactor": fit.prefactor,
                    "log_prefactor_stderr": fit.log_prefactor_stderr, "xi_low": fit.xi_range[0],
                    "xi_high": fit.xi_range[1], "n_points": fit.n_points, "rms_residual": fit.rms_residual,
                    "automatic_range": fit.automatic}
        out = {"x_c": self._x_c, "delta": self.delta, "delta_stderr": self.delta_stderr,
               "delta_determined": self.delta_note is None, "delta_note": self.delta_note or "",
               "far_exponent": -self._far.slope, "far_exponent_stderr": self._far.slope_stderr,
               "far": fit_dict(self._far), "near": fit_dict(self._near),
               "n_points": int(np.isfinite(self._xi).sum()), "n_above_x_c": int(self.above_x_c.sum()),
               "delta_vs_x_c": self._delta_vs_x_c.to_dict(orient="list")}
        if self._params is not None and "delta" in self._params:
            out["collapse_delta"] = float(self._params["delta"])
            if self._delta_verdict is not None:
                out["collapse_delta_verdict"] = self._delta_verdict
        return out

    def model_curve(self, xi) -> np.ndarray:
        """The collapse model's H(xi) in this analysis' gauge (NaN without a model), for the figure."""
        if self._model is None or self._params is None:
            return np.full(np.shape(xi), np.nan)
        return model_cardy_curve(self._model, self._params, xi, self._x_c)

    def plot(self, ax=None, **kwargs):
        """Draw the Cardy plot (see :func:`scalingrheo.plotting.plot_cardy`); returns the Axes."""
        from scalingrheo.plotting import plot_cardy

        return plot_cardy(self, ax=ax, **kwargs)

    def _repr_png_(self) -> bytes:
        from scalingrheo.plotting import figure_png

        return figure_png(self.plot().figure)

    def __repr__(self) -> str:
        return (f"CardyAnalysis(x_c={self._x_c:g}, far slope={self._far.slope:.3f}±{self._far.slope_stderr:.3f}, "
                f"delta={self.delta:.3f}±{self.delta_stderr:.3f}, points={self._x.size})")


def _end_decade(xi: np.ndarray, end: str, min_points: int) -> tuple[float, float]:
    """The decade of xi at one end of the data, widened to hold at least ``min_points`` points."""
    xs = np.sort(xi)
    if end == "near":
        lo, hi = xs[0], 10.0 * xs[0]
        if np.sum(xs <= hi) < min_points:
            hi = xs[min(min_points, xs.size) - 1]
    else:
        lo, hi = xs[-1] / 10.0, xs[-1]
        if np.sum(xs >= lo) < min_points:
            lo = xs[max(xs.size - min_points, 0)]
    return float(lo), float(hi)


def cardy_from_points(
    x,
    F,
    *,
    x_c: float = 1.0,
    near: tuple[float, float] | None = None,
    far: tuple[float, float] | None = None,
    x_c_values: Sequence[float] | None = None,
    x_c_range: tuple[float, float] | None = None,
    n_x_c: int = 41,
    phi=None,
    sigma_a_star=None,
    model: ScalingModel | None = None,
    params: Mapping[str, float] | None = None,
    window_decades: float = 0.5,
    min_points: int = 3,
    span_decades: float | None = 8.0,
) -> CardyAnalysis:
    """Cardy analysis of points (x, F) given in the x_c = 1 gauge.

    Parameters
    ----------
    x, F : array_like
        Scaling variable (x_c = 1 gauge) and F = eta_r (phi0 - phi)^2 of each point.
    x_c : float
        Gauge to report in (the collapse result's ``x_c`` attribute, or 1).
    near, far : (float, float), optional
        Ranges of xi (reported gauge) for the two power laws. Default: the smallest decade of xi
        in the data (near) and the largest (far), each widened to at least ``min_points`` points.
    x_c_values : sequence of float, optional
        Assumed critical values (reported gauge) for ``delta_vs_x_c``.
    x_c_range : (float, float), optional
        Instead of ``x_c_values``: ``n_x_c`` evenly spaced values in this range (the fitted x_c is
        added). Default: x_c (1 +- 0.05).
    phi, sigma_a_star : array_like, optional
        Per point, for colouring the plot.
    model, params : optional
        The collapse model for the model curve on the plot.
    window_decades : float
        Window of the local slopes.
    min_points : int
        Fewest points in an automatic range.
    span_decades : float or None
        The automatic far range is the largest decade of xi among the points within this many
        decades of the point closest to x_c. Points beyond sit on the F0 plateau (f underflowing
        at small stress gives xi ~ 1e100), where the slope -2 holds trivially and says nothing
        about the data; None uses every point.

    Returns
    -------
    CardyAnalysis

    Notes
    -----
    For each assumed x_c' the points keep their x (x_rep = x_c x): only xi' = 1/x_rep - 1/x_c'
    changes. Points with x_rep >= x_c' are left out of that refit. The near range is the user's
    ``near`` if given, otherwise the smallest decade of xi' again.
    """
    x = np.asarray(x, dtype=float)
    F = np.asarray(F, dtype=float)
    x_rep = x * x_c
    usable = np.isfinite(x_rep) & np.isfinite(F) & (x_rep > 0) & (x_rep < x_c) & (F > 0)
    if usable.sum() < 2 * min_points:
        raise ValueError(f"the Cardy analysis needs at least {2 * min_points} points with 0 < x < x_c and finite F; "
                         f"got {int(usable.sum())} of {x.size}")
    with np.errstate(divide="ignore", invalid="ignore"):
        xi = 1.0 / x_rep - 1.0 / x_c
        H = x_rep**2 * F
    xi_u, H_u = xi[usable], H[usable]
    near_range = near if near is not None else _end_decade(xi_u, "near", min_points)
    if far is None:
        # (1 + 1e-9): a point placed exactly span_decades away stays in despite rounding
        span = xi_u if span_decades is None else xi_u[xi_u <= xi_u.min() * 10.0**span_decades * (1 + 1e-9)]
        far_range = _end_decade(span if span.size >= min_points else xi_u, "far", min_points)
    else:
        far_range = far
    near_fit = fit_power_law(xi_u, H_u, near_range, automatic=near is None)
    far_fit = fit_power_law(xi_u, H_u, far_range, automatic=far is None)
    slopes = local_slopes(xi_u, H_u, window_decades=window_decades)

    if x_c_values is None:
        lo, hi = x_c_range if x_c_range is not None else (0.95 * x_c, 1.05 * x_c)
        x_c_values = np.linspace(lo, hi, n_x_c)
        if lo <= x_c <= hi:
            x_c_values = np.union1d(x_c_values, [x_c])
    rows = []
    finite = np.isfinite(x_rep) & np.isfinite(F) & (x_rep > 0) & (F > 0)
    for trial in np.asarray(x_c_values, dtype=float):  # tens of values, each a small lstsq
        keep = finite & (x_rep < trial)
        if keep.sum() < min_points:
            rows.append((trial, np.nan, np.nan, int(keep.sum()), np.nan, np.nan))
            continue
        xi_t = 1.0 / x_rep[keep] - 1.0 / trial
        rng = near if near is not None else _end_decade(xi_t, "near", min_points)
        fit = fit_power_law(xi_t, H[keep], rng)
        rows.append((trial, -fit.slope, fit.slope_stderr, fit.n_points, rng[0], rng[1]))
    delta_vs_x_c = pd.DataFrame(rows, columns=["x_c", "delta", "delta_stderr", "n_points", "xi_low", "xi_high"])
    return CardyAnalysis(x_c=x_c, x=x_rep, F=F, phi=phi, sigma_a_star=sigma_a_star, far=far_fit, near=near_fit,
                         slopes=slopes, delta_vs_x_c=delta_vs_x_c, model=model, params=params)


def cardy_analysis(
    result: xr.Dataset,
    *,
    x_c: float | None = None,
    selected_only: bool = True,
    **kwargs,
) -> CardyAnalysis:
    """Cardy analysis of a collapse-result dataset.

    Parameters
    ----------
    result : xarray.Dataset
        A ``collapse_result`` dataset (per-point ``x`` in the x_c = 1 gauge and ``F``).
    x_c : float, optional
        Gauge to report in; default the dataset's ``x_c`` attribute.
    selected_only : bool
        Use only the points the collapse fitted (``selected``; default True).
    **kwargs
        Passed to :func:`cardy_from_points` (``near``, ``far``, ``x_c_range``, ...).

    Returns
    -------
    CardyAnalysis
    """
    if result.attrs.get("schema") != "collapse_result":
        raise ValueError(f"cardy_analysis needs a collapse_result dataset; this one has schema {result.attrs.get('schema')!r}")
    keep = np.asarray(result["selected"].values, dtype=bool) if selected_only else np.ones(result.sizes["point"], bool)
    model, params = model_from_result(result)
    x_c = float(result.attrs.get("x_c", 1.0)) if x_c is None else float(x_c)
    sigma_a = result["sigma_a_star"].values[keep] if "sigma_a_star" in result else None
    cardy = cardy_from_points(result["x"].values[keep], result["F"].values[keep], x_c=x_c,
                              phi=result["phi"].values[keep], sigma_a_star=sigma_a, model=model, params=params, **kwargs)
    if "verdict" in result and "delta" in list(result["parameter"].values):
        cardy._delta_verdict = str(result["verdict"].sel(parameter="delta").values)
    return cardy
