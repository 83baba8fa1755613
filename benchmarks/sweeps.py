"""Sweeps of critical speeds of the bogie: vmapped batches against a Python loop, and gradients.

Maps `v_lin` over primary longitudinal (yaw) stiffness x primary lateral stiffness
(`--grid 32`, default) and `v_nlin` over a smaller grid (`--grid-nlin 16`), each point one
direct solve of the Hopf / fold-of-cycles system started from the nominal bogie's critical
point (`rj.sweep` = chunked, sharded `jax.vmap`). Reports total time, per-point time against a
loop of single jitted calls (target >= 5x throughput), and the cost of `jax.grad` of `v_lin`
and `v_nlin` relative to one evaluation (target <= 3x). Writes benchmarks/results/sweeps.json.

Run: `python benchmarks/sweeps.py [--grid 32] [--grid-nlin 16] [--loop 16]`.
"""

import argparse
import json
import os
import pathlib
import platform
import statistics
import time
import timeit

os.environ.setdefault("JAX_PLATFORMS", "cpu")
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import railjax as rj  # noqa: E402


def k_x(p):
    return p.vehicle.primary.k_x


def k_y(p):
    return p.vehicle.primary.k_y


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--grid", type=int, default=32)
    ap.add_argument("--grid-nlin", type=int, default=16)
    ap.add_argument("--loop", type=int, default=16, help="points in the Python-loop baseline")
    ap.add_argument("--batch", type=int, default=64)
    args = ap.parse_args()
    model = rj.vehicles.load("bogie")
    t0 = time.perf_counter()
    cs = rj.critical_speeds(model, v_range=(20.0, 120.0), cycles=args.grid_nlin > 0)
    t_cs = time.perf_counter() - t0
    print(f"critical_speeds: v_lin={cs.v_lin:.4f} v_nlin={cs.v_nlin:.4f} m/s ({t_cs:.1f} s)")
    p0 = model.params
    kx0, ky0 = float(k_x(p0)), float(k_y(p0))
    out = {"device": str(jax.devices()[0]), "n_devices": len(jax.devices()),
           "machine": platform.machine(), "jax": jax.__version__,
           "v_lin": cs.v_lin, "v_nlin": cs.v_nlin, "critical_speeds_s": t_cs}

    def v_lin(p):
        return rj.linear_critical_speed(model, p, cs.hopf_guess)[0]

    def v_nlin(p):
        return rj.nonlinear_critical_speed(model, p, cs.fold_guess)[0]

    for name, fn, n in (("v_lin", v_lin, args.grid), ("v_nlin", v_nlin, args.grid_nlin)):
        if n <= 0 or (name == "v_nlin" and cs.fold_guess is None):
            continue
        axes = (np.linspace(0.5, 1.5, n) * kx0, np.linspace(0.5, 1.5, n) * ky0)
        t0 = time.perf_counter()
        res = rj.sweep(fn, p0, (k_x, k_y), axes, names=("k_x", "k_y"),
                       batch_size=args.batch)
        total = time.perf_counter() - t0
        # Loop baseline: one jitted single-point call per grid point (compiled once).
        single = jax.jit(lambda a, b: fn(eqx.tree_at(k_y, eqx.tree_at(k_x, p0, a), b)))
        pts = [(jnp.asarray(a), jnp.asarray(b)) for a, b in
               zip(np.ravel(np.meshgrid(*axes, indexing="ij")[0])[: args.loop],
                   np.ravel(np.meshgrid(*axes, indexing="ij")[1])[: args.loop])]
        jax.block_until_ready(single(*pts[0]))
        t0 = time.perf_counter()
        for a, b in pts:
            jax.block_until_ready(single(a, b))
        loop_per_point = (time.perf_counter() - t0) / len(pts)
        # Warm sweep time (the compiled chunk reused).
        t0 = time.perf_counter()
        rj.sweep(fn, p0, (k_x, k_y), axes, batch_size=args.batch)
        warm = time.perf_counter() - t0
        # Gradient w.r.t. all parameters vs one evaluation.
        val = jax.jit(fn)
        grad = jax.jit(jax.grad(fn))
        jax.block_until_ready(val(p0))
        jax.block_until_ready(grad(p0))
        t_val = statistics.median(timeit.repeat(lambda: jax.block_until_ready(val(p0)),
                                                number=1, repeat=3))
        t_grad = statistics.median(timeit.repeat(lambda: jax.block_until_ready(grad(p0)),
                                                 number=1, repeat=3))
        out[name] = {
            "grid": [n, n], "ok": int(res.ok.sum()), "first_sweep_s": total,
            "warm_sweep_s": warm, "warm_per_point_s": warm / n**2,
            "loop_per_point_s": loop_per_point,
            "throughput_ratio": loop_per_point / (warm / n**2),
            "eval_s": t_val, "grad_s": t_grad, "grad_over_eval": t_grad / t_val,
            "range": [float(np.nanmin(res.outputs)), float(np.nanmax(res.outputs))],
        }
        print(name, json.dumps(out[name]))
    path = pathlib.Path(__file__).parent / "results" / f"sweeps_{args.grid}x{args.grid_nlin}.json"
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
