"""`find_cycle`: one periodic orbit by Newton on the shooting residual (from a guess or a run)."""

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array, Bool, Complex, Float, Params, Scalar, VectorField
from .._misc import as_param, check_finite_tree, check_float64
from .._results import RESULTS
from ..continuation._newton import newton
from ..stability._floquet import floquet_multipliers, is_stable
from ._flow import Flow
from ._section import Crossing, PoincareSection, crossing_toward
from ._shooting import monodromy_from_jacobian, orbit_amplitude, shooting_residual

# During Newton, T is kept in [T0 / 4, max_period_factor * T0].
_MIN_PERIOD_DIVISOR = 4.0


class Cycle(eqx.Module):
    """A periodic orbit found by `find_cycle`.

    **Fields:**

    - `y0`: the point where the orbit crosses the section, shape `(n,)`.
    - `period`: the period `T`.
    - `monodromy`: `M = d phi(T, y0) / d y0`, shape `(n, n)`, from the shooting Jacobian.
    - `multipliers`: Floquet multipliers (eigenvalues of `M`), complex, sorted by decreasing
        modulus; one of them is the trivial multiplier 1.
    - `stable`: `True` iff all nontrivial multipliers have modulus < 1.
    - `amplitude`: `max_t |y_i(t)|` over the orbit, shape `(n,)`.
    - `params`, `section`, `flow`, `vector_field`: what it was computed with (`vector_field`
        is None for a cycle read by `rj.io.load` without it).
    - `num_newton_steps`: Newton iterations used; `residual_norm`: final max-norm residual.
    - `result`: `RESULTS.successful`, or why Newton failed (`find_cycle(..., throw=False)`).
    """

    y0: Float[Array, " n"]
    period: Scalar
    monodromy: Float[Array, "n n"]
    multipliers: Complex[Array, " n"]
    stable: Bool[Array, ""]
    amplitude: Float[Array, " n"]
    params: Params
    section: PoincareSection
    flow: Flow
    vector_field: VectorField | None = eqx.field(static=True)  # None: loaded without it
    num_newton_steps: Array
    residual_norm: Scalar
    result: RESULTS = eqx.field(default_factory=lambda: RESULTS.successful)

    def orbit(self, num: int = 128, ts: Array | None = None) -> tuple[Array, Array]:
        """The orbit over one period: `(ts, ys)` with `ys[k] = y(ts[k])`, `ys[0] = y0`.

        **Arguments:**

        - `num`: number of equally spaced times in `[0, T]` (both ends included).
        - `ts`: explicit times in `[0, T]` instead (increasing).
        """
        if ts is None:
            ts = self.period * jnp.linspace(0.0, 1.0, num)
        sol = self.flow.trajectory(self.vector_field, self.y0, self.params, ts)
        Flow.check(sol, "Cycle.orbit")
        return sol.ts, sol.ys


_crossing_jit = eqx.filter_jit(crossing_toward)


def _crossing(flow, f, y0, params, section, sign, t_max, t_skip=0.0):
    # Arrays, never Python floats (which filter_jit would make static), so that one compiled
    # program serves every crossing search of find_cycle.
    return _crossing_jit(
        flow, f, y0, params, section, as_param(sign), as_param(t_max), as_param(t_skip)
    )


def _return_time(flow, f, s, params, section, t_max):
    """`first_return` as two calls of the one compiled crossing program."""
    half = _crossing(flow, f, s, params, section, -1.0, t_max)
    if not bool(half.found):
        return half
    full = _crossing(flow, f, half.y, params, section, 1.0, t_max - half.t)
    return Crossing(
        t=half.t + full.t, y=full.y, found=full.found, num_steps=half.num_steps + full.num_steps
    )


@eqx.filter_jit
def _shoot(flow, f, section, u0, params, rtol, atol, max_steps, t_lo, t_hi):
    # railjax's Newton (`continuation._newton`): each iteration integrates the state and its
    # `n + 1` tangents in one (vmapped) solve, and the Jacobian of the last iteration gives
    # the monodromy matrix for free. Clipping T keeps Newton off the trivial root T = 0
    # (phi(0, s) - s = 0 for every s), which an overshooting first step near a strongly
    # unstable cycle would otherwise find.
    inf = jnp.full(u0.shape[:1], jnp.inf, dtype=u0.dtype)
    sol = newton(lambda u: shooting_residual(flow, f, section, u, params), u0, rtol=rtol,
                 atol=atol, max_steps=max_steps, lower=(-inf).at[-1].set(t_lo),
                 upper=inf.at[-1].set(t_hi))
    # `f` and `jac` are the residual and Jacobian at the last linearisation point, one
    # Newton step before `sol.value`; the Cauchy test bounds that step by atol + rtol |u|.
    return sol.value, sol.converged, sol.num_steps, sol.f, sol.jac


@eqx.filter_jit
def _amplitude(flow, f, s, period, params, num):
    return orbit_amplitude(flow, f, s, period, params, num)


