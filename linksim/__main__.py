from foundation.cli import run_command
from linksim.cli import main

raise SystemExit(run_command(main))
