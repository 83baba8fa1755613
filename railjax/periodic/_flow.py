"""`Flow`: the one place in railjax that integrates an ODE.

`Flow.solve` is the `diffeqsolve` call site for states that are arrays; the other one,
`variational_flow` (`_sensitivity.py`), integrates the state together with its sensitivity
matrix, a tuple, with a `Flow`'s solver, tolerances, adjoint and budget.
"""

from collections.abc import Callable

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from .._custom_types import Array, Float, Params, VectorField
from .._misc import is_tracer
from ._root_finder import implicit_solver


class GridSteps(dfx.AbstractStepSizeController):
    """A step-size controller that steps to the given times `times[1], times[2], ...`.

    Unlike `diffrax.StepTo` it takes a padded, traced array: `times` may repeat its last
    entry (the end time) any number of times, so grids of different lengths share one
    shape and one compiled program, and it adds no runtime check (no host callback). The
    first entry is the start time; the solve ends when it reaches `t1`, which must be one
    of the entries (diffrax rounds a step ending within 100 ULP of `t1` to `t1`).
    """

    times: Float[Array, " L"]

    def wrap(self, direction):
        return self

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        del terms, t0, t1, y0, args, func, error_order
        if dt0 is not None:
            raise ValueError("GridSteps takes no dt0: the grid sets every step.")
        return self.times[1], jnp.asarray(2, jnp.int32)

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order,
                        controller_state):
        del t0, y0, y1_candidate, args, y_error, error_order
        k = jnp.minimum(controller_state, self.times.shape[0] - 1)
        return True, t1, self.times[k], False, controller_state + 1, dfx.RESULTS.successful


def _default_solver() -> dfx.AbstractSolver:
    return implicit_solver(dfx.Kvaerno5)


# diffrax's marker for "take the stage tolerance from the step-size controller", read off
# its public `with_stepsize_controller_tols` (the marker itself is not exported).
_FROM_CONTROLLER = dfx.with_stepsize_controller_tols(optx.Chord)().rtol


def _nothing(t, y, args):
    del t, args
    return jnp.zeros((), y.dtype)


