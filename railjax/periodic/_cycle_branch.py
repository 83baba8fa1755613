"""`continue_cycles`: branches of limit cycles by shooting, from a cycle or from a Hopf point.

The pseudo-arclength core (`railjax.continuation`) follows `CycleProblem`, whose unknowns are
the state on the Poincare section and the period. Along the branch the Floquet multipliers come
from the monodromy block of the Jacobian that the tangent needs anyway. Special points:

- `fold` (saddle-node of cycles; the nonlinear critical speed of a railway vehicle): `dp/ds`
  changes sign; located either by a secant iteration on `dp/ds` along the branch
  (`FoldSecant`: first derivatives only, each iterate one corrector step of the run's own
  compiled program) or on the fold system of the shooting residual (`FoldNewton`, i.e.
  `locate_fold`: Newton on `(s, T, p, v)` with the second derivatives of the flow by nested
  forward mode, which costs minutes to hours of compilation and run time for a large model);
  by default the secant for more than 20 states, Newton below;
- `branch_point`: the bordered determinant changes sign; Moore's system, or with
  `FoldSecant` the same secant on the determinant;
- `period_doubling`: a real multiplier crosses -1 (`det(M + I)` changes sign);
- `neimark_sacker`: a complex pair crosses the unit circle.

Period doubling and Neimark-Sacker points are located by a secant iteration in `p` on the
critical multiplier (`|mu| - 1` or `mu + 1`), each iterate a fully corrected cycle.

Branch switching at a Hopf point (not done by Schupp, DLR, for the coach) uses
the normal form: near the Hopf point the cycle is `u* + 2 Re(z q e^{i omega t})` with
`|z|^2 = -(p - p*) Re(lambda'(p*)) / (omega l1)` (Kuznetsov 2004, sec. 3.5).
"""

import collections
import dataclasses
import time

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._custom_types import Array, Lens, Params, VectorField
from .._kernels import kernel
from .._misc import check_finite_tree, check_float64
from .._results import _STOPPED_OK, RESULTS, raise_if
from ..continuation._branch import SpecialPoint, _located
from ..continuation._driver import RawBranch, _start, _step, run_continuation
from ..continuation._hopf import hopf_transversality
from ..continuation._locate import locate_branch_point, locate_fold
from ..continuation._newton import newton as _newton
from ..continuation._palc import PALC
from ..continuation._problem import EquilibriumProblem, StableLens, check_lens
from ..continuation._stepsize import NewtonCountStepSize
from ._collocation import Collocation, CollocationProblem, collocation_guess, radau_tableau
from ._cycle import Cycle
from ._flow import Flow
from ._section import PoincareSection
from ._sensitivity import VARIATIONAL_SCHEMES, JacobianSparsity, sparsity_for
from ._shooting import (
    AMPLITUDE_MAX_STEPS,
    CycleProblem,
    monodromy_from_jacobian,
    orbit_amplitude,
)


class CycleSpecialPoint(eqx.Module):
    """A special point of a cycle branch (host side).

    **Fields:** `kind` ("fold", "period_doubling", "neimark_sacker", "branch_point"), `p`,
    `y0` (point on the section), `period`, `index` (last branch point before it),
    `multiplier` (the critical Floquet multiplier, complex), `converged`, `precision`
    (residual of the extended system, or the last secant step in `p`), `null_vector`,
    `result` (`RESULTS.successful`, `RESULTS.not_located`, from `converged` when not given, or
    `RESULTS.not_requested` for a point detected and left bracketed, see `locate`).
    """

    kind: str = eqx.field(static=True)
    p: float
    y0: np.ndarray
    period: float
    index: int
    multiplier: complex = complex("nan")
    converged: bool = True
    precision: float = float("nan")
    null_vector: np.ndarray | None = None  # fold / branch point: from the extended system
    result: RESULTS | None = None

    def __post_init__(self):
        if self.result is None:
            self.result = _located(self.converged)


class CycleBranch(eqx.Module):
    """A branch of periodic orbits.

    `p` `(k,)`, `period` `(k,)`, `y0` `(k, n)` (points on the section), `amplitude` `(k, n)`
    (`max_t |y_i(t)|` over the orbit), `multipliers` `(k, n)` complex (sorted by decreasing
    modulus, the trivial one included), `stable` `(k,)`, `n_unstable` `(k,)` (nontrivial
    multipliers outside the unit circle), `special_points` (a tuple of `CycleSpecialPoint`),
    `result`, and the objects it was computed with (`section`, `flow`, and
    `jacobian_sparsity`: the `JacobianSparsity` of the corrector's Jacobians, `None` where
    they came from `jax.jacfwd` through the solve; `scheme`: the `Collocation` of a branch
    by collocation, `None` for shooting).
    """

    p: Array
    period: Array
    y0: Array
    amplitude: Array
    multipliers: Array
    stable: Array
    n_unstable: Array
    newton_iterations: Array
    num_points: Array
    num_steps: Array
    result: RESULTS
    special_points: tuple
    section: PoincareSection
    flow: Flow
    jacobian_sparsity: JacobianSparsity | None = eqx.field(default=None, static=True)
    scheme: Collocation | None = None

    def fold_points(self):
        return [s for s in self.special_points if s.kind == "fold"]


_transversality_jit = kernel(hopf_transversality, name="hopf_transversality")


# -- starting from a Hopf point --------------------------------------------------------------


def _hopf_start(f, hopf: SpecialPoint, params, where, p_span, amplitude):
    """Predicted first cycle `(s0, T0, p_guess, section, direction, tangent, amplitude, q)`
    from a Hopf point; `amplitude` is the nominal one, `s0 = u* + amplitude Re(q)` with
    `|q| = 1`: the orbit `u* + amplitude Re(q exp(i omega t))`."""
    if hopf.kind != "hopf":
        raise ValueError(f"continue_cycles needs a Hopf point or a Cycle, got a {hopf.kind!r}")
    u_star = np.asarray(hopf.y, dtype=float)
    omega = float(hopf.omega)
    q = np.asarray(hopf.eigenvector)
    q = q / np.linalg.norm(q)
    eq = EquilibriumProblem(f, params, where)
    dre = float(_transversality_jit(eq, jnp.asarray(u_star), jnp.asarray(float(hopf.p)),
                                    jnp.asarray(omega), jnp.asarray(q)))
    l1 = float(hopf.lyapunov)
    span = float(p_span[1] - p_span[0])
    # The first cycle is kept small: the normal form is only asymptotic, and a weakly
    # nonlinear Hopf point (small |l1|, e.g. a wheelset before flange contact) would otherwise
    # predict an amplitude far beyond where higher-order terms take over.
    cap = 1e-2 * max(1.0, float(np.max(np.abs(u_star))))
    if np.isfinite(l1) and abs(l1) > 1e-12 and np.isfinite(dre) and abs(dre) > 1e-12:
        side = -np.sign(l1 * dre)  # the side of p* on which cycles exist
        if amplitude is None:
            z2 = 0.01 * span * abs(dre) / (omega * abs(l1))
            z2 = min(z2, (cap / 2.0) ** 2)
        else:
            z2 = (amplitude / 2.0) ** 2
        dp = z2 * omega * abs(l1) / abs(dre)
        p_guess = float(hopf.p) + side * dp
    else:
        # No normal form: nothing says how fast the branch leaves p*. Where it leaves fast
        # (the coach: its fold of cycles 33 m/s below v_lin at 0.4 mm) Newton from p*
        # diverges at the cap; `max_growth` stops it at once and the caller retries 10x
        # smaller. (Starting 10x smaller everywhere lets a weakly nonlinear cycle collapse
        # onto the equilibrium in its first correction.)
        side = 1.0
        z2 = ((cap if amplitude is None else amplitude) / 2.0) ** 2
        p_guess = float(hopf.p)
    z = np.sqrt(z2)
    # Section through the equilibrium in the component that oscillates most, crossed upwards:
    # rotate q so that Re(q_i) = 0 with d/dt Re(q_i e^{i w t}) > 0, i.e. q_i = -i |q_i|.
    i = int(np.argmax(np.abs(q)))
    q = q * (-1j * np.abs(q[i]) / q[i])
    s0 = u_star + 2.0 * z * q.real
    section = PoincareSection(index=i, value=float(u_star[i]), direction=1)
    # At the Hopf point the cycle family is vertical in p: its tangent is the amplitude
    # direction in s, with no change in T or p to first order.
    tangent = np.concatenate([2.0 * q.real, np.zeros((2,))])
    return s0, 2 * np.pi / omega, p_guess, section, int(side), tangent, 2.0 * z, q


# -- locating period doubling / Neimark-Sacker by a secant on the critical multiplier -------


@eqx.filter_jit
def _correct_fixed_p(problem: CycleProblem | CollocationProblem, u0, p, newton, max_steps: int):
    m = u0.shape[0]
    problem = problem.freeze(u0, p, True)  # from a guess

    def value_and_jac(u):  # the problem's Jacobian (at its `jacobian_flow`, if any)
        g, jac = problem.residual_and_jacobian(u, p)
        return g, jac[:, :m]

    sol = _newton(lambda u: problem.residual(u, p), u0, rtol=newton.rtol, atol=newton.atol,
                  max_steps=max_steps, value_and_jac=value_and_jac, max_growth=10.0)
    # The Jacobian of the last iteration, one converged Newton step from the root.
    if isinstance(problem, CollocationProblem):
        mu = jnp.linalg.eigvals(problem.monodromy(sol.value, p))
    else:
        mu = jnp.linalg.eigvals(monodromy_from_jacobian(sol.jac))
    ok = sol.converged & jnp.all(jnp.isfinite(sol.value))
    return sol.value, mu, ok


