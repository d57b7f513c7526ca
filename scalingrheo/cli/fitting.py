"""``scalingrheo fit``, ``scalingrheo cardy`` and ``scalingrheo phase-diagram``.

* ``fit DATA.nc -o FIT.nc``: fit the scaling collapse to a flow-curve set; print the parameter
  table and the collapse quality; write FIT.nc (collapse_result), FIT.csv and FIT.json, and the
  figures (collapse, C, f, g, flow curves).
* ``cardy FIT.nc -o DIR``: the Cardy analysis of a fit (figure, exponents, delta(x_c)).
* ``phase-diagram FIT.nc --sigma-a 0 150 -o DIR`` (or ``--paper``): regions and lines of the
  sigma*-phi diagram (figure, netCDF, CSV).

Every file is written atomically. Numbers in JSON are plain floats, with null for NaN (not
estimated) and the strings "inf"/"-inf" for open bounds.
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

from scalingrheo.cli import options

PAPER_PHI0 = 0.64
PAPER_PHI_MU = 0.58
PAPER_DELTA = 1.48

#: The form names of scalingrheo.models (CROSSOVERS, ANISOTROPIES, PERTURBATIONS), written out so that building
#: the parser imports no numerical library; tests/test_bad_inputs.py checks they agree. ``additive_user`` needs a
#: Python function and is reachable from Python only.
CROSSOVER_FORMS = ("ramaswamy", "asymptote", "wyart_cates")
ANISOTROPY_FORMS = ("per_phi", "linear", "quadratic", "logistic")
PERTURBATION_FORMS = ("stretched_exp", "onset_shift", "additive_power", "additive_voltage", "onset_per_level")


def register(sub: argparse._SubParsersAction) -> None:
    f = sub.add_parser("fit", help="fit the scaling collapse to a flow-curve set",
                       description="Fit eta_r (phi0 - phi)^2 = F(f C g/(phi0 - phi)) to a flow_curves dataset.")
    f.add_argument("data", help="flow_curves dataset (.nc)")
    f.add_argument("-o", "--output", required=True, help="collapse_result to write (.nc); FIT.csv and FIT.json go beside it")
    f.add_argument("--crossover", default="ramaswamy", choices=CROSSOVER_FORMS,
                   help="crossover function F(x) (default ramaswamy)")
    f.add_argument("--anisotropy", default="per_phi", choices=ANISOTROPY_FORMS,
                   help="form of C(phi) (default per_phi: one value per volume fraction)")
    f.add_argument("--smoothness", type=options.non_negative, default=None, metavar="LAMBDA",
                   help="with --anisotropy per_phi: penalty LAMBDA x (second difference of ln C) (default none)")
    f.add_argument("--perturbation", default="auto", choices=("auto", "none", *PERTURBATION_FORMS),
                   help="perturbation form: a factor g (stretched_exp), an onset shift (onset_shift, additive_power, "
                        "additive_voltage: sigma0 + s_a P^2) or a free onset per level (onset_per_level) "
                        "(default auto: stretched_exp if the data have a non-zero perturbation)")
    f.add_argument("--floor", type=options.number(low=0.0, high=1.0), default=0.0, metavar="REL",
                   help="relative error floor added in quadrature to every point's error, e.g. 0.02 (default 0)")
    f.add_argument("--phi-err", type=options.number(low=0.0, high=0.5), default=None, metavar="DPHI", dest="phi_err",
                   help="uncertainty of every volume fraction (default the data's phi_err, else 0)")
    f.add_argument("--ignore-errors", action="store_true",
                   help="ignore the data's own viscosity error bars (then only --floor and --phi-err weight the points)")
    f.add_argument("--absolute-errors", action="store_true",
                   help="take the error bars as absolute: the covariance and profile intervals are not scaled by the "
                        "reduced chi-square")
    f.add_argument("--exclude", action="append", default=[], metavar="RULE",
                   help="leave out points, e.g. --exclude phi=0.5 or --exclude 'sigma_max=0.02,phi=0.56' "
                        "(keys combine with AND; NAME, NAME_min, NAME_max, index; repeatable)")
    f.add_argument("--use-invalid", action="store_true", help="also fit points flagged valid = False (not the shear-jammed ones)")
    f.add_argument("--keep-rising-branch", action="store_true",
                   help="keep the points of a perturbation scan after its viscosity minimum (default: left out)")
    f.add_argument("--min-points", type=options.integer(1), default=1, metavar="N",
                   help="drop volume fractions with fewer than N selected points (default 1)")
    f.add_argument("--fix", action="extend", nargs="+", default=[], metavar="NAME=VALUE", help="hold parameters fixed, e.g. --fix w=1 delta=1.48")
    f.add_argument("--initial", action="extend", nargs="+", default=[], metavar="NAME=VALUE", help="starting values, e.g. --initial phi0=0.64")
    f.add_argument("--bound", action="extend", nargs="+", default=[], metavar="NAME=LO:HI",
                   help="bounds, e.g. --bound delta=1:3 phi0=0.6:inf")
    f.add_argument("--bootstrap", type=options.integer(0), default=0, metavar="N", help="bootstrap replicates over phi curves (default 0)")
    f.add_argument("--mcmc", type=_mcmc_steps, default=0, metavar="N|auto",
                   help="emcee chain: 'auto' runs until converged (50 autocorrelation times, at most 20000 steps) with the "
                        "parameters the data do not determine held at the best fit; N: that many steps (default 0: none)")
    f.add_argument("--workflow", default="staged", choices=("staged", "joint"),
                   help="staged (default): phi0 and F0 from the lowest stresses, then the onset, then C and the crossover, "
                        "then a joint polish; joint: every parameter free at once")
    f.add_argument("--starts", type=options.integer(0), default=4, metavar="N",
                   help="extra spread starting points of the multistart search (default 4; 0 also switches the screening search off)")
    f.add_argument("--calibrate", type=options.integer(0), default=0, metavar="K",
                   help="calibrate the profile levels of the determined shared parameters by K parametric-bootstrap "
                        "replicates of the profile statistic, each refitted from the fit's own starts too; a level never "
                        "goes below the standard one; at least 100 for a stable 95 %% level; default 0: chi-square(1) "
                        "or F(1, n - p) levels)")
    f.add_argument("--no-identify", action="store_true",
                   help="skip the profiles, multistart and verdicts (faster; intervals and verdicts are then not assessed)")
    f.add_argument("--loss", default="linear", choices=("linear", "soft_l1", "huber", "cauchy"), help="least-squares loss")
    f.add_argument("--seed", type=options.integer(0), default=0, help="seed of bootstrap and MCMC")
    f.add_argument("--x-c", type=options.positive, default=None, dest="x_c",
                   help="report in the gauge where the critical scaling variable is X_C (default 1)")
    f.add_argument("--figures", default=None, metavar="DIR", help="directory for figures (default FIT_figures beside FIT.nc)")
    f.add_argument("--no-figures", action="store_true", help="do not draw figures")
    f.set_defaults(func=run_fit)

    c = sub.add_parser("cardy", help="Cardy analysis of a collapse fit",
                       description="H = x^2 F against |1/x - 1/x_c|: power laws far from and near x_c, local slopes, delta(x_c).")
    c.add_argument("fit", help="collapse_result (.nc)")
    c.add_argument("-o", "--output", default=".", metavar="DIR", help="output directory (default .)")
    c.add_argument("--xc-range", type=options.positive, nargs=2, metavar=("LO", "HI"), default=None,
                   help="range of assumed x_c for delta(x_c), in the reported gauge (default x_c (1 +- 0.05))")
    c.add_argument("--n-xc", type=options.integer(2), default=41, help="number of x_c values (default 41)")
    c.add_argument("--near", type=options.positive, nargs=2, metavar=("LO", "HI"), default=None,
                   help="xi range of the near-x_c power law (default the smallest decade of the data)")
    c.add_argument("--far", type=options.positive, nargs=2, metavar=("LO", "HI"), default=None,
                   help="xi range of the far power law (default the largest decade within 8 decades of x_c)")
    c.add_argument("--x-c", type=options.positive, default=None, dest="x_c", help="gauge to report in (default the fit's x_c)")
    c.add_argument("--all-points", action="store_true", help="also use points the fit left out")
    c.set_defaults(func=run_cardy)

    p = sub.add_parser("phase-diagram", help="sigma*-phi phase diagram from a collapse fit or the paper's functions",
                       description="Regions (isotropic jamming, shear jamming, DST, continuous) and the lines phi_J and "
                                   "phi_DST on a (sigma*, phi) grid.")
    p.add_argument("fit", nargs="?", help="collapse_result (.nc); omit with --paper")
    p.add_argument("--paper", action="store_true",
                   help="use the paper's fitted functions (sigma0 = 0.25, beta = 1, sigma_a0 = 125, alpha = 3.2, "
                        "C = 7.51 phi - 2.85, delta = 1.48) with the assumed phi0 and x_c below")
    p.add_argument("--phi0", type=options.fraction, default=PAPER_PHI0, help=f"with --paper: assumed phi0 (default {PAPER_PHI0})")
    p.add_argument("--phi-mu", type=options.fraction, default=PAPER_PHI_MU,
                   help=f"with --paper: x_c is chosen so that phi_J(inf, 0) = PHI_MU (default {PAPER_PHI_MU})")
    p.add_argument("--x-c", type=options.positive, default=None, dest="x_c",
                   help="with --paper: x_c in the paper's normalization (overrides --phi-mu)")
    p.add_argument("--delta", type=options.positive, default=PAPER_DELTA, help=f"with --paper: exponent delta (default {PAPER_DELTA})")
    p.add_argument("--sigma-a", type=options.non_negative, nargs="+", default=[0.0], metavar="SIGMA_A",
                   help="active stress(es) sigma_a*, one diagram each (default 0)")
    p.add_argument("-o", "--output", default=".", metavar="DIR", help="output directory (default .)")
    p.add_argument("--grid", type=options.integer(2), default=400, help="grid points per axis (default 400)")
    p.add_argument("--phi-range", type=options.fraction, nargs=2, metavar=("LO", "HI"), default=None,
                   help="volume-fraction axis (default phi_mu - 0.08 ... phi0 + 0.02)")
    p.add_argument("--sigma-range", type=options.positive, nargs=2, metavar=("LO", "HI"), default=None,
                   help="sigma* axis (default sigma0 x [1e-2, 1e3])")
    p.add_argument("--name", default="phase_diagram", help="stem of the output files (default phase_diagram)")
    p.add_argument("--figure-only", action="store_true", help="write only the combined PNG (no per-level PNGs, netCDF, CSV, JSON)")
    p.set_defaults(func=run_phase_diagram)


# --------------------------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------------------------
def _assignments(items: list[str], option: str) -> dict[str, str]:
    out, bad = {}, []
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            bad.append(item)
            continue
        out[name.strip()] = value.strip()
    if bad:
        raise ValueError(f"{option} expects NAME=VALUE, got {', '.join(repr(b) for b in bad)}")
    return out


def _floats(items: list[str], option: str) -> dict[str, float]:
    out = {}
    for name, value in _assignments(items, option).items():
        try:
            out[name] = float(value)
        except ValueError:
            raise ValueError(f"{option} {name}={value}: {value!r} is not a number") from None
    return out


def _bounds(items: list[str]) -> dict[str, tuple[float, float]]:
    out = {}
    for name, value in _assignments(items, "--bound").items():
        lo, sep, hi = value.partition(":")
        try:
            bounds = (float(lo) if lo.strip() else -math.inf, float(hi) if hi.strip() else math.inf)
        except ValueError:
            raise ValueError(f"--bound {name}={value}: expected LO:HI with numbers (or empty/inf for open ends)") from None
        if not sep or not bounds[0] < bounds[1]:
            raise ValueError(f"--bound {name}={value}: expected LO:HI with LO < HI")
        out[name] = bounds
    return out


# --------------------------------------------------------------------------------------------
# fit
# --------------------------------------------------------------------------------------------
def left_out_line(fit) -> str:
    """How many points were fitted, and how many were left out and why (``scalingrheo fit`` prints it)."""
    from scalingrheo.results import point_counts

    counts = point_counts(fit)
    said = ", ".join(f"{n} {r}" for r, n in counts["left_out"].items())
    left = sum(counts["left_out"].values())
    return (f"points: {counts['in_data']} in the data, {counts['fitted']} fitted"
            + (f", {left} left out ({said})" if left else ", none left out"))


def _mcmc_steps(text: str):
    """``--mcmc``: ``auto`` (run until converged) or a number of steps >= 0."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is neither auto nor an integer (expected auto or an integer >= 0)") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text} is out of range (expected auto or an integer >= 0)")
    return value


