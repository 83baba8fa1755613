"""Bifurcation diagrams of the tabulated-contact vehicle models by continuation.

For each model: equilibria over the speed range (`rj.continue_equilibria`), the first Hopf
point (`v_lin`, hunting frequency), branch switching onto the cycles at that Hopf point
(`rj.continue_cycles`, shooting on a Poincare section), through the fold of cycles (`v_nlin`,
with the amplitude of the leading wheelset there) onto the stable hunting branch; optionally
the ramp-down brute-force estimate (`rj.ramp_down`) for comparison. Writes
`benchmarks/results/diagrams_<model>.json` and `.png` (and `.npz` with the branch arrays).

    python benchmarks/diagrams.py --models bogie-s1002 coach
    python benchmarks/diagrams.py --models coach --max-steps 60 --budget 1800 --ramp

Wall times include compilation (each model compiles its own programs once). A run that hits
`--budget` (wall seconds for the cycle continuation) or `--max-steps` stops there and the
JSON says what was reached; with `--checkpoint-dir` a rerun resumes the cycle branch.
"""

import argparse
import json
import os
import pathlib
import platform
import subprocess
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax as dfx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import railjax as rj  # noqa: E402
from railjax.periodic._shooting import CycleProblem, orbit_amplitude  # noqa: E402

RESULTS = pathlib.Path(__file__).resolve().parent / "results"

# Speed ranges (m/s) and the cycle continuation's range per model.
DEFAULTS = {
    # amplitude: max-norm (velocities dominate) of the first cycle off the Hopf point; the
    # library default (0.01) fails to correct on the tabulated S1002 models.
    "bogie-s1002": {"v_range": (5.0, 60.0), "cycle_range": (5.0, 60.0), "amplitude": 1e-3},
    "coach": {"v_range": (20.0, 160.0), "cycle_range": (30.0, 160.0), "amplitude": 1e-3},
}


def _load():
    return os.getloadavg()


def _flow(name, rtol, atol):
    if name == "tsit5":
        return rj.Flow(dfx.Tsit5(), rtol=rtol, atol=atol)
    if name == "kvaerno5":
        return rj.Flow(rtol=rtol, atol=atol)
    raise ValueError(name)


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None


