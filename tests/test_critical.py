"""Critical speeds as differentiable functions: exact derivatives and finite differences."""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import wheelset_routh_hurwitz

import railjax as rj


def shifted_hopf(t, y, params):
    """g = mu + shift + a r^2 - q r^4, theta' = 1 + b r^2.

    Hopf at mu = -shift; fold of cycles where g = 0 = dg/d(r^2): r^2 = a / (2q),
    mu = -shift - a^2 / (4q).
    """
    x, v = y[0], y[1]
    r2 = x * x + v * v
    g = params["mu"] + params["shift"] + params["a"] * r2 - params["q"] * r2 * r2
    w = 1.0 + params["b"] * r2
    return jnp.stack([g * x - w * v, g * v + w * x])


PARAMS = {k: jnp.asarray(v) for k, v in
          dict(mu=-1.5, shift=0.1, a=2.0, q=1.0, b=0.1).items()}


@pytest.fixture(scope="module")
def exact_cs():
    problem = rj.ODEModel(shifted_hopf, PARAMS, lambda p: p["mu"], jnp.zeros(2))
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    return problem, rj.critical_speeds(problem, v_range=(-1.5, 0.4), flow=flow)


def test_critical_speeds_exact(exact_cs):
    _, cs = exact_cs
    assert abs(cs.v_lin - (-0.1)) < 1e-10
    assert abs(cs.v_nlin - (-0.1 - 1.0)) < 1e-8
    assert cs.hopf_type == "subcritical"
    assert abs(cs.hopf_frequency - 1 / (2 * np.pi)) < 1e-10
    assert abs(cs.fold_amplitude - 1.0) < 1e-6  # r at the fold = sqrt(a / 2q)


def test_unfinished_branch_gives_no_v_nlin(exact_cs):
    # Four cycle steps from the Hopf point at -0.1 do not reach the fold at -1.1: the branch
    # stops while still descending, so no v_nlin (not "no fold in v_range").
    problem, _ = exact_cs
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    cs = rj.critical_speeds(problem, v_range=(-1.5, 0.4), flow=flow, max_steps_cycles=4)
    assert cs.result == rj.RESULTS.cycles_unfinished and np.isnan(cs.v_nlin)
    assert cs.cycles.result == rj.RESULTS.max_steps_reached
    assert -1.1 < cs.diagnostics["v_nlin_at_most"] < -0.1
    assert abs(cs.v_lin + 0.1) < 1e-10


def three_folds(t, y, params):
    """g = mu + shift - k h(r^2), h(rho) = rho^4 / 4 - 7 rho^3 / 3 + 7 rho^2 - 8 rho.

    The cycles lie on mu = -shift + k h(rho), with h' = (rho - 1)(rho - 2)(rho - 4): from the
    Hopf point at mu = -shift the branch falls to a fold at rho = 1, rises to one at
    rho = 2 and falls to the lowest at rho = 4, mu = -shift - 16 k / 3, before it leaves.
    The radial Floquet exponent is -2 pi 2 rho k h'(rho): a small k keeps the unstable
    cycles' multipliers moderate (about 12 at most for k = 0.02).
    """
    x, v = y[0], y[1]
    rho = x * x + v * v
    h = rho**4 / 4 - 7 * rho**3 / 3 + 7 * rho**2 - 8 * rho
    g = params["mu"] + params["shift"] - params["k"] * h
    return jnp.stack([g * x - v, g * v + x])


