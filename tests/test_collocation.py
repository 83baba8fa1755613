"""Cycles by Radau IIA collocation (`continue_cycles(method="collocation")`), against the
exact cycles, their exact multipliers, the Radau IIA tableau of Hairer & Wanner and shooting."""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest
from helpers import (
    hopf_cartesian,
    roessler_field,
    roessler_params,
    stiff_cycle,
    stiff_hopf_field,
    subcritical_cycle,
    subcritical_params,
)
from test_cycle_continuation import _hopf, mu_lens, two_oscillators
from test_cycle_continuation import nontrivial as _nontrivial

import railjax as rj
from railjax.continuation._newton import newton
from railjax.continuation._problem import AbstractContinuationProblem
from railjax.periodic._collocation import collocation_guess

# -- the tableau ----------------------------------------------------------------------------


def test_radau_tableau_is_hairer_wanners():
    # Hairer & Wanner II, Table IV.5.5/5.6: the 2- and 3-stage Radau IIA methods.
    c, a = rj.periodic.radau_tableau(2)
    np.testing.assert_allclose(c, [1 / 3, 1.0], atol=1e-15)
    np.testing.assert_allclose(a, [[5 / 12, -1 / 12], [3 / 4, 1 / 4]], atol=1e-15)
    s6 = np.sqrt(6.0)
    c, a = rj.periodic.radau_tableau(3)
    np.testing.assert_allclose(c, [(4 - s6) / 10, (4 + s6) / 10, 1.0], atol=1e-15)
    np.testing.assert_allclose(a[2], [(16 - s6) / 36, (16 + s6) / 36, 1 / 9], atol=1e-15)
    np.testing.assert_allclose(a[0], [(88 - 7 * s6) / 360, (296 - 169 * s6) / 1800,
                                      (-2 + 3 * s6) / 225], atol=1e-15)
    for m in range(1, 9):
        c, a = rj.periodic.radau_tableau(m)
        q = np.arange(1, m + 1)
        # C(m): the stage equations integrate polynomials of degree < m exactly ...
        np.testing.assert_allclose(a @ c[:, None] ** (q - 1), c[:, None] ** q / q, atol=1e-13)
        # ... and the weights (last row) are a quadrature of order 2m - 1.
        q = np.arange(1, 2 * m)
        np.testing.assert_allclose(a[-1] @ c[:, None] ** (q - 1), 1.0 / q, atol=1e-13)


# -- one cycle ------------------------------------------------------------------------------


def _stiff_problem(mu, scheme):
    return rj.CollocationProblem(stiff_hopf_field, subcritical_params(mu), mu_lens,
                                 rj.PoincareSection(index=1, value=0.0), 3, scheme)


def _exact_orbit(ex):
    r = ex["r"]

    def orbit(tau):
        th = 2 * np.pi * np.asarray(tau)
        return np.stack([r * np.cos(th), r * np.sin(th), np.full_like(th, r * r)], axis=1)

    return orbit


def _solve(problem, u0, mu):
    p = jnp.asarray(mu)
    sol = jax.jit(lambda u: newton(lambda v: problem.residual(v, p), u, rtol=1e-13,
                                   atol=1e-13, max_steps=20))(jnp.asarray(u0))
    assert bool(sol.converged)
    return sol.value


