"""ODE solvers inside `rj.Flow`: step counts and times, explicit vs implicit, and monodromy cost.

Measures, on a non-stiff problem (the subcritical Hopf normal form, 2 states) and a stiff one
(the same with a fast state z' = -1000 (z - r^2) feeding the growth rate, 3 states), over
t in [0, 20] at rtol = 1e-8, atol = 1e-10:

- steps (total / accepted / rejected) for Tsit5, Dopri8, Kvaerno5 and Kvaerno3 with the fixed
  stage root finder `rj.periodic.StageChord`, and Kvaerno5 with diffrax's default `VeryChord`
  (optimistix issue 221: rejects most steps with diffrax 0.7.2 / optimistix 0.1.0);
- compile time (first call minus a warm call) and warm run time (median of timeit.repeat,
  with jax.block_until_ready);
- the cost of the monodromy matrix (`jax.jacfwd` of the flow map w.r.t. y0) relative to one
  plain integration (target <= 3x).

Run: `python benchmarks/flow_solvers.py [--quick]`; writes benchmarks/results/flow_solvers.json.
Set EQX_ON_ERROR=nan before running when comparing with other codes (no host callbacks).
"""

import argparse
import json
import os
import pathlib
import platform
import time
import timeit

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import diffrax as dfx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

jax.config.update("jax_enable_x64", True)

import railjax as rj  # noqa: E402

RESULTS = pathlib.Path(__file__).parent / "results"
T1 = 20.0


def nonstiff(t, y, params):
    x, v = y[0], y[1]
    r2 = x * x + v * v
    g = params["mu"] + 2.0 * r2 - r2 * r2
    w = 1.0 + 0.1 * r2
    return jnp.stack([g * x - w * v, g * v + w * x])


def stiff(t, y, params):
    x, v, z = y[0], y[1], y[2]
    r2 = x * x + v * v
    g = params["mu"] + 2.0 * z - r2 * r2
    w = 1.0 + 0.1 * r2
    return jnp.stack([g * x - w * v, g * v + w * x, -1000.0 * (z - r2)])


def very_stiff(t, y, params):
    x, v, z = y[0], y[1], y[2]
    r2 = x * x + v * v
    g = params["mu"] + 2.0 * z - r2 * r2
    w = 1.0 + 0.1 * r2
    return jnp.stack([g * x - w * v, g * v + w * x, -1e5 * (z - r2)])


PROBLEMS = {
    "non-stiff (2 states)": (nonstiff, jnp.array([1.2, 0.0])),
    "stiff (3 states, rate 1e3)": (stiff, jnp.array([1.2, 0.0, 1.44])),
    "very stiff (3 states, rate 1e5)": (very_stiff, jnp.array([1.2, 0.0, 1.44])),
}


def solvers(quick):
    out = {
        "Tsit5": dfx.Tsit5(),
        "Kvaerno5+StageChord": rj.periodic.implicit_solver(dfx.Kvaerno5),
        "Kvaerno5 default VeryChord": dfx.Kvaerno5(),
    }
    if not quick:
        out["Dopri8"] = dfx.Dopri8()
        out["Kvaerno3+StageChord"] = rj.periodic.implicit_solver(dfx.Kvaerno3)
    return out


def timed(fn, *args, number=3, repeat=5):
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    warm = timeit.repeat(lambda: jax.block_until_ready(fn(*args)), number=number, repeat=repeat)
    run = float(np.median(warm)) / number
    return first - run, run


def measure(name, solver, problem, f, y0, params, repeat):
    # The default VeryChord rejects so many stiff steps that it needs a bigger budget.
    flow = rj.Flow(solver, rtol=1e-8, atol=1e-10, max_steps=1_000_000)

    plain = jax.jit(lambda y: flow.solve(f, y, params, 0.0, T1))
    compile_s, run_s = timed(lambda y: plain(y).ys, y0, repeat=repeat)
    sol = plain(y0)
    counts = {k: int(v) for k, v in rj.Flow.step_counts(sol).items()}

    mono = jax.jit(jax.jacfwd(lambda y: flow.flow(f, y, params, T1)))
    mono_compile_s, mono_run_s = timed(mono, y0, repeat=repeat)
    ok = bool(dfx.is_successful(sol.result))
    row = {
        "problem": problem, "solver": name, "ok": ok, **counts,
        "compile_s": compile_s, "run_ms": 1e3 * run_s,
        "monodromy_compile_s": mono_compile_s, "monodromy_run_ms": 1e3 * mono_run_s,
        "monodromy_over_plain": mono_run_s / run_s,
    }
    print(f"{problem:32s} {name:27s} steps {counts['num_steps']:7d} "
          f"(acc {counts['num_accepted']:6d} rej {counts['num_rejected']:6d})  "
          f"compile {compile_s:5.2f} s  run {1e3 * run_s:8.2f} ms  "
          f"jacfwd {1e3 * mono_run_s:8.2f} ms = {mono_run_s / run_s:4.1f}x"
          + ("" if ok else "  FAILED"))
    return row


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="3 solvers, fewer repeats")
    args = parser.parse_args()
    repeat = 3 if args.quick else 7
    params = {"mu": jnp.asarray(-0.5)}
    rows = []
    for problem, (f, y0) in PROBLEMS.items():
        for name, solver in solvers(args.quick).items():
            if problem.startswith("very") and name in ("Kvaerno5 default VeryChord", "Dopri8"):
                continue  # minutes of rejected (or stability-limited) steps; see rate 1e3
            rows.append(measure(name, solver, problem, f, y0, params, repeat))
    for problem in PROBLEMS:
        by = {r["solver"]: r for r in rows if r["problem"] == problem}
        ratio = by["Kvaerno5+StageChord"]["num_steps"] / by["Tsit5"]["num_steps"]
        line = f"{problem}: Kvaerno5+StageChord / Tsit5 steps = {ratio:.2f}"
        if "Kvaerno5 default VeryChord" in by:
            fix = by["Kvaerno5 default VeryChord"]["num_steps"] / by["Kvaerno5+StageChord"][
                "num_steps"]
            line += f"; default VeryChord / StageChord steps = {fix:.1f}"
        print(line)
    RESULTS.mkdir(exist_ok=True)
    meta = {"device": jax.devices()[0].device_kind, "cpu": platform.processor(),
            "load_avg": os.getloadavg(), "dtype": "float64", "t1": T1, "rows": rows,
            "EQX_ON_ERROR": os.environ.get("EQX_ON_ERROR", "raise")}
    (RESULTS / "flow_solvers.json").write_text(json.dumps(meta, indent=1))


if __name__ == "__main__":
    main()
