"""Figures of a scaling collapse: the collapse, the Cardy plot, C, f, g, flow curves, contact
numbers, phase diagrams, and the force-chain picture of one simulated configuration.

Every function takes ``ax=None`` (a new constrained-layout figure is made) and returns the Axes it
drew on; matplotlib is imported only when a figure is drawn. Volume fractions are coloured with
viridis and regions with the Okabe-Ito palette, both readable with the common colour-vision
deficiencies; markers (not colours alone) tell perturbation levels apart.
:func:`save_figure` writes a PNG atomically.

Axes are labelled from the data (:func:`data_schema.flow_curves.axis_label`): stresses and
viscosities in the data's units (sigma [Pa], eta [Pa s], or sigma* and eta_r when dimensionless,
with a declared geometry factor noted), the perturbation by its own name and units
(acoustic_voltage [V]). A collapse result keeps the units but not the perturbation's name nor the
geometry factor: the figures take the fitted flow-curve set as ``data=`` for those.

Plotting reads only the result objects it is given (their attributes and methods) and imports
none of the modules that make them; the results' ``plot(ax=None)`` and ``_repr_png_`` methods
import this module when called.
"""

from __future__ import annotations

import io
import os
import textwrap
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from data_schema import atomic_write_bytes, perturbation_label, perturbation_name
from data_schema.flow_curves import axis_label
from scalingrheo.anisotropy import anisotropy_function
from scalingrheo.models import ScalingModel, model_from_result

__all__ = [
    "MARKERS",
    "REGION_COLOURS",
    "figure_png",
    "plot_anisotropy",
    "plot_blocking",
    "plot_cardy",
    "plot_collapse",
    "plot_collapse_fit",
    "plot_contacts",
    "plot_delta_vs_x_c",
    "plot_divergence",
    "plot_flow_curves",
    "plot_force_chains",
    "plot_local_slopes",
    "plot_onset",
    "plot_perturbation",
    "plot_perturbation_scans",
    "plot_phase_diagram",
    "plot_phase_diagrams",
    "save_figure",
]

MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*", "h", "p")
# by region code: continuous (near white), DST (grey), shear jamming (Okabe-Ito bluish green),
# isotropic (vermillion), DST possible (light grey, between continuous and DST)
REGION_COLOURS = ("#f4f4f4", "#9a9a9a", "#009E73", "#D55E00", "#d2d2d2")
PHI_CMAP = "viridis"

_F_LABEL = r"$\mathcal{F} = \eta_r\,(\phi_0-\phi)^2$"


def _pyplot():
    # imported here so that scalingrheo works without drawing; matplotlib falls back to Agg
    # by itself where there is no display (CI, the CLI over ssh)
    import matplotlib.pyplot as plt

    return plt


def _axes(ax, figsize=(5.2, 4.0)):
    if ax is not None:
        return ax
    plt = _pyplot()
    fig = plt.figure(figsize=figsize, layout="constrained")
    return fig.add_subplot()


def save_figure(fig, path: str | os.PathLike, *, dpi: int = 150) -> Path:
    """Save a figure as PNG through a temporary file and a rename (never a half-written file).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : path-like
    dpi : int

    Returns
    -------
    pathlib.Path
    """
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return atomic_write_bytes(path, buffer.getvalue())


def figure_png(fig, *, dpi: int = 100) -> bytes:
    """A figure as PNG bytes, and the figure closed (for ``_repr_png_``: a notebook shows it once)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    _pyplot().close(fig)
    return buffer.getvalue()


# --------------------------------------------------------------------------------------------
# helpers on collapse-result datasets
# --------------------------------------------------------------------------------------------
def _model_pair(source) -> tuple[ScalingModel, dict[str, float]]:
    if isinstance(source, xr.Dataset):
        return model_from_result(source)
    model, params = source[:2]
    return model, dict(params)


def _stderr(source) -> dict[str, float]:
    if isinstance(source, xr.Dataset) and "stderr" in source:
        names = [str(n) for n in source["parameter"].values]
        return dict(zip(names, (float(v) for v in source["stderr"].values)))
    return {}


def _x_c(source, x_c) -> float:
    if x_c is not None:
        return float(x_c)
    if isinstance(source, xr.Dataset):
        return float(source.attrs.get("x_c", 1.0))
    return float(dict(source[1]).get("x_c", 1.0))


def _perturbation(ds: xr.Dataset) -> tuple[str | None, np.ndarray | None]:
    name = perturbation_name(ds)
    return (name, np.asarray(ds[name].values, dtype=float)) if name else (None, None)


# mathtext for the schema's symbols (axis_label writes them in plain Unicode, perturbation_label
# the active stress as sigma_a*)
_MATH = {"σ*": r"$\sigma^*$", "σ": r"$\sigma$", "η_r": r"$\eta_r$", "η": r"$\eta$", "sigma_a*": r"$\sigma_a^*$"}


@dataclass(frozen=True)
class _Names:
    """What the axes of one data set are called: the stress, viscosity and perturbation in the
    data's own names and units, from :func:`data_schema.flow_curves.axis_label`.

    ``stress``, ``viscosity`` and ``perturbation`` are axis labels (``"$\\sigma$ [Pa]"``,
    ``"acoustic_voltage [V]"``); ``stress_symbol`` and ``level_symbol`` are the bare symbols
    for formulas and legends, ``stress_units`` and ``level_units`` their units ("" when
    dimensionless).
    """

    stress: str
    stress_symbol: str
    stress_units: str
    viscosity: str
    perturbation: str | None
    level_symbol: str
    level_units: str
    #: "(geometry factor 18.22 applied)" for stresses in rheometer units, else "".
    factor_note: str = ""

    @property
    def stress_math(self) -> str:
        """The stress symbol inside mathtext."""
        return self.stress_symbol.strip("$")

    @property
    def level_math(self) -> str:
        """The perturbation's symbol inside mathtext (a name such as acoustic_voltage upright)."""
        if self.level_symbol.startswith("$"):
            return self.level_symbol.strip("$")
        return r"\mathrm{" + self.level_symbol.replace("_", r"\_") + "}"

    def level(self, value: float) -> str:
        """Legend text of one perturbation level, e.g. ``"acoustic_voltage = 2 V"``."""
        return f"{self.level_symbol} = {value:g} {self.level_units}".strip()


def _split_label(text: str) -> tuple[str, str]:
    symbol, _, units = text.partition(" [")
    return _MATH.get(symbol, symbol), units[:-1] if units else ""


def _names(source, data: xr.Dataset | None = None) -> _Names:
    """The axis names of ``source`` (a collapse result or flow-curve set, or a (model, params) pair).

    A collapse result keeps the units of its variables but not the perturbation's name nor a
    geometry factor: those are read from ``data``, the flow-curve set it was fitted to, when given.
    """
    sets = [ds for ds in (data, source) if isinstance(ds, xr.Dataset)]

    def variable(candidates, default):
        name = next((n for n in candidates if any(n in d for d in sets)), None)
        ds = next((d for d in sets if name in d.variables), None)
        symbol, units = _split_label(axis_label(ds, name) if ds is not None else default)
        factor = ds[name].attrs.get("geometry_factor", ds.attrs.get("geometry_factor")) if ds is not None else None
        note = f"(geometry factor {float(factor):.4g} applied)" if factor is not None and name in ("sigma", "eta") else ""
        return symbol, units, note

    def text(symbol, units, note=""):
        return " ".join(t for t in (symbol, f"[{units}]" if units else "", note) if t)

    s_symbol, s_units, s_note = variable(("sigma_star", "sigma"), "σ*")
    v_symbol, v_units, v_note = variable(("eta_r", "eta"), "η_r")
    named = next((d for d in sets if perturbation_name(d) is not None), None)
    if named is None:
        p_symbol, p_units, perturbation = "P", "", None
    else:   # the name from perturbation_label (as the report writes it), the units from axis_label
        _, p_units, _ = variable((perturbation_name(named),), "P")
        label = perturbation_label(named)
        p_symbol = _MATH.get(label, label)
        perturbation = text(p_symbol, p_units)
    return _Names(text(s_symbol, s_units, s_note), s_symbol, s_units, text(v_symbol, v_units, v_note), perturbation,
                  p_symbol, p_units, s_note)


