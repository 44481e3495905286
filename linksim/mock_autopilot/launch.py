"""Start ``python -m linksim autopilot`` as a subprocess and wait until it is ready.

The CLI prints one JSON line on stdout once every link is open::

    {"event": "ready", "pid": 1234, "flavor": "px4", "links": [{"url": ..., "host": ...,
     "port": ..., "signing_required": ...}, ...]}

and, when it stops, one more line ``{"event": "stopped", ...}`` with the final counters. Logs go
to stderr. :func:`launch_autopilot` reads the ready line with a timeout and returns an
:class:`AutopilotProcess`; stop it with :meth:`AutopilotProcess.stop` (SIGTERM, then SIGKILL
after a bounded wait) or use it as a context manager.
"""

from __future__ import annotations

import json
import os
import selectors
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from linksim.mock_autopilot.links import LinkInfo

_REPO_ROOT = Path(__file__).resolve().parents[2]


class AutopilotLaunchError(RuntimeError):
    """The subprocess exited or stayed silent before reporting ready."""


@dataclass
class AutopilotProcess:
    """A running mock autopilot subprocess."""

    process: subprocess.Popen
    links: list
    ready: dict
    stopped: dict | None = None

    @property
    def pid(self) -> int:
        return self.process.pid

    @property
    def ports(self) -> list:
        return [info.port for info in self.links]

    def client_url(self, index: int = 0, style: str = "pymavlink") -> str:
        return self.links[index].client_url(style)

    def poll(self) -> int | None:
        return self.process.poll()

    def stop(self, timeout: float = 10.0, sig: int = signal.SIGTERM) -> int:
        """Send ``sig`` to the process, wait up to ``timeout`` s, kill if needed; returns the
        exit code. Reads the final ``stopped`` line when there is one."""
        if self.process.poll() is None:
            self.process.send_signal(sig)  # nothing is sent to a process already gone
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout)
        try:
            rest = self.process.stdout.read() if self.process.stdout else ""
        except (OSError, ValueError):
            rest = ""
        for line in (rest or "").splitlines():
            doc = _event(line, "stopped")
            if doc is not None:
                self.stopped = doc
        if self.process.stdout:
            self.process.stdout.close()
        return self.process.returncode

    def __enter__(self) -> "AutopilotProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def _event(line: str, name: str) -> dict | None:
    """The mock's JSON ``name`` event on its output ``line``, or None (other lines are skipped)."""
    try:
        doc = json.loads(line)
    except json.JSONDecodeError:
        return None
    return doc if doc.get("event") == name else None


def launch_autopilot(urls=("udpin:127.0.0.1:0",), *, flavor: str = "px4", speedup: float = 1.0,
                     seed: int = 0, signing_key_file: str | Path | None = None, unsigned_urls=(),
                     extra_args=(), timeout: float = 60.0, python: str | None = None,
                     env: dict | None = None, stderr=None, preexec_fn=None) -> AutopilotProcess:
    """Start the mock autopilot as a subprocess and return once it reported ready.

    ``urls`` default to one ``udpin`` link on an ephemeral loopback port (read the port from
    ``.links``). Raises :class:`AutopilotLaunchError` (after killing the process) if it exits or
    is not ready within ``timeout`` s; the message includes its exit code. The default is
    generous because it only bounds a start-up: on a starved machine importing numpy and
    pymavlink alone can take tens of seconds. ``preexec_fn`` runs in the child before it starts
    (the flight bridge passes :func:`foundation.processes.die_with_parent`, so its own mock dies with
    it; this package imports nothing from the planner).
    """
    argv = [python or sys.executable, "-m", "linksim", "autopilot", "--flavor", flavor,
            "--speedup", repr(float(speedup)), "--seed", str(int(seed))]
    argv += [arg for url in urls for arg in ("--url", url)]
    argv += [arg for url in unsigned_urls for arg in ("--unsigned-url", url)]
    if signing_key_file is not None:
        argv += ["--signing-key", str(signing_key_file)]
    argv += [str(a) for a in extra_args]
    run_env = dict(os.environ if env is None else env)
    run_env["PYTHONPATH"] = os.pathsep.join(
        [str(_REPO_ROOT)] + [p for p in run_env.get("PYTHONPATH", "").split(os.pathsep) if p])
    run_env["MAVLINK20"] = "1"
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=stderr, stdin=subprocess.DEVNULL,
                            env=run_env, text=True, bufsize=1, preexec_fn=preexec_fn)
    deadline = time.monotonic() + timeout
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    try:
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AutopilotLaunchError(f"mock autopilot (pid {proc.pid}) not ready within {timeout} s")
            if not sel.select(remaining):
                continue
            line = proc.stdout.readline()
            if not line:
                code = proc.wait(5)
                raise AutopilotLaunchError(f"mock autopilot exited with code {code} before it was ready")
            doc = _event(line, "ready")
            if doc is not None:
                links = [LinkInfo(**d) for d in doc["links"]]
                return AutopilotProcess(proc, links, doc)
    except BaseException:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        raise
    finally:
        sel.close()
