"""The viscosity divergence at a jamming point: eta_r = A (phi_J - phi)^-n.

On each branch of the rheology (frictionless at low sigma*, frictional at sigma* = inf) the
relative viscosity of a dense non-Brownian suspension diverges at a jamming volume fraction,
eta_r = A (phi_J - phi)^-2 (docs/model.md section 3; Boyer, Guazzelli & Pouliquen 2011; Mari et al.
2014). Fitting it to eta_r(phi) at fixed sigma* gives phi_J^0 (frictionless) and phi_J^mu
(frictional), the two end points of the Wyart-Cates interpolation.

The fit is in ln eta_r (the errors of viscosities near jamming are relative), weighted by the
relative error of each point when it is given, with phi_J bounded above the densest point. The
exponent n is fixed at 2 unless asked for; with it free, phi_J and n are strongly correlated and
the errors say so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize

__all__ = ["DivergenceFit", "DivergenceFitError", "fit_jamming_divergence"]


class DivergenceFitError(ValueError):
    """The data cannot determine a divergence (too few points, bad values)."""


@dataclass(frozen=True)
class DivergenceFit:
    """Result of :func:`fit_jamming_divergence` (read-only).

    Attributes
    ----------
    phi_J, phi_J_err : float
        Jamming volume fraction and its standard error.
    A, A_err : float
        Prefactor (dimensionless, like eta_r) and its standard error.
    exponent, exponent_err : float
        Divergence exponent n; ``exponent_err`` is 0 when n was fixed.
    redchi : float
        Reduced chi-square of the fit in ln eta_r (NaN without degrees of freedom).
    n_points : int
        Points used.
    correlation : float
        Correlation of phi_J and A (and of phi_J and n when n is free, in ``correlation_n``).
    """

    phi_J: float
    phi_J_err: float
    A: float
    A_err: float
    exponent: float
    exponent_err: float
    redchi: float
    n_points: int
    correlation: float
    correlation_n: float = float("nan")

    def predict(self, phi) -> np.ndarray:
        """eta_r of the fitted law at ``phi`` (NaN at and above phi_J)."""
        phi = np.asarray(phi, dtype=float)
        with np.errstate(invalid="ignore", divide="ignore"):
            out = self.A * (self.phi_J - phi) ** (-self.exponent)
        return np.where(phi < self.phi_J, out, np.nan)

    def describe(self) -> str:
        """One line: phi_J, A and n with errors."""
        n = f"{self.exponent:.3g}" + (f" ± {self.exponent_err:.2g}" if self.exponent_err > 0 else " (fixed)")
        return (f"phi_J = {self.phi_J:.4f} ± {self.phi_J_err:.4f}, A = {self.A:.3g} ± {self.A_err:.2g}, "
                f"n = {n}, {self.n_points} points, redchi = {self.redchi:.3g}")

    def plot(self, ax=None, phi=None, eta_r=None, eta_r_err=None, label=None, **kwargs):
        """Data (if given) and the fitted law (see :func:`scalingrheo.plotting.plot_divergence`); returns the Axes."""
        from scalingrheo.plotting import plot_divergence

        return plot_divergence(self, ax=ax, phi=phi, eta_r=eta_r, eta_r_err=eta_r_err, label=label, **kwargs)

    def _repr_png_(self) -> bytes:
        from scalingrheo.plotting import figure_png

        return figure_png(self.plot().figure)


def fit_jamming_divergence(phi, eta_r, eta_r_err=None, *, exponent: float = 2.0,
                           free_exponent: bool = False, rel_err_floor: float = 0.01) -> DivergenceFit:
    """Fit eta_r = A (phi_J - phi)^-n to viscosities at one sigma* (one branch).

    Parameters
    ----------
    phi : array_like
        Volume fractions (at least 2 distinct values, 3 with a free exponent).
    eta_r : array_like
        Relative viscosities (dimensionless, > 0, finite).
    eta_r_err : array_like, optional
        Standard errors of eta_r; the weights are 1/(eta_r_err/eta_r) in ln eta_r, floored at
        ``rel_err_floor``. Without them every point weighs the same and the errors come from the
        scatter (covariance scaled by the reduced chi-square).
    exponent : float
        The exponent n when it is fixed (default 2).
    free_exponent : bool
        Fit n as well.
    rel_err_floor : float
        Smallest relative error a point is given (keeps one very precise point from deciding).

    Returns
    -------
    DivergenceFit

    Raises
    ------
    DivergenceFitError
        Too few points or distinct phi, or a non-positive or non-finite viscosity (the message
        names the index).
    """
    phi = np.asarray(phi, dtype=float).ravel()
    eta = np.asarray(eta_r, dtype=float).ravel()
    if phi.shape != eta.shape:
        raise DivergenceFitError(f"phi has {phi.size} values but eta_r has {eta.size}")
    bad = [i for i in range(eta.size) if not (np.isfinite(eta[i]) and eta[i] > 0 and np.isfinite(phi[i]))]
    if bad:
        raise DivergenceFitError(
            f"eta_r must be finite and > 0 and phi finite; bad at index {bad} "
            f"(eta_r = {eta[bad].tolist()}, phi = {phi[bad].tolist()}): drop jammed or flagged points first")
    if eta_r_err is None:
        rel = np.ones_like(eta)
        weighted = False
    else:
        err = np.asarray(eta_r_err, dtype=float).ravel()
        if err.shape != eta.shape:
            raise DivergenceFitError(f"eta_r_err has {err.size} values but eta_r has {eta.size}")
        rel = np.where(np.isfinite(err) & (err > 0), err / eta, rel_err_floor)
        rel = np.maximum(rel, rel_err_floor)
        weighted = True
    n_free = 3 if free_exponent else 2
    if np.unique(phi).size < n_free or phi.size < n_free:
        raise DivergenceFitError(
            f"need at least {n_free} distinct phi to fit {'A, phi_J and n' if free_exponent else 'A and phi_J'}; "
            f"got {np.unique(phi).size}")

    y = np.log(eta)
    phi_max = phi.max()
    span = max(phi_max - phi.min(), 1e-3)

    def unpack(p):
        # phi_J = phi_max + exp(s): always above the densest point, smooth in s.
        phi_J = phi_max + np.exp(p[0])
        n = p[2] if free_exponent else exponent
        return phi_J, p[1], n

    def residuals(p):
        phi_J, ln_A, n = unpack(p)
        return (ln_A - n * np.log(phi_J - phi) - y) / rel

    # Start: scan phi_J on a log grid of distances above the densest point, ln A by least squares.
    best = None
    for d in np.geomspace(1e-4, 1.0, 60) * max(span, 0.05):
        ln_A = np.average(y + exponent * np.log(phi_max + d - phi), weights=rel ** -2)
        p = [np.log(d), ln_A] + ([exponent] if free_exponent else [])
        cost = np.sum(residuals(np.asarray(p)) ** 2)
        if best is None or cost < best[0]:
            best = (cost, p)
    sol = optimize.least_squares(residuals, np.asarray(best[1]), method="lm", x_scale="jac")
    phi_J, ln_A, n = unpack(sol.x)

    # Covariance in the natural parameters (phi_J, ln A[, n]) by the chain rule on the Jacobian.
    J = sol.jac.copy()
    J[:, 0] /= np.exp(sol.x[0])  # d/d phi_J = d/ds / (dphi_J/ds)
    dof = phi.size - n_free
    chi2 = float(np.sum(sol.fun ** 2))
    redchi = chi2 / dof if dof > 0 else float("nan")
    try:
        cov = np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        cov = np.full((n_free, n_free), np.nan)
    if not weighted or (np.isfinite(redchi) and redchi > 1.0):
        # No given errors: scale by the scatter. Given errors: never claim more than they allow,
        # but inflate when the scatter says the model or the errors are off.
        cov = cov * (redchi if np.isfinite(redchi) else np.nan)
    sd = np.sqrt(np.clip(np.diag(cov), 0, None))
    A = float(np.exp(ln_A))
    corr = cov[0, 1] / (sd[0] * sd[1]) if sd[0] > 0 and sd[1] > 0 else float("nan")
    corr_n = cov[0, 2] / (sd[0] * sd[2]) if free_exponent and sd[0] > 0 and sd[2] > 0 else float("nan")
    return DivergenceFit(
        phi_J=float(phi_J), phi_J_err=float(sd[0]), A=A, A_err=float(A * sd[1]),
        exponent=float(n), exponent_err=float(sd[2]) if free_exponent else 0.0,
        redchi=float(redchi), n_points=int(phi.size), correlation=float(corr), correlation_n=float(corr_n))
