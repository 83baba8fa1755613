"""Benchmarks against the peers, side by side in one run (issue 8).

    python benchmarks/compare/run.py [--repeats 3] [--problems hopf,stiff,w1]
                                     [--tools railjax,railjax-coll,auto,jaxcont,scipy]
                                     [--no-studies] [--reuse-monodromy]

Runs railjax, AUTO-07p (bifpy), jaxcont and a hand-rolled scipy baseline on the same three
problems in this one process, then the monodromy-accuracy and vmap-scaling studies, and
writes benchmarks/results/compare.{md,json} (and vmap_scaling.{json,png}). A peer that is
not installed is skipped with one line. See benchmarks/compare/README.md.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import platform
import subprocess
import sys
import time

os.environ.setdefault("EQX_ON_ERROR", "nan")  # before equinox is imported (timings)
os.environ.setdefault("JAX_PLATFORMS", "cpu")

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import common  # noqa: E402
import metrics  # noqa: E402
import problems as P  # noqa: E402
import report  # noqa: E402
import studies  # noqa: E402
import tool_auto  # noqa: E402
import tool_jaxcont  # noqa: E402
import tool_railjax  # noqa: E402
import tool_railjax_coll  # noqa: E402
import tool_scipy  # noqa: E402

RESULTS = HERE.parent / "results"
# Warm repeats per tool: the compiled tools are cheap to repeat; jaxcont re-traces its
# periodic problem on every call, and the scipy baseline has nothing to compile (its first
# call is its warm time), so both are repeated less to keep the whole run under 20 minutes.
REPEATS = {"railjax": 3, "railjax-coll": 3, "auto": 3, "jaxcont": 1, "scipy": 0}


def _log(msg):
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def _cmd(args):
    try:
        return subprocess.run(args, capture_output=True, text=True, timeout=30).stdout.strip()
    except Exception:
        return None


def environment():
    from importlib.metadata import PackageNotFoundError, version

    def ver(name):
        try:
            return version(name)
        except PackageNotFoundError:
            return None

    cpu = None
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    gf = _cmd(["gfortran", "--version"])
    return {
        "date_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": {"platform": platform.platform(), "cpu": cpu, "cores": os.cpu_count(),
                    "load_average_start": os.getloadavg()},
        "versions": {
            "python": platform.python_version(),
            **{k: ver(k) for k in ("railjax", "jax", "jaxlib", "equinox", "diffrax",
                                   "optimistix", "numpy", "scipy", "jaxcont", "bifpy")},
            "gfortran": gf.splitlines()[0] if gf else None,
            "railjax_git": _cmd(["git", "-C", str(HERE), "rev-parse", "--short", "HEAD"]),
        },
    }


# -- references -----------------------------------------------------------------------------


def w1_hopf_oracle(problem):
    """Independent Hopf speed: brentq on the leading real part of the exact Jacobian at y = 0."""
    from scipy.optimize import brentq

    jac = jax.jit(jax.jacfwd(lambda y, v: problem.jax_field(
        0.0, y, eqx.tree_at(problem.lens, problem.params, v)), argnums=0))
    y0 = jnp.zeros(problem.n)

    def lead(v):
        return float(np.max(np.linalg.eigvals(np.asarray(jac(y0, jnp.asarray(v)))).real))

    return brentq(lead, 60.0, 100.0, xtol=1e-13, rtol=1e-15)


def references(problem):
    if problem.exact:
        return {"hopf_p": problem.hopf_exact, "fold_p": problem.fold_exact,
                "source": "closed form (tests/helpers.py)"}
    _log("  rjx-w1 references: Hopf by eigenvalue root, fold by railjax at rtol 1e-12")
    ref = {"hopf_p": w1_hopf_oracle(problem),
           "source": "Hopf: brentq on max Re eig of the exact Jacobian; fold: railjax, "
                     "Tsit5 rtol=1e-12 atol=1e-14"}
    t0 = time.perf_counter()
    run, extra = tool_railjax.pipeline(problem, tight=True)
    if run.fold_p is not None:
        cb, params = extra
        ref["fold_p"] = run.fold_p
        ref["fold_period"] = run.fold_period
        ref["fold_amplitude"] = tool_railjax.fold_amplitude(problem, cb, params, run.fold_p,
                                                            tight=True)
    ref["time_s"] = time.perf_counter() - t0
    return ref


# -- the tools ------------------------------------------------------------------------------


def _jaxcont_seed(problem):
    if problem.seed is not None:
        return lambda: (problem.seed_p, problem.seed(problem.seed_p))

    def seed():  # rjx-w1: the stable flange-contact cycle at 85 m/s, by a scipy simulation
        from scipy.integrate import solve_ivp

        v = 85.0
        sim = solve_ivp(lambda t, y: problem.rhs(y, v), (0.0, 12.0), [8e-3, 0.0, 0.0, 0.0],
                        method="Radau", rtol=1e-10, atol=1e-13, dense_output=True)
        ts = np.linspace(10.0, 12.0, 40001)
        y = sim.sol(ts)
        up = np.flatnonzero((y[0, :-1] < 0) & (y[0, 1:] >= 0))
        t_a, t_b = ts[up[-2]], ts[up[-1]]
        tt = np.linspace(t_a, t_b, 401)
        return v, (tt - t_a, sim.sol(tt).T, t_b - t_a)

    return seed


TOOLS = {
    "railjax": (tool_railjax, lambda pr: (lambda: tool_railjax.pipeline(pr))),
    "railjax-coll": (tool_railjax_coll, lambda pr: (lambda: tool_railjax_coll.pipeline(pr))),
    "auto": (tool_auto, lambda pr: (lambda: (tool_auto.pipeline(pr), None))),
    "jaxcont": (tool_jaxcont, lambda pr: (lambda: (tool_jaxcont.pipeline(
        pr, _jaxcont_seed(pr)), None))),
    "scipy": (tool_scipy, lambda pr: (lambda: (tool_scipy.pipeline(pr), None))),
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=None, help="warm repeats for every tool")
    ap.add_argument("--problems", default="hopf,stiff,w1")
    ap.add_argument("--tools", default="railjax,railjax-coll,auto,jaxcont,scipy")
    ap.add_argument("--no-studies", action="store_true")
    ap.add_argument("--reuse-monodromy", action="store_true",
                    help="quote benchmarks/results/monodromy_accuracy.json without rerunning")
    ap.add_argument("--out", default=str(RESULTS / "compare"))
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite the markdown from an existing OUT.json, run nothing")
    args = ap.parse_args(argv)
    if args.report_only:
        results = json.loads(pathlib.Path(args.out + ".json").read_text())
        pathlib.Path(args.out + ".md").write_text(report.markdown(results))
        return
    t_start = time.perf_counter()
    env = environment()
    _log(f"compare: {env['date_utc']}, {env['machine']['cpu']}, load {env['machine']['load_average_start']}")
    wanted = args.problems.split(",")
    probs = [p for p in P.all_problems() if p.name in wanted]
    tools = {}
    for key in args.tools.split(","):
        mod, _ = TOOLS[key]
        ok, info = mod.available()
        tools[key] = {"name": mod.NAME, "available": ok, "info": info}
        _log(f"{mod.NAME}: {'found, ' + info if ok else 'SKIPPED: ' + info}")
    results = {"environment": env, "tools": tools, "problems": {}, "studies": {}}
    for pr in probs:
        _log(f"problem {pr.name}: {pr.title}")
        entry = {"title": pr.title, "forms_max_rel_diff": P.check_forms(pr), "runs": {}}
        raw = {}
        for key, t in tools.items():
            if not t["available"]:
                entry["runs"][key] = {"skipped": t["info"]}
                continue
            mod, make = TOOLS[key]
            if pr.name not in getattr(mod, "PROBLEMS", (pr.name,)):
                entry["runs"][key] = {"skipped": f"not run on {pr.name}"}
                continue
            reps = args.repeats if args.repeats is not None else REPEATS[key]
            _log(f"  {mod.NAME}: first call + {reps} warm")
            timed = common.timed_runs(make(pr), reps)
            rec = {"first_s": timed.first_s, "warm_s": timed.warm_s,
                   "warm_median_s": timed.warm_median if reps else timed.first_s,
                   "warm_is_first": reps == 0}
            if timed.run is None:
                rec["error"] = timed.error
                rec["failures"] = [timed.error.splitlines()[0]]
            else:
                run, extra = timed.run
                if key in ("railjax", "railjax-coll"):
                    run = mod.postprocess(pr, run, extra)
                raw[key] = run
                if timed.error:
                    rec["warm_error"] = timed.error.splitlines()[0]
            entry["runs"][key] = rec
            _log(f"  {mod.NAME}: first {common.fmt(timed.first_s)} s, warm "
                 f"{common.fmt(rec['warm_median_s'])} s")
        # References after the tools, so that no tool's first call finds a warm cache.
        entry["reference"] = references(pr)
        _log(f"  reference {entry['reference']}")
        for key, run in raw.items():
            rec = entry["runs"][key]
            rec.update(metrics.evaluate(pr, run, entry["reference"]))
            if "warm_error" in rec:
                rec["failures"].append("a warm repeat failed: " + rec["warm_error"])
            _log("  " + report.one_line(TOOLS[key][0].NAME, rec))
        results["problems"][pr.name] = entry
        _dump(results, args.out)
    if not args.no_studies:
        _log("study: monodromy accuracy")
        try:
            mono = studies.monodromy_study(run_script=not args.reuse_monodromy)
            if mono.get("source", "").startswith("compact"):
                studies.plot_monodromy(mono, RESULTS / "compare.monodromy.png")
            results["studies"]["monodromy"] = mono
        except Exception as e:
            results["studies"]["monodromy"] = {"error": f"{type(e).__name__}: {e}"}
        _log("study: vmap scaling")
        try:
            vm = studies.vmap_study()
            vm["date_utc"] = env["date_utc"]
            (RESULTS / "vmap_scaling.json").write_text(json.dumps(vm, indent=1))
            studies.plot_vmap(vm, RESULTS / "vmap_scaling.png")
            results["studies"]["vmap"] = vm
        except Exception as e:
            results["studies"]["vmap"] = {"error": f"{type(e).__name__}: {e}"}
    env["machine"]["load_average_end"] = os.getloadavg()
    env["total_s"] = time.perf_counter() - t_start
    _dump(results, args.out)
    pathlib.Path(args.out + ".md").write_text(report.markdown(results))
    _log(f"wrote {args.out}.json and {args.out}.md in {env['total_s']:.0f} s")


def _dump(results, out):
    RESULTS.mkdir(exist_ok=True)
    pathlib.Path(out + ".json").write_text(json.dumps(results, indent=1, default=_jsonable))


def _jsonable(x):
    if isinstance(x, complex | np.complexfloating):
        return [float(np.real(x)), float(np.imag(x))]
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


if __name__ == "__main__":
    main()