def run_model(name, args):
    out = {"model": name, "date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
           "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
           "jax_backend": jax.default_backend(), "loadavg_start": _load()}
    cfg = DEFAULTS.get(name, {"v_range": (5.0, 150.0), "cycle_range": (5.0, 150.0)})
    v_lo, v_hi = args.v_range or cfg["v_range"]
    c_lo, c_hi = args.cycle_range or cfg["cycle_range"]
    model = rj.vehicles.load(name).with_speed(v_lo)
    f, where = model.vector_field, model.speed
    i_y = model.state_names.index("y_ws1")
    out["n_states"] = model.n_states
    out["v_range"] = [v_lo, v_hi]
    span = v_hi - v_lo

    # -- equilibria ----------------------------------------------------------------------
    t0 = time.perf_counter()
    eq = rj.continue_equilibria(f, model.y0(), model.params, where, p_span=(v_lo, v_hi),
                                ds=span / 100, ds_max=span / 10, max_steps=200,
                                lyapunov=False)
    t_eq = time.perf_counter() - t0
    hopfs = sorted(eq.hopf_points(), key=lambda h: h.p)
    out["equilibria"] = {
        "points": int(eq.num_points), "steps": int(eq.num_steps),
        "newton_iterations": int(np.sum(eq.newton_iterations)), "result": str(eq.result),
        "wall_s_with_compile": t_eq,
        "hopf_points": [{"p_m_s": h.p, "frequency_hz": h.frequency, "converged": h.converged,
                         "precision": h.precision, "max_abs_y": float(np.max(np.abs(h.y)))}
                        for h in hopfs],
        "folds": [s.p for s in eq.fold_points()],
    }
    print(f"[{name}] equilibria: {int(eq.num_points)} points, {int(eq.num_steps)} steps, "
          f"{t_eq:.1f} s; Hopf at " + ", ".join(f"{h.p:.4f} m/s ({h.frequency:.3f} Hz)"
                                                for h in hopfs), flush=True)
    if not hopfs:
        return out, eq, None
    h = hopfs[0]
    out["v_lin_m_s"], out["v_lin_km_h"] = h.p, 3.6 * h.p
    out["hopf_frequency_hz"] = h.frequency

    # -- cycles from the Hopf point -------------------------------------------------------
    flow = _flow(args.flow, args.rtol, args.atol)
    out["cycles_flow"] = {"solver": args.flow, "rtol": args.rtol, "atol": args.atol}
    out["start_amplitude"] = args.amplitude or cfg.get("amplitude")
    params = eq_params = model.params
    t_start = time.perf_counter()
    log = []

    def callback(state):
        log.append((time.perf_counter() - t_start, float(state.p)))
        if args.verbose and bool(state.accepted):
            print(f"[{name}]   cycle step {len(log)}: p = {float(state.p):.4f}, "
                  f"{log[-1][0]:.0f} s", flush=True)
        return (time.perf_counter() - t_start) > args.budget

    ckpt = None
    if args.checkpoint_dir:
        pathlib.Path(args.checkpoint_dir).mkdir(parents=True, exist_ok=True)
        ckpt = pathlib.Path(args.checkpoint_dir) / f"cycles_{name}.npz"
    cb = rj.continue_cycles(f, h, eq_params, where, p_span=(c_lo, c_hi), flow=flow,
                            ds=args.ds, ds_max=args.ds_max, max_steps=args.max_steps,
                            amplitude=args.amplitude or cfg.get("amplitude"),
                            events=() if args.no_locate else
                            ("fold", "period_doubling", "neimark_sacker", "branch_point"),
                            callback=callback, checkpoint=ckpt)
    t_cyc = time.perf_counter() - t_start
    p_c = np.asarray(cb.p)
    amp = np.asarray(cb.amplitude)[:, i_y]
    stable = np.asarray(cb.stable)
    hopf_type = "subcritical" if p_c[min(2, len(p_c) - 1)] < h.p else "supercritical"
    out["hopf_type"] = hopf_type
    folds = sorted((s for s in cb.fold_points() if s.converged), key=lambda s: s.p) \
        if hasattr(cb, "fold_points") else \
        sorted((s for s in cb.special_points if s.kind == "fold" and s.converged),
               key=lambda s: s.p)
    out["cycles"] = {
        "points": int(cb.num_points), "steps": int(cb.num_steps),
        "newton_iterations": int(np.sum(cb.newton_iterations)), "result": str(cb.result),
        "wall_s_with_compile": t_cyc, "p_span": [c_lo, c_hi],
        "budget_s": args.budget, "max_steps": args.max_steps,
        "stopped_by_budget": bool(t_cyc > args.budget),
        "p_min_reached": _num(np.min(p_c)), "p_max_reached": _num(np.max(p_c)),
        "p_last": _num(p_c[-1]), "amplitude_last_mm": _num(1e3 * amp[-1]),
        "stable_points": int(np.sum(stable)),
        "special_points": [{"kind": s.kind, "p": s.p, "converged": s.converged,
                            "multiplier": [float(np.real(s.multiplier)),
                                           float(np.imag(s.multiplier))]}
                           for s in cb.special_points],
        "step_times_s": [round(t, 2) for t, _ in log],
    }
    print(f"[{name}] cycles: {int(cb.num_points)} points, {int(cb.num_steps)} steps, "
          f"{out['cycles']['newton_iterations']} Newton its, {t_cyc:.1f} s, "
          f"p in [{np.min(p_c):.3f}, {np.max(p_c):.3f}], {hopf_type}; special: "
          + ", ".join(f"{s.kind} {s.p:.4f}" for s in cb.special_points), flush=True)
    # Turning points read off the branch (no extended system): the vertex of the parabola
    # p(a) through the three points around each local minimum of p, a = max |y_ws1|.
    turns = []
    for i in range(1, len(p_c) - 1):
        if p_c[i] <= p_c[i - 1] and p_c[i] <= p_c[i + 1]:
            c2, c1, c0 = np.polyfit(amp[i - 1:i + 2], p_c[i - 1:i + 2], 2)
            a_v = -c1 / (2 * c2) if c2 != 0 else amp[i]
            turns.append({"index": i, "p_vertex": float(c0 + c1 * a_v + c2 * a_v**2),
                          "amplitude_mm": 1e3 * float(a_v), "p_min_point": float(p_c[i])})
    out["cycles"]["turning_points_from_branch"] = turns
    below = [s for s in folds if s.p < h.p]
    if below:
        fold = below[0]
        problem = CycleProblem(f, params, where, cb.section, cb.flow)
        a = orbit_amplitude(cb.flow, f, jnp.asarray(fold.y0), jnp.asarray(fold.period),
                            problem.params_at(fold.p))
        out["v_nlin_m_s"], out["v_nlin_km_h"] = fold.p, 3.6 * fold.p
        out["fold_amplitude_mm"] = 1e3 * float(a[i_y])
        out["fold_period_s"] = fold.period
        out["fold_frequency_hz"] = 1.0 / fold.period
        after = np.flatnonzero(stable & (np.arange(len(p_c)) > fold.index))
        out["stable_hunting_reached"] = bool(after.size)
        if after.size:
            out["stable_hunting_first"] = {"p_m_s": float(p_c[after[0]]),
                                           "amplitude_mm": 1e3 * float(amp[after[0]])}
        print(f"[{name}] v_nlin = {fold.p:.4f} m/s, amplitude {out['fold_amplitude_mm']:.3f} "
              f"mm, period {fold.period:.4f} s", flush=True)
    elif hopf_type == "supercritical":
        out["v_nlin_m_s"] = h.p
        out["note"] = "supercritical Hopf point: no fold below v_lin"
    elif turns:
        t = min(turns, key=lambda t: t["p_vertex"])
        out["v_nlin_m_s"], out["v_nlin_km_h"] = t["p_vertex"], 3.6 * t["p_vertex"]
        out["fold_amplitude_mm"] = t["amplitude_mm"]
        out["note"] = ("v_nlin from the branch's lowest turning point (parabola through three "
                       "points), not located on the fold system" +
                       (" (--no-locate)" if args.no_locate else ""))
    else:
        out["v_nlin_m_s"] = None
        out["note"] = "no converged fold of cycles below v_lin in the computed part"

    # -- ramp-down cross-check ------------------------------------------------------------
    if args.ramp:
        rflow = _flow(args.ramp_flow, 1e-6, 1e-9)
        v_start = args.ramp_start or (h.p + 3.0)
        t0 = time.perf_counter()
        ramp = rj.vehicles.ramp_down(rj.vehicles.load(name), v_start, args.ramp_stop or v_lo,
                                     dv=args.ramp_dv, dwell=args.ramp_dwell, settle=5.0,
                                     kick=args.ramp_kick, decay_ratio=args.ramp_decay_ratio,
                                     threshold=args.ramp_threshold,
                                     flow=rflow, progress=args.verbose)
        t_r = time.perf_counter() - t0
        speeds = np.asarray(ramp.speeds)
        sustained = np.asarray(ramp.sustained)
        vc = float(ramp.critical_speed)
        out["ramp_down"] = {
            "flow": {"solver": args.ramp_flow, "rtol": 1e-6, "atol": 1e-9},
            "v_start": v_start, "dv": args.ramp_dv, "dwell_s": args.ramp_dwell,
            "kick_m": args.ramp_kick, "decay_ratio": args.ramp_decay_ratio,
            "threshold_m": args.ramp_threshold,
            "speeds": speeds.tolist(),
            "amplitudes_mm": (1e3 * np.asarray(ramp.amplitudes)).tolist(),
            "sustained": sustained.tolist(), "lowest_sustained_m_s": _num(vc),
            "first_decaying_m_s": _num(speeds[~sustained][0]) if (~sustained).any() else None,
            "wall_s_with_compile": t_r,
        }
        print(f"[{name}] ramp-down: lowest sustained {vc:.2f} m/s "
              f"({t_r:.0f} s)", flush=True)
    out["loadavg_end"] = _load()
    return out, eq, cb


