"""Flow: accuracy, step statistics, the fixed stage root finder, section crossings, failures."""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from helpers import hopf_cartesian, linear_field, stiff_hopf_field, subcritical_params

import railjax as rj
from railjax.periodic import PoincareSection, first_return, implicit_solver
from railjax.periodic._section import crossing_toward

# Jitted once per (flow, field, section) so repeated calls reuse one compiled program.
_return = eqx.filter_jit(first_return)
_toward = eqx.filter_jit(crossing_toward)

A_OSC = jnp.array([[-0.1, 1.0], [-1.0, -0.1]])


@pytest.mark.parametrize("solver", [dfx.Tsit5(), implicit_solver()], ids=["tsit5", "kv5"])
def test_flow_and_trajectory_match_expm(solver):
    flow = rj.Flow(solver, rtol=1e-10, atol=1e-12)
    y0 = jnp.array([1.0, 0.5])
    params = {"A": A_OSC}
    y1 = flow.flow(linear_field, y0, params, 7.0)
    exact = scipy.linalg.expm(np.asarray(A_OSC) * 7.0) @ np.asarray(y0)
    assert np.max(np.abs(np.asarray(y1) - exact)) < 1e-8
    ts = jnp.linspace(0.0, 7.0, 15)
    sol = flow.trajectory(linear_field, y0, params, ts)
    assert sol.ys.shape == (15, 2)
    assert np.allclose(np.asarray(sol.ys[-1]), np.asarray(y1), atol=1e-12)
    counts = rj.Flow.step_counts(sol)
    assert int(counts["num_steps"]) == int(counts["num_accepted"]) + int(counts["num_rejected"])
    assert int(counts["num_accepted"]) > 5


def test_flow_derivative_in_end_time_is_vector_field():
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    params = subcritical_params(-0.5)
    y0 = jnp.array([0.0, -1.2])
    d, y1 = jax.jit(
        jax.jacfwd(lambda t: (flow.flow(hopf_cartesian, y0, params, t),) * 2, has_aux=True)
    )(jnp.asarray(2.3))
    assert np.max(np.abs(np.asarray(d - hopf_cartesian(0.0, y1, params)))) < 1e-8


@pytest.mark.parametrize("solver", [dfx.Tsit5(), implicit_solver()], ids=["tsit5", "kv5"])
def test_frozen_step_grid(solver):
    # On its own step grid the flow is the adaptive flow, step for step; on a frozen grid a
    # linear field's flow map is linear in y0 (for any change of y0, however large), and
    # its derivative in T is the scaled steps' (d/dT of y on the grid T * tau), which
    # matches f(y(T)) to the flow's accuracy.
    flow = rj.Flow(solver, rtol=1e-8, atol=1e-10)
    params = {"A": A_OSC}
    y0 = jnp.array([1.0, 0.5])
    t1 = jnp.asarray(7.0, dtype=float)
    grid = jax.jit(lambda y, t: flow.step_grid(linear_field, y, params, t))(y0, t1)
    k = int(np.sum(np.asarray(grid) < 1.0))
    assert grid.shape == (flow.max_steps + 1,) and k > 5
    assert float(grid[0]) == 0.0 and float(grid[k]) == 1.0 and np.all(np.diff(grid[:k + 1]) > 0)
    on_grid = jax.jit(lambda y, t: flow.flow_on_grid(linear_field, y, params, t, grid))
    adaptive = jax.jit(lambda y, t: flow.flow(linear_field, y, params, t))
    # (The same steps up to the rounding of `T * (t_k / T)`.)
    assert np.max(np.abs(np.asarray(on_grid(y0, t1) - adaptive(y0, t1)))) < 1e-14
    exact = scipy.linalg.expm(np.asarray(A_OSC) * 7.0)
    assert np.max(np.abs(np.asarray(on_grid(y0, t1)) - exact @ np.asarray(y0))) < 1e-7
    jac = np.asarray(jax.jacfwd(on_grid)(y0, t1))
    big = jnp.array([-3.0, 40.0])
    linear = np.asarray(on_grid(y0 + big, t1) - on_grid(y0, t1)) - jac @ np.asarray(big)
    assert np.max(np.abs(linear)) < 1e-12
    dt = np.asarray(jax.jacfwd(on_grid, argnums=1)(y0, t1))
    assert np.max(np.abs(dt - np.asarray(A_OSC) @ np.asarray(on_grid(y0, t1)))) < 1e-6
    bad = jnp.full_like(grid, jnp.nan)
    assert np.all(np.isnan(np.asarray(flow.flow_on_grid(linear_field, y0, params, t1, bad))))


