"""A second process's start: the cycle pipeline of `cycles.py` in fresh processes.

Each row is a new Python process that imports railjax and runs the whole pipeline of
`benchmarks/cycles.py` (equilibria through the Hopf point, branch switching, cycles through
the fold of cycles): without a store, then twice with `rj.use_kernel_store(dir)` on an empty
directory (process 1 compiles and stores, process 2 loads). Target (issue 3): process 2
<= 5 s. Reports wall time, import time and work time, and checks that the fold is the same.

Run: `python benchmarks/warm_start.py`; writes benchmarks/results/warm_start.json.
"""

import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent

_CHILD = r"""
import os, sys, time
T0 = time.perf_counter()
os.environ.setdefault("JAX_PLATFORMS", "cpu")
import jax
jax.config.update("jax_enable_x64", True)
sys.path.insert(0, sys.argv[1])
import railjax as rj
import cycles
if sys.argv[2] != "-":
    rj.use_kernel_store(sys.argv[2])
T1 = time.perf_counter()
eq, h, cb = cycles.pipeline()
(fold,) = cb.fold_points()
T2 = time.perf_counter()
import resource
ru = resource.getrusage(resource.RUSAGE_SELF)
cpu = ru.ru_utime + ru.ru_stime
print(f"{T1 - T0:.3f} {T2 - T1:.3f} {fold.p:.15f} {int(cb.num_points)} {cpu:.3f}")
"""


def run(store, env):
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", _CHILD, str(HERE), store], env=env,
                         capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-2000:])
    imports, work, fold, points, cpu = out.stdout.split()[-5:]
    return {"wall_s": wall, "cpu_s": float(cpu), "imports_s": float(imports),
            "work_s": float(work),
            "fold_p": float(fold), "cycle_points": int(points),
            "warnings": [ln for ln in out.stderr.splitlines() if "railjax:" in ln]}


def main():
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, store in (("no store", "-"), ("store, process 1", tmp),
                             ("store, process 2", tmp), ("store, process 3", tmp)):
            r = {"setup": label, **run(store, env)}
            rows.append(r)
            print(f"{label:18s} wall {r['wall_s']:6.2f} s = imports {r['imports_s']:5.2f} s + "
                  f"work {r['work_s']:6.2f} s (+ interpreter start), CPU {r['cpu_s']:6.2f} s; "
                  f"fold p = {r['fold_p']:.12f}"
                  + (f"; {r['warnings']}" if r["warnings"] else ""))
        files = sorted(p.name for p in pathlib.Path(tmp).glob("*.kernel"))
    out = {"load_avg": os.getloadavg(), "rows": rows, "kernels": files}
    path = HERE / "results" / "warm_start.json"
    path.write_text(json.dumps(out, indent=1))
    print(f"{len(files)} kernels stored; wrote {path}")


if __name__ == "__main__":
    main()
