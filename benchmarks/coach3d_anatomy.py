"""Why coach-3d's hunting branch gets expensive (and stalls) above its 105 m/s fold.

Reads a branch saved by a critical-speed run (an npz with `p`, `period`, `y0`,
`n_unstable`, `multipliers`, and the section's `section_index`, `section_value`,
`section_direction`) and measures, at chosen branch points, one period from the branch
point:

- Tsit5 accepted / rejected steps and the wall time of one flow (jit-compiled, median of
  `--repeats`) at rtol 1e-10 / atol 1e-12 (the shooting flow) and 1e-8 / 1e-10 (the
  Jacobians' flow); the same for railjax's default implicit flow (Kvaerno5 + StageChord);
- the wall time of one variational flow (`variational_flow` with the coloured sparsity, at
  the Jacobians' tolerance): what one corrector Jacobian costs;
- along the orbit (Tsit5 1e-10, every step saved): the step sizes, the spectral radius of
  `df/dy` at up to `--eig-points` states (and `h * rho` there: about 3.3 where the step is
  limited by Tsit5's stability region rather than by its accuracy), the wheel-rail contact
  angles of the four wheelsets (flange contact: the angle jumps from ~0.03 rad on the tread
  to ~1.2 rad on the flange) and the fraction of steps taken in flange contact;
- the shooting residual's noise (as `residual_noise.py`): `max |F(u + delta) - F(u)|` for
  random `delta` of 1e-15 relative.

    python benchmarks/coach3d_anatomy.py --branch BRANCH.npz --points 0 40 ... [--repeats 3]

-> `results/coach3d_anatomy.json`.
"""

import argparse
import json
import pathlib
import statistics
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax as dfx  # noqa: E402
import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import railjax as rj  # noqa: E402
from railjax.continuation._problem import set_param  # noqa: E402
from railjax.critical._model import _unpack  # noqa: E402
from railjax.periodic._cycle_branch import _sample_states  # noqa: E402
from railjax.periodic._section import PoincareSection  # noqa: E402
from railjax.periodic._sensitivity import detect_sparsity, variational_flow  # noqa: E402
from railjax.periodic._shooting import CycleProblem  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).parent))
import _bench  # noqa: E402

FLANGE_ANGLE = 0.3  # rad: a contact angle above this is flange contact (tread: ~0.03)