def test_branch_stopped_after_a_fold_gives_no_v_nlin():
    # A branch that turned back up from a fold and stopped inside v_range has not shown
    # that it stays above that fold: here it falls again, to a lower one. Stopped on its
    # way up from the first fold (mu = -0.1 - 37 k / 12), critical_speeds must not report
    # that fold as v_nlin; the whole branch gives the lowest (mu = -0.1 - 16 k / 3).
    k = 0.02
    par = {name: jnp.asarray(v) for name, v in dict(mu=-1.5, shift=0.1, k=k).items()}
    problem = rj.ODEModel(three_folds, par, lambda p: p["mu"], jnp.zeros(2))
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    first, second, lowest = -0.1 - 37 * k / 12, -0.1 - 8 * k / 3, -0.1 - 16 * k / 3
    seen = []

    def stop_on_the_way_up(state):
        if bool(state.accepted):
            seen.append(float(state.p))
        return len(seen) > 2 and min(seen) < first + 1e-3 and seen[-1] > min(seen) + 2e-3

    cs = rj.critical_speeds(problem, v_range=(-1.5, 0.4), flow=flow,
                            callback=stop_on_the_way_up)
    assert seen[-1] < second  # stopped below the second fold (rho = 2)
    assert cs.result == rj.RESULTS.cycles_unfinished and np.isnan(cs.v_nlin)
    assert abs(cs.diagnostics["v_nlin_at_most"] - first) < 1e-8
    assert abs(cs.fold.p - first) < 1e-8
    whole = rj.critical_speeds(problem, v_range=(-1.5, 0.4), flow=flow)
    assert whole.result == rj.RESULTS.successful
    assert whole.cycles.result == rj.RESULTS.reached_p_max
    assert abs(whole.v_nlin - lowest) < 1e-8
    assert abs(whole.v_lin + 0.1) < 1e-10


def test_ends_lowest():
    # The rule behind `cycles_unfinished`: the branch's last point is its lowest, still
    # descending, and below the lowest located fold (train-2's branch at 60 steps: folds at
    # 94.138 and 94.147 m/s, then down to 93.61 m/s at the budget).
    from railjax.critical._analysis import _ends_lowest

    p = np.array([94.50, 94.30, 94.138, 94.147, 94.0, 93.61])
    assert _ends_lowest(p, 94.138)
    assert not _ends_lowest(p, 93.0)  # a fold below the end: that fold is v_nlin
    assert _ends_lowest(p[:2], np.nan)  # no fold yet, still descending
    assert not _ends_lowest(np.array([94.5, 90.0, 92.0]), 90.0)  # turned back up
    assert not _ends_lowest(np.array([94.5]), np.nan)


def test_direct_solves_and_derivatives_exact(exact_cs):
    problem, cs = exact_cs

    def v_lin(p):
        return rj.linear_critical_speed(problem, p, cs.hopf_guess)[0]

    def v_nlin(p):
        return rj.nonlinear_critical_speed(problem, p, cs.fold_guess)[0]

    assert abs(float(v_lin(PARAMS)) + 0.1) < 1e-10
    assert abs(float(v_nlin(PARAMS)) + 1.1) < 1e-9
    exact_lin = {"mu": 0.0, "shift": -1.0, "a": 0.0, "q": 0.0, "b": 0.0}
    exact_nlin = {"mu": 0.0, "shift": -1.0, "a": -1.0, "q": 1.0, "b": 0.0}  # -a/2q, a^2/4q^2
    g_lin = jax.grad(v_lin)(PARAMS)
    g_nlin = jax.grad(v_nlin)(PARAMS)
    j_nlin = jax.jacfwd(v_nlin)(PARAMS)
    for k in exact_nlin:
        assert abs(float(g_lin[k]) - exact_lin[k]) < 1e-6, k
        assert abs(float(g_nlin[k]) - exact_nlin[k]) < 1e-6, k
        assert abs(float(j_nlin[k]) - exact_nlin[k]) < 1e-6, k


@pytest.mark.slow  # default-suite time (CI): run by `pytest -m slow`
def test_vmap_of_direct_solve_equals_loop(exact_cs):
    problem, cs = exact_cs
    a_values = jnp.linspace(1.8, 2.1, 4)

    def v_nlin(a):
        return rj.nonlinear_critical_speed(problem, {**PARAMS, "a": a}, cs.fold_guess)[0]

    batch = jax.vmap(v_nlin)(a_values)
    loop = np.array([float(v_nlin(a)) for a in a_values])
    np.testing.assert_allclose(batch, loop, rtol=0, atol=1e-10)
    np.testing.assert_allclose(batch, -0.1 - np.asarray(a_values) ** 2 / 4, atol=1e-8)


@pytest.fixture(scope="module")
def wheelset():
    model = rj.vehicles.load("rjx-w1")
    cs = rj.critical_speeds(model, v_range=(20.0, 200.0), max_steps_cycles=60)
    return model, cs


