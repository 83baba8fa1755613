"""find_cycle on problems with exact answers: periods, amplitudes, Floquet multipliers."""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
from helpers import (
    hopf_cartesian,
    roessler_field,
    roessler_params,
    stiff_cycle,
    stiff_hopf_field,
    subcritical_cycle,
    subcritical_params,
    supercritical_cycle,
    supercritical_params,
)

import railjax as rj
from railjax.periodic import shooting_residual

SECTION = rj.PoincareSection(index=0, value=0.0, direction=1)


def _guess(r, period, rel):
    # x = 0 crossed upwards (x' = -w v > 0) at v = -r.
    return jnp.array([0.0, -r * (1 + rel)]), period * (1 + rel)


@pytest.mark.parametrize("mu", [-0.2, -0.5, -0.8])
@pytest.mark.parametrize("branch", ["stable", "unstable"])
def test_subcritical_cycles(mu, branch):
    exact = subcritical_cycle(mu, branch)
    # Unstable cycles (multiplier up to ~400) have a small Newton basin in single shooting.
    y0, period = _guess(exact["r"], exact["period"], 0.03 if branch == "stable" else 1e-3)
    c = rj.find_cycle(
        hopf_cartesian, y0, subcritical_params(mu), section=SECTION, period_guess=period
    )
    assert abs(float(c.period) - exact["period"]) < 1e-6 * exact["period"]
    assert np.allclose(np.asarray(c.amplitude), exact["r"], rtol=1e-6)
    assert abs(float(c.y0[0])) < 1e-12 and abs(float(c.y0[1]) + exact["r"]) < 1e-6
    mu_f = np.asarray(c.multipliers)
    trivial = mu_f[np.argmin(abs(mu_f - 1))]
    other = mu_f[np.argmax(abs(mu_f - 1))]
    assert abs(trivial - 1) < 1e-6
    assert abs(other - exact["multiplier"]) < 1e-5 * max(1.0, exact["multiplier"])
    assert bool(c.stable) == (branch == "stable")
    assert np.all(np.diff(np.abs(mu_f)) <= 0)  # sorted by decreasing modulus
    assert int(c.num_newton_steps) <= 8
    assert float(c.residual_norm) < 1e-9


def test_newton_converges_quadratically():
    exact = subcritical_cycle(-0.5, "stable")
    params = subcritical_params(-0.5)
    flow = rj.Flow()
    fn = jax.jit(
        jax.jacfwd(lambda u: (shooting_residual(flow, hopf_cartesian, SECTION, u, params),) * 2,
                   has_aux=True)
    )
    y0, period = _guess(exact["r"], exact["period"], 0.05)
    u = jnp.concatenate([y0, period[None]])
    u_exact = np.array([0.0, -exact["r"], exact["period"]])
    errors = []
    for _ in range(6):
        jac, res = fn(u)
        u = u - jnp.linalg.solve(jac, res)
        errors.append(np.max(np.abs(np.asarray(u) - u_exact)))
    # Errors fall quadratically until the integration error (~1e-8 at rtol 1e-8) is reached.
    for e0, e1 in zip(errors[:-1], errors[1:]):
        if e0 > 1e-6:
            assert e1 < 5.0 * e0**2
    assert errors[-1] < 1e-7
    assert errors[2] < 1e-6  # three iterations from a 5% guess


@pytest.mark.parametrize("branch", ["stable", "unstable"])
def test_stiff_cycle_multipliers(branch):
    mu = -0.5
    exact = stiff_cycle(mu, branch)
    r = exact["r"]
    y0 = jnp.array([0.0, -r * 1.001, r * r])
    c = rj.find_cycle(
        stiff_hopf_field, y0, subcritical_params(mu), section=SECTION,
        period_guess=exact["period"] * 1.001,
    )
    assert abs(float(c.period) - exact["period"]) < 1e-6 * exact["period"]
    assert np.allclose(np.asarray(c.amplitude), [r, r, r * r], rtol=1e-6)
    mu_f = np.asarray(c.multipliers)
    assert np.max(np.abs(mu_f.imag)) < 1e-9
    mu_f = mu_f.real
    trivial = mu_f[np.argmin(abs(mu_f - 1))]
    assert abs(trivial - 1) < 1e-6
    slow = exact["slow_multiplier"]
    assert np.min(np.abs(mu_f - slow)) < 1e-5 * max(1.0, slow)
    # The fast multiplier is exp(-1000 T) ~ 0: the smallest must be ~0, not ~0.06.
    assert np.min(np.abs(mu_f)) < 1e-8
    assert bool(c.stable) == (branch == "stable")