def _uncertainty(source) -> dict[str, object]:
    """Per parameter, what a figure label quotes: the 95 % profile interval and verdict where the
    collapse_result has them (so that a label never shows a covariance error bar the profile
    contradicts), else the covariance standard error."""
    out: dict[str, object] = dict(_stderr(source))
    if isinstance(source, xr.Dataset) and "interval_95_lower" in source and "verdict" in source:
        names = [str(n) for n in source["parameter"].values]
        for n, lo, hi, verdict in zip(names, source["interval_95_lower"].values, source["interval_95_upper"].values,
                                      source["verdict"].values):
            if str(verdict):
                out[n] = (float(lo), float(hi), str(verdict))
    return out


def _value_text(name: str, value: float, err, symbol: str) -> str:
    if isinstance(err, tuple):                     # (lower, upper, verdict) of the 95 % profile interval
        lo, hi, verdict = err
        if verdict == "not_determined":
            return f"{symbol} = {value:.3g} (not determined)"
        ends = ["–" if not np.isfinite(v) else f"{v:.3g}" for v in (lo, hi)]
        return f"{symbol} = {value:.3g}, 95 % [{ends[0]}, {ends[1]}]"
    if err is not None and np.isfinite(err) and err > 0:
        return f"{symbol} = {value:.3g} ± {err:.2g}"
    return f"{symbol} = {value:.3g}"


def _phi_norm(phi):
    import matplotlib.colors as mcolors

    lo, hi = float(np.nanmin(phi)), float(np.nanmax(phi))
    if hi == lo:
        lo, hi = lo - 0.005, hi + 0.005
    return mcolors.Normalize(lo, hi)


def _marker_map(levels) -> dict[float, str]:
    return {level: MARKERS[i % len(MARKERS)] for i, level in enumerate(levels)}


def _level_handles(names: _Names, markers: dict[float, str]) -> list:
    """Legend entries for perturbation levels: grey markers, since colour is phi."""
    from matplotlib.lines import Line2D

    return [Line2D([], [], ls="", marker=m, color="0.55", markeredgecolor="k", markeredgewidth=0.4,
                   label=names.level(lv)) for lv, m in markers.items()]


def _x_label(model: ScalingModel, names: _Names) -> str:
    """x = f C g/(phi0 - phi) written for the model's perturbation form and the data's symbols."""
    s, p = names.stress_math, names.level_math
    piece = model.pieces["perturbation"]
    if piece.additive:
        f = rf"f({s};\,\sigma_0+\sigma_a({p}))"
        g = ""
    else:
        f = rf"f({s})"
        g = "" if model.perturbation is None else rf"\,g({p})"
    return rf"$x = {f}\,C(\phi){g}\,/\,(\phi_0-\phi)$"


# --------------------------------------------------------------------------------------------
# the collapse
# --------------------------------------------------------------------------------------------
def plot_collapse(result: xr.Dataset, ax=None, *, x_c: float | None = None, show_excluded: bool = True, model_curve: bool = True,
                  x_min_fraction: float = 1e-4, data: xr.Dataset | None = None):
    """F = eta_r (phi0 - phi)^2 against x on log-log axes.

    Points are coloured by phi (colour bar), their marker says the perturbation level; points the
    fit left out are grey crosses. The model's F(x) is drawn, and x_c is marked.

    Parameters
    ----------
    result : xarray.Dataset
        A collapse_result dataset.
    ax : matplotlib Axes, optional
    x_c : float, optional
        Gauge to draw in (default the dataset's ``x_c``).
    show_excluded, model_curve : bool
    x_min_fraction : float
        Left end of the x axis as a fraction of x_c (points further left sit on the F0 plateau
        and are counted on the figure instead).
    data : xarray.Dataset, optional
        The flow-curve set that was fitted: the perturbation is then named as in the data
        (``acoustic_voltage = 2 V``), not by its variable name.

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax = _axes(ax)
    plt = _pyplot()
    x_c = _x_c(result, x_c)
    model, params = model_from_result(result)
    x = np.asarray(result["x"].values, dtype=float) * x_c
    F = np.asarray(result["F"].values, dtype=float)
    phi = np.asarray(result["phi"].values, dtype=float)
    selected = np.asarray(result["selected"].values, dtype=bool)
    ok = np.isfinite(x) & np.isfinite(F) & (x > 0) & (F > 0)
    norm = _phi_norm(phi[ok & selected] if (ok & selected).any() else phi)
    cmap = plt.get_cmap(PHI_CMAP)
    pname, level = _perturbation(result)
    # one pseudo-level without a perturbation (not NaN: a NaN key is never found again in a dict)
    levels = np.unique(level[ok]) if level is not None else np.array([0.0])
    markers = _marker_map(levels)
    # points deep in the F0 plateau (f underflowing at small stress) would stretch the axis over
    # hundreds of decades; show x >= x_min and say how many are off scale
    x_lo = max(np.nanmin(x[ok]) / 2, x_min_fraction * x_c) if ok.any() else x_min_fraction * x_c
    shown = ok & (x >= x_lo)
    for lv in levels:
        at = shown & selected & ((level == lv) if level is not None else True)
        if not at.any():
            continue
        ax.scatter(x[at], F[at], c=phi[at], cmap=cmap, norm=norm, marker=markers[lv], s=22, edgecolors="k",
                   linewidths=0.3, zorder=3)
    if show_excluded and (shown & ~selected).any():
        ax.scatter(x[shown & ~selected], F[shown & ~selected], marker="x", s=16, color="0.6", linewidths=0.8,
                   label="left out of the fit", zorder=2)
    if model_curve:
        xi = np.logspace(np.log10(x_c / x_lo), -4, 400)          # reported-gauge distance to x_c
        x_curve = x_c / (1.0 + xi * x_c)
        F_curve = model.F(params, x_curve / x_c)
        ax.plot(x_curve, F_curve, color="k", lw=1.4, label=f"model ({model.crossover})", zorder=4)
    ax.axvline(x_c, color="k", ls="--", lw=1.0, label=f"$x_c$ = {x_c:.3g}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(x_lo, x_c * 1.5)
    if shown.any():
        ax.set_ylim(np.nanmin(F[shown]) / 1.5, np.nanmax(F[shown]) * 2.0)
    off = int((ok & ~shown).sum())
    if off:
        ax.text(0.98, 0.02, f"{off} point(s) with x < {x_lo:.2g} (F = F0 plateau) not shown", transform=ax.transAxes,
                ha="right", va="bottom", fontsize="x-small", color="0.3")
    names = _names(result, data)
    ax.set_xlabel(_x_label(model, names))
    ax.set_ylabel(_F_LABEL)
    ax.set_title(f"scaling collapse ($\\phi_0$ = {params['phi0']:.4g})")
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    ax.figure.colorbar(sm, ax=ax, label=r"$\phi$")
    handles, _ = ax.get_legend_handles_labels()
    if level is not None:
        handles = _level_handles(names, markers) + handles
    ax.legend(handles=handles, fontsize="small", loc="upper left")
    return ax


def plot_collapse_fit(fit, ax=None, **kwargs):
    """The collapse of a :class:`scalingrheo.collapse.CollapseFit` (its ``to_dataset()``, drawn by :func:`plot_collapse`)."""
    return plot_collapse(fit.to_dataset(), ax=ax, **kwargs)


# --------------------------------------------------------------------------------------------
# Cardy
# --------------------------------------------------------------------------------------------
def plot_cardy(cardy, ax=None, *, model_curve: bool = True, max_decades: float = 10.0):
    """H = x^2 F against xi = |1/x - 1/x_c| with the near and far power laws and their slopes.

    Parameters
    ----------
    cardy : scalingrheo.cardy.CardyAnalysis
    ax : matplotlib Axes, optional
    model_curve : bool
        Draw the collapse model's H(xi) if the analysis knows the model.
    max_decades : float
        Widest xi axis, in decades from the point closest to x_c.

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax = _axes(ax)
    xi, H = cardy.xi, cardy.H
    ok = np.isfinite(xi) & np.isfinite(H) & (xi > 0) & (H > 0)
    below = ok & ~cardy.above_x_c
    if cardy.phi is not None:
        norm = _phi_norm(cardy.phi[ok])
        sc = ax.scatter(xi[below], H[below], c=cardy.phi[below], cmap=PHI_CMAP, norm=norm, s=16, edgecolors="k",
                        linewidths=0.25, label=r"data ($x < x_c$)", zorder=3)
        ax.figure.colorbar(sc, ax=ax, label=r"$\phi$")
    else:
        ax.scatter(xi[below], H[below], s=16, color="#0072B2", label=r"data ($x < x_c$)", zorder=3)
    above = ok & cardy.above_x_c
    if above.any():
        ax.scatter(xi[above], H[above], s=16, facecolors="none", edgecolors="0.4", label=r"$x > x_c$ (not fitted)", zorder=2)
    styles = ((cardy.far, "#D55E00", "far"), (cardy.near, "#0072B2", "near"))
    for fit, colour, which in styles:
        if not np.isfinite(fit.slope):
            continue
        lo, hi = fit.xi_range
        grid = np.logspace(np.log10(lo) - 0.3, np.log10(hi) + 0.3, 50)
        label = f"{which}: slope {fit.slope:.3f} ± {fit.slope_stderr:.2g}"
        if which == "near":
            label += f"  ($\\delta$ = {-fit.slope:.3f})"
        ax.plot(grid, fit(grid), color=colour, lw=2.2, alpha=0.9, label=label, zorder=4)
        ax.axvspan(lo, hi, color=colour, alpha=0.08, zorder=0)
    if model_curve and cardy.model is not None and cardy.params is not None and ok.any():
        grid = np.logspace(np.log10(xi[ok].min()) - 0.3, np.log10(xi[ok].max()) + 0.3, 300)
        ax.plot(grid, cardy.model_curve(grid), color="k", lw=1, ls=":",
                label="collapse model", zorder=5)
    ax.set_xscale("log")
    ax.set_yscale("log")
    if ok.any():
        # at most ``max_decades`` of xi from the closest point: far-plateau points at xi ~ 1e100
        # (f underflowing) would hide both power laws
        lo = xi[ok].min() / 2
        hi = min(xi[ok].max() * 2, lo * 10.0**max_decades)
        visible = ok & (xi <= hi)
        ax.set_xlim(lo, hi)
        ax.set_ylim(H[visible].min() / 3, H[visible].max() * 3)
        off = int((ok & ~visible).sum())
        if off:
            ax.text(0.98, 0.98, f"{off} point(s) with xi > {hi:.2g} not shown", transform=ax.transAxes, ha="right",
                    va="top", fontsize="x-small", color="0.3")
    ax.set_xlabel(r"$\xi = |1/x - 1/x_c|$" + f"  ($x_c$ = {cardy.x_c:.3g})")
    ax.set_ylabel(r"$H = x^2\mathcal{F} = \eta_r\,(C f g)^2$")
    ax.set_title("Cardy plot")
    ax.legend(fontsize="small", loc="lower left")
    return ax


