"""Command line of verify: ``python -m verify campaign|report|paper|certainty|flight-price|default-campaign``.

I/O and argument handling only; the work is in :mod:`verify.runs`, :mod:`verify.report` and
:mod:`verify.paper`. Exit codes: 0 done, 1 some run failed to execute (or, with ``--strict``,
some verdict is not PASS), 2 bad input, 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from datetime import datetime
from pathlib import Path

from foundation.cli import ExitCode, bad_input, command_parser, positive_int, stopped
from foundation.io import FileError, ensure_writable_directory
from foundation.keys import PLAN_SIGNING, read_key_file
from foundation.processes import too_many_workers
from foundation.stats import DEFAULT_CONFIDENCE
from planner.plan import PlanError
from verify.campaign.model import MAX_RUNS, CampaignError
from verify.campaign.parsing import campaign_from_text, default_campaign_text, load_campaign
from verify.runs.workers import EXECUTORS, ExecutorError
from verify.store import CampaignStore, StoreError


#: ``--set`` of the sweeps over the base scenario.
_QUICK_SOLVES = "change the base scenario (e.g. --set N1=20 --set N2=20 for quick, smaller solves)"


def _executor_args(p: argparse.ArgumentParser, workers_help: str) -> None:
    """``--workers``, ``--executor`` and ``--scheduler``: where a command's runs or solves execute.
    The workers are checked against the cores only for a local pool (:func:`_check_local_workers`)."""
    p.add_argument("--workers", type=positive_int, metavar="K", help=workers_help)
    p.add_argument("--executor", choices=EXECUTORS, default="local",
                   help="local: a process pool on this machine (default); dask: Dask distributed")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="with --executor dask: an existing scheduler (default: a LocalCluster on 127.0.0.1)")


def _sweep_command(subparsers, name: str, help: str, description: str, output: str, set_help: str) -> None:
    """A command that solves many scenario points on an executor and writes its report into
    ``-o DIR`` (default ``output``): paper, certainty, flight-price."""
    p = subparsers.add_parser(name, help=help, description=description)
    p.add_argument("-o", "--output", default=output, metavar="DIR", help=f"output directory (default {output})")
    _executor_args(p, "parallel solves (default: all cores)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides", help=set_help)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _campaign_command(subparsers) -> None:
    """``campaign``: plan, check and fly every point of a campaign."""
    camp = subparsers.add_parser(
        "campaign", help="plan, check and fly every point of a campaign; write its report",
        description="Run a campaign (a TOML file; omitted: the embedded default campaign) into an output "
                    "directory holding its SQLite store and report.")
    camp.add_argument("campaign", nargs="?", metavar="CAMPAIGN.toml",
                      help="campaign file; omitted: the embedded default (see `python -m verify default-campaign`), "
                           "or with --resume the campaign stored in DIR")
    camp.add_argument("-o", "--output", metavar="DIR",
                      help="output directory (default: verify-runs/<name>-<date>-<time>; required with --resume)")
    _executor_args(camp, "parallel runs (default: all cores; with --scheduler: the cluster's threads)")
    camp.add_argument("--resume", action="store_true",
                      help="continue the campaign in DIR: finished runs are kept, unfinished ones are re-run")
    camp.add_argument("--retry-failed", action="store_true",
                      help="with --resume: also re-run the runs that failed to execute")
    camp.add_argument("--strict", action="store_true",
                      help="exit 1 unless every run executed and every verdict is PASS")
    camp.add_argument("--no-progress", action="store_true", help="no progress bar")
    camp.add_argument("--no-report", action="store_true", help="do not write the report at the end")
    camp.add_argument("--sign-key", metavar="FILE",
                      help="sign every stored plan with HMAC-SHA256 under this key file, so "
                           "`verify report --sign-key` and the verifiers can prove the plans' origin")
    camp.add_argument("--max-runs", type=positive_int, default=MAX_RUNS, metavar="N",
                      help=f"refuse a campaign that asks for more than N runs (default {MAX_RUNS:,})")


def build_parser() -> argparse.ArgumentParser:
    parser, sub = command_parser(
        "python -m verify", "Run verification campaigns of covert-relay plans, write compliance reports, "
                            "and reproduce the paper's figures.")
    _campaign_command(sub)
    rep = sub.add_parser("report", help="write the compliance report of a campaign directory",
                         description="Write report.html (self-contained), report.json and report.md "
                                     "from a campaign directory's store.")
    rep.add_argument("directory", metavar="DIR")
    rep.add_argument("--sign-key", metavar="FILE",
                     help="first verify every stored plan's signature with this key file (refused on a mismatch)")
    rep.add_argument("--detail-limit", type=positive_int, default=24, metavar="K",
                     help="runs shown with figures (default 24; beyond that the worst ones)")

    _sweep_command(sub, "paper", "regenerate the paper's Figs. 2-8 and its claims table",
                   "Solve the paper's sweeps with Prop, Ben1 and Ben2 and write the figures, the data behind "
                   "them and the table of the paper's claims.", "reports/paper",
                   "change the base scenario of every figure (e.g. --set N1=20 --set N2=20 for a quick, "
                   "coarser reproduction)")

    _sweep_command(sub, "certainty", "φ against the certification margin and the outage level δ",
                   "Solve Prop, Ben1 and Ben2 for a grid of covert_margin values and for the outage criterion "
                   "at δ = 0.5 ... 0.01, and write the figure, its data and a README (the price of certainty).",
                   "reports/certainty", _QUICK_SOLVES)

    _sweep_command(sub, "flight-price", "φ against the relay position error r_R and the wind",
                   "Solve Prop, Ben1 and Ben2 for r_R = 0 ... 10 m (still air) and for a head and a cross wind "
                   "of 3 ... 9 m/s, and write the figure, its data and a README (the price of flight-readiness).",
                   "reports/flight", _QUICK_SOLVES)

    sub.add_parser("default-campaign", help="print the embedded default campaign file",
                   description="Print the embedded default campaign (a starting point for your own).")
    return parser


def _cmd_campaign(args) -> int:
    from verify.runs.runner import RunnerOptions, run_campaign

    if args.retry_failed and not args.resume:
        raise CampaignError("--retry-failed: only meaningful with --resume")
    if args.scheduler and args.executor != "dask":
        raise CampaignError("--scheduler: needs --executor dask")
    if args.resume and not args.output:
        raise CampaignError("--resume: give the campaign directory with -o DIR")
    _check_local_workers(args)
    if args.resume and args.campaign is None:
        campaign = stored_campaign(Path(args.output), args.max_runs)
    else:
        campaign = load_campaign(args.campaign, args.max_runs)
    if args.output is not None:
        ensure_writable_directory(args.output, "campaign directory")
    output = Path(args.output) if args.output else (
        Path("verify-runs") / f"{campaign.name}-{datetime.now().strftime('%Y%m%d-%H%M%S')}")
    options = RunnerOptions(output_dir=output, executor=args.executor, workers=args.workers,
                            scheduler=args.scheduler, resume=args.resume, retry_failed=args.retry_failed,
                            progress=not args.no_progress, report=not args.no_report,
                            command_line=args.command_line,
                            sign_key=read_key_file(args.sign_key, PLAN_SIGNING))
    outcome = run_campaign(campaign, options, echo=lambda s: print(s, file=sys.stderr))
    c = outcome.counts
    print(f"{c['done']} done, {c['failed']} failed to execute, {c['pending'] + c['running']} unfinished "
          f"({outcome.ran} run now); store: {output / 'campaign.sqlite'}")
    if outcome.report:
        print(f"verdicts: {_overall_line(outcome.report['json'])}")
        print(f"report: {outcome.report['html']}")
    return campaign_exit_code(c, outcome.report["json"] if outcome.report else None, args.strict)


def campaign_exit_code(counts: dict, report_json: Path | None, strict: bool) -> ExitCode:
    """The ``campaign`` command's exit code: FAILURE if a run failed to execute or is unfinished,
    or, with ``strict``, if the report (``report_json``, when written) has a verdict that is not
    PASS; else SUCCESS."""
    if counts["failed"] or counts["pending"] or counts["running"]:
        return ExitCode.FAILURE
    if strict and report_json is not None and not _all_pass(report_json):
        return ExitCode.FAILURE
    return ExitCode.SUCCESS


def _check_local_workers(args) -> None:
    # a local pool is bounded by the cores; a Dask cluster's size is its own
    problem = too_many_workers(args.workers) if args.workers and args.executor == "local" else None
    if problem:
        raise CampaignError(f"--workers: {problem}")


def stored_campaign(directory: Path, max_runs: int = MAX_RUNS):
    """The campaign a store was created from (``--resume -o DIR`` without a campaign file)."""
    with CampaignStore.open_dir(directory, must_exist=True) as store:
        meta = store.meta()
    return campaign_from_text(meta["campaign_text"], meta.get("campaign_source", str(directory)), max_runs)


def _overall_line(json_path: Path) -> str:
    o = json.loads(Path(json_path).read_text())["overall"]
    return f"{o['PASS']} run(s) PASS, {o['FAIL']} FAIL, {o['INCONCLUSIVE']} INCONCLUSIVE"


def _all_pass(json_path: Path) -> bool:
    rows = json.loads(Path(json_path).read_text())["verdict_table"]
    return all(r["FAIL"] == 0 and r["INCONCLUSIVE"] == 0 for r in rows)


def _cmd_report(args) -> int:
    from verify.report import verify_plan_signatures, write_report

    if args.sign_key:
        count = verify_plan_signatures(args.directory, read_key_file(args.sign_key, PLAN_SIGNING))
        print(f"plans: {count} stored plan(s) signed with the given key")
    paths = write_report(args.directory, detail_limit=args.detail_limit)
    print(f"verdicts: {_overall_line(paths['json'])}")
    print(f"report: {paths['html']} (also {paths['json'].name}, {paths['md'].name})")
    return ExitCode.SUCCESS


def _run_sweep(args, run, what: str) -> dict:
    """Run a sweep command's ``run`` into ``-o DIR`` (workers and the directory checked first) on
    its executor."""
    _check_local_workers(args)
    ensure_writable_directory(args.output, what)
    return run(Path(args.output), workers=args.workers, executor=args.executor, scheduler=args.scheduler,
               overrides=args.overrides, progress=not args.no_progress, echo=lambda s: print(s, file=sys.stderr),
               command_line=args.command_line.replace(" --no-progress", ""))


def _cmd_paper(args) -> int:
    from verify.paper import reproduce_paper

    result = _run_sweep(args, reproduce_paper, "paper reproduction")
    reproduced = sum(c["status"] == "reproduced" for c in result["claims"])
    print(f"{reproduced} of {len(result['claims'])} claims reproduced; {result['solves']} solves in "
          f"{result['wall_s']:.0f} s")
    print(f"figures and claims: {Path(args.output) / 'README.md'}")
    return ExitCode.SUCCESS


def _cmd_certainty(args) -> int:
    from verify.certainty import price_of_certainty

    result = _run_sweep(args, price_of_certainty, "price-of-certainty report")
    print(f"{result['solves'] - len(result['failures'])} of {result['solves']} solves done in "
          f"{result['wall_s']:.0f} s; --certify margin for 10^6 trials at {DEFAULT_CONFIDENCE:g}: {result['certified_margin']:.4f}")
    print(f"figure and data: {Path(args.output) / 'README.md'}")
    return ExitCode.FAILURE if result["failures"] else ExitCode.SUCCESS


def _cmd_flight_price(args) -> int:
    from verify.flight_price import price_of_flight_readiness

    result = _run_sweep(args, price_of_flight_readiness, "price-of-flight-readiness report")
    rises = sum(len(r) for r in result["relay_error_rises"].values())
    print(f"{result['solves'] - len(result['failures'])} of {result['solves']} solves done in "
          f"{result['wall_s']:.0f} s; φ rises with r_R at {rises} step(s) (theory: none)")
    print(f"figure and data: {Path(args.output) / 'README.md'}")
    return ExitCode.FAILURE if result["failures"] else ExitCode.SUCCESS


def _cmd_default_campaign(args) -> int:
    sys.stdout.write(default_campaign_text())
    return ExitCode.SUCCESS


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.command_line = shlex.join(["python", "-m", "verify", *argv])
    handlers = {"campaign": _cmd_campaign, "report": _cmd_report, "paper": _cmd_paper,
                "certainty": _cmd_certainty, "flight-price": _cmd_flight_price,
                "default-campaign": _cmd_default_campaign}
    try:
        return handlers[args.command](args)
    except (CampaignError, StoreError, ExecutorError, FileError, PlanError) as err:
        return bad_input(err)
    except KeyboardInterrupt as err:
        note = "; finished runs are stored — continue with --resume -o DIR" if args.command == "campaign" else ""
        return stopped(err, note)
