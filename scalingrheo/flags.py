"""Which flow-curve points mean nothing, and the ``flag`` text that says why.

Real data hold points that are present but meaningless: a jammed simulation whose mean viscosity
is negative or 1e15, a blown-up run with NaN, a rheometer row with a zero stress. They stay in
a flow-curve set with ``valid = False`` and a ``flag`` (docs/model.md: fits leave jammed points out),
so that nothing is silently dropped. The importers (:mod:`scalingrheo.importers`) and
:func:`scalingrheo.importers.collect.collect_runs` judge points with the functions here, so a point gets
the same verdict and the same text whichever way it entered the project.

A flag text is ``"<variable> <reason> (<value>)"``; the part before `` (`` is the reason alone,
which :func:`scalingrheo.importers.points.warn_flagged` counts.
"""

from __future__ import annotations

import math

__all__ = ["HUGE_VISCOSITY", "point_flags", "stress_flag", "viscosity_flag"]

# Above this a viscosity (eta_r, or eta in Pa s) is a jammed run's number, not a flow-curve
# point. Suspensions that flow at all stay far below it near phi_J.
HUGE_VISCOSITY = 1e8


def viscosity_flag(value: float, name: str, huge: float = HUGE_VISCOSITY) -> str:
    """Why a viscosity value is meaningless ("" if it is fine).

    Parameters
    ----------
    value : float
        The viscosity, in schema units (``eta_r`` dimensionless, ``eta`` in Pa s).
    name : str
        Its variable name, for the text.
    huge : float
        Values above this are flagged (default 1e8, in the units of ``value``).

    Returns
    -------
    str
        ``"eta_r is NaN"``, ``"eta_r <= 0 (-3.2)"``, ``"eta_r > 1e+08 (1e+15)"`` or "".
    """
    if math.isnan(value):
        return f"{name} is NaN"
    if value <= 0:
        return f"{name} <= 0 ({value:g})"
    if value > huge:
        return f"{name} > {huge:g} ({value:g})"
    return ""


def stress_flag(value: float, name: str) -> str:
    """Why a stress (or rate) value is meaningless ("" if it is fine).

    ``sigma_star = +inf`` is allowed: it is a run without repulsion (``f_r = 0``).

    Parameters
    ----------
    value : float
        The stress (``sigma_star`` dimensionless, ``sigma`` in Pa) or rate (1/s).
    name : str
        Its variable name, for the text.

    Returns
    -------
    str
        ``"sigma_star is NaN"``, ``"sigma_star <= 0 (0)"``, ``"sigma is infinite"`` or "".
    """
    if math.isnan(value):
        return f"{name} is NaN"
    if value <= 0:
        return f"{name} <= 0 ({value:g})"
    if math.isinf(value) and name != "sigma_star":
        return f"{name} is infinite"
    return ""


def point_flags(eta_r: float, sigma_star: float, huge: float = HUGE_VISCOSITY) -> list[str]:
    """Why a steady-state point (``eta_r``, ``sigma_star``) of a run is meaningless.

    Parameters
    ----------
    eta_r : float
        Mean relative viscosity (dimensionless).
    sigma_star : float
        Mean dimensionless stress (+inf for a run without repulsion is fine).
    huge : float
        ``eta_r`` above this is flagged as jammed (default 1e8).

    Returns
    -------
    list of str
        One text per problem, viscosity first; empty if the point is valid. Join them with
        ``"; "`` for the ``flag`` variable.
    """
    return [text for text in (viscosity_flag(eta_r, "eta_r", huge), stress_flag(sigma_star, "sigma_star")) if text]
