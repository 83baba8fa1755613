"""The full limit-cycle pipeline on the exact subcritical Hopf problem: first call and warm.

Equilibria through the Hopf point (located, with its Lyapunov coefficient), branch switching
onto the unstable cycles, through the fold of cycles at mu = -1 (located on its extended
system) onto the stable branch. Run: `python benchmarks/cycles.py [--repeat 3]`; writes
benchmarks/results/cycles.json. Targets (issue 3): <= 1 s warm, <= 15 s first call on the
2-core CPU. Reports errors against the exact answers and work counts, wall and CPU time
(`time.process_time`, all threads: the fairer figure on a shared, loaded machine).
"""

import argparse
import json
import os
import pathlib
import platform
import statistics
import sys
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import diffrax as dfx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
from helpers import hopf_cartesian, subcritical_cycle, subcritical_params  # noqa: E402

import railjax as rj  # noqa: E402


def _mu(p):
    return p["mu"]


def pipeline():
    params = subcritical_params(-0.5)
    eq = rj.continue_equilibria(hopf_cartesian, jnp.zeros(2), params, _mu, p_span=(-0.5, 0.5),
                                ds=0.07, ds_max=0.1)
    (h,) = eq.hopf_points()
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    cb = rj.continue_cycles(hopf_cartesian, h, params, _mu, p_span=(-1.2, -0.02), flow=flow,
                            max_steps=80)
    return eq, h, cb


def errors(h, cb):
    r = np.asarray(cb.amplitude[:, 0])
    amp, per = [], []
    for k, mu in enumerate(np.asarray(cb.p)):
        ex = subcritical_cycle(mu, "unstable" if r[k] < 1 else "stable")
        amp.append(abs(r[k] - ex["r"]))
        per.append(abs(float(cb.period[k]) - ex["period"]))
    (fold,) = cb.fold_points()
    return {"hopf_p_error": abs(h.p), "fold_p_error": abs(fold.p + 1.0),
            "max_amplitude_error": max(amp), "max_period_error": max(per)}


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    c0, t0 = time.process_time(), time.perf_counter()
    eq, h, cb = pipeline()
    first, first_cpu = time.perf_counter() - t0, time.process_time() - c0
    warm, warm_cpu = [], []
    for _ in range(args.repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        pipeline()
        warm.append(time.perf_counter() - t0)
        warm_cpu.append(time.process_time() - c0)
    out = {
        "device": str(jax.devices()[0]), "machine": platform.machine(), "jax": jax.__version__,
        "load_avg_1min": os.getloadavg()[0],
        "first_call_s": first, "first_call_cpu_s": first_cpu,
        "warm_s_median": statistics.median(warm), "warm_cpu_s_median": statistics.median(warm_cpu),
        "equilibrium_steps": int(eq.num_steps), "cycle_steps": int(cb.num_steps),
        "cycle_points": int(cb.num_points),
        "cycle_newton_iterations": int(np.sum(cb.newton_iterations)),
        **errors(h, cb),
    }
    for k, v in out.items():
        print(f"{k:28s} {v}")
    path = pathlib.Path(__file__).parent / "results" / "cycles.json"
    path.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