def _precision_text(entry: dict, interval: tuple) -> str:
    """'factor 13.6' (positive parameters: upper/lower of the 95 % interval) or 'width 0.3 x value'; '' when open."""
    if entry.get("value") is None:
        return ""
    if entry["measure"] == "decades":
        return f"factor {interval[1] / interval[0]:.3g}"
    return f"width {entry['value']:.2g} x |value|"


def parameter_lines(fit) -> str:
    """The short parameter table that ``scalingrheo fit`` prints: value, 95 % interval, verdict."""
    rows = []
    width = max(len(n) for n in fit.parameter_names)
    ident = fit.identifiability
    for n in fit.parameter_names:
        value = f"{fit.params[n]:.6g}"
        if not fit.vary[n]:
            rows.append(f"  {n:{width}s}  {value:>12s}  fixed")
            continue
        if ident is None:
            err = fit.stderr[n]
            rows.append(f"  {n:{width}s}  {value:>12s}  +- {err:.2g} (covariance; not assessed)")
            continue
        lo, hi = ident.interval_95[n]
        interval = f"[{'-' if lo is None else f'{lo:.4g}'}, {'-' if hi is None else f'{hi:.4g}'}]"
        prec = ident.precision.get(n, {})
        loose = " LOOSELY: only an order of magnitude" if prec.get("loose") and ident.verdicts[n] == "determined" else ""
        rows.append(f"  {n:{width}s}  {value:>12s}  95 % {interval:24s} {_precision_text(prec, (lo, hi)):14s} "
                    f"{ident.verdicts[n].replace('_', ' ')}" + ("" if ident.method[n] == "profile" else f" ({ident.method[n]})")
                    + loose)
    header = (f"  {'parameter':{width}s}  {'value':>12s}  95 % interval (profile; '-': not bounded by the data), "
              "its precision (upper/lower) and verdict")
    for label, entry in (ident.derived if ident is not None else {}).items():
        lo, hi = entry["interval_95"]
        interval = f"[{'-' if lo is None else f'{lo:.4g}'}, {'-' if hi is None else f'{hi:.4g}'}]"
        rows.append(f"  {label} = {entry['value']:.6g} ({entry['definition']}): 95 % {interval} "
                    f"{entry['verdict'].replace('_', ' ')}")
    return "\n".join([header, *rows])


