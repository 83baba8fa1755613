"""Slow: the models' linear critical speeds by equilibrium continuation, checked against
independent eigenvalue computations, and the ramp-down estimate of the nonlinear critical
speed."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

import railjax as rj
import railjax.vehicles as rv

pytestmark = pytest.mark.slow


def _lead(model, speed):
    p = eqx.tree_at(model.speed, model.params, jnp.asarray(speed, dtype=float))
    jac = jax.jacfwd(model.vector_field, argnums=1)(0.0, model.y0(), p)
    return float(np.max(np.linalg.eigvals(np.asarray(jac)).real))


def _first_hopf(model):
    m = model.with_speed(10.0)
    branch = rj.continue_equilibria(m.vector_field, m.y0(), m.params, m.speed,
                                    p_span=(5.0, 200.0), ds=1.0, ds_max=5.0, max_steps=200)
    hopf = branch.hopf_points()
    assert hopf, "no Hopf point found"
    return hopf[0]


# The models with contact tables are left out: their continuation did not finish within
# 15 minutes on the 2-core CPU (reported to the continuation owner); their linear critical
# speeds are checked by the eigenvalue scan in test_tabulated_linear_critical_speeds.
@pytest.mark.parametrize("name, bracket", [("rjx-w1", (60.0, 100.0)), ("bogie", (40.0, 70.0))])
def test_continuation_hopf_matches_eigenvalues(name, bracket):
    model = rv.load(name)
    hopf = _first_hopf(model)
    v_eig = scipy.optimize.brentq(lambda s: _lead(model, s), *bracket, xtol=1e-8)
    assert abs(float(hopf.p) - v_eig) < 1e-5 * v_eig
    assert hopf.converged


def test_ramp_down_below_hopf_speed():
    model = rv.load("bogie")
    v_hopf = scipy.optimize.brentq(lambda s: _lead(model, s), 40.0, 70.0)
    ramp = rv.ramp_down(model, 70.0, 30.0, dv=2.0, dwell=3.0, settle=4.0)
    v_nl = float(ramp.critical_speed)
    # Hunting survives below the linear critical speed (bistable range), with a flange-
    # bounded amplitude; the ramp stops at the first speed where it decays.
    assert 45.0 < v_nl < v_hopf
    assert np.all(np.asarray(ramp.sustained)[:-1]) and not bool(ramp.sustained[-1])
    assert np.all(np.asarray(ramp.amplitudes)[:-1] > 7e-3)
    assert np.all(np.diff(np.asarray(ramp.speeds)) < 0)


@pytest.mark.parametrize("name, bracket", [("bogie-s1002", (10.0, 50.0)), ("coach", (90.0, 120.0))])
def test_tabulated_linear_critical_speeds(name, bracket):
    model = rv.load(name)
    v_c = scipy.optimize.brentq(lambda s: _lead(model, s), *bracket, xtol=1e-6)
    assert _lead(model, 0.98 * v_c) < 0 < _lead(model, 1.02 * v_c)
