"""hitl-rig: a hardware-in-the-loop rig for a quadrotor carrying a suspended payload."""

import os

# One BLAS thread, as every node process has (rig/nodeproc.py), also for lockstep, sweeps and
# tests in one process: the rig's matrices are small (~100 x 100), and on 2 cores a second
# OpenBLAS thread spin-waits against the other work (measured: the MPC's set-up 0.21 s with
# one thread, 0.9-2.8 s with two on a busy machine). Effective when rig is imported before
# numpy; a value the user set wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

__version__ = "0.1.0"