def find_cycle(
    f: VectorField,
    y0: Array,
    params: Params,
    *,
    section: PoincareSection | None = None,
    period_guess=None,
    flow: Flow | None = None,
    rtol: float = 1e-9,
    atol: float = 1e-9,
    max_steps: int = 30,
    transient=None,
    max_return_time=None,
    max_period_factor: float = 20.0,
    amplitude_points: int = 64,
    throw: bool = False,
) -> Cycle:
    """Find a periodic orbit of `f(t, y, params)` by Newton's method on the shooting residual.

    Solves `phi(T, s) - s = 0`, `s[index] = value` (Schupp's Poincare-map method, DLR, eqs.
    (3)-(4)) for the point `s` on `section` and the period `T`. The Newton Jacobian comes
    from `jax.jacfwd` through the ODE solve (exact sensitivities of the discrete flow, the
    variational equations (5), not finite differences), so convergence is quadratic; the
    iteration is railjax's one Newton (the PALC corrector's). The
    monodromy matrix and the Floquet multipliers are read off the Jacobian at the root.

    Two ways to start:

    - **From a guess** (`transient=None`): `y0` is projected onto the section and used as
        `s`; `period_guess` is `T` (if `None`, the first return time of the trajectory from
        the projected point). Works for unstable cycles too.
    - **From a simulation** (`transient=T_tr`): integrate from `y0` for `T_tr` so that
        transients die out, take the next crossing of the section as `s`, and the first return
        time from there as the period guess. This lands on attracting cycles only (Schupp's
        way of starting the stable branch).

    **Arguments:**

    - `f`: autonomous vector field `f(t, y, params)`.
    - `y0`: initial state (guess on the section, or start of the simulation), shape `(n,)`.
    - `params`: PyTree of float64 arrays passed to `f`.
    - `section`: the `PoincareSection`; default (`None`) `y[0] = 0` crossed upwards.
    - `period_guess`: initial guess for `T`.
    - `flow`: the `Flow` to integrate with (default `Flow()`: Kvaerno5, rtol 1e-8).
    - `rtol`, `atol`: Newton tolerances (on the step in `u` and on the residual). Keep them
        above the noise floor of the discrete flow: at `Flow(rtol=1e-8)` the residual of
        a non-stiff problem converges to ~1e-14, but an implicit solver on a stiff one
        stalls at ~5e-10 (adaptive step-sequence changes), hence the default 1e-9.
    - `max_steps`: Newton iterations allowed.
    - `transient`: integration time before looking for the section, or `None`.
    - `max_return_time`: give up looking for a crossing after this long (default:
        `10 * period_guess`, else `max(transient, 1000)`).
    - `max_period_factor`: Newton keeps `T` within `[T0 / 4, max_period_factor * T0]`
        (`T0` the period guess); raise if it ends on either bound.
    - `amplitude_points`: samples per period for `Cycle.amplitude`.
    - `throw`: raise `RuntimeError` when Newton failed (see below) instead of returning the
        last iterate as a `Cycle` whose `result` says why (and whose `amplitude` is NaN).

    **Returns:**

    A `Cycle`.

    **Raises:**

    - `ValueError`: bad input: `section.index` out of range, the trajectory never crosses
        the section, or Newton converged to an equilibrium (zero amplitude) instead of a cycle.
    - `RuntimeError`: the simulation from `y0` failed before Newton started; with
        `throw=True` also: an integration failed during Newton (`max_steps` of the `Flow`
        exceeded, blow-up), Newton did not converge, the period ran away (to a bound of
        `[T0 / 4, max_period_factor * T0]`), or the orbit crosses the section against its
        direction.

    !!! warning

        `find_cycle` checks its results on the host and so cannot itself be `jit`-ed or
        `vmap`-ed. For transformations, use `shooting_residual` or `CycleProblem` with
        `optx.root_find` directly.
    """
    check_float64("find_cycle")
    flow = Flow() if flow is None else flow
    section = PoincareSection() if section is None else section
    y0 = as_param(y0)
    if y0.ndim != 1:
        raise ValueError(f"find_cycle: `y0` must be a 1-d state, got shape {y0.shape}.")
    n = y0.shape[0]
    section.check_index(n)
    check_finite_tree(y0, "find_cycle: y0")
    check_finite_tree(params, "find_cycle: params")

    if max_return_time is None:
        if period_guess is not None:
            max_return_time = 10.0 * float(period_guess)
        elif transient is not None:
            max_return_time = max(float(transient), 1000.0)
        else:
            max_return_time = 1000.0
    t_max = as_param(max_return_time)
    where = (
        f"section y[{section.index}] = {float(section.value)} "
        f"(direction {section.direction:+d})"
    )

    if transient is not None:
        # The transient and the next crossing after it, in one solve.
        transient = as_param(transient)
        first = _crossing(flow, f, y0, params, section, 1.0, transient + t_max, transient)
        if not bool(first.found):
            y_end = first.y
            if not bool(jnp.all(jnp.isfinite(y_end))):
                raise RuntimeError(
                    f"find_cycle: the simulation from y0 failed (NaN) after "
                    f"{int(first.num_steps)} steps: the Flow's max_steps={flow.max_steps} was "
                    "exceeded or the solution blew up."
                )
            speed = float(jnp.max(jnp.abs(f(jnp.zeros(()), y_end, params))))
            if speed <= 1e-8 * (1.0 + float(jnp.max(jnp.abs(y_end)))):
                raise ValueError(
                    f"find_cycle: the simulation settled to an equilibrium (|f(y)| = "
                    f"{speed:.2e} at y = {y_end}); there is no attracting cycle from this "
                    "start. Start elsewhere, or from a guess of an unstable cycle."
                )
            raise ValueError(
                f"find_cycle: after the transient, the trajectory did not cross the {where} "
                f"within {max_return_time}. Choose a section that the orbit crosses (check "
                "`index`, `value` and `direction`), or a longer `max_return_time`."
            )
        s0 = section.project(first.y)
    else:
        s0 = section.project(y0)
    if period_guess is None:
        back = _return_time(flow, f, s0, params, section, t_max)
        if not bool(back.found):
            raise ValueError(
                f"find_cycle: the trajectory from the section point {s0} did not return to "
                f"the {where} within {max_return_time}: the section may not be crossed by the "
                "orbit, or it settles to an equilibrium. Give `period_guess`, or "
                "`transient=` to start from a simulation."
            )
        period_guess = back.t
    period_guess = as_param(period_guess)
    if not float(period_guess) > 0:
        raise ValueError(f"find_cycle: `period_guess` must be positive, got {float(period_guess)}.")

    u0 = jnp.concatenate([s0, period_guess[None]])
    t_lo = period_guess / _MIN_PERIOD_DIVISOR
    t_hi = period_guess * max_period_factor
    # Array tolerances are traced, so changing them does not recompile.
    u, converged, steps, residual, jac = _shoot(
        flow, f, section, u0, params, as_param(rtol), as_param(atol), max_steps, t_lo, t_hi
    )
    s, period = u[:-1], u[-1]
    speed = f(jnp.zeros((), dtype=s.dtype), s, params)
    result, message = _check(u, converged, residual, speed, section, float(period_guess),
                             max_period_factor, flow, rtol, atol)
    if throw and result != RESULTS.successful:
        raise RuntimeError(message)
    if result == RESULTS.successful:
        amplitude = _amplitude(flow, f, s, period, params, amplitude_points)
    else:
        amplitude = jnp.full_like(s, jnp.nan)

    monodromy = monodromy_from_jacobian(jac)
    multipliers = floquet_multipliers(monodromy)
    return Cycle(
        y0=s,
        period=period,
        monodromy=monodromy,
        multipliers=multipliers,
        stable=is_stable(multipliers),
        amplitude=amplitude,
        params=params,
        section=section,
        flow=flow,
        vector_field=f,
        num_newton_steps=steps,
        residual_norm=jnp.max(jnp.abs(residual)),
        result=result,
    )


