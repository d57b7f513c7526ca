"""``scalingrheo compare DATA.nc --forms ...``: fit several forms of the model and compare them.

Each form is a spec of :func:`scalingrheo.comparison.parse_form`: bare form names or
``key=value`` pairs separated by commas, e.g.::

    scalingrheo compare data.nc --forms per_phi linear logistic "per_phi,smoothness=1"
    scalingrheo compare data.nc --forms stretched_exp additive_voltage onset_per_level --fix w=1

Without ``--forms`` the C(phi) forms are compared and, when the data have a non-zero
perturbation, the perturbation forms too. The table is printed and, with ``--csv``, written.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from scalingrheo.cli.fitting import _floats

#: C(phi) forms compared by default.
DEFAULT_ANISOTROPY_FORMS = ("per_phi", "linear", "quadratic", "logistic", "per_phi,smoothness=1")
#: Perturbation forms compared by default when the data have a perturbation.
DEFAULT_PERTURBATION_FORMS = ("stretched_exp", "onset_shift", "additive_power", "additive_voltage", "onset_per_level")


def register(sub: argparse._SubParsersAction) -> None:
    c = sub.add_parser("compare", help="fit several forms of the scaling model and compare them",
                       description="Fit each form to one flow-curve set; print parameters, chi-square, reduced "
                                   "chi-square, AIC, BIC and collapse quality per form.")
    c.add_argument("data", help="flow_curves dataset (.nc)")
    c.add_argument("--forms", nargs="+", default=None, metavar="FORM",
                   help="forms to fit, e.g. linear logistic 'per_phi,smoothness=1' additive_voltage "
                        "'anisotropy=linear,perturbation=onset_per_level' (default: the C forms, and the "
                        "perturbation forms if the data have a perturbation)")
    c.add_argument("--fix", action="extend", nargs="+", default=[], metavar="NAME=VALUE",
                   help="hold parameters fixed in every form that has them, e.g. --fix w=1")
    c.add_argument("--initial", action="extend", nargs="+", default=[], metavar="NAME=VALUE",
                   help="starting values, in every form that has the parameter")
    c.add_argument("--csv", default=None, metavar="OUT.csv", help="also write the table as CSV")
    c.set_defaults(func=run_compare)


def default_forms(flow) -> list[str]:
    """The forms compared when none are given: C(phi) forms, then perturbation forms if any."""
    forms = list(DEFAULT_ANISOTROPY_FORMS)
    pert = next((n for n in ("sigma_a_star", "perturbation") if n in flow), None)
    if pert is not None and bool((flow[pert].fillna(0) > 0).any()):
        forms += [f for f in DEFAULT_PERTURBATION_FORMS if f != "stretched_exp"]
    return forms


def run_compare(args: argparse.Namespace) -> int:
    import pandas as pd

    from data_schema import read_dataset
    from scalingrheo.comparison import compare_forms

    flow = read_dataset(args.data, "flow_curves")
    forms = args.forms or default_forms(flow)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        comparison = compare_forms(flow, forms, fixed=_floats(args.fix, "--fix") or None,
                                   initial=_floats(args.initial, "--initial") or None)
    for w in caught:     # plain lines, without a Python source location
        print(f"warning: {w.message}", file=sys.stderr)
    table = comparison.table
    shown = table.drop(columns=["identifiability"]) if not table["identifiability"].astype(bool).any() else table
    shown = shown.drop(columns=["note"]) if not shown["note"].fillna("").astype(bool).any() else shown
    with pd.option_context("display.width", 200, "display.max_columns", 20, "display.float_format", "{:.5g}".format):
        print(f"form comparison on {args.data} ({len(forms)} forms; chi-square of the data points, "
              "AIC/BIC = n ln(chi2/n) + 2k / k ln n: lower is better)")
        print(shown.to_string())
    if comparison.best is not None:
        print(f"lowest BIC: {comparison.best}")
    for label, row in table.iterrows():
        if row["note"]:
            print(f"not fitted: {label}: {row['note']}")
        elif not row["success"]:
            print(f"warning: the fit of {label} did not converge; its numbers are not a minimum")
    if args.csv:
        out = Path(args.csv)
        out.parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(out)
        print(f"wrote {out}")
    return 0
