"""Command line of the planner: ``python -m planner solve|check|scenario``.

I/O and argument handling only; the work is in :mod:`planner.solvers`.
"""

from __future__ import annotations

import argparse
import json
import sys

from foundation.cli import ExitCode, bad_input, command_parser, integrity_args, positive_int, stopped, worker_count
from foundation.io import FileError, ensure_writable
from foundation.keys import PLAN_SIGNING, read_key_file
from foundation.processes import available_cores
from foundation.stats import DEFAULT_CONFIDENCE
from planner.model import scenario_covert_ratio
from planner.plan import PlanError, check_integrity, claim_mismatches, plan_from_dict, read_plan_document, write_plan
from planner.scenario import MAXIMUM, SCENARIO_KEYS, ScenarioError, build_scenario
from planner.solvers.options import POWER_METHODS, SCHEMES, SolveOptions

def _scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", metavar="SCENARIO.toml",
                   help="scenario file (TOML, flat keys); omitted: the embedded defaults")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                   help="override one scenario key, e.g. --set eps=0.005 or --set q_W=350,450 "
                        "(repeatable; SI units, linear unless the key ends in _dB)")
    p.add_argument("--energy", choices=("paper", "exact"),
                   help="propulsion model the plan is optimized under (overrides energy_model)")


def build_parser() -> argparse.ArgumentParser:
    parser, sub = command_parser(
        "python -m planner", "Plan a UAV relay's trajectory, powers and phase split for covert and secure "
                             "relaying (the paper's robust AO).")

    solve = sub.add_parser("solve", help="solve a scenario and write a plan file",
                           description="Solve a scenario with one scheme and write a versioned plan file.")
    _scenario_args(solve)
    solve.add_argument("--scheme", choices=SCHEMES, default="prop",
                       help="prop: optimize α, powers and trajectory (multi-start); ben1: α fixed; "
                            "ben2: straight trajectory fixed (default: prop)")
    solve.add_argument("--power", choices=POWER_METHODS, default=SolveOptions.power_method,
                       help="power sub-problem: the exact closed form (default) or the paper's SCA P2.2.2")
    solve.add_argument("--ben1-alpha", type=float, default=SolveOptions.ben1_alpha, metavar="A",
                       help=f"the fixed α of ben1 (default {SolveOptions.ben1_alpha:g})")
    solve.add_argument("--max-iterations", type=positive_int, default=SolveOptions.max_iterations, metavar="K",
                       help=f"AO iteration cap per start (default {SolveOptions.max_iterations})")
    solve.add_argument("--workers", type=worker_count, metavar="K",
                       help="processes running Prop's starts (default: all cores; the plan is the "
                            "same for any number)")
    solve.add_argument("--all-starts", action="store_true",
                       help="accepted for older scripts and ignored: every start of Prop now runs to "
                            "convergence")
    solve.add_argument("--optimize-T", action="store_true",
                       help="also search the flight period T and return the best plan with its φ(T) curve")
    solve.add_argument("--T-range", type=float, nargs=2, metavar=("LO", "HI"),
                       help="with --optimize-T: the range of T searched, s (default: about 1.5 x the "
                            "shortest flight to 200 s)")
    solve.add_argument("--T-points", type=int, default=8, metavar="K",
                       help="with --optimize-T: grid points before refinement (default 8)")
    solve.add_argument("--certify", metavar="TRIALS[,CONFIDENCE]",
                       help="choose covert_margin so that `python -m linksim check --trials TRIALS "
                            f"--confidence CONFIDENCE` (default {DEFAULT_CONFIDENCE:g}) is expected to decide "
                            "PASS; the plan records how (see README, certification margin)")
    solve.add_argument("--flight-ready", action="store_true",
                       help="plan for flight: --certify for a 1,000,000-trial check (unless --certify "
                            "is given), the relay position error r_R (the scenario's, else 5 m; 10 m with "
                            "--gust), a_max 1 m/s² below the vehicle's (2 with --gust) and the scenario's "
                            "wind (see README, flight-ready plans)")
    solve.add_argument("--gust", type=float, metavar="S",
                       help="with --flight-ready: the gusts (1-sigma, m/s, up to 3) the flight will meet")
    solve.add_argument("-o", "--output", default="plan.json", metavar="PLAN.json",
                       help="plan file to write (default plan.json)")
    solve.add_argument("--sign-key", metavar="FILE",
                       help="also sign the plan with HMAC-SHA256 under this key file (at least 16 bytes), "
                            "so verifiers given the key can prove its origin")

    check = sub.add_parser("check", help="re-check a plan file's constraints and claims",
                           description="Validate a plan file against its schema and re-check every "
                                       "constraint and claimed bound from the file alone.")
    check.add_argument("plan", metavar="PLAN.json")
    integrity_args(check)

    show = sub.add_parser("scenario", help="print the resolved scenario as TOML",
                          description="Print the scenario that a solve would use, resolved, as TOML.")
    _scenario_args(show)

    return parser


def _resolve_scenario(args):
    changes = {"energy_model": args.energy} if args.energy else {}
    return build_scenario(args.scenario, args.overrides, **changes)


def _check_period_options(args) -> None:
    """``--T-range`` and ``--T-points`` mean something only with ``--optimize-T``, and the range
    must lie within the flight periods a scenario may have."""
    for option, value, default in (("--T-range", args.T_range, None), ("--T-points", args.T_points, 8)):
        if value != default and not args.optimize_T:
            raise ScenarioError(f"{option}: only used with --optimize-T (add it, or drop {option})")
    if args.T_range is not None:
        lo, hi = args.T_range
        if not 0 < lo < hi <= MAXIMUM["T"]:
            raise ScenarioError(f"--T-range: expected 0 < LO < HI <= {MAXIMUM['T']:g} s, got {lo:g} {hi:g}")
    if not 2 <= args.T_points <= 100:
        raise ScenarioError(f"--T-points: expected 2..100 grid points, got {args.T_points}")


