"""Cost of a hunting-branch point: the chord corrector against Newton's method.

A short branch of the hunting cycles of `bogie-s1002` (n = 12), optionally of `coach`
(n = 66), by `rj.continue_cycles` from a cycle found by simulation at 1.1 times the linear
critical speed (the centred equilibrium perturbed along the leading unstable eigenvector,
`--amplitude` of lateral motion of the leading wheelset, `--transient` seconds), with
`rj.Flow(Tsit5, rtol 1e-10, atol 1e-12)` and no special points located. The same PALC
settings as `continue_cycles`' default with each corrector Jacobian rule (`--rules`):
`chord` (`Chord(broyden=False)`), `broyden` (`Chord()`, the default on `CycleProblem`) and
`newton` (`FullNewton()`), and the Jacobian flow `continue_cycles` picks (`--jacobian-flow
auto`: 100x looser tolerances above 20 states) or `flow` itself (`same`).
For every run, first call (compilation included) and warm (the same call again): points,
wall time per point, Jacobians (monodromies) per point, primal residuals (chord iterations)
per point, the parameter range covered; at the start cycle for scale: one primal flow, one
dense monodromy (at `flow`), one corrector Newton iteration (residual and Jacobian as the
run evaluates them) and one residual. Models: any of `rj.vehicles` whose `v_lin` is in
`results/` (`_bench.v_lin`), e.g. `coach-3d` and `train-2`.

    python benchmarks/cycle_branch_cost.py                   # -> results/cycle_branch_cost.json
    python benchmarks/cycle_branch_cost.py --models bogie-s1002 coach --max-steps 12
    python benchmarks/cycle_branch_cost.py --models coach-3d train-2 --rules broyden --no-warm
"""

import argparse
import json
import os
import pathlib
import platform
import statistics
import time

os.environ.setdefault("EQX_ON_ERROR", "nan")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import diffrax as dfx  # noqa: E402
import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optimistix as optx  # noqa: E402
from _bench import hunting_start, v_lin  # noqa: E402

import railjax as rj  # noqa: E402
from railjax.continuation import Chord, FullNewton  # noqa: E402
from railjax.periodic import CycleProblem  # noqa: E402
from railjax.periodic._cycle_branch import jacobian_flow_for  # noqa: E402

HERE = pathlib.Path(__file__).parent
RESULTS = HERE / "results" / "cycle_branch_cost.json"


def start_cycle(name, model, ratio, amplitude, transient, flow):
    speed = ratio * v_lin(name)
    params, y_start, _, _ = hunting_start(model, speed, amplitude)
    f = model.vector_field
    k = model.layout.index("y_ws1" if "y_ws1" in model.state_names else "y_ws1_c1")
    section = rj.PoincareSection(index=k, value=0.0, direction=1)
    cyc = rj.find_cycle(f, jnp.asarray(y_start), params,
                        section=section, flow=flow, transient=transient)
    return speed, params, cyc


def timed(fn, repeats=3):
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs)


def run_branch(f, cyc, params, where, span, rule, max_steps, amp0, jacobian_flow):
    alg = rj.PALC(
        corrector=optx.Newton(rtol=1e-9, atol=1e-9),
        stepsize=rj.NewtonCountStepSize(ds=0.1, ds_min=1e-7, ds_max=1.0),
        u_scale=10.0 * amp0, p_scale=float(span[1] - span[0]) / 10, jacobian_rule=rule)
    primal, stamps = [], []

    def count(state):
        stamps.append((time.perf_counter(), bool(state.accepted)))
        if bool(state.accepted):
            primal.append(int(state.num_residual))

    t0 = time.perf_counter()
    cb = rj.continue_cycles(f, cyc, params, where, p_span=span, algorithm=alg,
                            max_steps=max_steps, events=(), callback=count,
                            jacobian_flow=jacobian_flow)
    wall = time.perf_counter() - t0
    k = int(cb.num_points)
    jacs = np.asarray(cb.newton_iterations[:k])
    # The first point is the start correction (Newton, no chord): reported apart. The time
    # of a step is the interval between callbacks (the first includes compilation), so the
    # median over the accepted steps after the first is a warm cost even in a first call.
    times = np.diff([t0] + [t for t, _ in stamps])
    acc = np.array([a for _, a in stamps], dtype=bool)
    later = times[1:][acc[1:]] if len(times) > 1 else np.array([])
    return {
        "step_median_s": float(np.median(later)) if later.size else float("nan"),
        "first_step_s": float(times[0]) if len(times) else float("nan"),
        "points": k,
        "steps": int(cb.num_steps),
        "result": str(cb.result),
        "wall_s": wall,
        "wall_per_point_s": wall / k,
        "jacobians_start": int(jacs[0]),
        "jacobians_per_point": float(np.mean(jacs[1:])) if k > 1 else float("nan"),
        "primal_per_point": float(np.mean(primal[1:])) if len(primal) > 1 else float("nan"),
        "jacobians_total": int(np.sum(jacs)),
        "primal_total": int(np.sum(primal)),
        "p_first": float(cb.p[0]),
        "p_last": float(cb.p[k - 1]),
        "p": [float(x) for x in np.asarray(cb.p[:k])],
        "period": [float(x) for x in np.asarray(cb.period[:k])],
    }