@pytest.mark.parametrize("branch", ["stable", "unstable"])
def test_stiff_cycle_and_multipliers(branch):
    # The default mesh on the exact stiff cycle (z' = -1000 (z - r^2)) at mu = -0.5: the
    # circle, its period and both nontrivial multipliers, the fast one exp(-1000 T) ~ 0 at
    # round-off (Gauss collocation, AUTO-07p's, gives 0.078 there).
    mu = -0.5
    ex = stiff_cycle(mu, branch)
    scheme = rj.Collocation()
    problem = _stiff_problem(mu, scheme)
    u = _solve(problem, collocation_guess(_exact_orbit(ex), 1.1 * ex["period"], scheme), mu)
    y0, period = problem.cycle_point(u)
    assert abs(float(y0[0]) - ex["r"]) < 1e-11 and abs(float(y0[1])) < 1e-14
    assert abs(float(period) - ex["period"]) < 1e-11
    amp = np.asarray(problem.amplitude(u))
    np.testing.assert_allclose(amp, [ex["r"], ex["r"], ex["r"] ** 2], atol=1e-10)
    mult = np.asarray(problem.observe(u, jnp.asarray(mu), None)["multipliers"])
    nt = _nontrivial(mult)
    assert abs(mult[np.argmin(np.abs(mult - 1))] - 1) < 1e-11
    slow, fast = nt[np.argmax(np.abs(nt))], nt[np.argmin(np.abs(nt))]
    assert abs(slow - ex["slow_multiplier"]) < 1e-9 * max(1.0, ex["slow_multiplier"])
    assert abs(fast - ex["fast_multiplier"]) < 1e-12


def test_assembled_jacobian_is_the_residuals():
    scheme = rj.Collocation(5, 3)
    problem = _stiff_problem(-0.5, scheme)
    ex = stiff_cycle(-0.5, "stable")
    rng = np.random.default_rng(1)
    u = collocation_guess(_exact_orbit(ex), ex["period"], scheme)
    u = jnp.asarray(u + 0.05 * rng.standard_normal(u.shape))
    p = jnp.asarray(-0.4)
    g1, j1 = eqx.filter_jit(lambda pr, u, p: pr.residual_and_jacobian(u, p))(problem, u, p)
    g2, j2 = eqx.filter_jit(
        lambda pr, u, p: AbstractContinuationProblem.residual_and_jacobian(pr, u, p))(
        problem, u, p)
    assert j1.shape == (5 * 3 * 3 + 1, 5 * 3 * 3 + 2)
    np.testing.assert_allclose(np.asarray(g1), np.asarray(g2), atol=1e-14)
    np.testing.assert_allclose(np.asarray(j1), np.asarray(j2), atol=1e-12)


def test_mesh_points_converge_at_order_2m_minus_1():
    # Radau IIA with m stages is superconvergent of order 2m - 1 at the mesh points: the
    # radius of the degree-3 cycle falls ~32x per halving of the mesh.
    mu, ex = -0.5, stiff_cycle(-0.5, "stable")
    errs = []
    for intervals in (10, 20, 40):
        scheme = rj.Collocation(intervals, 3)
        problem = _stiff_problem(mu, scheme)
        u = _solve(problem, collocation_guess(_exact_orbit(ex), ex["period"], scheme), mu)
        errs.append(abs(float(problem.cycle_point(u)[0][0]) - ex["r"]))
    orders = np.log2(np.asarray(errs[:-1]) / np.asarray(errs[1:]))
    assert np.all((orders > 4.5) & (orders < 5.5)), orders


# -- branches -------------------------------------------------------------------------------


def _check_exact_branch(cb, exact, slow_key, rtol_mult=1e-9):
    r = np.asarray(cb.amplitude[:, 0])
    inside = 0
    for k, mu in enumerate(np.asarray(cb.p)):
        if not -1.0 < mu < 0.0:
            continue
        inside += 1
        ex = exact(mu, "unstable" if r[k] < 1 else "stable")
        assert abs(r[k] - ex["r"]) < 1e-9, (k, mu)
        assert abs(float(cb.period[k]) - ex["period"]) < 1e-10
        nt = _nontrivial(cb.multipliers[k])
        lead = nt[np.argmax(np.abs(nt))]
        assert abs(lead - ex[slow_key]) < rtol_mult * max(1.0, ex[slow_key])
        assert bool(cb.stable[k]) == (r[k] > 1)
    assert inside > 20


