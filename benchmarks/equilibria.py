"""Equilibrium continuation: compile time, warm time per step, steps and Newton iterations.

Run: `python benchmarks/equilibria.py [--repeat 5]`. Writes benchmarks/results/equilibria.json.
Problems: fold normal form, subcritical Hopf (Cartesian), supercritical Stuart-Landau,
pitchfork, Bratu with n = 50 unknowns. The first call includes compiling the step, the
finalisation (detection + location of special points) and the Lyapunov coefficient.
Targets (issue 2): warm <= 5 ms per step for n <= 10; first call <= 10 s with Hopf location.
"""

import argparse
import json
import os
import pathlib
import platform
import statistics
import sys
import time
import timeit

os.environ.setdefault("JAX_PLATFORMS", "cpu")
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
from helpers import (  # noqa: E402
    bratu_field,
    fold_field,
    hopf_cartesian,
    pitchfork_field,
    subcritical_params,
    supercritical_params,
)

import railjax as rj  # noqa: E402


def _mu(p):
    return p["mu"]


def _lam(p):
    return p["lam"]


PROBLEMS = {
    "fold": (fold_field, jnp.array([-2.0]), {"mu": jnp.array(-1.0)}, _mu, (-1.0, 1.0), 0.05, 0.2),
    "hopf_subcritical": (hopf_cartesian, jnp.zeros(2), subcritical_params(-0.5), _mu,
                         (-0.5, 0.5), 0.05, 0.1),
    "hopf_supercritical": (hopf_cartesian, jnp.zeros(2), supercritical_params(-0.5), _mu,
                           (-0.5, 0.5), 0.05, 0.1),
    "pitchfork": (pitchfork_field, jnp.zeros(1), {"mu": jnp.array(-0.5)}, _mu, (-0.5, 0.5),
                  0.05, 0.1),
    "bratu_n50": (bratu_field, jnp.zeros(50), {"lam": jnp.array(0.1)}, _lam, (0.05, 4.0), 0.2,
                  1.0),
}


def bench(name, repeat):
    f, y0, params, lens, span, ds, ds_max = PROBLEMS[name]

    def run():
        br = rj.continue_equilibria(f, y0, params, lens, p_span=span, ds=ds, ds_max=ds_max,
                                    max_steps=300)
        jax.block_until_ready(br.p)
        return br

    t0 = time.perf_counter()
    br = run()
    first = time.perf_counter() - t0
    times = timeit.repeat(run, number=1, repeat=repeat)
    warm = statistics.median(times)
    steps = int(br.num_steps)
    return {
        "n": int(y0.shape[0]),
        "first_call_s": first,
        "warm_branch_s": warm,
        "warm_ms_per_step": 1e3 * warm / max(steps, 1),
        "steps": steps,
        "points": int(br.num_points),
        "newton_iterations": int(np.sum(br.newton_iterations)),
        "special_points": [(s.kind, round(s.p, 12)) for s in br.special_points],
        "result": str(br.result),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--only", nargs="*", default=list(PROBLEMS))
    args = ap.parse_args()
    out = {"device": str(jax.devices()[0]), "dtype": "float64", "machine": platform.processor()
           or platform.machine(), "jax": jax.__version__, "results": {}}
    for name in args.only:
        r = bench(name, args.repeat)
        out["results"][name] = r
        print(f"{name:20s} n={r['n']:3d} first={r['first_call_s']:.2f}s "
              f"warm={r['warm_branch_s'] * 1e3:.1f}ms ({r['warm_ms_per_step']:.2f} ms/step) "
              f"steps={r['steps']} newton={r['newton_iterations']} {r['special_points']}")
    path = pathlib.Path(__file__).parent / "results" / "equilibria.json"
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
