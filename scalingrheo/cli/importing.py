"""``scalingrheo import {table,lammps,lfdem} FILE... -o OUT.nc``: real files to a flow-curve set.

Mappings are given as repeated ``--column QUANTITY=NAME`` and ``--unit QUANTITY=UNIT`` options.
Several files make one set (one point per table row, per LAMMPS log or per LF-DEM file).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import warnings
from pathlib import Path

from scalingrheo.cli import options
from scalingrheo.flags import HUGE_VISCOSITY


def _pairs(values: list[str] | None, option: str) -> dict[str, str]:
    out = {}
    for text in values or []:
        key, sep, value = text.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"{option} {text!r}: expected QUANTITY=VALUE, e.g. {option} stress='Shear Stress'")
        out[key.strip()] = value.strip()
    return out


def _phi_values(text: str):
    """``--phi 0.52`` or ``--phi 0.50,0.52,0.54`` (one per table of a multi-interval export)."""
    values = [options.fraction(v) for v in text.split(",")]
    return values[0] if len(values) == 1 else values


def _perturbation_values(text: str):
    """``--perturbation-values 0`` or ``--perturbation-values 0,10,20`` (one per table read)."""
    values = [options.non_negative(v) for v in text.split(",")]
    return values[0] if len(values) == 1 else values


def _intervals(text: str):
    """``--interval 2``, ``--interval 1,3`` or ``--interval all``."""
    if text.strip() == "all":
        return "all"
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a table number (from 1), a comma-separated list, or 'all'") from None
    return values[0] if len(values) == 1 else values


def _common(p: argparse.ArgumentParser, invalid_default: str) -> None:
    p.add_argument("files", nargs="+", metavar="FILE", help="files to import")
    p.add_argument("-o", "--output", required=True, metavar="OUT.nc", help="flow-curve set to write (netCDF)")
    p.add_argument("--column", action="append", metavar="QUANTITY=NAME", help="which column holds a quantity (repeatable)")
    p.add_argument("--origin", help="instrument or simulator name (default: detected)")
    p.add_argument("--invalid", choices=("error", "flag"), default=invalid_default,
                   help=f"meaningless viscosities: raise, or keep with valid=False (default {invalid_default})")
    p.add_argument("--huge", type=options.number(low=0.0, high=1e12, low_open=True, what="a viscosity in (0, 1e12]"), default=HUGE_VISCOSITY,
                   help=f"viscosity above which a point is meaningless (default {HUGE_VISCOSITY:g})")


def _steady(p: argparse.ArgumentParser) -> None:
    p.add_argument("--phi", type=options.fraction, help="volume fraction of every file")
    p.add_argument("--sigma-a-star", type=options.non_negative, help="dimensionless active stress of every file")
    p.add_argument("--discard", type=options.number(low=0.0, high=1.0, high_open=True), default=0.2,
                   help="fraction of rows dropped as transient, in [0, 1) (default 0.2)")
    p.add_argument("--discard-strain", type=options.non_negative, help="strain dropped as transient instead (needs a strain column)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("import", help="import rheometer tables, LAMMPS logs or LF-DEM output as a flow-curve set")
    kinds = p.add_subparsers(dest="kind", required=True, metavar="KIND")

    t = kinds.add_parser("table", help="CSV/TSV rheometer exports (long or wide layout)")
    _common(t, "error")
    t.add_argument("--unit", action="append", metavar="QUANTITY=UNIT", help="unit of a quantity, e.g. viscosity='mPa s' (repeatable)")
    t.add_argument("--layout", choices=("auto", "long", "wide"), default="auto")
    t.add_argument("--phi", type=_phi_values, metavar="PHI[,PHI...]",
                   help="volume fraction of a table without a phi column; one per table of a multi-interval export")
    t.add_argument("--interval", type=_intervals, metavar="K[,K...]|all",
                   help="which tables (measuring intervals, steps, actions) of an export to read, counted from 1")
    t.add_argument("--geometry-factor", metavar="FACTOR",
                   help="stresses and viscosities in rheometer units: real = FACTOR x reported, e.g. '(50/19)^3'")
    t.add_argument("--perturbation-name", help="named perturbation, e.g. osp_rate")
    t.add_argument("--perturbation-units", help="its unit, e.g. 1/s")
    t.add_argument("--perturbation-values", type=_perturbation_values, metavar="P[,P...]",
                   help="perturbation level of a table without such a column (needs --perturbation-name): one for "
                        "the file, or one per table read, e.g. the drive voltage of each measuring interval")
    t.add_argument("--delimiter", type=options.delimiter, help="cell separator (default: sniffed); 'tab' for a tab")
    t.add_argument("--decimal", choices=(".", ","), help="decimal separator (default: guessed)")
    t.add_argument("--thousands", help="thousands separator, e.g. ',' for 1,000.5 (default: none; such numbers are refused)")
    t.add_argument("--skip-rows", type=options.integer(0), help="lines before the header row (default: detected)")
    t.add_argument("--encoding", type=options.encoding, help="text encoding (default: from the byte-order mark, else UTF-8)")
    t.set_defaults(func=run_table)

    lm = kinds.add_parser("lammps", help="LAMMPS log files, one steady-state point each")
    _common(lm, "flag")
    _steady(lm)
    lm.add_argument("--phi-variable", help="name of the LAMMPS variable holding phi")
    lm.add_argument("--sigma-a-star-variable", help="name of the LAMMPS variable holding sigma_a_star")
    lm.set_defaults(func=run_lammps)

    lf = kinds.add_parser("lfdem", help="LF-DEM data_*.dat files, one steady-state point each")
    _common(lf, "flag")
    _steady(lf)
    lf.add_argument("--stress-scale", type=options.positive, help="factor from LF-DEM stress to sigma_star (default 1/(6 pi) in r units)")
    lf.set_defaults(func=run_lfdem)


def _write(ds, args: argparse.Namespace) -> int:
    from data_schema import write_dataset

    path = write_dataset(ds, args.output)
    valid = ds["valid"].values
    print(f"wrote {path}: {valid.size} points ({int(valid.sum())} valid) from {len(args.files)} file(s)")
    return 0


@contextlib.contextmanager
def _flag_report():
    from scalingrheo.importers import FlaggedPointsWarning, IgnoredRowsWarning, TruncatedLineWarning
    from scalingrheo.steady import ShortRunWarning

    # Print flagged-point and short-run warnings as one line on stderr, without a Python source location, and
    # leave the process's warning filters as they were.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", FlaggedPointsWarning)
        warnings.simplefilter("always", ShortRunWarning)
        warnings.simplefilter("always", TruncatedLineWarning)
        warnings.simplefilter("always", IgnoredRowsWarning)
        yield
    for w in caught:
        if issubclass(w.category, (FlaggedPointsWarning, ShortRunWarning, TruncatedLineWarning, IgnoredRowsWarning)):
            print(f"warning: {w.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def run_table(args: argparse.Namespace) -> int:
    from scalingrheo.importers import concat_flow_curves, read_table
    from scalingrheo.importers.points import read_each

    delimiter = args.delimiter  # "tab" is already a tab (options.delimiter)
    columns, units = _pairs(args.column, "--column"), _pairs(args.unit, "--unit")
    with _flag_report():
        sets = read_each([Path(f) for f in args.files], lambda f: read_table(
            f, columns=columns, units=units, layout=args.layout,
            phi=args.phi, interval=args.interval, geometry_factor=args.geometry_factor,
            perturbation_name=args.perturbation_name, perturbation_units=args.perturbation_units,
            perturbation=args.perturbation_values, delimiter=delimiter, decimal=args.decimal, thousands=args.thousands, skip_rows=args.skip_rows, encoding=args.encoding,
            origin=args.origin, invalid=args.invalid, huge=args.huge,
        ))
    return _write(concat_flow_curves(sets), args)


def run_lammps(args: argparse.Namespace) -> int:
    from scalingrheo.importers import read_lammps_logs

    with _flag_report():
        ds = read_lammps_logs(
            args.files, columns=_pairs(args.column, "--column"), phi=args.phi, phi_variable=args.phi_variable,
            sigma_a_star=args.sigma_a_star, sigma_a_star_variable=args.sigma_a_star_variable, discard=args.discard,
            discard_strain=args.discard_strain, origin=args.origin, invalid=args.invalid, huge=args.huge,
        )
    return _write(ds, args)


def run_lfdem(args: argparse.Namespace) -> int:
    from scalingrheo.importers import read_lfdem

    with _flag_report():
        ds = read_lfdem(
            args.files, columns=_pairs(args.column, "--column"), phi=args.phi, sigma_a_star=args.sigma_a_star,
            stress_scale=args.stress_scale, discard=args.discard, discard_strain=args.discard_strain,
            origin=args.origin, invalid=args.invalid, huge=args.huge,
        )
    return _write(ds, args)