def test_stiff_branch_from_hopf_through_fold(tmp_path):
    params = subcritical_params(-0.5)
    h = _hopf(stiff_hopf_field, jnp.zeros(3), params)
    cb = rj.continue_cycles(stiff_hopf_field, h, params, mu_lens, p_span=(-1.2, 0.0),
                            max_steps=80, method="collocation")
    assert cb.result == rj.RESULTS.reached_p_max
    assert cb.scheme == rj.Collocation()
    _check_exact_branch(cb, stiff_cycle, "slow_multiplier")
    for k in range(int(cb.num_points)):  # the fast multiplier exp(-1000 T) = 0 in float64
        assert np.min(np.abs(_nontrivial(cb.multipliers[k]))) < 1e-12
    (fold,) = cb.fold_points()
    assert fold.converged and abs(fold.p + 1.0) < 1e-10
    assert abs(fold.period - 2 * np.pi / 1.1) < 1e-10
    assert abs(np.linalg.norm(fold.y0[:2]) - 1.0) < 1e-8
    # The branch saves and loads with its scheme.
    back = rj.io.load(rj.io.save(cb, tmp_path / "coll.npz"))
    assert back.scheme == cb.scheme
    np.testing.assert_array_equal(np.asarray(back.multipliers), np.asarray(cb.multipliers))


@pytest.mark.parametrize("fold_locator", [pytest.param("newton", marks=pytest.mark.slow),
                                          "secant"])
def test_branch_from_a_cycle_matches_shooting(fold_locator):
    # Start from a shot `Cycle`: the mesh comes from integrating it over its period. Both
    # fold locators, against the exact fold (mu = -1) and the shooting branch's points.
    params = subcritical_params(-0.5)
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-11, atol=1e-13)
    ex = subcritical_cycle(-0.5, "stable")
    cyc = rj.find_cycle(hopf_cartesian, jnp.array([ex["r"], 0.0]), params,
                        section=rj.PoincareSection(index=1), period_guess=ex["period"],
                        flow=flow)
    cb = rj.continue_cycles(hopf_cartesian, cyc, params, mu_lens, p_span=(-1.2, -0.05),
                            direction=-1, max_steps=60, method=rj.Collocation(16, 6),
                            fold_locator=fold_locator)
    _check_exact_branch(cb, subcritical_cycle, "multiplier", rtol_mult=1e-8)
    (fold,) = cb.fold_points()
    assert fold.converged and abs(fold.p + 1.0) < 1e-10
    # The shooting branch through the collocation points: same cycles to 1e-9.
    for k in range(0, int(cb.num_points), 7):
        par = eqx.tree_at(mu_lens, params, jnp.asarray(np.float64(cb.p[k])))
        shot = rj.find_cycle(hopf_cartesian, jnp.asarray(cb.y0[k]), par,
                             section=cb.section, period_guess=float(cb.period[k]), flow=flow,
                             transient=0.0)
        assert abs(float(shot.period) - float(cb.period[k])) < 1e-9
        np.testing.assert_allclose(np.asarray(shot.y0), np.asarray(cb.y0[k]), atol=1e-9)


def test_neimark_sacker_by_collocation():
    # The torus point of two_oscillators is at mu = 0 exactly, its pair exp(+-i w2 2 pi).
    params = {"mu": jnp.array(-0.2), "w2": jnp.array(np.sqrt(2.0))}
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    cyc = rj.find_cycle(two_oscillators, jnp.array([1.0, 0.0, 0.0, 0.0]), params,
                        section=rj.PoincareSection(index=1), period_guess=2 * np.pi, flow=flow)
    cb = rj.continue_cycles(two_oscillators, cyc, params, mu_lens, p_span=(-0.2, 0.2),
                            max_steps=30, p_scale=0.05, method="collocation")
    (ns,) = [s for s in cb.special_points if s.kind == "neimark_sacker"]
    assert ns.converged and abs(ns.p) < 1e-9
    assert abs(abs(ns.multiplier) - 1) < 1e-9
    angle = (np.sqrt(2) * 2 * np.pi) % (2 * np.pi)
    assert abs(abs(np.angle(ns.multiplier)) - angle) < 1e-8
    assert not any(s.kind == "period_doubling" for s in cb.special_points)


