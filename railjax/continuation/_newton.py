"""Newton's method that keeps its Jacobian: one derivative pass per iteration, no extra solve.

Every iteration evaluates the residual and its dense Jacobian in one forward-mode pass
(`jax.jacfwd` with the value as `aux`). For a shooting residual that pass is one ODE solve
carrying `m` tangents, and it is the only solve in the compiled loop: the Jacobian that the
continuation step needs afterwards (tangent, Floquet multipliers, test functions) is the one
from the last iteration, and so is the residual used to report the precision.
`optimistix.Newton` linearises with `jax.linearize` instead, which for a `while_loop` (an ODE
solve) keeps a primal solve and a tangent solve, and the Jacobian at the solution costs a third
one; each is traced, lowered and compiled anew.

The termination test is optimistix's Cauchy test: stop when the Newton step `dz` taken from
`z_k` satisfies `max |dz / (atol + rtol |z_k - dz|)| < 1` and `max |F(z_k)| < atol`. The result
is `z_k - dz`; `f` and `jac` are `F` and `F'` at `z_k`, one converged step (at most
`atol + rtol |z|`) away.
"""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp

from .._custom_types import Array, Bool, Float, Int, Scalar


class NewtonSolution(eqx.Module):
    """`value`, `f` and `jac` (at the last linearisation point), `num_steps`, `converged`,
    `stopped` (ended early, not converged: a non-finite iterate, or the `max_growth` or
    `stall_ratio` test)."""

    value: Float[Array, " m"]
    f: Float[Array, " k"]
    jac: Float[Array, "k m"]
    num_steps: Int[Array, ""]
    converged: Bool[Array, ""]
    stopped: Bool[Array, ""]


def value_and_jacfwd(fn, z):
    """`(fn(z), jacfwd(fn)(z))` from one forward-mode pass."""

    def both(zz):
        y = fn(zz)
        return y, y

    jac, y = jax.jacfwd(both, has_aux=True)(z)
    return y, jac