def _pd_test(mu):
    mu = np.asarray(mu)
    real = np.abs(mu.imag) < 1e-7 * (1 + np.abs(mu))
    if not np.any(real):
        return np.nan, np.nan
    k = np.argmin(np.where(real, np.abs(mu + 1), np.inf))
    return float(mu[k].real + 1.0), complex(mu[k])


def _ns_test(mu):
    mu = np.asarray(mu)
    cplx = mu.imag > 1e-7 * (1 + np.abs(mu))
    if not np.any(cplx):
        return np.nan, np.nan
    k = np.argmin(np.where(cplx, np.abs(np.abs(mu) - 1), np.inf))
    return float(np.abs(mu[k]) - 1.0), complex(mu[k])


def _secant_locate(problem, raw, i, test, newton, max_iter=16):
    """Regula falsi (Illinois) in `p` between branch points `i` and `i + 1`, each iterate a
    cycle corrected at fixed `p`; until the test is 0 to 1e-12 or `p` moves by less than
    1e-10 relative (superlinear: a few iterations unless the multipliers are too noisy)."""
    pa, pb = float(raw.p[i]), float(raw.p[i + 1])
    ua, ub = np.asarray(raw.u[i]), np.asarray(raw.u[i + 1])
    fa, _ = test(raw.observed["multipliers"][i])
    fb, _ = test(raw.observed["multipliers"][i + 1])
    if not (np.isfinite(fa) and np.isfinite(fb)) or fa * fb > 0:
        return None
    mult, side, step = complex("nan"), 0, np.inf
    u_c, p_c, ok = ub, pb, False
    for _ in range(max_iter):
        t = fa / (fa - fb)
        p_c = pa + t * (pb - pa)
        u_guess = ua + t * (ub - ua)
        u_c, mu, ok_c = _correct_fixed_p(problem, jnp.asarray(u_guess), jnp.asarray(p_c),
                                         newton, 30)
        if not bool(ok_c):
            break
        fc, mult = test(mu)
        step = min(abs(p_c - pa), abs(p_c - pb))
        if fc * fb < 0:
            pa, ua, fa = pb, ub, fb
            side = 0
        else:
            fa = fa / 2 if side == 1 else fa  # Illinois modification
            side = 1
        pb, ub, fb = p_c, np.asarray(u_c), fc
        ok = True
        if abs(fc) < 1e-12 or step < 1e-10 * max(1.0, abs(p_c)):
            break
    return p_c, np.asarray(u_c), mult, ok, step


def _nontrivial(mu):
    """NumPy twin of `nontrivial_multipliers`: all but the multiplier closest to 1."""
    mu = np.asarray(mu)
    if not np.all(np.isfinite(mu)):
        return mu
    return np.delete(mu, int(np.argmin(np.abs(mu - 1.0))))


# -- locating folds of cycles ---------------------------------------------------------------


class FoldNewton(eqx.Module):
    """Locate a fold of cycles on the fold system of the shooting residual (`locate_fold`):
    Newton on `(s, T, p, v)`, `G = 0, G_u v = 0`, with the second derivatives of the flow by
    nested forward mode. Quadratic convergence and a null vector `v` from the system itself,
    but its program (the variational equations of the variational equations) is a separate
    compilation and, per iteration, `m + 1` second-order tangents of the flow: cheap for a
    few states, prohibitive for a vehicle with tens of them."""


class FoldSecant(eqx.Module):
    """Locate a fold of cycles by a secant (Illinois) iteration on `tau_p`, the parameter
    component of the unit tangent, along the branch.

    Near a fold `p(s) ~ p* + c (s - s*)^2` in the arclength `s`, so `tau_p = dp/ds` is
    linear in `s` and changes sign there. The bracket is the chord between two points of the
    branch in the PALC-weighted norm; at the secant estimate of the zero of `tau_p` along it,
    the interpolated point is corrected on the hyperplane orthogonal to the interpolated
    tangent by one step of the run's own compiled step (first derivatives only, nothing new
    to compile), which returns the corrected point's tangent, and the corrected point
    replaces an end of the bracket. A point at distance `e` from the fold has `p - p* =
    tau_p^2 / (2 a)`, `a = d tau_p / ds`, i.e. `O(e^2)`: `p` is found to the corrector's
    accuracy after a handful of corrections.

    **Arguments:**

    - `max_iter`: corrections allowed.
    - `rtol`: converged when both the last change of `p` and the estimated distance of `p`
      from the vertex of the parabola, `tau_p^2 / (2 |a|)`, are below `rtol * (1 + |p|)`.
    """

    max_iter: int = 20
    rtol: float = 1e-10


# Above this many states (section state and period excluded) `fold_locator="auto"` takes the
# secant: the fold system's nested forward mode costs `~m` times a Jacobian of the shooting
# residual per Newton iteration, and its compilation grows with the model.
_SECANT_ABOVE = 20


def fold_locator_for(fold_locator, n: int):
    """The fold-locating strategy: a `FoldSecant` / `FoldNewton` as given, or from "secant",
    "newton" or "auto" (the secant for more than 20 states `n`, Newton otherwise)."""
    if isinstance(fold_locator, (FoldSecant, FoldNewton)):
        return fold_locator
    if fold_locator == "auto":
        return FoldSecant() if n > _SECANT_ABOVE else FoldNewton()
    if fold_locator == "secant":
        return FoldSecant()
    if fold_locator == "newton":
        return FoldNewton()
    raise ValueError("fold_locator must be 'auto', 'secant', 'newton', a FoldSecant or a "
                     f"FoldNewton, got {fold_locator!r}")


def jacobian_flow_for(jacobian_flow, flow: Flow, n: int) -> Flow | None:
    """The `Flow` of the corrector's Jacobians for `continue_cycles(jacobian_flow=...)`."""
    if isinstance(jacobian_flow, str):
        if jacobian_flow != "auto":
            raise ValueError(f'jacobian_flow must be "auto", None or a Flow, got {jacobian_flow!r}')
        if n <= 20 or flow.stepsize_controller is not None:
            return None
        # 100x looser, but no looser than rtol 1e-8: with 1e-7 Jacobians (the 1e-9 flow
        # times 100) train-2's chord stalled near its in-phase / anti-phase branch point at
        # 94.3 m/s, and the branch crawled there in steps of 5e-4 until its budget ran out;
        # with 1e-8 it took the steps of the 1e-10 flow's run.
        factor = min(100.0, max(1e-8 / flow.rtol, 1.0))
        if factor <= 1.0:
            return None
        return dataclasses.replace(flow, rtol=factor * flow.rtol, atol=factor * flow.atol)
    if jacobian_flow is not None and not isinstance(jacobian_flow, Flow):
        raise ValueError(f"jacobian_flow must be \"auto\", None or a Flow, got "
                         f"{type(jacobian_flow).__name__}")
    return jacobian_flow


def jacobian_stride_for(flow: Flow, jacobian_flow: Flow | None) -> float | None:
    """`CycleProblem.jacobian_stride` for a frozen grid: the step-length ratio at which
    `flow`'s solver has the error of `jacobian_flow`'s looser tolerance, `None` where the
    two do not compare (another solver or controller, not looser, not explicit)."""
    if jacobian_flow is None or type(jacobian_flow.solver) is not type(flow.solver):
        return None
    if flow.stepsize_controller is not None or jacobian_flow.stepsize_controller is not None:
        return None
    if not isinstance(flow.solver, dfx.AbstractERK):
        return None
    ratio = min(jacobian_flow.rtol / flow.rtol, jacobian_flow.atol / flow.atol)
    if not ratio > 1.0:
        return None
    order = flow.solver.order(dfx.ODETerm(lambda t, y, args: y))
    return float(ratio ** (1.0 / order))


def method_for(method):
    """The discretisation of `continue_cycles(method=...)`: `None` for single shooting
    ("shooting"), a `Collocation` for "collocation" (its defaults) or as given."""
    if isinstance(method, Collocation):
        return method
    if method == "shooting":
        return None
    if method == "collocation":
        return Collocation()
    raise ValueError('method must be "shooting", "collocation" or a Collocation, got '
                     f"{method!r}")


def _collocation_start(f, start, params, where, scheme, s0, t0, q, amplitude):
    """The collocation unknowns of the first cycle, and its tangent (Hopf start) or None:
    from the Hopf prediction `u* + amplitude Re(q exp(2 pi i tau))`, or by integrating the
    start `Cycle` over one period with its own flow."""
    n = int(np.shape(s0)[0])
    if isinstance(start, Cycle):
        c, _ = radau_tableau(scheme.degree)
        tau = ((np.arange(scheme.intervals)[:, None] + c[None, :]) / scheme.intervals)
        ts = np.concatenate([[0.0], float(t0) * tau.reshape(-1)])
        sol = start.flow.trajectory(f, jnp.asarray(s0), params, jnp.asarray(ts))
        ys = np.array(sol.ys)[1:]
        if not np.all(np.isfinite(ys)):
            raise ValueError("could not integrate the start cycle over its period for the "
                             "collocation mesh (its flow failed)")
        ys[-1] = np.asarray(s0)  # the period's end is the start, on the section
        return collocation_guess(lambda _: ys, t0, scheme), None
    y_eq = np.asarray(start.y, dtype=float)

    def wave(tau):
        return np.real(q[None, :] * np.exp(2j * np.pi * np.asarray(tau))[:, None])

    u0 = collocation_guess(lambda tau: y_eq[None, :] + amplitude * wave(tau), t0, scheme)
    direction = collocation_guess(wave, 0.0, scheme)
    tangent = np.concatenate([direction, [0.0]])
    assert tangent.shape[0] == scheme.intervals * scheme.degree * n + 2
    return u0, tangent


