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

`python benchmarks/flow_solvers.py --warm-start` instead measures how fast a *second* process
gets a `find_cycle` result: each setup (no cache; persistent cache with EQX_ON_ERROR=raise;
with EQX_ON_ERROR=nan; jax.export of the Newton kernel + cache + nan) runs the same child
script twice in fresh processes with a fresh cache directory. Needs `flatbuffers` for export.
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


_CHILD = r"""
import os, sys, time
T0 = time.perf_counter()
mode, cache = sys.argv[1], sys.argv[2]
import jax
jax.config.update("jax_enable_x64", True)
if mode != "nocache":
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
import jax.numpy as jnp
import optimistix as optx
import railjax as rj
from railjax.periodic._cycle import _residual_and_jacobian

def field(t, y, p):
    x, v = y[0], y[1]
    r2 = x * x + v * v
    g = p["mu"] + 2.0 * r2 - r2 * r2
    w = 1.0 + 0.1 * r2
    return jnp.stack([g * x - w * v, g * v + w * x])

params = {"mu": jnp.asarray(-0.5)}
T1 = time.perf_counter()
if mode == "export":
    flow, sec = rj.Flow(), rj.PoincareSection()

    def shoot(u0, params, t_lo, t_hi):
        fn = _residual_and_jacobian(flow, field, sec)
        inf = jnp.full(u0.shape[:1], jnp.inf)
        opts = {"lower": (-inf).at[-1].set(t_lo), "upper": inf.at[-1].set(t_hi)}
        sol = optx.root_find(fn, optx.Newton(rtol=1e-9, atol=1e-9), u0, params,
                             has_aux=True, options=opts, max_steps=30, throw=False)
        return sol.value, sol.result._value, sol.aux

    args = (jnp.array([0.0, -1.3, 5.4]), params, jnp.asarray(1.0), jnp.asarray(50.0))
    blob = os.path.join(cache, "shoot.bin")
    if os.path.exists(blob):
        exp = jax.export.deserialize(bytearray(open(blob, "rb").read()))
    else:
        exp = jax.export.export(jax.jit(shoot))(*args)
        open(blob, "wb").write(exp.serialize())
    period = float(jax.block_until_ready(exp.call(*args))[0][-1])
else:
    c = rj.find_cycle(field, jnp.array([0.0, -1.3]), params, period_guess=5.4)
    period = float(c.period)
T2 = time.perf_counter()
print(f"{T1 - T0:.3f} {T2 - T1:.3f} {period:.12f}")
"""


def warm_start():
    import subprocess
    import sys
    import tempfile

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        child = os.path.join(tmp, "child.py")
        with open(child, "w") as fh:
            fh.write(_CHILD)
        setups = [("nocache", "raise"), ("cache", "raise"), ("cache", "nan"), ("export", "nan")]
        for mode, on_error in setups:
            cache = tempfile.mkdtemp(dir=tmp)
            env = {**os.environ, "EQX_ON_ERROR": on_error, "JAX_PLATFORMS": "cpu"}
            for run in (1, 2):
                t0 = time.perf_counter()
                out = subprocess.run([sys.executable, child, mode, cache], env=env,
                                     capture_output=True, text=True)
                wall = time.perf_counter() - t0
                if out.returncode != 0:
                    print(f"{mode}/{on_error} run {run} failed:", out.stderr[-400:])
                    break
                imports, work, period = out.stdout.split()[-3:]
                rows.append({"mode": mode, "EQX_ON_ERROR": on_error, "run": run, "wall_s": wall,
                             "imports_s": float(imports), "work_s": float(work),
                             "period": float(period)})
                print(f"{mode:8s} EQX_ON_ERROR={on_error:5s} process {run}: wall {wall:6.2f} s "
                      f"(imports {float(imports):5.2f} s, work {float(work):6.2f} s), "
                      f"{len(os.listdir(cache))} cache files")
    RESULTS.mkdir(exist_ok=True)
    meta = {"cpu": platform.processor(), "load_avg": os.getloadavg(), "rows": rows}
    (RESULTS / "warm_start.json").write_text(json.dumps(meta, indent=1))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="3 solvers, fewer repeats")
    parser.add_argument("--warm-start", action="store_true", help="second-process start times")
    args = parser.parse_args()
    if args.warm_start:
        warm_start()
        return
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
