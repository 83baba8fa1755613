"""The whole critical-speed analysis of a model on straight track, by continuation: equilibria
over the speed range, the first Hopf point (`v_lin`), the hunting branch switched on there and
its lowest fold (`v_nlin`), after Schupp (DLR), "Railway Vehicle Dynamics, Multibody Systems,
and Bifurcation Analysis", Figs. 3 and 6."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._misc import check_float64
from .._results import RESULTS, is_normal_stop, raise_if
from ..continuation._branch import EquilibriumBranch, SpecialPoint, state_index
from ..continuation._equilibria import continue_equilibria
from ..continuation._problem import set_param
from ..periodic._cycle_branch import (
    CycleBranch,
    CycleSpecialPoint,
    _amplitude_kernel,
    continue_cycles,
    fold_locator_for,
)
from ..periodic._flow import Flow
from ..periodic._shooting import CycleProblem
from ._direct import _unpack
from ._guesses import FoldGuess, HopfGuess
from ._model import ODEModel

# The amplitude of the cycle at `v_nlin`: the branch's own amplitude kernel (one compiled
# program, kept in the kernel store), where the eager call compiled its integration,
# sampling and refinement piece by piece after the branch (about 30 programs, 7 s on the
# coach in a fresh process).
_fold_amplitude = _amplitude_kernel


class CriticalSpeeds(eqx.Module):
    """The critical speeds of a model and how they were found.

    **Fields:**

    - `v_lin`: linear critical speed (first Hopf point of the stationary solution), m/s.
    - `v_nlin`: nonlinear critical speed (lowest fold of the hunting branch), m/s; equal to
      `v_lin` when the Hopf point is supercritical and no fold lies below it; NaN if the
      cycle branch left `v_range` without a fold, or if it stopped inside `v_range` (then
      `result` says why and `diagnostics["v_nlin_at_most"]` bounds it).
    - `hopf_frequency`: hunting frequency at the Hopf point, Hz.
    - `hopf_type`: "subcritical" (cycles bend back below `v_lin`) or "supercritical", read
      off the computed cycle branch; `lyapunov` is the first Lyapunov coefficient (only
      meaningful for smooth models: creep laws with `|creepage|` terms are not C^3).
    - `fold_amplitude`: `max_t |y_state|` on the cycle at the fold, in the state's unit.
    - `equilibria`, `cycles`: the branches; `hopf_guess`, `fold_guess` start the direct
      solves of `linear_critical_speed` / `nonlinear_critical_speed`.
    - `diagnostics`: steps, Newton iterations, result codes, wall times.
    - `result`: `RESULTS.successful` (the hunting branch left `v_range` or closed on
      itself: its lowest fold is `v_nlin`), `RESULTS.no_hopf_point` (no `v_lin`),
      `RESULTS.no_fold` (the unstable cycle branch left `v_range` without a fold: no
      `v_nlin`), `RESULTS.cycles_unfinished` (the branch stopped inside `v_range`, at its
      step budget or a callback's request, or at a noise floor while still descending:
      further on it may fold lower than any speed it reached) or `RESULTS.cycles_failed`
      (the branch ended abnormally inside `v_range`). In the last two `v_nlin` is NaN,
      `diagnostics["v_nlin_at_most"]` the lowest speed the branch reached (or its lowest
      fold, or `v_lin`) and `fold` the lowest fold located, if any. A branch that turns
      back up from a fold has not shown that it stays above it: train-2 with a looser
      flow stopped at its budget at 94.3 m/s after a fold at 93.51 m/s, and its whole
      branch runs down to 60.05 m/s.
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
    result: RESULTS = eqx.field(default_factory=lambda: RESULTS.successful)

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
    if state is None:  # the first lateral displacement (`y_ws1` of a vehicle), else y[0]
        lateral = [i for i, s in enumerate(names or ()) if s.startswith("y_")]
        state = lateral[0] if lateral else 0
    return state_index(state, names, model.y0().shape[0])


def _ends_lowest(p_cyc: np.ndarray, v_nlin: float) -> bool:
    """Whether a hunting branch ends at its lowest speed, still descending, below `v_nlin`
    (the lowest located fold; NaN if none): then the cycles reach lower speeds than any fold
    found, and `v_nlin` is not the nonlinear critical speed."""
    p_cyc = np.asarray(p_cyc, dtype=float)
    if p_cyc.size < 2:
        return False
    descending = p_cyc[-1] < p_cyc[-2] and int(np.argmin(p_cyc)) == p_cyc.size - 1
    return bool(descending and not (np.isfinite(v_nlin) and p_cyc[-1] >= v_nlin))