def _steps(solver, f, y0, params):
    flow = rj.Flow(solver, rtol=1e-8, atol=1e-10)
    sol = jax.jit(lambda y: flow.solve(f, y, params, 0.0, 20.0))(y0)
    assert dfx.is_successful(sol.result)
    return rj.Flow.step_counts(sol)


def test_stage_root_finder_fixes_rejections():
    """Kvaerno5 + StageChord: <= 1.3x Tsit5's steps (non-stiff), far fewer (stiff)."""
    params = subcritical_params(-0.5)
    y2 = jnp.array([1.2, 0.0])
    y3 = jnp.array([1.2, 0.0, 1.44])
    explicit = _steps(dfx.Tsit5(), hopf_cartesian, y2, params)
    fixed = _steps(implicit_solver(), hopf_cartesian, y2, params)
    assert int(fixed["num_steps"]) <= 1.3 * int(explicit["num_steps"])
    assert int(fixed["num_rejected"]) <= 0.25 * int(fixed["num_steps"])
    stiff_explicit = _steps(dfx.Tsit5(), stiff_hopf_field, y3, params)
    stiff_fixed = _steps(implicit_solver(), stiff_hopf_field, y3, params)
    assert int(stiff_fixed["num_steps"]) * 10 < int(stiff_explicit["num_steps"])


def test_crossing_time_and_first_return_from_the_section():
    # Harmonic oscillator x = cos t, v = -sin t: x decreases through 0 at pi/2, increases at
    # 3 pi/2, and a point on x = 0 returns after exactly 2 pi.
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    params = {"A": jnp.array([[0.0, 1.0], [-1.0, 0.0]])}
    # Arrays, not Python floats (static under filter_jit), so calls share compiled programs.
    T20, ZERO, ONE = jnp.asarray(20.0), jnp.zeros(()), jnp.ones(())
    up = PoincareSection(index=0, value=0.0, direction=1)
    # sign = -1 searches against the section's direction: one compiled program for both.
    c = _toward(flow, linear_field, jnp.array([1.0, 0.0]), params, up, -1.0 * ONE, T20, ZERO)
    assert bool(c.found) and abs(float(c.t) - np.pi / 2) < 1e-9
    c = _toward(flow, linear_field, jnp.array([1.0, 0.0]), params, up, ONE, T20, ZERO)
    assert bool(c.found) and abs(float(c.t) - 3 * np.pi / 2) < 1e-9
    # With a transient skipped: the first up-crossing after t = 10 is at 3 pi/2 + 2 pi.
    c = _toward(flow, linear_field, jnp.array([1.0, 0.0]), params, up, ONE, T20, jnp.asarray(10.0))
    assert bool(c.found) and abs(float(c.t) - 3.5 * np.pi) < 1e-9
    # Starting exactly on the section: a naive event fires at t ~ 1e-17; first_return must not.
    r = _return(flow, linear_field, jnp.array([0.0, 1.0]), params, up, T20)
    assert bool(r.found) and abs(float(r.t) - 2 * np.pi) < 1e-9
    assert np.max(np.abs(np.asarray(r.y) - np.array([0.0, 1.0]))) < 1e-8
    # A section never crossed.
    far = PoincareSection(index=0, value=jnp.asarray(5.0), direction=1)
    c = _toward(flow, linear_field, jnp.array([1.0, 0.0]), params, far, ONE, T20, ZERO)
    assert not bool(c.found)


def test_max_steps_is_nan_and_check_raises():
    flow = rj.Flow(dfx.Tsit5(), max_steps=5)
    params = {"A": A_OSC}
    y1 = flow.flow(linear_field, jnp.array([1.0, 0.0]), params, 50.0)
    assert bool(jnp.all(jnp.isnan(y1)))
    sol = flow.trajectory(linear_field, jnp.array([1.0, 0.0]), params, jnp.linspace(0, 50, 3))
    with pytest.raises(RuntimeError, match="maximum number of solver steps"):
        rj.Flow.check(sol)


def test_flow_validation():
    with pytest.raises(ValueError, match="rtol"):
        rj.Flow(rtol=0.0)
    with pytest.raises(ValueError, match="max_steps"):
        rj.Flow(max_steps=0)
    with pytest.raises(ValueError, match="direction"):
        PoincareSection(direction=0)