def _check(u, converged, residual, speed, section, period_guess, max_period_factor, flow, rtol,
           atol):
    u = np.asarray(u)
    s, period = u[:-1], float(u[-1])
    res = float(np.max(np.abs(np.asarray(residual))))
    if not (np.all(np.isfinite(u)) and math.isfinite(res)):
        return RESULTS.integration_failed, (
            "find_cycle: the shooting integration failed (NaN): the Flow's "
            f"max_steps={flow.max_steps} was exceeded, or the solution blew up during Newton. "
            "Try a better guess, a larger `Flow(max_steps=...)`, or an implicit solver for stiff "
            "problems."
        )
    lo, hi = period_guess / _MIN_PERIOD_DIVISOR, max_period_factor * period_guess
    if not lo * (1 + 1e-12) < period < hi * (1 - 1e-12):
        return RESULTS.period_ran_away, (
            f"find_cycle: the period ran away (from the guess {period_guess:.6g} to "
            f"{period:.6g}); the cycle may be approaching a homoclinic orbit or an equilibrium, "
            "or the guess is too far off."
        )
    scale = 1.0 + float(np.max(np.abs(s)))
    speed = np.asarray(speed)
    speed_norm = float(np.max(np.abs(speed)))
    if speed_norm <= 1e-8 * scale:
        raise ValueError(
            f"find_cycle: Newton converged to an equilibrium (|f(s)| = {speed_norm:.2e} at "
            f"s = {s}), a cycle of zero amplitude. Start further from the equilibrium, e.g. "
            "from a simulation (`transient=`) or a larger-amplitude guess."
        )
    crossing_speed = float(speed[section.index]) * section.direction
    if crossing_speed <= 0:
        return RESULTS.wrong_direction, (
            f"find_cycle: Newton converged to a periodic orbit (period {period:.6g}) at "
            f"s = {s}, where it crosses the section against `direction={section.direction:+d}` "
            f"(dy[{section.index}]/dt = {float(speed[section.index]):.3g}). The "
            "guess is probably closer to another orbit; improve it or flip the direction."
        )
    if not bool(converged):
        return RESULTS.newton_failed, (
            f"find_cycle: Newton did not converge; final residual {res:.2e}, tolerance "
            f"atol={atol:g}, rtol={rtol:g}. Loosen them if they are below "
            "the integration tolerance, or improve the guess."
        )
    return RESULTS.successful, ""
