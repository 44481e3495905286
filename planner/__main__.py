from foundation.cli import run_command
from planner.cli import main

raise SystemExit(run_command(main))