@pytest.mark.slow
def test_roessler_period_doubling_matches_shooting():
    # No closed form: the first period doubling of Roessler (a = b = 0.2) by collocation on
    # a fine mesh against the same by shooting at rtol 1e-11.
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-11, atol=1e-13)
    params = roessler_params(2.5)
    cyc = rj.find_cycle(roessler_field, jnp.array([1.0, 1.0, 0.0]), params, transient=200.0,
                        section=rj.PoincareSection(index=0, value=0.0, direction=-1),
                        flow=flow)
    runs = {}
    for method in ("shooting", rj.Collocation(40, 6)):
        cb = rj.continue_cycles(roessler_field, cyc, params, lambda p: p["c"],
                                p_span=(2.5, 3.2), flow=flow, max_steps=40, p_scale=0.1,
                                method=method)
        (pd,) = [s for s in cb.special_points if s.kind == "period_doubling"]
        assert pd.converged and abs(pd.multiplier + 1) < 1e-7
        runs[str(method)] = pd
    shot, coll = runs.values()
    assert abs(coll.p - shot.p) < 1e-7
    assert abs(coll.period - shot.period) < 1e-7


def test_collocation_bad_input():
    params = subcritical_params(-0.5)
    with pytest.raises(ValueError, match="method must be"):
        rj.continue_cycles(hopf_cartesian, None, params, mu_lens, p_span=(-1.2, 0.0),
                           method="multiple-shooting")
    with pytest.raises(ValueError, match="intervals"):
        rj.Collocation(intervals=1)
    with pytest.raises(ValueError, match="degree"):
        rj.Collocation(degree=0)


# -- the noise watch of shooting runs (a collocation residual has no integration noise) -----


class _NoisyLinear(rj.AbstractContinuationProblem):
    """`G(u, p) = A u - p b + eps sin(1e15 sum u)`: a residual with noise of size `eps`
    under perturbations of `u` at 1e-14, as an adaptive integration has."""

    eps: float

    def residual(self, u, p):
        a = jnp.asarray([[2.0, 1.0], [0.0, 3.0]])
        return a @ u - p * jnp.asarray([1.0, 1.0]) + self.eps * jnp.sin(1e15 * jnp.sum(u))


class _State(eqx.Module):
    u: jax.Array
    p: jax.Array
    jac: jax.Array
    tau: jax.Array
    ds: jax.Array
    accepted: jax.Array


@pytest.mark.parametrize("eps", [0.0, 1e-9, 1e-6])
def test_noise_watch_stops_only_a_noise_stalled_run(eps):
    from railjax.periodic._cycle_branch import _NoiseWatch

    alg = rj.PALC(corrector=optx.Newton(rtol=1e-8, atol=1e-8))
    jac = jnp.asarray([[2.0, 1.0, -1.0], [0.0, 3.0, -1.0]])
    tau = jnp.asarray([1.0, 1.0, 1.0]) / np.sqrt(3.0)

    def state(ok, ds):
        return _State(jnp.asarray([0.1, 0.2]), jnp.asarray(0.3), jac, tau, jnp.asarray(ds),
                      jnp.asarray(ok))

    watch = _NoiseWatch(_NoisyLinear(eps), alg, ds_max=1.0)
    # Accepted steps and a few failures at a long step: no measurement.
    assert not any(watch(state(ok, 0.5)) for ok in (True, True, False, False, False))
    assert watch.noise is None
    stop = [watch(state(False, 1e-3)) for _ in range(5)]
    # Stalled below ds_max / 64: measured once; |dF| ~ eps against atol = 1e-8.
    assert watch.noise is not None
    if eps == 0.0:
        assert watch.noise < 1e-6 and not any(stop)
    elif eps == 1e-9:
        assert 1e-3 < watch.noise < 1.0 and not any(stop)
    else:
        assert watch.noise > 10.0 and stop[0] and watch.stopped
