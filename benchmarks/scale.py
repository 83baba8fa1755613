"""How the cost of one shooting period grows with the model size n.

For bogie-s1002 (n = 12), coach (66), coach-3d (114) and train-2 (228), at 1.1 times each
model's linear critical speed: the leading unstable eigenpair of the centred equilibrium
gives the hunting frequency and mode; the trajectory starts from the equilibrium perturbed
along that mode (3 mm of lateral motion of the leading wheelset) and runs one period of the
Hopf frequency (a hunting-like trajectory, not a converged limit cycle). Measured with
`rj.Flow(Tsit5, rtol 1e-10, atol 1e-12)`:

- integration steps per period (accepted, rejected);
- primal flow time (jitted `Flow.flow`), warm, median of `--repeats`;
- dense monodromy time (`jax.jacfwd` through the same flow), warm, median;
- compile times of both;
- the number of Floquet multipliers of that trajectory with `|mu| > 1e-3` (the size of the
  dominant subspace that a matrix-free method would have to resolve);
- the growth exponent `b` of the cost in n: least-squares fit `cost ~ n^b` over the models;
- from `cycle_branch_cost.py`'s results (`--branch-costs`, files of its JSON; the Broyden
  rule, the default): the cost of one branch point (median accepted step of a short hunting
  branch, each a corrector with Jacobian flow "auto") and of one corrector Newton iteration
  (residual plus Jacobian), and the growth exponent of the cost per branch point.

    python benchmarks/scale.py                        # all four models -> results/scale.json
    python benchmarks/scale.py --models coach coach-3d --repeats 3
    python benchmarks/scale.py --branch-costs results/cycle_branch_cost*.json

The machine's load average is recorded before and after (the timings are wall times).
"""

import argparse
import json
import os
import pathlib
import platform

os.environ.setdefault("EQX_ON_ERROR", "nan")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import diffrax as dfx  # noqa: E402
import numpy as np  # noqa: E402
from _bench import hunting_start, timed, v_lin  # noqa: E402

import railjax as rj  # noqa: E402

# Linear critical speeds (m/s) on ideal track (`_bench.v_lin`): bogie-s1002 and coach from
# benchmarks/results/diagrams_*.json, coach-3d and train-2 from
# benchmarks/results/coach3d_vlin*.json (eigenvalue bisection).
RESULTS = pathlib.Path(__file__).parent / "results" / "scale.json"


def measure(name, ratio, amplitude, repeats, flow):
    model = rj.vehicles.load(name)
    speed = ratio * v_lin(name)
    params, y_start, period, lead = hunting_start(model, speed, amplitude)
    f = model.vector_field

    def primal(y, p):
        return flow.flow(f, y, p, period)

    def counted(y, p):
        return flow.step_counts(flow.solve(f, y, p, 0.0, period))

    steps = {k: int(v) for k, v in jax.jit(counted)(y_start, params).items()}
    _, t_flow, c_flow = timed(jax.jit(primal), y_start, params, repeats=repeats)
    mono = jax.jit(jax.jacfwd(primal))
    m, t_mono, c_mono = timed(mono, y_start, params, repeats=repeats)
    m = np.asarray(m)
    mult = np.linalg.eigvals(m)
    return {
        "model": name,
        "n": model.n_states,
        "speed_m_s": speed,
        "leading_eigenvalue": [float(lead.real), float(lead.imag)],
        "period_s": period,
        "steps": steps,
        "primal_flow_s": t_flow,
        "primal_compile_s": c_flow,
        "monodromy_s": t_mono,
        "monodromy_compile_s": c_mono,
        "monodromy_over_flow": t_mono / t_flow,
        "multipliers_above_1e-3": int(np.sum(np.abs(mult) > 1e-3)),
        "max_abs_multiplier": float(np.max(np.abs(mult))),
        "finite": bool(np.all(np.isfinite(m))),
    }


def growth(rows, key):
    if len(rows) < 2:
        return None
    n = np.log([r["n"] for r in rows])
    c = np.log([r[key] for r in rows])
    return float(np.polyfit(n, c, 1)[0])


def branch_costs(files):
    """{model: (branch point s, Newton iteration s, points)} from cycle_branch_cost.py runs
    (the later file wins)."""
    out = {}
    for name in files:
        path = pathlib.Path(name)
        if not path.exists():
            continue
        for row in json.loads(path.read_text()).get("rows", []):
            run = row.get("broyden")
            if run and np.isfinite(run.get("step_median_s", np.nan)):
                out[row["model"]] = (run["step_median_s"], row.get("newton_iteration_s"),
                                     run["points"])
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="*", default=["bogie-s1002", "coach", "coach-3d",
                                                    "train-2"])
    ap.add_argument("--ratio", type=float, default=1.1, help="speed / v_lin")
    ap.add_argument("--amplitude", type=float, default=3e-3, help="m, y_ws1 of the start")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument("--branch-costs", nargs="*",
                    default=sorted(str(q) for q in RESULTS.parent.glob("cycle_branch_cost*.json")),
                    help="cycle_branch_cost.py result files (per branch point costs)")
    args = ap.parse_args()
    costs = branch_costs(args.branch_costs)
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    out = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "load_average_before": list(os.getloadavg()),
        "solver": "Tsit5, rtol 1e-10, atol 1e-12",
        "ratio_to_v_lin": args.ratio,
        "amplitude_m": args.amplitude,
        "repeats": args.repeats,
        "rows": [],
    }
    print(f"load average {os.getloadavg()}")
    print(f"{'model':<12} {'n':>4} {'V m/s':>6} {'steps':>11} {'flow s':>8} {'mono s':>8} "
          f"{'ratio':>6} {'|mu|>1e-3':>9}")
    for name in args.models:
        r = measure(name, args.ratio, args.amplitude, args.repeats, flow)
        if name in costs:
            r["branch_point_s"], r["newton_iteration_s"], r["branch_points"] = costs[name]
        out["rows"].append(r)
        s = r["steps"]
        steps = f"{s['num_accepted']}+{s['num_rejected']}"
        print(f"{name:<12} {r['n']:>4} {r['speed_m_s']:>6.1f} {steps:>11} "
              f"{r['primal_flow_s']:>8.3f} {r['monodromy_s']:>8.3f} "
              f"{r['monodromy_over_flow']:>6.1f} {r['multipliers_above_1e-3']:>9}", flush=True)
        out["growth_exponent_primal"] = growth(out["rows"], "primal_flow_s")
        out["growth_exponent_monodromy"] = growth(out["rows"], "monodromy_s")
        out["growth_exponent_branch_point"] = growth(
            [q for q in out["rows"] if "branch_point_s" in q], "branch_point_s")
        out["load_average_after"] = list(os.getloadavg())
        pathlib.Path(args.out).write_text(json.dumps(out, indent=1))
    for r in out["rows"]:
        if "branch_point_s" in r:
            print(f"{r['model']:<12} branch point {r['branch_point_s']:.3f} s, Newton "
                  f"iteration {r['newton_iteration_s']:.3f} s ({r['branch_points']} points)")
    print(f"growth exponent in n: primal {out['growth_exponent_primal']}, "
          f"monodromy {out['growth_exponent_monodromy']}, branch point "
          f"{out['growth_exponent_branch_point']}; load average {os.getloadavg()}")


if __name__ == "__main__":
    main()
