"""A hand-rolled scipy baseline: what a user writes without a continuation toolkit.

- Equilibria and Hopf point: `scipy.optimize.root` on f(y, p) = 0 on a grid of p, central
  finite-difference Jacobians, `brentq` on the real part of the leading complex pair.
- Cycles: single shooting on a Poincare section `y[i] = 0` crossed upwards, unknowns the other
  components and the period; the flow by `solve_ivp(method="Radau", rtol=1e-10, atol=1e-12)`;
  Newton by `scipy.optimize.root(method="hybr")` (MINPACK, its own finite-difference
  Jacobian). The first cycle comes from a simulation (the stable cycle attracts), then
  natural-parameter continuation in p with step halving, towards the fold.
- Multipliers: forward finite-difference monodromy, step sqrt(rtol) times the component scale.
- Fold of cycles: natural continuation cannot pass it, so the estimate is the vertex of the
  parabola p(amplitude) through the last three converged points.

The unstable branch (between the Hopf point and the fold) is not reached: natural-parameter
continuation cannot turn at the fold, and starting it at the Hopf point would need the normal
form that this baseline does not have.
"""

from __future__ import annotations

import numpy as np
import scipy
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, root

from common import CyclePoint, ToolRun, critical_at_fold

NAME = "scipy (Radau + FD)"
RTOL, ATOL = 1e-10, 1e-12


def available():
    return True, f"scipy {scipy.__version__}"


def _fd_jac(fun, y, h=1e-6):
    n = y.size
    jac = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h * max(1.0, abs(y[j]))
        jac[:, j] = (np.asarray(fun(y + e)) - np.asarray(fun(y - e))) / (2 * e[j])
    return jac


def _lead_complex_real(problem, p, y_guess):
    sol = root(lambda y: problem.rhs(y, p), y_guess, method="hybr", options={"xtol": 1e-13})
    ev = np.linalg.eigvals(_fd_jac(lambda y: problem.rhs(y, p), sol.x))
    cplx = ev[np.abs(ev.imag) > 1e-8 * (1 + np.abs(ev))]
    if cplx.size == 0:
        return np.nan, sol.x
    return float(np.max(cplx.real)), sol.x


def find_hopf(problem, steps=40):
    lo, hi = problem.p_eq_span
    grid = np.linspace(problem.p_start, hi, steps + 1)
    y = np.asarray(problem.y_eq, float)
    prev = None
    for p in grid:
        g, y = _lead_complex_real(problem, p, y)
        if prev is not None and np.isfinite(g) and np.isfinite(prev[1]) and prev[1] * g < 0:
            return brentq(lambda q: _lead_complex_real(problem, q, y)[0], prev[0], p,
                          xtol=1e-14, rtol=1e-14)
        prev = (p, g)
    return None


class Shooter:
    """Single shooting on the section y[index] = 0 (upward crossings) at parameter p."""

    def __init__(self, problem, index, scale):
        self.problem, self.index, self.scale = problem, index, np.asarray(scale, float)
        self.n = problem.n

    def flow(self, s, period, p, dense=False):
        f = self.problem.rhs
        sol = solve_ivp(lambda t, y: f(y, p), (0.0, period), s, method="Radau", rtol=RTOL,
                        atol=ATOL, dense_output=dense)
        if not sol.success:
            raise RuntimeError(sol.message)
        return sol

    def unpack(self, u):
        s = np.insert(u[:-1], self.index, 0.0)
        return s, u[-1]

    def residual(self, u, p):
        s, period = self.unpack(u)
        if not (period > 0):
            return np.full(self.n, 1e3)
        return self.flow(s, period, p).y[:, -1] - s

    def correct(self, u0, p):
        sol = root(self.residual, u0, args=(p,), method="hybr",
                   options={"xtol": 1e-11, "maxfev": 8 * (self.n + 1)})
        ok = np.max(np.abs(self.residual(sol.x, p))) < 1e-7 and sol.x[-1] > 0
        return sol.x, bool(ok)

    def point(self, u, p):
        s, period = self.unpack(u)
        base = self.flow(s, period, p, dense=True)
        ts = np.linspace(0.0, period, 2001)
        amp = float(np.max(np.abs(base.sol(ts)[0])))
        end = base.y[:, -1]
        mono = np.empty((self.n, self.n))
        for j in range(self.n):
            h = np.sqrt(RTOL) * max(abs(s[j]), self.scale[j])
            e = np.zeros(self.n)
            e[j] = h
            mono[:, j] = (self.flow(s + e, period, p).y[:, -1] - end) / h
        return CyclePoint(float(p), float(period), amp, list(np.linalg.eigvals(mono)), list(s))