# One orbit's amplitude (`orbit_amplitude` on the flow's own steps): one compiled program
# for every branch of the process (and the kernel store's), whatever the budget.
_amplitude_kernel = kernel(orbit_amplitude, name="cycle_amplitude")


def _amplitude_of(problem: CycleProblem, u, p, budget: int | None):
    n = u.shape[0] - 1
    return _amplitude_kernel(problem.flow, problem.vector_field, u[:n], u[n],
                             problem.params_at(p), problem.amplitude_points, max_steps=budget)


def _key(u, p) -> bytes:
    return np.asarray(u, dtype=np.float64).tobytes() + np.float64(p).tobytes()


class _AmplitudeWorker:
    """A `run_continuation` callback that integrates the amplitude of every accepted orbit
    on a second thread while the run goes on (`CycleProblem(observe_amplitude=False)`).

    On a machine with a free CPU that takes the amplitude integration, one period of the
    orbit, off the run's critical path (coach-3d: 40 s of 289 s of accepted steps,
    `benchmarks/README.md`, "v24"). The integration is the flow's own adaptive one with
    `AMPLITUDE_MAX_STEPS` (as `_fill_amplitudes` uses), not the step's frozen grid; the
    values agree to the flow's tolerance. Results are keyed by the point itself, so a
    resumed run (whose earlier points come from the checkpoint) and an interrupted one
    (whose last point may have no job) match them correctly; `_fill_amplitudes`
    integrates any point without one.
    """

    def __init__(self, problem: CycleProblem, user=None):
        import concurrent.futures

        self.problem, self.user = problem, user
        self.budget = min(problem.flow.max_steps, AMPLITUDE_MAX_STEPS)
        self.pool = concurrent.futures.ThreadPoolExecutor(
            max_workers=1, thread_name_prefix="railjax-amplitude")
        self.jobs = {}

    def __call__(self, state) -> bool:
        if bool(state.accepted):
            u, p = np.asarray(state.u), np.asarray(state.p)
            self.jobs[_key(u, p)] = self.pool.submit(
                lambda: np.asarray(_amplitude_of(self.problem, u, p, self.budget)))
        return bool(self.user(state)) if self.user is not None else False

    def fill(self, raw: RawBranch, k: int) -> RawBranch:
        """The branch with the amplitudes of its first `k` points where a job has them
        (NaN elsewhere, for `_fill_amplitudes`); waits for the jobs, then ends the thread."""
        amp = np.array(raw.observed["amplitude"][:k])
        u, p = np.asarray(raw.u[:k]), np.asarray(raw.p[:k])
        try:
            for i in range(k):
                job = self.jobs.get(_key(u[i], p[i]))
                if job is not None:
                    try:
                        amp[i] = job.result()
                    except Exception:  # noqa: BLE001 - integrated again by _fill_amplitudes
                        amp[i] = np.nan
        finally:
            self.close()
        return _with_amplitudes(raw, amp, k)

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


def _with_amplitudes(raw: RawBranch, amp, k: int) -> RawBranch:
    amp_all = jnp.asarray(raw.observed["amplitude"]).at[:k].set(jnp.asarray(amp))
    observed = {**raw.observed, "amplitude": amp_all}
    return eqx.tree_at(lambda r: r.observed, raw, observed)


def _spare_cpu() -> bool:
    """Whether this process may run on more than one CPU."""
    import os

    try:
        return len(os.sched_getaffinity(0)) > 1
    except AttributeError:  # not Linux
        return (os.cpu_count() or 1) > 1


def _fill_amplitudes(problem: CycleProblem | CollocationProblem, raw: RawBranch,
                     k: int) -> RawBranch:
    """Integrate the orbits whose amplitude is missing: those of a run without them in its
    observables (`observe_amplitude=False`, or points restored from a checkpoint of such
    a run) with `AMPLITUDE_MAX_STEPS`, and those that the capped integration could not
    give with 4 times that budget, then any still missing with the flow's own. diffrax
    sizes the dense-output buffers by the budget, so the intermediate one costs a fraction
    of the full one per orbit (coach-3d in flange contact needs 4400-4700 steps per
    period, about 50 of its 240 orbits: ~2 s each with the flow's 100 000-step buffers)."""
    if isinstance(problem, CollocationProblem):
        return raw
    amp = np.array(raw.observed["amplitude"][:k])
    budgets = (min(problem.flow.max_steps, AMPLITUDE_MAX_STEPS),
               min(problem.flow.max_steps, 4 * AMPLITUDE_MAX_STEPS), None)
    # The first budget only for points that no integration has tried: a NaN from the run's
    # own (in `observe`) already ran out of that budget.
    tried = problem.observe_amplitude
    for budget in budgets[1:] if tried else budgets:
        redo = np.flatnonzero(~np.all(np.isfinite(amp), axis=1))
        if redo.size == 0:
            break
        for i in redo:
            amp[i] = np.asarray(_amplitude_of(problem, raw.u[i], raw.p[i], budget))
    return _with_amplitudes(raw, amp, k)


class _NoiseWatch:
    """A `run_continuation` callback that ends a shooting run stalled by its residual's noise.

    A shooting residual carries the integration's noise (`corrector_tolerance`); where that
    noise exceeds the corrector's tolerance, no step length lets the corrector converge,
    and the run would
    spend the rest of its step budget halving and rejecting steps (coach-3d in deep flange
    contact at 124.7 m/s: residual noise 1-4e-8 against the tolerance 1e-8, 250 s of
    rejected steps, benchmarks/coach3d_anatomy.py). When at least 3 of the last 5 steps
    failed and the step is below `ds_max / 64`, the noise is measured at the last accepted
    point, the median over 4 random `delta` of 1e-14 relative of
    `max |F(u + delta) - F(u) - G_u delta|`; where it exceeds the corrector's `atol`, which
    Newton's test needs `|F|` to be below, the run stops with `RESULTS.noise_floor`. (Near
    that threshold convergence is a matter of chance: coach-3d's default run advanced from
    122 to 124.7 m/s with noise 0.8-4 times the tolerance, with 1-3 Jacobians a step and
    rejections, then spent 250 s there without progress; restarted from its branch at
    121.3 m/s with another arclength scale, this rule passes 123.4 m/s (median noise 0.37
    of `atol`) and stops at 124.17 m/s (3.5) after 14 steps. Rules on the largest sample,
    or on the Newton step that the bordered Jacobian makes of the noise (its smallest
    singular value, 1e-3 there, magnifies the noise in the step), stopped that run at
    123.4 m/s.) At most one measurement
    every 10 steps; it compiles one residual, and only when a stall is suspected. On a
    frozen step grid (`frozen_grid`, the default above 20 states) the noise is round-off
    (1e-13 to 8e-13 along the coach's branch, benchmarks/residual_noise.py) and the watch
    is not installed: it could not stop the run, and its compilation cost 44 s of the
    coach's run where rejected steps clustered.
    """

    def __init__(self, problem, alg: PALC, ds_max: float, user=None):
        self.problem, self.alg, self.ds_max, self.user = problem, alg, float(ds_max), user
        self.recent: collections.deque = collections.deque(maxlen=5)
        self.last = None
        self.since = 10
        self.noise = None  # the measured residual noise, relative to the corrector's atol
        self.stopped = False
        self._freeze = self._residual = None  # compiled on the first measurement

    def __call__(self, state) -> bool:
        if self.user is not None and self.user(state):
            return True
        accepted = bool(state.accepted)
        self.recent.append(accepted)
        self.since += 1
        if accepted:
            self.last = state
        stalled = (len(self.recent) == 5 and self.recent.count(False) >= 3
                   and abs(float(state.ds)) < self.ds_max / 64 and self.last is not None
                   and self.since >= 10)
        if not stalled:
            return False
        self.since = 0
        self.noise = self.measure(self.last)
        self.stopped = self.noise > 1.0
        return self.stopped

    def measure(self, state) -> float:
        """The residual's noise at `state`, relative to the corrector's `atol`."""
        if self._freeze is None:
            self._freeze = eqx.filter_jit(lambda pr, u, p: pr.freeze(u, p))
            self._residual = eqx.filter_jit(lambda pr, u, p: pr.residual(u, p))
        u, p = jnp.asarray(state.u), jnp.asarray(state.p)
        # On a step's own problem: one frozen grid for all samples where the run has one.
        problem = self._freeze(self.problem, u, p)
        f0 = np.asarray(self._residual(problem, u, p))
        g_u = np.asarray(state.jac)[:, :u.shape[0]]
        rng = np.random.default_rng(0)
        sizes = []
        for _ in range(4):
            delta = 1e-14 * np.maximum(np.abs(np.asarray(u)), 1.0) * rng.standard_normal(
                u.shape[0])
            # The change beyond the linear response `G_u delta`: the noise.
            df = (np.asarray(self._residual(problem, u + jnp.asarray(delta), p)) - f0
                  - g_u @ delta)
            sizes.append(float(np.max(np.abs(df))))
        # The median: where the typical perturbation's noise alone fails Newton's test.
        return float(np.median(sizes)) / self.alg.corrector.atol


def corrector_tolerance(n: int) -> float:
    """The default corrector tolerance (`rtol = atol`) of a cycle branch of `n` states.

    1e-9 up to 20 states, 1e-8 above. A shooting residual carries the integration's noise:
    a perturbation of the unknowns at round-off moves the flow's step sequence and with it
    the residual by the flow's error. On the 66-state coach (Tsit5, rtol 1e-10) that noise
    is 1e-13 at 75 m/s but 1e-9 once the wheelsets run into flange contact (150-160 m/s),
    where a 1e-9 test makes convergence a matter of chance: the branch crawled through
    153-157 m/s in 150 steps of 0.02-0.3, against 60 steps for 153-159 m/s with 1e-8.
    Newton's closing iteration still polishes each point quadratically where the noise
    allows it, so accuracy is lost only where the flow could not deliver it anyway. (On a
    frozen step grid, the default above 20 states, the residual has no such noise; the
    tolerance stays at 1e-8, and Newton's closing iteration polishes each point beyond it.)
    """
    return 1e-9 if n <= 20 else 1e-8


