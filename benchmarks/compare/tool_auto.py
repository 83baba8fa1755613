"""AUTO-07p through its PyPI interface bifpy: equilibria -> HB -> periodic orbits -> LP.

The model is written as plain arithmetic (problems.py) and run on bifpy's native path
(`transpile=True`: traced with sympy, compiled with gfortran into an AUTO-07p equation
file, so no Python callbacks in the inner loop; each call compiles its model, which is part
of every timing). The equilibrium run (IPS=1) finds the Hopf point (HB); a restart there
with IPS=2, ISW=1 switches onto the periodic orbits (AUTO-07p's own Hopf branch switching)
and follows them with adaptive-mesh collocation (NTST=20, NCOL=4, IAD=3) through the fold of
cycles (LP). Floquet multipliers come from AUTO-07p's fort.9 (printed with 6 digits, which
bounds their accuracy here), points from fort.7 (11 digits), labelled points from fort.8.
"""

from __future__ import annotations

from common import CyclePoint, ToolRun, critical_at_fold

NAME = "AUTO-07p (bifpy)"
TOL = dict(epsl=1e-10, epsu=1e-10, epss=1e-8)


def available():
    import shutil

    try:
        import bifpy  # noqa: F401
        from bifpy import auto  # noqa: F401
    except Exception as e:  # ImportError, or the Fortran library failing to load
        return False, f"bifpy not importable ({type(e).__name__}: {e})"
    if shutil.which("gfortran") is None:
        return False, "gfortran not on PATH (bifpy's native path compiles the model)"
    from importlib.metadata import version

    return True, f"bifpy {version('bifpy')} (AUTO-07p, native path)"


def _settings(problem):
    base = dict(ndim=problem.n, npar=1, ntst=20, ncol=4, iad=3, ilp=1, isp=2, mxbf=10, npr=1,
                iads=1, itmx=9, itnw=7, nwtn=3, jac=0, a0=-1e300, a1=1e300, **TOL)
    lo, hi = problem.p_eq_span
    if problem.name == "w1":
        eq = dict(nmx=100, ds=1.0, dsmin=1e-4, dsmax=5.0, rl0=lo - 1.0, rl1=hi)
        po = dict(nmx=300, ds=0.002, dsmin=1e-7, dsmax=0.5, rl0=problem.p_cyc_span[0],
                  rl1=problem.p_cyc_span[1])
    else:
        eq = dict(nmx=50, ds=0.05, dsmin=1e-5, dsmax=0.1, rl0=lo - 0.5, rl1=hi)
        # rl1 just above the Hopf point, so that the restart there is inside the window
        po = dict(nmx=200, ds=-0.02, dsmin=1e-6, dsmax=0.05, rl0=problem.p_cyc_span[0],
                  rl1=1e-3)
    return dict(base, **eq), dict(base, **po)


def pipeline(problem):
    from bifpy import auto
    from bifpy import results as R

    run = ToolRun()
    eq_set, po_set = _settings(problem)
    p0, y0 = float(problem.p_start), [float(v) for v in problem.y_eq]

    def func(state, par):
        return problem.rhs(state, par[0])

    def stpnt(state, par, t):
        for i, v in enumerate(y0):
            state[i] = v
        par[0] = p0

    eq = auto.run(func, stpnt, dict(eq_set, ips=auto.IPS_EQUILIBRIUM), icu=[1],
                  transpile=True)
    hb = [q for b in eq.branches for q in b.points
          if q.point_type == R.PointType.HOPF_BIFURCATION]
    if not hb:
        run.failures.append("no HB on the equilibrium branch")
        return run
    run.hopf_p = _par(hb[0])
    po = auto.restart(func, dict(po_set, ips=auto.IPS_PERIODIC_ORBIT), hb[0],
                      icu=[1, auto.PERIOD_INDEX], isw=auto.ISW_HOPF_TO_PERIODIC_ORBIT,
                      source_ips=auto.IPS_EQUILIBRIUM, transpile=True)
    pts = [q for b in po.branches for q in b.points]
    for q in pts:
        if q.floquet_multipliers is None:  # the Hopf point itself (zero amplitude)
            continue
        orb0 = list(q.periodic_orbit.state[0]) if q.periodic_orbit is not None else None
        run.points.append(CyclePoint(float(q.parameters[0]), float(q.parameters[1]),
                                     float(q.state[0]), list(q.floquet_multipliers), orb0))
    lps = [q for q in pts if q.point_type == R.PointType.FOLD]
    if not lps:
        run.failures.append("no LP (fold of cycles) on the periodic branch")
    else:
        lp = lps[0]
        run.fold_p = _par(lp)
        run.fold_period = float(lp.periodic_orbit.period if lp.periodic_orbit else
                                lp.parameters[1])
        run.fold_amplitude = float(lp.state[0])
        if lp.periodic_orbit is not None:
            run.fold_y0 = list(lp.periodic_orbit.state[0])
        if lp.floquet_multipliers is not None:
            run.fold_multiplier = critical_at_fold(lp.floquet_multipliers)
        run.notes.append(f"{len(lps)} LP(s)")
    bad = [q for q in pts if q.point_type == R.PointType.ABNORMAL_TERMINATION]
    if bad:
        run.failures.append("abnormal termination (MX)")
    run.notes.append("NTST=20, NCOL=4, IAD=3, NPR=1; multipliers printed with 6 digits")
    return run


def _par(point):
    """PAR(1) with the most digits available (fort.8 for labelled points, else fort.7)."""
    if point.all_parameters is not None:
        return float(point.all_parameters[0])
    return float(point.parameters[0])


__all__ = ["NAME", "available", "pipeline"]
