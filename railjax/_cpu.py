"""The number of threads of JAX's CPU backend.

railjax's programs are long loops of small operations (a vector field of a few hundred
states, its coloured Jacobian, an `(n, n + 1)` sensitivity matrix). XLA's CPU backend
spreads the operations of such a loop over a thread pool as large as the machine, and
handing each small operation between threads costs more than it saves: on this project's
2-core machine one thread runs a coach-3d shooting Jacobian, a residual and a whole branch
step in 0.55-0.75x the time of two (`benchmarks/README.md`, "v22"), and with the same
time at every repetition (with two threads the same program's time varies by up to 2x from
run to run). Compilation runs on the same pool and takes about 1.3x as long with one
thread, so a run dominated by its steps (a large model, or any model once the kernel store
is warm) gains, and a short one of a small model loses a little.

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
