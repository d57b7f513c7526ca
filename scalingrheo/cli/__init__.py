"""The ``scalingrheo`` command: one subcommand per module in :data:`COMMANDS`.

Each command module defines ``register(subparsers)``, which adds its parser and sets
``func(args) -> int`` as the parser default.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Modules of scalingrheo.cli, each contributing one or more subcommands.
COMMANDS: tuple[str, ...] = (
    "scalingrheo.cli.info",
    "scalingrheo.cli.importing",
    "scalingrheo.cli.sweeping",
    "scalingrheo.cli.fitting",
    "scalingrheo.cli.comparing",
    "scalingrheo.cli.simulate",
    "scalingrheo.cli.demo",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="scalingrheo",
        description="Scaling collapse, phase diagrams and simulations of shear-thickening suspensions.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted; finished work is kept", file=sys.stderr)
        return 130
    except (ValueError, FileNotFoundError) as err:
        # Our errors carry the file, line or variable; a traceback would hide that.
        print(f"scalingrheo {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