def default_shooting_flow(n: int) -> Flow:
    """The shooting flow of a cycle branch of `n` states when none is given: Tsit5 at
    `rtol = 1e-10, atol = 1e-12`.

    Tried above 20 states and not kept (`benchmarks/README.md`, "v24"): rtol 1e-9 takes
    0.62x the steps per period (coach-3d at 150 m/s in flange contact: 3255 against 5211)
    and moves coach-3d's `v_nlin` by 1.5e-8 m/s, but the end of a period of flange-contact
    hunting is 1.0e-6 off a Dopri8 reference against 2.3e-8 (`flange_steps.py`); with the
    Jacobians 100x looser (1e-7) train-2's branch crawled near its branch point at 94.3 m/s
    until its step budget ran out, and with them at 1e-8 (`jacobian_flow`'s cap) coach-3d
    took longer than at 1e-10 (474 s against 445 s fresh). The PI controller
    (`Flow(pcoeff=0.3, icoeff=0.4)`) ends that period 8.1e-8 off at 1e-9, for 12 % more
    steps than the integral one."""
    del n  # one flow for every size, for now
    return Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)


def _sample_states(base, per_scale: int = 4, scales=(1e-4, 1e-3, 1e-2)) -> np.ndarray:
    """States around `base` (a list of states) at which to detect a Jacobian's sparsity:
    each base state and `per_scale` random perturbations of it at each relative scale."""
    rng = np.random.default_rng(0)
    out = []
    for b in base:
        out.append(b)
        size = 1.0 + np.max(np.abs(b))
        for sc in scales:
            out.extend(b + sc * size * rng.standard_normal((per_scale, b.shape[0])))
    return np.stack(out)


def _weights(alg: PALC, m: int):
    # `alg.weights` on the host: an eager jnp op would compile a small program.
    return np.concatenate([np.full((m,), 1.0 / alg.u_scale**2), [1.0 / alg.p_scale**2]])


def _fold_secant(problem, alg, za, zb, ga, gb, p_span, max_steps, strategy: FoldSecant,
                 col: int = 0, test=None):
    """Illinois iteration on the test function `col` of the step (0: `tau_p`, for a fold;
    1: the bordered determinant, for a branch point), or on `test(state) -> float` (a
    multiplier test, for a period doubling or a torus bifurcation), between the branch points
    `za = (u, p, tau)` and `zb` (test values `ga`, `gb` of opposite signs). Returns
    `(state, converged, precision, iterations)`, `state` the last corrected point's
    `ContinuationState` (None if the first correction failed)."""
    if test is None:
        def test(state):
            return float(state.tests[col])
    m = np.shape(za[0])[0]
    w = _weights(alg, m)

    def flat(z):
        return np.concatenate([np.asarray(z[0], dtype=float), np.asarray(z[1], dtype=float)
                               .reshape(1)]), np.asarray(z[2], dtype=float)

    (xa, ta), (xb, tb) = flat(za), flat(zb)
    ga, gb = float(ga), float(gb)
    x_prev, g_prev = xb, gb
    best, side, converged, precision, its = None, 0, False, np.inf, 0
    for its in range(1, strategy.max_iter + 1):
        t = ga / (ga - gb)
        x = xa + t * (xb - xa)
        tau = ta + t * (tb - ta)
        tau = tau / np.sqrt(np.sum(w * tau * tau))
        # After the first correction, the chord from the last corrected point's Jacobian.
        reach = np.sqrt(np.sum(w * (xb - xa) ** 2))
        st = _evaluate(problem, alg, x[:m], x[m], tau, p_span, max_steps, near=best,
                       reach=reach)
        if not bool(st.accepted) and best is not None:
            st = _evaluate(problem, alg, x[:m], x[m], tau, p_span, max_steps)
        if not bool(st.accepted):
            break
        best = st
        xc = np.concatenate([np.asarray(st.u), np.asarray(st.p).reshape(1)])
        tc = np.asarray(st.tau)
        gc = float(test(st))
        pc = float(xc[m])
        if not (np.isfinite(gc) and np.all(np.isfinite(xc))):
            break
        # The corrected point must lie on the bracket's piece of the branch: near the chord
        # (as the run's own steps are accepted near their predictor) and between its ends.
        chord = xb - xa
        length2 = np.sum(w * chord * chord)
        off = xc - x
        along = np.sum(w * (xc - xa) * chord) / length2
        if np.sum(w * off * off) > (alg.max_correction ** 2) * length2 or not (
                -0.5 <= along <= 1.5):
            break
        # Signed arclength from the previous iterate, and the slope of tau_p along it.
        dx = xc - x_prev
        ds = np.sign(np.sum(w * tc * dx)) * np.sqrt(np.sum(w * dx * dx))
        slope = (gc - g_prev) / ds if ds != 0 else np.nan
        dp = abs(pc - float(x_prev[m]))
        vertex = gc * gc / (2.0 * abs(slope)) if np.isfinite(slope) and slope != 0 else np.inf
        if col != 0:  # p is not stationary at a branch point (or a PD, NS point): its
            vertex = 0.0  # change is the error
        precision = dp
        tol = strategy.rtol * (1.0 + abs(pc))
        if gc == 0.0 or (dp <= tol and vertex <= tol):
            converged = True
            break
        if gc * gb < 0:
            xa, ta, ga = xb, tb, gb
            side = 0
        else:
            ga = ga / 2 if side == 1 else ga  # Illinois: an end kept twice has its value halved
            side = 1
        xb, tb, gb = xc, tc, gc
        x_prev, g_prev = xc, gc
    return best, converged, precision, its


# -- the driver ------------------------------------------------------------------------------


# The special points of a cycle branch, in the order they are reported within a bracket.
_CYCLE_EVENTS = ("fold", "branch_point", "period_doubling", "neimark_sacker")

# (kind, bracket index, p, converged, wall s) of the special points located in this process,
# the latest 1000 (benchmarks/branch_profile.py reads it).
LOCATE_TIMES: collections.deque = collections.deque(maxlen=1000)


def _bracketed(problem, raw, i, kind, test_value):
    """A special point detected between branch points `i` and `i + 1` and not located: its
    point interpolated linearly in the test function, `RESULTS.not_requested`."""
    a, b = test_value(i), test_value(i + 1)
    t = a / (a - b) if np.isfinite(a) and np.isfinite(b) and a != b else 0.5
    u = (1 - t) * np.asarray(raw.u[i]) + t * np.asarray(raw.u[i + 1])
    p = (1 - t) * float(raw.p[i]) + t * float(raw.p[i + 1])
    mu = np.asarray(raw.observed["multipliers"][i + 1])
    if kind in ("period_doubling", "neimark_sacker"):
        mult = (_pd_test if kind == "period_doubling" else _ns_test)(mu)[1]
    else:
        mult = _critical_multiplier(mu)
    y0, period = problem.cycle_point(u)
    return CycleSpecialPoint(kind, float(p), np.asarray(y0), float(period), i, mult, False,
                             abs(float(raw.p[i + 1]) - float(raw.p[i])),
                             result=RESULTS.not_requested)


def _changes_sign(a, b) -> bool:
    return bool(np.isfinite(a) and np.isfinite(b) and a * b < 0)


def _locate_which(locate, tau_p, p, k, hidden=None):
    """The brackets `(i, kind)` to locate: every detected one for `locate="all"`, those of
    the kinds in a tuple, or for "lowest_fold" the fold bracket of lowest `p` only. The
    folds of a hidden pair (`hidden`, from `_hidden_fold_pairs`) are `(i, "fold", j)`, `j`
    0 or 1 along the branch; for "lowest_fold", the lower of a pair whose estimate lies
    below the lowest bracket's ends is located too (the estimates are a cubic's, the
    brackets' ends bound their folds from one side only)."""
    hidden = {} if hidden is None else hidden
    pairs = {(i, "fold", j) for i in hidden for j in (0, 1)}
    if locate == "all":
        return None
    if locate == "lowest_fold":
        folds = [i for i in range(k - 1) if _changes_sign(tau_p[i], tau_p[i + 1])]
        out, below = set(), np.inf
        if folds:
            i = min(folds, key=lambda j: min(p[j], p[j + 1]))
            out.add((i, "fold"))
            below = min(p[i], p[i + 1])
        for i, (_, zs, _, _) in hidden.items():
            j = int(np.argmin([z[-1] for z in zs]))
            if zs[j][-1] < below:
                out.add((i, "fold", j))
        return out
    wanted = {(i, kind) for i in range(k - 1) for kind in locate}
    return wanted | (pairs if "fold" in locate else set())