def plot_local_slopes(cardy, ax=None):
    """Local slopes d ln H/d ln xi (Theil-Sen, 95 % intervals) with the reference values -2 and -delta."""
    ax = _axes(ax)
    s = cardy.slopes
    if len(s):
        yerr = np.vstack([s["slope"] - s["slope_low"], s["slope_high"] - s["slope"]])
        ax.errorbar(s["xi"], s["slope"], yerr=np.clip(yerr, 0, None), fmt="o", ms=4, color="#0072B2", capsize=2,
                    label="local slope (Theil-Sen, 95 %)")
    ax.axhline(-2.0, color="#D55E00", ls="--", lw=1, label="-2 (isotropic jamming)")
    if np.isfinite(cardy.delta):
        ax.axhline(-cardy.delta, color="#0072B2", ls=":", lw=1, label=f"$-\\delta$ = {-cardy.delta:.3f} (near fit)")
    ax.set_xscale("log")
    if len(s) and np.log10(s["xi"].max() / s["xi"].min()) < 1.5:
        # within about a decade matplotlib labels every minor tick and the labels overlap: keep 2 and 5
        from matplotlib.ticker import FuncFormatter

        ax.xaxis.set_minor_formatter(FuncFormatter(
            lambda v, _: f"{v:g}" if v > 0 and round(v / 10 ** np.floor(np.log10(v))) in (2, 5) else ""))
    ax.set_xlabel(r"$\xi = |1/x - 1/x_c|$")
    ax.set_ylabel(r"$d\ln H / d\ln\xi$")
    ax.set_title("local slope")
    ax.legend(fontsize="small")
    return ax


def plot_delta_vs_x_c(cardy, ax=None):
    """The near-x_c exponent refitted for each assumed x_c (how sensitive delta is to x_c)."""
    ax = _axes(ax)
    d = cardy.delta_vs_x_c
    ax.errorbar(d["x_c"], d["delta"], yerr=d["delta_stderr"].fillna(0), fmt="o-", ms=3, lw=1, color="#0072B2",
                capsize=2, label=r"$\delta$ from the near-$x_c$ fit")
    ax.axvline(cardy.x_c, color="k", ls="--", lw=1, label=f"fitted $x_c$ = {cardy.x_c:.4g}")
    if cardy.params is not None and "delta" in cardy.params:
        ax.axhline(cardy.params["delta"], color="#D55E00", ls=":", lw=1, label=f"collapse $\\delta$ = {cardy.params['delta']:.3g}")
    ax.set_xlabel(r"assumed $x_c$")
    ax.set_ylabel(r"$\delta$")
    ax.set_title(r"sensitivity of $\delta$ to $x_c$")
    ax.legend(fontsize="small")
    return ax


