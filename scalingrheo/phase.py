"""Phase diagrams from a scaling collapse: jamming lines and the DST region in the sigma*-phi plane.

Everything follows PHYSICS.md section 4, in the x_c = 1 gauge (C absorbs the scale):

* the frictional jamming line phi_J(sigma, sigma_a) solves x(phi_J) = x_c, i.e.
  f g C(phi_J) = x_c (phi0 - phi_J). For linear C = c1 phi + c0 this is the closed form
  phi_J = (x_c phi0 - c0 f g)/(x_c + c1 f g) (the paper's Eq. 0); otherwise a vectorized bisection;
* phi_mu = phi_J(sigma -> inf, sigma_a = 0) (f = g = 1);
* DST where d ln eta_r / d ln sigma > 1 at fixed phi and sigma_a. With eta_r = F(x)/(phi0 - phi)^2,
  d ln eta_r/d ln sigma = (d ln F/d ln x)(d ln f/d ln sigma) and d ln f/d ln sigma = beta
  (sigma0/sigma)^beta = -beta ln f (also with the onset shift sigma0 -> sigma0 + k sigma_a);
  d ln F/d ln x is analytic for every crossover form;
* with the asymptote F = A (x_c - x)^-delta the condition is delta x/(x_c - x) beta (sigma0/sigma)^beta
  > 1. The paper's Eq. 2 carries a minus sign in front (it writes -delta ... df/dsigma > 1, which
  can never hold since df/dsigma > 0); that sign is a typo, and it is dropped here.

Regions on a (sigma*, phi) grid, as integer codes (:data:`REGION_CODES`):
isotropic jamming (phi >= phi0), shear jamming (phi_J(sigma, sigma_a) <= phi < phi0, computed as
x >= x_c, which is the same wherever x grows with phi), DST (the inequality holds, below phi_J)
and continuous thickening elsewhere.

For ``per_phi`` anisotropy C is known only at the fitted volume fractions, while phi_J usually lies
above them: :class:`InterpolatedAnisotropy` interpolates C smoothly (monotone cubic, PCHIP) between
the fitted phis and continues it linearly outside with the least-squares slope of all fitted values.
The diagram records this in its ``anisotropy_note``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np
import pandas as pd
import xarray as xr
from scipy import special
from scipy.interpolate import PchipInterpolator

from scalingrheo.models import ScalingModel, model_from_result, paper_parameters

__all__ = [
    "REGION_CODES",
    "InterpolatedAnisotropy",
    "PhaseDiagram",
    "anisotropy_function",
    "bisect",
    "dln_eta_dln_sigma",
    "dln_F_dln_x",
    "dst_boundary",
    "paper_model",
    "phase_diagram",
    "phi_at_x",
    "phi_J",
    "phi_mu",
]

CONTINUOUS, DST, SHEAR_JAMMING, ISOTROPIC_JAMMING = 0, 1, 2, 3
REGION_CODES: dict[int, str] = {
    CONTINUOUS: "continuous shear thickening",
    DST: "discontinuous shear thickening",
    SHEAR_JAMMING: "shear jamming",
    ISOTROPIC_JAMMING: "isotropic jamming",
}


# --------------------------------------------------------------------------------------------
# C(phi) as a function of a continuous phi
# --------------------------------------------------------------------------------------------
class InterpolatedAnisotropy:
    """C(phi) from values at a few volume fractions, defined for every phi.

    PCHIP (monotone piecewise cubic, continuous first derivative, no overshoot) between the
    given phis; outside them a straight line from the end value with the least-squares slope of
    all values, so that the extrapolation to phi_J does not follow the slope of the last interval
    alone. With a single value C is constant.

    Parameters
    ----------
    phis, C : array_like
        Volume fractions (distinct) and the anisotropy factor at each (x_c = 1 gauge).
    """

    def __init__(self, phis, C):
        order = np.argsort(np.asarray(phis, dtype=float))
        self.phis = np.asarray(phis, dtype=float)[order]
        self.values = np.asarray(C, dtype=float)[order]
        if self.phis.size >= 2:
            self._pchip = PchipInterpolator(self.phis, self.values, extrapolate=False)
            self.slope = float(np.polyfit(self.phis, self.values, 1)[0])
        else:
            self._pchip = None
            self.slope = 0.0

    def __call__(self, phi) -> np.ndarray:
        phi = np.asarray(phi, dtype=float)
        below = self.values[0] + self.slope * (phi - self.phis[0])
        above = self.values[-1] + self.slope * (phi - self.phis[-1])
        out = np.where(phi < self.phis[0], below, above)
        if self._pchip is not None:
            inside = (phi >= self.phis[0]) & (phi <= self.phis[-1])
            out = np.where(inside, self._pchip(np.clip(phi, self.phis[0], self.phis[-1])), out)
        return out

    @property
    def note(self) -> str:
        return (f"C(phi) interpolated (PCHIP) between the fitted phis {self.phis.min():.4g}-{self.phis.max():.4g} "
                f"and extrapolated linearly (least-squares slope {self.slope:.4g}) outside them")


def anisotropy_function(model: ScalingModel, params: Mapping[str, float]) -> tuple[Callable, str]:
    """C(phi) for any phi, and a note saying how it was obtained.

    Parameters
    ----------
    model : ScalingModel
    params : mapping
        Parameters in the x_c = 1 gauge.

    Returns
    -------
    (callable, str)
        ``C(phi) -> ndarray`` (x_c = 1 gauge) and a one-line description.
    """
    if model.anisotropy == "per_phi":
        interp = InterpolatedAnisotropy(model.phis, [params[n] for n in model.anisotropy_names])
        return interp, interp.note
    return (lambda phi: model.C(params, phi)), model.pieces["anisotropy"].formula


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
        "auto" uses the closed form for linear C and bisection otherwise.
    phi_min : float
        Lower end of the bisection bracket.
    C : callable, optional
        C(phi); default :func:`anisotropy_function`.

    Returns
    -------
    numpy.ndarray
        phi; phi0 where f g = 0 (no frictional contacts: only isotropic jamming); NaN where the
        bracket [phi_min, phi0] holds no root (x >= x_target already at phi_min, or C(phi0) <= 0).
    """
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
        return np.where(q == 0, phi0, np.where(has_root, np.minimum(root, phi0), np.nan))
    if method != "bisection":
        raise ValueError(f"method must be 'auto', 'closed_form' or 'bisection', got {method!r}")
    C = anisotropy_function(model, params)[0] if C is None else C

    def residual(phi):
        return q * C(phi) - x_target * (phi0 - phi)

    # bisect to adjacent floats: near phi0 (small f g) phi0 - phi_J is tiny and needs every digit
    root = bisect(residual, np.full(q.shape, float(phi_min)), np.full(q.shape, float(phi0)), tol=0.0, max_iter=64)
    return np.where(q == 0, phi0, root)


