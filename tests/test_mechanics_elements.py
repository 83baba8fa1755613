"""Force elements and small-angle kinematics of `railjax.mechanics`."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import railjax.mechanics as rm


def _damper(smoothing=1e-3):
    return rm.PiecewiseLinearDamper(c1=2.5e5, c2=2.5e4, v_knee=0.04, smoothing=smoothing)


def _exact(v, c1=2.5e5, c2=2.5e4, vk=0.04):
    a = np.abs(v)
    return np.sign(v) * np.where(a <= vk, c1 * a, c1 * vk + c2 * (a - vk))


def test_piecewise_damper_converges_to_exact_characteristic():
    v = jnp.linspace(-0.2, 0.2, 801)
    errors = []
    for eps in (1e-2, 1e-3, 1e-4):
        f = np.asarray(_damper(eps).force(0.0, v))
        errors.append(np.max(np.abs(f - _exact(np.asarray(v)))))
    # The largest error sits at the knee: (c1 - c2) eps / 2, less the opposite corner's
    # O(eps^2 / v_knee) tail, so it falls tenfold with eps.
    np.testing.assert_allclose(errors, [(2.5e5 - 2.5e4) * e / 2 for e in (1e-2, 1e-3, 1e-4)],
                               rtol=0.07)
    np.testing.assert_allclose(errors[1] / errors[2], 10.0, rtol=0.01)
    # Odd and monotone.
    f = np.asarray(_damper().force(0.0, v))
    np.testing.assert_allclose(f, -f[::-1], atol=1e-9)
    assert np.all(np.diff(f) > 0)


def test_damper_inverse_characteristic():
    d = _damper(1e-5)
    v = jnp.linspace(-0.3, 0.3, 61)
    back = d.velocity(d.force(0.0, v))
    # Smoothed inverse of the smoothed characteristic: exact away from the knee.
    away = np.abs(np.abs(np.asarray(v)) - 0.04) > 1e-3
    np.testing.assert_allclose(np.asarray(back)[away], np.asarray(v)[away], atol=1e-6)
    np.testing.assert_allclose(np.asarray(back), np.asarray(v), atol=1e-4)


def test_series_spring_damper_frequency_response():
    # Linear range: a Maxwell element k_s in series with c: dynamic stiffness
    # K(w) = k_s i w c / (k_s + i w c). Check amplitude by a harmonic steady state.
    k_s, c = 6.0e6, 2.5e5
    el = rm.SeriesSpringDamper(k_series=k_s, damper=rm.PiecewiseLinearDamper(
        c1=c, c2=c, v_knee=1.0, smoothing=1e-3))
    for omega in (2.0, 24.0, 300.0):
        amp = 1e-5  # m, keeps the damper velocity in its linear range
        dt = 2 * np.pi / omega / 400

        def step(s, t):
            x = amp * jnp.sin(omega * t)
            # RK4 on the internal state.
            def rate(s_, tt):
                return el.state_rate(amp * jnp.sin(omega * tt), s_)
            k1 = rate(s, t)
            k2 = rate(s + dt / 2 * k1, t + dt / 2)
            k3 = rate(s + dt / 2 * k2, t + dt / 2)
            k4 = rate(s + dt * k3, t + dt)
            return s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), el.force(x, s)

        ts = jnp.arange(400 * 20) * dt
        _, f = jax.lax.scan(step, jnp.zeros(()), ts)
        measured = np.max(np.abs(np.asarray(f[-400:]))) / amp
        expected = abs(k_s * 1j * omega * c / (k_s + 1j * omega * c))
        np.testing.assert_allclose(measured, expected, rtol=2e-3)


def test_bump_stop_potential_and_convergence():
    bs = rm.BumpStop(clearance=0.025, k=5e6, smoothing=1e-3)
    x = jnp.linspace(-0.05, 0.05, 101)
    grad = jax.vmap(jax.grad(bs.potential))(x)
    np.testing.assert_allclose(np.asarray(grad), np.asarray(bs.force(x)), rtol=1e-9, atol=1e-6)
    assert float(bs.potential(0.0)) == 0.0
    exact = 5e6 * np.sign(np.asarray(x)) * np.maximum(np.abs(np.asarray(x)) - 0.025, 0)
    for eps, tol in ((1e-3, 5e6 * 1e-3 / 2 + 1e-6), (1e-5, 5e6 * 1e-5 / 2 + 1e-6)):
        f = np.asarray(rm.BumpStop(clearance=0.025, k=5e6, smoothing=eps).force(x))
        assert np.max(np.abs(f - exact)) <= tol


def test_point_jacobian_matches_rotation():
    rng = np.random.default_rng(0)
    offset = rng.normal(size=3)
    phi, chi, psi = 1e-4 * rng.normal(size=3)
    # Exact rotation R = Rz(psi) Ry(chi) Rx(phi); small-angle displacement is (R - I) r.
    rx = np.array([[1, 0, 0], [0, np.cos(phi), -np.sin(phi)], [0, np.sin(phi), np.cos(phi)]])
    ry = np.array([[np.cos(chi), 0, np.sin(chi)], [0, 1, 0], [-np.sin(chi), 0, np.cos(chi)]])
    rz = np.array([[np.cos(psi), -np.sin(psi), 0], [np.sin(psi), np.cos(psi), 0], [0, 0, 1]])
    exact = (rz @ ry @ rx - np.eye(3)) @ offset + np.array([0.0, 0.3, -0.2])
    pose = jnp.asarray([0.3, -0.2, phi, chi, psi])
    u = np.asarray(rm.point_displacement(pose, jnp.asarray(offset)))
    np.testing.assert_allclose(u, exact, atol=1e-7)  # second order in 1e-4 angles


def test_spring_between_bodies_is_symmetric():
    # Generalised stiffness of a spring joining two bodies at a common point is symmetric
    # (G^T K G form), the property that makes the suspension conservative.
    rng = np.random.default_rng(1)
    off_a, off_b = rng.normal(size=3), rng.normal(size=3)
    k = np.diag([3e7, 4e6, 1e6])
    ga = np.asarray(rm.point_jacobian(jnp.asarray(off_a)))
    gb = np.asarray(rm.point_jacobian(jnp.asarray(off_b)))
    g = np.concatenate([-ga, gb], axis=1)
    stiffness = g.T @ k @ g
    np.testing.assert_allclose(stiffness, stiffness.T, rtol=1e-12)
    assert np.min(np.linalg.eigvalsh(stiffness)) > -1e-6 * np.max(np.abs(stiffness))


def test_rigid_body_and_validation_rules():
    body = rm.RigidBody(mass=1813.0, inertia_x=1120.0, inertia_y=112.0, inertia_z=1120.0)
    np.testing.assert_array_equal(np.asarray(body.mass_diagonal()),
                                  [1813.0, 1813.0, 1120.0, 112.0, 1120.0])
    assert body.mass.dtype == jnp.float64
    import railjax.vehicles as rv

    with pytest.raises(ValueError, match=r"body\.inertia_y must be > 0"):
        rv.validate(rm.RigidBody(1.0, 1.0, -1.0, 1.0), "body")