# --------------------------------------------------------------------------------------------
# the pieces: C, f, g
# --------------------------------------------------------------------------------------------
def plot_anisotropy(source, ax=None, *, x_c: float | None = None, phi_range: tuple[float, float] | None = None):
    """C(phi) in the reported gauge: per-phi values with error bars, or the fitted parametric curve.

    For per-phi C the smooth interpolation the phase diagrams use is drawn as a dashed line.

    Parameters
    ----------
    source : xarray.Dataset or (ScalingModel, params)
    ax : matplotlib Axes, optional
    x_c : float, optional
        Gauge (default the dataset's x_c).
    phi_range : (float, float), optional
        Range of the parametric curve (default the data's phis, or 0.45-0.65).

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax = _axes(ax)
    model, params = _model_pair(source)
    err = _stderr(source)
    x_c = _x_c(source, x_c)
    if phi_range is None:
        if isinstance(source, xr.Dataset):
            phis = np.asarray(source["phi"].values, dtype=float)
            phi_range = (phis.min(), phis.max())
        elif model.phis:
            phi_range = (min(model.phis), max(model.phis))
        else:
            phi_range = (0.45, 0.65)
    if model.anisotropy == "per_phi":
        names = model.anisotropy_names
        phis = np.asarray(model.phis)
        C = np.array([params[n] for n in names]) * x_c
        yerr = np.array([err.get(n, np.nan) for n in names]) * x_c
        ax.errorbar(phis, C, yerr=np.where(np.isfinite(yerr), yerr, 0.0), fmt="o", ms=5, capsize=3, color="#0072B2",
                    label=r"fitted $C(\phi)$, one per $\phi$")
        interp = anisotropy_function(model, params)[0]
        span = np.ptp(phis) if phis.size > 1 else 0.02
        grid = np.linspace(phis.min() - 0.1 * span, phis.max() + 0.1 * span, 200)
        ax.plot(grid, interp(grid) * x_c, color="0.4", ls="--", lw=1, label="interpolation used for phase diagrams")
    else:
        grid = np.linspace(phi_range[0], phi_range[1], 200)
        names = model.anisotropy_names
        text = ", ".join(_value_text(n, params[n] * x_c, err.get(n, np.nan) * x_c, n) for n in names)
        ax.plot(grid, model.C(params, grid) * x_c, color="#0072B2", lw=1.8, label=f"{model.anisotropy}: {text}")
    ax.set_xlabel(r"$\phi$")
    ax.set_ylabel(r"$C(\phi)$" + f"  ($x_c$ = {x_c:.3g})")
    ax.set_title("anisotropy factor")
    ax.legend(fontsize="small")
    return ax


def _stress_span(source, default=(1e-3, 1e3)) -> tuple[float, float]:
    if isinstance(source, xr.Dataset):
        name = "sigma_star" if "sigma_star" in source else "sigma"
        s = np.asarray(source[name].values, dtype=float)
        s = s[np.isfinite(s) & (s > 0)]
        if s.size:
            return s.min() / 3, s.max() * 3
    return default


def _levels(source) -> np.ndarray | None:
    """The distinct finite perturbation levels of a dataset (None without a perturbation axis)."""
    level = _perturbation(source)[1] if isinstance(source, xr.Dataset) else None
    if level is None:
        return None
    level = np.unique(level[np.isfinite(level)])
    return level if level.size else None


def _form_text(model: ScalingModel, params: Mapping[str, float], err: Mapping[str, float], most: int = 3,
               width: int = 48, *, level: str) -> str:
    """The perturbation form's formula (from its piece, the perturbation named ``level`` as the data name it)
    and its fitted parameters, wrapped for a legend."""
    piece = model.pieces["perturbation"]
    names = piece.parameter_names
    formula = piece.formula_for(level)
    if model.perturbation == "additive_user":   # the user's function is known by its label
        formula += f" '{piece.transform.label}'"
    if model.perturbation == "onset_per_level":  # one value per level: drawn on the onset figure, counted here
        return textwrap.fill(f"{formula} ({len(names)} free onsets)", width)
    values = ", ".join(_value_text(n, params[n], err.get(n), n) for n in names[:most])
    more = f", ... ({len(names)} parameters)" if len(names) > most else ""
    return textwrap.fill(formula + (f": {values}{more}" if names else ""), width)


def plot_onset(source, ax=None, *, sigma_range: tuple[float, float] | None = None, data: xr.Dataset | None = None):
    """f(sigma) = exp[-(sigma0_total/sigma)^beta] with the fitted values (and errors) in the legend.

    The stresses of the data are marked along the curve. With an additive perturbation form
    (the onset moves to sigma0 + sigma_a(P)) the curve is drawn for up to eight perturbation
    levels of the data, and the form's formula is given.

    Parameters
    ----------
    source : xarray.Dataset or (ScalingModel, params)
        A collapse result, or a model and its parameters (x_c = 1 gauge).
    ax : matplotlib Axes, optional
    sigma_range : (float, float), optional
        Stress range (default the data's, or sigma0 / 100 to 1000 sigma0).
    data : xarray.Dataset, optional
        The flow-curve set that was fitted, for the perturbation's name and a geometry factor.

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax = _axes(ax)
    model, params = _model_pair(source)
    err = _uncertainty(source)
    names = _names(source, data)
    additive = model.pieces["perturbation"].additive
    lo, hi = sigma_range if sigma_range is not None else _stress_span(source, (params["sigma0"] * 1e-2, params["sigma0"] * 1e3))
    sigma = np.logspace(np.log10(lo), np.log10(hi), 300)
    label = (_value_text("sigma0", params["sigma0"], err.get("sigma0"), r"$\sigma_0$") + ", "
             + _value_text("beta", params["beta"], err.get("beta"), r"$\beta$"))
    levels = _levels(source)
    if additive and levels is not None:
        if levels.size > 8:   # eight curves spread over the levels, the lowest and the highest among them
            levels = levels[np.unique(np.linspace(0, levels.size - 1, 8).round().astype(int))]
        for i, lv in enumerate(levels):
            ax.plot(sigma, np.exp(model.log_f(params, sigma, lv)), lw=1.5, ls=("-", "--", ":", "-.")[i % 4],
                    label=names.level(lv))
        ax.plot([], [], " ", label=f"{label}\n{_form_text(model, params, err, level=names.level_symbol)}")
    else:
        ax.plot(sigma, np.exp(model.log_f(params, sigma)), color="#0072B2", lw=1.8, label=label)
    if isinstance(source, xr.Dataset):
        name = "sigma_star" if "sigma_star" in source else "sigma"
        s = np.unique(np.asarray(source[name].values, dtype=float))
        s = s[np.isfinite(s) & (s > 0)]
        ax.plot(s, np.exp(model.log_f(params, s)) if not additive else np.full(s.shape, 0.0),
                "|", color="k", ms=8, label="stresses in the data")
    ax.set_xscale("log")
    ax.set_ylim(-0.03, 1.05)
    ax.set_xlabel(names.stress)
    ax.set_ylabel(f"$f({names.stress_math})$")
    ax.set_title("fraction of frictional contacts")
    # f rises from 0 to 1: the lower right is empty, and the upper left where the onset moves right
    ax.legend(fontsize="small", loc="upper left" if additive and levels is not None else "lower right")
    return ax


def _onset_points(ax, source, names: _Names, **style) -> int:
    """The free onsets sigma0 + sigma_a_i of a per-level fit as points with error bars; returns how many.

    The error bar is the standard error of the sum (with the fitted correlation of sigma0 and
    sigma_a_i); an onset whose error is not finite is not determined by the data and is drawn as
    an open marker without a bar.
    """
    model, params = _model_pair(source)
    piece = model.pieces["perturbation"]
    err = _stderr(source)
    corr = source["correlation"] if isinstance(source, xr.Dataset) and "correlation" in source else None
    level = np.concatenate([[0.0], np.asarray(model.levels, dtype=float)])
    value = np.array([params["sigma0"]] + [params[n] + params["sigma0"] for n in piece.parameter_names])
    se0 = err.get("sigma0", np.nan)
    var = [se0**2]
    for n in piece.parameter_names:
        rho = float(corr.sel(parameter="sigma0", parameter_b=n)) if corr is not None else 0.0
        rho = rho if np.isfinite(rho) else 0.0
        var.append(se0**2 + err.get(n, np.nan) ** 2 + 2 * rho * se0 * err.get(n, np.nan))
    stderr = np.sqrt(np.asarray(var, dtype=float))
    known = np.isfinite(stderr)
    ax.errorbar(level[known], value[known], yerr=stderr[known], fmt="o", ms=5, capsize=3, color="#D55E00", zorder=4,
                label=r"free onset per level ($\sigma_0 + \sigma_{a,i}$ ± standard error)", **style)
    if (~known).any():
        ax.plot(level[~known], value[~known], "o", ms=5, mfc="none", color="#D55E00", zorder=4,
                label="free onset, error not determined by the data")
    return level.size


def plot_perturbation(source, ax=None, *, sigma_a_range: tuple[float, float] | None = None, data: xr.Dataset | None = None,
                      per_level=None):
    """What the perturbation does, for every perturbation form of the model.

    * the multiplicative form (``stretched_exp``): g(P) = exp[-(P/sigma_a0)^alpha], with the
      levels of the data marked on it;
    * the additive forms (``onset_shift``, ``additive_power``, ``additive_voltage``,
      ``additive_user``): the onset stress sigma0 + sigma_a(P) against P;
    * the free onset per level (``onset_per_level``): sigma0 + sigma_a_i at each level, points
      with error bars;
    * no perturbation axis: g = 1, and the figure says so.

    The form's formula is taken from its model piece. The perturbation axis is labelled with the
    data's own name and units, the onset with the stress's.

    Parameters
    ----------
    source : xarray.Dataset or (ScalingModel, params)
        A collapse result, or a model and its parameters (x_c = 1 gauge).
    ax : matplotlib Axes, optional
    sigma_a_range : (float, float), optional
        Range of the perturbation axis (default 0 to 1.3 times the largest level).
    data : xarray.Dataset, optional
        The flow-curve set that was fitted, for the perturbation's name and a geometry factor.
    per_level : xarray.Dataset or (ScalingModel, params), optional
        A fit of the same data with ``onset_per_level``: its free onsets are drawn as points over
        the fitted curve of ``source`` (both with an additive form).

    Returns
    -------
    matplotlib.axes.Axes

    Raises
    ------
    ValueError
        If ``per_level`` is not an ``onset_per_level`` fit, or ``source`` has no additive form to
        draw it against.
    """
    ax = _axes(ax)
    model, params = _model_pair(source)
    err = _uncertainty(source)
    names = _names(source, data)
    piece = model.pieces["perturbation"]
    if per_level is not None:
        if _model_pair(per_level)[0].perturbation != "onset_per_level":
            raise ValueError("per_level must be a fit with perturbation='onset_per_level'")
        if not piece.additive:
            raise ValueError(f"the free onsets per level can only be drawn over an additive onset form, not {piece.formula!r}")
    if sigma_a_range is None:
        tops = [np.max(lv) for lv in (_levels(source), model.levels or None,
                                      _model_pair(per_level)[0].levels if per_level is not None else None) if lv is not None]
        top = float(max(tops)) * 1.3 if tops and max(tops) > 0 else 3 * params.get("sigma_a0", 100.0)
        sigma_a_range = (0.0, top)
    level_axis = names.perturbation or names.level_symbol
    P = np.linspace(sigma_a_range[0], sigma_a_range[1], 300)
    if piece.additive:
        if model.perturbation == "onset_per_level":
            _onset_points(ax, source, names)
            ax.plot([], [], " ", label=piece.formula)
        else:
            ax.plot(P, params["sigma0"] + piece.shift(params, P), color="#0072B2", lw=1.8,
                    label=(_value_text("sigma0", params["sigma0"], err.get("sigma0"), r"$\sigma_0$") + "; "
                           + _form_text(model, params, err, level=names.level_symbol)))
        if per_level is not None:
            _onset_points(ax, per_level, names)
        units = f" [{names.stress_units}]" if names.stress_units else ""
        note = f"\n{names.factor_note}" if names.factor_note else ""
        ax.set_ylabel(rf"onset ${names.stress_math}_{{total}} = \sigma_0 + \sigma_a$" + units + note)
        ax.set_ylim(bottom=0.0)
        ax.set_title("onset stress moved by the perturbation")
        loc = "upper left"
    else:
        if model.perturbation == "stretched_exp":
            label = (_value_text("sigma_a0", params["sigma_a0"], err.get("sigma_a0"), r"$\sigma_{a0}$") + ",\n"
                     + _value_text("alpha", params["alpha"], err.get("alpha"), r"$\alpha$"))
            ax.plot(P, np.exp(model.log_g(params, P)), color="#0072B2", lw=1.8, label=f"{piece.formula_for(names.level_symbol)}:\n{label}")
            levels = _levels(source)
            if levels is not None:
                ax.plot(levels, np.exp(model.log_g(params, levels)), "o", color="k", ms=4, label="levels in the data")
        else:
            ax.plot(P, np.ones_like(P), color="#0072B2", lw=1.8, label=f"{piece.formula} (no perturbation axis)")
        ax.set_ylim(-0.03, 1.05)
        ax.set_ylabel(f"$g({names.level_math})$")
        ax.set_title("suppression of frictional contacts by the perturbation")
        loc = "lower left"
    ax.set_xlabel(level_axis)
    ax.legend(fontsize="small", loc=loc)
    return ax


# --------------------------------------------------------------------------------------------
# flow curves
# --------------------------------------------------------------------------------------------
def plot_flow_curves(data: xr.Dataset, ax=None, *, model: ScalingModel | None = None, params: Mapping[str, float] | None = None,
                     sigma_a_star: float | None = None, min_stresses: int = 3, flow: xr.Dataset | None = None):
    """eta_r against sigma* for each phi (log-log), with the model overlaid.

    Parameters
    ----------
    data : xarray.Dataset
        A collapse_result (its model is used unless ``model`` is given) or a flow_curves dataset.
    ax : matplotlib Axes, optional
    model, params : optional
        Model to overlay (x_c = 1 gauge).
    sigma_a_star : float, optional
        Show only this perturbation level (default: all, told apart by marker).
    min_stresses : int
        Draw the model only for (phi, perturbation) curves with at least this many stresses.
    flow : xarray.Dataset, optional
        For a collapse result: the flow-curve set that was fitted, for the perturbation's name
        and a geometry factor (a flow-curve set ``data`` names them itself).

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax = _axes(ax, figsize=(5.6, 4.2))
    plt = _pyplot()
    if model is None and data.attrs.get("schema") == "collapse_result":
        model, params = model_from_result(data)
    s_name = "sigma_star" if "sigma_star" in data else "sigma"
    v_name = "eta_r" if "eta_r" in data else "eta"
    sigma = np.asarray(data[s_name].values, dtype=float)
    eta = np.asarray(data[v_name].values, dtype=float)
    phi = np.asarray(data["phi"].values, dtype=float)
    valid = np.asarray(data["valid"].values if "valid" in data else np.ones(phi.size, bool), dtype=bool)
    pname, level = _perturbation(data)
    if level is None:
        level = np.zeros(phi.size)
    keep = valid & np.isfinite(sigma) & np.isfinite(eta) & (sigma > 0) & (eta > 0)
    if sigma_a_star is not None:
        keep &= np.isclose(level, sigma_a_star)
    norm = _phi_norm(phi[keep] if keep.any() else phi)
    cmap = plt.get_cmap(PHI_CMAP)
    levels = np.unique(level[keep])
    markers = _marker_map(levels)
    for lv in levels:
        at = keep & (level == lv)
        ax.scatter(sigma[at], eta[at], c=phi[at], cmap=cmap, norm=norm, marker=markers[lv], s=20, edgecolors="k",
                   linewidths=0.3, zorder=3)
    if model is not None and keep.any():
        grid = np.logspace(np.log10(sigma[keep].min() / 2), np.log10(sigma[keep].max() * 2), 200)
        for p_ in np.unique(phi[keep]):
            for lv in np.unique(level[keep & (phi == p_)]):
                if np.unique(sigma[keep & (phi == p_) & (level == lv)]).size < min_stresses:
                    continue  # a perturbation scan at one stress is not a flow curve
                sa = lv if model.perturbation is not None else None
                with np.errstate(all="ignore"):
                    curve = model.eta_r(params, np.full(grid.shape, p_), grid, sa)
                finite = np.isfinite(curve)
                ax.plot(grid[finite], curve[finite], color=cmap(norm(p_)), lw=1.0, zorder=2)
        ax.plot([], [], color="k", lw=1.0, label="model")
    ax.set_xscale("log")
    ax.set_yscale("log")
    names = _names(data, flow)
    ax.set_xlabel(names.stress)
    ax.set_ylabel(names.viscosity)
    ax.set_title("flow curves")
    ax.figure.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, label=r"$\phi$")
    handles, _ = ax.get_legend_handles_labels()
    if pname:
        handles = _level_handles(names, markers) + handles
    ax.legend(handles=handles, fontsize="small", loc="upper left")
    return ax


def _scans(data: xr.Dataset, phi, sigma, level, ok, min_levels: int) -> list[tuple[float, float, np.ndarray]]:
    """(phi, stress, mask) of every perturbation scan with at least ``min_levels`` levels.

    Scans come from the dataset's ``scan`` labels (collapse results) or
    :func:`scalingrheo.selection.scan_labels` (flow-curve sets): points at one phi and replica
    and one stress condition, which for rate-controlled runs is gamma_dot_star, so that the
    measured sigma* may differ along a scan. The stress reported for a scan is that of its point
    at the lowest perturbation level (the unperturbed reference, e.g. sigma* = 7.29), else the
    median.
    """
    from scalingrheo.selection import scan_labels

    labels = np.asarray(data["scan"].values) if "scan" in data else scan_labels(data)
    out = []
    for label in np.unique(labels[ok & (labels >= 0)]):
        at = ok & (labels == label)
        if np.unique(level[at]).size < min_levels:
            continue
        lowest = at & (level == level[at].min())
        stress = float(np.median(sigma[lowest]))
        out.append((float(phi[at][0]), float(f"{stress:.3g}"), at))
    return out


def plot_perturbation_scans(result: xr.Dataset, ax=None, *, min_levels: int = 3, data: xr.Dataset | None = None):
    """eta_r against the perturbation at fixed stress (the paper's Fig. 1b), with the model.

    Every scan (the result's ``scan`` labels: one phi, replica and stress, or gamma_dot_star for
    rate-controlled runs) with at least ``min_levels`` perturbation levels is drawn in its phi's
    colour. Points the fit left out (for instance the rising branch past the viscosity minimum)
    are crosses; without a fitted g there is no model curve and each scan's points are joined.

    Parameters
    ----------
    result : xarray.Dataset
        A collapse_result with ``sigma_a_star`` (or ``perturbation``).
    ax : matplotlib Axes, optional
    min_levels : int
    data : xarray.Dataset, optional
        The flow-curve set that was fitted, for the perturbation's name and a geometry factor.

    Returns
    -------
    matplotlib.axes.Axes

    Raises
    ------
    ValueError
        If the dataset has no perturbation variable or no scan.
    """
    pname, level = _perturbation(result)
    if pname is None:
        raise ValueError("this collapse result has no perturbation variable (sigma_a_star or perturbation) to plot against")
    ax = _axes(ax, figsize=(5.6, 4.2))
    plt = _pyplot()
    model, params = model_from_result(result)
    s_name = "sigma_star" if "sigma_star" in result else "sigma"
    v_name = "eta_r" if "eta_r" in result else "eta"
    sigma = np.asarray(result[s_name].values, dtype=float)
    eta = np.asarray(result[v_name].values, dtype=float)
    phi = np.asarray(result["phi"].values, dtype=float)
    selected = np.asarray(result["selected"].values, dtype=bool)
    ok = np.isfinite(eta) & (eta > 0) & np.isfinite(level)
    norm = _phi_norm(phi[ok] if ok.any() else phi)
    cmap = plt.get_cmap(PHI_CMAP)
    scans = _scans(result, phi, sigma, level, ok, min_levels)
    if not scans:
        raise ValueError(f"no (phi, stress) has {min_levels} or more perturbation levels: nothing to plot")
    stresses = sorted({s_ for _, s_, _ in scans})
    styles = {s_: ls for s_, ls in zip(stresses, ("-", "--", ":", "-."))}
    grid = np.linspace(0.0, np.nanmax(level[ok]) * 1.1, 200)
    for p_, s_, at in scans:
        colour = cmap(norm(p_))
        ax.scatter(level[at & selected], eta[at & selected], color=colour, s=22, edgecolors="k", linewidths=0.3, zorder=3)
        if (at & ~selected).any():
            ax.scatter(level[at & ~selected], eta[at & ~selected], marker="x", s=22, color=colour, zorder=3)
        if model.perturbation is None:  # no model curve: join the scan's points so that it reads as one
            order = np.argsort(level[at])
            ax.plot(level[at][order], eta[at][order], color=colour, lw=0.8, alpha=0.6, zorder=2)
        if model.perturbation is not None:
            with np.errstate(all="ignore"):
                curve = model.eta_r(params, np.full(grid.shape, p_), np.full(grid.shape, s_), grid)
            ax.plot(grid, curve, color=colour, lw=1.0, ls=styles.get(s_, "-"), zorder=2)
    from matplotlib.lines import Line2D

    names = _names(result, data)
    symbol = f"{names.stress_symbol}"
    unit = f" {names.stress_units}" if names.stress_units else ""
    if model.perturbation is not None:
        handles = [Line2D([], [], color="k", lw=1.0, ls=styles.get(s_, "-"), label=f"model, {symbol} = {s_:g}{unit}")
                   for s_ in stresses[:4]]
    else:  # the fit has no g: no model curve along the scans
        handles = [Line2D([], [], ls="", marker="o", color="0.4", label="fitted"),
                   Line2D([], [], color="0.4", lw=0.8, label="data along a scan (no g fitted: no model)")]
    if (ok & ~selected).any():
        handles.append(Line2D([], [], ls="", marker="x", color="0.4", label="left out of the fit"))
    ax.set_yscale("log")
    ax.set_xlabel(names.perturbation)
    ax.set_ylabel(names.viscosity)
    low, high = min(stresses), max(stresses)
    at_stress = f"{symbol} = {low:g}{unit}" if low == high else f"{symbol} = {low:g}–{high:g}{unit}"
    ax.set_title(f"perturbation scans at fixed stress ({at_stress} unperturbed)", fontsize="medium")
    ax.figure.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, label=r"$\phi$")
    ax.legend(handles=handles, fontsize="small")
    return ax


# --------------------------------------------------------------------------------------------
# phase diagrams
# --------------------------------------------------------------------------------------------
def _region_handles(diagram, codes=None):
    from matplotlib.patches import Patch

    names = diagram.region_names
    shown = names if codes is None else {c: n for c, n in names.items() if c in codes}
    return [Patch(facecolor=REGION_COLOURS[c], edgecolor="0.3", lw=0.5, label=name) for c, name in shown.items()]


def _present_codes(diagram) -> set[int]:
    """Region codes that occur anywhere in the diagram (the legend lists only those, and always the four main ones)."""
    return set(np.unique(diagram.regions.values).tolist()) | {0, 1, 2, 3}


def plot_phase_diagram(diagram, ax=None, *, sigma_a_star: float | None = None, legend: bool = True, annotate: bool = True,
                       data: xr.Dataset | None = None):
    """One sigma*-phi phase diagram: regions, phi_J and the DST boundaries, phi0 and phi_mu.

    phi on the x axis, sigma* on a log y axis (as the paper's Fig. 4). phi0 and x_c are written
    on the figure, with a note when they were assumed rather than fitted. Every root of
    x = x_c is drawn (the lines bound every jammed region, islands included). With ensemble bands
    the 95 % and 68 % bands of phi_J and of the DST boundary are shaded around their medians, and
    phi_mu's 95 % band is a grey strip.

    Parameters
    ----------
    diagram : scalingrheo.phase.PhaseDiagram
    ax : matplotlib Axes, optional
    sigma_a_star : float, optional
        Which perturbation level to draw (default the first).
    legend, annotate : bool
    data : xarray.Dataset, optional
        The flow-curve set that was fitted, for the perturbation's name and a geometry factor.

    Returns
    -------
    matplotlib.axes.Axes
    """
    from matplotlib.colors import BoundaryNorm, ListedColormap

    ax = _axes(ax, figsize=(8.0, 4.6))
    levels = diagram.sigma_a_star
    sa = float(levels[0]) if sigma_a_star is None else float(sigma_a_star)
    i = int(np.argmin(np.abs(levels - sa)))
    if not np.isclose(levels[i], sa):
        raise ValueError(f"the diagram has sigma_a_star = {levels.tolist()}, not {sa:g}")
    regions = diagram.regions.isel({diagram.perturbation_name: i})
    names = _names(diagram.regions.coords.to_dataset(), data)
    phi = regions["phi"].values
    sigma = diagram.stress
    cmap = ListedColormap(REGION_COLOURS)
    norm = BoundaryNorm(np.arange(-0.5, len(REGION_COLOURS) + 0.5), cmap.N)
    ax.pcolormesh(phi, sigma, regions.values, cmap=cmap, norm=norm, shading="nearest", rasterized=True)
    lines = diagram.lines.isel({diagram.perturbation_name: i})
    if "phi_J_band" in lines:
        for name, colour, what in (("phi_J_band", "k", r"$\phi_J$"), ("phi_dst_band", "#0072B2", "DST boundary")):
            band = lines[name].values
            ax.fill_betweenx(sigma, band[0], band[4], color=colour, alpha=0.08, lw=0, label=f"{what}: 95 % of the ensemble")
            ax.fill_betweenx(sigma, band[1], band[3], color=colour, alpha=0.16, lw=0, label=f"{what}: 68 %")
        mu = lines["phi_mu_band"].values
        if np.isfinite(mu[[0, 4]]).all():   # a strip along the top, out of the way of the regions
            ax.axvspan(mu[0], mu[4], ymin=0.97, color="0.3", alpha=0.5, lw=0, label=r"$\phi_\mu$: 95 % of the ensemble")
    roots_J = lines["phi_J_roots"].values if "phi_J_roots" in lines else lines["phi_J"].values[:, None]
    roots_dst = lines["phi_dst_roots"].values if "phi_dst_roots" in lines else lines["phi_dst"].values[:, None]
    for r in range(roots_J.shape[1]):
        if np.isfinite(roots_J[:, r]).any():
            ax.plot(roots_J[:, r], sigma, color="k", lw=1.8, label=rf"$\phi_J({names.stress_math}, {names.level_math})$" if r == 0 else None)
    for r in range(roots_dst.shape[1]):
        if np.isfinite(roots_dst[:, r]).any():
            ax.plot(roots_dst[:, r], sigma, color="k", lw=1.4, ls="--", label="DST boundary (full $\\mathcal{F}$)" if r == 0 else None)
    ax.plot(lines["phi_dst_asymptote"].values, sigma, color="#0072B2", lw=1.2, ls=":",
            label=r"DST boundary (asymptote, $\delta x/(x_c-x)\,\beta(\sigma_0/\sigma^*)^\beta = 1$)")
    ax.axvline(diagram.phi0, color="k", lw=0.9, ls="-.", label=r"$\phi_0$")
    ax.axvline(diagram.phi_mu, color="0.3", lw=0.8, ls=(0, (1, 2)), label=r"$\phi_\mu = \phi_J(\sigma^*\to\infty, 0)$")
    ax.set_yscale("log")
    ax.set_xlim(phi.min(), phi.max())
    ax.set_ylim(sigma.min(), sigma.max())
    ax.set_xlabel(r"$\phi$")
    ax.set_ylabel(names.stress)
    ax.set_title(names.level(sa))
    if annotate:
        text = (f"$\\phi_0$ = {diagram.phi0:.4g}, $x_c$ = {diagram.x_c:.4g}\n$\\phi_\\mu$ = {diagram.phi_mu:.4g}")
        if diagram.assumed:
            text += f"\n{diagram.assumed}"
        islands = diagram.jammed_islands
        islands = islands[np.isclose(islands["level"], sa)] if len(islands) else islands
        if len(islands):
            text += f"\n{len(islands)} jammed island(s): x = $x_c$ has several roots"
        ax.text(0.02, 0.02, text, transform=ax.transAxes, fontsize="x-small", va="bottom", ha="left",
                bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "0.6"})
    if legend:  # outside, to the right: inside it would hide part of a region
        handles, _ = ax.get_legend_handles_labels()
        ax.legend(handles=_region_handles(diagram, _present_codes(diagram)) + handles, fontsize="x-small", loc="upper left",
                  bbox_to_anchor=(1.02, 1.0))
    return ax


def plot_phase_diagrams(diagram, *, figsize: tuple[float, float] | None = None, suptitle: str | None = None,
                        data: xr.Dataset | None = None):
    """All perturbation levels of a diagram side by side, sharing axes and one legend.

    ``data``, the flow-curve set that was fitted, names the perturbation and a geometry factor
    (see :func:`plot_phase_diagram`).

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = _pyplot()
    n = len(diagram.sigma_a_star)
    fig, axes = plt.subplots(1, n, figsize=figsize or (max(4.6 * n + 0.4, 8.0), 5.2 if n > 1 else 6.4), sharey=True, layout="constrained", squeeze=False)
    for ax, sa in zip(axes[0], diagram.sigma_a_star):
        plot_phase_diagram(diagram, ax=ax, sigma_a_star=sa, legend=False, data=data)
    for ax in axes[0][1:]:
        ax.set_ylabel("")
    handles, _ = axes[0][0].get_legend_handles_labels()
    fig.legend(handles=_region_handles(diagram, _present_codes(diagram)) + handles, loc="outside lower center",
               ncol=3 if n > 1 else 2, fontsize="small")
    title = suptitle or "phase diagram from the scaling collapse"
    width = int(16 * fig.get_figwidth())  # characters per line at this font size
    notes = [diagram.crossover_note, diagram.anisotropy_note] + ([diagram.uncertainty_note] if diagram.uncertainty_note else [])
    notes = textwrap.fill("; ".join(notes), width)
    fig.suptitle(f"{title}\n{notes}", fontsize="small")
    return fig


# --------------------------------------------------------------------------------------------
# contact numbers
# --------------------------------------------------------------------------------------------
def plot_contacts(data: xr.Dataset, ax=None, *, against: str = "stress", sigma_a_star: float = 0.0, min_levels: int = 3):
    """Frictional contacts per particle n_fc against the stress or the perturbation.

    Parameters
    ----------
    data : xarray.Dataset
        A flow_curves dataset with ``n_fc`` (and ``n_fc_err`` for error bars).
    ax : matplotlib Axes, optional
    against : {"stress", "perturbation"}
        ``"stress"``: n_fc(sigma*) for each phi at the perturbation level ``sigma_a_star`` (log
        stress axis; points at sigma* = inf cannot be placed on it and are counted on the
        figure). ``"perturbation"``: n_fc against sigma_a* along every scan
        (:func:`scalingrheo.selection.scan_labels`) with at least ``min_levels`` levels; the line
        style tells the scans' unperturbed stresses apart.
    sigma_a_star : float
        Perturbation level of the ``"stress"`` plot (ignored when the data have none).
    min_levels : int

    Returns
    -------
    matplotlib.axes.Axes

    Raises
    ------
    ValueError
        Without ``n_fc``, or for ``"perturbation"`` without a perturbation axis or a scan.
    """
    if "n_fc" not in data:
        raise ValueError("the dataset has no n_fc (frictional contacts per particle) to plot")
    if against not in ("stress", "perturbation"):
        raise ValueError(f"against must be 'stress' or 'perturbation', got {against!r}")
    pname, level = _perturbation(data)
    if against == "perturbation" and pname is None:
        raise ValueError("the dataset has no perturbation variable (sigma_a_star or perturbation) to plot n_fc against")
    plt = _pyplot()
    s_name = "sigma_star" if "sigma_star" in data else "sigma"
    sigma = np.asarray(data[s_name].values, dtype=float)
    n_fc = np.asarray(data["n_fc"].values, dtype=float)
    err = np.asarray(data["n_fc_err"].values, dtype=float) if "n_fc_err" in data else np.full(n_fc.shape, np.nan)
    phi = np.asarray(data["phi"].values, dtype=float)
    valid = np.asarray(data["valid"].values, dtype=bool) if "valid" in data else np.ones(phi.size, bool)
    level = np.zeros(phi.size) if level is None else level
    ok = valid & np.isfinite(n_fc)
    norm = _phi_norm(phi[ok] if ok.any() else phi)
    cmap = plt.get_cmap(PHI_CMAP)
    ax = _axes(ax, figsize=(5.6, 4.2))
    names = _names(data)
    symbol = names.stress_symbol
    unit = f" {names.stress_units}" if names.stress_units else ""

    def draw(xs, at, colour, ls="-"):
        order = np.argsort(xs[at])
        e = err[at][order]
        ax.errorbar(xs[at][order], n_fc[at][order], yerr=np.where(np.isfinite(e), e, 0.0), color=colour, ls=ls, lw=1.0,
                    marker="o", ms=4, mec="k", mew=0.3, capsize=2, zorder=3)

    if against == "stress":
        on = ok & np.isclose(level, sigma_a_star) & (sigma > 0)
        shown = on & np.isfinite(sigma)
        if not shown.any():
            raise ValueError(f"no finite-stress point with n_fc at {names.level(sigma_a_star)}")
        for p_ in np.unique(phi[shown]):
            draw(sigma, shown & (phi == p_), cmap(norm(p_)))
        off = int((on & ~np.isfinite(sigma)).sum())
        if off:
            ax.text(0.98, 0.02, f"{off} point(s) at {symbol} = inf not shown", transform=ax.transAxes, ha="right",
                    va="bottom", fontsize="x-small", color="0.3")
        ax.set_xscale("log")
        ax.set_xlabel(names.stress)
        title = "frictional contacts" + (f" at {names.level(sigma_a_star)}" if pname else "")
    else:
        scans = _scans(data, phi, sigma, level, ok, min_levels)
        if not scans:
            raise ValueError(f"no (phi, stress) has {min_levels} or more perturbation levels with n_fc")
        stresses = sorted({s_ for _, s_, _ in scans})
        styles = {s_: ls for s_, ls in zip(stresses, ("-", "--", ":", "-."))}
        for p_, s_, at in scans:
            draw(level, at, cmap(norm(p_)), styles.get(s_, "-"))
        if len(stresses) > 1:
            from matplotlib.lines import Line2D

            ax.legend(handles=[Line2D([], [], color="k", ls=styles.get(s_, "-"), label=f"{symbol} = {s_:g}{unit}")
                               for s_ in stresses[:4]], fontsize="small")
        ax.set_xlabel(names.perturbation)
        title = "frictional contacts along the scans" + (f" at {symbol} = {stresses[0]:g}{unit}" if len(stresses) == 1 else "")
    ax.set_ylabel(r"$n_{fc}$ (frictional contacts per particle)")
    ax.set_title(title)
    ax.figure.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, label=r"$\phi$")
    return ax


# --------------------------------------------------------------------------------------------
# steady state and the jamming divergence
# --------------------------------------------------------------------------------------------
def plot_blocking(steady, ax=None):
    """Blocking curve of a :class:`scalingrheo.steady.SteadyState`: standard error against block size, and the chosen level."""
    ax = _axes(ax, figsize=(4.8, 3.6))
    ax.errorbar(steady.block_sizes, steady.block_stderr, yerr=steady.block_stderr_err, fmt="o-", ms=3)
    ax.axvline(steady.block_size, color="0.6", ls="--", label=f"plateau: {steady.n_blocks} blocks")
    ax.set_xscale("log", base=2)
    ax.set_xlabel("block size (samples)")
    ax.set_ylabel("standard error of the mean")
    ax.legend()
    return ax


def plot_divergence(fit, ax=None, *, phi=None, eta_r=None, eta_r_err=None, label=None, **kwargs):
    """A :class:`scalingrheo.jamming.DivergenceFit`: data (if given) and the fitted law, eta_r against phi_J - phi (log-log).

    Parameters
    ----------
    fit : scalingrheo.jamming.DivergenceFit
    ax : matplotlib Axes, optional
    phi, eta_r, eta_r_err : array_like, optional
        Data to draw with the law.
    label : str, optional
        Legend label of the data.
    **kwargs
        Passed to ``errorbar`` for the data.

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax = _axes(ax, figsize=(4.5, 3.5))
    if phi is not None:
        phi = np.asarray(phi, float)
        ax.errorbar(fit.phi_J - phi, eta_r, yerr=eta_r_err, fmt="o", ms=4, capsize=2, label=label, **kwargs)
        dphi = fit.phi_J - phi
        lo, hi = dphi.min() / 1.5, dphi.max() * 1.5
    else:
        lo, hi = 1e-3, 0.3
    grid = np.geomspace(lo, hi, 100)
    ax.plot(grid, fit.A * grid ** (-fit.exponent), "-", lw=1, color=ax.lines[-1].get_color() if ax.lines else None,
            label=f"$\\phi_J$ = {fit.phi_J:.3f} ± {fit.phi_J_err:.3f}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$\phi_J - \phi$")
    ax.set_ylabel(r"$\eta_r$")
    return ax


# --------------------------------------------------------------------------------------------
# force chains
# --------------------------------------------------------------------------------------------
def force_chain_segments(run: xr.Dataset) -> tuple[np.ndarray, np.ndarray, int]:
    """The contact bonds of a run snapshot that can be drawn as straight segments inside the box.

    A bond whose partners sit on opposite sides of a periodic face (or of the Lees-Edwards faces
    across y) has a separation component larger than L/2 in the stored, wrapped positions; it is
    a wrapped bond and is left out (its straight segment would cross the whole box). This relies
    on contacts being shorter than L/2, true for any box of more than a few tens of particles.

    Parameters
    ----------
    run : xarray.Dataset
        A run dataset with ``position`` (a, in the sheared box [0, L)^3), ``bond_i``,
        ``bond_j``, ``bond_force`` and the attribute ``box_length``.

    Returns
    -------
    segments : numpy.ndarray, shape (m, 2, 3)
        End points of the drawable bonds (a).
    force : numpy.ndarray, shape (m,)
        Their contact-force magnitudes (code_force).
    n_wrapped : int
        Bonds left out because they cross a boundary.
    """
    missing = [n for n in ("position", "bond_i", "bond_j", "bond_force") if n not in run]
    if missing:
        raise ValueError(f"the run dataset has no configuration snapshot (missing {', '.join(missing)}); "
                         "a simulator run written with its final snapshot has them")
    pos = np.asarray(run["position"].values, dtype=float)
    bi = np.asarray(run["bond_i"].values, dtype=int)
    bj = np.asarray(run["bond_j"].values, dtype=int)
    force = np.asarray(run["bond_force"].values, dtype=float)
    L = float(run.attrs["box_length"])
    delta = pos[bj] - pos[bi]
    direct = np.all(np.abs(delta) < 0.5 * L, axis=1)
    segments = np.stack([pos[bi[direct]], pos[bj[direct]]], axis=1)
    return segments, force[direct], int((~direct).sum())


def plot_force_chains(run: xr.Dataset, ax=None, *, cmap: str = "plasma", point_size: float = 1.5):
    """3D picture of one configuration: particles as small points, contacts as segments coloured by force.

    Bonds that cross a periodic or Lees-Edwards boundary are not drawn (see
    :func:`force_chain_segments`); how many is written on the figure. Line width grows with the
    force, so the strong chains stand out in grey-scale print too. With 50 bonds or more the colour
    scale ends at the 98th percentile of the force (the colour bar is extended) so that a few
    outliers do not wash out the network.

    Parameters
    ----------
    run : xarray.Dataset
        A run dataset with a configuration snapshot (``position``, ``radius``, ``bond_i``,
        ``bond_j``, ``bond_force``).
    ax : matplotlib 3D Axes, optional
    cmap : str
        Colour map of the force (perceptually uniform by default).
    point_size : float
        Marker area of the particles (points^2).

    Returns
    -------
    mpl_toolkits.mplot3d.axes3d.Axes3D
    """
    from matplotlib.colors import Normalize
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    plt = _pyplot()
    segments, force, n_wrapped = force_chain_segments(run)
    if ax is None:
        fig = plt.figure(figsize=(6.4, 5.6), layout="constrained")
        ax = fig.add_subplot(projection="3d")
    L = float(run.attrs["box_length"])
    pos = np.asarray(run["position"].values, dtype=float)
    ax.scatter(pos[:, 0], pos[:, 1], pos[:, 2], s=point_size, color="0.45", alpha=0.5, depthshade=False)
    # a few overlapping outliers would squeeze every other bond into the bottom colour: the scale
    # ends at the 98th percentile (with 50 bonds or more) and the colour bar says it is clipped
    f_max = float(np.quantile(force, 0.98) if force.size >= 50 else (force.max() if force.size else 0.0))
    f_max = f_max if f_max > 0 else 1.0
    norm = Normalize(0.0, f_max)
    widths = 0.4 + 2.2 * np.minimum(force / f_max, 1.0)
    lines = Line3DCollection(segments, cmap=cmap, norm=norm, linewidths=widths)
    lines.set_array(force)
    ax.add_collection3d(lines)
    for corner in ((0, 0), (0, L), (L, 0), (L, L)):   # box edges, for orientation
        ax.plot([0, L], [corner[0]] * 2, [corner[1]] * 2, color="0.7", lw=0.5)
        ax.plot([corner[0]] * 2, [0, L], [corner[1]] * 2, color="0.7", lw=0.5)
        ax.plot([corner[0]] * 2, [corner[1]] * 2, [0, L], color="0.7", lw=0.5)
    ax.set_xlim(0, L)
    ax.set_ylim(0, L)
    ax.set_zlim(0, L)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel(r"$x/a$ (flow)")
    ax.set_ylabel(r"$y/a$ (gradient)")
    ax.set_zlabel(r"$z/a$ (vorticity)")
    attrs = run.attrs
    sigma_star = float(run["sigma_star"].values[-1]) if "sigma_star" in run else np.nan
    strain = float(run["strain"].values[-1]) if "strain" in run else np.nan
    ax.set_title(f"contact network: $\\phi$ = {float(attrs['phi']):.3g}, N = {int(attrs['N'])}, "
                 f"$\\sigma_a^*$ = {float(attrs.get('sigma_a_star', 0.0)):.3g}\n"
                 f"{len(force)} contacts drawn, {n_wrapped} across the boundary not drawn; strain {strain:.3g}"
                 + (f", $\\sigma^*$ = {sigma_star:.3g}" if not np.isnan(sigma_star) else ""), fontsize="small")
    clipped = bool(force.size and force.max() > f_max)
    ax.figure.colorbar(lines, ax=ax, shrink=0.7, pad=0.08, extend="max" if clipped else "neither",
                       label="contact force (code units)" + (", top 2 % clipped" if clipped else ""))
    return ax
