"""``python -m linksim COMMAND``: each area registers its own sub-commands.

An area module exposes ``register(subparsers)``, which adds its sub-commands with
``set_defaults(run=callable)``; ``run(args)`` returns the exit code.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

from planner.cli import OneLineArgumentParser

#: Areas whose command-line modules are loaded when present in this installation.
AREAS = ("linksim.montecarlo.cli", "linksim.mavlink.cli", "linksim.flight.cli")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineArgumentParser(
        prog="python -m linksim",
        description="Verify a covert-relay plan by Monte Carlo, run a MAVLink mock autopilot, "
                    "or fly a plan over MAVLink.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in AREAS:
        if importlib.util.find_spec(name.rsplit(".", 1)[0]) is None:
            continue
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
