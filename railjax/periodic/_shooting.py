"""Single shooting on a Poincare section: the residual map of Schupp (DLR), eqs. (3)-(4)."""

import dataclasses

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp

from .._custom_types import Array, Float, Lens, Params, VectorField
from ..continuation._newton import Chord
from ..continuation._problem import AbstractContinuationProblem, set_param
from ..stability._floquet import floquet_multipliers
from ._flow import Flow
from ._section import PoincareSection
from ._sensitivity import VARIATIONAL_SCHEMES, JacobianSparsity, variational_flow


def shooting_residual(
    flow: Flow, f: VectorField, section: PoincareSection, u: Array, params: Params,
    grid: Array | None = None,
) -> Array:
    """`R(u) = concat(phi(T, s) - s, [s[index] - value])` for `u = concat(s, [T])`.

    The first `n` equations are the residual map `Q(s) = phi(T, s) - s` of Schupp (DLR), eq. (3),
    with the return time `T` an unknown; the last is the phase condition that keeps `s` on the
    section. A zero is a periodic orbit of period `T` through `s` (eq. (4)).

    `d R / d u` is `[[M - I, f(phi(T, s))], [e_index^T, 0]]` with `M` the monodromy matrix; it
    is nonsingular at a cycle whose trivial multiplier is simple and which crosses the
    section transversally.
    """
    s, period = u[:-1], u[-1]
    if grid is None:
        y_t = flow.flow(f, s, params, period)
    else:
        y_t = flow.flow_on_grid(f, s, params, period, grid)
    return jnp.concatenate([y_t - s, section(s)[None]])


def monodromy_from_jacobian(jac_u: Float[Array, "m m"]) -> Float[Array, "n n"]:
    """`M = jac_u[:n, :n] + I`: the monodromy from the shooting Jacobian (`m = n + 1`)."""
    n = jac_u.shape[0] - 1
    return jac_u[:n, :n] + jnp.eye(n, dtype=jac_u.dtype)


# Step budget of the branch points' amplitude integrations (`CycleProblem.observe`).
# diffrax sizes (and fills) the dense-output buffers by `max_steps`: with the default budget
# of 100 000 steps that is 0.19 s of the coach's 0.25 s amplitude integration (742 steps;
# about 0.5 GB of buffers), paid at every branch point. An orbit that needs more steps gets
# NaN there, and `continue_cycles` integrates it again with a larger budget after the run.
# 8192 covers coach-3d's flange-contact orbits (about 6500 steps with the rejected ones):
# with 4096 about 50 of its points were integrated again, ~50 s after its run.
AMPLITUDE_MAX_STEPS = 8192


def orbit_amplitude(
    flow: Flow, f: VectorField, s: Array, period, params: Params, num: int = 64,
    max_steps: int | None = None, grid: Float[Array, " L"] | None = None,
) -> Float[Array, " n"]:
    """`max_t |y_i(t)|` over one period of the orbit through `s`, for every component `i`.

    One integration over `[0, T]` with dense output, sampled at `num + 1` points; around
    each component's largest sample the extremum is refined by Newton's method on
    `dy_i/dt = f_i(y(t)) = 0` along the dense interpolant (`d/dt f_i = grad f_i . f`).
    `max_steps` (default: the flow's) is the step budget of that integration; its output
    buffers are sized by it. With `grid` (fractions of the period, `Flow.step_grid`) the
    integration takes those steps instead of its own adaptive ones: no rejected steps and
    no error control.

    **Returns:**

    An array of shape `(n,)`; NaN if the integration failed (or ran out of steps).
    """
    if max_steps is not None:
        flow = dataclasses.replace(flow, max_steps=int(max_steps))
    ts = period * jnp.linspace(0.0, 1.0, num + 1)
    # Samples from the dense interpolant (which is what `SaveAt(ts=...)` would store too):
    # `SaveAt(ts=...)` adds diffrax's runtime checks on `ts`, host callbacks that keep the
    # program out of JAX's persistent cache and out of `jax.export`.
    if grid is None:
        sol = flow.solve(f, s, params, 0.0, period, saveat=dfx.SaveAt(dense=True))
        ok = sol.result == dfx.RESULTS.successful
    else:
        sol, ok = flow.solve_on_grid(f, s, params, period, grid, saveat=dfx.SaveAt(dense=True))
    ys = jax.vmap(sol.evaluate)(ts)

    def refine(i):
        k = jnp.argmax(jnp.abs(ys[:, i]))
        lo = ts[jnp.maximum(k - 1, 0)]
        hi = ts[jnp.minimum(k + 1, num)]

        def rate(t):
            return f(t, sol.evaluate(t), params)[i]

        def newton(_, t):
            g, dg = jax.jvp(rate, (t,), (jnp.ones_like(t),))
            step = jnp.where(jnp.abs(dg) > 0, g / jnp.where(dg == 0, 1.0, dg), 0.0)
            return jnp.clip(t - step, lo, hi)

        t_star = jax.lax.fori_loop(0, 4, newton, ts[k])
        refined = jnp.abs(sol.evaluate(t_star)[i])
        # The refined value may only raise the sampled maximum (a failed Newton step is
        # clipped into the bracket and cannot lower it).
        return jnp.maximum(jnp.abs(ys[k, i]), refined)

    amp = jax.vmap(refine)(jnp.arange(s.shape[0]))
    return jnp.where(ok, amp, jnp.nan)


