"""rclpy nodes: each turns messages into core calls and back, nothing more.

Importing this package (before numpy loads in a node process) keeps OpenBLAS to one thread,
unless the user's environment says otherwise. Its thread pool spins while it waits for
work, and a node's threads run SCHED_FIFO (io/scheduling.py): when the model rebuild thread
(io/model_rebuild.py) called a threaded BLAS routine, the estimator's process froze for good
in the graph. The graph's matrices (at most a few hundred rows, the condensed MPC) gain
nothing from a second thread on a 2-core station.
"""

import os

for _name in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS'):
    os.environ.setdefault(_name, '1')
