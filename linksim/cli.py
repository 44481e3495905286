"""``python -m linksim COMMAND``: each area registers its own sub-commands.

An area module exposes ``register(subparsers)``, which adds its sub-commands with
``set_defaults(run=callable)``; ``run(args)`` returns the exit code. Only the area of the
command given is imported (all of them for the overview), so that ``linksim check`` loads no
MAVLink stack and ``linksim autopilot`` no Monte-Carlo verifier.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from foundation.cli import command_parser, stopped

#: The areas' command-line modules, in the order their commands are listed.
AREAS = ("linksim.montecarlo.cli", "linksim.mock_autopilot.cli", "linksim.flight.cli")
#: Each command's area.
COMMANDS = {"check": AREAS[0], "autopilot": AREAS[1],
            **dict.fromkeys(("fly", "export-qgc", "export-waypoints", "import-qgc"), AREAS[2])}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of ``command``'s area, or of every area when ``command`` is not one of them."""
    parser, sub = command_parser(
        "python -m linksim", "Verify a covert-relay plan by Monte Carlo, run a MAVLink mock autopilot, "
                             "or fly a plan over MAVLink.")
    for name in ([COMMANDS[command]] if command in COMMANDS else AREAS):
        area = importlib.import_module(name)
        if name == "linksim.mock_autopilot.cli":  # the mock's vehicle from a planner scenario: the client's side
            from linksim.flight import autopilot_vehicle

            area.register(sub, vehicle_source=autopilot_vehicle)
        else:
            area.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(argv[0] if argv else None).parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt as err:
        return stopped(err)