def coarser_grid(grid: Float[Array, " L"], stride: float) -> Float[Array, " L"]:
    """The step grid `grid` (as `Flow.step_grid` returns it: 0, the step ends, then 1
    repeated) with only the step ends at `round(k * stride)`, `k = 0, 1, ...`, and the
    end point kept; the same length, padded with 1. NaN stays NaN."""
    last = jnp.sum(grid < 1.0)  # the index of the first 1 (the end point)
    idx = jnp.round(jnp.arange(grid.shape[0]) * stride).astype(jnp.int32)
    return grid[jnp.minimum(idx, last)]


class CycleProblem(AbstractContinuationProblem):
    """Periodic orbits of `f(t, y, params)` by single shooting, in the parameter `where(params)`.

    The unknowns are `u = concat(s, [T])`: the state `s` on the Poincare section and the
    return time `T`; `residual(u, p)` is `shooting_residual` at `params_at(p)` (size `n + 1`).

    **Arguments:**

    - `vector_field`: `f(t, y, params) -> dy/dt` (autonomous; `t` is passed through).
    - `params`: any PyTree of float64 arrays.
    - `where`: a lens selecting the scalar continuation parameter, as in `eqx.tree_at`.
    - `section`: the `PoincareSection` (phase condition).
    - `flow`: the `Flow` that integrates; its adjoint must allow forward mode.
    - `amplitude_points`: samples per period for the `"amplitude"` observable.
    - `observe_amplitude`: integrate the amplitude in `observe` (default `True`); `False`
      leaves it NaN there, for a caller that integrates the branch's orbits itself
      (`continue_cycles` does, beside the run, on a machine with a second CPU).
    - `jacobian_flow`: the `Flow` for the corrector's Jacobians (the monodromy matrices),
      default `None`: `flow`. A looser one (say `rtol` 100x `flow`'s) makes every Jacobian
      cheaper while the residual, and so every point of the branch, keeps `flow`'s
      accuracy: the corrector then converges to the same points, the folds (extrema of `p`
      along the branch) move by the square of the tangent's error only, and the Floquet
      multipliers carry the looser flow's error (about its `rtol` relative).
    - `jacobian_sparsity`: `None` (default: the Jacobians by `jax.jacfwd` through the
      solve, `n + 2` tangents) or a `JacobianSparsity` of `df/dy`: the Jacobians then come
      from the variational equations with the field's Jacobian from its coloured
      linearisations (`variational_flow`; `num_colors + 1` of them per stage instead of
      `n + 2`). Needs an explicit Runge-Kutta solver in the Jacobians' flow. Both give
      the derivative of the discrete flow map to O(TOL); they differ by the step sizes'
      sensitivity, which `jacfwd` includes and the variational equations freeze.

    - `frozen_grid`: integrate every residual of a corrector solve on one step sequence,
      the adaptive steps at the predicted point (`freeze`); see `continue_cycles`.
    - `variational_scheme`: how the variational Jacobians integrate the sensitivity on a
      step grid (a frozen one, or its strided Jacobian grid): "stages" (default: the
      Jacobian flow's method at every stage, the exact derivative of the discrete flow
      map), "rk4" (the classical RK4 with the field's Jacobian at the step ends and
      midpoints: a third of the linearisations, `O(h^4)`) or "rk4x2" (two RK4 steps in
      each: two thirds of the linearisations, 16x less truncation error); see
      `variational_flow`.
      Without a grid (an adaptive Jacobian flow) the Jacobians take "stages".
    - `jacobian_stride`: with a frozen grid and the variational Jacobians, integrate the
      Jacobians on that grid with every `jacobian_stride`-th step end kept (a float: the
      step ends at `round(k * jacobian_stride)`) instead of adaptively in `jacobian_flow`
      (whose solver they use): no rejected steps, no second step control, and the Jacobian is
      a smooth function of `(u, p)`. A method whose local error goes as `h^q` (`q` its
      order: 5 for Tsit5) has, on steps `r` times longer, the error of a tolerance `r^q`
      looser, so `continue_cycles` takes `r = (jacobian rtol / flow rtol)^(1 / q)`
      (2.5 for the "auto" 100x). That holds where the fine steps are set by accuracy;
      where they are set by a stiff mode (an explicit method's steps at the edge of its
      stability region), steps `r` times longer leave the region and the strided map
      amplifies that mode at every step, so `freeze` keeps the strided grid only where
      its tangent map agrees with the fine one (`stride_tolerance`).
    - `stride_tolerance`: how far the strided grid's tangent map may differ from the fine
      grid's, relative, for `freeze` to keep it (default 0.03). The test costs three
      tangents of the flow: `v1 = M_s v0 / |M_s v0|` from a fixed random `v0`, then
      `M_s v1` against `M v1` (`M_s`, `M`: the strided and the fine monodromy), so the
      test vector carries the modes that the strided map does not damp, a spurious one
      among them with a weight near its modulus. Train-2 near its fold at 94.46 m/s: the
      fine Tsit5 steps are held at the stability limit by the wheelsets' vertical contact
      modes (`lambda = -55 +- 1050i`, `h |lambda| = 1.02`), on the strided grid these
      grow by 1.27 a step and the strided monodromy had six multipliers of modulus 73
      where the fine map's largest is 1.003; the difference is 0.9-1.0 there. Where the
      strided grid is stable it is its truncation error: 2e-6 to 1e-4 on train-2's
      branch below 94.3 m/s, up to 3e-3 on coach-3d's in flange contact
      (benchmarks/README.md, "v27").

    `observe(u, p, jac_u)` returns `{"multipliers", "period", "amplitude"}`: the Floquet
    multipliers come from the monodromy block of `jac_u` (no extra integration); the amplitude
    costs one integration over a period.

    `corrector_jacobian()` is `Chord()`: a Jacobian of the shooting residual is a monodromy
    (one solve carrying `n + 2` tangents), so PALC's default corrector on this problem keeps
    the previous point's Jacobian and evaluates one fresh one per point.
    """

    vector_field: VectorField = eqx.field(static=True)
    params: Params
    where: Lens = eqx.field(static=True)
    section: PoincareSection = eqx.field(default_factory=PoincareSection)
    flow: Flow = eqx.field(default_factory=Flow)
    amplitude_points: int = eqx.field(default=64, static=True)
    observe_amplitude: bool = eqx.field(default=True, static=True)
    jacobian_flow: Flow | None = None
    jacobian_sparsity: JacobianSparsity | None = eqx.field(default=None, static=True)
    frozen_grid: bool = eqx.field(default=False, static=True)
    jacobian_stride: float | None = eqx.field(default=None, static=True)
    stride_tolerance: float = eqx.field(default=3e-2, static=True)
    variational_scheme: str = eqx.field(default="stages", static=True)
    grid: Array | None = None
    jacobian_grid: Array | None = None
    # Set by `coarse`: the residual's grid is the Jacobians' grid, so the variational solve
    # that gives the Jacobian integrates the residual too.
    on_jacobian_grid: bool = eqx.field(default=False, static=True)

    def __check_init__(self):
        if not self.stride_tolerance > 0:
            raise ValueError(f"stride_tolerance must be positive, got {self.stride_tolerance}")
        if self.variational_scheme not in VARIATIONAL_SCHEMES:
            raise ValueError(f"variational_scheme must be one of {VARIATIONAL_SCHEMES}, got "
                             f"{self.variational_scheme!r}")

    def params_at(self, p) -> Params:
        return set_param(self.params, self.where, p)

    def residual(self, u, p):
        return shooting_residual(self.flow, self.vector_field, self.section, u,
                                 self.params_at(p), self.grid)

    def freeze(self, u, p, start=False) -> "CycleProblem":
        """This problem with the flow's steps frozen at `(u, p)` (see `frozen_grid`).

        With `jacobian_stride`, the Jacobians' grid is every `jacobian_stride`-th step of
        it, except for a correction from a guess (`start`): its iterates may move far from
        the orbit the grid was made for, and the strided grid has no accuracy to spare
        (train-2's start from its Hopf point did not converge on it), so the Jacobians
        take the whole grid there; and except where the strided grid's tangent map
        differs from the whole grid's by more than `stride_tolerance`
        (`strided_grid_agrees`)."""
        if not self.frozen_grid:
            return self
        grid = self.flow.step_grid(self.vector_field, u[:-1], self.params_at(p), u[-1])
        jac_grid = None
        if self.jacobian_stride is not None:
            strided = coarser_grid(grid, self.jacobian_stride)
            keep = self.strided_grid_agrees(u, p, grid, strided) & ~jnp.asarray(start, bool)
            jac_grid = jnp.where(keep, strided, grid)
        return eqx.tree_at(lambda pr: (pr.grid, pr.jacobian_grid), self, (grid, jac_grid),
                           is_leaf=lambda x: x is None)

    def strided_grid_agrees(self, u, p, grid, strided):
        """Whether the flow's tangent map on the step grid `strided` agrees with that on
        `grid` at `(u, p)`, to `stride_tolerance` relative (a boolean array; `False` if
        either is not finite). See `stride_tolerance`."""
        return self.strided_grid_gap(u, p, grid, strided) <= self.stride_tolerance

    def strided_grid_gap(self, u, p, grid, strided):
        """`|M_s v1 - M v1| / max(|M_s v1|, |M v1|)`, `v1 = M_s v0 / |M_s v0|`: the
        relative difference of the tangent maps `M_s` on `strided` and `M` on `grid`
        that `strided_grid_agrees` compares with `stride_tolerance`."""
        s = jax.lax.stop_gradient(u[:-1])
        period = jax.lax.stop_gradient(u[-1])
        par = jax.lax.stop_gradient(self.params_at(p))

        def tangent(g, v):
            return jax.jvp(lambda x: self.flow.flow_on_grid(self.vector_field, x, par,
                                                           period, g), (s,), (v,))[1]

        v0 = jax.random.normal(jax.random.key(0), s.shape, s.dtype)
        v1 = tangent(strided, v0)
        v1 = v1 / jnp.linalg.norm(v1)
        on_strided, on_grid = tangent(strided, v1), tangent(grid, v1)
        size = jnp.maximum(jnp.linalg.norm(on_strided), jnp.linalg.norm(on_grid))
        return jnp.linalg.norm(on_strided - on_grid) / size

    def residual_and_jacobian(self, u, p):
        if self.jacobian_sparsity is not None:
            return self._variational_residual_and_jacobian(u, p)
        if self.jacobian_flow is None:
            return super().residual_and_jacobian(u, p)
        m = u.shape[0]

        def loose(z):
            return shooting_residual(self.jacobian_flow, self.vector_field, self.section,
                                     z[:m], self.params_at(z[m]))

        jac = jax.jacfwd(loose)(jnp.concatenate([u, p[None]]))
        return self.residual(u, p), jac

    def _variational(self, u, p):
        """`(phi(T, s), [G_u | G_p])` from the variational equations."""
        s, period = u[:-1], u[-1]
        n = s.shape[0]
        par = self.params_at(p)
        flow = self.flow if self.jacobian_flow is None else self.jacobian_flow
        grid = self._jacobian_grid()
        scheme = "stages" if grid is None else self.variational_scheme
        y_t, phi, dy_dp = variational_flow(flow, self.vector_field, s, par, self.where, period,
                                           self.jacobian_sparsity, grid=grid, scheme=scheme)
        dy_dt = self.vector_field(period, y_t, par)
        dsec = jax.grad(self.section)(s)
        top = jnp.concatenate([phi - jnp.eye(n, dtype=phi.dtype), dy_dt[:, None],
                               dy_dp[:, None]], axis=1)
        bottom = jnp.concatenate([dsec, jnp.zeros((2,), dsec.dtype)])[None]
        return y_t, jnp.concatenate([top, bottom])

    def _jacobian_grid(self):
        if self.jacobian_grid is not None:
            return self.jacobian_grid
        if self.grid is not None and self.jacobian_stride is not None:
            return coarser_grid(self.grid, self.jacobian_stride)
        return None

    def _variational_residual_and_jacobian(self, u, p):
        y_t, jac = self._variational(u, p)
        if self.on_jacobian_grid or (self.jacobian_flow is None and self.grid is None):
            # The same flow and steps: its end point is the residual's.
            s = u[:-1]
            res = jnp.concatenate([y_t - s, self.section(s)[None]])
        else:
            res = self.residual(u, p)
        return res, jac

    def coarse(self, whole=False) -> "CycleProblem | None":
        """On a frozen grid with the strided variational Jacobians (`jacobian_stride`):
        this problem on the Jacobians' grid, every `jacobian_stride`-th step of the
        residual's (its residual costs about that fraction of the fine one, and the
        variational Jacobian is its exact derivative; its `residual_and_jacobian` takes
        the residual from the variational solve's end point); else `None`. With `whole`,
        the Jacobians on the residual's whole grid instead, the exact derivative of this
        problem's residual (about `jacobian_stride` times the cost of a strided one)."""
        grid = self._jacobian_grid()
        if grid is None or self.jacobian_sparsity is None:
            return None
        if whole:
            grid = self.grid
        return dataclasses.replace(self, grid=grid, jacobian_grid=grid,
                                   on_jacobian_grid=True)

    def admissible(self, u, p, u_prev, p_prev):
        """Not an equilibrium: the field's speed at the section point has not fallen below
        1 % of its value at the previous point in one step (an orbit shrinking onto a Hopf
        point does so over many steps; a corrector that jumps onto the equilibrium, where
        the shooting residual vanishes for any period, does so at once)."""
        speed = jnp.max(jnp.abs(self.vector_field(0.0, u[:-1], self.params_at(p))))
        before = jnp.max(jnp.abs(self.vector_field(0.0, u_prev[:-1], self.params_at(p_prev))))
        return speed >= 0.01 * before

    def cycle_point(self, u):
        """`(y0, T)`: the orbit's point on the section and its period."""
        return u[:-1], u[-1]

    def corrector_jacobian(self) -> Chord:
        """PALC's default Jacobian rule on this problem (see `PALC`'s `jacobian_rule`)."""
        return Chord()

    def observe(self, u, p, jac_u):
        s, period = u[:-1], u[-1]
        mu = floquet_multipliers(monodromy_from_jacobian(jac_u))
        if not self.observe_amplitude:
            amp = jnp.full(s.shape, jnp.nan, dtype=s.dtype)
            return {"multipliers": mu, "period": period, "amplitude": amp}
        # On a frozen grid the point was corrected on those steps: the amplitude takes them.
        amp = orbit_amplitude(
            self.flow, self.vector_field, s, period, self.params_at(p), self.amplitude_points,
            max_steps=min(self.flow.max_steps, AMPLITUDE_MAX_STEPS), grid=self.grid,
        )
        return {"multipliers": mu, "period": period, "amplitude": amp}
