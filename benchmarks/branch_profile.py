"""Where a whole critical-speed run's time goes: every continuation step of the hunting branch.

`rj.critical_speeds(model, v_range=...)` with its defaults, and a callback that stamps each
cycle-continuation step (wall time, accepted or not, Jacobians and primal residuals of its
corrector, step length, speed). The summary splits the run into: equilibria, the first step
(compilation of the step program plus the start correction), accepted and rejected steps,
and what follows the last step (locating the folds and other special points).

    python benchmarks/branch_profile.py --model coach --v-range 20 160
    python benchmarks/branch_profile.py --model bogie-s1002 --v-range 5 60

-> `results/branch_profile_<model>.json`. Run it twice to see a warm kernel store
(`--kernel-store DIR`) against a cold one (the default: a fresh temporary store, so
compilation is counted).
"""

import argparse
import json
import os
import pathlib
import statistics
import sys
import tempfile
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import railjax as rj  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).parent))
import _bench  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="coach")
    ap.add_argument("--v-range", nargs=2, type=float, default=(20.0, 160.0))
    ap.add_argument("--max-steps", type=int, default=400,
                    help="critical_speeds' max_steps_cycles (its default: 400)")
    ap.add_argument("--kernel-store", default=None,
                    help="a kernel-store folder (default: a fresh temporary one)")
    ap.add_argument("--jacobian-flow", choices=["auto", "same"], default="auto",
                    help="critical_speeds' jacobian_flow: its default, or the shooting flow")
    ap.add_argument("--jacobian-sparsity", choices=["auto", "none"], default="auto",
                    help="critical_speeds' jacobian_sparsity: coloured variational equations "
                         "(auto) or jax.jacfwd through the solve (none)")
    ap.add_argument("--jacobian-loosen", type=float, default=None,
                    help="experiment: Jacobian flow = the shooting flow with rtol and atol "
                         "times this factor (overrides --jacobian-flow)")
    ap.add_argument("--variational-scheme", choices=["stages", "rk4", "rk4x2"],
                    default="stages",
                    help="critical_speeds' variational_scheme: the exact derivative of the "
                         "discrete flow map (stages, its default) or RK4 on the sensitivity, "
                         "one or two steps in each grid step (rk4, v25; rk4x2, v26)")
    ap.add_argument("--cycle-ds-max", type=float, default=None,
                    help="critical_speeds' cycle_ds_max (default: its own, \"auto\")")
    ap.add_argument("--rtol", type=float, default=None,
                    help="the shooting flow's rtol (Tsit5; atol = rtol / 100); default: "
                         "critical_speeds' flow (default_shooting_flow)")
    ap.add_argument("--refresh", action="store_true",
                    help="the cycle corrector's chord restarts once with a fresh Jacobian "
                         "(`Chord(refresh=True)`) before Newton's fallback")
    ap.add_argument("--no-curvature", action="store_true",
                    help="the tangent predictor only (`PALC(curvature=False)`), as before v19")
    ap.add_argument("--no-coarse", action="store_true",
                    help="the chord on the fine residual only, closed by a Newton iteration "
                         "(`Chord(coarse=False)`), as before v20")
    ap.add_argument("--chord", nargs="*", default=[], metavar="FIELD=VALUE",
                    help="experiment: fields of the cycle corrector's `Chord` rule, e.g. "
                         "target_rate=0.5 newton_after=2 (None for None)")
    ap.add_argument("--threads", type=int, default=None,
                    help="JAX's CPU threads (`rj.set_cpu_threads`; default JAX's, as the "
                         "command line's default)")
    ap.add_argument("--pcoeff", type=float, default=0.0,
                    help="with --rtol: the step-size controller's pcoeff (0.3 for PI)")
    ap.add_argument("--icoeff", type=float, default=1.0,
                    help="with --rtol: the step-size controller's icoeff (0.4 for PI)")
    ap.add_argument("--no-amplitude-thread", action="store_true",
                    help="the orbits' amplitudes in the run's step (critical_speeds' "
                         "amplitude_thread=False), not on a second thread beside it")
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    if args.threads is not None:
        rj.set_cpu_threads(args.threads)
    store = args.kernel_store or tempfile.mkdtemp(prefix="rj-kernels-")
    os.environ.setdefault("RAILJAX_KERNEL_KEY", os.path.join(store, "key"))
    rj.use_kernel_store(store)  # as the command line does
    if args.refresh or args.no_coarse or args.chord:
        from railjax.continuation import Chord
        from railjax.periodic import CycleProblem

        fields = {}
        for item in args.chord:
            key, value = item.split("=")
            fields[key] = None if value == "None" else type(getattr(Chord(), key))(value) \
                if getattr(Chord(), key) is not None else float(value)
        rule = Chord(refresh=args.refresh, coarse=not args.no_coarse, **fields)
        CycleProblem.corrector_jacobian = lambda self: rule
    if args.no_curvature:
        from railjax.continuation import _palc

        init = _palc.PALC.__init__

        def tangent_only(self, *a, **kw):
            kw.setdefault("curvature", False)
            init(self, *a, **kw)

        _palc.PALC.__init__ = tangent_only
    load0 = os.getloadavg()
    model = rj.vehicles.load(args.model)
    steps = []
    t_start = time.perf_counter()

    def callback(state):
        steps.append({
            "t": time.perf_counter() - t_start,
            "accepted": bool(state.accepted),
            "p": float(state.p),
            "ds": float(state.ds),
            "jacobians": int(state.num_newton),
            "residuals": int(state.num_residual),
            "coarse_residuals": int(state.num_coarse),
            # The point's multipliers (a rejected step keeps the last accepted point's).
            "max_abs_multiplier": float(np.max(np.abs(np.asarray(
                state.observed["multipliers"])))),
        })

    jacobian_flow = None if args.jacobian_flow == "same" else "auto"
    if args.jacobian_loosen is not None:
        import dataclasses

        import diffrax as dfx

        from railjax.periodic._cycle_branch import default_shooting_flow

        flow = default_shooting_flow(model.n_states)  # critical_speeds' default
        jacobian_flow = dataclasses.replace(flow, rtol=flow.rtol * args.jacobian_loosen,
                                            atol=flow.atol * args.jacobian_loosen)
    shooting_flow = None
    if args.rtol is not None:
        import diffrax as dfx

        shooting_flow = rj.Flow(dfx.Tsit5(), rtol=args.rtol, atol=args.rtol / 100,
                                pcoeff=args.pcoeff, icoeff=args.icoeff)
    res = rj.critical_speeds(model, v_range=tuple(args.v_range), max_steps_cycles=args.max_steps,
                             flow=shooting_flow,
                             amplitude_thread=False if args.no_amplitude_thread else "auto",
                             callback=callback, jacobian_flow=jacobian_flow,
                             cycle_ds_max=args.cycle_ds_max or "auto",
                             jacobian_sparsity=None if args.jacobian_sparsity == "none" else "auto",
                             variational_scheme=args.variational_scheme)
    total = time.perf_counter() - t_start
    diag = res.diagnostics
    t_eq = diag["equilibria"]["wall_s"]
    times = np.diff([t_eq] + [s["t"] for s in steps])
    acc = np.array([s["accepted"] for s in steps])
    jac = np.array([s["jacobians"] for s in steps])
    resid = np.array([s["residuals"] for s in steps])
    t_last = steps[-1]["t"] if steps else t_eq
    summary = {
        "model": args.model, "n_states": model.n_states, "threads": args.threads,
        "amplitude_thread": not args.no_amplitude_thread,
        "v_range": list(args.v_range),
        "jacobian_flow": args.jacobian_flow, "jacobian_loosen": args.jacobian_loosen,
        "variational_scheme": args.variational_scheme,
        "rtol": args.rtol, "pcoeff": args.pcoeff, "icoeff": args.icoeff,
        "jacobian_sparsity": args.jacobian_sparsity,
        "jacobian_sparsity_used": diag["cycles"].get("jacobian_sparsity"),
        "cycle_ds_max": args.cycle_ds_max, "curvature": not args.no_curvature,
        "chord": args.chord,
        "coarse": not args.no_coarse, "refresh": args.refresh,
        "result": str(res.result),
        "cycle_result": diag["cycles"]["result"], "p_last": steps[-1]["p"] if steps else None,
        "v_lin": float(res.v_lin), "v_nlin": float(res.v_nlin),
        "special_points": diag["cycles"]["special_points"],
        "total_s": total, "equilibria_s": t_eq,
        "first_step_s": float(times[0]) if len(times) else None,
        "steps": len(steps), "accepted": int(acc.sum()),
        "accepted_step_median_s": float(statistics.median(times[1:][acc[1:]])),
        "accepted_steps_s": float(times[1:][acc[1:]].sum()),
        "rejected_steps_s": float(times[1:][~acc[1:]].sum()),
        "jacobians_per_accepted_step": float(jac[1:][acc[1:]].mean()),
        "residuals_per_accepted_step": float(resid[1:][acc[1:]].mean()),
        "jacobians_total": int(jac.sum()), "residuals_total": int(resid.sum()),
        "coarse_residuals_total": int(sum(r["coarse_residuals"] for r in steps)),
        "max_abs_multiplier": max((r["max_abs_multiplier"] for r in steps[1:]
                                   if r["accepted"]), default=None),
        "after_last_step_s": total - t_last,
        "loadavg_start": load0, "loadavg_end": os.getloadavg(),
        "kernel_store": store,
    }
    from railjax.periodic import _cycle_branch

    summary["located"] = list(_cycle_branch.LOCATE_TIMES)
    for k, v in summary.items():
        print(f"{k}: {v}")
    out = _bench.HERE / "results" / f"branch_profile_{args.model}{args.tag}.json"
    out.write_text(json.dumps({"summary": summary, "steps": steps}, indent=1))
    print("wrote", out)


if __name__ == "__main__":
    main()