def plot(name, model_names, eq, cb, out, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2 if cb is not None else 1, figsize=(13, 4.8),
                             layout="constrained", squeeze=False)
    ax = axes[0, 0]
    rj.plotting.plot_bifurcation_diagram(ax, eq, cb, state="y_ws1", state_names=model_names)
    if "ramp_down" in out:
        r = out["ramp_down"]
        (ramp,) = ax.plot(r["speeds"], r["amplitudes_mm"], "x", color="tab:red",
                          label="ramp-down (simulation)")
        old = ax.get_legend()
        handles = list(old.legend_handles) if old else []
        ax.legend(handles=[*handles, ramp], fontsize=8, loc="upper left")
    ax.set_title(f"{name}: bifurcation diagram")
    if cb is not None:
        rj.plotting.plot_multipliers(axes[0, 1], cb)
        axes[0, 1].set_title("Floquet multipliers")
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["bogie-s1002", "coach"])
    ap.add_argument("--v-range", nargs=2, type=float, default=None)
    ap.add_argument("--cycle-range", nargs=2, type=float, default=None)
    ap.add_argument("--flow", choices=("tsit5", "kvaerno5"), default="tsit5")
    # The cycle corrector's Newton tolerance is 1e-9 (continue_cycles), so the shooting
    # residual must be integrated well below that: rtol 1e-8 leaves it stuck at ~1e-9.
    ap.add_argument("--rtol", type=float, default=1e-10)
    ap.add_argument("--atol", type=float, default=1e-12)
    ap.add_argument("--amplitude", type=float, default=None,
                    help="max-norm amplitude of the first cycle off the Hopf point")
    ap.add_argument("--ds", type=float, default=0.1)
    ap.add_argument("--ds-max", type=float, default=1.0)
    ap.add_argument("--max-steps", type=int, default=150)
    ap.add_argument("--budget", type=float, default=3600.0,
                    help="wall seconds for the cycle continuation (stops after that step)")
    ap.add_argument("--checkpoint-dir", default=None)
    ap.add_argument("--no-locate", action="store_true",
                    help="skip locating special points of cycles (the fold system's nested "
                         "forward-mode compile is the slowest part for the coach)")
    ap.add_argument("--ramp", action="store_true", help="also run rj.ramp_down")
    ap.add_argument("--ramp-flow", choices=("tsit5", "kvaerno5"), default="kvaerno5")
    ap.add_argument("--ramp-start", type=float, default=None)
    ap.add_argument("--ramp-stop", type=float, default=None)
    ap.add_argument("--ramp-dv", type=float, default=1.0)
    ap.add_argument("--ramp-dwell", type=float, default=3.0)
    ap.add_argument("--ramp-kick", type=float, default=5e-3)
    ap.add_argument("--ramp-threshold", type=float, default=5e-5,
                    help="m; rj.ramp_down's default 5e-4 is above the S1002 models' hunting "
                         "amplitudes near the fold (0.2-0.4 mm)")
    ap.add_argument("--ramp-decay-ratio", type=float, default=0.95,
                    help="see rj.ramp_down; lower it when the approach to a smaller stable "
                         "cycle is slow compared with the dwell")
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args(argv)
    outdir = pathlib.Path(args.out)
    outdir.mkdir(parents=True, exist_ok=True)
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, cwd=pathlib.Path(__file__).parent).stdout.strip()
    except OSError:
        rev = ""
    for name in args.models:
        t0 = time.perf_counter()
        out, eq, cb = run_model(name, args)
        out["total_wall_s"] = time.perf_counter() - t0
        out["git"] = rev
        out["command"] = " ".join([os.path.basename(sys.argv[0]), *(argv or sys.argv[1:])])
        arrays = {"eq_p": np.asarray(eq.p), "eq_y_ws1": np.asarray(eq.y)[:, 0],
                  "eq_stable": np.asarray(eq.stable)}
        if cb is not None:
            arrays.update(cyc_p=np.asarray(cb.p), cyc_period=np.asarray(cb.period),
                          cyc_amp=np.asarray(cb.amplitude), cyc_stable=np.asarray(cb.stable),
                          cyc_y0=np.asarray(cb.y0), cyc_multipliers=np.asarray(cb.multipliers))
        np.savez(outdir / f"diagrams_{name}.npz", **arrays)
        (outdir / f"diagrams_{name}.json").write_text(json.dumps(out, indent=1))
        try:
            plot(name, rj.vehicles.load(name).state_names, eq, cb, out,
                 outdir / f"diagrams_{name}.png")
        except Exception as e:  # noqa: BLE001 - the numbers are saved already
            print(f"[{name}] plot failed: {e!r}", file=sys.stderr)
        print(json.dumps({k: v for k, v in out.items()
                          if k not in ("equilibria", "cycles", "ramp_down")}, indent=1))


if __name__ == "__main__":
    main()
