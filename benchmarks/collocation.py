"""Collocation against shooting on the exact stiff problem: accuracy and warm time by mesh.

The subcritical Hopf normal form with a fast state `z' = -1000 (z - r^2)` (tests/helpers.py,
`stiff_hopf_field`): Hopf point at mu = 0, fold of cycles at mu = -1, exact cycles and
multipliers (`stiff_cycle`). For each mesh `Collocation(N, m)`, and for shooting with
Kvaerno5 at rtol 1e-10 (the compare benchmark's setting), the whole `continue_cycles` run
from the Hopf point over mu in [-1.2, 0] (80 steps at most):

- `warm_s`: median of `--repeats` warm calls (the first call, compilation included, apart);
- `fold_err`: |located fold - (-1)|;
- `mult_err`: the largest relative error of the slow nontrivial multiplier over the points
  with -1 < mu < 0, against `stiff_cycle`;
- `fast_mult`: the largest fast multiplier (exactly exp(-1000 T) = 0 in float64).

    python benchmarks/collocation.py [--repeats 3] [--no-shooting]

-> `results/collocation.json`.
"""

import argparse
import json
import os
import pathlib
import statistics
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import helpers  # noqa: E402

import railjax as rj  # noqa: E402

MESHES = [(8, 4), (12, 6), (16, 5), (16, 6), (20, 6), (32, 6)]


def lens(p):
    return p["mu"]


def run(method, h, params):
    flow = rj.Flow(rj.periodic.implicit_solver(), rtol=1e-10, atol=1e-12)
    return rj.continue_cycles(helpers.stiff_hopf_field, h, params, lens, p_span=(-1.2, 0.0),
                              flow=flow, max_steps=80, method=method)


def errors(cb):
    mult, fast = [], []
    amp = np.asarray(cb.amplitude[:, 0])
    for k, mu in enumerate(np.asarray(cb.p)):
        if not -1.0 < mu < 0.0:
            continue
        ex = helpers.stiff_cycle(float(mu), "unstable" if amp[k] < 1 else "stable")
        m = np.asarray(cb.multipliers[k])
        nt = np.delete(m, np.argmin(np.abs(m - 1)))
        mult.append(abs(np.max(np.abs(nt)) - ex["slow_multiplier"])
                    / max(1.0, ex["slow_multiplier"]))
        fast.append(float(np.min(np.abs(nt))))
    folds = cb.fold_points()
    return {"points": int(cb.num_points),
            "fold_err": abs(folds[0].p + 1.0) if folds else None,
            "mult_err": max(mult), "fast_mult": max(fast)}


def measure(method, h, params, repeats):
    t0 = time.perf_counter()
    cb = run(method, h, params)
    first = time.perf_counter() - t0
    warm = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        cb = run(method, h, params)
        warm.append(time.perf_counter() - t0)
    out = {"first_s": first, "warm_s": statistics.median(warm) if warm else None}
    out.update(errors(cb))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-shooting", action="store_true")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "collocation.json"))
    args = ap.parse_args()
    params = helpers.subcritical_params(-0.5)
    br = rj.continue_equilibria(helpers.stiff_hopf_field, jnp.zeros(3), params, lens,
                                p_span=(-0.5, 0.5), ds=0.07, ds_max=0.1)
    (h,) = br.hopf_points()
    rows = []
    for n_int, deg in MESHES:
        row = {"method": f"collocation {n_int}x{deg}", "unknowns": n_int * deg * 3 + 1}
        row.update(measure(rj.Collocation(n_int, deg), h, params, args.repeats))
        rows.append(row)
        print(json.dumps(row), flush=True)
    if not args.no_shooting:
        row = {"method": "shooting, Kvaerno5 rtol 1e-10", "unknowns": 4}
        row.update(measure("shooting", h, params, max(1, min(args.repeats, 2))))
        rows.append(row)
        print(json.dumps(row), flush=True)
    out = {"date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
           "loadavg": os.getloadavg(), "rows": rows}
    pathlib.Path(args.out).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