def _left_range(result) -> bool:
    """Whether a hunting branch ended by leaving `v_range` (or closing on itself): only
    then has it shown every speed at which its cycles exist in that range."""
    return any(bool(result == r) for r in (RESULTS.reached_p_max, RESULTS.reached_p_min,
                                           RESULTS.closed_loop))


def critical_speeds(
    model,
    *,
    v_range=(5.0, 150.0),
    cycles: bool = True,
    flow: Flow | None = None,
    state=None,
    amplitude: float | None = None,
    max_steps_equilibria: int = 200,
    max_steps_cycles: int = 400,
    cycle_ds_max="auto",
    fold_locator="auto",
    jacobian_flow="auto",
    jacobian_sparsity="auto",
    frozen_grid="auto",
    variational_scheme="stages",
    amplitude_thread="auto",
    locate="lowest_fold",
    progress: bool = False,
    lyapunov: bool = False,
    callback=None,
    throw: bool = False,
) -> CriticalSpeeds:
    """Linear and nonlinear critical speed of a model on straight track, by continuation.

    The stationary solution is continued from `v_range[0]` up to `v_range[1]`; its first Hopf
    point is `v_lin`. With `cycles=True` the limit-cycle (hunting) branch is switched on at
    the Hopf point and followed through its folds; the lowest fold is `v_nlin`.

    **Arguments:**

    - `model`: a vehicle model (`rj.vehicles.load(...)`) or an `rj.ODEModel`.
    - `v_range`: `(v_lo, v_hi)` in m/s; for a vehicle model `0 < v_lo` (its creepages
      divide by the speed). An `rj.ODEModel`'s parameter may take any finite range (a normal
      form's unfolding parameter, say), as long as its vector field is finite there.
    - `cycles`: also compute the hunting branch and `v_nlin`.
    - `flow`: the `Flow` for shooting (default Tsit5, rtol 1e-10; pass an implicit one for
      stiff models).
    - `state`: the state (name or index) whose amplitude is reported (default: the first
      lateral displacement, `y_ws1`).
    - `amplitude`: amplitude of the first cycle off the Hopf point (see `continue_cycles`).
    - `max_steps_equilibria`, `max_steps_cycles`: step budgets. The whole hunting branch
      over 20-160 m/s takes 96 cycle steps on the coach, 163 on coach-3d and 269 on
      train-2 (about 65 of them through the close folds within 1 m/s of its Hopf point;
      the former budget of 250 ended it at 146 m/s); a run that ends at the budget says so
      in `cycles.result` (`RESULTS.max_steps_reached`).
    - `cycle_ds_max`: the largest step of the cycle continuation (`continue_cycles`'
      `ds_max`, in its weighted arclength): "auto" takes 10 above 20 states, else 1. The
      coach (66 states) takes the same 116 steps to 160 m/s with 3 or 10 (182 s against
      335 s with 1: most of its steps below 150 m/s converge with one Jacobian at the
      largest step allowed); coach-3d (114 states), whose arclength grows with the orbits
      pressed onto the flanges, reaches 160 m/s in 193 steps with 10 (174 with the
      arclength unit of `continue_cycles`' nominal first cycle) and stops at 140 m/s
      after 250 with 3 (benchmarks/README.md, `branch_profile.py`).
    - `fold_locator`: how the folds of the hunting branch are located (see
      `continue_cycles`): "auto" takes the secant on the branch's tangent for models of more
      than 20 states (the coach: first derivatives only, a few corrector steps of the run's
      compiled program) and the fold system below.
    - `locate`: which special points of the hunting branch are located (see
      `continue_cycles`): "lowest_fold" (default: only the fold that is `v_nlin`; the other
      folds, torus and period-doubling points are detected and reported bracketed between
      two branch points, `RESULTS.not_requested`), "all", or a tuple of kinds. On the coach
      each further located point costs about as much as 5-30 branch steps.
    - `jacobian_flow`: the `Flow` of the shooting corrector's Jacobians (see
      `continue_cycles`): "auto" takes `flow` at 100x looser tolerances (rtol no looser
      than 1e-8) for models of more than 20 states (the branch points keep `flow`'s
      accuracy; the Floquet multipliers
      carry the looser flow's error: on the coach 2e-5 relative in the leading one,
      against 2e-6 with `flow`).
    - `jacobian_sparsity`: how those Jacobians are computed (see `continue_cycles`):
      "auto" uses the variational equations with the model's coloured field Jacobian
      above 20 states (the coach: 20 linearisations per stage instead of 68), `None`
      `jax.jacfwd` through the solve.
    - `frozen_grid`: freeze the flow's steps within each corrector solve of the hunting
      branch (see `continue_cycles`): "auto" above 20 states, `True` or `False`.
    - `variational_scheme`: how those Jacobians integrate the sensitivity on the frozen grid
      (see `continue_cycles`): "stages" (default: the exact derivative of the discrete
      flow map), "rk4" or "rk4x2" (RK4 on the sensitivity, one or two steps in each grid
      step: coach-3d's branch 238 s or 282 s instead of 320 s or 374 s warm, but train-2's
      stalled with either at a fold next to its branch point until the strided Jacobian
      grid was checked, v27; rk4x2 passes it now).
    - `amplitude_thread`: integrate the hunting orbits' amplitudes on a second thread beside
      the run (see `continue_cycles`): "auto" where a second CPU is there, `True` or `False`.
    - `progress`: progress bars.
    - `lyapunov`: also compute the first Lyapunov coefficient (third derivatives of the
      model: minutes of compilation for tabulated contact or the coach, and not meaningful
      for creep laws with `|creepage|` terms). The Hopf type is read off the cycle branch
      either way.
    - `callback`: `callback(state) -> bool | None`, called after every step of the cycle
      continuation with its `ContinuationState` (see `continue_cycles`); `True` stops it.
    - `throw`: raise `RuntimeError` instead of returning a result whose `result` is not
      `RESULTS.successful` (no Hopf point, no fold, a failed cycle branch).

    **Returns:** a `CriticalSpeeds`.
    """
    import time

    check_float64("critical_speeds")
    v_lo, v_hi = (float(v) for v in v_range)
    if not (v_lo < v_hi) or not np.all(np.isfinite([v_lo, v_hi])):
        raise ValueError(f"v_range must be (v_lo, v_hi) with v_lo < v_hi, got {v_range}")
    if v_lo <= 0 and not isinstance(model, ODEModel):
        # A railway vehicle's creepages divide by the speed: at v = 0 its field is NaN.
        raise ValueError(f"v_range must hold positive speeds (m/s) for a vehicle model, got "
                         f"{v_range}; start at a small speed such as 1 m/s")
    if not (isinstance(cycle_ds_max, str) and cycle_ds_max == "auto") and not (
            isinstance(cycle_ds_max, (int, float)) and np.isfinite(cycle_ds_max)
            and cycle_ds_max > 0):
        raise ValueError(f'cycle_ds_max must be "auto" or a positive number, got '
                         f"{cycle_ds_max!r}")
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
        raise_if(throw, RESULTS.no_hopf_point, "critical_speeds")
        return CriticalSpeeds(np.nan, np.nan, np.nan, "none", np.nan, np.nan, np.nan,
                              state_name, eq, None, None, None, None, None, diagnostics,
                              RESULTS.no_hopf_point)
    h = hopfs[0]
    hopf_guess = HopfGuess.from_point(h, params)
    if not cycles:
        return CriticalSpeeds(h.p, np.nan, h.frequency, "unknown", h.lyapunov, np.nan, np.nan,
                              state_name, eq, None, h, None, hopf_guess, None, diagnostics)
    t0 = time.perf_counter()
    n_states = int(np.shape(h.y)[0])
    if cycle_ds_max == "auto":
        cycle_ds_max = 10.0 if n_states > 20 else 1.0
    cb = continue_cycles(f, h, params, where, p_span=(v_lo, v_hi), flow=flow,
                         amplitude=amplitude, max_steps=max_steps_cycles,
                         ds_max=float(cycle_ds_max),
                         fold_locator=fold_locator, jacobian_flow=jacobian_flow,
                         jacobian_sparsity=jacobian_sparsity, frozen_grid=frozen_grid,
                         variational_scheme=variational_scheme,
                         amplitude_thread=amplitude_thread, locate=locate,
                         progress=progress, callback=callback)
    t_cyc = time.perf_counter() - t0
    diagnostics["cycles"] = {"points": int(cb.num_points), "steps": int(cb.num_steps),
                             "newton_iterations": int(np.sum(cb.newton_iterations)),
                             "result": str(cb.result), "wall_s": t_cyc,
                             "special_points": [(s.kind, s.p, s.converged)
                                                for s in cb.special_points],
                             "fold_locator": type(fold_locator_for(
                                 fold_locator, int(np.shape(h.y)[0]))).__name__,
                             "jacobian_sparsity": repr(cb.jacobian_sparsity)}
    p_cyc = np.asarray(cb.p)
    hopf_type = "subcritical" if p_cyc[min(2, len(p_cyc) - 1)] < h.p else "supercritical"
    folds = [s for s in cb.fold_points() if s.converged]
    fold = min(folds, key=lambda s: s.p) if folds else None
    fold_guess = None
    if fold is not None and fold.p < h.p:
        v_nlin = fold.p
        problem = CycleProblem(f, params, where, cb.section, cb.flow)
        amp = _fold_amplitude(cb.flow, f, jnp.asarray(fold.y0),
                              jnp.asarray(np.float64(fold.period)),
                              problem.params_at(jnp.asarray(np.float64(fold.p))))
        fold_amp, fold_period = float(amp[i_state]), fold.period
        fold_guess = FoldGuess.from_point(fold, cb.section, cb.flow, params)
    elif hopf_type == "supercritical":
        v_nlin, fold_amp, fold_period = h.p, 0.0, 2 * np.pi / h.omega
    else:
        v_nlin, fold_amp, fold_period = np.nan, np.nan, np.nan
    result = RESULTS.successful
    unfinished = hopf_type == "subcritical" and _ends_lowest(p_cyc, v_nlin)
    left = _left_range(cb.result)
    if unfinished and not bool(cb.result == RESULTS.reached_p_min):
        # The branch stopped (step budget, noise floor, ...) while still descending, below
        # any fold it located: cycles exist at lower speeds, so that fold is not v_nlin.
        diagnostics["note"] = (f"the hunting branch ended at {p_cyc[-1]:.6g} m/s, below its "
                               "lowest located fold and still descending: v_nlin is lower "
                               "(raise max_steps_cycles)")
        diagnostics["v_nlin_at_most"] = float(p_cyc[-1])
        v_nlin, fold_amp, fold_period = np.nan, np.nan, np.nan
        result = RESULTS.cycles_unfinished
    elif unfinished:
        diagnostics["note"] = "the unstable cycle branch left v_range below its folds"
        v_nlin, fold_amp, fold_period, fold, fold_guess = np.nan, np.nan, np.nan, None, None
        result = RESULTS.no_fold
    elif not left and np.isfinite(v_nlin):
        # Turned back up from its lowest fold (or rising from a supercritical Hopf point)
        # but stopped inside v_range: further on the branch may fold back below that
        # speed (train-2 at a looser flow stopped at 94.3 m/s, its budget, after a fold at
        # 93.51; the whole branch runs down to 60.05 m/s). That speed bounds v_nlin.
        bound = float(min(v_nlin, np.nanmin(p_cyc)))
        diagnostics["note"] = (f"the hunting branch stopped at {p_cyc[-1]:.6g} m/s inside "
                               "v_range (see cycles.result): it may fold below the lowest "
                               f"speed found, {bound:.6g} m/s (raise max_steps_cycles)")
        diagnostics["v_nlin_at_most"] = bound
        v_nlin, fold_amp, fold_period = np.nan, np.nan, np.nan
        result = (RESULTS.cycles_unfinished if is_normal_stop(cb.result)
                  else RESULTS.cycles_failed)
    elif not np.isfinite(v_nlin):
        if left:
            diagnostics["note"] = "the unstable cycle branch left v_range without a fold"
            result = RESULTS.no_fold
        elif is_normal_stop(cb.result):
            diagnostics["note"] = (f"the hunting branch stopped at {p_cyc[-1]:.6g} m/s inside "
                                   "v_range before a fold (raise max_steps_cycles)")
            diagnostics["v_nlin_at_most"] = float(np.nanmin(p_cyc))
            result = RESULTS.cycles_unfinished
        else:
            result = RESULTS.cycles_failed
    raise_if(throw, result, "critical_speeds")
    return CriticalSpeeds(h.p, v_nlin, h.frequency, hopf_type, h.lyapunov, fold_amp,
                          fold_period, state_name, eq, cb, h, fold, hopf_guess, fold_guess,
                          diagnostics, result)
