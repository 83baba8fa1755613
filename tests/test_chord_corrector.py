"""The chord corrector (`Chord`): one Jacobian per point, same branch as Newton's method."""

import diffrax as dfx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest
from helpers import fold_field, hopf_cartesian, subcritical_cycle, subcritical_params

import railjax as rj
from railjax.continuation import Chord, FullNewton
from railjax.continuation._newton import chord


def mu_lens(p):
    return p["mu"]


def test_default_rules():
    """`CycleProblem` asks for the chord, equilibria keep Newton's method."""
    cyc = rj.CycleProblem(hopf_cartesian, subcritical_params(), mu_lens)
    eq = rj.EquilibriumProblem(fold_field, {"mu": jnp.array(0.0)}, mu_lens)
    assert isinstance(rj.PALC().rule_for(cyc), Chord)
    assert isinstance(rj.PALC().rule_for(eq), FullNewton)
    assert isinstance(rj.PALC(jacobian_rule=FullNewton()).rule_for(cyc), FullNewton)
    with pytest.raises((ValueError, TypeError)):  # TypeError from the type-checking hook
        rj.PALC(jacobian_rule="chord")
    with pytest.raises(ValueError):
        Chord(max_contraction=1.5)


@pytest.mark.parametrize("broyden", [False, True])
def test_chord_iteration_flags(broyden):
    """Exact frozen Jacobian of a linear map: one step; a wrong-signed one diverges."""
    a = jnp.array([[2.0, 1.0], [0.5, 3.0]])
    b = jnp.array([1.0, -2.0])

    def fn(z):
        return a @ z - b

    kw = dict(rtol=1e-12, atol=1e-12, max_steps=10, max_contraction=0.5,
              weights=jnp.ones(2), broyden=broyden)
    sol = chord(fn, jnp.zeros(2), jax.scipy.linalg.lu_factor(a), **kw)
    assert bool(sol.converged) and not bool(sol.diverged)
    assert int(sol.num_steps) == 2  # the second iteration sees the zero residual
    np.testing.assert_allclose(sol.value, np.linalg.solve(a, b), atol=1e-14)
    bad = chord(fn, jnp.zeros(2), jax.scipy.linalg.lu_factor(-a), **kw)
    assert not bool(bad.converged) and bool(bad.diverged)
    # The step that doubled the residual is undone: back to the start.
    np.testing.assert_array_equal(bad.value, np.zeros(2))
    skipped = chord(fn, jnp.zeros(2), jax.scipy.linalg.lu_factor(a), skip=True, **kw)
    assert int(skipped.num_steps) == 0 and not bool(skipped.converged)


def test_refreshing_chord_counts():
    """The chord with a fresh Jacobian where it stalls, on a linear map: exact frozen
    Jacobian, one Jacobian (the closing one); wrong-signed or none, two (the refresh, whose
    Newton step is exact, and the closing one); a diverging Newton iteration stops."""
    from railjax.continuation._newton import refreshing_chord

    a = jnp.array([[2.0, 1.0], [0.5, 3.0]])
    b = jnp.array([1.0, -2.0])

    def fn(z):
        return a @ z - b

    def value_and_jac(z):
        return fn(z), a

    kw = dict(rtol=1e-12, atol=1e-12, max_steps=10, max_jacobians=5, max_contraction=0.5,
              weights=jnp.ones(2), max_growth=10.0, stall_ratio=0.5)
    exact = np.linalg.solve(a, b)
    for jac0, have, jacobians in [(a, True, 1), (-a, True, 2), (jnp.eye(2), False, 2)]:
        sol, n_res = refreshing_chord(fn, value_and_jac, jnp.zeros(2), jac0,
                                      have_jac0=jnp.asarray(have), **kw)
        assert bool(sol.converged) and not bool(sol.stopped)
        assert int(sol.num_steps) == jacobians
        np.testing.assert_allclose(sol.value, exact, atol=1e-14)
        np.testing.assert_array_equal(sol.jac, a)
    # The residual-only evaluations: with the exact Jacobian, the step and the zero
    # residual that passes the test; with the wrong one, also the step that diverged.
    assert int(refreshing_chord(fn, value_and_jac, jnp.zeros(2), a, have_jac0=True,
                                **kw)[1]) == 2
    assert int(refreshing_chord(fn, value_and_jac, jnp.zeros(2), -a, have_jac0=True,
                                **kw)[1]) == 3

    # Newton on atan(x) from x0 = 2 diverges (2 -> -3.54 -> 13.95); the chord step from
    # -3.54 with the Jacobian at 2 stalls (rate 1.17), so the second Jacobian is at -3.54,
    # and its Newton step (17.5) is 3.2x the first (5.54): with max_growth 3 it stops.
    def atan_vj(z):
        return jnp.arctan(z), jnp.diag(1.0 / (1.0 + z * z))

    sol, _ = refreshing_chord(jnp.arctan, atan_vj, jnp.asarray([2.0]), jnp.eye(1),
                              have_jac0=jnp.asarray(False),
                              **{**kw, "weights": jnp.ones(1), "max_growth": 3.0})
    assert not bool(sol.converged) and bool(sol.stopped)


