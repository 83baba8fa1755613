"""Critical speeds: the linear one (Hopf of the stationary running) and the nonlinear one
(the lowest fold of the hunting branch), by continuation and as differentiable functions.

`critical_speeds` runs the seed's whole analysis: equilibria over the speed range, the first
Hopf point (`v_lin`), the cycle branch switched on at the Hopf point, and its lowest fold
(`v_nlin`, below which no hunting exists). `linear_critical_speed` and
`nonlinear_critical_speed` then solve the Hopf and the fold-of-cycles extended systems
directly from those points; they are `jax.grad`/`jax.jacfwd`/`jax.vmap`-able in every model
parameter, with derivatives by the implicit function theorem (`implicit_root`).
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._custom_types import Array, Lens, Params, VectorField
from .._misc import check_float64
from ..continuation._branch import EquilibriumBranch, SpecialPoint
from ..continuation._equilibria import continue_equilibria
from ..continuation._problem import EquilibriumProblem, StableLens, set_param
from ..periodic._cycle_branch import CycleBranch, CycleSpecialPoint, continue_cycles
from ..periodic._flow import Flow
from ..periodic._section import PoincareSection
from ..periodic._shooting import CycleProblem, orbit_amplitude
from ._implicit import implicit_root


class Problem(eqx.Module):
    """A generic problem for the critical-speed functions: `f(t, y, params)`, a lens, a start.

    Vehicle models (`rj.vehicles.load(...)`) already provide the same attributes
    (`vector_field`, `params`, `speed`, `y0()`).
    """

    vector_field: VectorField = eqx.field(static=True)
    params: Params
    speed: Lens = eqx.field(static=True, converter=StableLens)
    start: Array

    def y0(self):
        return self.start


def _unpack(model):
    f = model.vector_field
    where = StableLens(model.speed)
    return f, model.params, where


# -- the extended systems (pure, hashable callables) ----------------------------------------


class HopfGuess(eqx.Module):
    """A start for the Hopf system: equilibrium `u`, speed `p`, `omega`, eigenvector `q`."""

    u: Array
    p: Array
    omega: Array
    q: Array  # complex
    params: Params  # where the guess was computed (the homotopy starts there)

    @classmethod
    def from_point(cls, hopf: SpecialPoint, params) -> "HopfGuess":
        return cls(jnp.asarray(hopf.y), jnp.asarray(hopf.p), jnp.asarray(hopf.omega),
                   jnp.asarray(hopf.eigenvector), params)


class FoldGuess(eqx.Module):
    """A start for the fold-of-cycles system: point `s` on `section`, period, speed."""

    s: Array
    period: Array
    p: Array
    v: Array  # null vector of the shooting Jacobian at the fold, (n + 1,)
    section: PoincareSection
    flow: Flow
    params: Params  # where the guess was computed (the homotopy starts there)

    @classmethod
    def from_point(cls, fold: CycleSpecialPoint, section, flow, params) -> "FoldGuess":
        return cls(jnp.asarray(fold.y0), jnp.asarray(fold.period), jnp.asarray(fold.p),
                   jnp.asarray(fold.null_vector), section, flow, params)


class _HopfSystem(eqx.Module):
    # z = (u, p, omega, q_r, q_i); phase fixed by Im q_k = 0, scale by |q| = 1.
    f: VectorField = eqx.field(static=True)
    where: Lens = eqx.field(static=True)
    k: int = eqx.field(static=True)

    def __call__(self, z, params):
        n = (z.shape[0] - 2) // 3
        u, p, om = z[:n], z[n], z[n + 1]
        qr, qi = z[n + 2:2 * n + 2], z[2 * n + 2:]
        problem = EquilibriumProblem(self.f, params, self.where)

        def a_times(v):
            return jax.jvp(lambda x: problem.residual(x, p), (u,), (v,))[1]

        return jnp.concatenate([
            problem.residual(u, p), a_times(qr) + om * qi, a_times(qi) - om * qr,
            qi[self.k][None], (jnp.dot(qr, qr) + jnp.dot(qi, qi) - 1.0)[None],
        ])


def _value_and_jacfwd(g, x):
    # (g(x), dg/dx) in one forward pass: the primal is computed once, the tangents batched.
    basis = jnp.eye(x.shape[0], dtype=x.dtype)
    y, jac = jax.vmap(lambda t: jax.jvp(g, (x,), (t,)), out_axes=(None, -1))(basis)
    return y, jac


class _HopfJacobian(eqx.Module):
    # The Hopf system's residual and Jacobian from the blocks of the equilibrium problem: one
    # forward pass over (u, p) (n + 1 tangents) of g = (f, A q_r, A q_i) gives A = f_u, f_p
    # and the Hessian-vector products d(A q)/d(u, p); the q- and omega-columns are A, omega I
    # and q itself. jacfwd of the whole residual would push 3n + 2 tangents instead.
    system: _HopfSystem

    def __call__(self, z, params):
        f, where, k = self.system.f, self.system.where, self.system.k
        n = (z.shape[0] - 2) // 3
        om = z[n + 1]
        qr, qi = z[n + 2:2 * n + 2], z[2 * n + 2:]
        problem = EquilibriumProblem(f, params, where)

        def g(x):
            def res(u):
                return problem.residual(u, x[n])

            r, aqr = jax.jvp(res, (x[:n],), (qr,))
            _, aqi = jax.jvp(res, (x[:n],), (qi,))
            return jnp.concatenate([r, aqr, aqi])

        y, gj = _value_and_jacfwd(g, z[:n + 1])  # (3n,), (3n, n + 1)
        a = gj[:n, :n]
        eye, zero = jnp.eye(n, dtype=z.dtype), jnp.zeros((n, n), dtype=z.dtype)
        col_om = jnp.concatenate([jnp.zeros(n, dtype=z.dtype), qi, -qr])[:, None]
        top = jnp.concatenate([
            gj, col_om,
            jnp.concatenate([zero, a, -om * eye]), jnp.concatenate([zero, om * eye, a]),
        ], axis=1)
        row_phase = jnp.zeros(3 * n + 2, dtype=z.dtype).at[2 * n + 2 + k].set(1.0)
        row_norm = jnp.concatenate([jnp.zeros(n + 2, dtype=z.dtype), 2 * qr, 2 * qi])
        jac = jnp.concatenate([top, row_phase[None], row_norm[None]])
        r = jnp.concatenate([
            y[:n], y[n:2 * n] + om * qi, y[2 * n:] - om * qr,
            qi[k][None], (jnp.dot(qr, qr) + jnp.dot(qi, qi) - 1.0)[None],
        ])
        return r, jac


class _CycleFoldSystem(eqx.Module):
    # z = (s, T, p, v) with v in R^{n+1}: R(s, T; p) = 0, R_u v = 0, |v_s| = 1.
    # The normalisation is on the state part of v only: at an equilibrium s = u*, every T and
    # p solve R = 0 with the null vector v = e_T, a spurious family that |v| = 1 would admit.
    f: VectorField = eqx.field(static=True)
    where: Lens = eqx.field(static=True)

    def __call__(self, z, bundle):
        params, section, flow = bundle
        m = (z.shape[0] - 1) // 2
        u, p, v = z[:m], z[m], z[m + 1:]
        problem = CycleProblem(self.f, params, self.where, section, flow)
        r, rv = jax.jvp(lambda x: problem.residual(x, p), (u,), (v,))
        vs = v[:-1]
        return jnp.concatenate([r, rv, (jnp.dot(vs, vs) - 1.0)[None]])


class _CycleFoldJacobian(eqx.Module):
    # The fold-of-cycles system's residual and Jacobian: one forward pass over (u, p) (m + 1
    # tangents, each a shooting with its variational equations) of g = (R, R_u v) gives
    # [R_u, R_p] and d(R_u v)/d(u, p); the v-columns are R_u again. jacfwd of the whole
    # residual would push 2m + 1 tangents through the second-order shooting.
    system: _CycleFoldSystem

    def __call__(self, z, bundle):
        params, section, flow = bundle
        f, where = self.system.f, self.system.where
        m = (z.shape[0] - 1) // 2
        v = z[m + 1:]
        problem = CycleProblem(f, params, where, section, flow)

        def g(x):
            r, rv = jax.jvp(lambda uu: problem.residual(uu, x[m]), (x[:m],), (v,))
            return jnp.concatenate([r, rv])

        y, gj = _value_and_jacfwd(g, z[:m + 1])  # (2m,), (2m, m + 1)
        r_u = gj[:m, :m]
        v_cols = jnp.concatenate([jnp.zeros((m, m), dtype=z.dtype), r_u])
        row_norm = jnp.concatenate([jnp.zeros(m + 1, dtype=z.dtype), 2 * v[:-1],
                                    jnp.zeros(1, dtype=z.dtype)])
        jac = jnp.concatenate([jnp.concatenate([gj, v_cols], axis=1), row_norm[None]])
        vs = v[:-1]
        return jnp.concatenate([y, (jnp.dot(vs, vs) - 1.0)[None]]), jac


def linear_critical_speed(model, params: Params, guess: HopfGuess, *, homotopy_steps: int = 4):
    """`v_lin` by one Newton solve of the Hopf system, differentiable in `params`.

    **Arguments:**

    - `model`: a vehicle model or `rj.Problem` (its `vector_field` and `speed` lens are used).
    - `params`: the parameters (a PyTree like `model.params`), e.g. with a suspension value
      changed by `eqx.tree_at`; `jax.grad`, `jax.jacfwd` and `jax.vmap` apply.
    - `guess`: a `HopfGuess`, e.g. `CriticalSpeeds.hopf_guess`.
    - `homotopy_steps`: intermediate solves from `guess.params` to `params`.

    **Returns:** `(v_lin, omega, converged)`; NaN where Newton failed.
    """
    f, _, where = _unpack(model)
    q = guess.q / jnp.linalg.norm(guess.q)
    k = int(np.argmax(np.abs(np.asarray(q)))) if not isinstance(q, jax.core.Tracer) else 0
    return _v_lin(_HopfSystem(f, where, k), params, guess, homotopy_steps)


def _hopf_z0(system, guess):
    q = guess.q / jnp.linalg.norm(guess.q)
    q = q * jnp.exp(-1j * jnp.angle(q[system.k]))
    return jnp.concatenate([guess.u, guess.p[None], jnp.abs(guess.omega)[None], q.real,
                            q.imag])


def _v_lin_z(system, params, guess, homotopy_steps):
    z, ok = implicit_root(system, _hopf_z0(system, guess), params, params0=guess.params,
                          homotopy_steps=homotopy_steps, jacobian=_HopfJacobian(system))
    return z, ok


@eqx.filter_jit
def _v_lin(system, params, guess, homotopy_steps):
    n = guess.u.shape[0]
    z, ok = _v_lin_z(system, params, guess, homotopy_steps)
    return z[n], z[n + 1], ok


def nonlinear_critical_speed(model, params: Params, guess: FoldGuess, *,
                             homotopy_steps: int = 8):
    """`v_nlin` by one Newton solve of the fold-of-cycles system, differentiable in `params`.

    The unknowns are the cycle (point on the section, period), the speed and the null vector
    of the shooting Jacobian; derivatives come from the implicit function theorem.

    `homotopy_steps` intermediate solves walk from `guess.params` to `params` (the
    fold system's Newton basin is small: the multiplier depends exponentially on the period).

    **Returns:** `(v_nlin, period, converged)`; NaN where Newton failed.
    """
    f, _, where = _unpack(model)
    return _v_nlin(_CycleFoldSystem(f, where), params, guess, homotopy_steps)


_FOLD_NEWTON = optx.Newton(rtol=1e-9, atol=1e-9)


def _fold_z0(guess):
    u0 = jnp.concatenate([guess.s, guess.period[None]])
    v0 = guess.v / jnp.linalg.norm(guess.v[:-1])
    return jax.lax.stop_gradient(jnp.concatenate([u0, guess.p[None], v0]))


def _v_nlin_z(system, params, guess, homotopy_steps, z0=None, params0=None,
              predictor=False):
    f, where = system.f, system.where
    z0 = _fold_z0(guess) if z0 is None else z0
    params0 = guess.params if params0 is None else params0
    m = guess.s.shape[0] + 1
    # The shooting residual is only as exact as the integration (rtol ~1e-10 on states of
    # order one), so the Newton tolerance sits above that noise floor.
    z, ok = implicit_root(system, z0, (params, guess.section, guess.flow),
                          newton=_FOLD_NEWTON,
                          params0=(params0, guess.section, guess.flow),
                          homotopy_steps=homotopy_steps, jacobian=_CycleFoldJacobian(system),
                          predictor=predictor)
    # A genuine cycle is not a rest point: the vector field does not vanish on it.
    speed = jnp.max(jnp.abs(f(jnp.zeros(()), z[:m - 1], set_param(params, where, z[m]))))
    ok = ok & (speed > 1e-8 * (1.0 + jnp.max(jnp.abs(z[:m - 1]))))
    z = jnp.where(ok, z, jnp.nan)
    return z, ok


@eqx.filter_jit
def _v_nlin(system, params, guess, homotopy_steps):
    m = guess.s.shape[0] + 1
    z, ok = _v_nlin_z(system, params, guess, homotopy_steps)
    return z[m], z[m - 1], ok


# -- warm-started sweeps --------------------------------------------------------------------


class WarmStartedSpeed(eqx.Module):
    """`fn(params, state) -> ((speed, omega_or_period, converged), state)` for
    `rj.sweep(..., carry=True)`: each point is solved from its grid neighbour's solution.

    Built by `warm_linear_critical_speed` / `warm_nonlinear_critical_speed`. With
    `state=None` (the first chunk of a sweep) a point is solved exactly as the single-point
    function does it, from the stored guess through `homotopy_steps` intermediate solves;
    otherwise Newton starts from the tangent prediction at the neighbour's solution
    (`implicit_root(..., predictor=True)`) and walks from the neighbour's parameters in
    `warm_homotopy_steps` Euler-Newton steps (0: one predicted Newton solve). Where the neighbour
    failed, the stored guess is used instead. The root is the same as the single-point
    function's (same extended system, Newton to the same tolerance), only cheaper to reach.
    """

    system: eqx.Module
    guess: eqx.Module
    kind: str = eqx.field(static=True)
    homotopy_steps: int = eqx.field(static=True)
    warm_homotopy_steps: int = eqx.field(static=True)

    def __call__(self, params, state):
        dyn, _ = eqx.partition(params, eqx.is_inexact_array)
        if self.kind == "hopf":
            n = self.guess.u.shape[0]
            if state is None:
                z, ok = _v_lin_z(self.system, params, self.guess, self.homotopy_steps)
            else:
                z_prev, dyn_prev, ok_prev = state
                z0 = jnp.where(ok_prev, z_prev, _hopf_z0(self.system, self.guess))
                p0 = _where_tree(ok_prev, dyn_prev, self.guess.params, params)
                z, ok = implicit_root(self.system, z0, params, params0=p0,
                                      homotopy_steps=self.warm_homotopy_steps,
                                      jacobian=_HopfJacobian(self.system), predictor=True)
            out = (z[n], z[n + 1], ok)
        else:
            m = self.guess.s.shape[0] + 1
            if state is None:
                z, ok = _v_nlin_z(self.system, params, self.guess, self.homotopy_steps)
            else:
                z_prev, dyn_prev, ok_prev = state
                z0 = jnp.where(ok_prev, z_prev, _fold_z0(self.guess))
                p0 = _where_tree(ok_prev, dyn_prev, self.guess.params, params)
                z, ok = _v_nlin_z(self.system, params, self.guess, self.warm_homotopy_steps,
                                  z0=z0, params0=p0, predictor=True)
            out = (z[m], z[m - 1], ok)
        return out, (jax.lax.stop_gradient(z), jax.lax.stop_gradient(dyn), ok)


def _where_tree(pred, dyn_a, params_b, like):
    # Parameters `dyn_a` (the inexact leaves) where `pred`, else `params_b`; structure of `like`.
    dyn_b, _ = eqx.partition(params_b, eqx.is_inexact_array)
    _, static = eqx.partition(like, eqx.is_inexact_array)
    mixed = jax.tree_util.tree_map(lambda a, b: jnp.where(pred, a, b), dyn_a, dyn_b)
    return eqx.combine(mixed, static)


def warm_linear_critical_speed(model, guess: HopfGuess, *, homotopy_steps: int = 4,
                               warm_homotopy_steps: int = 0) -> WarmStartedSpeed:
    """`linear_critical_speed` for `rj.sweep(..., carry=True)`, warm-started from neighbours.

    `rj.sweep(warm_linear_critical_speed(model, guess), params, (lens_a, lens_b), (a, b),
    batch_size=len(b), carry=True)` gives the same `(v_lin, omega, converged)` as sweeping
    `linear_critical_speed(model, p, guess)`, from one Newton solve per point instead of
    `homotopy_steps + 1`.
    """
    f, _, where = _unpack(model)
    q = guess.q / jnp.linalg.norm(guess.q)
    k = int(np.argmax(np.abs(np.asarray(q))))
    return WarmStartedSpeed(_HopfSystem(f, where, k), guess, "hopf", homotopy_steps,
                            warm_homotopy_steps)


def warm_nonlinear_critical_speed(model, guess: FoldGuess, *, homotopy_steps: int = 8,
                                  warm_homotopy_steps: int = 0) -> WarmStartedSpeed:
    """`nonlinear_critical_speed` for `rj.sweep(..., carry=True)`, warm-started from
    neighbours (see `warm_linear_critical_speed`); returns `(v_nlin, period, converged)`."""
    f, _, where = _unpack(model)
    return WarmStartedSpeed(_CycleFoldSystem(f, where), guess, "fold", homotopy_steps,
                            warm_homotopy_steps)


# -- the whole analysis ---------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class CriticalSpeeds:
    """The critical speeds of a model and how they were found.

    **Fields:**

    - `v_lin`: linear critical speed (first Hopf point of the stationary solution), m/s.
    - `v_nlin`: nonlinear critical speed (lowest fold of the hunting branch), m/s; equal to
      `v_lin` when the Hopf point is supercritical and no fold lies below it; NaN if the
      cycle branch left `v_range` without a fold.
    - `hopf_frequency`: hunting frequency at the Hopf point, Hz.
    - `hopf_type`: "subcritical" (cycles bend back below `v_lin`) or "supercritical", read
      off the computed cycle branch; `lyapunov` is the first Lyapunov coefficient (only
      meaningful for smooth models: creep laws with `|creepage|` terms are not C^3).
    - `fold_amplitude`: `max_t |y_state|` on the cycle at the fold, in the state's unit.
    - `equilibria`, `cycles`: the branches; `hopf_guess`, `fold_guess` start the direct
      solves of `linear_critical_speed` / `nonlinear_critical_speed`.
    - `diagnostics`: steps, Newton iterations, result codes, wall times.
    """

    v_lin: float
    v_nlin: float
    hopf_frequency: float
    hopf_type: str
    lyapunov: float
    fold_amplitude: float
    fold_period: float
    state: str
    equilibria: EquilibriumBranch
    cycles: CycleBranch | None
    hopf: SpecialPoint | None
    fold: CycleSpecialPoint | None
    hopf_guess: HopfGuess | None
    fold_guess: FoldGuess | None
    diagnostics: dict

    def summary(self) -> dict:
        """The numbers as a JSON-friendly dict (m/s and km/h)."""

        def num(x):
            return None if x is None or not np.isfinite(x) else float(x)

        return {
            "v_lin_m_s": num(self.v_lin), "v_lin_km_h": num(self.v_lin * 3.6),
            "v_nlin_m_s": num(self.v_nlin), "v_nlin_km_h": num(self.v_nlin * 3.6),
            "hopf_frequency_hz": num(self.hopf_frequency), "hopf_type": self.hopf_type,
            "lyapunov": num(self.lyapunov), "fold_amplitude": num(self.fold_amplitude),
            "fold_period_s": num(self.fold_period), "state": self.state,
            "diagnostics": self.diagnostics,
        }


def _state_index(model, state):
    names = getattr(model, "state_names", None)
    if state is None:
        if names:
            lateral = [i for i, s in enumerate(names) if s.startswith("y_")]
            return (lateral[0] if lateral else 0), names[lateral[0] if lateral else 0]
        return 0, "y[0]"
    if isinstance(state, str):
        if not names or state not in names:
            raise ValueError(f"unknown state {state!r}; the model's states are {names}")
        return names.index(state), state
    return int(state), (names[int(state)] if names else f"y[{int(state)}]")


def critical_speeds(
    model,
    *,
    v_range=(5.0, 150.0),
    cycles: bool = True,
    flow: Flow | None = None,
    state=None,
    amplitude: float | None = None,
    max_steps_equilibria: int = 200,
    max_steps_cycles: int = 150,
    progress: bool = False,
    lyapunov: bool = False,
) -> CriticalSpeeds:
    """Linear and nonlinear critical speed of a model on straight track, by continuation.

    The stationary solution is continued from `v_range[0]` up to `v_range[1]`; its first Hopf
    point is `v_lin`. With `cycles=True` the limit-cycle (hunting) branch is switched on at
    the Hopf point and followed through its folds; the lowest fold is `v_nlin`.

    **Arguments:**

    - `model`: a vehicle model (`rj.vehicles.load(...)`) or an `rj.Problem`.
    - `v_range`: `(v_lo, v_hi)` in m/s.
    - `cycles`: also compute the hunting branch and `v_nlin`.
    - `flow`: the `Flow` for shooting (default Tsit5, rtol 1e-10; pass an implicit one for
      stiff models).
    - `state`: the state (name or index) whose amplitude is reported (default: the first
      lateral displacement, `y_ws1`).
    - `amplitude`: amplitude of the first cycle off the Hopf point (see `continue_cycles`).
    - `max_steps_equilibria`, `max_steps_cycles`: step budgets.
    - `progress`: progress bars.
    - `lyapunov`: also compute the first Lyapunov coefficient (third derivatives of the
      model: minutes of compilation for tabulated contact or the coach, and not meaningful
      for creep laws with `|creepage|` terms). The Hopf type is read off the cycle branch
      either way.

    **Returns:** a `CriticalSpeeds`.
    """
    import time

    check_float64("critical_speeds")
    v_lo, v_hi = (float(v) for v in v_range)
    if not (v_lo < v_hi) or not np.all(np.isfinite([v_lo, v_hi])):
        raise ValueError(f"v_range must be (v_lo, v_hi) with v_lo < v_hi, got {v_range}")
    f, params, where = _unpack(model)
    i_state, state_name = _state_index(model, state)
    params = set_param(params, where, v_lo)
    span = v_hi - v_lo
    t0 = time.perf_counter()
    eq = continue_equilibria(f, model.y0(), params, where, p_span=(v_lo, v_hi),
                             ds=span / 100, ds_max=span / 10,
                             max_steps=max_steps_equilibria, progress=progress,
                             lyapunov=lyapunov)
    t_eq = time.perf_counter() - t0
    hopfs = sorted(eq.hopf_points(), key=lambda h: h.p)
    diagnostics = {
        "equilibria": {"points": int(eq.num_points), "steps": int(eq.num_steps),
                       "newton_iterations": int(np.sum(eq.newton_iterations)),
                       "result": str(eq.result), "wall_s": t_eq},
    }
    if not hopfs:
        diagnostics["note"] = "no Hopf point in v_range: the stationary solution is stable " \
                              "throughout or unstable from the start"
        return CriticalSpeeds(np.nan, np.nan, np.nan, "none", np.nan, np.nan, np.nan,
                              state_name, eq, None, None, None, None, None, diagnostics)
    h = hopfs[0]
    hopf_guess = HopfGuess.from_point(h, params)
    if not cycles:
        return CriticalSpeeds(h.p, np.nan, h.frequency, "unknown", h.lyapunov, np.nan, np.nan,
                              state_name, eq, None, h, None, hopf_guess, None, diagnostics)
    t0 = time.perf_counter()
    cb = continue_cycles(f, h, params, where, p_span=(v_lo, v_hi), flow=flow,
                         amplitude=amplitude, max_steps=max_steps_cycles, progress=progress)
    t_cyc = time.perf_counter() - t0
    diagnostics["cycles"] = {"points": int(cb.num_points), "steps": int(cb.num_steps),
                             "newton_iterations": int(np.sum(cb.newton_iterations)),
                             "result": str(cb.result), "wall_s": t_cyc,
                             "special_points": [(s.kind, s.p, s.converged)
                                                for s in cb.special_points]}
    p_cyc = np.asarray(cb.p)
    hopf_type = "subcritical" if p_cyc[min(2, len(p_cyc) - 1)] < h.p else "supercritical"
    folds = [s for s in cb.fold_points() if s.converged]
    fold = min(folds, key=lambda s: s.p) if folds else None
    fold_guess = None
    if fold is not None and fold.p < h.p:
        v_nlin = fold.p
        problem = CycleProblem(f, params, where, cb.section, cb.flow)
        amp = orbit_amplitude(cb.flow, f, jnp.asarray(fold.y0), jnp.asarray(fold.period),
                              problem.params_at(fold.p))
        fold_amp, fold_period = float(amp[i_state]), fold.period
        fold_guess = FoldGuess.from_point(fold, cb.section, cb.flow, params)
    elif hopf_type == "supercritical":
        v_nlin, fold_amp, fold_period = h.p, 0.0, 2 * np.pi / h.omega
    else:
        v_nlin, fold_amp, fold_period = np.nan, np.nan, np.nan
        diagnostics["note"] = "the unstable cycle branch left v_range without a fold"
    return CriticalSpeeds(h.p, v_nlin, h.frequency, hopf_type, h.lyapunov, fold_amp,
                          fold_period, state_name, eq, cb, h, fold, hopf_guess, fold_guess,
                          diagnostics)