def calibration_lines(ident) -> str:
    """The calibrated levels that ``scalingrheo fit --calibrate K`` used, one line per parameter."""
    cal = ident.calibration
    lines = [f"calibrated levels ({cal.used} of {cal.replicates} parametric-bootstrap replicates, each refitted from "
             f"the generating values and the fit's {cal.starts} other starts; standard levels "
             f"68 % {cal.default_levels['68']:.3g}, 95 % {cal.default_levels['95']:.3g}):"]
    for n, lv in cal.levels.items():
        lo, hi = cal.levels_95_range[n]
        lines.append(f"  {n}: 68 % rise {lv['68']:.3g}, 95 % rise {lv['95']:.3g} (uncertain within {lo:.3g}-{hi:.3g})")
    return "\n".join(lines)


def mcmc_lines(info: dict) -> str:
    """What the MCMC chain sampled, held and assumed, and whether it converged: plain sentences."""
    lines = [f"MCMC: sampled {', '.join(info['parameters'])} ({info['walkers']} walkers x {info['steps']} steps, "
             f"burn-in {info['burn']}, acceptance {info['acceptance']:.2f})."]
    if info.get("held_reason"):
        lines.append(f"MCMC: {info['held_reason']}.")
    lines.append(f"MCMC prior: {info['prior']}.")
    lines.append(info["verdict"])
    return "\n".join(lines)