def _certify_request(args):
    """What ``--certify`` and ``--flight-ready`` ask: the check to certify for (a flight-ready plan
    is certified for :data:`planner.flight_ready.FLIGHT_READY_TRIALS` unless ``--certify`` says
    otherwise) and the option its errors name."""
    from planner.certify import Certify, parse_certify
    from planner.flight_ready import FLIGHT_READY_TRIALS

    if args.certify is not None:
        return Certify(*parse_certify(args.certify)), "--certify"
    if args.flight_ready:
        return Certify(FLIGHT_READY_TRIALS, DEFAULT_CONFIDENCE), "--flight-ready"
    return None, "--certify"


def _cmd_solve(args) -> int:
    from planner.certify import certified_solve
    from planner.solvers.flight_period import PeriodSearch
    from planner.solvers.schemes import InfeasibleScenario

    _check_period_options(args)
    scenario = _resolve_scenario(args)
    sign_key = read_key_file(args.sign_key, PLAN_SIGNING)
    ensure_writable(args.output, "plan file", inputs={"scenario file": args.scenario, "signing key": args.sign_key})
    if args.gust is not None and not args.flight_ready:
        raise ScenarioError("--gust: only with --flight-ready (the gusts the plan is made ready for)")
    certify, option = _certify_request(args)
    if args.all_starts:
        print("note: --all-starts is no longer needed (every start runs to convergence); ignored",
              file=sys.stderr)
    if not 0 < args.ben1_alpha < 1:
        raise ScenarioError(f"--ben1-alpha: must lie in (0, 1), got {args.ben1_alpha}")
    options = SolveOptions(power_method=args.power, max_iterations=args.max_iterations, ben1_alpha=args.ben1_alpha,
                           workers=args.workers or available_cores())
    period = PeriodSearch(tuple(args.T_range) if args.T_range else None, args.T_points) if args.optimize_T else None
    try:
        plan = certified_solve(scenario, args.scheme, options, certify=certify, period=period, option=option,
                               flight_ready_gust=(args.gust or 0.0) if args.flight_ready else None)
    except InfeasibleScenario as err:
        raise ScenarioError(str(err)) from None
    path = write_plan(plan, args.output, sign_key=sign_key)
    ev = plan.evaluation()
    s = plan.solver
    print(f"{plan.scheme}: φ = {ev.cse:.4f} bit/s/J  R̄ = {ev.rate_avg / 1e6:.4f} Mbit/s  "
          f"E = {ev.energy:.1f} J ({plan.scenario.energy_model})  α = {plan.alpha:.4f}  T = {plan.scenario.T:g} s")
    print(f"  {s['iterations']} AO iterations, {s['wall_time']:.2f} s wall, {s['solver_time']:.2f} s in "
          f"Clarabel, {s['retries']} retries -> {path}")
    if plan.scenario.r_R > 0 or any(plan.scenario.wind):
        sc = plan.scenario
        a_max = "none" if sc.a_max is None else f"{sc.a_max:g} m/s²"
        print(f"  flight: relay position error r_R = {sc.r_R:g} m, a_max = {a_max}, wind = ({sc.wind[0]:g}, "
              f"{sc.wind[1]:g}) m/s (plan frame x east, y north); exact-model energy {ev.energy_exact:.1f} J")
    certification = plan.certification
    if certification is not None:
        print(f"  certified for {certification['trials']:,} trials at confidence "
              f"{certification['confidence']:g}: covert_margin = {plan.scenario.covert_margin:.4g} "
              f"(designed against λ_max = {scenario_covert_ratio(plan.scenario):.6g}, claims ε = {plan.scenario.eps:g})")
    for note in s.get("notes", [])[:5]:
        print(f"  note: {note}")
    return 0


def _cmd_check(args) -> int:
    sign_key = read_key_file(args.sign_key, PLAN_SIGNING)
    doc = read_plan_document(args.plan, allow_edited=args.allow_edited, sign_key=sign_key)
    plan = plan_from_dict(doc, args.plan, allow_edited=True)  # integrity judged just above
    integrity = check_integrity(doc, args.plan, allow_edited=args.allow_edited, sign_key=sign_key)
    if integrity in ("edited", "unsealed"):
        print(f"note: {args.plan} is {integrity} (checked with --allow-edited): its content is not "
              f"what was solved, or cannot be shown to be")
    problems = plan.violations() + claim_mismatches(doc)
    if problems:
        for line in problems:
            print(f"FAIL {line}")
        return ExitCode.FAILURE
    ev = plan.evaluation()
    print(f"PASS {args.plan}: {plan.scheme}, φ = {ev.cse:.4f} bit/s/J, all constraints hold "
          f"and every claim matches the design ({integrity})")
    return 0


def _cmd_scenario(args) -> int:
    scenario = _resolve_scenario(args)
    for key in SCENARIO_KEYS:
        value = getattr(scenario, key)
        if isinstance(value, tuple):
            text = "[" + ", ".join(repr(float(v)) for v in value) + "]"
        elif isinstance(value, str):
            text = json.dumps(value)
        elif value is None:  # TOML has no null; the scenario reads "none" as unset/unlimited
            text = '"none"'
        else:
            text = repr(value)
        print(f"{key} = {text}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    handlers = {"solve": _cmd_solve, "check": _cmd_check, "scenario": _cmd_scenario}
    try:
        return handlers[args.command](args)
    except (ScenarioError, PlanError, FileError) as err:
        return bad_input(err)
    except KeyboardInterrupt as err:
        return stopped(err)
