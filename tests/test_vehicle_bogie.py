"""The Cooperrider-type bogie: energy without creep and damping, the linear Hopf speed, and
hunting versus decay in time simulation."""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize

import railjax as rj
import railjax.vehicles as rv

# Explicit and cheap to compile; the bogie is not stiff at these tolerances.
_TSIT5 = rj.periodic.Flow(dfx.Tsit5(), rtol=1e-7, atol=1e-10)


def _lead(model, speed):
    p = eqx.tree_at(model.speed, model.params, jnp.asarray(speed, dtype=float))
    jac = jax.jacfwd(model.vector_field, argnums=1)(0.0, model.y0(), p)
    return float(np.max(np.linalg.eigvals(np.asarray(jac)).real))


def test_conservative_limit_keeps_energy():
    model = rv.load("bogie", f11=0.0, f22=0.0, c_y=0.0, c_x=0.0)
    v = model.params.vehicle
    y0 = model.layout.vector(y_ws1=0.011, psi_ws1=1e-3, y_ws2=-4e-3, y_bf=2e-3, dpsi_bf=0.02)
    flow = rj.periodic.Flow(dfx.Tsit5(), rtol=1e-11, atol=1e-13)
    sim = rv.simulate(model, y0, (0.0, 1.0), flow=flow, dt_save=0.005)
    e = np.asarray(jax.vmap(v.energy)(sim.ys))
    assert e[0] > 50.0
    assert np.max(np.abs(e / e[0] - 1)) < 1e-8
    # Energy really moves between the bodies (the frame's coordinates change).
    assert np.ptp(np.asarray(sim["y_bf"])) > 1e-3


def test_energy_decays_with_damping():
    model = rv.load("bogie", f11=0.0, f22=0.0)
    v = model.params.vehicle
    y0 = model.layout.vector(y_ws1=0.005, y_bf=2e-3)
    sim = rv.simulate(model, y0, (0.0, 1.0), flow=_TSIT5, dt_save=0.01)
    e = np.asarray(jax.vmap(v.energy)(sim.ys))
    assert np.all(np.diff(e) <= 1e-9 * e[0]) and e[-1] < 0.7 * e[0]


def test_linear_critical_speed():
    model = rv.load("bogie")
    v_c = scipy.optimize.brentq(lambda s: _lead(model, s), 30.0, 70.0, xtol=1e-8)
    # Measured with these parameters (bogie.toml); the continuation finds the same Hopf
    # point (tests/test_vehicle_continuation.py, slow).
    assert 54.0 < v_c < 55.5
    # A stiffer secondary yaw restraint raises it.
    stiffer = rv.load("bogie", secondary__k_x=2 * 3.333e5)
    assert _lead(stiffer, v_c) < 0


def test_hunting_and_decay():
    model = rv.load("bogie")
    y0 = model.layout.vector(y_ws1=5e-3)
    slow = rv.simulate(model.with_speed(40.0), y0, (0.0, 5.0), flow=_TSIT5, dt_save=0.01)
    assert np.max(np.abs(np.asarray(slow["y_ws1"])[-50:])) < 1e-4
    fast = rv.simulate(model.with_speed(65.0), y0, (0.0, 4.0), flow=_TSIT5, dt_save=0.005)
    amp = np.max(np.abs(np.asarray(fast["y_ws1"])[-200:]))
    # Hunting limit cycle, bounded by the flange (clearance 9.1 mm, stiff beyond).
    assert 7e-3 < amp < 1.3e-2
