"""``python -m linksim COMMAND``: each area registers its own sub-commands.

An area module exposes ``register(subparsers)``, which adds its sub-commands with
``set_defaults(run=callable)``; ``run(args)`` returns the exit code.
"""

from __future__ import annotations

import argparse

from linksim.flight import cli as flight_cli
from linksim.flight import mock_vehicle
from linksim.mavlink import cli as mavlink_cli
from linksim.montecarlo import cli as montecarlo_cli
from planner.cli import command_parser, stopped

#: The areas' command-line modules, in the order their commands are listed.
AREAS = (montecarlo_cli, mavlink_cli, flight_cli)


def build_parser() -> argparse.ArgumentParser:
    parser, sub = command_parser(
        "python -m linksim", "Verify a covert-relay plan by Monte Carlo, run a MAVLink mock autopilot, "
                             "or fly a plan over MAVLink.")
    for area in AREAS:
        if area is mavlink_cli:  # the mock's vehicle from a planner scenario: the client's side
            area.register(sub, vehicle_source=mock_vehicle)
        else:
            area.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt as err:
        return stopped(err)