def _finalize(problem: CycleProblem | CollocationProblem, alg: PALC, raw: RawBranch, events,
              locate_newton, p_span, max_steps, fold_locator=None, locate="all"):
    raw = jax.tree_util.tree_map(np.asarray, raw)  # host side: no eager jax ops to compile
    k = int(raw.num_points)
    n = problem.num_states if isinstance(problem, CollocationProblem) else raw.u.shape[1] - 1
    mu = raw.observed["multipliers"][:k]
    n_unst = np.array([int(np.sum(np.abs(_nontrivial(m)) > 1.0)) for m in mu], dtype=int)
    special = []
    tau_p = np.asarray(raw.tests[:k, 0])
    det = np.asarray(raw.tests[:k, 1])
    fold_locator = fold_locator_for("auto" if fold_locator is None else fold_locator, n)
    hidden = _hidden_fold_pairs(raw, alg, k) if "fold" in events else {}
    wanted = _locate_which(locate, tau_p, np.asarray(raw.p[:k]), k, hidden)
    tests = {
        "fold": lambda j: tau_p[j],
        "branch_point": lambda j: det[j],
        "period_doubling": lambda j: _pd_test(mu[j])[0],
        "neimark_sacker": lambda j: _ns_test(mu[j])[0],
    }
    for i in range(k - 1):
        found = [kind for kind in _CYCLE_EVENTS if kind in events
                 and _changes_sign(tests[kind](i), tests[kind](i + 1))]
        for kind in found:
            if wanted is not None and (i, kind) not in wanted:
                special.append(_bracketed(problem, raw, i, kind, tests[kind]))
                continue
            t0 = time.perf_counter()
            sp = _locate_one(problem, alg, raw, i, kind, locate_newton, n, p_span, max_steps,
                             fold_locator)
            LOCATE_TIMES.append((kind, i, None if sp is None else sp.p,
                                 None if sp is None else sp.converged, time.perf_counter() - t0))
            _add_new(special, sp)
        if i in hidden:
            which = {j for j in (0, 1) if wanted is None or (i, "fold", j) in wanted}
            for sp in _locate_hidden_pair(problem, alg, raw, i, hidden[i], which,
                                          locate_newton, n, p_span, max_steps, fold_locator):
                _add_new(special, sp)
    return n_unst, tuple(special)


def _add_new(special, sp):
    # A branch that doubles back over itself meets the same point again: keep one.
    if sp is not None and not any(
            o.kind == sp.kind and abs(o.p - sp.p) <= 1e-7 * (1 + abs(sp.p))
            and np.allclose(o.y0, sp.y0, atol=1e-6) for o in special):
        special.append(sp)


_locate_fold_jit = kernel(locate_fold, name="locate_fold_cycles")
_locate_bp_jit = kernel(locate_branch_point, name="locate_branch_point_cycles")


def _evaluate(problem, alg, u, p, tau, p_span, max_steps, near=None, reach=None):
    """The corrected point near `(u, p)` on the hyperplane orthogonal to `tau`, with its
    Jacobian, tangent and observables: a step of the run's own compiled `_step`, so
    locating special points compiles nothing new for this.

    Without `near` it is a start correction (Newton's method, a Jacobian per iteration).
    With `near`, an accepted `ContinuationState` close by, it is an ordinary step whose
    corrector (the chord, by default) starts from `near`'s Jacobian: for a shooting problem
    one Jacobian instead of two or three. `reach` (weighted arclength, > 0) is how far the
    corrected point may lie from `(u, p)`, as `max_correction * |ds|` for a run's step."""
    if near is None:
        state = _start(problem, alg, np.asarray(u, dtype=float), np.asarray(p, dtype=float),
                       np.asarray(1.0), np.asarray(tau, dtype=float))
        return _step(problem, alg, state, p_span, max_steps)
    m = np.shape(u)[0]
    w = _weights(alg, m)
    tau = np.asarray(tau, dtype=float)
    tau = tau / np.sqrt(np.sum(w * tau * tau))
    ds = float(reach) / alg.max_correction
    # The step predicts `z + ds tau`: start `ds` behind the point so that it predicts it.
    z = np.concatenate([np.asarray(u, dtype=float), np.asarray(p, dtype=float).reshape(1)])
    z = z - ds * tau
    # No curvature: the step predicts exactly `(u, p)`.
    state = eqx.tree_at(
        lambda s: (s.u, s.p, s.tau, s.kappa, s.ds, s.num_fail, s.done, s.first),
        near,
        (jnp.asarray(z[:m]), jnp.asarray(np.float64(z[m])), jnp.asarray(tau),
         jnp.zeros_like(near.kappa), jnp.asarray(np.float64(ds)), jnp.zeros((), jnp.int32),
         jnp.asarray(False), jnp.asarray(False)),
    )
    return _step(problem, alg, state, p_span, max_steps)


def _extended(problem, alg, kind, za, zb, ta, tb, newton, p_span, max_steps):
    t = ta / (ta - tb)
    u0 = za[0] + t * (zb[0] - za[0])
    p0 = za[1] + t * (zb[1] - za[1])
    tau = za[2] + t * (zb[2] - za[2])
    st = _evaluate(problem, alg, u0, p0, tau, p_span, max_steps)
    m = u0.shape[0]
    if bool(st.accepted):
        u0, p0 = st.u, st.p
        uu, _, vh = np.linalg.svd(np.asarray(st.jac)[:, :-1])
        right, left = vh[-1], uu[:, -1]
    else:  # at a fold the tangent is the null vector
        right = left = tau[:m] / np.linalg.norm(tau[:m])
    u0, p0 = np.asarray(u0), np.asarray(p0)
    if kind == "fold":
        return _locate_fold_jit(problem, u0, p0, right, newton=newton)
    return _locate_bp_jit(problem, u0, p0, left, newton=newton)


def _refine_bracket(problem, alg, raw, i, col, p_span, max_steps, substeps=8):
    """Re-walk the branch from point `i` with `substeps`-times shorter steps until the test
    function `col` changes sign; returns the new, tighter bracket (or None)."""
    brackets = _walk_brackets(problem, alg, raw, i, col, p_span, max_steps,
                              raw.ds[i] / substeps, 6 * substeps)
    return brackets[0] if brackets else None


def _walk_brackets(problem, alg, raw, i, col, p_span, max_steps, ds, budget, count=1,
                   reach=np.inf):
    """Walk the branch from point `i` in steps of `ds` (held: the run's step rule would
    lengthen them) until the test function `col` has changed sign `count` times, `budget`
    steps were taken or the walk has gone `reach` (weighted chord length) from the point.
    Returns the brackets `((u, p, tau), (u, p, tau), g_a, g_b)` found, in order."""
    state = _evaluate(problem, alg, raw.u[i], raw.p[i], raw.tau[i], p_span, max_steps)
    if not bool(state.accepted):
        return []
    m = np.shape(raw.u[i])[0]
    w = _weights(alg, m)
    z0 = np.concatenate([np.asarray(raw.u[i]), np.asarray(raw.p[i]).reshape(1)])
    ds = jnp.asarray(np.float64(ds))
    brackets = []
    for _ in range(budget):
        prev = state
        if bool(state.accepted):
            state = eqx.tree_at(lambda s: s.ds, state, ds)  # else the halved step
        state = _step(problem, alg, state, p_span, max_steps)
        if bool(state.done) and not bool(state.accepted):
            break
        if not bool(state.accepted):
            continue
        if float(prev.tests[col]) * float(state.tests[col]) < 0:
            brackets.append(((prev.u, prev.p, prev.tau), (state.u, state.p, state.tau),
                             float(prev.tests[col]), float(state.tests[col])))
            if len(brackets) == count:
                break
        z = np.concatenate([np.asarray(state.u), np.asarray(state.p).reshape(1)])
        if np.sqrt(np.sum(w * (z - z0) ** 2)) > reach or bool(state.done):
            break
    return brackets


def _hidden_fold_pairs(raw, alg, k):
    """The steps `i -> i + 1` that may have passed two folds unseen (the tangent's `p`
    component has one sign at both ends): the cubic Hermite interpolant of the branch
    (through both points, with their tangents, over the weighted chord length `h`) turns
    twice in `p` inside the step. The pair is certain where `p` moved against both
    tangents (the branch between them must have turned twice: coach's hunting branch
    stepped over a pair of folds 0.2 m/s apart at 153.5 m/s), suspected otherwise (a dip
    that came back within the step; only a walk through it tells).

    Returns `{i: (s, z, h, certain)}`: `s` the two arclengths along the step at which the
    interpolant turns, `z` its points `(u, p)` there (the folds' estimates)."""
    out = {}
    if k < 2:
        return out
    m = raw.u.shape[1]
    w = _weights(alg, m)
    for i in range(k - 1):
        za = np.concatenate([np.asarray(raw.u[i]), np.asarray(raw.p[i]).reshape(1)])
        zb = np.concatenate([np.asarray(raw.u[i + 1]), np.asarray(raw.p[i + 1]).reshape(1)])
        ta, tb = np.asarray(raw.tau[i], dtype=float), np.asarray(raw.tau[i + 1], dtype=float)
        m0, m1, dp = ta[m], tb[m], zb[m] - za[m]
        if not (np.all(np.isfinite(za)) and np.all(np.isfinite(zb)) and np.isfinite(m0)
                and np.isfinite(m1) and m0 * m1 > 0):
            continue
        h = float(np.sqrt(np.sum(w * (zb - za) ** 2)))
        if not h > 0:
            continue
        # The Hermite cubic z(s) = za + ta s + c2 s^2 + c3 s^3 on [0, h]: in p its slope is
        # m0 at 0, m1 at h and dp / h on average (against both: it vanishes twice inside).
        c2 = (3 * (zb - za) / h - 2 * ta - tb) / h
        c3 = (ta + tb - 2 * (zb - za) / h) / h**2
        roots = np.roots([3 * c3[m], 2 * c2[m], m0])
        roots = np.sort(np.real(roots[np.abs(np.imag(roots)) <= 1e-12 * h]))
        roots = roots[(roots > 0) & (roots < h)]
        if roots.size != 2 or not roots[1] - roots[0] > 1e-9 * h:
            continue
        certain = bool(dp * m0 < 0 and abs(dp) > 1e-12 * (1 + abs(za[m])))
        out[i] = (roots, [za + ta * r + c2 * r**2 + c3 * r**3 for r in roots], h, certain)
    return out


