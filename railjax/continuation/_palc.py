"""Pseudo-arclength continuation (PALC): one predictor-corrector step as a pure function.

The state lives in `z = (u, p)`. A step predicts along the unit tangent `tau` and the
branch's curvature `kappa` (the change of the tangent over the last step, divided by its
length), `z_pred = z + ds tau + ds^2 kappa / 2`, and corrects on the hyperplane
`<tau, z - z_pred>_W = 0` with a Newton root find (Keller 1977; Seydel 2010, sec. 4.4). The
tangent at the new point solves the bordered system `[G_z; (W tau)^T] tau_new = [0; 1]`,
which keeps the orientation through folds. The inner product is weighted,
`<a, b>_W = a_u . b_u / u_scale^2 + a_p b_p / p_scale^2`, so that states in millimetres and
a speed in metres per second can share one arclength.

??? cite "References"

    ```bibtex
    @incollection{keller1977,
      author = {Keller, H. B.},
      title = {Numerical solution of bifurcation and nonlinear eigenvalue problems},
      booktitle = {Applications of Bifurcation Theory},
      publisher = {Academic Press}, year = {1977}, pages = {359--384}}
    @book{seydel2010,
      author = {Seydel, R.}, title = {Practical Bifurcation and Stability Analysis},
      publisher = {Springer}, edition = {3}, year = {2010}}
    ```
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from .._custom_types import Array, Bool, Float, Int, PyTree
from .._results import RESULTS
from ._newton import Chord, FullNewton, NewtonSolution, chord, newton, refreshing_chord
from ._problem import AbstractContinuationProblem
from ._stepsize import NewtonCountStepSize


class ContinuationState(eqx.Module):
    """Everything that evolves during a run: explicit state in, state out."""

    u: Float[Array, " m"]
    p: Float[Array, ""]
    tau: Float[Array, " m+1"]  # unit tangent in the weighted norm
    kappa: Float[Array, " m+1"]  # d tau / ds from the last accepted step (0: none yet)
    ds: Float[Array, ""]  # signed next step length
    jac: Float[Array, "m m+1"]  # [G_u | G_p] at (u, p)
    observed: PyTree
    tests: Float[Array, "2"]  # (tau_p, scaled det of the bordered Jacobian)
    num_newton: Int[Array, ""]  # Jacobian evaluations (Newton iterations) of the last step
    num_residual: Int[Array, ""]  # primal-only residual evaluations (chord iterations)
    num_coarse: Int[Array, ""]  # of those, on the problem's coarse level (`Chord.coarse`)
    accepted: Bool[Array, ""]  # did the last step add a point?
    num_fail: Int[Array, ""]  # consecutive failed corrections
    # dist / |ds| of the last step if it converged too far from its predictor (else 0)
    far_ratio: Float[Array, ""]
    num_steps: Int[Array, ""]  # attempted steps
    done: Bool[Array, ""]
    first: Bool[Array, ""]  # the start point is not corrected yet (see `PALC.start`)
    result: RESULTS


class PALC(eqx.Module):
    """Pseudo-arclength continuation with a Newton corrector.

    **Arguments:**

    - `corrector`: `optx.Newton(rtol, atol)`, whose tolerances set the corrector's Cauchy
      termination test (default `optx.Newton(rtol=1e-10, atol=1e-10)`). The iteration itself
      is railjax's `newton`, which evaluates the residual and its Jacobian in one forward
      pass and hands that Jacobian on to the tangent and the observables.
    - `jacobian_rule`: the corrector's Jacobian rule, `FullNewton()` (a fresh Jacobian in every
      iteration) or `Chord()` (the previous point's Jacobian, frozen, and one fresh one at
      the converged point; see `Chord`). Default `None`: the problem's own preference,
      `problem.corrector_jacobian()` where the problem defines it (`CycleProblem`: `Chord()`,
      a Jacobian being a monodromy), else `FullNewton()`.
    - `stepsize`: the step-length rule, e.g. `NewtonCountStepSize(ds=0.05, ds_max=0.5)`.
    - `max_newton`: corrector iterations allowed before a step counts as failed.
    - `u_scale`, `p_scale`: characteristic sizes of the state and of the parameter that define
      the weighted arclength (a step of `ds` moves about `ds * u_scale` in the state when the
      branch is vertical, `ds * p_scale` in the parameter when it is horizontal).
    - `max_correction`: a converged correction farther than `max_correction * |ds|` from the
      predictor is rejected as a jump to another branch, and the step is shrunk. If the
      next, shorter step lands as far in proportion (its distance over `|ds|` at most 1.5
      times the last one's), the fault is the tangent's, not a jump's: another branch
      lies at a finite distance, which a shorter step does not shrink. The tangent is
      then replaced by the chord from the point to that converged one (and the
      curvature dropped) for the next try. A tangent from a Jacobian of limited accuracy
      at a nearly singular point (coach-3d at 150.7 m/s, the corrector's coarse-grid
      Jacobian, bordered condition number 1e8) pointed 70 degrees off the branch; every
      shorter step converged 2.4 to 3.1 times its length away, down to the minimum step.
    - `start_tries`: how often a start correction that has not converged is continued from
      its last iterate (never from one that left `p_span` by more than its width).
    - `max_growth`: a corrector whose Newton step grows more than this factor from one
      iteration to the next has diverged: the step fails at once (and is shrunk) instead
      of spending its remaining iterations (`None`: no such test).
    - `curvature`: predict with the branch's curvature as well as its tangent (default
      `True`): `z + ds tau + ds^2 kappa / 2`, `kappa = (tau_k - tau_{k-1}) / ds_{k-1}` from
      the last accepted step, a second-order Taylor predictor at no cost (the tangents are
      there). Its error is `O(ds^3)` against the tangent predictor's `O(ds^2)`: fewer
      corrector iterations, and with the Newton-count step rule longer steps. The term is
      capped at `|ds| / 4` (weighted norm) and is zero on the first step, after a start
      from a given point and where the last tangent is not finite; `False` is the plain
      tangent predictor.
    - `stall_ratio`: a corrector that makes no progress has failed too: from its third
      iteration on, a Newton iteration in which neither the step nor the residual shrinks
      below `stall_ratio` times the previous one ends the step (`None`: no such test; see
      `newton`). For a shooting residual each further iteration is
      a monodromy. A start correction stopped by either test is not continued from its
      last iterate (`start_tries` applies to one that ran out of iterations while
      contracting).
    """

    corrector: optx.Newton = optx.Newton(rtol=1e-10, atol=1e-10)
    stepsize: NewtonCountStepSize = NewtonCountStepSize()
    max_newton: int = 12
    u_scale: float = 1.0
    p_scale: float = 1.0
    max_correction: float = 1.0
    start_tries: int = 4
    jacobian_rule: FullNewton | Chord | None = None
    max_growth: float | None = 10.0
    stall_ratio: float | None = 0.5
    curvature: bool = True

    def __check_init__(self):
        if self.u_scale <= 0 or self.p_scale <= 0:
            raise ValueError("u_scale and p_scale must be positive")
        if not isinstance(self.corrector, optx.Newton):
            raise ValueError(
                "PALC's corrector is Newton's method; pass optx.Newton(rtol=..., atol=...) "
                f"to set its tolerances, got {type(self.corrector).__name__}"
            )
        if self.max_newton < 1:
            raise ValueError("max_newton must be at least 1")
        if self.stall_ratio is not None and not self.stall_ratio > 0:
            raise ValueError(f"stall_ratio must be positive or None, got {self.stall_ratio}")
        rule = self.jacobian_rule
        if rule is not None and not isinstance(rule, (FullNewton, Chord)):
            raise ValueError("PALC's jacobian_rule must be FullNewton(), Chord(...) or None, "
                             f"got {type(rule).__name__}")

    def rule_for(self, problem: AbstractContinuationProblem) -> FullNewton | Chord:
        """The corrector's Jacobian rule on `problem` (see `jacobian_rule`)."""
        if self.jacobian_rule is not None:
            return self.jacobian_rule
        preferred = getattr(problem, "corrector_jacobian", None)
        return preferred() if callable(preferred) else FullNewton()

    def weights(self, m: int, dtype) -> Array:
        w_u = jnp.full((m,), 1.0 / self.u_scale**2, dtype=dtype)
        return jnp.concatenate([w_u, jnp.full((1,), 1.0 / self.p_scale**2, dtype=dtype)])

    # -- pieces -----------------------------------------------------------------------------

    def jacobian(self, problem: AbstractContinuationProblem, u, p):
        """`[G_u | G_p]` by forward-mode differentiation, `(m, m + 1)`."""
        m = u.shape[0]

        def g(z):
            return problem.residual(z[:m], z[m])

        return jax.jacfwd(g)(jnp.concatenate([u, p[None]]))

    def tangent(self, jac, tau_old, w):
        """Unit tangent from the bordered system, oriented along `tau_old`."""
        m = jac.shape[0]
        a = jnp.concatenate([jac, (w * tau_old)[None, :]], axis=0)
        rhs = jnp.zeros((m + 1,), jac.dtype).at[m].set(1.0)
        t = jnp.linalg.solve(a, rhs)
        return t / jnp.sqrt(jnp.sum(w * t * t))

    def _point(self, problem, u, p, jac, tau_old, w, ok=None, observed_old=None):
        # One factorisation gives the tangent and the bordered determinant: with
        # `A = [G_z; (W tau_old)^T]` and `t = A^{-1} e_m`, `[G_z; (W tau)^T]` is `A` plus
        # `e_m (W tau - W tau_old)^T`, so by the matrix determinant lemma its determinant is
        # `det(A) (1 + (W tau - W tau_old) . t) = det(A) |t|_W` (as `(W tau_old) . t = 1`
        # and `tau = t / |t|_W`). For a collocation problem the factorisation is most of
        # the point's cost.
        m = jac.shape[0]
        a = jnp.concatenate([jac, (w * tau_old)[None, :]], axis=0)
        lu, piv = jax.scipy.linalg.lu_factor(a)
        rhs = jnp.zeros((m + 1,), jac.dtype).at[m].set(1.0)
        t = jax.scipy.linalg.lu_solve((lu, piv), rhs)
        norm = jnp.sqrt(jnp.sum(w * t * t))
        tau = t / norm
        diag = jnp.diagonal(lu)
        swaps = jnp.sum(piv != jnp.arange(m + 1, dtype=piv.dtype))
        sign = jnp.prod(jnp.sign(diag)) * (1.0 - 2.0 * (swaps % 2))
        logabs = jnp.sum(jnp.log(jnp.abs(diag))) + jnp.log(norm)
        # Sign-preserving and scale-free: its sign flips at a simple branch point, not at a
        # regular fold.
        det = sign * jnp.exp(logabs / jac.shape[1])
        if ok is None:
            observed = problem.observe(u, p, jac[:, :-1])
        else:
            # Not for a failed step (a shooting problem's observables integrate an orbit).
            observed = jax.lax.cond(ok, lambda: problem.observe(u, p, jac[:, :-1]),
                                    lambda: observed_old)
        tests = jnp.stack([tau[-1], det])
        return tau, observed, tests

    # -- correctors -------------------------------------------------------------------------

    @staticmethod
    def _bordered(problem, z_pred, wtau):
        """The corrector's system `[G(z); <W tau, z - z_pred>]` and its value and Jacobian."""
        m = z_pred.shape[0] - 1

        def system(zz):
            arc = jnp.dot(wtau, zz - z_pred)
            return jnp.concatenate([problem.residual(zz[:m], zz[m]), arc[None]])

        def value_and_jac(zz, with_value=True):
            del with_value  # the value comes with the Jacobian (or is dropped by `newton`)
            g, jac_g = problem.residual_and_jacobian(zz[:m], zz[m])
            arc = jnp.dot(wtau, zz - z_pred)
            return (jnp.concatenate([g, arc[None]]),
                    jnp.concatenate([jac_g, wtau[None, :]], axis=0))

        return system, value_and_jac

    def _chord_kw(self, rule: Chord, w):
        return dict(rtol=self.corrector.rtol, atol=self.corrector.atol,
                    max_steps=rule.max_iterations, max_contraction=rule.max_contraction,
                    weights=w, broyden=rule.broyden)

    @staticmethod
    def _frozen(jac_prev, wtau, first):
        # The bordered Jacobian at the previous point, frozen for this step (the start has
        # none: the identity in its place, unused there).
        m = jac_prev.shape[0]
        a0 = jnp.concatenate([jac_prev, wtau[None, :]], axis=0)
        return jnp.where(first, jnp.eye(m + 1, dtype=a0.dtype), a0)

    def _one_level(self, problem, rule, z_pred, wtau, w, jac_prev, first):
        """Newton's method, or the chord and Newton's method from its result (`Chord`)."""
        m = z_pred.shape[0] - 1
        dtype = z_pred.dtype
        system, value_and_jac = self._bordered(problem, z_pred, wtau)
        n_refresh = jnp.zeros((), jnp.int32)
        if isinstance(rule, Chord):
            chord_kw = self._chord_kw(rule, w)
            lu0 = jax.scipy.linalg.lu_factor(self._frozen(jac_prev, wtau, first))
            ch = chord(system, z_pred, lu0, skip=first,
                       **chord_kw)
            z_start, n_residual = ch.value, ch.num_steps
            if rule.refresh:
                # A stalled chord restarts once from its last iterate with the Jacobian
                # there (one more Jacobian, evaluated only on this path).
                need = ~first & ~ch.converged
                eye = jnp.eye(m + 1, dtype=dtype)
                a1 = jax.lax.cond(need, lambda zz: value_and_jac(zz)[1], lambda zz: eye,
                                  z_start)
                a1 = jnp.where(jnp.all(jnp.isfinite(a1)), a1, eye)
                ch2 = chord(system, z_start, jax.scipy.linalg.lu_factor(a1), skip=~need,
                            **chord_kw)
                z_start = jnp.where(need, ch2.value, z_start)
                n_residual = n_residual + ch2.num_steps
                n_refresh = need.astype(jnp.int32)
            n_extra = self._chord_count(rule, ch.converged, ch.num_steps, first) + n_refresh
        else:
            z_start, n_residual, n_extra = z_pred, jnp.zeros((), jnp.int32), 0
        # Newton from the chord's result: one iteration (one Jacobian at the new point) when
        # a chord converged, the fallback when it stalled, the whole correction otherwise.
        sol = newton(system, z_start, rtol=self.corrector.rtol, atol=self.corrector.atol,
                     max_steps=self.max_newton, value_and_jac=lambda zz: value_and_jac(zz),
                     max_growth=self.max_growth, stall_ratio=self.stall_ratio)
        return sol.value, sol, n_residual, sol.num_steps, n_refresh, sol.num_steps + n_extra

    @staticmethod
    def _chord_count(rule: Chord, converged, k, first):
        # The step-length rule counts Newton iterations: a converged chord of k iterations
        # counts as ceil(k / 2) (its closing Newton iteration, which only evaluates the new
        # Jacobian, not at all), a fallback as the whole chord budget plus its Newton
        # iterations.
        n_extra = jnp.where(converged, (k + 1) // 2 - 1, (rule.max_iterations + 1) // 2)
        return jnp.where(first, 0, n_extra)

    def _two_level(self, problem, coarse, rule, z_pred, wtau, w, jac_prev, first):
        """The corrector of a problem with a coarse level (`Chord.coarse`).

        1. On the coarse residual, the chord from the predictor with the frozen Jacobian of
           the previous point (the coarse residual's exact derivative there), with a fresh
           Jacobian wherever it stalls (`refreshing_chord`: Newton's step with it, and the
           chord on from there; the coarse residual comes free with each Jacobian from the
           variational solve), and one more Jacobian at its result. The fallback of the
           one-level corrector, Newton's method, took three to four Jacobians where this
           takes two, and on the fine residual with these Jacobians it converges only
           linearly, at the rate of the grids' mismatch (up to ten Jacobians a step on
           coach-3d's flange orbits).
        2. The chord on the fine residual from the coarse solution with that last Jacobian
           (the coarse solution is off the fine one by the coarse grid's error, and that
           Jacobian is off the fine residual's derivative by the grids' mismatch only: one
           or two fine residuals); its result is the point. Where it stalls, the Jacobian
           of the fine residual itself (on its whole grid, `problem.coarse(whole=True)`)
           takes over: where that mismatch is large (coach-3d near a torus point at
           128.1 m/s) no step length made the chord converge.

        Both levels run in one loop over the level, so that the residual and the
        Jacobian are each compiled once.
        """
        whole = problem.coarse(whole=True)
        if (whole is None or jax.tree_util.tree_structure(whole)
                != jax.tree_util.tree_structure(coarse)):
            raise ValueError("problem.coarse(whole=True) must return a problem of the "
                             "structure of problem.coarse()")
        a0 = self._frozen(jac_prev, wtau, first)
        i32 = jnp.int32

        def level(k, carry):
            z, jac, have, ok, stopped, n_jac, n_res, counts = carry
            fine = k == 1
            # The leaves in which the two levels differ (the grids), chosen by the level.
            on = jax.tree_util.tree_map(
                lambda a, b: a if a is b else jnp.where(fine, b, a), coarse, whole)
            system, value_and_jac = self._bordered(on, z_pred, wtau)
            sol, n = refreshing_chord(
                system, value_and_jac, z, jac, have_jac0=have, rtol=self.corrector.rtol,
                atol=self.corrector.atol, max_steps=rule.max_iterations,
                max_jacobians=self.max_newton, max_contraction=rule.max_contraction,
                weights=w, broyden=rule.broyden, max_growth=self.max_growth,
                stall_ratio=self.stall_ratio, close=~fine, skip=fine & ~ok)
            counts = counts.at[k].set(n).at[k + 2].set(sol.num_steps)
            return (sol.value, sol.jac, jnp.asarray(True), sol.converged,
                    stopped | sol.stopped, n_jac + sol.num_steps, n_res + n, counts)

        init = (z_pred, a0, ~first, jnp.asarray(True), jnp.asarray(False),
                jnp.zeros((), i32), jnp.zeros((), i32), jnp.zeros((4,), i32))
        z_new, jac, _, ok, stopped, n_jac, n_res, counts = jax.lax.fori_loop(0, 2, level,
                                                                             init)
        n_coarse, jac_coarse = counts[0], counts[2]
        sol = NewtonSolution(value=z_new, f=jnp.zeros_like(z_new), jac=jac, num_steps=n_jac,
                             converged=ok, stopped=stopped)
        # The step-length rule: a chord of k coarse iterations closed by its one Jacobian
        # counts as ceil(k / 2), one that needed fresh Jacobians as a fallback (the chord
        # budget's half plus the Jacobians).
        n_adapt = jnp.where(jac_coarse <= 1, (n_coarse + 1) // 2,
                            (rule.max_iterations + 1) // 2 + jac_coarse)
        return z_new, sol, n_res, n_coarse, n_adapt, ok

    # -- protocol ---------------------------------------------------------------------------

    def start(self, problem: AbstractContinuationProblem, u0, p0, direction,
              tangent=None) -> ContinuationState:
        """The state before the first correction: no work, only shapes.

        The first call of `step` on it corrects `(u0, p0)` and computes the first tangent,
        so a run compiles one program (the step) rather than two. Without `tangent`, `u0` is
        corrected at fixed `p0` (the hyperplane `p = p0`) and `direction` (+1 or -1, an
        array) orients the first tangent towards increasing or decreasing `p`. With a
        `tangent` `t` (shape `(m + 1,)`, e.g. the amplitude direction at a Hopf point), the
        correction runs on the hyperplane through `(u0, p0)` orthogonal to `t`, so `p` is free
        to move, and the first tangent is oriented along `t`. A correction that has not
        converged after `max_newton` iterations is continued from its last iterate, up to
        `start_tries` times, before the run stops with `RESULTS.newton_failed`.
        """
        u0 = jnp.asarray(u0)
        dtype = u0.dtype
        m = u0.shape[0]
        p0 = jnp.asarray(p0, dtype=dtype)
        w = self.weights(m, dtype)
        if tangent is None:
            ref = jnp.zeros((m + 1,), dtype).at[m].set(jnp.asarray(direction, dtype) / w[m])
        else:
            ref = jnp.asarray(tangent, dtype)
        tau = ref / jnp.sqrt(jnp.sum(w * ref * ref))
        jac = jnp.zeros((m, m + 1), dtype)
        shapes = jax.eval_shape(problem.observe, u0, p0, jac[:, :-1])
        observed = jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), shapes)
        i32 = jnp.int32
        return ContinuationState(
            u=u0,
            p=p0,
            tau=tau,
            kappa=jnp.zeros((m + 1,), dtype),
            ds=jnp.zeros((), dtype),
            jac=jac,
            observed=observed,
            tests=jnp.zeros((2,), dtype),
            num_newton=jnp.zeros((), i32),
            num_residual=jnp.zeros((), i32),
            num_coarse=jnp.zeros((), i32),
            accepted=jnp.asarray(False),
            num_fail=jnp.zeros((), i32),
            far_ratio=jnp.zeros((), dtype),
            num_steps=jnp.zeros((), i32),
            done=jnp.asarray(False),
            first=jnp.asarray(True),
            result=RESULTS.successful,
        )

    def step(self, problem: AbstractContinuationProblem, state: ContinuationState,
             p_span: Array, max_steps: int) -> ContinuationState:
        """One predictor-corrector step; never raises. A failed correction halves `ds`.

        On a state from `start` (`state.first`), the step corrects the start point instead
        (`ds = 0`, the hyperplane through it orthogonal to `state.tau`) and counts no step.
        """
        m = state.u.shape[0]
        dtype = state.u.dtype
        first = state.first
        w = self.weights(m, dtype)
        z = jnp.concatenate([state.u, state.p[None]])
        z_pred = z + state.ds * state.tau
        if self.curvature:
            bend = 0.5 * state.ds**2 * state.kappa
            size = jnp.sqrt(jnp.sum(w * bend * bend))
            cap = 0.25 * jnp.abs(state.ds)
            bend = bend * jnp.minimum(1.0, cap / jnp.maximum(size, 1e-300))
            z_pred = z_pred + jnp.where(jnp.all(jnp.isfinite(bend)), bend, 0.0)
        wtau = w * state.tau
        # One problem for the whole step (a shooting problem's frozen step grid).
        problem = problem.freeze(z_pred[:m], z_pred[m], first)

        rule = self.rule_for(problem)
        coarse = problem.coarse() if isinstance(rule, Chord) and rule.coarse else None
        if coarse is not None:
            z_new, sol, n_residual, n_coarse, n_adapt, converged = self._two_level(
                problem, coarse, rule, z_pred, wtau, w, state.jac, first)
            n_iter, n_refresh = sol.num_steps, jnp.zeros((), jnp.int32)
        else:
            z_new, sol, n_residual, n_iter, n_refresh, n_adapt = self._one_level(
                problem, rule, z_pred, wtau, w, state.jac, first)
            n_coarse = jnp.zeros((), jnp.int32)
            converged = sol.converged
        # `[G_u | G_p]` from Newton's last linearisation, one converged step from `z_new`.
        jac = sol.jac[:m]
        finite_z = jnp.all(jnp.isfinite(z_new))
        dist = jnp.sqrt(jnp.sum(w * (z_new - z_pred) ** 2))
        near = dist <= self.max_correction * jnp.abs(state.ds) + 1e-12
        admissible = problem.admissible(z_new[:m], z_new[m], state.u, state.p)
        ok = converged & finite_z & (first | near) & (first | admissible)
        # Converged, admissible and too far: a jump, or a tangent off the branch (see
        # `max_correction`).
        far = converged & finite_z & ~first & ~near & admissible
        ratio = dist / jnp.where(state.ds == 0, 1.0, jnp.abs(state.ds))
        realign = far & (state.far_ratio > 0) & (ratio <= 1.5 * state.far_ratio)
        chord_dir = (z_new - z) * jnp.sign(state.ds)
        chord_dir = chord_dir / jnp.maximum(jnp.sqrt(jnp.sum(w * chord_dir**2)), 1e-300)
        u_new, p_new = z_new[:m], z_new[m]
        # Evaluate the new point's Jacobian, tangent and spectrum; discarded if not ok.
        u_eval = jnp.where(ok, u_new, state.u)
        p_eval = jnp.where(ok, p_new, state.p)
        tau, observed, tests = self._point(problem, u_eval, p_eval, jac, state.tau, w, ok,
                                           state.observed)
        ok = ok & jnp.all(jnp.isfinite(tau)) & jnp.all(jnp.isfinite(jac))

        def pick(new, old):
            return jax.tree_util.tree_map(lambda a, b: jnp.where(ok, a, b), new, old)

        num_fail = jnp.where(ok, 0, state.num_fail + 1).astype(jnp.int32)
        ds_first = jnp.where(ok, jnp.asarray(self.stepsize.ds, dtype), jnp.zeros((), dtype))
        ds_next = jnp.where(first, ds_first, self.stepsize.adapt(state.ds, ok, n_adapt))
        num_steps = jnp.where(first, state.num_steps, state.num_steps + 1).astype(jnp.int32)
        p_min, p_max = p_span[0], p_span[1]
        p_out = jnp.where(ok, p_new, state.p)
        too_small = (~ok) & (jnp.abs(ds_next) < self.stepsize.ds_min)
        # Stop on leaving the span (a start just outside it, e.g. a cycle predicted off a
        # Hopf point at the boundary, is allowed to walk in first).
        above = ok & (p_out > p_max) & (state.p <= p_max) & ~first
        below = ok & (p_out < p_min) & (state.p >= p_min) & ~first
        exhausted = num_steps >= max_steps
        # A start correction that has not converged goes on from its last iterate, unless
        # that iterate has left the span by more than its width (a diverged Newton).
        width = p_max - p_min
        wild = ~((p_new >= p_min - width) & (p_new <= p_max + width))
        start_failed = first & ~ok & ((num_fail >= self.start_tries) | wild | sol.stopped)
        result = RESULTS.where(
            above,
            RESULTS.reached_p_max,
            RESULTS.where(
                below,
                RESULTS.reached_p_min,
                RESULTS.where(
                    first,
                    RESULTS.where(start_failed, RESULTS.newton_failed, RESULTS.successful),
                    RESULTS.where(
                        too_small,
                        RESULTS.min_step_reached,
                        RESULTS.where(exhausted, RESULTS.max_steps_reached,
                                      RESULTS.successful),
                    ),
                ),
            ),
        )
        done = jnp.where(first, start_failed, above | below | too_small | exhausted)
        retry = first & ~ok & finite_z & ~wild
        u_keep = jnp.where(retry, u_new, state.u)
        p_keep = jnp.where(retry, p_new, state.p)
        # The curvature for the next predictor: the tangent's change over this step.
        kappa = jnp.where(first | (state.ds == 0), 0.0,
                          (tau - state.tau) / jnp.where(state.ds == 0, 1.0, state.ds))
        return ContinuationState(
            u=pick(u_new, u_keep),
            p=jnp.where(ok, p_new, p_keep),
            tau=jnp.where(realign, chord_dir, pick(tau, state.tau)),
            kappa=jnp.where(realign, 0.0, pick(kappa, state.kappa)),
            ds=ds_next,
            jac=pick(jac, state.jac),
            observed=pick(observed, state.observed),
            tests=pick(tests, state.tests),
            num_newton=jnp.where(first, state.num_newton + n_iter,
                                 n_iter + n_refresh).astype(jnp.int32),
            num_residual=jnp.asarray(n_residual, jnp.int32),
            num_coarse=jnp.asarray(n_coarse, jnp.int32),
            accepted=ok,
            num_fail=num_fail,
            far_ratio=jnp.where(far & ~realign, ratio, 0.0).astype(dtype),
            num_steps=num_steps,
            done=done,
            first=first & ~ok,
            result=result,
        )