def newton(fn, z0: Array, *, rtol: float | Scalar, atol: float | Scalar, max_steps: int,
           f_atol: float | Scalar | None = None, value_and_jac=None, lower=None,
           upper=None, max_growth: float | None = None,
           stall_ratio: float | None = None,
           accept_start: Bool[Array, ""] | None = None) -> NewtonSolution:
    """Solve `fn(z) = 0` from `z0`, `fn(z)` of the shape and dtype of `z`; never raises.

    This is railjax's one Newton iteration: the PALC corrector, the location of special
    points, the direct critical-speed solves (`rj.critical.implicit_root`) and `find_cycle`
    all call it. A singular Jacobian or a non-finite residual stops the iteration with
    `converged = False` and `value` at the last finite iterate. `f_atol` (default `atol`)
    is the bound on `max |F|` in the termination test. `value_and_jac(z) -> (F, F')` replaces
    the dense forward pass where the Jacobian has structure worth using. `lower`, `upper`
    (arrays like `z`, `+-inf` where free) clip every iterate, as optimistix's `Newton` does
    with its `lower`/`upper` options; the termination test then measures the step taken.
    `max_growth` stops a diverging iteration (`converged = False`, `value` at the iterate
    before): a Newton step more than `max_growth` times longer (2-norm) than the previous
    one; each further iteration of a diverging Newton is a wasted Jacobian, and for a
    shooting residual at absurd parameters a very long integration.
    `stall_ratio` stops an iteration that makes no progress (`converged = False`,
    `stopped = True`, `value` at the last iterate): from the third iteration on, one whose
    Newton step is longer than `stall_ratio` times the previous one *and* whose residual
    (max-norm) is larger than `stall_ratio` times the previous one. Newton's method
    contracts quadratically near a regular root; neither the step nor the residual halving
    after two iterations means a poor start, a root at a singular Jacobian or a residual
    whose noise is above the tolerance, and the remaining iterations would not converge
    either (at a rate of 0.5, ten more iterations gain three digits). Either alone is no
    such sign: far from the root the steps of a converging Newton may grow while the
    residual falls.
    `accept_start` (a traced flag) takes `z0` as converged (a chord's result that passed
    the same test): the iteration then evaluates the Jacobian at `z0` only and stops there
    (`value = z0`, `f` zero, one step). It needs `value_and_jac(z, with_value)`, which
    skips the residual when `with_value` is false; one call site in the loop serves both
    cases, so the Jacobian's program is compiled once.
    """
    f_atol = atol if f_atol is None else f_atol
    if value_and_jac is None:
        value_and_jac = functools.partial(value_and_jacfwd, fn)
    z0 = jnp.asarray(z0)
    m = z0.shape[0]
    f0 = jnp.zeros((m,), z0.dtype)  # square: `fn(z)` has the shape of `z`
    jac0 = jnp.zeros((m, m), z0.dtype)
    i32 = jnp.int32

    def cond(c):
        k, _, _, _, converged, failed, _, stalled = c
        return (k < max_steps) & ~converged & ~failed & ~stalled

    def body(c):
        k, z, f_prev, _, _, _, prev, _ = c
        if accept_start is None:
            f, jac = value_and_jac(z)
            dz = jnp.linalg.solve(jac, f)
        else:
            take = accept_start & (k == 0)
            f, jac = value_and_jac(z, ~take)
            f = jnp.where(take, 0.0, f)
            dz = jnp.where(take, 0.0, jnp.linalg.solve(jac, f))
        z_new = z - dz
        if lower is not None or upper is not None:
            z_new = jnp.clip(z_new, lower, upper)
            dz = z - z_new
        size = jnp.sqrt(jnp.sum(dz * dz))
        finite = jnp.all(jnp.isfinite(z_new))
        if max_growth is not None:
            finite = finite & ~(size > max_growth * prev)
        small = jnp.max(jnp.abs(dz) / (atol + rtol * jnp.abs(z_new))) < 1.0
        converged = finite & small & (jnp.max(jnp.abs(f)) < f_atol)
        if accept_start is not None:
            converged = converged | (accept_start & (k == 0))
        stalled = jnp.asarray(False)
        if stall_ratio is not None:
            f_max = jnp.max(jnp.abs(f))
            stalled = (finite & ~converged & (k >= 2) & (size > stall_ratio * prev)
                       & (f_max > stall_ratio * jnp.max(jnp.abs(f_prev))))
        return (k + 1, jnp.where(finite, z_new, z), f, jac, converged, ~finite, size, stalled)

    init = (jnp.zeros((), i32), z0, f0, jac0, jnp.asarray(False), jnp.asarray(False),
            jnp.full((), jnp.inf, z0.dtype), jnp.asarray(False))
    k, z, f, jac, converged, failed, _, stalled = jax.lax.while_loop(cond, body, init)
    return NewtonSolution(value=z, f=f, jac=jac, num_steps=k, converged=converged,
                          stopped=failed | stalled)


# -- the corrector's Jacobian: a fresh one per iteration, or a frozen one (chord) -----------


class FullNewton(eqx.Module):
    """The corrector's Jacobian is evaluated anew in every iteration (Newton's method).

    Each iteration is one `value_and_jacfwd` pass; quadratic convergence, so two or three
    iterations per continuation step. The right choice where a Jacobian costs little more
    than a residual (equilibria: one vector-field Jacobian).
    """


