"""C(phi) for a continuous phi: the fitted anisotropy factor evaluated between and beyond the fitted phis.

For ``per_phi`` anisotropy C is known only at the fitted volume fractions, while the jamming lines
of a phase diagram usually lie above them: :class:`InterpolatedAnisotropy` interpolates C smoothly
(monotone cubic, PCHIP) between the fitted phis and continues it linearly outside with the
least-squares slope of all fitted values. Parametric forms are evaluated as they are. Both the
phase diagrams (:mod:`scalingrheo.phase`) and the C(phi) figure (:mod:`scalingrheo.plotting`)
use :func:`anisotropy_function`, so the figure shows the curve the diagrams use.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
from scipy.interpolate import PchipInterpolator

from scalingrheo.models import ScalingModel

__all__ = ["InterpolatedAnisotropy", "anisotropy_function"]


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
            # least-squares slope in closed form (np.polyfit's lstsq costs more than the
            # interpolant when an ensemble builds one C per parameter set)
            dphi = self.phis - self.phis.mean()
            self.slope = float(np.dot(dphi, self.values - self.values.mean()) / np.dot(dphi, dphi))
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


