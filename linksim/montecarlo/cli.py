"""``python -m linksim check``: Monte-Carlo verification of a plan file (I/O and arguments only)."""

from __future__ import annotations

import argparse
import time

from foundation.cli import bad_input, integrity_args, plan_command, positive_int, verdict_exit_code, worker_count
from foundation.io import FileError, ensure_writable, write_json_atomic
from foundation.keys import PLAN_SIGNING, read_key_file
from foundation.stats import DEFAULT_CONFIDENCE
from planner.plan import PlanError, read_plan_document


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def _int_list(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(t) for t in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None


def register(subparsers) -> None:
    """Add the ``check`` sub-command (called by :mod:`linksim.cli`)."""
    from linksim.montecarlo.check_settings import DEFAULT_CHUNK, DEFAULT_TRIALS, WARDEN_MODELS, default_workers

    p = plan_command(
        subparsers, "check", "verify a plan's covertness and rate claims by Monte Carlo",
        "Simulate the randomness the planner's bounds abstract away (true warden and "
        "eavesdropper positions, uniform jammer, self-interference, S->W fading, "
        "radiometer noise), search the error disks for the worst case, and give each "
        "claim a verdict PASS / FAIL / INCONCLUSIVE at the stated confidence. "
        "Exit code 0 PASS, 1 FAIL, 3 INCONCLUSIVE, 2 bad input.",
        "plan file (covert-relay-plan 1.0 or 1.1)")
    p.add_argument("--warden", action="append", metavar="MODEL",
                   help=f"warden model: {', '.join(WARDEN_MODELS)} or all (repeatable or "
                        f"comma-separated; default paper)")
    n = p.add_mutually_exclusive_group()
    n.add_argument("--trials", type=positive_int, metavar="N",
                   help=f"trials per slot and simulation job (default {DEFAULT_TRIALS:,})")
    n.add_argument("--halfwidth", type=_float, metavar="H",
                   help="plan the trials so every DEP is within ±H (Okamoto) and R2 violations are "
                        "shown below H (zero-failure bound)")
    p.add_argument("--sequential", action="store_true",
                   help="sequential test: look at 65536, 131072, ... trials up to the budget "
                        "(--trials or --halfwidth) and stop as soon as no check is INCONCLUSIVE; "
                        "the error is split over the looks")
    p.add_argument("--confidence", type=_float, default=DEFAULT_CONFIDENCE, metavar="C",
                   help=f"confidence of every check, jointly over its slots (default {DEFAULT_CONFIDENCE:g})")
    p.add_argument("--seed", type=int, default=1, metavar="S", help="random seed (default 1)")
    p.add_argument("--workers", type=worker_count, default=default_workers(), metavar="K",
                   help="worker processes (default: available cores, at most 2; at most the cores); "
                        "never changes the result")
    p.add_argument("--chunk-size", type=positive_int, default=DEFAULT_CHUNK, metavar="M",
                   help=f"trials per vectorized chunk, a power of two 1024..65536 (default {DEFAULT_CHUNK}); "
                        "never changes the result")
    p.add_argument("--finite-n", type=_int_list, default=(1, 10, 100), metavar="N[,N...]",
                   help="radiometer sample counts of the finite warden (default 1,10,100)")
    p.add_argument("--rho-dB", type=_float, default=2.0, metavar="RHO",
                   help="noise uncertainty of the noise-uncertainty warden, ±dB (default 2)")
    p.add_argument("--outage-max", type=_float, metavar="DELTA",
                   help="require the instantaneous warden's per-block covert outage P(DEP < 1 - ε) "
                        "<= DELTA in every slot (a check of its own; default: the plan's outage_max "
                        "if it was designed with covert_criterion = outage, else no requirement)")
    p.add_argument("--no-importance-sampling", action="store_true",
                   help="skip the importance-sampling estimate of the instantaneous warden's outage")
    p.add_argument("-o", "--output", default="check.json", metavar="CHECK.json",
                   help="check document to write (default check.json)")
    p.add_argument("-q", "--quiet", action="store_true", help="print only the overall verdict")
    integrity_args(p)
    p.set_defaults(run=run)


def _wardens(values) -> tuple[str, ...]:
    from linksim.montecarlo.check_settings import WARDEN_MODELS, SettingsError

    if not values:
        return ("paper",)
    names = [v.strip() for value in values for v in value.split(",") if v.strip()]
    if "all" in names:
        return WARDEN_MODELS
    unknown = [v for v in names if v not in WARDEN_MODELS]
    if unknown:
        raise SettingsError(f"--warden: unknown model {unknown[0]!r} (known: {', '.join(WARDEN_MODELS)}, all)")
    return tuple(dict.fromkeys(names))


def run(args) -> int:
    """Run a check from parsed arguments; returns the exit code."""
    from linksim.montecarlo import check_plan, make_settings
    from linksim.montecarlo.check_settings import SettingsError
    from linksim.montecarlo.summary import summary_lines

    try:
        settings = make_settings(
            wardens=_wardens(args.warden), trials=args.trials, halfwidth=args.halfwidth,
            confidence=args.confidence, seed=args.seed, workers=args.workers,
            chunk_size=args.chunk_size, finite_samples=args.finite_n, rho_dB=args.rho_dB,
            importance_sampling=not args.no_importance_sampling, sequential=args.sequential,
            outage_max=args.outage_max, progress=not args.quiet)
        sign_key = read_key_file(args.sign_key, PLAN_SIGNING)
        doc = read_plan_document(args.plan, allow_edited=args.allow_edited, sign_key=sign_key)
        ensure_writable(args.output, "check document", inputs={"plan file": args.plan, "signing key": args.sign_key})
        start = time.perf_counter()
        result = check_plan(doc, settings, source=str(args.plan), allow_edited=args.allow_edited,
                            sign_key=sign_key)
        wall = time.perf_counter() - start
        write_json_atomic(result, args.output)
    except (PlanError, SettingsError, FileError) as err:
        return bad_input(err)
    if result["plan"]["integrity"] in ("edited", "unsealed"):
        print(f"note: {args.plan} is {result['plan']['integrity']} (checked with --allow-edited); the "
              f"check document says so")
    if args.quiet:
        print(f"{result['overall']} {args.plan} -> {args.output}")
    else:
        print("\n".join(summary_lines(result, wall)))
        print(f"written {args.output}")
    return verdict_exit_code(result["overall"])
