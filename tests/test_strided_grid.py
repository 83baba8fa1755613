"""The strided Jacobian grid where an explicit method's steps are stability-limited.

`continue_cycles` integrates the corrector's Jacobians on every 2.5th step of the frozen
grid (`CycleProblem.jacobian_stride`). Where a stiff mode holds the fine Tsit5 steps at
the edge of the stability region, steps 2.5 times longer are outside it and the strided
map amplifies that mode at every step: `CycleProblem.freeze` must then keep the whole
grid. The model: the subcritical normal form, 20 driven decaying states and a stiff,
lightly damped oscillator driven by `x` (`a'' + 2 zeta omega a' + omega^2 a = x`,
`omega = 200`, `zeta = 0.05`): nothing feeds back into the planar problem, so the
monodromy is block triangular with the exact eigenvalues 1, `exp(T (4 r^2 - 4 r^4))`,
`exp(-(1 + k / 4) T)` and the oscillator's `exp((-zeta +- i sqrt(1 - zeta^2)) omega T)`.
"""

import diffrax as dfx
import jax.numpy as jnp
import numpy as np
from helpers import hopf_cartesian, subcritical_cycle, subcritical_params

import railjax as rj
from railjax.periodic import CycleProblem, PoincareSection
from railjax.periodic._shooting import coarser_grid

OMEGA, ZETA = 200.0, 0.05
RATES = 1.0 + np.arange(20) / 4.0
TIGHT = rj.Flow(dfx.Tsit5(), rtol=1e-12, atol=1e-14)
FLOW = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
SECTION = PoincareSection(index=1, value=0.0, direction=1)


def stiff_field(t, y, params, stiff=True):
    head = hopf_cartesian(t, y[:2], params)
    dz = -jnp.asarray(RATES) * y[2:22] + y[0] * y[1]
    omega = OMEGA if stiff else 2.0
    a, b = y[22], y[23]
    ddb = -omega**2 * a - 2 * ZETA * omega * b + y[0]
    return jnp.concatenate([head, dz, jnp.stack([b, ddb])])


def _cycle(field):
    ex = subcritical_cycle(-0.5, "stable")
    params = subcritical_params(-0.5)
    y = jnp.concatenate([jnp.asarray([ex["r"], 0.0]), jnp.zeros(22)])
    y = TIGHT.flow(field, y, params, 30 * ex["period"])
    cycle = rj.find_cycle(field, y, params, flow=TIGHT, section=SECTION,
                          period_guess=float(ex["period"]))
    return cycle, params


def _exact_moduli(mu, period, omega):
    r2 = 1.0 + np.sqrt(1.0 + mu)
    stiff = np.exp(-ZETA * omega * period)
    return np.sort(np.concatenate([[1.0, np.exp(period * (4 * r2 - 4 * r2 * r2))],
                                   np.exp(-RATES * period), [stiff, stiff]]))


def test_fine_steps_are_stability_limited_here():
    # The premise: the fine grid's steps sit at Tsit5's stability limit for the oscillator
    # (|h lambda| about 1.4, near the imaginary axis), not at the accuracy of the slow
    # orbit; the tangent map on every 2.5th step then grows where the fine one decays.
    cycle, params = _cycle(stiff_field)
    problem = CycleProblem(stiff_field, params, lambda q: q["mu"], SECTION, FLOW,
                           frozen_grid=True, jacobian_stride=2.5)
    u = jnp.concatenate([cycle.y0, cycle.period[None]])
    p = jnp.asarray(-0.5)
    grid = FLOW.step_grid(stiff_field, cycle.y0, params, cycle.period)
    steps = np.diff(np.asarray(grid)[: int(np.sum(np.asarray(grid) < 1.0)) + 1])
    h_lambda = np.median(steps) * float(cycle.period) * OMEGA
    assert 1.0 < h_lambda < 2.0
    assert not bool(problem.strided_grid_agrees(u, p, grid, coarser_grid(grid, 2.5)))
    # The same orbit with a slow oscillator (omega = 2): accuracy-limited steps, and the
    # strided grid agrees.
    slow = lambda t, y, q: stiff_field(t, y, q, stiff=False)  # noqa: E731
    cycle, params = _cycle(slow)
    problem = CycleProblem(slow, params, lambda q: q["mu"], SECTION, FLOW,
                           frozen_grid=True, jacobian_stride=2.5)
    u = jnp.concatenate([cycle.y0, cycle.period[None]])
    grid = FLOW.step_grid(slow, cycle.y0, params, cycle.period)
    assert bool(problem.strided_grid_agrees(u, p, grid, coarser_grid(grid, 2.5)))
    frozen = problem.freeze(u, p)
    np.testing.assert_array_equal(np.asarray(frozen.jacobian_grid),
                                  np.asarray(coarser_grid(frozen.grid, 2.5)))


def test_continue_cycles_keeps_the_whole_grid_where_the_strided_one_is_unstable():
    # With the strided grid this run's steps all failed (one point, the start); with the
    # whole grid kept the branch goes on, and every point's multipliers are the exact
    # ones (2e-12 off; the oscillator's are 1e-22 for the exact 5e-24), all stable.
    cycle, params = _cycle(stiff_field)
    cb = rj.continue_cycles(stiff_field, cycle, params, lambda q: q["mu"],
                            p_span=(-1.2, -0.2), flow=FLOW, max_steps=6, direction=-1,
                            events=())
    assert cb.jacobian_sparsity is not None  # the coloured Jacobians on a frozen grid
    k = int(cb.num_points)
    assert k == 7
    assert np.all(np.asarray(cb.stable[:k]))
    for i in range(k):
        exact = _exact_moduli(float(cb.p[i]), float(cb.period[i]), OMEGA)
        got = np.sort(np.abs(np.asarray(cb.multipliers[i])))
        np.testing.assert_allclose(got, exact, rtol=1e-8, atol=1e-10)
