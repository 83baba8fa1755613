"""A Newton-chord root finder for implicit Runge-Kutta stages whose termination test works.

With diffrax 0.7.2 / optimistix 0.1.0 the default root finder of every implicit solver,
`diffrax.VeryChord`, reports `nonlinear_divergence` whenever it has not converged after two
iterations, even when the iteration contracts nicely (optimistix issue 221). The solver then
rejects the step and shrinks it, so more than half of all steps are rejected and a stiff
integration costs several times what it should. The fix (optimistix PR 230, diffrax PR 754)
is merged upstream but unreleased; `StageChord` carries it until a release has it.
"""

from collections.abc import Callable
from typing import Any

import diffrax as dfx
import jax.numpy as jnp
import lineax as lx
import optimistix as optx
from jaxtyping import Array, Bool, PyTree, Scalar


def _small(diffsize: Scalar) -> Bool[Array, ""]:
    # Same resolution as diffrax/optimistix: a step a hundred ulps wide is "already there".
    resolution = 10 ** (2 - jnp.finfo(diffsize.dtype).precision)
    return diffsize < resolution


class StageChord(optx.AbstractRootFinder):
    """`diffrax.VeryChord` with the divergence test of Hairer & Wanner II, section IV.8.

    The iteration (one Jacobian per step, reused across stages and iterations) is exactly
    `VeryChord`'s; only `terminate` differs. With contraction rate
    `theta = |dz_k| / |dz_{k-1}|` (norms scaled by `atol + rtol |z|`), the stage is

    - accepted once `theta / (1 - theta) |dz_k| < kappa` (or `|dz_k|` is at round-off);
    - rejected as diverged only if `theta > 2` or the rate is not finite;
    - otherwise iterated further, up to the solver's `root_find_max_steps`.

    The released `VeryChord` rejects in the third case too, after two iterations.

    Use it through `diffrax.with_stepsize_controller_tols`, so that the stage tolerances are
    those of the step size controller (as diffrax does for its default):

    ```python
    root_finder = dfx.with_stepsize_controller_tols(rj.periodic.StageChord)()
    solver = dfx.Kvaerno5(root_finder=root_finder)
    ```

    `stage_root_finder()` returns exactly that object.

    ??? cite "Reference"

        ```bibtex
        @book{hairer1996solving,
          title={Solving Ordinary Differential Equations II: Stiff and
                 Differential-Algebraic Problems},
          author={Hairer, Ernst and Wanner, Gerhard},
          edition={2},
          year={1996},
          publisher={Springer}
        }
        ```
    """

    rtol: float
    atol: float
    norm: Callable[[PyTree], Scalar] = optx.max_norm
    kappa: float = 1e-2
    linear_solver: lx.AbstractLinearSolver = lx.AutoLinearSolver(well_posed=None)

    def _inner(self) -> dfx.VeryChord:
        return dfx.VeryChord(
            rtol=self.rtol,
            atol=self.atol,
            norm=self.norm,
            kappa=self.kappa,
            linear_solver=self.linear_solver,
        )

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        return self._inner().init(fn, y, args, options, f_struct, aux_struct, tags)

    def step(self, fn, y, args, options, state, tags):
        return self._inner().step(fn, y, args, options, state, tags)

    def terminate(self, fn, y, args, options, state, tags):
        del fn, y, args, options, tags
        at_least_two = state.step >= 2
        rate = state.diffsize / state.diffsize_prev
        factor = state.diffsize * rate / (1 - rate)
        small = _small(state.diffsize)
        diverged = jnp.invert(jnp.isfinite(rate)) | (rate > 2)
        converged = (factor > 0) & (factor < self.kappa)
        terminate = at_least_two & (small | diverged | converged)
        # The released VeryChord flags `~converged` as divergence here: that is the bug.
        diverged_result = optx.RESULTS.where(
            at_least_two & jnp.invert(small) & diverged,
            optx.RESULTS.nonlinear_divergence,
            optx.RESULTS.successful,
        )
        linsolve_fail = state.result != optx.RESULTS.successful
        result = optx.RESULTS.where(linsolve_fail, state.result, diverged_result)
        return linsolve_fail | terminate, result

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        return y, aux, {}


def stage_root_finder(kappa: float = 1e-2) -> Any:
    """A `StageChord` whose `rtol`, `atol` and `norm` are taken from the step size controller.

    **Arguments:**

    - `kappa`: the early-acceptance tolerance of Hairer & Wanner's test (0.01-0.1 is usual).

    **Returns:**

    A root finder to pass as `diffrax.Kvaerno5(root_finder=...)` (or any implicit solver).
    """
    return dfx.with_stepsize_controller_tols(StageChord)(kappa=kappa)


def implicit_solver(solver_cls: type = dfx.Kvaerno5, kappa: float = 1e-2) -> dfx.AbstractSolver:
    """An implicit diffrax solver with the fixed stage root finder.

    **Arguments:**

    - `solver_cls`: any diffrax implicit solver class: `diffrax.Kvaerno3`, `Kvaerno4`,
        `Kvaerno5`, `KenCarp3/4/5` (the last three need a `MultiTerm`), `ImplicitEuler`.
    - `kappa`: passed to `StageChord`.

    **Returns:**

    `solver_cls(root_finder=stage_root_finder(kappa))`.
    """
    return solver_cls(root_finder=stage_root_finder(kappa))

