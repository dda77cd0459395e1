import os
import signal
import sys

# One BLAS thread, set before numpy loads: OpenBLAS's worker threads start at import and their
# caller spin-waits for them, which under SCHED_FIFO was seen to hang a realtime fleet
# (shoal/runtime/sched.py). Small matrices gain nothing from them either.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def _stopped_in_start_up(signum: int, frame: object) -> None:
    # a fleet process asked to stop before its Node took over SIGTERM (shoal/runtime/node.py) has no
    # state to save yet: it ends cleanly instead of dying of the signal (exit -15)
    print(f"shoal: stopped by signal {signum} during start-up", file=sys.stderr, flush=True)
    raise SystemExit(0)


signal.signal(signal.SIGTERM, _stopped_in_start_up)

from shoal.cli import main  # noqa: E402  (after the handler: the imports take seconds)

sys.exit(main())