@pytest.mark.slow
def test_wheelset_critical_speeds(wheelset):
    model, cs = wheelset
    v_rh, _ = wheelset_routh_hurwitz(model.params.vehicle)
    assert abs(cs.v_lin - v_rh) < 1e-7 * v_rh and cs.v_nlin <= cs.v_lin
    # The direct solves reproduce the continuation's numbers.
    v, _, ok = rj.linear_critical_speed(model, model.params, cs.hopf_guess)
    assert bool(ok) and abs(float(v) - cs.v_lin) < 1e-8
    v, _, ok = rj.nonlinear_critical_speed(model, model.params, cs.fold_guess)
    assert bool(ok) and abs(float(v) - cs.v_nlin) < 1e-6


def _fd(fn, params, where, rel=1e-4):
    x = float(where(params))
    h = rel * abs(x)
    up = fn(eqx.tree_at(where, params, jnp.asarray(x + h)))
    dn = fn(eqx.tree_at(where, params, jnp.asarray(x - h)))
    return (float(up) - float(dn)) / (2 * h)


@pytest.mark.slow
def test_wheelset_gradients_match_finite_differences(wheelset):
    model, cs = wheelset
    leaves = {
        path: leaf for path, leaf in jax.tree_util.tree_leaves_with_path(model.params)
    }
    names = [jax.tree_util.keystr(p) for p in leaves]
    k_psi = next(n for n in names if n.endswith("k_psi"))
    mu_n = next(n for n in names if n.endswith("mu_n"))

    def lens_for(name):
        path = next(p for p in leaves if jax.tree_util.keystr(p) == name)

        def lens(tree):
            node = tree
            for key in path:
                node = getattr(node, key.name) if hasattr(key, "name") else node[key.key]
            return node

        return lens

    def v_lin(p):
        return rj.linear_critical_speed(model, p, cs.hopf_guess)[0]

    def v_nlin(p):
        return rj.nonlinear_critical_speed(model, p, cs.fold_guess)[0]

    for fn, name in ((v_lin, k_psi), (v_nlin, mu_n)):
        lens = lens_for(name)
        grad = jax.grad(lambda x: fn(eqx.tree_at(lens, model.params, x)))(lens(model.params))
        fd = _fd(fn, model.params, lens)
        assert abs(float(grad) - fd) < 1e-4 * abs(fd), (name, float(grad), fd)


@pytest.mark.slow  # default-suite time (CI): run by `pytest -m slow`
def test_tune_reaches_the_analytic_optimum(exact_cs):
    problem, cs = exact_cs

    def objective(p):
        # Maximal when v_nlin = -1, i.e. a^2 / 4 = 0.9: a = sqrt(3.6).
        v = rj.nonlinear_critical_speed(problem, p, cs.fold_guess)[0]
        return -((v + 1.0) ** 2)

    res = rj.tune(problem, objective, where=(lambda p: p["a"],), bounds=((1.5, 2.5),),
                  recheck_range=(-1.5, 0.4),
                  recheck_kwargs={"flow": rj.Flow(cs.cycles.flow.solver, rtol=1e-10,
                                                  atol=1e-12)})
    assert abs(res.values[0] - np.sqrt(3.6)) < 1e-5
    assert res.objective > res.initial_objective and res.result == rj.RESULTS.successful
    # Re-checked by a full continuation at the optimum.
    assert abs(res.recheck.v_nlin - (-1.0)) < 1e-7


def test_structured_jacobians_equal_jacfwd(exact_cs):
    # The Hopf and fold-of-cycles Jacobians assembled from one forward pass over (u, p)
    # equal jacfwd of the whole extended residual, away from the root too.
    from railjax.critical._direct import _fold_z0, _hopf_z0
    from railjax.critical._systems import (
        _CycleFoldJacobian,
        _CycleFoldSystem,
        _HopfJacobian,
        _HopfSystem,
    )

    problem, cs = exact_cs
    where = problem.speed
    hopf = _HopfSystem(shifted_hopf, where, 0)
    z = _hopf_z0(hopf, cs.hopf_guess) + 0.03 * jnp.arange(8.0)
    params = {**PARAMS, "b": jnp.asarray(0.3)}
    r, jac = _HopfJacobian(hopf)(z, params)
    np.testing.assert_allclose(r, hopf(z, params), rtol=0, atol=1e-13)
    np.testing.assert_allclose(jac, jax.jacfwd(hopf)(z, params), rtol=0, atol=1e-12)
    fold = _CycleFoldSystem(shifted_hopf, where)
    g = cs.fold_guess
    z = _fold_z0(g) * (1.0 + 0.01 * jnp.arange(_fold_z0(g).size))
    bundle = (params, g.section, g.flow)
    r, jac = eqx.filter_jit(_CycleFoldJacobian(fold))(z, bundle)
    np.testing.assert_allclose(r, fold(z, bundle), rtol=0, atol=1e-12)
    np.testing.assert_allclose(jac, eqx.filter_jit(jax.jacfwd(fold))(z, bundle), rtol=0,
                               atol=1e-9)