def _subcritical_branch(rule, curvature=False):
    # The tangent predictor by default: the test compares the corrector rules, and the
    # curvature predictor changes the step lengths that the chord's Jacobian must reach
    # (on this branch 41 steps with 71 Jacobians and 205 residuals, against 44 steps with
    # 61 Jacobians and 301 residuals on the tangent predictor).
    params = subcritical_params(-0.5)
    eq = rj.continue_equilibria(hopf_cartesian, jnp.zeros(2), params, mu_lens,
                                p_span=(-0.5, 0.5), ds=0.07, ds_max=0.1)
    (h,) = eq.hopf_points()
    alg = rj.PALC(corrector=optx.Newton(rtol=1e-9, atol=1e-9),
                  stepsize=rj.NewtonCountStepSize(ds=0.1, ds_min=1e-7, ds_max=1.0),
                  u_scale=0.1, p_scale=0.118, jacobian_rule=rule, curvature=curvature)
    primal = []

    def count(state):
        if bool(state.accepted):
            primal.append(int(state.num_residual))

    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    cb = rj.continue_cycles(hopf_cartesian, h, params, mu_lens, p_span=(-1.2, -0.02),
                            flow=flow, max_steps=80, algorithm=alg, callback=count,
                            events=("fold",))
    return cb, np.asarray(primal)


def _check_exact(cb):
    assert cb.result == rj.RESULTS.reached_p_max
    r = np.asarray(cb.amplitude[:, 0])
    for k, mu in enumerate(np.asarray(cb.p)):
        exact = subcritical_cycle(mu, "unstable" if r[k] < 1 else "stable")
        assert abs(r[k] - exact["r"]) < 1e-8, (k, mu)
        assert abs(float(cb.period[k]) - exact["period"]) < 1e-8, (k, mu)
    (fold,) = cb.fold_points()
    assert fold.converged and abs(fold.p + 1.0) < 1e-8
    assert abs(np.hypot(*fold.y0[:2]) - 1.0) < 1e-6
    return fold


@pytest.mark.slow  # default-suite time (CI): run by `pytest -m slow`
def test_chord_matches_newton_on_exact_cycles():
    """Both rules land on the exact cycles and fold; the chord needs ~1 Jacobian a point."""
    chord_cb, chord_primal = _subcritical_branch(Chord())
    newton_cb, newton_primal = _subcritical_branch(FullNewton())
    f_chord = _check_exact(chord_cb)
    f_newton = _check_exact(newton_cb)
    assert abs(f_chord.p - f_newton.p) < 1e-9
    jac_chord = np.asarray(chord_cb.newton_iterations)[1:]  # [0]: the start, Newton's method
    jac_newton = np.asarray(newton_cb.newton_iterations)[1:]
    assert np.all(newton_primal == 0) and np.all(chord_primal[1:] > 0)
    assert np.mean(jac_chord) < 1.6 and np.median(jac_chord) == 1
    assert np.mean(jac_newton) > 2.5
    assert np.sum(jac_chord) < 0.5 * np.sum(jac_newton)
    # With the curvature predictor (PALC's default) the chord lands on them too.
    curved_cb, _ = _subcritical_branch(Chord(), curvature=True)
    assert abs(_check_exact(curved_cb).p - f_newton.p) < 1e-9


def _fold_field_branch(refresh):
    rule = Chord(broyden=False, max_iterations=4, max_contraction=0.3, refresh=refresh)
    alg = rj.PALC(stepsize=rj.NewtonCountStepSize(ds=0.2, ds_max=0.5), jacobian_rule=rule)
    states = []

    def keep(state):
        if bool(state.accepted):
            states.append((int(state.num_newton), int(state.num_residual)))

    br = rj.continue_equilibria(fold_field, jnp.array([-2.0]), {"mu": jnp.array(-1.0)},
                                mu_lens, p_span=(-1.0, 1.0), algorithm=alg, callback=keep)
    return br, states


def _check_fold_field(br):
    assert br.result == rj.RESULTS.reached_p_max
    res = br.p + br.y[:, 0] - br.y[:, 0] ** 3 / 3
    assert np.max(np.abs(res)) < 1e-9
    folds = br.fold_points()
    assert len(folds) == 2 and all(f.converged for f in folds)
    assert abs(folds[0].p - 2 / 3) < 1e-10 and abs(folds[1].p + 2 / 3) < 1e-10


