"""The largest Floquet modulus of each accepted point of train-2's hunting branch, defaults.

Runs `critical_speeds(train-2)` for its first 71 accepted cycle points (to 76.5 m/s) and
prints, per point: p, max |mu|, the count of |mu| > 1 and of |mu| > 2 (the point's
multipliers as the run reports them, from its coarse-grid Jacobian).

    python benchmarks/train2_multipliers.py [KERNEL_STORE]   # -> stdout
"""
import os
import sys
import time

os.environ.setdefault("EQX_ON_ERROR", "nan")
import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import railjax as rj  # noqa: E402

if len(sys.argv) > 1:
    rj.use_kernel_store(sys.argv[1])
rows = []
def cb(state):
    if bool(state.accepted):
        mu = np.abs(np.asarray(state.observed["multipliers"]))
        rows.append((float(state.p), float(np.sort(mu)[-1]), int(np.sum(mu > 1.0 + 1e-6)),
                     int(np.sum(mu > 2.0))))
        print(len(rows), round(rows[-1][0], 4), round(rows[-1][1], 4), rows[-1][2], rows[-1][3],
              flush=True)
    return len(rows) > 70
t0 = time.time()
rj.critical_speeds(rj.vehicles.load("train-2"), v_range=(20.0, 160.0), callback=cb)
print("wall", time.time() - t0)