def _hidden_fold(problem, raw, i, z, precision, result):
    """A fold of a hidden pair from its estimate `z = (u, p)`, not located."""
    y0, period = problem.cycle_point(z[:-1])
    mult = _critical_multiplier(np.asarray(raw.observed["multipliers"][i + 1]))
    return CycleSpecialPoint("fold", float(z[-1]), np.asarray(y0), float(period), i, mult,
                             False, float(precision), result=result)


def _step_bracket(raw, i, col):
    """The bracket `((u, p, tau), (u, p, tau), g_a, g_b)` of branch points `i`, `i + 1` on
    the test function `col` of `raw.tests`."""
    return ((raw.u[i], raw.p[i], raw.tau[i]), (raw.u[i + 1], raw.p[i + 1], raw.tau[i + 1]),
            float(raw.tests[i, col]), float(raw.tests[i + 1, col]))


def _bracket_point(bracket):
    """`(u, p)` interpolated linearly in the test function between a bracket's ends."""
    (ua, pa, _), (ub, pb, _), ga, gb = bracket
    t = ga / (ga - gb)
    za = np.concatenate([np.asarray(ua), np.asarray(pa).reshape(1)])
    zb = np.concatenate([np.asarray(ub), np.asarray(pb).reshape(1)])
    return za + t * (zb - za)


def _locate_hidden_pair(problem, alg, raw, i, pair, which, newton, n, p_span, max_steps,
                        fold_locator):
    """The two folds of a hidden pair (`_hidden_fold_pairs`) in the step after point `i`:
    those in `which` (0, 1: in their order along the branch) located from the brackets of
    a walk through the step in shorter steps (a third of the folds' estimated distance, at
    most an eighth of the step); the others, of a certain pair, reported at their
    estimates (`RESULTS.not_requested`). A suspected pair that the walk does not confirm
    (or that is not walked) is no pair."""
    roots, zs, h, certain = pair
    spread = max(abs(float(z[-1]) - float(raw.p[i])) for z in zs)
    brackets = []
    if which:
        ds = min(h / 8, (roots[1] - roots[0]) / 3) * np.sign(float(raw.ds[i]) or 1.0)
        brackets = _walk_brackets(problem, alg, raw, i, 0, p_span, max_steps, ds,
                                  budget=int(np.ceil(2 * h / abs(ds))) + 8, count=2,
                                  reach=2 * h)
        if len(brackets) != 2 and not certain:
            return []
    elif not certain:
        return []
    if len(brackets) == 2:  # the walk's brackets estimate better than the cubic
        zs = [_bracket_point(b) for b in brackets]
    out = []
    for j, z in enumerate(zs):
        if j not in which:
            out.append(_hidden_fold(problem, raw, i, z, spread, RESULTS.not_requested))
            continue
        sp = None
        if len(brackets) == 2:
            t0 = time.perf_counter()
            sp = _locate_one(problem, alg, raw, i, "fold", newton, n, p_span, max_steps,
                             fold_locator, bracket=brackets[j])
            LOCATE_TIMES.append(("fold", i, None if sp is None else sp.p,
                                 None if sp is None else sp.converged,
                                 time.perf_counter() - t0))
        out.append(sp if sp is not None
                   else _hidden_fold(problem, raw, i, z, spread, RESULTS.not_located))
    return out


def _inside(kind, p, bracket) -> bool:
    """A fold located from `bracket` (`((u, p, tau), (u, p, tau), g_a, g_b)`, `g` the
    tangent's `p` component) is the one it brackets: the branch turns there, so a fold
    where `g` goes from - to + is a minimum of `p`, below both ends (to the corrector's
    precision), one from + to - a maximum. A branch point is not checked."""
    if kind != "fold":
        return True
    pa, pb, ga = float(bracket[0][1]), float(bracket[1][1]), float(bracket[2])
    tol = 1e-8 * (1.0 + abs(p))
    return p <= min(pa, pb) + tol if ga < 0 else p >= max(pa, pb) - tol


def _critical_multiplier(mult):
    nontriv = _nontrivial(mult)
    return complex(nontriv[np.argmin(np.abs(nontriv - 1.0))]) if nontriv.size else np.nan


def _locate_fold_secant(problem, alg, raw, i, n, p_span, max_steps, strategy,
                        kind="fold", bracket=None):
    col = 0 if kind == "fold" else 1
    refine = bracket is None  # a bracket from a walk already is not walked again
    if refine:
        bracket = _step_bracket(raw, i, col)
    st, ok, precision, _ = _fold_secant(problem, alg, *bracket, p_span, max_steps, strategy,
                                        col)
    if not ok and refine:
        # A correction failed or did not settle (a sharp turn, e.g. at flange contact): walk
        # the bracket again with shorter steps and iterate from the tighter one.
        bracket = _refine_bracket(problem, alg, raw, i, col, p_span, max_steps)
        if bracket is not None:
            st2, ok2, precision2, _ = _fold_secant(problem, alg, *bracket, p_span, max_steps,
                                                   strategy, col)
            if st2 is not None and (ok2 or st is None):
                st, ok, precision = st2, ok2, precision2
    if st is None:
        return None
    u = np.asarray(st.u)
    if kind == "fold":
        v = np.asarray(st.tau)[:-1]  # at the fold the tangent is the null vector of G_u
    else:  # the left null vector of G_u, as Moore's system has it
        v = np.linalg.svd(np.asarray(st.jac)[:, :-1])[0][:, -1]
    y0, period = problem.cycle_point(u)
    return CycleSpecialPoint(kind, float(st.p), np.asarray(y0), float(period), i,
                             _critical_multiplier(np.asarray(st.observed["multipliers"])),
                             bool(ok), float(precision), v / np.linalg.norm(v))


# A multiplier test carries the error of the monodromy (the Jacobian flow's tolerance), so a
# period doubling or torus point is located to this relative precision in p, not to 1e-10.
_MULTIPLIER_RTOL = 1e-8


def _locate_multiplier_secant(problem, alg, raw, i, kind, test, n, p_span, max_steps,
                              strategy: FoldSecant):
    """A period doubling or torus bifurcation between branch points `i` and `i + 1`, by the
    Illinois iteration of `FoldSecant` along the branch (each iterate a corrector step of the
    run's compiled program) on the multiplier test: unlike a correction at fixed `p`, this
    goes through a fold next to the point, where cycles at fixed `p` are (near) singular."""
    def g(state):
        return test(np.asarray(state.observed["multipliers"]))[0]

    ga, _ = test(raw.observed["multipliers"][i])
    gb, _ = test(raw.observed["multipliers"][i + 1])
    if not (np.isfinite(ga) and np.isfinite(gb)) or ga * gb > 0:
        return None
    za = (raw.u[i], raw.p[i], raw.tau[i])
    zb = (raw.u[i + 1], raw.p[i + 1], raw.tau[i + 1])
    rule = FoldSecant(max_iter=strategy.max_iter, rtol=max(strategy.rtol, _MULTIPLIER_RTOL))
    st, ok, precision, _ = _fold_secant(problem, alg, za, zb, ga, gb, p_span, max_steps, rule,
                                        col=-1, test=g)
    if st is None:
        return None
    u = np.asarray(st.u)
    _, mult = test(np.asarray(st.observed["multipliers"]))
    y0, period = problem.cycle_point(u)
    return CycleSpecialPoint(kind, float(st.p), np.asarray(y0), float(period), i, mult, bool(ok),
                             float(precision))


def _locate_one(problem, alg, raw, i, kind, newton, n, p_span, max_steps,
                fold_locator=FoldNewton(), bracket=None):
    """The special point `kind` detected between branch points `i` and `i + 1`, or (a fold
    or branch point) in `bracket` (`((u, p, tau), (u, p, tau), g_a, g_b)`, from a walk)."""
    if kind in ("fold", "branch_point") and isinstance(fold_locator, FoldSecant):
        # A branch point too: Moore's system needs second derivatives as the fold system does.
        return _locate_fold_secant(problem, alg, raw, i, n, p_span, max_steps, fold_locator,
                                   kind, bracket=bracket)
    if kind in ("fold", "branch_point"):
        col = 0 if kind == "fold" else 1
        walked = bracket is not None
        if not walked:
            bracket = _step_bracket(raw, i, col)
        loc = _extended(problem, alg, kind, *bracket, newton, p_span, max_steps)
        ok = bool(loc.converged) and _inside(kind, float(loc.p), bracket)
        if not ok and not walked:
            # The bracket was too wide for Newton (a sharp turn, e.g. at flange contact), or
            # Newton went to another fold (the wiggle's second, tests/test_hidden_folds.py):
            # walk it again with shorter steps and locate from the tighter bracket.
            tighter = _refine_bracket(problem, alg, raw, i, col, p_span, max_steps)
            if tighter is not None:
                bracket = tighter
                loc = _extended(problem, alg, kind, *bracket, newton, p_span, max_steps)
                ok = bool(loc.converged) and _inside(kind, float(loc.p), bracket)
        u = np.asarray(loc.u)
        tau = np.asarray(bracket[0][2]) + np.asarray(bracket[1][2])
        at = _evaluate(problem, alg, loc.u, loc.p, tau, p_span, max_steps)
        mult = np.asarray(at.observed["multipliers"]) if bool(at.accepted) else np.full(
            n, complex("nan"))
        crit = _critical_multiplier(mult)
        y0, period = problem.cycle_point(u)
        return CycleSpecialPoint(kind, float(loc.p), np.asarray(y0), float(period), i, crit,
                                 ok, float(loc.precision), np.asarray(loc.extra))
    test = _pd_test if kind == "period_doubling" else _ns_test
    if isinstance(fold_locator, FoldSecant):
        return _locate_multiplier_secant(problem, alg, raw, i, kind, test, n, p_span,
                                         max_steps, fold_locator)
    out = _secant_locate(problem, raw, i, test, newton)
    if out is None:
        return None
    p_c, u_c, mult, ok, step = out
    u_c = np.asarray(u_c)
    y0, period = problem.cycle_point(u_c)
    return CycleSpecialPoint(kind, float(p_c), np.asarray(y0), float(period), i, mult, bool(ok),
                             float(step))


