"""The number of threads of JAX's CPU backend.

railjax's programs are long loops of small operations (a vector field of a few hundred
states, its coloured Jacobian, an `(n, n + 1)` sensitivity matrix). XLA's CPU backend
spreads the operations of such a loop over a thread pool as large as the machine, and on
mid-size models handing each small operation between threads costs more than it saves: on
this project's 2-core machine one thread runs the steps of a whole critical-speed run of
the 66-state coach and the 114-state coach-3d in 0.6-0.75x the time of two, and with
the same time at every repetition (with two threads the same program's time varies by up
to 2x from run to run). Compilation runs on the same pool and takes 1.3x (coach-3d) to
2.2x (228-state train-2) as long with one thread, and train-2's steps gain nothing
(`benchmarks/README.md`, "v22"): the default stays JAX's, one thread per CPU.

The pool is sized once, when JAX creates its backends (at the first computation of the
process), from the CPUs the process may run on: `set_cpu_threads(n)` creates them while
the calling thread is confined to `n` CPUs, then gives it back all of its CPUs (the
backends' threads keep the `n`; Python and NumPy are not restricted).
"""

import os

from . import _compat


def set_cpu_threads(threads=1) -> bool:
    """Create JAX's backends with `threads` CPU threads for their computations.

    Call it before any JAX computation of the process (the command line does for its
    `--threads`); afterwards it cannot change anything.

    **Arguments:**

    - `threads`: a positive number of threads.

    **Returns:** `True` if the backends were created so; `False` where nothing was done:
    JAX's backends existed already, the platform cannot restrict a thread to some CPUs
    (only Linux can), or `threads` is at least the number of CPUs available.
    """
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be a positive integer, got {threads!r}")
    if not hasattr(os, "sched_setaffinity") or _compat.backends_initialized():
        return False
    cpus = os.sched_getaffinity(0)
    if threads >= len(cpus):
        return False
    import jax

    os.sched_setaffinity(0, set(sorted(cpus)[:threads]))
    try:
        jax.devices()  # creates the backends, and their thread pools with `threads` threads
    finally:
        os.sched_setaffinity(0, cpus)
    return True