def test_fallback_to_newton_converges():
    """A plain chord with a small budget on long steps: the fallback still gives exact folds."""
    br, states = _fold_field_branch(refresh=False)
    _check_fold_field(br)
    n_newton, n_res = np.array(states[1:]).T
    # Steps fell back to Newton's method (more than the one closing Jacobian), both when
    # the chord ran out of its 4 iterations and when it contracted too slowly.
    assert np.any((n_res == 4) & (n_newton >= 2))
    assert np.any((n_res < 4) & (n_newton >= 2))


def test_refreshed_chord_saves_jacobians():
    """The same stalling chord restarted once with a fresh Jacobian (`refresh=True`):
    the same exact folds, and fewer Jacobians than falling back to Newton's method."""
    br, states = _fold_field_branch(refresh=True)
    _check_fold_field(br)
    old, old_states = _fold_field_branch(refresh=False)
    n_newton, n_res = np.array(states[1:]).T
    # A refreshed step: the refresh and the closing Jacobian, residuals of both chords.
    assert np.any((n_newton == 2) & (n_res > 4))
    jac_new = sum(n for n, _ in states[1:]) / (len(states) - 1)
    jac_old = sum(n for n, _ in old_states[1:]) / (len(old_states) - 1)
    assert jac_new < jac_old


def test_newton_max_growth_stops_a_diverging_iteration():
    # Newton on atan(x) diverges from |x0| > 1.39 (x_{k+1} = x_k - (1 + x_k^2) atan(x_k)):
    # 2 -> -3.54 -> 13.95 -> -279: each step longer than the last by a factor > 3.
    from railjax.continuation._newton import newton

    def fn(z):
        return jnp.arctan(z)

    z0 = jnp.asarray([2.0])
    free = newton(fn, z0, rtol=1e-12, atol=1e-12, max_steps=6)
    guarded = newton(fn, z0, rtol=1e-12, atol=1e-12, max_steps=6, max_growth=3.0)
    assert not bool(free.converged) and int(free.num_steps) == 6
    assert not bool(guarded.converged)
    assert int(guarded.num_steps) == 2  # the second step (5.5 -> 17.5) grew by 3.2x
    assert abs(float(guarded.value[0]) - (2.0 - 5.0 * np.arctan(2.0))) < 1e-12
    # From a good start the guard changes nothing: quadratic convergence to 0.
    ok = newton(fn, jnp.asarray([0.5]), rtol=1e-12, atol=1e-12, max_steps=10, max_growth=3.0)
    assert bool(ok.converged) and abs(float(ok.value[0])) < 1e-12


def test_newton_stall_ratio_stops_an_iteration_without_progress():
    # A residual whose noise (1e-8) is far above the tolerance (1e-12), with its exact
    # Jacobian (1) supplied: Newton wanders within 1e-8 of the root and never converges.
    # The guard stops it at the first iteration k >= 2 in which neither the step nor the
    # residual fell below half the previous one (predicted here by the same recurrence in
    # numpy); from a far start on z^2 = 2 it changes nothing.
    from railjax.continuation._newton import newton

    def noisy(z):
        return z - 1.0 + 1e-8 * jnp.sin(1e12 * z)

    def value_and_jac(z):
        return noisy(z), jnp.ones((1, 1))

    z0 = jnp.asarray([1.0 + 3e-3])
    free = newton(noisy, z0, rtol=1e-12, atol=1e-12, max_steps=12,
                  value_and_jac=value_and_jac)
    guarded = newton(noisy, z0, rtol=1e-12, atol=1e-12, max_steps=12,
                     value_and_jac=value_and_jac, stall_ratio=0.5)
    assert not bool(free.converged) and int(free.num_steps) == 12 and not bool(free.stopped)
    z, steps, fs = 1.0 + 3e-3, [], []
    for _ in range(12):
        f = z - 1.0 + 1e-8 * np.sin(1e12 * z)
        steps.append(abs(f))
        fs.append(abs(f))
        z = z - f
    expected = next(k for k in range(2, 12)
                    if steps[k] > 0.5 * steps[k - 1] and fs[k] > 0.5 * fs[k - 1]) + 1
    assert expected < 12
    assert bool(guarded.stopped) and not bool(guarded.converged)
    assert int(guarded.num_steps) == expected

    def square(z):
        return z * z - 2.0

    far = jnp.asarray([10.0])
    a = newton(square, far, rtol=1e-14, atol=1e-14, max_steps=20)
    b = newton(square, far, rtol=1e-14, atol=1e-14, max_steps=20, stall_ratio=0.5)
    assert bool(b.converged) and not bool(b.stopped)
    assert int(a.num_steps) == int(b.num_steps)
    assert abs(float(b.value[0]) - np.sqrt(2.0)) < 1e-14