class Chord(eqx.Module):
    """The chord (frozen-Jacobian) corrector: one Jacobian per continuation point.

    On a step from an accepted point, the corrector iterates `z <- z - J0^{-1} F(z)` with
    `J0 = [G_z; (W tau)^T]` the bordered Jacobian at the previous point (which the step has
    anyway, from the tangent), factorised once per step: every iteration is one primal
    residual evaluation and one triangular solve. When the chord iteration passes the same
    Cauchy test as Newton's method, one Newton iteration from its result evaluates the
    Jacobian at the new point (the one that the tangent, the observables and the test
    functions need) and takes the step with it, so the point satisfies the corrector's
    tolerance with a Jacobian from at most one converged step away, as with `FullNewton`.
    A chord iteration that stalls (a contraction rate `|dz_k| / |dz_{k-1}| > max_contraction`
    in the weighted arclength norm, unless the residual fell tenfold in that iteration; a
    non-finite iterate; or `max_iterations` without convergence) falls back to Newton's
    method within the same step, from the chord's last iterate before the step that
    stalled it (or the one before, where that step raised the residual). A Broyden step
    that would stall the chord is first replaced by the frozen Jacobian's step from the
    same iterate (see `chord`): on the coach's branch one such spike in an otherwise
    contracting chord had sent a third of the steps to Newton's method (96 steps and 176
    Jacobians with the replacement, 118 and 239 without). With `refresh=True` it is first
    restarted once with a fresh Jacobian: the bordered Jacobian at that iterate, frozen for
    a second chord iteration of the same budget.
    Only if that one stalls too does the step fall back to Newton's method, from the second
    chord's last iterate. A refreshed step costs two Jacobians (the refresh and the closing
    one) where Newton's method from the stalled chord takes two to four; but the step
    program compiles a second monodromy (~25 s more on the 12-state bogie), and on a
    22-state exact problem the refreshed steps near its fold shrank to 0.004 and the fold
    was not reached in 30 steps (tests/test_fold_secant.py), hence not the default yet. The
    start correction (no previous Jacobian) is Newton's method.

    Worth it where a Jacobian costs many residuals: for a shooting residual a Jacobian is a
    monodromy (an ODE solve carrying `m` tangents), a residual one primal flow.

    For the step-length rule (`NewtonCountStepSize`, which counts Newton iterations) a
    converged chord of `k` iterations counts as `ceil(k / 2)` iterations (plus any Newton
    iterations beyond the closing one), a fallback as `ceil(max_iterations / 2)` plus its
    Newton iterations: at the same step length a chord takes about twice as many iterations
    as Newton's method, so with the default `target` of 5 a chord of 9-10 iterations keeps
    the step, a faster one grows it, and a fallback (at least 6) shrinks it. The count that
    `num_newton` reports is the Jacobian evaluations (1 per point without a fallback, 2
    after a refresh); `ContinuationState.num_residual` counts the primal residuals of the
    chord iterations. A refreshed step counts as a fallback plus its Newton iterations
    (the refresh included): it shrinks the step as a fallback does.

    By default the frozen matrix is improved by Broyden's rank-one secant updates after every
    iteration (`broyden=True`; still one primal residual per iteration, no derivative): the
    pure chord converges linearly, at a rate that grows with the step length, and on the
    subcritical Hopf normal form takes about twice the iterations of the Broyden variant,
    which keeps the step lengths of Newton's method. Broyden's first iterations may contract
    slowly, hence the lenient default `max_contraction`.

    **Arguments:**

    - `max_iterations`: chord iterations (primal residuals) before falling back to Newton.
    - `max_contraction`: the largest contraction rate of the step accepted; a slower chord
      iteration is abandoned (refreshed, or for Newton's method), as is one whose step
      grows, unless its residual fell tenfold.
    - `broyden`: update the frozen inverse by Broyden's rule ("good" Broyden, Sherman-Morrison
      form, `O(m^2)` per iteration); `False` is the plain chord iteration.
    - `refresh`: restart a stalled chord once with a fresh Jacobian before falling back to
      Newton's method (default `False`: fall back at once). Under `jax.vmap` (a batch of branches
      by `run_continuation_scan`) the refresh is a `lax.cond` on a batched flag, which
      evaluates that Jacobian in every step: pass `refresh=False` there.
    - `coarse`: where the problem has a coarse level (`problem.coarse()`: a shooting
      residual on the Jacobians' strided grid, `CycleProblem.jacobian_stride`), correct on
      it first and on the problem's own residual after (default `True`): on the coarse
      residual the chord from the frozen Jacobian (its exact derivative at the previous
      point), with a fresh Jacobian at the iterate wherever it stalls instead of the
      fallback to Newton's method (`refreshing_chord`; the coarse residual comes free with
      each Jacobian from the variational solve), and the new point's Jacobian at its
      result; then the chord on the fine residual from the coarse solution with that
      Jacobian, whose result is the point (the grids' difference: one or two fine
      residuals), with the fine residual's own Jacobian on its whole grid where that chord
      stalls (`problem.coarse(whole=True)`). The step-length rule counts the coarse
      iterations only (the coarse grid's error, which the fine ones correct, does not
      shrink with the step); a step that needed fresh Jacobians counts as a fallback.
      `refresh` does not apply to this path.
    """

    max_iterations: int = 10
    max_contraction: float = 0.9
    broyden: bool = True
    refresh: bool = False
    coarse: bool = True

    def __check_init__(self):
        if self.max_iterations < 1:
            raise ValueError("Chord needs max_iterations >= 1")
        if not (0 < self.max_contraction < 1):
            raise ValueError("Chord needs 0 < max_contraction < 1")


