"""rjx-w1 against closed-form results: the Routh-Hurwitz Hopf speed of the linear wheelset,
the Klingel frequency of the free wheelset, and energy conservation without creep."""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize

import railjax as rj
import railjax.vehicles as rv


def _linear_wheelset(**overrides):
    """rjx-w1 with linear creep and no flange: the textbook linear model."""
    m = rv.load("rjx-w1", flange__k=0.0, **overrides)
    return eqx.tree_at(lambda m: m.params.vehicle.saturation, m, rv.NoSaturation())


def _jacobian(model, speed, y=None):
    p = eqx.tree_at(model.speed, model.params, jnp.asarray(speed, dtype=float))
    y = model.y0() if y is None else y
    return np.asarray(jax.jacfwd(model.vector_field, argnums=1)(0.0, y, p))


def _quartic(w, speed):
    """Coefficients (s^4 ... s^0) of det(M s^2 + C s / V + K) for the linear wheelset:
    (m s^2 + c1 s + k_y)(I s^2 + c2 s + k_psi) + 4 a f11 f22 lambda / r0 = 0."""
    m, i = float(w.mass), float(w.inertia_z)
    c1 = 2 * float(w.f22) / speed
    c2 = 2 * float(w.half_gauge) ** 2 * float(w.f11) / speed
    ky, kp = float(w.k_y), float(w.k_psi)
    coupling = 4 * float(w.half_gauge * w.f11 * w.f22 * w.conicity / w.r0)
    return np.array([m * i, m * c2 + i * c1, m * kp + c1 * c2 + i * ky, c1 * kp + c2 * ky,
                     ky * kp + coupling])


def _hurwitz3(coeffs):
    a4, a3, a2, a1, a0 = coeffs
    return a3 * a2 * a1 - a1**2 * a4 - a3**2 * a0


def test_linear_wheelset_characteristic_polynomial():
    model = _linear_wheelset()
    w = model.params.vehicle
    for speed in (20.0, 60.0, 110.0):
        ev = np.linalg.eigvals(_jacobian(model, speed))
        coeffs = np.real(np.poly(ev)) * float(w.mass * w.inertia_z)
        np.testing.assert_allclose(coeffs, _quartic(w, speed), rtol=1e-9)


def test_linear_wheelset_routh_hurwitz_hopf_speed():
    model = _linear_wheelset()
    w = model.params.vehicle
    v_rh = scipy.optimize.brentq(lambda v: _hurwitz3(_quartic(w, v)), 10.0, 300.0, xtol=1e-12)

    def lead(v):
        return np.max(np.linalg.eigvals(_jacobian(model, v)).real)

    v_eig = scipy.optimize.brentq(lead, 10.0, 300.0, xtol=1e-12)
    assert abs(v_eig - v_rh) < 1e-7 * v_rh
    # Stable below, unstable above, and the data put the Hopf point near 79 m/s.
    assert lead(0.95 * v_rh) < 0 < lead(1.05 * v_rh)
    assert 70.0 < v_rh < 90.0
    # At the Hopf point the critical pair is +-i omega with omega^2 = a1 / a3.
    a4, a3, a2, a1, a0 = _quartic(w, v_rh)
    ev = np.linalg.eigvals(_jacobian(model, v_rh))
    crit = ev[np.argmax(ev.real)]
    np.testing.assert_allclose(abs(crit.imag), np.sqrt(a1 / a3), rtol=1e-8)


def test_hopf_speed_moves_with_parameters():
    # The Routh-Hurwitz speed must follow the model when a parameter is changed.
    for k_psi in (5e5, 2e6):
        model = _linear_wheelset(k_psi=k_psi)
        w = model.params.vehicle
        v_rh = scipy.optimize.brentq(lambda v: _hurwitz3(_quartic(w, v)), 1.0, 1e3)
        ev_lo = np.linalg.eigvals(_jacobian(model, 0.99 * v_rh)).real.max()
        ev_hi = np.linalg.eigvals(_jacobian(model, 1.01 * v_rh)).real.max()
        assert ev_lo < 0 < ev_hi


def test_klingel_frequency_small_speed():
    model = _linear_wheelset(k_y=0.0, k_psi=0.0)
    w = model.params.vehicle
    gain = np.sqrt(float(w.conicity / (w.half_gauge * w.r0)))
    errs, growth = [], []
    for speed in (0.3, 1.0, 3.0, 10.0):
        ev = np.linalg.eigvals(_jacobian(model, speed))
        kin = ev[np.argmin(np.abs(ev))]
        errs.append(abs(abs(kin.imag) / (speed * gain) - 1))
        growth.append(kin.real)
    assert errs[1] < 1e-8
    # The kinematic (Klingel) mode departs from V sqrt(lambda/(a r0)) like V^4 ...
    slope = np.log(errs[3] / errs[2]) / np.log(10.0 / 3.0)
    assert 3.8 < slope < 4.2
    # ... and the free wheelset is unstable for every V > 0, with growth rate ~ V^3.
    assert all(g > 0 for g in growth)
    assert 2.9 < np.log(growth[3] / growth[2]) / np.log(10.0 / 3.0) < 3.1


def test_nonlinear_field_linearisation_equals_linear_creep():
    # The Vermeulen-Johnson saturation has g(0) = 1 and d(x g)/dx = 1 at 0, so with the
    # flange off the Jacobian at the centre equals the linear model's.
    sat = rv.load("rjx-w1", flange__k=0.0)
    np.testing.assert_allclose(_jacobian(sat, 50.0), _jacobian(_linear_wheelset(), 50.0),
                               rtol=1e-12, atol=1e-9)


def test_creep_saturation_limits():
    w = rv.load("rjx-w1").params.vehicle
    # Large creepage saturates at mu N; tiny creepage is linear with slope f11.
    fx, fy = rv.closed_form_creep(jnp.asarray(0.5), jnp.asarray(0.0), w.f11, w.f22, w.mu_n,
                                  w.saturation)
    np.testing.assert_allclose(float(fx), float(w.mu_n), rtol=1e-12)
    xi = 1e-9
    fx, _ = rv.closed_form_creep(jnp.asarray(xi), jnp.asarray(0.0), w.f11, w.f22, w.mu_n,
                                 w.saturation)
    np.testing.assert_allclose(float(fx), float(w.f11) * xi, rtol=1e-6)
    # C2 at u = 3.
    g = w.saturation
    for d in (jax.grad(g), jax.grad(jax.grad(g))):
        np.testing.assert_allclose(float(d(3.0 - 1e-9)), float(d(3.0 + 1e-9)), rtol=1e-6)


def test_conservative_limit_keeps_energy():
    # No creep (f11 = f22 = 0) and no damping: suspension plus flange is a conservative
    # oscillator; start inside the flange so the smoothed dead band is exercised.
    model = rv.load("rjx-w1", f11=0.0, f22=0.0)
    w = model.params.vehicle
    y0 = model.layout.vector(y_ws=0.012, psi_ws=2e-3, dy_ws=0.05)
    flow = rj.periodic.Flow(dfx.Tsit5(), rtol=1e-11, atol=1e-13)
    sim = rv.simulate(model, y0, (0.0, 2.0), flow=flow, dt_save=0.005)
    e = np.asarray(jax.vmap(w.energy)(sim.ys))
    assert e[0] > 50.0  # J: the flange and the springs both store energy
    assert np.max(np.abs(e / e[0] - 1)) < 1e-8
    # The flange is actually hit during the run.
    assert np.max(np.abs(np.asarray(sim["y_ws"]))) > float(w.flange.clearance)