def test_from_simulation_onto_stable_cycle():
    exact = subcritical_cycle(-0.5, "stable")
    # r0 = 0.8 lies outside the unstable cycle (r = 0.54), so it is attracted to r = 1.31.
    c = rj.find_cycle(
        hopf_cartesian, jnp.array([0.8, 0.0]), subcritical_params(-0.5), section=SECTION,
        transient=30.0,
    )
    assert abs(float(c.period) - exact["period"]) < 1e-6 * exact["period"]
    assert np.allclose(np.asarray(c.amplitude), exact["r"], rtol=1e-6)
    assert bool(c.stable)
    assert int(c.num_newton_steps) <= 4  # the simulation already lands on the cycle


def test_supercritical_stuart_landau():
    mu = 0.5
    exact = supercritical_cycle(mu)
    y0, period = _guess(exact["r"], exact["period"], 0.05)
    c = rj.find_cycle(
        hopf_cartesian, y0, supercritical_params(mu), section=SECTION, period_guess=period
    )
    assert abs(float(c.period) - exact["period"]) < 1e-6 * exact["period"]
    assert np.allclose(np.asarray(c.amplitude), exact["r"], rtol=1e-6)
    mu_f = np.sort(np.abs(np.asarray(c.multipliers)))
    assert abs(mu_f[1] - 1) < 1e-6
    assert abs(mu_f[0] - exact["multiplier"]) < 1e-6
    assert bool(c.stable)


def test_roessler_cycle_from_simulation_checked_by_scipy():
    params = roessler_params(2.5)
    c = rj.find_cycle(
        roessler_field, jnp.array([1.0, 1.0, 0.0]), params,
        section=rj.PoincareSection(index=0, value=0.0, direction=1), transient=200.0,
    )
    period = float(c.period)
    assert 5.0 < period < 7.0
    a, b, cc = 0.2, 0.2, 2.5

    def rhs(t, w):
        x, v, z = w[:3]
        s = w[3:].reshape(3, 3)
        jac = np.array([[0.0, -1.0, -1.0], [1.0, a, 0.0], [z, 0.0, x - cc]])
        return np.concatenate([[-v - z, x + a * v, b + z * (x - cc)], (jac @ s).ravel()])

    w0 = np.concatenate([np.asarray(c.y0), np.eye(3).ravel()])
    ref = scipy.integrate.solve_ivp(rhs, (0, period), w0, method="DOP853", rtol=1e-12, atol=1e-12)
    # Independent integrator: the orbit closes and the monodromy matches.
    assert np.max(np.abs(ref.y[:3, -1] - np.asarray(c.y0))) < 1e-6
    mono = ref.y[3:, -1].reshape(3, 3)
    assert np.max(np.abs(mono - np.asarray(c.monodromy))) < 1e-5
    ref_mu = np.sort_complex(np.linalg.eigvals(mono))
    assert np.allclose(np.sort_complex(np.asarray(c.multipliers)), ref_mu, atol=1e-5)
    mu_f = np.asarray(c.multipliers)
    assert abs(mu_f[np.argmin(abs(mu_f - 1))] - 1) < 1e-6
    assert bool(c.stable)


def test_cycle_problem_residual_and_observe():
    mu = -0.5
    exact = subcritical_cycle(mu, "unstable")
    params = subcritical_params(mu)
    y0, period = _guess(exact["r"], exact["period"], 1e-3)
    c = rj.find_cycle(hopf_cartesian, y0, params, section=SECTION, period_guess=period)
    problem = rj.CycleProblem(hopf_cartesian, params, lambda p: p["mu"], SECTION, rj.Flow())
    u = jnp.concatenate([c.y0, c.period[None]])

    @eqx.filter_jit
    def at(problem, u, p):
        def residual(v):
            r = problem.residual(v, p)
            return r, r

        jac, res = jax.jacfwd(residual, has_aux=True)(u)
        return res, jac, problem.observe(u, p, jac)

    res, jac, obs = at(problem, u, jnp.asarray(mu))
    assert res.shape == (3,) and jac.shape == (3, 3)
    assert float(jnp.max(jnp.abs(res))) < 1e-9
    assert np.allclose(np.asarray(obs["multipliers"]), np.asarray(c.multipliers), rtol=1e-6)
    assert abs(complex(obs["multipliers"][0]) - exact["multiplier"]) < 1e-5 * exact["multiplier"]
    assert float(obs["period"]) == float(c.period)
    assert np.allclose(np.asarray(obs["amplitude"]), exact["r"], rtol=1e-6)
    # The residual moves with p: the continuation parameter really enters.
    res2, _, _ = at(problem, u, jnp.asarray(mu + 0.01))
    assert float(jnp.max(jnp.abs(res2))) > 1e-4


