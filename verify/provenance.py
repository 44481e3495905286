"""Where a result came from: package versions, git commit, machine."""

from __future__ import annotations

import platform
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

from foundation.processes import available_cores
from planner.plan import software_versions

#: Distributions whose versions go into every run record and report.
DISTRIBUTIONS = ("covert-relay", "numpy", "scipy", "cvxpy", "clarabel", "pydantic", "jsonschema",
                 "matplotlib", "jinja2", "tqdm", "dask", "distributed", "pymavlink", "mavsdk",
                 "filterpy")

REPO_ROOT = Path(__file__).resolve().parent.parent


@lru_cache(maxsize=1)
def package_versions() -> dict[str, str]:
    """Python and the versions of :data:`DISTRIBUTIONS` in this interpreter."""
    return software_versions(DISTRIBUTIONS)


def git_commit(root: Path = REPO_ROOT) -> dict[str, object]:
    """The commit of the source tree this package runs from, and whether it has local changes."""
    def git(*args: str) -> str | None:
        try:
            res = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                                 timeout=10, check=False)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return res.stdout.strip() if res.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    if commit is None:
        return {"commit": None, "dirty": None, "note": "not a git checkout"}
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"commit": commit, "branch": git("rev-parse", "--abbrev-ref", "HEAD"),
            "dirty": bool(status) if status is not None else None}


def machine() -> dict[str, object]:
    """Host, OS, the cores this process may run on and memory of this machine."""
    mem = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                mem = round(int(line.split()[1]) / 1024 / 1024, 2)
                break
    except OSError:
        pass
    return {"hostname": platform.node(), "platform": platform.platform(),
            "machine": platform.machine(), "processor": platform.processor() or None,
            "cpu_count": available_cores(), "memory_GiB": mem,
            "python": sys.version.split()[0], "executable": sys.executable}
