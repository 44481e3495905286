"""Wall time and peak memory of verify's two long jobs on this machine.

- the embedded default campaign (``python -m verify campaign``): the README's first command;
  target "a few minutes on 2 cores";
- the paper reproduction (``python -m verify paper``): target under 15 minutes on 2 cores.

Each runs as a subprocess (its pool workers are its children); peak RSS is the largest of any
single process (``ru_maxrss`` of the waited-for children). Writes
``benchmarks/results/verify_timings.json`` and ``.md``.

    python -m benchmarks.verify_timings [--paper-output reports/paper] [--skip-paper]
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import RESULTS, ROOT, write_result


def _timed(args: list[str], timeout: float) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "verify", *args], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=timeout)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return {"command": "python -m verify " + " ".join(args), "exit_code": res.returncode, "wall_s": round(wall, 1),
            "cpu_s": round((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), 1),
            "peak_rss_MiB": round(after.ru_maxrss / 1024, 1), "stdout": res.stdout.strip().splitlines()[-3:],
            "stderr_tail": res.stderr.strip().splitlines()[-2:]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paper-output", default=None, metavar="DIR",
                        help="where the paper run writes (default: a temporary directory)")
    parser.add_argument("--skip-paper", action="store_true")
    args = parser.parse_args()
    out: dict = {"machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(),
                             "python": platform.python_version()},
                 "date": time.strftime("%Y-%m-%d %H:%M:%S %Z")}
    with tempfile.TemporaryDirectory(prefix="verify-bench-") as tmp:
        out["default_campaign"] = _timed(["campaign", "-o", str(Path(tmp) / "campaign"), "--no-progress"], 1800)
        out["default_campaign"]["command"] = out["default_campaign"]["command"].replace(tmp, "<tmpdir>")
        out["default_campaign"]["target"] = "a few minutes on 2 cores"
        if not args.skip_paper:
            target = args.paper_output or str(Path(tmp) / "paper")
            out["paper"] = _timed(["paper", "-o", target, "--no-progress"], 3600)
            out["paper"]["command"] = out["paper"]["command"].replace(tmp, "<tmpdir>")
            out["paper"]["target"] = "under 15 minutes (900 s) on 2 cores"
            out["paper"]["meets_target"] = out["paper"]["wall_s"] < 900
    lines = ["# verify timings", "", f"{out['date']}, {out['machine']['cpu_count']} CPUs, "
             f"{out['machine']['platform']}", "", "| job | wall (s) | CPU (s) | peak RSS (MiB) | exit | target |",
             "|---|---:|---:|---:|---:|---|"]
    for key in ("default_campaign", "paper"):
        if key in out:
            r = out[key]
            lines.append(f"| `{r['command']}` | {r['wall_s']} | {r['cpu_s']} | "
                         f"{r['peak_rss_MiB']} | {r['exit_code']} | {r['target']} |")
    write_result(RESULTS, "verify_timings", out, "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0 if all(out[k]["exit_code"] in (0,) for k in ("default_campaign", "paper") if k in out) else 1


if __name__ == "__main__":
    raise SystemExit(main())