class Flow(eqx.Module):
    """How to integrate `dy/dt = f(t, y, params)`: solver, tolerances, step budget, adjoint.

    Every integration in railjax (time simulation, shooting, monodromy matrices, Poincare
    crossings) goes through one `Flow`, so solver, tolerances and `max_steps` change in one
    place. All methods are pure and work under `jax.jit`, `jax.vmap` and `jax.jacfwd`; none
    raises inside a traced program. Failures (step budget exhausted, non-finite state) are
    reported as `diffrax.RESULTS` in the returned `diffrax.Solution`, or as NaN in the
    plain-array methods, so downstream checks always see them.

    **Arguments:**

    - `solver`: a diffrax solver. The default is `Kvaerno5` (5th-order ESDIRK, L-stable)
        with the fixed stage root finder `StageChord` (see `implicit_solver`): railway
        models have stiff modes (contact, series spring-dampers, bump stops) and with the
        fixed root finder it costs about the same number of steps as `Tsit5` on
        non-stiff problems (benchmarks/flow_solvers.py). For small non-stiff systems
        `diffrax.Tsit5()` or `diffrax.Dopri8()` are cheaper per step and compile faster.
    - `rtol`, `atol`: tolerances of the default `PIDController`; also used by implicit
        solvers' stage iterations.
    - `pcoeff`, `icoeff`: that controller's proportional and integral coefficients
        (default 0 and 1: diffrax's integral controller). `pcoeff=0.3, icoeff=0.4` is the PI
        controller of Hairer and Wanner (and diffrax's documentation): on coach-3d's flange
        orbits Tsit5 with it rejects half the steps and ends 12x closer to the solution at
        rtol 1e-9 (`benchmarks/README.md`, `flange_steps.py`).
    - `max_steps`: step budget per integration. With the default `ForwardMode` adjoint it
        costs no memory, so it can be generous.
    - `adjoint`: default `diffrax.ForwardMode()`, so that `jax.jvp`, `jax.linearize` and
        `jax.jacfwd` (Newton on shooting residuals, monodromy matrices) work through the
        solve. Use `diffrax.RecursiveCheckpointAdjoint()` for `jax.grad` of a plain
        simulation loss (no root find), `diffrax.DirectAdjoint()` for reverse mode through
        shooting.
    - `dt0`: initial step; `None` lets diffrax choose it (needs an adaptive controller).
    - `stepsize_controller`: overrides the `PIDController(rtol, atol)` built from
        `rtol`/`atol` when given.

    !!! warning

        Explicit solvers on stiff problems do not fail, they just take stability-limited
        steps: a fast mode with rate 1000 makes `Tsit5` take thousands of steps per unit
        time and may exhaust `max_steps`. Implicit solvers without the fixed root finder
        (e.g. `diffrax.Kvaerno5()` with its default `VeryChord`) reject most steps with
        diffrax 0.7.2 / optimistix 0.1.0 (optimistix issue 221).

    !!! example

        ```python
        flow = rj.Flow()                                   # Kvaerno5, rtol 1e-8
        flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)  # non-stiff, tighter
        y1 = flow.flow(f, y0, params, 10.0)                # y(10)
        sol = flow.trajectory(f, y0, params, jnp.linspace(0, 10, 101))
        sol.ys, Flow.step_counts(sol)
        ```
    """

    solver: dfx.AbstractSolver = eqx.field(default_factory=_default_solver)
    rtol: float = 1e-8
    atol: float = 1e-10
    pcoeff: float = 0.0
    icoeff: float = 1.0
    max_steps: int = 100_000
    adjoint: dfx.AbstractAdjoint = dfx.ForwardMode()
    dt0: float | None = None
    stepsize_controller: dfx.AbstractStepSizeController | None = None

    def __check_init__(self):
        if self.stepsize_controller is None and not (self.rtol > 0 and self.atol > 0):
            raise ValueError(f"Flow needs rtol > 0 and atol > 0, got {self.rtol}, {self.atol}.")
        if self.max_steps < 1:
            raise ValueError(f"Flow needs max_steps >= 1, got {self.max_steps}.")
        if not (self.pcoeff >= 0 and self.icoeff > 0):
            raise ValueError(f"Flow needs pcoeff >= 0 and icoeff > 0, got {self.pcoeff}, "
                             f"{self.icoeff}.")

    def controller(self) -> dfx.AbstractStepSizeController:
        if self.stepsize_controller is not None:
            return self.stepsize_controller
        return dfx.PIDController(rtol=self.rtol, atol=self.atol, pcoeff=self.pcoeff,
                                 icoeff=self.icoeff)

    def solve(
        self,
        f: VectorField,
        y0: Array,
        params: Params,
        t0,
        t1,
        *,
        saveat: dfx.SaveAt = dfx.SaveAt(t1=True),
        event: dfx.Event | None = None,
    ) -> dfx.Solution:
        """Integrate from `t0` to `t1`; the raw `diffrax.Solution` (never throws).

        **Arguments:**

        - `f`: vector field `f(t, y, params)`.
        - `y0`: initial state, a float64 array.
        - `params`: any PyTree, passed to `f` as `args`.
        - `t0`, `t1`: start and end times (may be traced; `t1` may be differentiated).
        - `saveat`: what to save, as in diffrax.
        - `event`: an optional `diffrax.Event` that ends the solve early.

        **Returns:**

        A `diffrax.Solution`. `sol.result` is `diffrax.RESULTS.successful`,
        `max_steps_reached` or another failure; `sol.stats` holds `num_steps`,
        `num_accepted_steps` and `num_rejected_steps`.
        """
        return dfx.diffeqsolve(
            dfx.ODETerm(f),
            self.solver,
            t0,
            t1,
            self.dt0,
            y0,
            args=params,
            saveat=saveat,
            stepsize_controller=self.controller(),
            adjoint=self.adjoint,
            max_steps=self.max_steps,
            event=event,
            throw=False,
        )

    def flow(self, f: VectorField, y0: Array, params: Params, t1, *, t0=0.0) -> Array:
        """The flow map `phi(t1 - t0, y0)`: the state at `t1` starting from `y0` at `t0`.

        Differentiable in `y0`, `params` and `t1` by forward mode (`jax.jacfwd` gives the
        sensitivity matrix `dy(t1)/dy0` of the variational equations, eq. (5) of Schupp, DLR).

        **Returns:**

        `y(t1)`, or all-NaN if the integration failed (for example `max_steps` reached),
        so that a failure can never pass for a number.
        """
        sol = self.solve(f, y0, params, t0, t1)
        ok = sol.result == dfx.RESULTS.successful
        y1 = sol.ys[-1]
        return jnp.where(ok, y1, jnp.nan)

    def step_grid(self, f: VectorField, y0: Array, params: Params, t1) -> Float[Array, " L"]:
        """The step sequence of the adaptive solve from 0 to `t1`, as fractions of `t1`.

        An array of `max_steps + 1` entries: `0`, the accepted steps' end times over `t1`
        (the last one `1`), then `1` repeated. All-NaN if the solve failed. With
        `flow_on_grid` it freezes the integration's steps: the flow map on a frozen grid is
        a smooth function of `y0`, `params` and `t1` (an explicit Runge-Kutta map, or an
        implicit one solved to its stage tolerance), where the adaptive flow map moves by
        the flow's error whenever a perturbation of round-off size changes the step
        sequence.
        """
        t1 = jax.lax.stop_gradient(jnp.asarray(t1, dtype=y0.dtype))
        sol = self.solve(f, jax.lax.stop_gradient(y0), jax.lax.stop_gradient(params),
                         0.0, t1, saveat=dfx.SaveAt(steps=True, fn=_nothing))
        ok = sol.result == dfx.RESULTS.successful
        ends = jnp.where(jnp.isfinite(sol.ts), sol.ts / t1, 1.0)
        grid = jnp.concatenate([jnp.zeros((1,), y0.dtype), ends])
        return jnp.where(ok, grid, jnp.nan)

    def flow_on_grid(self, f: VectorField, y0: Array, params: Params, t1,
                     grid: Float[Array, " L"]) -> Array:
        """`y(t1)` from `y0` at 0 with the steps `t1 * grid` (`grid` from `step_grid`).

        Differentiable in `y0`, `params` and `t1` (the steps scale with `t1`); all-NaN if
        the grid is NaN or the integration failed.
        """
        sol, ok = self.solve_on_grid(f, y0, params, t1, grid)
        return jnp.where(ok, sol.ys[-1], jnp.nan)

    def solve_on_grid(self, f: VectorField, y0: Array, params: Params, t1,
                      grid: Float[Array, " L"], saveat: dfx.SaveAt = dfx.SaveAt(t1=True)):
        """`(solution, ok)`: the raw `diffrax.Solution` from 0 to `t1` with the steps
        `t1 * grid`, and whether it succeeded on a finite grid (never throws)."""
        t1 = jnp.asarray(t1, dtype=y0.dtype)
        sol = dfx.diffeqsolve(
            dfx.ODETerm(f), self._stage_tolerances(), jnp.zeros((), y0.dtype), t1, None, y0,
            args=params, saveat=saveat, stepsize_controller=GridSteps(t1 * grid),
            adjoint=self.adjoint, max_steps=self.max_steps, throw=False,
        )
        ok = (sol.result == dfx.RESULTS.successful) & jnp.all(jnp.isfinite(grid))
        return sol, ok

    def _stage_tolerances(self) -> dfx.AbstractSolver:
        # An implicit solver's stage iteration takes its tolerances from an adaptive
        # controller (`diffrax.with_stepsize_controller_tols`); on a grid there is none, so
        # they are set from the controller the flow would otherwise use.
        solver = self.solver
        if not isinstance(solver, dfx.AbstractImplicitSolver):
            return solver
        adaptive = self.controller()
        unset = [a for a in ("rtol", "atol", "norm")
                 if getattr(solver.root_finder, a) is _FROM_CONTROLLER]
        if not unset:
            return solver
        return eqx.tree_at(lambda s: tuple(getattr(s.root_finder, a) for a in unset), solver,
                           tuple(getattr(adaptive, a) for a in unset))

    def trajectory(self, f: VectorField, y0: Array, params: Params, ts: Array) -> dfx.Solution:
        """Integrate from `ts[0]` to `ts[-1]`, saving the state at every time in `ts`.

        **Returns:**

        A `diffrax.Solution` with `sol.ts == ts` and `sol.ys` of shape `(len(ts), n)`.
        Check `sol.result` (or call `Flow.check(sol)` outside `jit`): on failure the entries
        past the failure are `inf`.
        """
        ts = jnp.asarray(ts, dtype=float)
        return self.solve(f, y0, params, ts[0], ts[-1], saveat=dfx.SaveAt(ts=ts))

    def dense(self, f: VectorField, y0: Array, params: Params, t1, *, t0=0.0) -> dfx.Solution:
        """Integrate with dense output: `sol.evaluate(t)` interpolates anywhere in `[t0, t1]`."""
        return self.solve(f, y0, params, t0, t1, saveat=dfx.SaveAt(t1=True, dense=True))

    def crossing(
        self,
        f: VectorField,
        y0: Array,
        params: Params,
        cond_fn: Callable[[Array], Array],
        t_max,
        *,
        direction: int = 0,
        t0=0.0,
        t_skip=None,
    ) -> dfx.Solution:
        """Integrate until the scalar `cond_fn(y)` changes sign (a Poincare section crossing).

        The crossing time is refined with Newton's method on the dense interpolant, so it is
        accurate to the integration tolerance.

        **Arguments:**

        - `cond_fn`: `y -> scalar`, zero on the section.
        - `t_max`: give up at this time.
        - `direction`: `+1` for crossings with `cond_fn` increasing (`<= 0` to `> 0`), `-1`
            decreasing (`> 0` to `<= 0`), `0` either way.
        - `t_skip`: ignore crossings before `t0 + t_skip` (needs `direction=+-1`); may be
            traced. `crossing(..., t_skip=T_tr)` is a transient simulation followed by the
            next crossing, in one solve.

        **Returns:**

        A `diffrax.Solution` saved at the end: `sol.ts[-1]` is the crossing time,
        `sol.ys[-1]` the state there. `sol.event_mask` is `True` iff the section was crossed
        before `t_max`; then `sol.result` is `diffrax.RESULTS.event_occurred`
        (`diffrax.is_event(sol.result)`).

        !!! warning

            A solve that *starts* on the section (`cond_fn(y0) == 0`) reports a crossing
            after the first step (at t ~ 1e-17) for `direction=+1`: diffrax counts `0 -> >0`
            as an up-crossing. Step off the section first, or search for the opposite
            crossing first (as `first_return` does).
        """
        if direction not in (-1, 0, 1):
            raise ValueError(f"`direction` must be -1, 0 or +1, got {direction!r}.")
        event_direction = {-1: False, 0: None, 1: True}[direction]
        if t_skip is None:

            def event_fn(t, y, args, **kwargs):
                return cond_fn(y)

        else:
            if direction == 0:
                raise ValueError("`t_skip` needs a crossing direction of +1 or -1.")

            # Before t0 + t_skip the condition is held at `direction`: a step that starts
            # there has `old = +1` (for +1, where an event needs `old <= 0`) or `old = -1`
            # (for -1, where it needs `old > 0`), so the gate itself can never fire and
            # the first step that can fire starts after the gate.
            def event_fn(t, y, args, **kwargs):
                c = cond_fn(y)
                gate = jnp.asarray(direction, dtype=c.dtype)
                return jnp.where(t < t0 + t_skip, gate, c)

        root_finder = optx.Newton(rtol=self.rtol, atol=self.atol)
        event = dfx.Event(event_fn, root_finder=root_finder, direction=event_direction)
        return self.solve(f, y0, params, t0, t_max, event=event)

    @staticmethod
    def step_counts(sol: dfx.Solution) -> dict[str, Array]:
        """`{"num_steps", "num_accepted", "num_rejected"}` of a `diffrax.Solution`."""
        return {
            "num_steps": sol.stats["num_steps"],
            "num_accepted": sol.stats["num_accepted_steps"],
            "num_rejected": sol.stats["num_rejected_steps"],
        }

    @staticmethod
    def check(sol: dfx.Solution, what: str = "integration") -> dfx.Solution:
        """Raise `RuntimeError` with diffrax's message if a concrete `sol` failed.

        A solve ended by an event (`RESULTS.event_occurred`) counts as success.

        Host-side only: under `jit` (traced `sol.result`) it returns `sol` unchanged, so it
        adds no host callback to compiled programs.
        """
        result = sol.result
        if is_tracer(result._value):
            return sol
        if not bool(dfx.is_okay(result)):
            steps = int(sol.stats["num_steps"])
            raise RuntimeError(f"{what} failed after {steps} steps: {dfx.RESULTS[result]}")
        return sol