def _rules(items: list[str]) -> list[dict]:
    """``--exclude 'phi=0.56,sigma_max=0.02'`` -> [{"phi": 0.56, "sigma_max": 0.02}]; ``index=3;7`` for indices."""
    rules = []
    for text in items:
        rule = {}
        for part in text.split(","):
            name, sep, value = part.partition("=")
            name = name.strip()
            if not sep or not name or not value.strip():
                raise ValueError(f"--exclude {text!r}: expected NAME=VALUE[,NAME=VALUE...], e.g. phi=0.5 or sigma_max=0.02")
            try:
                rule[name] = [int(v) for v in value.split(";")] if name == "index" else float(value)
            except ValueError:
                raise ValueError(f"--exclude {text!r}: {value.strip()!r} is not a number") from None
        rules.append(rule)
    return rules


def run_fit(args: argparse.Namespace) -> int:
    import numpy as np

    from data_schema import read_dataset
    from scalingrheo.collapse import ErrorModel, fit_collapse
    from scalingrheo.identifiability import coverage_sentence
    from scalingrheo.results import fit_figures, write_fit_files
    from scalingrheo.selection import Selection

    flow = read_dataset(args.data, "flow_curves")
    selection = Selection(use_invalid=args.use_invalid, monotone_branch=not args.keep_rising_branch,
                          exclude=_rules(args.exclude), min_points_per_curve=args.min_points)
    error_model = ErrorModel(floor=args.floor, dphi=args.phi_err, use_measurement=not args.ignore_errors,
                             scale_covar=not args.absolute_errors)
    if args.smoothness is not None and args.anisotropy != "per_phi":
        raise ValueError("--smoothness applies to --anisotropy per_phi only")
    fixed = _floats(args.fix, "--fix")
    initial = _floats(args.initial, "--initial")
    bounds = _bounds(args.bound)
    perturbation = None if args.perturbation == "none" else args.perturbation
    out = Path(args.output)
    # a FIT.json from an earlier run must not sit beside a new FIT.nc: remove it before fitting
    out.with_suffix(".json").unlink(missing_ok=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = fit_collapse(flow, crossover=args.crossover, anisotropy=args.anisotropy, perturbation=perturbation,
                           initial=initial or None, fixed=fixed or None, bounds=bounds or None, loss=args.loss,
                           selection=selection, error_model=error_model, smoothness=args.smoothness or 0.0,
                           bootstrap=args.bootstrap, mcmc=True if args.mcmc == "auto" else args.mcmc, seed=args.seed,
                           workflow=args.workflow,
                           identify=not args.no_identify, starts=args.starts, calibrate=args.calibrate,
                           progress=bool(args.bootstrap or args.mcmc), x_c_report=args.x_c)
    result, quality, written = write_fit_files(fit, out, str(args.data), x_c=args.x_c)
    print(f"collapse fit of {args.data}: {fit.model.crossover} crossover, {fit.model.anisotropy} C, "
          f"perturbation {fit.model.perturbation}; {int(fit.mask.sum())} points, {fit.n_varys} free parameters; "
          f"workflow {fit.workflow}")
    print(left_out_line(fit))
    print(parameter_lines(fit))
    print("(values in the x_c = 1 gauge" + (f"; intervals: {fit.identifiability.scale_note})" if fit.identifiability else ")"))
    if fit.identifiability is not None:
        print(coverage_sentence(fit.identifiability))
    if args.x_c is not None:
        gauge = fit.parameters_in_gauge(args.x_c)
        changed = [n for n in fit.parameter_names if not np.isclose(gauge[n], fit.params[n], rtol=0, atol=0)]
        print(f"in the x_c = {args.x_c:g} gauge: " + ", ".join(f"{n} = {gauge[n]:.6g}" for n in changed))
    print(f"chi-square {fit.chisqr:.4g}, reduced {fit.redchi:.4g}, AIC {fit.aic:.4g}, BIC {fit.bic:.4g}, success {fit.success}")
    if fit.identifiability is not None:
        ident = fit.identifiability
        print(f"minima within chi-square {ident.margin:.3g} of the best: {len(ident.minima)}")
        if ident.calibration is not None:
            print(calibration_lines(ident))
        print("stiffest and sloppiest combinations (eigenvalues of J^T J in log-parameters):")
        for row in ident.sloppy.itertuples():
            print(f"  {row.kind:6s} {row.eigenvalue:10.3g}  {row.combination}")
    if fit.mcmc_info:
        print(mcmc_lines(fit.mcmc_info))
    # the fit's own warnings (plain sentences), once each; numerical RuntimeWarnings of the libraries are not for users
    said = []
    for w in caught:
        if issubclass(w.category, UserWarning) and str(w.message) not in said:
            said.append(str(w.message))
            print(f"warning: {w.message}", file=sys.stderr)
    print("collapse quality:")
    for key, value in quality.items():
        print(f"  {key}: {value}")
    if not args.no_figures:
        written += fit_figures(result, Path(args.figures) if args.figures else out.parent / f"{out.stem}_figures", data=flow)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


# --------------------------------------------------------------------------------------------
# cardy
# --------------------------------------------------------------------------------------------
def run_cardy(args: argparse.Namespace) -> int:
    from data_schema import read_dataset
    from scalingrheo import plotting
    from scalingrheo.cardy import cardy_analysis
    from scalingrheo.results import cardy_figure, close_figure, write_cardy_files

    result = read_dataset(args.fit, "collapse_result")
    cardy = cardy_analysis(result, x_c=args.x_c, selected_only=not args.all_points,
                           near=tuple(args.near) if args.near else None, far=tuple(args.far) if args.far else None,
                           x_c_range=tuple(args.xc_range) if args.xc_range else None, n_x_c=args.n_xc)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    fig = cardy_figure(cardy)
    written = [plotting.save_figure(fig, out / "cardy.png")]
    close_figure(fig)
    written += write_cardy_files(cardy, out, str(args.fit))
    summary = cardy.summary()
    print(f"Cardy analysis of {args.fit} (x_c = {cardy.x_c:.6g}, {summary['n_points']} points, "
          f"{summary['n_above_x_c']} beyond x_c):")
    for which, fit in (("far", cardy.far), ("near", cardy.near)):
        print(f"  {which:4s}: slope {fit.slope:.4f} +- {fit.slope_stderr:.2g} over xi in "
              f"[{fit.xi_range[0]:.3g}, {fit.xi_range[1]:.3g}] ({fit.n_points} points"
              f"{', automatic range' if fit.automatic else ''})")
    collapse_delta = ""
    if "collapse_delta" in summary:
        verdict = summary.get("collapse_delta_verdict")
        collapse_delta = f" (collapse fit: {summary['collapse_delta']:.4f}" + (f", {verdict.replace('_', ' ')})" if verdict else ")")
    if cardy.delta_note:
        print(f"  delta not determined: {cardy.delta_note}{collapse_delta}")
    else:
        print(f"  delta = {cardy.delta:.4f} +- {cardy.delta_stderr:.2g}{collapse_delta}")
    d = cardy.delta_vs_x_c.dropna(subset=["delta"])
    if len(d):
        print(f"  delta(x_c) over x_c in [{d['x_c'].min():.4g}, {d['x_c'].max():.4g}]: "
              f"{d['delta'].min():.3f} ... {d['delta'].max():.3f}")
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


# --------------------------------------------------------------------------------------------
# phase diagram
# --------------------------------------------------------------------------------------------
def run_phase_diagram(args: argparse.Namespace) -> int:
    from data_schema import read_dataset
    from scalingrheo import plotting
    from scalingrheo.phase import paper_model, phase_diagram
    from scalingrheo.results import close_figure, write_phase_files

    if args.paper == bool(args.fit):
        raise ValueError("give either a collapse_result file or --paper (not both, not neither)")
    if args.paper:
        model, params, x_c = paper_model(phi0=args.phi0, phi_mu=args.phi_mu, x_c=args.x_c, delta=args.delta)
        how = f"x_c = {x_c:.4g} given" if args.x_c is not None else f"x_c chosen so that φμ = {args.phi_mu:g}"
        assumed = f"paper's f, g, C and δ = {args.delta:g};\nassumed: φ0 = {args.phi0:g}, {how}"
        source = (model, params)
        title = "phase diagram from the paper's fitted functions (phi0 and x_c assumed)"
        origin = "paper (Bhowmik & Ness) functions with assumed phi0 and x_c"
    else:
        source = read_dataset(args.fit, "collapse_result")
        assumed = ""
        title = f"phase diagram from the collapse fit {Path(args.fit).name}"
        origin = str(args.fit)
    diagram = phase_diagram(source, args.sigma_a, grid=args.grid,
                            phi_range=tuple(args.phi_range) if args.phi_range else None,
                            sigma_star_range=tuple(args.sigma_range) if args.sigma_range else None,
                            x_c=args.x_c if args.paper else None, assumed=assumed)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    fig = plotting.plot_phase_diagrams(diagram, suptitle=title)
    written = [plotting.save_figure(fig, out / f"{args.name}.png")]
    close_figure(fig)
    if len(diagram.sigma_a_star) > 1 and not args.figure_only:  # and one figure per level, for slides
        for sa in diagram.sigma_a_star:
            ax = diagram.plot(sigma_a_star=sa)
            ax.figure.suptitle(title, fontsize="small")
            written.append(plotting.save_figure(ax.figure, out / f"{args.name}_sigma_a_{sa:g}.png"))
            close_figure(ax.figure)
    fractions = diagram.fractions()
    if not args.figure_only:
        written += write_phase_files(diagram, out, args.name, origin, assumed)
    print(f"phase diagram ({origin}): phi0 = {diagram.phi0:.4g}, phi_mu = {diagram.phi_mu:.4g}, x_c = {diagram.x_c:.4g}")
    if assumed:
        print("  " + assumed.replace("\n", " "))
    print("  share of the grid per region:")
    print(fractions.to_string(float_format="{:.3f}".format))
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
