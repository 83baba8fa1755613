"""What limits the integration steps of coach-3d's flange-contact orbits.

A flange-contact hunting motion of `coach-3d` at 150 m/s (the centred equilibrium with every
wheelset shifted 4 mm, simulated 3 s with Tsit5 at rtol 1e-8), then one stretch of 0.17 s
(about a period) from its end state, integrated

- with Tsit5 at rtol 1e-10 / atol 1e-12 (the shooting flow) on the default contact table
  (0.01 mm knots, 0.1 mm smoothing) and on tables with 0.02 and 0.04 mm knots and with 0.2 mm
  smoothing: whether the spline knots or the smoothing of the flange jump set the steps;
- with Tsit5 and Dopri8 at rtol 1e-10, 1e-9, 1e-8, and Tsit5 with a PI step-size controller
  (`pcoeff=0.3, icoeff=0.4`): accepted and rejected steps, warm wall time (median of
  `--repeats`), and the end state's distance from a Dopri8 rtol 1e-12 reference;
- and, on the accepted steps of the 1e-10 Tsit5 run, which state component dominates the
  error estimate of each step (the Tsit5 step redone from the saved step start).

    python benchmarks/flange_steps.py [--repeats 3]   # -> results/flange_steps.json
"""

import argparse
import collections
import json
import os
import pathlib
import time

os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import diffrax as dfx  # noqa: E402
import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import railjax as rj  # noqa: E402
from railjax import contact as rc  # noqa: E402

HERE = pathlib.Path(__file__).parent
SPAN = 0.17


def flange_state(model, params):
    y0 = np.array(model.y0())
    for i, name in enumerate(model.state_names):
        if name.startswith("y_ws"):
            y0[i] = 0.004
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-8, atol=1e-10)
    return flow.flow(model.vector_field, jnp.asarray(y0), params, 3.0)


def table_variant(params, knots, smoothing):
    wr = params.vehicle.wheel_rail
    table = rc.contact_geometry(
        rc.s1002(), rc.uic60(inclination=float(wr.inclination)), gauge=float(wr.gauge),
        flange_back=float(wr.flange_back), r0=float(wr.r0),
        normal_load=float(wr.reference_load), y=np.linspace(-0.012, 0.012, knots),
        smoothing=smoothing)
    return eqx.tree_at(lambda p: p.vehicle.wheel_rail.table, params, table)


def run(f, y, params, solver, rtol, pid, repeats):
    controller = dfx.PIDController(rtol=rtol, atol=rtol / 100, **pid)
    flow = rj.Flow(solver, stepsize_controller=controller)
    solve = jax.jit(lambda y, p: flow.solve(f, y, p, 0.0, SPAN))
    sol = jax.block_until_ready(solve(y, params))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sol = jax.block_until_ready(solve(y, params))
        times.append(time.perf_counter() - t0)
    return sol, float(np.median(times))


def dominant_components(model, f, y, params):
    rtol, atol = 1e-10, 1e-12
    flow = rj.Flow(dfx.Tsit5(), rtol=rtol, atol=atol)
    sol = flow.solve(f, y, params, 0.0, SPAN, saveat=dfx.SaveAt(steps=True))
    n = int(sol.stats["num_accepted_steps"])
    ts = np.concatenate([[0.0], np.asarray(sol.ts[:n])])
    ys = np.concatenate([np.asarray(y)[None], np.asarray(sol.ys[:n])])
    solver, term = dfx.Tsit5(), dfx.ODETerm(f)

    def scaled_error(t0, t1, y0):
        state = solver.init(term, t0, t1, y0, params)
        y1, err, _, _, _ = solver.step(term, t0, t1, y0, params, state, False)
        return err / (atol + rtol * jnp.maximum(jnp.abs(y0), jnp.abs(y1)))

    err = np.asarray(jax.jit(jax.vmap(scaled_error))(ts[:-1], ts[1:], ys[:-1])) ** 2
    names = model.state_names
    counts = collections.Counter(names[i] for i in err.argmax(axis=1))
    share = err.sum(axis=0) / err.sum()
    order = np.argsort(-share)[:12]
    h = np.diff(ts)
    return {"steps": n, "h_median": float(np.median(h)), "h_min": float(h.min()),
            "dominant_counts": counts.most_common(12),
            "error_share": [(names[i], float(share[i])) for i in order]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(HERE / "results" / "flange_steps.json"))
    args = ap.parse_args()
    load0 = os.getloadavg()
    model = rj.vehicles.load("coach-3d")
    params = model.with_speed(150.0).params
    f = model.vector_field
    y = flange_state(model, params)
    reference, _ = run(f, y, params, dfx.Dopri8(), 1e-12, {}, 1)
    y_ref = np.asarray(reference.ys[-1])
    rows = []

    def record(label, sol, wall):
        row = {"case": label, "accepted": int(sol.stats["num_accepted_steps"]),
               "rejected": int(sol.stats["num_rejected_steps"]), "wall_s": wall,
               "error_vs_reference": float(np.max(np.abs(np.asarray(sol.ys[-1]) - y_ref)))}
        rows.append(row)
        print(f"{label:38s} {row['accepted']:6d} + {row['rejected']:5d} rejected  "
              f"{wall:6.3f} s  error {row['error_vs_reference']:.2e}", flush=True)

    for knots, smoothing in ((2401, 1e-4), (1201, 1e-4), (601, 1e-4), (2401, 2e-4)):
        p = params if (knots, smoothing) == (2401, 1e-4) else table_variant(params, knots,
                                                                           smoothing)
        sol, wall = run(f, y, p, dfx.Tsit5(), 1e-10, {}, args.repeats)
        label = f"Tsit5 1e-10, {24.0 / (knots - 1):.2f} mm knots, {smoothing * 1e3:.1f} mm"
        if (knots, smoothing) != (2401, 1e-4):
            # Another table is another orbit: its error is not the method's.
            label += " (other table)"
        record(label, sol, wall)
    for rtol in (1e-10, 1e-9, 1e-8):
        for name, solver, pid in (("Tsit5", dfx.Tsit5(), {}),
                                  ("Tsit5 PI(0.3, 0.4)", dfx.Tsit5(),
                                   {"pcoeff": 0.3, "icoeff": 0.4}),
                                  ("Dopri8", dfx.Dopri8(), {})):
            sol, wall = run(f, y, params, solver, rtol, pid, args.repeats)
            record(f"{name} {rtol:g}", sol, wall)
    dom = dominant_components(model, f, y, params)
    print("error estimate dominated by:", dom["dominant_counts"][:6], flush=True)
    out = {"load_start": load0, "load_end": os.getloadavg(), "speed": 150.0, "span_s": SPAN,
           "rows": rows, "error_components": dom}
    pathlib.Path(args.out).write_text(json.dumps(out, indent=1))
    print("wrote", args.out)


if __name__ == "__main__":
    main()