def first_cycle(problem, shooter, p, y_start, transient):
    """Simulate until the transient has died out, then cut the section: the first guess."""
    f = problem.rhs
    sim = solve_ivp(lambda t, y: f(y, p), (0.0, transient), y_start, method="Radau",
                    rtol=1e-8, atol=1e-10, dense_output=True)
    ts = np.linspace(0.8 * transient, transient, 20001)
    ys = sim.sol(ts)
    c = ys[shooter.index]
    up = np.flatnonzero((c[:-1] < 0) & (c[1:] >= 0))
    if up.size < 2:
        raise RuntimeError("no periodic crossings of the section after the transient")
    k0, k1 = up[-2], up[-1]
    s = ys[:, k1]
    period = ts[k1] - ts[k0]
    return np.append(np.delete(s, shooter.index), period)


def _vertex(ps, amps):
    """Vertex of the parabola p(a) through three points (the fold estimate)."""
    c = np.polyfit(np.asarray(amps), np.asarray(ps), 2)
    if c[0] == 0:
        return None
    a_star = -c[1] / (2 * c[0])
    return float(np.polyval(c, a_star))


def config(problem):
    if problem.name == "w1":
        return dict(index=0, scale=[0.01, 2e-3, 0.2, 0.05], p_start=110.0, dp=-5.0,
                    dp_min=0.01, y_start=[0.008, 0.0, 0.0, 0.0], transient=10.0,
                    p_end=problem.p_cyc_span[0])
    n = problem.n
    return dict(index=1, scale=[1.0] * n, p_start=-0.02, dp=-0.1, dp_min=1e-3,
                y_start=[1.4, 0.0, 2.0][:n], transient=60.0, p_end=problem.p_cyc_span[0])


TIME_BUDGET_S = 300.0  # per pipeline: the whole benchmark must stay under 20 minutes


def pipeline(problem, budget_s=TIME_BUDGET_S):
    import time

    t_start = time.perf_counter()
    run = ToolRun()
    cfg = config(problem)
    run.hopf_p = find_hopf(problem)
    if run.hopf_p is None:
        run.failures.append("no Hopf point found on the grid")
    shooter = Shooter(problem, cfg["index"], cfg["scale"])
    p = cfg["p_start"]
    u, ok = shooter.correct(first_cycle(problem, shooter, p, np.asarray(cfg["y_start"], float),
                                        cfg["transient"]), p)
    if not ok:
        run.failures.append(f"shooting did not converge on the first cycle at p = {p}")
        return run
    run.points.append(shooter.point(u, p))
    dp, hist = cfg["dp"], [(p, u)]
    while abs(dp) >= cfg["dp_min"] and (p + dp) > cfg["p_end"]:
        if time.perf_counter() - t_start > budget_s:
            run.failures.append(f"stopped at the time budget ({budget_s:.0f} s) at p = {p:.6g}")
            break
        guess = u if len(hist) < 2 else u + (u - hist[-2][1]) * dp / (p - hist[-2][0])
        u_new, ok = shooter.correct(guess, p + dp)
        if ok and abs(u_new[-1] - u[-1]) < 0.2 * u[-1]:
            p, u = p + dp, u_new
            hist.append((p, u))
            run.points.append(shooter.point(u, p))
        else:
            dp /= 2
    if len(run.points) >= 3:
        last = run.points[-3:]
        run.fold_p = _vertex([q.p for q in last], [q.amplitude for q in last])
        run.notes.append("fold: vertex of p(amplitude) through the last 3 points")
        run.fold_period = run.points[-1].period
        run.fold_amplitude = run.points[-1].amplitude
        run.fold_multiplier = critical_at_fold(run.points[-1].multipliers)
        run.fold_y0 = run.points[-1].y0
        run.notes.append("fold period/amplitude/multiplier: the last converged point")
    run.notes.append("unstable branch not reached (natural continuation)")
    return run


__all__ = ["NAME", "available", "pipeline"]