def timed(fn, *args, repeats=3):
    out = jax.block_until_ready(fn(*args))  # compile (or warm) first
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return out, statistics.median(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--branch", required=True)
    ap.add_argument("--points", nargs="*", type=int, default=None,
                    help="branch indices (default: 10 spread along the branch)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--eig-points", type=int, default=60)
    ap.add_argument("--draws", type=int, default=5)
    ap.add_argument("--no-implicit", action="store_true")
    ap.add_argument("--implicit-repeats", type=int, default=1)
    ap.add_argument("--jac-check", nargs="*", type=int, default=[],
                    help="branch indices where the Jacobian at 1e-8 is compared with 1e-10")
    ap.add_argument("--out", default=str(_bench.HERE / "results" / "coach3d_anatomy.json"))
    ap.add_argument("--orbits", default=None,
                    help="folder for per-orbit npz (step sizes, contact angles); default: none")
    args = ap.parse_args()
    b = np.load(args.branch)
    k = len(b["p"])
    idx = args.points or list(np.unique(np.linspace(0, k - 1, 10).astype(int)))
    model = rj.vehicles.load("coach-3d")
    f, params, where = _unpack(model)
    names = model.state_names
    iy = np.array([names.index(f"y_ws{j}") for j in range(1, 5)])
    itr = np.array([names.index(f"y_tr{j}") for j in range(1, 5)])
    table = model.params.vehicle.wheel_rail.table
    # Flange clearance: the smallest |y_rel| at which a wheel's contact angle exceeds
    # FLANGE_ANGLE (the tables are symmetric: the left wheel flanges at y_rel > 0).
    ygrid = np.linspace(0.0, 0.012, 2401)
    st = jax.vmap(table)(jnp.asarray(ygrid))
    ang = np.maximum(np.asarray(st.left.angle), np.asarray(st.right.angle))
    clearance = float(ygrid[np.argmax(ang > FLANGE_ANGLE)]) if np.any(ang > FLANGE_ANGLE) \
        else float("nan")
    print(f"flange clearance (angle > {FLANGE_ANGLE} rad): {clearance * 1e3:.3f} mm", flush=True)
    section = PoincareSection(int(b["section_index"]), float(b["section_value"]),
                              int(b["section_direction"]))

    flows = {
        "tsit5_1e-10": rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12),
        "tsit5_1e-8": rj.Flow(dfx.Tsit5(), rtol=1e-8, atol=1e-10),
    }
    if not args.no_implicit:
        flows["kvaerno5_1e-10"] = rj.Flow(rtol=1e-10, atol=1e-12)
        flows["kvaerno5_1e-8"] = rj.Flow(rtol=1e-8, atol=1e-10)

    def make_solve(flow):
        @eqx.filter_jit
        def solve(s, period, par):
            sol = flow.solve(f, s, par, 0.0, period)
            return (sol.ys[-1], sol.stats["num_accepted_steps"], sol.stats["num_rejected_steps"],
                    sol.result == dfx.RESULTS.successful)
        return solve

    solves = {name: make_solve(fl) for name, fl in flows.items()}
    steps_flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12, max_steps=40_000)

    @eqx.filter_jit
    def solve_steps(s, period, par):
        sol = steps_flow.solve(f, s, par, 0.0, period, saveat=dfx.SaveAt(steps=True))
        return sol.ts, sol.ys

    jac_f = eqx.filter_jit(jax.vmap(jax.jacfwd(lambda y, par: f(0.0, y, par)),
                                    in_axes=(0, None)))

    @eqx.filter_jit
    def contact_angles(y_rel):
        s = jax.vmap(table)(y_rel.reshape(-1))
        return s.left.angle.reshape(y_rel.shape), s.right.angle.reshape(y_rel.shape)

    # The corrector's Jacobian: the variational flow at the Jacobians' tolerance, with the
    # sparsity detected as continue_cycles does (from states around the first point).
    par0 = set_param(params, where, float(b["p"][0]))
    s0, y_eq = np.asarray(b["y0"][0]), np.asarray(model.y0())
    base = np.stack([s0, y_eq, 2 * s0 - y_eq, 2 * y_eq - s0])
    samples = _sample_states(list(base))
    sparsity = detect_sparsity(f, par0, samples)
    print("sparsity:", sparsity, flush=True)
    jflow = flows["tsit5_1e-8"]

    @eqx.filter_jit
    def var_flow(s, period, par):
        return variational_flow(jflow, f, s, par, where, period, sparsity)

    jflow10 = flows["tsit5_1e-10"]

    @eqx.filter_jit
    def var_flow10(s, period, par):
        return variational_flow(jflow10, f, s, par, where, period, sparsity)

    def bordered(y1, phi, dp, period, par):
        n = phi.shape[0]
        dy_dt = np.asarray(f(period, y1, par))
        top = np.concatenate([np.asarray(phi) - np.eye(n), dy_dt[:, None],
                              np.asarray(dp)[:, None]], axis=1)
        bottom = np.zeros((1, n + 2))
        bottom[0, section.index] = 1.0
        return np.concatenate([top, bottom])

    problem = CycleProblem(f, params, where, section, flows["tsit5_1e-10"])
    residual = eqx.filter_jit(lambda u, p: problem.residual(u, p))
    rng = np.random.default_rng(0)

    rows = []
    for i in idx:
        i = int(i)
        p = float(b["p"][i])
        s = jnp.asarray(b["y0"][i])
        period = jnp.asarray(float(b["period"][i]))
        par = set_param(params, where, p)
        row = {"index": i, "p": p, "period": float(period),
               "n_unstable": int(b["n_unstable"][i]),
               "max_multiplier": float(np.max(np.abs(b["multipliers"][i]))),
               "amplitude_y_ws1": float(b["amplitude"][i][iy[0]])
               if "amplitude" in b.files else None}
        mu = np.abs(b["multipliers"][i])
        row["multipliers_top4"] = [float(x) for x in np.sort(mu)[::-1][:4]]
        for name, solve in solves.items():
            reps = args.implicit_repeats if name.startswith("kvaerno") else args.repeats
            (y1, acc, rej, ok), wall = timed(solve, s, period, par, repeats=reps)
            row[name] = {"accepted": int(acc), "rejected": int(rej), "ok": bool(ok),
                         "wall_s": wall, "closure": float(jnp.max(jnp.abs(y1 - s)))}
        (_, _, _), wall = timed(var_flow, s, period, par, repeats=max(1, args.repeats - 1))
        row["variational_1e-8_wall_s"] = wall
        # Along the orbit.
        ts, ys = solve_steps(s, period, par)
        ts, ys = np.asarray(ts), np.asarray(ys)
        good = np.isfinite(ts)
        ts, ys = ts[good], ys[good]
        ts = np.concatenate([[0.0], ts])
        ys = np.concatenate([np.asarray(s)[None], ys])
        h = np.diff(ts)
        y_rel = ys[:, iy] - ys[:, itr]
        al, ar = contact_angles(jnp.asarray(y_rel))
        angle = np.maximum(np.asarray(al), np.asarray(ar))  # (steps+1, 4)
        flange = np.any(angle[1:] > FLANGE_ANGLE, axis=1)  # at each step's end
        # Within 0.5 mm of the flange clearance: where the contact angle (and the flange
        # force's stiffness) changes fastest, on the smoothed table.
        transition = np.any(np.abs(np.abs(y_rel[1:]) - clearance) < 5e-4, axis=1)
        row["orbit"] = {
            "steps": int(len(h)), "h_median": float(np.median(h)), "h_min": float(h.min()),
            "h_median_flange": float(np.median(h[flange])) if flange.any() else None,
            "h_median_tread": float(np.median(h[~flange])) if (~flange).any() else None,
            "steps_in_flange": int(flange.sum()),
            "steps_in_transition": int(transition.sum()),
            "time_in_transition": float(h[transition].sum() / h.sum()),
            "h_median_transition": float(np.median(h[transition])) if transition.any()
            else None,
            "time_in_flange": float(h[flange].sum() / h.sum()),
            "max_abs_y_rel_mm": [float(x) for x in 1e3 * np.abs(y_rel).max(0)],
            "max_contact_angle": [float(x) for x in angle.max(0)],
            "flange_clearance_mm": clearance * 1e3,
        }
        # Spectral radius of df/dy at states along the orbit (the steps' end states).
        m = min(args.eig_points, len(h))
        pick = np.unique(np.concatenate([np.linspace(1, len(h), m).astype(int),
                                         [1 + int(np.argmin(h))]]))
        J = np.asarray(jac_f(jnp.asarray(ys[pick]), par))
        lam = [np.linalg.eigvals(Jk) for Jk in J]
        rho = np.array([np.max(np.abs(e)) for e in lam])
        re_min = np.array([np.min(e.real) for e in lam])
        re_max = np.array([np.max(e.real) for e in lam])
        hr = h[pick - 1] * rho
        j_min = int(np.searchsorted(pick, 1 + int(np.argmin(h))))
        w, v = np.linalg.eig(J[j_min])
        top = np.argsort(np.abs(w))[-3:]
        stiff_modes = []
        for t in top:
            comp = np.abs(v[:, t])
            stiff_modes.append({"eig": repr(complex(w[t])),
                                "states": [names[c] for c in np.argsort(comp)[-4:][::-1]]})
        w_all, v_all = np.linalg.eig(J[int(np.argmax(rho))])
        t = int(np.argmax(np.abs(w_all)))
        comp = np.abs(v_all[:, t])
        rho_mode = {"eig": repr(complex(w_all[t])),
                    "states": [names[c] for c in np.argsort(comp)[-4:][::-1]]}
        if args.orbits:
            np.savez(pathlib.Path(args.orbits) / f"orbit{i}.npz", ts=ts, h=h, angle=angle,
                     y_rel=y_rel, pick=pick, rho=rho, re_min=re_min)
        row["eig"] = {
            "rho_max": float(rho.max()), "rho_median": float(np.median(rho)),
            "rho_flange_median": float(np.median(rho[flange[pick - 1]]))
            if flange[pick - 1].any() else None,
            "rho_tread_median": float(np.median(rho[~flange[pick - 1]]))
            if (~flange[pick - 1]).any() else None,
            "re_min": float(re_min.min()), "re_max": float(re_max.max()),
            "h_rho_median": float(np.median(hr)), "h_rho_max": float(hr.max()),
            "h_rho_at_min_step": float(hr[j_min]),
            "stiffest_at_min_step": stiff_modes,
            "stiffest_on_orbit": rho_mode,
            "h_rho_flange_median": float(np.median(hr[flange[pick - 1]]))
            if flange[pick - 1].any() else None,
        }
        if i in args.jac_check:
            out8 = var_flow(s, period, par)
            out10 = var_flow10(s, period, par)
            g8 = bordered(*out8, period, par)
            g10 = bordered(*out10, period, par)
            tau = np.linalg.svd(g10)[2][-1]
            b8, b10 = np.vstack([g8, tau]), np.vstack([g10, tau])
            contraction = np.max(np.abs(np.linalg.eigvals(
                np.eye(len(tau)) - np.linalg.solve(b8, b10))))
            sv = np.linalg.svd(b10, compute_uv=False)
            mu8 = np.sort(np.abs(np.linalg.eigvals(np.asarray(out8[1]))))[::-1][:4]
            mu10 = np.sort(np.abs(np.linalg.eigvals(np.asarray(out10[1]))))[::-1][:4]
            row["jac_check"] = {
                "rel_diff": float(np.linalg.norm(g8 - g10) / np.linalg.norm(g10)),
                "newton_contraction_1e-8_jacobian": float(contraction),
                "bordered_sigma_min": float(sv[-1]), "bordered_cond": float(sv[0] / sv[-1]),
                "mu_1e-8": [float(x) for x in mu8], "mu_1e-10": [float(x) for x in mu10],
                "tau_p": float(tau[-1]),
            }
            print("   jac_check", row["jac_check"], flush=True)
        # Residual noise.
        u = jnp.concatenate([s, period[None]])
        r0 = np.asarray(residual(u, jnp.asarray(p)))
        diffs = []
        for _ in range(args.draws):
            delta = rng.standard_normal(u.shape) * 1e-15 * (1 + np.abs(np.asarray(u)))
            diffs.append(float(np.max(np.abs(np.asarray(residual(u + delta, jnp.asarray(p)))
                                             - r0))))
        row["residual"] = float(np.max(np.abs(r0)))
        row["noise_median"] = statistics.median(diffs)
        row["noise_max"] = max(diffs)
        rows.append(row)
        t10 = row["tsit5_1e-10"]
        t8 = row["tsit5_1e-8"]
        kv = row.get("kvaerno5_1e-10", {})
        print(f"[{i:4d}] v={p:8.3f} T={float(period):.5f} unst={row['n_unstable']} "
              f"T5(1e-10) {t10['accepted']}+{t10['rejected']} {t10['wall_s']*1e3:.0f}ms | "
              f"T5(1e-8) {t8['accepted']}+{t8['rejected']} {t8['wall_s']*1e3:.0f}ms | "
              f"K5(1e-10) {kv.get('accepted')}+{kv.get('rejected')} "
              f"{kv.get('wall_s', float('nan'))*1e3:.0f}ms | var {wall*1e3:.0f}ms | "
              f"rho max {row['eig']['rho_max']:.3g} h*rho med {row['eig']['h_rho_median']:.2f} "
              f"| flange {row['orbit']['time_in_flange']:.3f} of T, "
              f"{row['orbit']['steps_in_flange']} steps, "
              f"angle {max(row['orbit']['max_contact_angle']):.2f}"
              f" | noise {row['noise_median']:.1e} |F| {row['residual']:.1e}", flush=True)
        pathlib.Path(args.out).write_text(json.dumps(
            {"branch": args.branch, "flange_clearance_mm": clearance * 1e3, "rows": rows},
            indent=1))
    print("wrote", args.out)


if __name__ == "__main__":
    main()
