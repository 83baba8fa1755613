"""jaxcont (JAX, orthogonal collocation): equilibria + Hopf event, then cycles from a seed.

jaxcont cannot switch onto the cycle branch at a Hopf point, so its periodic run is seeded
with a cycle: for the exact problems the exact stable cycle at mu = -0.5 sampled on a
period, for rjx-w1 a cycle from a scipy simulation (counted in its pipeline time). The seed
is resampled onto a fixed Gauss-Legendre mesh (ntst x ncol), continued by its
pseudo-arclength scan through the fold of cycles (`Fold` event, refined on its extended
system); multipliers from its collocation monodromy matrix.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from common import CyclePoint, ToolRun, critical_at_fold

NAME = "jaxcont"
NTST, NCOL = 20, 4


def available():
    try:
        import jaxcont
    except ImportError as e:
        return False, f"jaxcont not installed ({e}); `pip install -e '.[compare]'`"
    return True, f"jaxcont {jaxcont.__version__}"


_FIELDS = {}


def _field(problem):
    # One closure per problem, so that repeated (warm) runs can reuse jaxcont's jit caches.
    if problem.name in _FIELDS:
        return _FIELDS[problem.name]

    def f(u, p, args):
        params = eqx.tree_at(problem.lens, problem.params, p)
        return problem.jax_field(0.0, u, params)

    _FIELDS[problem.name] = f
    return f


def settings(problem):
    if problem.name == "w1":
        return dict(eq=dict(ds=2.0, ds_max=5.0, max_steps=100), cyc_span=-1.0,
                    cyc=dict(ds=0.05, ds_min=1e-8, ds_max=0.5, max_steps=200))
    return dict(eq=dict(ds=0.05, ds_max=0.1, max_steps=100), cyc_span=-1.0,
                cyc=dict(ds=0.02, ds_min=1e-8, ds_max=0.1, max_steps=150))


def pipeline(problem, seed_fn):
    import jaxcont as jc
    from jaxcont.core.collocation import Collocation
    from jaxcont.problems.periodic import periodic_orbit_problem

    run = ToolRun()
    s = settings(problem)
    f = _field(problem)
    eq = jc.bif_problem(f, jnp.asarray(problem.y_eq, dtype=float), problem.p_start)
    res = jc.continuation(eq, p_span=(problem.p_start, problem.p_eq_span[1]),
                          settings=jc.ContinuationPar(newton_tol=1e-11, **s["eq"]),
                          events=[jc.Hopf()])
    hopf = [e for e in res.events if e.kind == "hopf"]
    if hopf:
        run.hopf_p = float(hopf[0].p)
    else:
        run.failures.append("no Hopf event on the equilibrium branch")
    p0, (t, y, period) = seed_fn()
    mesh = Collocation(ntst=NTST, ncol=NCOL)
    po = periodic_orbit_problem(f, jnp.asarray(y), jnp.asarray(t), float(period), float(p0),
                                mesh)
    p_end = p0 + s["cyc_span"] * (problem.p_cyc_span[1] - problem.p_cyc_span[0])
    out = jc.continuation(po, p_span=(float(p0), float(p_end)),
                          settings=jc.ContinuationPar(newton_tol=1e-9, **s["cyc"]),
                          events=[jc.Fold()])
    b = out.branch
    states, ps = np.asarray(b.states), np.asarray(b.params)
    n = problem.n
    mult = np.asarray(b.eigenvalues) if b.eigenvalues is not None else None
    for k in range(ps.shape[0]):
        u = states[k]
        nodes = u[: NTST * n].reshape(NTST, n)
        coll = u[NTST * n: NTST * n + NTST * NCOL * n].reshape(NTST * NCOL, n)
        amp = float(np.max(np.abs(np.concatenate([nodes[:, 0], coll[:, 0]]))))
        run.points.append(CyclePoint(float(ps[k]), float(u[-1]), amp,
                                     list(mult[k]) if mult is not None else [],
                                     list(nodes[0])))
    folds = [e for e in out.events if e.kind == "fold"]
    if not folds:
        run.failures.append("no fold of cycles located")
    else:
        fo = folds[0]
        if not fo.info.get("converged", True):
            run.failures.append("fold refinement did not converge (bracket end reported)")
        run.fold_p = float(fo.p)
        u = np.asarray(fo.u)
        run.fold_period = float(u[-1])
        nodes = u[: NTST * n].reshape(NTST, n)
        coll = u[NTST * n: NTST * n + NTST * NCOL * n].reshape(NTST * NCOL, n)
        run.fold_amplitude = float(np.max(np.abs(np.concatenate([nodes[:, 0], coll[:, 0]]))))
        run.fold_y0 = list(nodes[0])
        from jaxcont.stability.floquet import floquet_multipliers

        fm = np.asarray(floquet_multipliers(po.args[2], mesh, jnp.asarray(u),
                                            jnp.asarray(fo.p)))
        run.fold_multiplier = critical_at_fold(fm)
        run.notes.append(f"{len(folds)} fold(s)")
    run.notes.append(f"collocation ntst={NTST}, ncol={NCOL}, fixed mesh; seeded with a cycle")
    return run


__all__ = ["NAME", "available", "pipeline"]
