"""From a flow-curve set to the paper's figures and a Markdown report, in one call.

:func:`make_report` fits the scaling collapse (Ramaswamy crossover, one C per phi, the
perturbation factor g when the data have a non-zero perturbation), runs the Cardy analysis,
computes the sigma*-phi phase diagrams at the requested sigma_a*, draws every figure and writes
the result files and ``report.md``. Every number of the report is formatted from the fit, Cardy
and phase-diagram objects it returns (:class:`Report`); nothing is typed in.

The result files are written by :mod:`scalingrheo.results` (the same writers as the ``fit``,
``cardy`` and ``phase-diagram`` commands); the shipped data are loaded by :mod:`scalingrheo.data`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import xarray as xr

from data_schema import FLOW_CURVES, atomic_write_bytes, perturbation_label, perturbation_name
from scalingrheo.identifiability import coverage_sentence
from scalingrheo.results import (cardy_figure, close_figure, point_counts, write_cardy_files, write_fit_files,
                                 write_phase_files)

#: Bootstrap replicates over whole phi curves in the default report (a fit takes ~0.1-0.5 s).
DEFAULT_BOOTSTRAP = 100
#: Grid points per axis of the phase diagrams.
DEFAULT_GRID = 300
#: Resolution of the PNG figures: readable on screen, small enough to commit.
FIGURE_DPI = 110
#: A parameter whose error bar exceeds this fraction of its value is reported as not determined.
POORLY_DETERMINED = 0.5

_FIT_STEM = "FIT"
_PHASE_STEM = "phase_diagram"


# --------------------------------------------------------------------------------------------
# the report
# --------------------------------------------------------------------------------------------
class Report:
    """What :func:`make_report` made. All attributes are read-only.

    Attributes
    ----------
    fit : scalingrheo.collapse.CollapseFit
    result : xarray.Dataset
        The fit as a collapse_result dataset (as written to FIT.nc).
    quality : dict
        Model-free collapse quality (Houdayer-Hartmann S, Bhattacharjee-Seno P).
    cardy : scalingrheo.cardy.CardyAnalysis
    phase_diagram : scalingrheo.phase.PhaseDiagram
        All requested sigma_a* levels (only 0 when the data have no perturbation).
    figures : tuple of pathlib.Path
        The PNG figures, in the order of the report.
    files : tuple of pathlib.Path
        The result files (FIT.nc/csv/json, cardy.json and tables, phase-diagram files).
    report_path : pathlib.Path
        ``report.md``.
    notes : tuple of str
        What was skipped and why (no n_fc, no perturbation, no run snapshot, ...).
    """

    def __init__(self, *, fit, result, quality, cardy, phase_diagram, figures, files, report_path, notes):
        self._fit, self._result, self._quality = fit, result, dict(quality)
        self._cardy, self._phase = cardy, phase_diagram
        self._figures, self._files = tuple(figures), tuple(files)
        self._report_path, self._notes = Path(report_path), tuple(notes)

    fit = property(lambda self: self._fit)
    result = property(lambda self: self._result)
    quality = property(lambda self: dict(self._quality))
    cardy = property(lambda self: self._cardy)
    phase_diagram = property(lambda self: self._phase)
    figures = property(lambda self: self._figures)
    files = property(lambda self: self._files)
    report_path = property(lambda self: self._report_path)
    notes = property(lambda self: self._notes)

    def __repr__(self) -> str:
        return (f"Report({self._report_path}, {len(self._figures)} figures, {len(self._files)} files, "
                f"phi0={self._fit.params['phi0']:.4g}, delta={self._cardy.delta:.3g})")


def make_report(
    flow: xr.Dataset,
    out_dir: str | os.PathLike,
    *,
    bootstrap: int = DEFAULT_BOOTSTRAP,
    sigma_a_levels: Sequence[float] | None = None,
    progress: bool = True,
    run: xr.Dataset | None = None,
    data_label: str | None = None,
    run_label: str | None = None,
    grid: int = DEFAULT_GRID,
    seed: int = 0,
    dpi: int = FIGURE_DPI,
) -> Report:
    """Fit, analyse and draw a flow-curve set; write the result files, figures and ``report.md``.

    Parameters
    ----------
    flow : xarray.Dataset
        A valid ``flow_curves`` dataset (sigma* or sigma in Pa; with or without a perturbation).
    out_dir : path-like
        Directory for ``report.md``, the result files and ``figures/``.
    bootstrap : int
        Bootstrap replicates over whole phi curves for the parameter errors (0: covariance only).
    sigma_a_levels : sequence of float, optional
        Perturbation levels of the phase diagrams, in the units of the data's perturbation
        (sigma_a*, or e.g. the OSP rate Gamma_dot). Default: 0 and, when the fit has a perturbation,
        150 for sigma_a* (the paper's Fig. 4b) or else the largest level among the points the fit
        used. Without a perturbation in the fit only 0 is drawn.
    progress : bool
        Print the steps and show the bootstrap progress bar.
    run : xarray.Dataset, optional
        A ``run`` dataset with a configuration snapshot, for the force-chain picture.
    data_label, run_label : str, optional
        How the report names the data (default: the dataset's ``source`` encoding or origin).
    grid : int
        Grid points per axis of the phase diagrams.
    seed : int
        Seed of the bootstrap.
    dpi : int
        Resolution of the PNGs.

    Returns
    -------
    Report
    """
    import warnings

    from scalingrheo import plotting
    from scalingrheo.cardy import cardy_analysis
    from scalingrheo.collapse import FewPointsWarning, fit_collapse
    from scalingrheo.phase import phase_diagram

    FLOW_CURVES.validate(flow)
    out = Path(out_dir)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    data_label = data_label or str(flow.encoding.get("source") or flow.attrs.get("origin", "flow-curve set"))
    say = print if progress else (lambda *a, **k: None)
    level = perturbation_label(flow, default="sigma_a*")   # how the text names the perturbation
    notes: list[str] = []
    if flow.attrs.get("perturbation_note"):   # why the set has the perturbation it has (the shipped default)
        note = str(flow.attrs["perturbation_note"])
        notes.append(note[0].upper() + note[1:])

    say(f"fitting the collapse to {data_label} ({flow.sizes['point']} points)"
        + (f", {bootstrap} bootstrap replicates" if bootstrap else ""))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", FewPointsWarning)
        fit = fit_collapse(flow, crossover="ramaswamy", anisotropy="per_phi", perturbation="auto",
                           bootstrap=int(bootstrap), seed=seed, progress=progress and bootstrap > 0)
    notes += [str(w.message) for w in caught if issubclass(w.category, FewPointsWarning)]
    notes += [w[0].upper() + w[1:] for w in fit.warnings]
    result, quality, files = write_fit_files(fit, out / f"{_FIT_STEM}.nc", data_label)

    say("Cardy analysis")
    cardy = cardy_analysis(result)
    files += write_cardy_files(cardy, out, f"{_FIT_STEM}.nc")

    levels = (list(default_levels(flow, fit)) if sigma_a_levels is None else [float(s) for s in sigma_a_levels])
    if fit.model.perturbation is None:
        if sigma_a_levels is None or any(s != 0 for s in levels):
            pert = perturbation_name(flow)
            perturbed = np.asarray(flow[pert].values, dtype=float) > 0 if pert else np.zeros(flow.sizes["point"], bool)
            if not perturbed.any():
                why = f"no non-zero {pert or 'sigma_a*'} in the data"
            else:
                reasons = np.asarray(fit.reasons)[perturbed]
                rising = int((reasons == "rising branch").sum())
                why = (f"none of the {int(perturbed.sum())} perturbed points was selected ({rising} lie on rising "
                       "branches: the viscosity grows with the perturbation from its unperturbed value, so there "
                       "is no dethickening for g to describe)")
            notes.append(f"the fit has no perturbation factor g ({why}): only the {level} = 0 phase diagram is "
                         "drawn, and no g figure")
        levels = [0.0]
    say(f"phase diagrams at {level} = {', '.join(f'{s:g}' for s in levels)}")
    # the fit's own ensemble (bootstrap replicates that did not run away, else draws from the profiles,
    # uniform where a parameter is not determined): DST is then coded only where the data determine it
    diagram = phase_diagram(result, levels, grid=grid, ensemble=fit.ensemble(200, seed=seed))
    files += write_phase_files(diagram, out, _PHASE_STEM, f"{_FIT_STEM}.nc", "")

    say("drawing")
    figures = _draw(flow, result, cardy, diagram, fig_dir, run, notes, dpi, plotting, level)
    report_path = out / "report.md"
    text = report_markdown(fit=fit, quality=quality, cardy=cardy, diagram=diagram, flow=flow, data_label=data_label,
                           figures=figures, files=files, base=out, notes=notes, run=run, run_label=run_label)
    atomic_write_bytes(report_path, text.encode())
    return Report(fit=fit, result=result, quality=quality, cardy=cardy, phase_diagram=diagram, figures=figures,
                  files=files, report_path=report_path, notes=notes)


def default_levels(flow: xr.Dataset, fit) -> tuple[float, ...]:
    """The perturbation levels of the report's phase diagrams when none are asked for.

    0 and a second level when the fit has a perturbation: sigma_a* = 150 for activity (the paper's
    Fig. 4b), otherwise the largest perturbation among the points the fit used (e.g. the largest
    OSP rate on a falling branch). Only 0 without a perturbation in the fit.
    """
    pert = perturbation_name(flow)
    if fit.model.perturbation is None or pert is None:
        return (0.0,)
    if pert == "sigma_a_star":
        return (0.0, 150.0)
    used = np.asarray(fit.mask, dtype=bool)
    values = np.asarray(flow[pert].values, dtype=float)[used]
    top = float(values.max()) if values.size else 0.0
    return (0.0, top) if top > 0 else (0.0,)


#: (file stem, caption) of every figure, in report order; ``{P}`` is the perturbation's name
#: (:func:`data_schema.perturbation_label`: sigma_a*, osp_rate, ...).
FIGURE_CAPTIONS = {
    "flow_curves": "Flow curves eta_r(sigma*) at {P} = 0, with the fitted model (paper Fig. 1a)",
    "activity_scans": "eta_r against {P} at fixed sigma*, with the fitted model (as the paper's Fig. 1b)",
    "contacts_sigma": "Frictional contacts per particle n_fc against sigma* at {P} = 0",
    "contacts_sigma_a": "Frictional contacts per particle n_fc against {P} at fixed sigma*",
    "force_chains": "Contact network of one configuration, bonds coloured by force",
    "collapse": "The scaling collapse F = eta_r (phi0 - phi)^2 against x",
    "cardy": "Cardy plot H = x^2 F against |1/x - 1/x_c|, local slopes and delta(x_c)",
    "anisotropy": "Anisotropy factor C(phi), one value per phi",
    "onset_f": "Onset function f(sigma*) of frictional contacts",
    "perturbation_g": "The perturbation: the factor g(P), or the onset stress sigma0 + sigma_a(P) of an additive form",
    "phase_diagrams": "sigma*-phi phase diagrams",
}


def _scan_kind(level: str) -> str:
    """What the report calls the scans along the perturbation: activity scans for sigma_a*."""
    return "activity" if level == "sigma_a*" else "perturbation"


def _draw(flow, result, cardy, diagram, fig_dir: Path, run, notes: list[str], dpi: int, plotting,
          level: str) -> list[Path]:
    figures = []

    def save(fig, stem):
        figures.append(plotting.save_figure(fig, fig_dir / f"{stem}.png", dpi=dpi))
        close_figure(fig)

    has_pert = perturbation_name(flow) is not None and np.any(np.asarray(flow[perturbation_name(flow)].values) > 0)
    levels = np.asarray(flow[perturbation_name(flow)].values, dtype=float) if perturbation_name(flow) else None
    passive = 0.0 if levels is not None and np.any(levels == 0) else None
    ax = plotting.plot_flow_curves(result, sigma_a_star=passive, flow=flow)
    if passive is not None:
        ax.set_title("flow curves without the perturbation")
    save(ax.figure, "flow_curves")
    if has_pert:
        try:
            save(plotting.plot_perturbation_scans(result, data=flow).figure, "activity_scans")
        except ValueError as err:
            notes.append(f"no {_scan_kind(level)}-scan figure: {err}")
    if "n_fc" in flow and np.any(np.isfinite(np.asarray(flow["n_fc"].values, dtype=float))):
        save(plotting.plot_contacts(flow, against="stress").figure, "contacts_sigma")
        if has_pert:
            try:
                save(plotting.plot_contacts(flow, against="perturbation").figure, "contacts_sigma_a")
            except ValueError as err:
                notes.append(f"no n_fc({level}) figure: {err}")
    else:
        notes.append("the data carry no n_fc (frictional contacts per particle): no contact-number figures")
    if run is not None:
        save(plotting.plot_force_chains(run).figure, "force_chains")
    else:
        notes.append("no run dataset with a configuration snapshot was given (--run RUN.nc): no force-chain picture")
    save(plotting.plot_collapse(result, data=flow).figure, "collapse")
    save(cardy_figure(cardy), "cardy")
    save(plotting.plot_anisotropy(result).figure, "anisotropy")
    save(plotting.plot_onset(result, data=flow).figure, "onset_f")
    if has_pert and json.loads(result.attrs["model"]).get("perturbation"):   # g(P), or the onset sigma0 + sigma_a(P)
        save(plotting.plot_perturbation(result, data=flow).figure, "perturbation_g")
    save(plotting.plot_phase_diagrams(diagram, suptitle="phase diagrams from the collapse fit", data=flow), "phase_diagrams")
    return figures


# --------------------------------------------------------------------------------------------
# Markdown
# --------------------------------------------------------------------------------------------
def num(value, digits: int = 6) -> str:
    """A number as the report writes it: ``digits`` significant digits, "—" for NaN/None, inf as "inf"."""
    if value is None:
        return "—"
    value = float(value)
    if math.isnan(value):
        return "—"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return f"{value:.{digits}g}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _data_section(flow: xr.Dataset, data_label: str) -> list[str]:
    phi = np.asarray(flow["phi"].values, dtype=float)
    stress = "sigma_star" if "sigma_star" in flow else "sigma"
    s = np.asarray(flow[stress].values, dtype=float)
    pert = perturbation_name(flow)
    lines = ["## Data", "", f"* File: {data_label}", f"* Origin: {flow.attrs.get('origin', 'not recorded')}",
             f"* Created: {flow.attrs.get('created', 'not recorded')}",
             f"* {flow.sizes['point']} points ({int(np.asarray(flow['valid'].values, bool).sum())} valid) at "
             f"{np.unique(phi).size} volume fractions: phi = {', '.join(num(p, 4) for p in np.unique(phi))}",
             f"* {stress} from {num(np.nanmin(s[s > 0]), 3)} to {num(np.nanmax(s), 3)}"
             + (f"; {pert} from {num(np.nanmin(flow[pert].values), 3)} to {num(np.nanmax(flow[pert].values), 3)}" if pert else
                "; no perturbation axis")]
    lines.append(f"* Contact numbers n_fc: {'present' if 'n_fc' in flow else 'not in the data'}")
    try:
        prov = json.loads(flow.attrs.get("provenance", ""))
    except (TypeError, ValueError):
        prov = None
    if isinstance(prov, dict):
        if prov.get("synthetic"):
            lines += ["", "**These data are SYNTHETIC**, not simulator or experimental output:", "", f"> {prov.get('what', '')}"]
        if prov.get("command"):
            lines.append(f"\nMade by `{prov['command']}`.")
        if prov.get("simulated"):
            cost = prov.get("cost", {})
            lines += ["", f"Simulator output: N = {', '.join(map(str, prov.get('N', [])))} particles, "
                          f"{', '.join(f'{s:g}' for s in prov.get('strain', []))} strain units per state point, "
                          f"integrator {', '.join(prov.get('integrator', []))}, St = "
                          f"{', '.join(f'{s:g}' for s in prov.get('stokes_number', []))}, k_n = "
                          f"{', '.join(f'{k:.3g}' for k in prov.get('k_n', []))}"
                          + (f"; {cost['points']} runs, {cost['wall_s_total'] / 3600:.2f} core-hours" if cost else "")
                          + ". Made by:", ""]
            lines += [f"    {command}" for command in prov.get("commands", [])]
    elif flow.attrs.get("provenance"):
        lines.append(f"* Provenance: {flow.attrs['provenance']}")
    return lines


def synthetic_truth(flow: xr.Dataset, fit) -> dict[str, float] | None:
    """The parameters a synthetic flow-curve set was made from, if they are comparable with the fit.

    Read from the ``provenance`` attribute that :func:`scalingrheo.synthetic.make_flow_curves`
    writes. Returned only when the generating model has the fit's form (crossover, anisotropy,
    perturbation and, for per-phi C, the same volume fractions), so that every name means the same.
    """
    try:
        prov = json.loads(flow.attrs.get("provenance", ""))
    except (TypeError, ValueError):
        return None
    if not isinstance(prov, dict) or "params" not in prov or "model" not in prov:
        return None
    gen, m = prov["model"], fit.model
    same = (gen.get("crossover") == m.crossover and gen.get("anisotropy") == m.anisotropy
            and gen.get("perturbation") == m.perturbation
            and (m.anisotropy != "per_phi"   # the same phis (a subset of the set has fewer: compare lengths first)
                 or len(gen.get("phis", [])) == len(m.phis) and np.allclose(gen.get("phis", []), m.phis)))
    if not same or set(prov["params"]) != set(fit.parameter_names):
        return None
    return {k: float(v) for k, v in prov["params"].items()}


def _fit_section(fit, quality, level: str, truth: dict[str, float] | None = None) -> list[str]:
    table = fit.table()
    ident = fit.identifiability
    has_boot = fit.stderr_bootstrap is not None
    header = (["parameter", "value", "stderr (covariance)"] + (["stderr (bootstrap)"] if has_boot else [])
              + ["95 % interval", "precision", "verdict"] + (["used to make the data"] if truth else []))
    rows = []
    for name, row in table.iterrows():
        if ident is not None and fit.vary[name]:
            lo, hi = ident.interval_95[name]
            interval = f"[{'-' if lo is None else num(lo, 4)}, {'-' if hi is None else num(hi, 4)}]"
            if ident.method[name] != "profile":
                interval += f" ({ident.method[name]})"
            prec = ident.precision.get(name) or {}
            precision = ("-" if prec.get("value") is None else
                         f"factor {num(hi / lo, 3)}" if prec["measure"] == "decades" else f"width {num(prec['value'], 2)} x value")
            if prec.get("loose") and fit.verdict(name) == "determined":
                precision += " (loosely)"
        else:
            interval, precision = "-", "-"
        cells = [name, num(row["value"]), num(row["stderr"])]
        if has_boot:
            cells.append(num(row["bootstrap"]))
        cells += [interval, precision, fit.verdict(name).replace("_", " ")]
        if truth:
            cells.append(num(truth[name]))
        rows.append(cells)
    left_out = ", ".join(f"{n} {r}" for r, n in point_counts(fit)["left_out"].items()) or "none"
    m = fit.model
    lines = ["## Collapse fit", "",
             f"eta_r (phi0 - phi)^2 = F(x), x = f(sigma*) C(phi) g({level})/(phi0 - phi); crossover `{m.crossover}`, "
             f"C `{m.anisotropy}`, perturbation `{m.perturbation}`; workflow `{fit.workflow}`. Values in the x_c = 1 gauge.", "",
             f"* Points fitted: {fit.n_data}; free parameters: {fit.n_varys}; left out: {left_out}",
             f"* chi-square {num(fit.chisqr, 4)}, reduced chi-square {num(fit.redchi, 4)}, AIC {num(fit.aic, 4)}, "
             f"BIC {num(fit.bic, 4)}; converged: {'yes' if fit.success else 'no'}",
             f"* Uncertainty: {fit.uncertainty}"]
    if ident is not None:
        rise = ident.levels.get("95", 3.841458820694124 * ident.scale)
        lines += [f"* Intervals: where the profile chi-square (minimised over all other parameters) rises by {num(rise, 3)}; "
                  f"{ident.scale_note}. '-': the data do not bound the parameter on that side. Precision: upper/lower "
                  "end of the 95 % interval ('loosely': more than a factor of 10, an order of magnitude only).",
                  f"* {coverage_sentence(ident)}",
                  f"* Minima within chi-square {num(ident.margin, 3)} of the best: {len(ident.minima)}"]
        cal = ident.calibration
        if cal is not None and cal.levels:
            said = "; ".join(f"{n} {num(lv['68'], 3)} and {num(lv['95'], 3)}" for n, lv in cal.levels.items())
            lines.append(f"* Calibrated levels ({cal.used} of {cal.replicates} parametric-bootstrap replicates of the profile "
                         f"statistic; 68 % and 95 % rises, in place of {num(cal.default_levels['68'], 3)} and "
                         f"{num(cal.default_levels['95'], 3)}): {said}")
        for name, parts in ident.regions_95().items():
            lines.append(f"* The 95 % region of {name} is not connected: "
                         + " and ".join(f"[{'-' if a is None else num(a, 4)}, {'-' if b is None else num(b, 4)}]" for a, b in parts)
                         + "; the interval is their hull")
        for label, entry in ident.derived.items():
            lo, hi = entry["interval_95"]
            lines.append(f"* {label} ({entry['definition']}): {num(entry['value'], 4)}, 95 % "
                         f"[{'-' if lo is None else num(lo, 4)}, {'-' if hi is None else num(hi, 4)}], "
                         f"{entry['verdict'].replace('_', ' ')}")
    lines += ["", _table(header, rows), ""]
    if ident is not None:
        lines += ["Stiffest and sloppiest parameter combinations (eigenvectors of the Fisher information J^T J in "
                  "log-parameters; a small eigenvalue is a combination the data leave free):", "",
                  _table(["kind", "eigenvalue", "combination"],
                         [[r.kind, num(r.eigenvalue, 3), r.combination] for r in ident.sloppy.itertuples()]), ""]
    if fit.warnings:
        lines += ["Warnings:", ""] + [f"* {w[0].upper() + w[1:]}" for w in fit.warnings] + [""]
    weak = []
    if ident is None:
        for name in fit.parameter_names:
            if not fit.vary[name]:
                continue
            errs = [e for e in (fit.stderr[name], (fit.stderr_bootstrap or {}).get(name)) if e is not None and np.isfinite(e)]
            value = fit.params[name]
            at_bound = any(np.isfinite(b) and np.isclose(value, b, rtol=1e-6, atol=0) for b in fit.bounds[name])
            if at_bound or (errs and max(errs) > POORLY_DETERMINED * abs(value)):
                weak.append(f"{name} = {num(value, 3)}" + (" (at its bound)" if at_bound else f" (error up to {num(max(errs), 2)})"))
    else:
        weak = [f"{n} ({fit.verdict(n).replace('_', ' ')})" for n in fit.parameter_names
                if fit.verdict(n) not in ("determined", "fixed")]
    if weak:
        lines += ["Not determined by these data" + (f" (error above {POORLY_DETERMINED:.0%} of the value, or at a bound)"
                                                    if ident is None else "") + ": " + "; ".join(weak) + ".", ""]
    lines += ["Collapse quality (model-free, on the fitted points grouped by phi):", "",
              f"* Houdayer-Hartmann S = {num(quality['houdayer_hartmann'], 4)} ({quality['n_overlap_hh']} overlapping points; "
              "about 1 for a perfect collapse with correct error bars)",
              f"* Bhattacharjee-Seno P = {num(quality['bhattacharjee_seno'], 4)} (mean distance between curves in ln F, "
              f"{quality['n_overlap_bs']} pairs; 0 is perfect)"]
    return lines


def _cardy_section(cardy) -> list[str]:
    s = cardy.summary()
    d = cardy.delta_vs_x_c.dropna(subset=["delta"])
    lines = ["## Cardy analysis", "",
             f"H = x^2 F against xi = |1/x - 1/x_c| with x_c = {num(cardy.x_c, 4)} ({s['n_points']} points, "
             f"{s['n_above_x_c']} beyond x_c):", "",
             _table(["power law", "exponent", "stderr", "xi range", "points"], [
                 ["far from x_c (expected 2)", num(-cardy.far.slope, 4), num(cardy.far.slope_stderr, 2),
                  f"{num(cardy.far.xi_range[0], 3)} – {num(cardy.far.xi_range[1], 3)}", cardy.far.n_points],
                 ["near x_c (delta)", num(cardy.delta, 4), num(cardy.delta_stderr, 2),
                  f"{num(cardy.near.xi_range[0], 3)} – {num(cardy.near.xi_range[1], 3)}", cardy.near.n_points]]), ""]
    below = np.isfinite(cardy.xi) & ~cardy.above_x_c & (cardy.xi > 0)
    if below.any():
        closest = int(np.argmin(np.where(below, cardy.xi, np.inf)))
        lines.append(f"* Closest point to x_c: x = {num(cardy.x[closest], 4)}, xi = {num(cardy.xi[closest], 3)} "
                     "(the near-x_c power law is that of frictional jamming only where xi << 1)")
    if cardy.delta_note:
        lines.append(f"* delta is not determined: {cardy.delta_note}")
    if "collapse_delta" in s:
        verdict = s.get("collapse_delta_verdict")
        lines.append(f"* delta of the collapse fit: {num(s['collapse_delta'], 4)}"
                     + (f" (verdict: {verdict.replace('_', ' ')})" if verdict else ""))
    if len(d):
        lines.append(f"* delta refitted for x_c from {num(d['x_c'].min(), 4)} to {num(d['x_c'].max(), 4)}: "
                     f"{num(d['delta'].min(), 3)} ... {num(d['delta'].max(), 3)} (how sensitive delta is to x_c)")
    return lines


def _phase_section(diagram, level: str, x_max: float | None = None) -> list[str]:
    fractions = diagram.fractions()
    phi_J = diagram.lines["phi_J"].values[:, -1]

    def band_95(band: xr.DataArray) -> tuple[float, float]:    # the 2.5 and 97.5 % quantiles of a band
        lo, hi = (float(band.sel(quantile=q, method="nearest")) for q in (0.025, 0.975))
        return lo, hi

    def band_of(k: int) -> str:          # phi_J at the largest stress over the fit's ensemble (95 %)
        if "phi_J_band" not in diagram.lines:
            return "—"
        lo, hi = band_95(diagram.lines["phi_J_band"][:, k, -1])    # (quantile, level, stress)
        return f"{num(lo, 4)}-{num(hi, 4)}" if np.isfinite(lo) and np.isfinite(hi) else "not determined"

    rows = [[num(sa, 4), num(pj, 4), band_of(k)] + [num(fractions.loc[sa, c], 3) for c in fractions.columns]
            for k, (sa, pj) in enumerate(zip(diagram.sigma_a_star, phi_J))]
    top = num(diagram.stress.max(), 3)
    mu = f"phi_mu = phi_J(sigma* -> inf, {level} = 0) = {num(diagram.phi_mu, 4)}"
    if "phi_mu_band" in diagram.lines:
        lo, hi = band_95(diagram.lines["phi_mu_band"])
        mu += (f" (95 % of the fit's ensemble: {num(lo, 4)}-{num(hi, 4)})" if np.isfinite(lo) and np.isfinite(hi) else
               " (not determined: fewer than 95 % of the fit's ensemble reach x_c)")
    reach = ""
    if x_max is not None and np.isfinite(x_max) and x_max < 0.9 * diagram.x_c:
        reach = (f" The data reach x = {num(x_max, 3)} at most (x_c = {num(diagram.x_c, 4)}): phi_mu and phi_J at large "
                 "stress are extrapolations of the fitted form beyond the data, and the band holds only the fit's own "
                 "spread, not the error of that extrapolation.")
    return ["## Phase diagrams", "",
            f"phi0 = {num(diagram.phi0, 4)}, {mu}, "
            f"x_c = {num(diagram.x_c, 4)}. {diagram.crossover_note}; {diagram.anisotropy_note}.{reach}", "",
            _table([level, f"phi_J at sigma* = {top}", "95 % of the ensemble"] + [f"share: {c}" for c in fractions.columns],
                   rows)]


_CROSSOVER_NAMES = {"ramaswamy": "the Ramaswamy crossover", "asymptote": "the near-x_c asymptote",
                    "wyart_cates": "the Wyart-Cates form"}


def _assumed_forms(model, level: str) -> str:
    """The forms the fit used, in words, from the fit's own pieces (the perturbation named as the data name it)."""
    pieces = model.pieces
    crossover = f"{_CROSSOVER_NAMES.get(model.crossover, model.crossover)} ({pieces['crossover'].formula})"
    if model.anisotropy == "per_phi":
        anisotropy = "C(phi) free per volume fraction (no parametric form" + (
            f"; smoothness penalty lambda = {num(model.smoothness)})" if model.smoothness > 0 else ")")
    else:
        anisotropy = pieces["anisotropy"].formula
    if model.perturbation is None:
        perturbation = "no perturbation fitted (g = 1)"
    else:
        perturbation = pieces["perturbation"].formula_for(level)
    return f"{crossover}; {anisotropy}; {pieces['onset'].formula}; {perturbation}"


def report_markdown(*, fit, quality, cardy, diagram, flow, data_label, figures, files, base: Path, notes,
                    run=None, run_label=None) -> str:
    """The text of ``report.md``: data, fit table, quality, Cardy, phase diagrams, figures, assumptions.

    The perturbation is named as the set names it (:func:`data_schema.perturbation_label`:
    sigma_a*, osp_rate, ...) in every line the report writes; the notes keep their own words.
    """
    from datetime import datetime, timezone

    base = Path(base)
    level = perturbation_label(flow, default="sigma_a*")
    lines = ["# scalingrheo report", "",
             f"Made {datetime.now(timezone.utc).isoformat(timespec='seconds')} by `scalingrheo demo` "
             "(scalingrheo.report.make_report). Every number below is computed from the data by the fit, the Cardy "
             "analysis and the phase-diagram calculation.", ""]
    lines += _data_section(flow, data_label) + [""]
    truth = synthetic_truth(flow, fit)
    lines += _fit_section(fit, quality, level, truth) + [""]
    if truth:
        lines += ["The last column holds the parameters the synthetic data were made from (the file's provenance), "
                  "for comparison; they did not enter the fit.", ""]
    lines += _cardy_section(cardy) + [""]
    finite_x = np.asarray(cardy.x, float)[np.isfinite(cardy.x)]
    lines += _phase_section(diagram, level, float(finite_x.max()) if finite_x.size else None) + [""]
    lines += ["## Figures", ""]
    for path in figures:
        stem = Path(path).stem
        caption = FIGURE_CAPTIONS.get(stem, stem).format(P=level)
        if stem == "force_chains" and run is not None:
            caption += f" (run {run_label or run.attrs.get('code_version', '')}: phi = {num(run.attrs['phi'], 4)}, N = {run.attrs['N']})"
        lines += [f"### {caption}", "", f"![{caption}]({Path(path).relative_to(base).as_posix()})", ""]
    lines += ["## What was assumed", "",
              f"* The scaling form of docs/model.md section 4 as fitted: {_assumed_forms(fit.model, level)}.",
              "* The gauge x_c = 1: C and x are reported relative to the critical scaling variable (multiply by the "
              "paper's x_c to compare with its C = 7.51 phi - 2.85).",
              f"* The selection: invalid and jammed points left out; along each {_scan_kind(level)} scan only the branch where "
              "eta_r stays constant or falls (Selection(), 5 % tolerance).",
              f"* Phase diagrams: {diagram.anisotropy_note}; {diagram.crossover_note}.",
              "* Errors: from the covariance of the least-squares fit"
              + (", and from a bootstrap over whole phi curves" if fit.stderr_bootstrap else "") + "."]
    if notes:
        lines += ["", "## Notes", ""] + [f"* {n}" for n in notes]
    lines += ["", "## Files", ""] + [f"* `{Path(p).relative_to(base).as_posix()}`" for p in files]
    return "\n".join(lines) + "\n"