def test_orbit_over_one_period():
    exact = subcritical_cycle(-0.5, "stable")
    y0, period = _guess(exact["r"], exact["period"], 0.01)
    c = rj.find_cycle(
        hopf_cartesian, y0, subcritical_params(-0.5), section=SECTION, period_guess=period
    )
    ts, ys = c.orbit(num=33)
    assert ts.shape == (33,) and ys.shape == (33, 2)
    assert abs(float(ts[-1]) - float(c.period)) < 1e-14
    radius = np.hypot(np.asarray(ys[:, 0]), np.asarray(ys[:, 1]))
    assert np.allclose(radius, exact["r"], rtol=1e-6)  # rtol 1e-8 accumulated over a period
    assert np.max(np.abs(np.asarray(ys[-1] - ys[0]))) < 1e-7
    # The polar angle advances by 2 pi over one period at a constant rate.
    angle = np.unwrap(np.arctan2(np.asarray(ys[:, 1]), np.asarray(ys[:, 0])))
    assert abs(angle[-1] - angle[0] - 2 * np.pi) < 1e-7


def test_amplitude_budget_and_its_fallback():
    # The branch points' amplitude integration runs on a capped step budget (its dense
    # output buffers are sized by the budget); an orbit that needs more steps gets NaN
    # there, and continue_cycles integrates that orbit again with the flow's own budget.
    from railjax.continuation._driver import RawBranch
    from railjax.periodic._cycle_branch import _fill_amplitudes

    mu = -0.5
    exact = subcritical_cycle(mu, "stable")
    params = subcritical_params(mu)
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    y0 = jnp.array([exact["r"], 0.0])
    period = jnp.asarray(exact["period"])
    full = rj.periodic.orbit_amplitude(flow, hopf_cartesian, y0, period, params)
    np.testing.assert_allclose(np.asarray(full), exact["r"], rtol=1e-9)
    capped = rj.periodic.orbit_amplitude(flow, hopf_cartesian, y0, period, params,
                                         max_steps=5)
    assert np.all(np.isnan(np.asarray(capped)))

    problem = rj.CycleProblem(hopf_cartesian, params, lambda p: p["mu"], SECTION, flow)
    u = jnp.concatenate([y0, period[None]])[None, :]
    nan2 = jnp.full((1, 2), jnp.nan)
    raw = RawBranch(u=u, p=jnp.array([mu]), tau=jnp.zeros((1, 4)),
                    observed={"amplitude": nan2, "multipliers": nan2 + 0j,
                              "period": period[None]},
                    tests=jnp.zeros((1, 2)), num_newton=jnp.zeros(1, jnp.int32),
                    ds=jnp.zeros(1), num_points=jnp.asarray(1), num_steps=jnp.asarray(1),
                    result=rj.RESULTS.successful)
    filled = _fill_amplitudes(problem, raw, 1)
    np.testing.assert_allclose(np.asarray(filled.observed["amplitude"][0]), exact["r"],
                               rtol=1e-9)
    # An orbit beyond the intermediate budget (4 x the cap) too: the flow's own budget.
    import railjax.periodic._cycle_branch as cycle_branch

    cap = cycle_branch.AMPLITUDE_MAX_STEPS
    try:
        cycle_branch.AMPLITUDE_MAX_STEPS = 2  # 8 steps: far too few for a period
        filled = _fill_amplitudes(problem, raw, 1)
    finally:
        cycle_branch.AMPLITUDE_MAX_STEPS = cap
    np.testing.assert_allclose(np.asarray(filled.observed["amplitude"][0]), exact["r"],
                               rtol=1e-9)
