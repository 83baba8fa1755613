"""Cost of the vehicle models: one vector-field evaluation and one simulated second.

For each model: the compile time of the jitted field; the wall time of one jitted call
(includes JAX's dispatch of the whole parameter PyTree, which dominates for the models that
carry contact tables); the compute time of one evaluation inside a compiled loop (what an
ODE solver or a continuation step pays); and one second of simulated running from a 3 mm
lateral kick of the leading wheelset at the model's default speed, via `rj.simulate`
(compile and warm run timed separately, with the ODE step count).

    python benchmarks/vehicles.py                      # all models, Kvaerno5 rtol 1e-6
    python benchmarks/vehicles.py --models coach --solver tsit5

Targets (issue 5): coach field <= 100 us, one simulated second of the coach <= 2 s.
"""

import argparse
import os
import time
import timeit

os.environ.setdefault("EQX_ON_ERROR", "nan")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import diffrax as dfx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import railjax.vehicles as rv  # noqa: E402
from railjax.periodic import Flow  # noqa: E402

N_LOOP = 2000


def field_costs(model, y):
    f = model.vector_field
    fj = jax.jit(f)
    t0 = time.perf_counter()
    jax.block_until_ready(fj(0.0, y, model.params))
    compile_s = time.perf_counter() - t0
    call = min(timeit.repeat(lambda: jax.block_until_ready(fj(0.0, y, model.params)),
                             number=200, repeat=5)) / 200

    @jax.jit
    def loop(y, p):
        # Feed each output back (scaled to stay put) so no evaluation can be hoisted.
        def body(i, acc):
            return acc + 1e-12 * f(0.0, y + 1e-9 * acc, p)

        return jax.lax.fori_loop(0, N_LOOP, body, jnp.zeros_like(y))

    jax.block_until_ready(loop(y, model.params))
    inner = min(timeit.repeat(lambda: jax.block_until_ready(loop(y, model.params)),
                              number=1, repeat=5)) / N_LOOP
    return compile_s, call, inner


def simulated_second(model, y, flow):
    t0 = time.perf_counter()
    sim = rv.simulate(model, y, (0.0, 1.0), flow=flow, segment=1.0)
    jax.block_until_ready(sim.ys)
    first = time.perf_counter() - t0
    runs = []
    for _ in range(3):
        t0 = time.perf_counter()
        sim = rv.simulate(model, y, (0.0, 1.0), flow=flow, segment=1.0)
        jax.block_until_ready(sim.ys)
        runs.append(time.perf_counter() - t0)
    return first - np.median(runs), float(np.median(runs)), int(sim.num_steps), bool(sim.success)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="*", default=["rjx-w1", "bogie", "bogie-s1002", "coach"])
    ap.add_argument("--solver", choices=["kvaerno5", "tsit5"], default="kvaerno5")
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--atol", type=float, default=1e-9)
    args = ap.parse_args()
    if args.solver == "tsit5":
        flow = Flow(dfx.Tsit5(), rtol=args.rtol, atol=args.atol)
    else:
        flow = Flow(rtol=args.rtol, atol=args.atol)
    print(f"device: {jax.devices()[0].device_kind}, dtype float64, solver {args.solver}, "
          f"rtol {args.rtol:g}, atol {args.atol:g}")
    header = (f"{'model':<12} {'states':>6} {'compile s':>9} {'call us':>8} {'eval us':>8} "
              f"{'sim compile s':>13} {'1 s sim s':>9} {'steps':>6}")
    print(header)
    for name in args.models:
        model = rv.load(name)
        y = model.y0().at[0].set(3e-3)
        c, call, inner = field_costs(model, y)
        sc, run, steps, ok = simulated_second(model, y, flow)
        flag = "" if ok else "  (FAILED)"
        print(f"{name:<12} {model.n_states:>6} {c:>9.2f} {call * 1e6:>8.1f} {inner * 1e6:>8.2f} "
              f"{sc:>13.2f} {run:>9.3f} {steps:>6}{flag}", flush=True)


if __name__ == "__main__":
    main()