def continue_cycles(
    f: VectorField,
    start,
    params: Params,
    where: Lens,
    *,
    p_span,
    section: PoincareSection | None = None,
    flow: Flow | None = None,
    amplitude: float | None = None,
    ds: float = 0.1,
    ds_max: float = 1.0,
    max_steps: int = 100,
    direction: int | None = None,
    algorithm: PALC | None = None,
    u_scale: float | None = None,
    p_scale: float | None = None,
    events=_CYCLE_EVENTS,
    locate="all",
    fold_locator="auto",
    jacobian_flow="auto",
    jacobian_sparsity="auto",
    frozen_grid="auto",
    variational_scheme="stages",
    amplitude_thread="auto",
    method="shooting",
    callback=None,
    progress: bool = False,
    checkpoint=None,
    throw: bool = False,
) -> CycleBranch:
    """Follow a branch of limit cycles of `f(t, y, params)` in the parameter `where(params)`.

    **Arguments:**

    - `f`: autonomous vector field `f(t, y, params)`.
    - `start`: a `Cycle` (from `find_cycle`), or a Hopf `SpecialPoint` from
      `continue_equilibria` (branch switching: the first cycle is predicted from the critical
      eigenvector, the frequency and the first Lyapunov coefficient, on the side of the Hopf
      point where cycles exist).
    - `params`: PyTree of float64 arrays; the start parameter comes from `start` (Hopf) or
      from `params` (cycle).
    - `where`: a lens selecting the scalar continuation parameter.
    - `p_span`: `(p_min, p_max)`.
    - `section`: the Poincare section (default: the cycle's own, or through the equilibrium
      in its most oscillating component for a Hopf start).
    - `flow`: the `Flow` (default: the cycle's own, else `default_shooting_flow(n)`: Tsit5
      at rtol 1e-10, atol 1e-12); pass an implicit one,
      `Flow(rtol=1e-10, atol=1e-12)`, for stiff models).
    - `amplitude`: for a Hopf start, the size of the first predicted cycle: its point on
      the section is `u* + amplitude Re(q)`, `q` the critical eigenvector of unit 2-norm
      (so its max-norm distance from `u*` is at most `amplitude`). Default: the normal
      form's amplitude 1 % of `p_span` away from the Hopf point, capped at
      `0.01 * max(1, |u*|)` (the cap itself where the Hopf point has no Lyapunov
      coefficient); if that first cycle cannot be corrected, 10 and 100 times smaller ones
      are tried.
    - `ds`, `ds_max`, `max_steps`, `direction`, `algorithm`: as in `continue_equilibria`;
      `direction` defaults to away from the Hopf point, else to increasing `p`. The default
      algorithm's corrector converges at `rtol = atol = 1e-9`, or 1e-8 for more than 20
      states (`corrector_tolerance`: a large model's shooting residual can carry 1e-9 of
      integration noise).
    - `u_scale`, `p_scale`: arclength scaling (defaults: ten times the start cycle's
      amplitude, a tenth of `p_span`). From a Hopf point the amplitude is that of the first
      cycle tried (the nominal one), also when a smaller retry is the one that converges:
      the unit measures the branch ahead, not the retry (train-2 crawled towards a fold at
      93.5 m/s in steps of 0.004 in the unit of its retry, 7x smaller; `benchmarks/README.md`).
    - `events`: the special points to detect.
    - `locate`: which detected points are located: "all" (default), a tuple of kinds, or
      "lowest_fold" (only the fold of lowest `p`: a nonlinear critical speed, at the cost of
      one location). The others are reported bracketed, interpolated between the two branch
      points around them, with `result = RESULTS.not_requested` and `converged = False`.
      A step that passed a pair of folds unseen (the tangent's `p` component of one sign
      at both ends, while the step's cubic Hermite interpolant turns twice in `p`) is
      walked again in shorter steps where one of the pair is to be located, and the pair
      located from the walk's brackets; a pair that `p` moving against both tangents
      proves is reported at its estimates otherwise. A located fold is checked to turn
      the branch the way its bracket does (a minimum below both ends, a maximum above),
      else its bracket is walked again (`tests/test_hidden_folds.py`).
    - `fold_locator`: how folds of cycles are located: "secant" (`FoldSecant`: a secant
      iteration on the tangent's parameter component along the branch, each iterate one
      corrector step of the run's compiled program; first derivatives only), "newton"
      (`FoldNewton`: Newton on the fold system, second derivatives of the flow by nested
      forward mode), "auto" (the secant for more than 20 states, Newton below), or a
      `FoldSecant(max_iter, rtol)` / `FoldNewton()` instance. With the secant, branch
      points are located the same way, on the bordered determinant, instead of by Moore's
      system (which needs second derivatives too).
    - `jacobian_flow`: the `Flow` of the corrector's Jacobians (monodromies), see
      `CycleProblem`: "auto" (for more than 20 states, `flow` with `rtol` and `atol` 100x
      looser but `rtol` no looser than 1e-8, which takes about 2.5x fewer steps with Tsit5
      from the default 1e-10; else `flow` itself), `None`
      (`flow`) or a `Flow`. The points of the branch satisfy the residual at `flow`'s
      accuracy either way; the multipliers are as accurate as this flow.
    - `jacobian_sparsity`: how the corrector's Jacobians are computed, see `CycleProblem`:
      "auto" (default: for more than 20 states with an explicit Runge-Kutta flow, the
      sparsity of `df/dy` is detected from Jacobians at states around the start,
      `detect_sparsity`, and the variational equations with coloured Jacobians are used
      when their `num_colors + 1` linearisations per stage are fewer than half the dense
      path's `n + 2`; else `jax.jacfwd` through the solve), `None` (always `jacfwd`) or a
      `JacobianSparsity`.
    - `frozen_grid`: freeze the flow's step sequence within each corrector solve
      (`CycleProblem(frozen_grid=True)`): `True`, `False` or "auto" (default: for more
      than 20 states). An adaptive integration's residual moves by the flow's error when
      a round-off perturbation changes its steps, which on large models in flange
      contact reaches the corrector's tolerance (the corrector then converges by chance
      and the step length collapses); on a frozen grid the residual is smooth and Newton
      converges to round-off. Shooting only. With the coloured Jacobians and a
      `jacobian_flow` of `flow`'s explicit solver at looser tolerances ("auto"), the
      Jacobians are integrated on that grid too, every `r`-th step kept
      (`CycleProblem.jacobian_stride`, `r = 2.5` for 100x with Tsit5): no rejected steps
      and no step control of their own (coach-3d in flange contact: 0.65x the adaptive
      Jacobian's time, benchmarks/README.md "v19"). The default corrector then iterates
      on the residual on that coarse grid first (`Chord(coarse=True)`: half the cost of a
      fine residual there) and corrects to the fine one in one or two iterations, the
      points keeping `flow`'s accuracy. A step whose strided grid's tangent map differs
      from the fine grid's (a stiff mode that holds the fine steps at the edge of the
      solver's stability region and grows on steps 2.5x longer: train-2 at its fold at
      94.46 m/s, where its multipliers had been spurious, up to 172.6) takes the whole
      grid instead (`CycleProblem.stride_tolerance`; the test costs three tangents of the
      flow a step, benchmarks/README.md "v27").
    - `variational_scheme`: how the coloured variational Jacobians integrate the
      sensitivity on the frozen grid (`CycleProblem.variational_scheme`): "stages"
      (default: the Jacobian flow's method at every stage, the exact derivative of the
      discrete flow map), "rk4" (the classical RK4 with the field's Jacobian at the step
      ends and midpoints: two linearisations a step instead of six with Tsit5) or "rk4x2"
      (two RK4 steps in each: four linearisations, 16x less truncation error). On
      coach-3d's strided grid "rk4" makes a Jacobian 2.3-2.6x cheaper, "rk4x2" 1.5-1.8x
      with a monodromy 2-2.5x more accurate than "stages"; coach-3d's whole branch took
      238 s (rk4, on the VM of the v25 runs, against 320 s) and 282 s (rk4x2, v26 VM,
      against 374 s) warm with the same `v_nlin` to 1e-9 m/s; but train-2's run stalled
      with either at its fold at 94.46 m/s, next to its branch point (v26: the strided
      grid was unstable there; with its check, v27, rk4x2 passes), and neither is the
      default yet (benchmarks/README.md, "v25", "v26", "v27").
    - `amplitude_thread`: integrate the amplitude of each accepted orbit (the `amplitude` of
      the branch, one period of the orbit) on a second thread while the run goes on
      (`True`), or in the run's step (`False`); "auto" (default): `True` where the process
      may run on more than one CPU. Shooting only; the two agree to the flow's tolerance
      (the thread's integration takes the flow's own steps, the step's the frozen grid).
    - `method`: the discretisation of the cycles: "shooting" (default: single shooting on
      the section with `flow`, Schupp's method) or "collocation" (`Collocation()`: Radau
      IIA collocation on a fixed mesh of 16 intervals of degree 6, `CollocationProblem`),
      or a `Collocation(intervals, degree)`. Collocation costs no integration and does not
      care how stiff the problem is, but its dense linear algebra grows as `(N m n)^3`:
      the choice for small stiff problems (on the exact stiff problem, 3 states, it is
      many times faster than shooting with an implicit flow, with the fast multiplier at
      round-off); its accuracy is the mesh's (order `2 m - 1`), not `flow`'s, and
      `jacobian_flow` / `jacobian_sparsity` do not apply. `flow` still integrates a start
      `Cycle` onto the mesh, and is the branch's `flow`.
    - `callback`, `progress`, `checkpoint`: as in `continue_equilibria` (a checkpointed run
      resumes where it stopped).
    - `throw`: raise `RuntimeError` if the run ended abnormally (minimum step, NaN) instead
      of returning the branch with that `result`.

    **Returns:** a `CycleBranch`. A shooting run whose corrector stalls on the residual's
    integration noise (at least 3 of 5 steps failed below `ds_max / 64`, and the noise
    measured there exceeds the corrector's `atol`) ends with
    `RESULTS.noise_floor` instead of spending its remaining steps.

    **Raises:** `ValueError` for bad input or when the start cannot be corrected to a cycle
    (for example a guess that collapses onto the equilibrium).
    """
    check_float64("continue_cycles")
    check_finite_tree(params, "params")
    p_span = np.asarray(p_span, dtype=float)
    if p_span.shape != (2,) or p_span[0] >= p_span[1]:
        raise ValueError(f"p_span must be (p_min, p_max) with p_min < p_max, got {p_span}")
    check_lens(params, where)
    scheme = method_for(method)
    if not (isinstance(locate, str) and locate in ("all", "lowest_fold")) and not (
            isinstance(locate, tuple) and all(k in _CYCLE_EVENTS for k in locate)):
        raise ValueError(f'locate must be "all", "lowest_fold" or a tuple of kinds from '
                         f"{_CYCLE_EVENTS}, got {locate!r}")
    if not isinstance(start, (Cycle, SpecialPoint)):
        raise ValueError(f"start must be a Cycle or a Hopf SpecialPoint, got {type(start)}")
    user_algorithm = algorithm
    n_states = int(np.shape(start.y0 if isinstance(start, Cycle) else start.y)[0])
    if flow is None:
        # Explicit by default: shooting integrates one period many times, and Tsit5 costs
        # ~100x less per step than Kvaerno5 here; pass `flow=rj.Flow()` for stiff models.
        flow = default_shooting_flow(n_states) if not isinstance(start, Cycle) else start.flow
    fold_locator = fold_locator_for(fold_locator, n_states)
    jacobian_flow = jacobian_flow_for(jacobian_flow, flow, n_states)
    if frozen_grid == "auto":
        frozen_grid = n_states > 20
    if amplitude_thread == "auto":
        amplitude_thread = _spare_cpu()
    if not isinstance(amplitude_thread, bool):
        raise ValueError(f'amplitude_thread must be True, False or "auto", got '
                         f"{amplitude_thread!r}")
    if not isinstance(frozen_grid, bool):
        raise ValueError(f'frozen_grid must be True, False or "auto", got {frozen_grid!r}')
    stride = jacobian_stride_for(flow, jacobian_flow) if frozen_grid else None
    if variational_scheme not in VARIATIONAL_SCHEMES:
        raise ValueError(f"variational_scheme must be one of {VARIATIONAL_SCHEMES}, got "
                         f"{variational_scheme!r}")
    sparsity_cache = []

    def sparsity(s0, p0):
        if not sparsity_cache:
            base = [np.asarray(s0, dtype=float)]
            if isinstance(start, SpecialPoint):
                y_eq = np.asarray(start.y, dtype=float)
                base += [y_eq, 2 * base[0] - y_eq, 2 * y_eq - base[0]]
            par = eqx.tree_at(where, params, jnp.asarray(np.float64(p0)))
            jflow = flow if jacobian_flow is None else jacobian_flow
            sparsity_cache.append(sparsity_for(jacobian_sparsity, jflow, f, par,
                                               _sample_states(base), n_states))
        return sparsity_cache[0]

    def attempt(amplitude, scale_amplitude=None):
        if isinstance(start, Cycle):
            s0, t0 = start.y0, start.period
            sec = start.section if section is None else section
            p0 = float(where(params))
            side = 1 if direction is None else direction
            amp0 = float(np.max(np.asarray(start.amplitude)))
            nominal, tangent, q = amp0, None, None
            if not (p_span[0] <= p0 <= p_span[1]):
                raise ValueError(f"the start parameter {p0} lies outside p_span {tuple(p_span)}")
        else:
            s0, t0, p0, hop_section, side, tangent, nominal, q = _hopf_start(
                f, start, params, where, p_span, amplitude)
            sec = hop_section if section is None else section
            side = side if direction is None else direction
            amp0 = float(np.max(np.abs(np.asarray(s0) - np.asarray(start.y)))) or 1.0
        if scale_amplitude is not None:
            amp0 = scale_amplitude
        sec.check_index(int(np.shape(s0)[0]))
        u0 = jnp.asarray(np.concatenate([np.asarray(s0, dtype=float),
                                         np.asarray(t0, dtype=float).reshape(1)]))
        par = eqx.tree_at(where, params, jnp.asarray(np.float64(p0)))
        # The arclength's state part sums over the unknowns: `N m` points of the orbit for
        # collocation against one for shooting, so its default scale grows by sqrt(N m).
        points = 1.0
        if scheme is None:
            problem = CycleProblem(f, par, StableLens(where), sec, flow,
                                   jacobian_flow=jacobian_flow,
                                   jacobian_sparsity=sparsity(s0, p0),
                                   frozen_grid=frozen_grid, jacobian_stride=stride,
                                   variational_scheme=variational_scheme)
        else:
            problem = CollocationProblem(f, par, StableLens(where), sec, n_states, scheme)
            u_coll, tangent = _collocation_start(f, start, par, where, scheme, s0, t0, q,
                                                 nominal)
            u0 = jnp.asarray(u_coll)
            points = float(scheme.intervals * scheme.degree)
        alg = user_algorithm
        if alg is None:
            tol = corrector_tolerance(n_states)
            alg = PALC(
                corrector=optx.Newton(rtol=tol, atol=tol),
                stepsize=NewtonCountStepSize(ds=ds, ds_min=1e-6 * ds, ds_max=ds_max),
                u_scale=u_scale if u_scale is not None
                else 10.0 * max(amp0, 1e-12) * np.sqrt(points),
                p_scale=p_scale if p_scale is not None else float(p_span[1] - p_span[0]) / 10,
            )
        worker = None
        if scheme is None and amplitude_thread:
            problem = dataclasses.replace(problem, observe_amplitude=False)
            watch = worker = _AmplitudeWorker(problem, callback)
        else:
            watch = callback
        if scheme is None and not frozen_grid:
            watch = _NoiseWatch(problem, alg, float(alg.stepsize.ds_max)
                                if hasattr(alg.stepsize, "ds_max") else ds_max, watch)
        try:
            raw = run_continuation(problem, alg, u0, jnp.asarray(np.float64(p0)),
                                   p_span=p_span, max_steps=max_steps, direction=side,
                                   callback=watch, progress=progress, tangent=tangent,
                                   checkpoint=checkpoint)
        except BaseException:
            if worker is not None:
                worker.close()
            raise
        if worker is not None:
            raw = worker.fill(raw, int(raw.num_points))
        if isinstance(watch, _NoiseWatch) and watch.stopped:
            raw = eqx.tree_at(lambda r: r.result, raw, RESULTS.noise_floor)
        return raw, problem, alg, sec, u0, p0, nominal, amp0

    raw, problem, algorithm, section, u0, p0, nominal, amp_first = attempt(amplitude)
    if int(raw.num_points) == 0 and isinstance(start, SpecialPoint) and amplitude is None:
        # The default first cycle may lie where the normal form no longer holds (no
        # Lyapunov coefficient, or an early flange contact): try smaller ones, in the
        # arclength unit of the first.
        for factor in (0.1, 0.01):
            raw, problem, algorithm, section, u0, p0, _, _ = attempt(factor * nominal,
                                                                   amp_first)
            if int(raw.num_points) > 0:
                break
    k = int(raw.num_points)
    if k == 0:
        raise ValueError(
            f"could not correct the start to a cycle at p = {p0}: Newton on the shooting "
            "residual did not converge (try a smaller `amplitude`, another `section`, or a "
            "tighter `flow`)"
        )
    raw = _fill_amplitudes(problem, raw, k)
    amp = np.asarray(raw.observed["amplitude"][:k])
    if np.all(np.max(amp, axis=1) < 1e-9):
        raise ValueError("the branch collapsed onto the equilibrium (zero amplitude)")
    n_unst, special = _finalize(problem, algorithm, raw, tuple(events),
                                optx.Newton(rtol=1e-11, atol=1e-11), jnp.asarray(p_span),
                                max_steps, fold_locator, locate)
    raise_if(throw, raw.result, "continue_cycles: the run ended abnormally", ok=_STOPPED_OK)
    if scheme is None:
        y0s = raw.u[:k, :-1]
    else:
        y0s = raw.u[:k, :-1].reshape((k,) + problem.shape)[:, -1, -1]
    return CycleBranch(
        p=raw.p[:k],
        period=raw.u[:k, -1],
        y0=y0s,
        amplitude=raw.observed["amplitude"][:k],
        multipliers=raw.observed["multipliers"][:k],
        stable=jnp.asarray(n_unst == 0),
        n_unstable=jnp.asarray(n_unst),
        newton_iterations=raw.num_newton[:k],
        num_points=raw.num_points,
        num_steps=raw.num_steps,
        result=raw.result,
        special_points=special,
        section=section,
        flow=flow,
        jacobian_sparsity=getattr(problem, "jacobian_sparsity", None),
        scheme=scheme,
    )

