"""What every command line of the project shares: exit codes, the one-line error, how a command
is stopped, and the argparse helpers (README, "Bad input, files and exit codes").

``python -m planner``, ``python -m linksim`` and ``python -m verify`` run their ``main`` through
:func:`run_command` and build their parsers with :func:`command_parser`.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import warnings
from enum import IntEnum
from typing import Callable

from foundation.processes import too_many_workers
from foundation.verdicts import Verdict


class ExitCode(IntEnum):
    """The exit codes of every command (README, "Bad input, files and exit codes")."""

    SUCCESS = 0  # PASS, or the work done
    FAILURE = 1  # FAIL, or some of the work could not be done
    BAD_INPUT = 2  # an argument, a file, a setting: one line on stderr says which
    INCONCLUSIVE = 3  # INCONCLUSIVE, or a flight that could not be completed (no verdict possible)
    INTERRUPTED = 130  # Ctrl-C: 128 + SIGINT
    BROKEN_PIPE = 141  # a closed stdout: 128 + SIGPIPE, as a Unix tool killed by a closed pipe
    TERMINATED = 143  # 128 + SIGTERM


def verdict_exit_code(verdict: str) -> ExitCode:
    """The exit code of a verifier whose overall verdict is ``verdict``: 0 PASS, 1 FAIL,
    3 INCONCLUSIVE."""
    return {Verdict.PASS: ExitCode.SUCCESS, Verdict.FAIL: ExitCode.FAILURE}.get(Verdict(verdict),
                                                                                  ExitCode.INCONCLUSIVE)


def bad_input(message: object, prefix: str = "error") -> ExitCode:
    """Print the one line of an anticipated failure (``PREFIX: MESSAGE``) on stderr and return
    :attr:`ExitCode.BAD_INPUT`."""
    print(f"{prefix}: {message}", file=sys.stderr)
    return ExitCode.BAD_INPUT


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived. Raised in the main thread, so a command unwinds exactly as for Ctrl-C:
    worker pools stopped, temporary files removed, its own mock autopilot stopped."""


def _raise_terminated(signum, frame):
    raise Terminated()


def stopped(err: KeyboardInterrupt, note: str = "") -> ExitCode:
    """Print how a command was stopped (one line) and return its exit code: 130 for Ctrl-C,
    143 for SIGTERM."""
    terminated = isinstance(err, Terminated)
    print(f"{'terminated (SIGTERM)' if terminated else 'interrupted'}{note}", file=sys.stderr)
    return ExitCode.TERMINATED if terminated else ExitCode.INTERRUPTED


def quiet_numerics() -> None:
    """Do not show numpy's RuntimeWarnings (overflow, invalid value, divide by zero): every
    result is checked for finiteness where it matters, and at extreme inputs they would flood
    the terminal with hundreds of lines. Commands and pool workers call it; library users keep
    their own warning filters."""
    warnings.filterwarnings("ignore", category=RuntimeWarning)


def run_command(main: Callable[[], int]) -> int:
    """Run a package's ``main`` as every command line of the project runs (``__main__``): SIGTERM
    unwinds like Ctrl-C (:class:`Terminated`), numpy's RuntimeWarnings are not shown
    (:func:`quiet_numerics`), and a closed stdout (``| head -1``) ends the command quietly with
    141, as Unix tools end."""
    signal.signal(signal.SIGTERM, _raise_terminated)
    quiet_numerics()
    try:
        code = main()
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        # the reader is gone: nothing more can be shown; keep the interpreter's final flush quiet
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return ExitCode.BROKEN_PIPE


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def worker_count(text: str) -> int:
    """argparse type: a number of local worker processes, 1 up to the cores (at least 2 allowed;
    :mod:`foundation.processes` says why)."""
    value = positive_int(text)
    problem = too_many_workers(value)
    if problem:
        raise argparse.ArgumentTypeError(problem)
    return value


class OneLineArgumentParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit code 2 (sub-command
    parsers inherit it)."""

    def error(self, message: str):
        print(f"error: {self.prog}: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(ExitCode.BAD_INPUT)


def command_parser(prog: str, description: str):
    """A ``python -m PACKAGE COMMAND`` parser and its sub-command registry."""
    parser = OneLineArgumentParser(prog=prog, description=description)
    return parser, parser.add_subparsers(dest="command", required=True, metavar="COMMAND")


def plan_command(subparsers, name: str, help: str, description: str,
                 plan_help: str = "plan file (covert-relay-plan 1.0, 1.1 or 1.2)") -> argparse.ArgumentParser:
    """A sub-command whose first argument is a plan file."""
    command = subparsers.add_parser(name, help=help, description=description)
    command.add_argument("plan", metavar="PLAN.json", help=plan_help)
    return command


def integrity_args(p: argparse.ArgumentParser) -> None:
    """``--allow-edited`` and ``--sign-key``: how a verifier treats the plan's integrity block."""
    p.add_argument("--allow-edited", action="store_true",
                   help="check a plan edited after it was solved (or a 1.0 plan without a content hash) "
                        "instead of refusing it; the result says so")
    p.add_argument("--sign-key", metavar="FILE",
                   help="verify the plan's HMAC signature with this key file (refused if it does not match)")


def mavlink_key_arg(p: argparse.ArgumentParser) -> None:
    """``--signing-key``: the MAVLink 2 signing key of a command that talks MAVLink (``linksim fly``
    and ``linksim autopilot``)."""
    p.add_argument("--signing-key", metavar="FILE",
                   help="sign every message with this MAVLink 2 key (32 raw bytes or 64 hex digits)")


def mock_seed_arg(p: argparse.ArgumentParser) -> None:
    """``--seed``: the seed of the mock autopilot's randomness (``linksim autopilot``, and
    ``linksim fly`` for the mock it starts)."""
    p.add_argument("--seed", type=int, default=0, help="seed of wind and GPS noise (default 0)")
