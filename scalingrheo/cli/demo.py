"""``scalingrheo demo [DATA] [-o DIR]``: from a flow-curve set to the paper's figures and a report.

Without DATA the flow-curve set shipped with the package is used (simulator output with
orthogonal-superposition scans; ``--activity``: the shipped simulator set with activity scans;
``--synthetic``: the shipped set made from the paper's fitted functions). The command fits the
collapse, prints the parameter table with errors and the collapse quality, runs the Cardy
analysis, computes the phase diagrams at two perturbation levels and writes figures, result files
and ``report.md`` into DIR (see :func:`scalingrheo.report.make_report`).
"""

from __future__ import annotations

import argparse
import time

from scalingrheo.cli import options

# scalingrheo.report.DEFAULT_BOOTSTRAP and DEFAULT_GRID, written out so that building the parser
# imports no numerical library (tests/test_bad_inputs.py checks that they agree)
DEFAULT_BOOTSTRAP = 100
DEFAULT_GRID = 300


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="fit, analyse and draw a flow-curve set (default: the shipped data); write a report",
                       description="The whole story on one data set: collapse fit with errors, collapse quality, Cardy "
                                   "analysis, phase diagrams at two activities, the paper's figures and report.md.")
    p.add_argument("data", nargs="?", default=None,
                   help="flow_curves dataset (.nc); default the set shipped with scalingrheo, made by its simulator "
                        "(see scalingrheo/data/README.md)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--synthetic", action="store_true",
                       help="use the shipped SYNTHETIC set (the paper's fitted functions with noise) instead: the report "
                            "then compares the fit with the generating values")
    which.add_argument("--activity", action="store_true",
                       help="use the shipped simulator set with activity scans instead (they thicken in our "
                            "simulations, so the fit has no g; see scalingrheo/data/README.md)")
    p.add_argument("-o", "--output", default="scalingrheo_demo", metavar="DIR", help="output directory (default scalingrheo_demo)")
    p.add_argument("--bootstrap", type=options.integer(0), default=None, metavar="N",
                   help=f"bootstrap replicates over phi curves (default {DEFAULT_BOOTSTRAP}; 0 with --quick)")
    p.add_argument("--levels", "--sigma-a", dest="levels", type=options.non_negative, nargs="+", default=None,
                   metavar="LEVEL",
                   help="perturbation levels of the phase diagrams, in the data's perturbation units (sigma_a*, or the "
                        "OSP rate); default 0 and 150 for sigma_a*, else 0 and the largest level the fit used; only 0 "
                        "without a perturbation in the fit")
    p.add_argument("--run", default=None, metavar="RUN.nc",
                   help="run dataset with a configuration snapshot, for the force-chain picture (default with the shipped "
                        "data: the shipped snapshot run; with your DATA: none)")
    p.add_argument("--grid", type=options.integer(2), default=None, help=f"phase-diagram grid points per axis (default {DEFAULT_GRID}; 60 with --quick)")
    p.add_argument("--seed", type=options.integer(0), default=0, help="seed of the bootstrap (default 0)")
    p.add_argument("--quick", action="store_true", help="no bootstrap and a coarse phase-diagram grid (for tests and a first look)")
    p.add_argument("--quiet", action="store_true", help="print only the summary")
    p.set_defaults(func=run_demo)


def run_demo(args: argparse.Namespace) -> int:
    from scalingrheo.cli.fitting import parameter_lines
    from scalingrheo.data import load_flow_curves, load_run
    from data_schema import perturbation_label
    from scalingrheo.report import make_report, num

    start = time.perf_counter()
    shipped = "synthetic" if args.synthetic else "activity" if args.activity else "default"
    if args.data is not None and shipped != "default":
        raise ValueError(f"give DATA or --{shipped}, not both")
    flow, label = load_flow_curves(args.data, shipped=shipped)
    run, run_label = load_run(args.run) if (args.run or args.data is None) else (None, None)
    bootstrap = args.bootstrap if args.bootstrap is not None else (0 if args.quick else DEFAULT_BOOTSTRAP)
    grid = args.grid if args.grid is not None else (60 if args.quick else DEFAULT_GRID)
    report = make_report(flow, args.output, bootstrap=bootstrap, sigma_a_levels=args.levels, progress=not args.quiet,
                         run=run, data_label=label, run_label=run_label, grid=grid, seed=args.seed)
    fit = report.fit
    print(f"\ncollapse fit of {label}: {fit.model.crossover} crossover, {fit.model.anisotropy} C, perturbation "
          f"{fit.model.perturbation}; {fit.n_data} points, {fit.n_varys} free parameters (x_c = 1 gauge)")
    print(parameter_lines(fit))
    q = report.quality
    print(f"reduced chi-square {num(fit.redchi, 4)}; collapse quality: Houdayer-Hartmann S = {num(q['houdayer_hartmann'], 4)}, "
          f"Bhattacharjee-Seno P = {num(q['bhattacharjee_seno'], 4)}")
    c = report.cardy
    print(f"Cardy: far exponent {num(-c.far.slope, 4)} +- {num(c.far.slope_stderr, 2)}, delta = {num(c.delta, 4)} +- "
          f"{num(c.delta_stderr, 2)} (x_c = {num(c.x_c, 4)})")
    d = report.phase_diagram
    print(f"phase diagrams at {perturbation_label(flow, default='sigma_a*')} = {', '.join(num(s, 4) for s in d.sigma_a_star)}: phi0 = {num(d.phi0, 4)}, "
          f"phi_mu = {num(d.phi_mu, 4)}")
    for note in report.notes:
        print(f"note: {note}")
    print(f"wrote {report.report_path}, {len(report.figures)} figures in {report.report_path.parent / 'figures'} and "
          f"{len(report.files)} result files ({time.perf_counter() - start:.1f} s)")
    return 0
