"""Why a cycle branch's corrector fails: noise of the shooting residual and Newton's steps.

Runs `critical_speeds(model, cycles=False)` for the Hopf point, a short hunting branch from
it (`continue_cycles` with an explicit first amplitude), and then, at the last accepted
point: the residual there, its change under random perturbations of 1e-12, 1e-10 and 1e-8
(relative), and eight Newton iterations of the corrector from predictors at `ds = 1e-2`
and `1e-4`, each with `max |F|`, the step, the Cauchy test's ratio (converged below 1) and
the condition number of the bordered Jacobian.

    python benchmarks/corrector_probe.py --model coach-3d             # amplitude cap/10
    python benchmarks/corrector_probe.py --model coach-3d --amplitude 1e-4 --max-steps 12

Prints only (the run of record is quoted in benchmarks/README.md, branch_profile section).
"""

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import railjax as rj  # noqa: E402
import railjax.periodic._cycle_branch as cycle_branch  # noqa: E402
from railjax.continuation._problem import set_param  # noqa: E402
from railjax.critical._model import _unpack  # noqa: E402

T0 = time.perf_counter()


def log(*a):
    print(f"[{time.perf_counter() - T0:7.1f} s]", *a, flush=True)


@eqx.filter_jit
def _residual(problem, u, p):
    return problem.residual(u, p)


@eqx.filter_jit
def _residual_and_jacobian(problem, u, p):
    return problem.residual_and_jacobian(u, p)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="coach-3d")
    ap.add_argument("--v-range", nargs=2, type=float, default=(20.0, 160.0))
    ap.add_argument("--amplitude", type=float, default=None,
                    help="first cycle's nominal amplitude (default: 1/10 of the cap)")
    ap.add_argument("--max-steps", type=int, default=14)
    args = ap.parse_args()
    model = rj.vehicles.load(args.model)
    lo, hi = args.v_range
    h = rj.critical_speeds(model, v_range=(lo, hi), cycles=False).hopf
    log("v_lin", h.p, "Hz", h.frequency)
    f, params, where = _unpack(model)
    params = set_param(params, where, lo)
    cap = 1e-2 * max(1.0, float(np.max(np.abs(np.asarray(h.y)))))
    amplitude = cap / 10 if args.amplitude is None else args.amplitude

    captured, states = {}, []
    run = cycle_branch.run_continuation

    def spy(problem, alg, u0, p0, **kw):  # keep the run's problem and algorithm
        captured["problem"], captured["alg"] = problem, alg
        return run(problem, alg, u0, p0, **kw)

    def callback(state):
        states.append(state)
        log("step", int(state.num_steps), "accepted", bool(state.accepted),
            "p", float(state.p), "ds", float(state.ds), "J", int(state.num_newton),
            "R", int(state.num_residual))

    cycle_branch.run_continuation = spy
    try:
        br = rj.continue_cycles(f, h, params, where, p_span=(lo, hi), amplitude=amplitude,
                                max_steps=args.max_steps, locate=(), callback=callback)
    finally:
        cycle_branch.run_continuation = run
    log("branch", int(br.num_points), "points,", br.result)
    problem, alg = captured["problem"], captured["alg"]
    last = [s for s in states if bool(s.accepted)][-1]
    m = last.u.shape[0]
    w = alg.weights(m, last.u.dtype)
    z = jnp.concatenate([last.u, last.p[None]])
    log("u_scale", alg.u_scale, "p_scale", alg.p_scale, "amplitude",
        float(np.max(np.asarray(last.observed["amplitude"]))))
    g0 = np.asarray(_residual(problem, last.u, last.p))
    log("residual at the last point", np.max(np.abs(g0)))
    rng = np.random.default_rng(0)
    for eps in (1e-12, 1e-10, 1e-8):
        d = rng.standard_normal(m + 1) * eps * (np.abs(np.asarray(z)) + 1e-3)
        zz = z + d
        g = np.asarray(_residual(problem, zz[:m], zz[m]))
        log(f"perturbation {eps:g}: max |G(z + d) - G(z)| = {np.max(np.abs(g - g0)):.3e}")
    rtol, atol = alg.corrector.rtol, alg.corrector.atol
    for ds in (1e-2, 1e-4):
        z_pred = z + ds * last.tau
        wtau = w * last.tau
        zk = z_pred
        for it in range(8):
            g, jg = _residual_and_jacobian(problem, zk[:m], zk[m])
            big_f = np.concatenate([np.asarray(g), [float(jnp.dot(wtau, zk - z_pred))]])
            a = np.concatenate([np.asarray(jg), np.asarray(wtau)[None]], 0)
            dz = np.linalg.solve(a, big_f)
            test = np.max(np.abs(dz) / (atol + rtol * np.abs(np.asarray(zk) - dz)))
            log(f"ds {ds:g} iteration {it}: max|F| {np.max(np.abs(big_f)):.3e} "
                f"|dz| {np.linalg.norm(dz):.3e} Cauchy test {test:.3e} "
                f"cond {np.linalg.cond(a):.3e}")
            zk = zk - dz


if __name__ == "__main__":
    main()
