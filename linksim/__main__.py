import os

# One BLAS/OpenMP thread per process, set before numpy and scipy load their libraries (a value
# the user set is kept): the check's parallelism is its worker processes, and a BLAS thread pool
# in each of them would only oversubscribe the cores.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

from foundation.cli import run_command  # noqa: E402  (after the thread settings)
from linksim.cli import main  # noqa: E402

raise SystemExit(run_command(main))
