"""``scalingrheo info FILE``: validate a dataset and summarise it; ``scalingrheo schema``: document the schemas."""

from __future__ import annotations

import argparse

from data_schema import SCHEMAS, read_dataset


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="validate a netCDF dataset and print a summary")
    p.add_argument("path", help="a run, flow-curve set or collapse result (.nc)")
    p.set_defaults(func=run_info)
    s = sub.add_parser("schema", help="print the dataset schemas as Markdown")
    s.add_argument("kind", nargs="?", choices=sorted(SCHEMAS), help="one schema (default: all)")
    s.set_defaults(func=run_schema)


def run_info(args: argparse.Namespace) -> int:
    ds = read_dataset(args.path)
    print(f"{args.path}: a valid {ds.attrs['schema']} dataset")
    print(ds)
    if ds.attrs["schema"] == "flow_curves":
        valid = ds["valid"].values
        print(f"{int(valid.sum())} of {valid.size} points valid; volume fractions: {sorted(set(ds['phi'].values.round(6)))}")
    return 0


def run_schema(args: argparse.Namespace) -> int:
    for name in [args.kind] if args.kind else sorted(SCHEMAS):
        print(SCHEMAS[name].describe())
    return 0