class ChordSolution(eqx.Module):
    """`value` (the last iterate, or the start if the iteration diverged), `num_steps`
    (residual evaluations), `rate` (the largest contraction rate `|dz_k|_W / |dz_{k-1}|_W`
    of its iterations, 0 after one), `converged`, `diverged`."""

    value: Float[Array, " m"]
    num_steps: Int[Array, ""]
    rate: Float[Array, ""]
    converged: Bool[Array, ""]
    diverged: Bool[Array, ""]


# A chord iteration whose residual falls by this factor is not stopped for its step's rate.
_RESIDUAL_DROP = 0.1


def chord(fn, z0: Array, lu, *, rtol: float | Scalar, atol: float | Scalar, max_steps: int,
          max_contraction: float, weights: Array, f_atol: float | Scalar | None = None,
          skip: Bool[Array, ""] | bool = False, broyden: bool = False) -> ChordSolution:
    """The chord iteration `z <- z - J0^{-1} fn(z)` from `z0`; never raises.

    **Arguments:**

    - `fn`: the residual, `fn(z)` of the shape of `z`; evaluated once per iteration, primal
      only.
    - `z0`: the start.
    - `lu`: `jax.scipy.linalg.lu_factor(J0)` of the frozen Jacobian.
    - `rtol`, `atol`, `f_atol`: the Cauchy termination test of `newton`.
    - `max_steps`: iterations allowed.
    - `max_contraction`: stop (not converged) when the step's rate `|dz_k|_W / |dz_{k-1}|_W`
      exceeds it, unless the residual fell tenfold (`max |F_k| < 0.1 max |F_{k-1}|`).
    - `weights`: the weights `W` of the norm `|dz|_W = sqrt(sum(W dz^2))` of that rate.
    - `skip`: no iteration at all (a traced flag: the result is `z0`, not converged).
    - `broyden`: update the inverse of `J0` by Broyden's rank-one secant rule after every
      iteration ("good" Broyden, Sherman-Morrison form, `O(m^2)` an iteration): still one
      primal residual an iteration, but superlinear instead of linear convergence.

    **Returns:** a `ChordSolution`. A step that would stall the iteration (its rate above
    `max_contraction` without a tenfold fall of the residual, or a non-finite iterate) is
    not taken: `value` is the last iterate, or the one before it if the last step raised
    the residual. `diverged`: that step's rate was at least 1, or it was not finite.
    With `broyden`, a step of the updated inverse that would stall is first replaced by
    the frozen Jacobian's step from the same iterate (and the updates restart from it):
    Broyden's updates now and then produce one step far too long in the middle of a
    contracting iteration.
    """
    f_atol = atol if f_atol is None else f_atol
    z0 = jnp.asarray(z0)
    skip = jnp.asarray(skip, dtype=bool)
    dtype = z0.dtype
    m = z0.shape[0]
    if broyden:
        h0 = jax.scipy.linalg.lu_solve(lu, jnp.eye(m, dtype=dtype))
    else:
        h0 = jnp.zeros((0, 0), dtype)

    def cond(c):
        k, _, _, _, converged, stalled, _, _, _, _ = c
        return (k < max_steps) & ~converged & ~stalled & ~skip

    def body(c):
        k, z, prev, rate, _, _, _, h, f_old, s_old = c
        f = fn(z)
        f_max = jnp.max(jnp.abs(f))
        # The residual's rate (0 at the first iteration, where f_old is a placeholder).
        rho = jnp.where(k > 0, f_max / jnp.max(jnp.abs(f_old)), 0.0)
        # A step that grows while the residual falls tenfold is no sign of divergence
        # (Broyden's update mending a poor frozen Jacobian): the iteration stalls on the
        # step's rate only where the residual did not fall that much.
        fell = rho < _RESIDUAL_DROP

        def measure(dz):
            size = jnp.sqrt(jnp.sum(weights * dz * dz))
            theta = size / prev  # prev = inf at the first iteration
            z_new = z - dz
            finite = jnp.all(jnp.isfinite(z_new)) & jnp.all(jnp.isfinite(f))
            small = jnp.max(jnp.abs(dz) / (atol + rtol * jnp.abs(z_new))) < 1.0
            passed = finite & small & (f_max < f_atol)
            bad = ~finite | (~passed & (theta > max_contraction) & ~fell)
            return z_new, size, theta, finite, passed, bad

        if broyden:
            # Secant condition h y = s for the last step s = z_k - z_{k-1}, y = f_k - f_{k-1}.
            y = f - f_old
            hy = h @ y
            den = jnp.dot(s_old, hy)
            use = (k > 0) & jnp.isfinite(den) & (jnp.abs(den) > 1e-300)
            upd = jnp.outer(s_old - hy, s_old @ h) / jnp.where(use, den, 1.0)
            h = jnp.where(use & jnp.all(jnp.isfinite(upd)), h + upd, h)
            z_new, size, theta, finite, passed, bad = measure(h @ f)
            # Broyden's updates now and then make one step far too long (a rate of 2-15
            # in the middle of a contracting iteration, on the coach's branch): that step
            # is replaced by the frozen Jacobian's, and the updates start again from it.
            spike = bad
            plain = measure(h0 @ f)
            h = jnp.where(spike, h0, h)
            z_new, size, theta, finite, passed, bad = jax.tree_util.tree_map(
                lambda a, b: jnp.where(spike, a, b), plain,
                (z_new, size, theta, finite, passed, bad))
        else:
            z_new, size, theta, finite, passed, bad = measure(
                jax.scipy.linalg.lu_solve(lu, f))
        # A bad step is not taken: the result is the last iterate, or the one before it
        # where the last step raised the residual.
        diverged = bad & (~finite | ~(theta < 1.0))
        rate = jnp.where(bad, rate, jnp.maximum(rate, theta))
        keep = jnp.where(rho > 1.0, z - s_old, z)
        return (k + 1, jnp.where(bad, keep, z_new), size, rate, passed, bad, diverged, h, f,
                z_new - z)

    zero = jnp.zeros((), jnp.int32)
    init = (zero, z0, jnp.full((), jnp.inf, dtype), jnp.zeros((), dtype),
            jnp.asarray(False), jnp.asarray(False), jnp.asarray(False), h0,
            jnp.zeros_like(z0), jnp.zeros_like(z0))
    k, z, _, rate, converged, _, diverged, _, _, _ = jax.lax.while_loop(cond, body, init)
    return ChordSolution(value=z, num_steps=k, rate=rate,
                         converged=converged, diverged=diverged)


