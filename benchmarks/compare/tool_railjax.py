"""railjax: equilibria -> Hopf point -> branch switching -> cycles by shooting -> fold of cycles.

The whole pipeline a user runs (tests/test_cycle_continuation.py): `continue_equilibria`
locates the Hopf point (with omega, eigenvector, first Lyapunov coefficient),
`continue_cycles` switches onto the cycle branch there, follows it through the fold of
cycles and locates the fold on its extended system; multipliers come from the monodromy
block (jacfwd through the ODE solve) of the Jacobian the continuation needs anyway.
"""

from __future__ import annotations

import diffrax as dfx
import equinox as eqx
import jax.numpy as jnp
import numpy as np

import railjax as rj

from common import CyclePoint, ToolRun, critical_at_fold

NAME = "railjax"


def available():
    return True, f"railjax {rj.__version__}"


def flow_for(problem, tight=False):
    rtol, atol = (1e-12, 1e-14) if tight else (1e-10, 1e-12)
    if problem.name == "stiff":
        # Kvaerno5 (L-stable) with railjax's fixed stage root finder
        return rj.Flow(rj.periodic.implicit_solver(), rtol=rtol, atol=atol)
    return rj.Flow(dfx.Tsit5(), rtol=rtol, atol=atol)


def settings(problem):
    if problem.name == "w1":
        # amplitude: the normal form is no guide here (the creep law is only C1 at the
        # centre, so l1 is not the leading nonlinearity); start on a 1e-3 max-norm cycle.
        return dict(eq=dict(ds=5.0, ds_max=10.0), cyc=dict(max_steps=80, amplitude=1e-3))
    return dict(eq=dict(ds=0.07, ds_max=0.1), cyc=dict(max_steps=80))


def pipeline(problem, tight=False, method="shooting"):
    s = settings(problem)
    params = eqx.tree_at(problem.lens, problem.params, jnp.asarray(problem.p_start))
    br = rj.continue_equilibria(problem.jax_field, jnp.asarray(problem.y_eq), params,
                                problem.lens, p_span=problem.p_eq_span, **s["eq"])
    hopfs = br.hopf_points()
    run = ToolRun()
    if not hopfs:
        run.failures.append("no Hopf point on the equilibrium branch")
        return run, None
    h = hopfs[0]
    run.hopf_p = float(h.p)
    cb = rj.continue_cycles(problem.jax_field, h, params, problem.lens,
                            p_span=problem.p_cyc_span, flow=flow_for(problem, tight),
                            method=method, **s["cyc"])
    k = int(cb.num_points)
    p, per = np.asarray(cb.p), np.asarray(cb.period)
    amp, mult = np.asarray(cb.amplitude[:, 0]), np.asarray(cb.multipliers)
    y0 = np.asarray(cb.y0)
    run.points = [CyclePoint(float(p[i]), float(per[i]), float(amp[i]), list(mult[i]),
                             list(y0[i])) for i in range(k)]
    folds = cb.fold_points()
    if not folds:
        run.failures.append("no fold of cycles located")
    else:
        f = folds[0]
        if not f.converged:
            run.failures.append("fold extended system did not converge")
        run.fold_p, run.fold_period = float(f.p), float(f.period)
        run.fold_multiplier = complex(f.multiplier)
        run.fold_y0 = list(np.asarray(f.y0))
        run.notes.append(f"{len(folds)} fold(s)")
    if cb.result != rj.RESULTS.reached_p_max and cb.result != rj.RESULTS.reached_p_min:
        run.notes.append(f"ended: {cb.result}")
    return run, (cb, params)


def fold_amplitude(problem, cb, params, fold_p, tight=False):
    """max_t |y_0| on the fold cycle (one period from the located point), for the table."""
    f = cb.fold_points()[0]
    pf = eqx.tree_at(problem.lens, params, jnp.asarray(fold_p))
    ts = jnp.linspace(0.0, f.period, 2001)
    sol = flow_for(problem, tight).trajectory(problem.jax_field, jnp.asarray(f.y0), pf, ts)
    return float(np.max(np.abs(np.asarray(sol.ys)[:, 0])))


def run(problem):
    out, extra = pipeline(problem)
    return out, extra


def postprocess(problem, out: ToolRun, extra):
    if extra is not None and out.fold_p is not None:
        cb, params = extra
        out.fold_amplitude = fold_amplitude(problem, cb, params, out.fold_p)
    return out


__all__ = ["NAME", "available", "pipeline", "postprocess", "critical_at_fold"]
