from foundation.cli import run_command
from verify.cli import main

raise SystemExit(run_command(main))
