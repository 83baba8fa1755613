"""The coach: state count, static loads, and the suspension assembly against hand-computed
forces (springs only: the series dampers are disconnected with k_series = 0)."""

import functools

import jax.numpy as jnp
import numpy as np
import pytest

import railjax.vehicles as rv

_NO_DAMPERS = {
    "primary__vertical_damper__k_series": 0.0,
    "secondary__vertical_damper__k_series": 0.0,
    "secondary__lateral_damper__k_series": 0.0,
    "secondary__yaw_damper__k_series": 0.0,
}


@functools.cache
def _springs_only():
    return rv.load("coach-conical", **_NO_DAMPERS)


def _accel(model, **state):
    y = model.layout.vector(**state)
    dy = model.vector_field(0.0, y, model.params)
    return model.layout.split(dy)


def test_state_count_and_names():
    model = _springs_only()
    assert model.n_states == 66 >= 60
    names = model.state_names
    assert names[:2] == ("y_ws1", "psi_ws1") and "phi_cb" in names and "s_yd2r" in names
    assert len(model.layout.internal) == 20


def test_static_wheel_load():
    v = _springs_only().params.vehicle
    # g (m_w + m_f / 2 + m_cb / 4) / 2 with the Manchester masses.
    np.testing.assert_allclose(float(v.static_wheel_load()),
                               9.81 * (1813 + 2615 / 2 + 32000 / 4) / 2, rtol=1e-12)


def _bump(model, x):
    # The smoothed bump stop transmits a little force inside its clearance (checked
    # separately in test_mechanics_elements); include it exactly.
    return float(model.params.vehicle.secondary.bump_stop.force(jnp.asarray(x)))


def test_car_body_lateral_and_vertical_springs():
    model = _springs_only()
    # Four secondary springs per side pair: 4 x 160 kN/m laterally, 4 x 430 kN/m vertically.
    a = _accel(model, y_cb=0.01)
    bump = _bump(model, -0.01)
    assert 0 < -bump < 5.0  # N: negligible leak at 10 mm
    np.testing.assert_allclose(float(a["dy_cb"]), (-4 * 1.6e5 * 0.01 + 2 * bump) / 32000,
                               rtol=1e-12)
    np.testing.assert_allclose(float(a["dy_bf1"]), (2 * 1.6e5 * 0.01 - bump) / 2615, rtol=1e-12)
    a = _accel(model, z_cb=0.01)
    np.testing.assert_allclose(float(a["dz_cb"]), -4 * 4.3e5 * 0.01 / 32000, rtol=1e-12)
    np.testing.assert_allclose(float(a["dz_bf2"]), 2 * 4.3e5 * 0.01 / 2615, rtol=1e-12)


def test_car_body_roll_and_yaw_stiffness():
    model = _springs_only()
    phi = 1e-3
    dz = 0.8275 - 1.8  # secondary springs below the car-body centre of gravity
    a = _accel(model, phi_cb=phi)
    moment = -phi * (2 * 9.4e5 + 4 * 4.3e5 * 1.0**2 + 4 * 1.6e5 * dz**2)
    bump = _bump(model, dz * phi)  # the bump stops sit at the secondary height too
    moment += 2 * (-dz) * bump
    np.testing.assert_allclose(float(a["dphi_cb"]), moment / 56800, rtol=1e-10)
    np.testing.assert_allclose(float(a["dy_cb"]), (4 * 1.6e5 * dz * phi + 2 * bump) / 32000,
                               rtol=1e-10)
    psi = 1e-3
    a = _accel(model, psi_cb=psi)
    # Yaw of the car body moves both bogie centres laterally (+-9.5 m) and twists the
    # secondary yaw springs: k_y (2 per bogie) at 9.5 m, plus 2 x 10.5 kN m/rad.
    moment = -psi * (4 * 1.6e5 * 9.5**2 + 2 * 1.05e4) + 2 * 9.5 * _bump(model, -9.5 * psi)
    np.testing.assert_allclose(float(a["dpsi_cb"]), moment / 1.97e6, rtol=1e-10)


def test_primary_yaw_and_lateral_stiffness():
    model = _springs_only()
    a = _accel(model, psi_ws1=1e-3)
    # Two longitudinal springs at +-1.0 m: yaw stiffness 2 k_x d^2.
    np.testing.assert_allclose(float(a["dpsi_ws1"]) * 1120.0, -2 * 3.1391e7 * 1e-3,
                               rtol=1e-9)
    np.testing.assert_allclose(float(a["dpsi_bf1"]) * 3067.0, 2 * 3.1391e7 * 1e-3, rtol=1e-9)
    a = _accel(model, y_bf2=1e-3)
    # Four axleboxes pull the frame back; the secondary springs too (2 x 160 kN/m).
    np.testing.assert_allclose(float(a["dy_bf2"]) * 2615.0,
                               -(4 * 3.884e6 + 2 * 1.6e5) * 1e-3 - _bump(model, 1e-3), rtol=1e-9)
    assert float(a["dy_ws3"]) > 0 and float(a["dy_ws1"]) == 0.0


def test_bump_stop_engages_beyond_clearance():
    model = _springs_only()
    inside = _accel(model, y_cb=-0.02)  # frame relative to body +20 mm: free
    outside = _accel(model, y_cb=-0.03)  # +30 mm: 5 mm into each of two bump stops
    np.testing.assert_allclose(float(inside["dy_cb"]), 4 * 1.6e5 * 0.02 / 32000, rtol=3e-3)
    expected = (4 * 1.6e5 * 0.03 + 2 * 5.0e6 * 0.005) / 32000
    np.testing.assert_allclose(float(outside["dy_cb"]), expected, rtol=3e-3)


def test_series_damper_states_relax():
    model = rv.load("coach-conical")
    # A stretched yaw damper with no relative motion relaxes at k_series / c1 (the
    # characteristic's smoothing changes the slope at zero by 0.3 %).
    y = model.layout.vector(s_yd1l=1e-4)
    d = model.layout.split(model.vector_field(0.0, y, model.params))
    np.testing.assert_allclose(float(d["s_yd1l"]), -6.0e6 * 1e-4 / 2.5e5, rtol=4e-3)
    # Beyond the knee (10 kN) it relaxes along the blow-off slope c2.
    y = model.layout.vector(s_yd1l=4e-3)  # 24 kN
    d = model.layout.split(model.vector_field(0.0, y, model.params))
    np.testing.assert_allclose(float(d["s_yd1l"]), -(0.04 + (2.4e4 - 1e4) / 2.5e4), rtol=1e-3)
    assert float(d["s_yd1r"]) == 0.0


@pytest.mark.slow
def test_coach_on_irregular_track():
    import diffrax as dfx
    import jax

    import railjax as rj

    model = rv.load("coach")
    track = rv.irregular_track(jax.random.PRNGKey(3), level="low")
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-6, atol=1e-9)
    sim = rv.simulate(model, t_span=(0.0, 2.0), track=track, flow=flow)
    assert bool(sim.success)
    y_t, _ = track.lateral(50.0 * sim.ts + 9.5 + 1.28)
    rel = np.asarray(sim["y_ws1"]) - np.asarray(y_t)
    # The wheelset follows the rails within the flange clearance, and cross-level rolls the
    # car body (the ideal-track run stays exactly centred).
    assert 1e-4 < np.max(np.abs(rel)) < 1.2e-2
    assert np.max(np.abs(np.asarray(sim["phi_cb"]))) > 1e-4
    ideal = rv.simulate(model, t_span=(0.0, 0.5), flow=flow)
    assert np.max(np.abs(np.asarray(ideal.ys))) == 0.0