def measure(name, args, flow):
    model = rj.vehicles.load(name)
    f = model.vector_field
    t0 = time.perf_counter()
    speed, params, cyc = start_cycle(name, model, args.ratio, args.amplitude, args.transient,
                                     flow)
    row = {"model": name, "n": model.n_states, "speed_m_s": speed,
           "find_cycle_s": time.perf_counter() - t0,
           "start_result": str(cyc.result), "start_stable": bool(cyc.stable),
           "start_period_s": float(cyc.period),
           "start_amplitude_m": float(np.max(np.asarray(cyc.amplitude)))}
    print(row, flush=True)
    y = jnp.asarray(cyc.y0)
    period = jnp.asarray(cyc.period)
    primal = jax.jit(lambda yy, p: flow.flow(f, yy, p, period))
    mono = jax.jit(jax.jacfwd(lambda yy, p: flow.flow(f, yy, p, period)))
    jax.block_until_ready(primal(y, params))
    jax.block_until_ready(mono(y, params))
    row["primal_flow_s"] = timed(lambda: primal(y, params), args.repeats)
    row["monodromy_s"] = timed(lambda: mono(y, params), args.repeats)
    # One Newton iteration of the corrector: the residual at `flow` and the Jacobian at the
    # Jacobian flow (`continue_cycles`' choice for this model unless --jacobian-flow same).
    jflow = jacobian_flow_for(args.jacobian_flow, flow, model.n_states)
    row["jacobian_flow"] = None if jflow is None else {"rtol": jflow.rtol, "atol": jflow.atol}
    problem = CycleProblem(f, params, model.speed, cyc.section, flow, jacobian_flow=jflow)
    u = jnp.concatenate([y, period[None]])
    p0 = jnp.asarray(np.float64(speed))
    # The problem is a pytree holding arrays (the parameters): an argument, not a static.
    both = eqx.filter_jit(lambda pr, uu, pp: pr.residual_and_jacobian(uu, pp))
    resid = eqx.filter_jit(lambda pr, uu, pp: pr.residual(uu, pp))
    jax.block_until_ready(both(problem, u, p0))
    jax.block_until_ready(resid(problem, u, p0))
    row["newton_iteration_s"] = timed(lambda: both(problem, u, p0), args.repeats)
    row["residual_s"] = timed(lambda: resid(problem, u, p0), args.repeats)
    span = (speed - args.half_span, speed + args.half_span)
    amp0 = float(np.max(np.asarray(cyc.amplitude)))
    rules = {"chord": Chord(broyden=False), "broyden": Chord(), "newton": FullNewton()}
    for label in args.rules:
        rule = rules[label]
        jf = None if args.jacobian_flow == "same" else "auto"
        first = run_branch(f, cyc, params, model.speed, span, rule, args.max_steps, amp0, jf)
        warm = (run_branch(f, cyc, params, model.speed, span, rule, args.max_steps, amp0, jf)
                if args.warm else first)
        warm["first_call_s"] = first["wall_s"]
        warm["cost_per_point_in_monodromies"] = warm["wall_per_point_s"] / row["monodromy_s"]
        warm["step_in_monodromies"] = warm["step_median_s"] / row["monodromy_s"]
        row[label] = warm
        print(label, {k: v for k, v in warm.items() if k not in ("p", "period")}, flush=True)
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="*", default=["bogie-s1002"])
    ap.add_argument("--rules", nargs="*", default=["chord", "broyden", "newton"])
    ap.add_argument("--ratio", type=float, default=1.1, help="speed / v_lin")
    ap.add_argument("--amplitude", type=float, default=6e-3, help="m, y_ws1 of the start")
    ap.add_argument("--transient", type=float, default=3.0, help="s of simulation")
    ap.add_argument("--half-span", type=float, default=4.0, help="m/s either side")
    ap.add_argument("--max-steps", type=int, default=12)
    ap.add_argument("--repeats", type=int, default=3,
                    help="timings of the flow, monodromy and one Newton iteration (median)")
    ap.add_argument("--jacobian-flow", choices=["auto", "same"], default="auto",
                    help="the corrector's Jacobian flow: continue_cycles' default, or `flow`")
    ap.add_argument("--no-warm", dest="warm", action="store_false",
                    help="one run per rule (its time includes compilation)")
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args()
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    out = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
           "load_average_before": list(os.getloadavg()), "jax": jax.__version__,
           "solver": "Tsit5, rtol 1e-10, atol 1e-12", "args": vars(args), "rows": []}
    for name in args.models:
        out["rows"].append(measure(name, args, flow))
        out["load_average_after"] = list(os.getloadavg())
        pathlib.Path(args.out).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