def refreshing_chord(fn, value_and_jac, z0: Array, jac0: Array, *, have_jac0,
                     rtol: float | Scalar, atol: float | Scalar, max_steps: int,
                     max_jacobians: int, max_contraction: float, weights: Array,
                     broyden: bool = True, max_growth: float | None = None,
                     stall_ratio: float | None = None, close=True, skip=False
                     ) -> tuple[NewtonSolution, Int[Array, ""]]:
    """The chord iteration with a fresh Jacobian wherever it stalls; never raises.

    From `z0`, the chord iteration of `chord` (Broyden's updates, the frozen step in place
    of a stalling Broyden step) on the Jacobian `jac0` (square; used where `have_jac0`, a
    traced flag, else the first iteration evaluates one at `z0`). Where the chord would
    stall (the step's rate above `max_contraction` without a tenfold fall of the residual,
    a non-finite step, or `max_steps` chord iterations on one Jacobian), the iterate is
    kept and the next iteration evaluates the Jacobian there (`value_and_jac(z) -> (fn(z),
    fn'(z))`) and takes Newton's step with it, the chord going on from there: a
    Shamanskii-type iteration. A Newton step that passes `newton`'s Cauchy test ends it
    (`value` that step's result, `jac` the Jacobian it was taken with, one converged step
    away, as in `newton`); a chord step that passes it is followed by one more Jacobian,
    at its result (`value`), which is the solution's `jac`, where `close` (a traced flag;
    otherwise `jac` is the one the chord iterated with, `jac0` if no fresh one was needed).
    `skip` (traced): no iteration (`value = z0`, `jac = jac0`, not converged).

    It fails (`converged = False`, `stopped = True`) at a non-finite residual, where a
    further Jacobian would exceed `max_jacobians`, where a Newton step is more than
    `max_growth` times longer than the previous Newton step (2-norm: a diverging
    iteration), or where from the third Jacobian on neither the Newton step nor the
    residual fell below `stall_ratio` times the previous Newton step's (no progress; as
    `newton`'s test, which this iteration reduces to where every chord step stalls).

    **Returns:** `(NewtonSolution, num_residuals)`: `num_steps` counts the Jacobians (the
    closing one included), `num_residuals` the residual-only evaluations.
    """
    z0 = jnp.asarray(z0)
    dtype = z0.dtype
    m = z0.shape[0]
    i32 = jnp.int32
    eye = jnp.eye(m, dtype=dtype)
    have_jac0 = jnp.asarray(have_jac0, dtype=bool)
    close = jnp.asarray(close, dtype=bool)
    skip = jnp.asarray(skip, dtype=bool)
    inf = jnp.full((), jnp.inf, dtype)

    def inverse(a):
        h = jax.scipy.linalg.lu_solve(jax.scipy.linalg.lu_factor(a), eye)
        return jnp.where(jnp.all(jnp.isfinite(h)), h, jnp.full_like(h, jnp.nan))

    h_init = jax.lax.cond(have_jac0, inverse, jnp.zeros_like, jac0)

    def cond(c):
        return ~c["converged"] & ~c["failed"] & ~skip

    def body(c):
        z, need = c["z"], c["need"]

        def fresh(zz):
            f, jac = value_and_jac(zz)
            h = inverse(jac)
            return f, jac, h, h

        def stale(zz):
            return fn(zz), c["jac"], c["h"], c["h_ref"]

        f, jac, h, h_ref = jax.lax.cond(need, fresh, stale, z)
        n_jac = c["n_jac"] + need.astype(i32)
        n_res = c["n_res"] + (~need).astype(i32)
        f_ok = jnp.all(jnp.isfinite(f))
        f_max = jnp.max(jnp.abs(f))
        fell = f_max < _RESIDUAL_DROP * jnp.max(jnp.abs(c["f_old"]))
        prev = jnp.where(need, inf, c["prev"])  # the rate test restarts at a Jacobian

        def measure(dz):
            size = jnp.sqrt(jnp.sum(weights * dz * dz))
            z_new = z - dz
            finite = jnp.all(jnp.isfinite(z_new))
            small = jnp.max(jnp.abs(dz) / (atol + rtol * jnp.abs(z_new))) < 1.0
            passed = finite & f_ok & small & (f_max < atol)
            bad = ~finite | (~passed & (size / prev > max_contraction) & ~fell)
            return z_new, size, passed, bad

        if broyden:
            # Secant condition h y = s for the last step taken (none: s = 0, no update).
            y = f - c["f_old"]
            s_old = c["s_old"]
            hy = h @ y
            den = jnp.dot(s_old, hy)
            use = ~need & jnp.isfinite(den) & (jnp.abs(den) > 1e-300)
            upd = jnp.outer(s_old - hy, s_old @ h) / jnp.where(use, den, 1.0)
            h = jnp.where(use & jnp.all(jnp.isfinite(upd)), h + upd, h)
            z_new, size, passed, bad = measure(h @ f)
            spike = bad
            plain = measure(h_ref @ f)
            h = jnp.where(spike, h_ref, h)
            z_new, size, passed, bad = jax.tree_util.tree_map(
                lambda a, b: jnp.where(spike, a, b), plain, (z_new, size, passed, bad))
        else:
            z_new, size, passed, bad = measure(h_ref @ f)
        step = jnp.sqrt(jnp.sum((z_new - z) ** 2))
        closing = need & c["closing"]  # the Jacobian at a converged chord's result
        newton_done = need & ~c["closing"] & passed
        open_done = ~need & passed & ~close  # a converged chord without the closing one
        converged = closing | newton_done | open_done
        grew = jnp.asarray(False)
        if max_growth is not None:
            grew = need & ~closing & (step > max_growth * c["newton_step"])
        stuck = jnp.asarray(False)
        if stall_ratio is not None:
            # As `newton`'s `stall_ratio` test, over the Jacobians: from the third on,
            # neither the Newton step nor the residual below `stall_ratio` times the last.
            stuck = (need & ~closing & (n_jac >= 3) & (step > stall_ratio * c["newton_step"])
                     & (f_max > stall_ratio * c["f_at_jac"]))
        j = jnp.where(need, 0, c["j"] + 1)
        refresh = ~converged & (bad | (~passed & (j >= max_steps)))
        failed = ~converged & (~f_ok | grew | stuck | (refresh & (n_jac >= max_jacobians)))
        take = ~closing & ~bad & ~grew & f_ok
        return dict(
            z=jnp.where(take, z_new, z), jac=jac, h=h, h_ref=h_ref,
            prev=jnp.where(take, size, prev), f_old=f,
            s_old=jnp.where(take, z_new - z, 0.0), j=j,
            newton_step=jnp.where(need & take, step, c["newton_step"]),
            f_at_jac=jnp.where(need, f_max, c["f_at_jac"]),
            need=(passed & ~converged) | refresh, closing=passed & ~converged,
            converged=converged, failed=failed, n_jac=n_jac, n_res=n_res,
        )

    init = dict(
        z=z0, jac=jac0, h=h_init, h_ref=h_init, prev=inf, f_old=jnp.zeros_like(z0),
        s_old=jnp.zeros_like(z0), j=jnp.zeros((), i32), newton_step=inf, f_at_jac=inf,
        need=~have_jac0, closing=jnp.asarray(False), converged=jnp.asarray(False),
        failed=jnp.asarray(False), n_jac=jnp.zeros((), i32), n_res=jnp.zeros((), i32),
    )
    c = jax.lax.while_loop(cond, body, init)
    sol = NewtonSolution(value=c["z"], f=c["f_old"], jac=c["jac"], num_steps=c["n_jac"],
                         converged=c["converged"], stopped=c["failed"])
    return sol, c["n_res"]