def phi_J(model: ScalingModel, params: Mapping[str, float], sigma, sigma_a=None, **kwargs) -> np.ndarray:
    """Frictional (shear) jamming volume fraction phi_J(sigma*, sigma_a*): x(phi_J) = x_c.

    See :func:`phi_at_x` for the parameters; for linear C this is
    (x_c phi0 - c0 f g)/(x_c + c1 f g) with x_c = 1.
    """
    return phi_at_x(model, params, 1.0, sigma, sigma_a, **kwargs)


def phi_mu(model: ScalingModel, params: Mapping[str, float], **kwargs) -> float:
    """phi_J at sigma* -> inf without perturbation (f = g = 1): the frictional jamming point."""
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
    """
    k = np.asarray(k, dtype=float)
    if asymptote or model.crossover != "ramaswamy":
        delta = 2.0 if model.crossover == "wyart_cates" else params["delta"]
        with np.errstate(over="ignore"):
            return 1.0 / (1.0 + delta * k)  # delta x/(1 - x) = 1/k
    # d ln F/d ln x of the full form can dip below 0 (F non-monotone for small A/F0), so find the
    # band's edge on a fine grid first, then refine by bisection inside the grid cell.
    D = dln_F_dln_x(model, params, _X_GRID)
    flat = k.ravel()
    with np.errstate(invalid="ignore"):
        below = D[None, :] * flat[:, None] <= 1.0
    # scanning from x -> 1 downwards: the first grid point where D k <= 1
    rev = below[:, ::-1]
    has = rev.any(axis=1)
    j = _X_GRID.size - 1 - np.argmax(rev, axis=1)  # index (ascending x) of that point
    j = np.minimum(j, _X_GRID.size - 2)
    lo, hi = _X_GRID[j], _X_GRID[j + 1]

    def residual(x):
        return dln_F_dln_x(model, params, x) * flat - 1.0

    edge = bisect(residual, lo, hi, tol=1e-15)
    edge = np.where(np.isnan(edge), hi, edge)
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
class PhaseDiagram:
    """Regions and lines of the sigma*-phi phase diagram at one or more sigma_a*.

    Attributes (read-only)
    ----------------------
    regions : xarray.DataArray
        int8 codes, dims (perturbation, stress, phi); the legend is in ``attrs["legend"]``
        and in CF ``flag_values``/``flag_meanings``. The stress and perturbation dimensions are
        named as in the fitted data: ``sigma_star`` (or ``sigma`` in Pa) and ``sigma_a_star`` (or
        ``perturbation``).
    lines : xarray.Dataset
        phi_J, phi_dst (full crossover) and phi_dst_asymptote, dims (perturbation, stress).
    stress_name, perturbation_name : str
        Those dimension names.
    phi0, phi_mu, x_c : float
        Isotropic and frictional jamming points, and the critical scaling variable of the
        reported gauge.
    assumed : str
        Which numbers were assumed rather than fitted (empty for a fit).
    anisotropy_note : str
        How C(phi) was evaluated between/outside fitted phis.
    """

    def __init__(self, regions: xr.DataArray, lines: xr.Dataset, *, phi0, phi_mu, x_c, assumed, anisotropy_note, crossover_note):
        self._regions = regions
        self._lines = lines
        self._phi0, self._phi_mu, self._x_c = float(phi0), float(phi_mu), float(x_c)
        self._assumed = assumed
        self._anisotropy_note = anisotropy_note
        self._crossover_note = crossover_note
        self._regions.values.setflags(write=False)
        for name in lines.data_vars:
            lines[name].values.setflags(write=False)

    regions = property(lambda self: self._regions)
    lines = property(lambda self: self._lines)
    phi0 = property(lambda self: self._phi0)
    phi_mu = property(lambda self: self._phi_mu)
    x_c = property(lambda self: self._x_c)
    assumed = property(lambda self: self._assumed)
    anisotropy_note = property(lambda self: self._anisotropy_note)
    crossover_note = property(lambda self: self._crossover_note)
    perturbation_name = property(lambda self: self._regions.dims[0])
    stress_name = property(lambda self: self._regions.dims[1])

    @property
    def sigma_a_star(self) -> np.ndarray:
        """The perturbation levels, one diagram each (sigma_a*, or the named perturbation)."""
        return self._regions[self.perturbation_name].values

    @property
    def stress(self) -> np.ndarray:
        """The stress axis (sigma*, or sigma in Pa)."""
        return self._regions[self.stress_name].values

    def fractions(self) -> pd.DataFrame:
        """Share of the grid in each region, per perturbation level (rows) and region (columns)."""
        codes = self._regions.values
        data = {name: (codes == code).mean(axis=(1, 2)) for code, name in REGION_CODES.items()}
        return pd.DataFrame(data, index=pd.Index(self.sigma_a_star, name=self.perturbation_name))

    def to_dataset(self) -> xr.Dataset:
        """Regions and lines in one dataset (for netCDF)."""
        ds = self._lines.copy()
        ds["regions"] = self._regions
        ds.attrs.update({"phi0": self._phi0, "phi_mu": self._phi_mu, "x_c": self._x_c, "assumed": self._assumed,
                         "anisotropy_note": self._anisotropy_note, "crossover_note": self._crossover_note,
                         "description": "sigma*-phi phase diagram from a scaling collapse (scalingrheo.phase)"})
        return ds

    def lines_frame(self) -> pd.DataFrame:
        """The lines as a long table: perturbation, stress, phi_J, phi_dst, phi_dst_asymptote."""
        return self._lines.to_dataframe().reset_index()

    def plot(self, ax=None, sigma_a_star: float | None = None, **kwargs):
        """Draw one diagram (see :func:`scalingrheo.plotting.plot_phase_diagram`); returns the Axes."""
        from scalingrheo.plotting import plot_phase_diagram

        return plot_phase_diagram(self, ax=ax, sigma_a_star=sigma_a_star, **kwargs)

    def __repr__(self) -> str:
        return (f"PhaseDiagram(phi0={self._phi0:.4g}, phi_mu={self._phi_mu:.4g}, x_c={self._x_c:.4g}, "
                f"{self.perturbation_name}={self.sigma_a_star.tolist()}, grid={self.stress.size}x{self._regions.sizes['phi']})")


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

    Returns
    -------
    PhaseDiagram
    """
    model, params, source_x_c, stress_name, pert_name, pert_attrs = _resolve(source)
    x_c = source_x_c if x_c is None else float(x_c)
    sigma_a = np.atleast_1d(np.asarray(sigma_a_star, dtype=float))
    _check_perturbation(model, sigma_a)
    C, anisotropy_note = anisotropy_function(model, params)
    phi0 = params["phi0"]
    phi_m = phi_mu(model, params, C=C)
    if sigma_star is None:
        lo, hi = sigma_star_range if sigma_star_range is not None else (params["sigma0"] * 1e-2, params["sigma0"] * 1e3)
        sigma_star = np.logspace(np.log10(lo), np.log10(hi), grid)
    if phi is None:
        start = phi_m - 0.08 if np.isfinite(phi_m) else phi0 - 0.15   # phi_mu is NaN if x never reaches x_c
        lo, hi = phi_range if phi_range is not None else (max(start, 0.01), min(phi0 + 0.02, 0.99))
        phi = np.linspace(lo, hi, grid)
    sigma_star = np.asarray(sigma_star, dtype=float)
    phi = np.asarray(phi, dtype=float)

    sa = sigma_a[:, None] if model.perturbation is not None else None
    log_q = _log_q(model, params, sigma_star[None, :], sa)                  # (n_a, n_sigma)
    log_q = np.broadcast_to(log_q, (sigma_a.size, sigma_star.size))
    k = np.broadcast_to(_stress_exponent(model, params, sigma_star[None, :], sa), log_q.shape)
    gap = phi0 - phi
    with np.errstate(divide="ignore", invalid="ignore"):
        shape_phi = np.where(gap > 0, C(phi) / gap, np.inf)                 # C/(phi0 - phi), (n_phi,)
        x = np.exp(log_q)[..., None] * shape_phi[None, None, :]
    iso = np.broadcast_to(gap <= 0, x.shape)
    jammed = ~iso & (x >= 1.0)
    D = dln_F_dln_x(model, params, x)
    with np.errstate(invalid="ignore"):
        slope = np.where((D == 0) | (k[..., None] == 0), 0.0, D * k[..., None])
    dst = ~iso & ~jammed & (slope > 1.0)
    codes = np.full(x.shape, CONTINUOUS, dtype=np.int8)
    codes[dst] = DST
    codes[jammed] = SHEAR_JAMMING
    codes[iso] = ISOTROPIC_JAMMING

    legend = "; ".join(f"{c}: {n}" for c, n in REGION_CODES.items())
    axis_attrs = {pert_name: pert_attrs, stress_name: _AXIS_ATTRS[stress_name], "phi": {"long_name": "volume fraction", "units": "1"}}
    coords = {pert_name: (pert_name, sigma_a, axis_attrs[pert_name]), stress_name: (stress_name, sigma_star, axis_attrs[stress_name]),
              "phi": ("phi", phi, axis_attrs["phi"])}
    regions = xr.DataArray(codes, dims=(pert_name, stress_name, "phi"), coords=coords, name="regions",
                           attrs={"long_name": "phase-diagram region", "legend": legend,
                                  "flag_values": np.array(list(REGION_CODES), dtype=np.int8),
                                  "flag_meanings": " ".join(n.replace(" ", "_") for n in REGION_CODES.values())})

    sig2 = np.broadcast_to(sigma_star[None, :], log_q.shape)
    sa2 = None if model.perturbation is None else np.broadcast_to(sigma_a[:, None], log_q.shape)
    line_J = phi_at_x(model, params, 1.0, sig2, sa2, C=C)
    line_dst = phi_at_x(model, params, _x_dst_edge(model, params, k, False), sig2, sa2, C=C)
    line_asym = phi_at_x(model, params, _x_dst_edge(model, params, k, True), sig2, sa2, C=C)
    line_coords = {pert_name: coords[pert_name], stress_name: coords[stress_name]}
    dims = (pert_name, stress_name)
    lines = xr.Dataset({
        "phi_J": xr.DataArray(line_J, dims=dims, coords=line_coords,
                              attrs={"long_name": "shear jamming volume fraction phi_J(sigma*, sigma_a*)", "units": "1"}),
        "phi_dst": xr.DataArray(line_dst, dims=dims, coords=line_coords,
                                attrs={"long_name": "lower boundary of DST (full crossover function)", "units": "1"}),
        "phi_dst_asymptote": xr.DataArray(line_asym, dims=dims, coords=line_coords,
                                          attrs={"long_name": "lower boundary of DST (asymptote delta x/(x_c-x) beta (sigma0/sigma)^beta = 1)", "units": "1"}),
    })
    crossover_note = {"ramaswamy": "DST from the full crossover F(x)", "asymptote": "DST from the asymptote F = A (x_c - x)^-delta",
                      "wyart_cates": "DST from Wyart-Cates F = F0 (1 - x/x_c)^-2"}[model.crossover]
    if model.crossover != "wyart_cates":
        crossover_note += f", delta = {params['delta']:.3g}"
    return PhaseDiagram(regions, lines, phi0=phi0, phi_mu=phi_m, x_c=x_c, assumed=assumed,
                        anisotropy_note=anisotropy_note, crossover_note=crossover_note)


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
