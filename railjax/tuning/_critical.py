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


@eqx.filter_jit
def _v_lin(system, params, guess, homotopy_steps):
    q = guess.q / jnp.linalg.norm(guess.q)
    q = q * jnp.exp(-1j * jnp.angle(q[system.k]))
    n = guess.u.shape[0]
    z0 = jnp.concatenate([guess.u, guess.p[None], jnp.abs(guess.omega)[None], q.real, q.imag])
    z, ok = implicit_root(system, z0, params, params0=guess.params,
                          homotopy_steps=homotopy_steps)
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


@eqx.filter_jit
def _v_nlin(system, params, guess, homotopy_steps):
    f, where = system.f, system.where
    u0 = jnp.concatenate([guess.s, guess.period[None]])
    v0 = guess.v / jnp.linalg.norm(guess.v[:-1])
    m = u0.shape[0]
    z0 = jax.lax.stop_gradient(jnp.concatenate([u0, guess.p[None], v0]))
    # The shooting residual is only as exact as the integration (rtol ~1e-10 on states of
    # order one), so the Newton tolerance sits above that noise floor.
    z, ok = implicit_root(system, z0, (params, guess.section, guess.flow),
                          newton=optx.Newton(rtol=1e-9, atol=1e-9),
                          params0=(guess.params, guess.section, guess.flow),
                          homotopy_steps=homotopy_steps)
    # A genuine cycle is not a rest point: the vector field does not vanish on it.
    speed = jnp.max(jnp.abs(f(jnp.zeros(()), z[:m - 1], set_param(params, where, z[m]))))
    ok = ok & (speed > 1e-8 * (1.0 + jnp.max(jnp.abs(z[:m - 1]))))
    z = jnp.where(ok, z, jnp.nan)
    return z[m], z[m - 1], ok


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