@pytest.mark.slow  # default-suite time (CI): run by `pytest -m slow`
def test_warm_started_sweeps_equal_single_calls(exact_cs):
    # rj.sweep(carry=True) of the warm-started solves (one Newton solve from the grid
    # neighbour) gives the single-point functions' roots; both equal the exact critical speeds.
    problem, cs = exact_cs
    shifts = jnp.linspace(-0.1, 0.3, 3)
    a_values = jnp.linspace(1.8, 2.1, 3)
    b_values = jnp.linspace(0.05, 0.2, 3)
    lin = rj.sweep(rj.critical.warm_linear_critical_speed(problem, cs.hopf_guess), PARAMS,
                   (lambda p: p["shift"], lambda p: p["a"]), (shifts, a_values),
                   batch_size=3, carry=True)
    # (The fold system's stored guess reaches shifts of the Hopf point only nearby: the
    # v_nlin grid is over a and b.)
    nlin = rj.sweep(rj.critical.warm_nonlinear_critical_speed(problem, cs.fold_guess), PARAMS,
                    (lambda p: p["a"], lambda p: p["b"]), (a_values, b_values),
                    batch_size=3, carry=True)
    assert lin.ok.all() and nlin.ok.all()
    for i in range(3):
        for j in range(3):
            s, a, b = shifts[i], a_values[j], b_values[j]
            p = {**PARAMS, "shift": s, "a": a}
            v_lin = float(rj.linear_critical_speed(problem, p, cs.hopf_guess)[0])
            assert abs(float(lin.outputs[0][i, j]) - v_lin) < 1e-10
            assert abs(v_lin + float(s)) < 1e-10
            a, b = a_values[i], b_values[j]
            p = {**PARAMS, "a": a, "b": b}
            v_nlin = float(rj.nonlinear_critical_speed(problem, p, cs.fold_guess)[0])
            assert abs(float(nlin.outputs[0][i, j]) - v_nlin) < 1e-10
            assert abs(v_nlin - (-0.1 - float(a) ** 2 / 4)) < 1e-8


def _with_decoupled_state(t, y, params):
    # A decaying state first: the Hopf eigenvector has q[0] = 0 (component 0 cannot fix its
    # phase, the largest component can).
    return jnp.concatenate([-y[:1], shifted_hopf(t, y[1:], params)])


def test_linear_critical_speed_same_eagerly_jitted_and_vmapped():
    model = rj.ODEModel(_with_decoupled_state, PARAMS, lambda p: p["mu"], jnp.zeros(3))
    q = jnp.array([0.0, 1.0, -1j]) / jnp.sqrt(2.0)

    def guess(theta):  # the eigenvector guess in an arbitrary phase, slightly off
        return rj.critical.HopfGuess(jnp.full(3, 1e-3), jnp.asarray(-0.12), jnp.asarray(0.97),
                                     q * jnp.exp(1j * theta) + 1e-3, PARAMS)

    def solve(theta):
        return rj.linear_critical_speed(model, PARAMS, guess(theta))

    thetas = jnp.array([0.0, 0.7, 2.0, -2.5])
    eager = np.array([[float(x) for x in solve(t)] for t in thetas])
    jitted = np.array([[float(x) for x in jax.jit(solve)(t)] for t in thetas])
    vmapped = np.stack([np.asarray(x, dtype=float) for x in jax.vmap(solve)(thetas)], axis=1)
    # Hopf at mu = -shift = -0.1 with omega = 1 (the analytic values), every way.
    for out in (eager, jitted, vmapped):
        np.testing.assert_allclose(out[:, 0], -0.1, atol=1e-10)
        np.testing.assert_allclose(out[:, 1], 1.0, atol=1e-10)
        assert np.all(out[:, 2] == 1.0)
    np.testing.assert_allclose(jitted, eager, atol=1e-12)
    np.testing.assert_allclose(vmapped, eager, atol=1e-12)
