"""Rigid contact geometry tables: analytic cases, symmetry, non-penetration, smoothness."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import fsolve

import railjax.contact as rc

LAM = 0.05
R_RAIL = 0.001  # knife-edge-like rail head for the conical case (1 mm radius)
R_WHEEL = 0.1
GAUGE_Y = -0.0355
Y_SMALL = np.linspace(-0.008, 0.008, 161)


def _rail_arc(radius=R_RAIL):
    v = np.linspace(-0.9 * radius, 0.9 * radius, 181)
    return rc.Profile.from_points(v, np.sqrt(radius**2 - v**2) - radius, kind="rail",
                                  step=2e-5 * radius / R_RAIL, gauge_y=GAUGE_Y)


def _cone(lam):
    u = np.linspace(-0.06, 0.06, 121)
    return rc.Profile.from_points(u, lam * u, kind="wheel")


def _wheel_arc():
    u = np.linspace(-0.06, 0.06, 1201)
    return rc.Profile.from_points(u, R_WHEEL - np.sqrt(R_WHEEL**2 - u**2), kind="wheel")


@pytest.fixture(scope="module")
def real_table():
    return rc.contact_geometry(rc.s1002(), rc.uic60(1 / 40))


def test_conical_profile_gives_linear_delta_r_and_conicity():
    table = rc.contact_geometry(_cone(LAM), _rail_arc(), y=Y_SMALL, smoothing=0.0)
    rigid = table.rigid()
    y = np.asarray(table.y)
    # delta_r = 2 lambda y; the only deviation is the roll moving the contact across the
    # rail head, relative size R_rail * lambda / e = 7e-5 (zero for a knife edge).
    np.testing.assert_allclose(rigid.delta_r, 2 * LAM * y, rtol=2e-4, atol=1e-12)
    np.testing.assert_allclose(rigid.left.angle - rigid.roll, np.arctan(LAM), atol=1e-9)
    amps = np.array([0.001, 0.004, 0.008])
    for method in (rc.KinematicIntegration(), rc.LinearRegression()):
        np.testing.assert_allclose(rc.table_conicity(table, amps, method), LAM, rtol=2e-4)
        # With delta_r = 2 lambda y exactly, both EN 15302 methods return lambda exactly.
        exact = rc.equivalent_conicity(y, 2 * LAM * y, amps, method)
        np.testing.assert_allclose(exact, LAM, rtol=1e-10)


def test_different_radii_left_and_right():
    r_l, r_r = 0.46, 0.45
    table = rc.contact_geometry(_cone(LAM), _rail_arc(), r0=(r_l, r_r), y=Y_SMALL,
                                smoothing=0.0)
    rigid = table.rigid()
    y = np.asarray(table.y)
    # The 10 mm radius difference rolls the wheelset by about 0.0067 rad, which moves the two
    # contacts across the 1 mm rail heads by -+R_rail * roll: 7e-7 m of delta_r.
    np.testing.assert_allclose(rigid.delta_r, (r_l - r_r) + 2 * LAM * y, rtol=0, atol=2e-6)
    assert float(rigid.roll[80]) == pytest.approx((r_l - r_r) / 1.5, rel=0.02)


def test_different_profiles_left_and_right():
    lam_l, lam_r = 0.05, 0.10
    table = rc.contact_geometry((_cone(lam_l), _cone(lam_r)), _rail_arc(), y=Y_SMALL,
                                smoothing=0.0)
    rigid = table.rigid()
    y = np.asarray(table.y)
    # Contact on the wheel at u = d - y (left), d + y (right), d = rail_pos - tape - R lambda
    # (the point of the 1 mm rail head with slope lambda); r = r0 - lambda u.
    d = float(table.left.rail_pos - table.left.tape)
    expected = -lam_l * (d - R_RAIL * lam_l - y) + lam_r * (d - R_RAIL * lam_r + y)
    np.testing.assert_allclose(rigid.delta_r, expected, rtol=0, atol=5e-7)


def test_profile_does_not_meet_the_rail():
    with pytest.raises(ValueError, match="does not meet the rail"):
        rc.contact_geometry(_cone(LAM), _rail_arc(), y=np.linspace(-0.07, 0.07, 161),
                            smoothing=0.0)


def test_bad_arguments():
    with pytest.raises(ValueError, match="rail profile where a wheel"):
        rc.contact_geometry(_rail_arc(), _rail_arc())
    with pytest.raises(ValueError, match="smoothing"):
        rc.contact_geometry(_cone(LAM), _rail_arc(), y=Y_SMALL, smoothing=1e-5)
    with pytest.raises(ValueError, match="uniformly"):
        rc.contact_geometry(_cone(LAM), _rail_arc(), y=np.array([0, 1, 3, 4, 5]) * 1e-3)


def _circle_solution(y, tape, rail_pos):
    """Independent solution: wheel circle centres at distance R_w + R_r from the rail centres."""

    def centres(phi, zc):
        out = []
        for sign in (1.0, -1.0):
            ps, shift = sign * phi, sign * y
            cw = np.array([shift + np.cos(ps) * tape - np.sin(ps) * R_WHEEL,
                           zc + np.sin(ps) * tape + np.cos(ps) * R_WHEEL])
            out.append((cw, np.array([rail_pos, -R_RAIL]), ps, shift))
        return out

    def residual(p):
        return [np.linalg.norm(cw - cr) - (R_WHEEL + R_RAIL) for cw, cr, _, _ in centres(*p)]

    phi, zc = fsolve(residual, [0.0, 0.0], xtol=1e-14)
    points = []
    for cw, cr, ps, shift in centres(phi, zc):
        pc = cr + R_RAIL * (cw - cr) / np.linalg.norm(cw - cr)
        d = pc - np.array([shift, zc])
        u = np.cos(ps) * d[0] + np.sin(ps) * d[1] - tape  # rotate back into the wheel frame
        points.append((u, pc[0] - rail_pos))
    return phi, zc, points


def test_circular_wheel_on_circular_rail_has_analytic_contact():
    table = rc.contact_geometry(_wheel_arc(), _rail_arc(), y=Y_SMALL, smoothing=0.0)
    rigid = table.rigid()
    tape, rail_pos = float(table.left.tape), float(table.left.rail_pos)
    for i in (0, 30, 80, 111, 160):
        y = float(table.y[i])
        phi, zc, ((ul, vl), (ur, vr)) = _circle_solution(y, tape, rail_pos)
        assert float(rigid.roll[i]) == pytest.approx(phi, abs=1e-9)
        assert float(rigid.z[i]) == pytest.approx(zc, abs=1e-9)
        assert float(rigid.left.y_wheel[i]) == pytest.approx(ul, abs=1e-7)
        assert float(rigid.left.y_rail[i]) == pytest.approx(vl, abs=1e-7)
        assert float(rigid.right.y_wheel[i]) == pytest.approx(ur, abs=1e-7)
        assert float(rigid.right.y_rail[i]) == pytest.approx(vr, abs=1e-7)
    # Curvatures of both arcs and the rolling radius at the contact point.
    np.testing.assert_allclose(rigid.left.curvature_wheel, 1 / R_WHEEL, rtol=1e-4)
    np.testing.assert_allclose(rigid.left.curvature_rail, 1 / R_RAIL, rtol=1e-3)


def test_real_profiles_symmetry(real_table):
    rigid = real_table.rigid()
    # The y grid is symmetric, so reversing it maps y to -y.
    np.testing.assert_allclose(rigid.delta_r, -rigid.delta_r[::-1], atol=1e-10)
    np.testing.assert_allclose(rigid.roll, -rigid.roll[::-1], atol=1e-12)
    np.testing.assert_allclose(rigid.left.y_wheel, rigid.right.y_wheel[::-1], atol=1e-9)
    assert abs(float(rigid.delta_r[1200])) < 1e-12


def test_real_profiles_flange_angle_bound(real_table):
    rigid = real_table.rigid()
    flank = np.arctan(2.747477419)  # EN 13715 section E slope: the 70 degree flange flank
    wheel_angle = np.asarray(rigid.left.angle - rigid.roll)
    # The spline (0.025 mm knots) rounds the curvature jumps at the section bounds: 0.01 deg.
    assert wheel_angle.max() <= flank + np.deg2rad(0.02)
    assert np.rad2deg(wheel_angle.max()) > 65.0  # flange contact is reached within 12 mm


@pytest.mark.parametrize("index", [1530, 2300])
def test_real_profiles_no_penetration(real_table, index):
    """Brute force in numpy: the posed wheels touch (gap 0) and nowhere penetrate the rails."""
    rigid = real_table.rigid()
    y, phi, zc = float(real_table.y[index]), float(rigid.roll[index]), float(rigid.z[index])
    sides = ((1, real_table.left, rigid.left), (-1, real_table.right, rigid.right))
    for sign, side, point in sides:
        u = np.linspace(float(side.wheel.y_min), float(side.wheel.y_max), 20001)
        ps = sign * phi
        x, w = float(side.tape) + u, np.asarray(side.wheel(jnp.asarray(u))) + float(side.dz)
        v = sign * y + np.cos(ps) * x - np.sin(ps) * w - float(side.rail_pos)
        ok = (v > float(side.rail.y_min)) & (v < float(side.rail.y_max))
        gap = zc + np.sin(ps) * x + np.cos(ps) * w - np.asarray(side.rail(jnp.asarray(v)))
        gap = np.where(ok, gap, np.inf)
        assert gap.min() > -1e-9
        assert gap.min() < 1e-7
        assert u[np.argmin(gap)] == pytest.approx(float(point.y_wheel[index]), abs=2e-5)


def test_table_is_differentiable_and_c2(real_table):
    names = ("delta_r", "roll")

    def f(y):
        s = real_table(y)
        return jnp.stack([s.delta_r, s.roll, s.left.r, s.left.angle, s.right.a, s.left.c22])

    jac = jax.jit(jax.jacfwd(f))
    for y in (0.0007, 0.00297, 0.00512, -0.0064):
        h = 1e-7
        fd = (f(y + h) - f(y - h)) / (2 * h)
        np.testing.assert_allclose(jac(y), fd, rtol=1e-5, atol=1e-9)
    # C2: the second derivative is continuous across a knot (y = 3 mm is a knot).
    d2 = jax.jit(jax.jacfwd(jax.jacfwd(f)))
    knot = float(real_table.y[1500])
    np.testing.assert_allclose(d2(knot - 1e-12), d2(knot + 1e-12), rtol=1e-6, atol=1e-9)
    assert names


def test_smoothing_leaves_smooth_parts_alone(real_table):
    y = np.asarray(real_table.y)
    rigid = real_table.rigid()
    smooth = real_table(real_table.y)
    far = (np.abs(y - 0.002) < 0.0008)  # no contact jump between 1.2 and 2.8 mm
    # Away from jumps a Gaussian of width s shifts a function by s^2 / 2 f'' + O(s^4).
    d = np.asarray(rigid.delta_r)
    d2 = np.gradient(np.gradient(d, y), y)
    bias = 0.5 * real_table.smoothing**2 * d2
    assert np.abs(bias[far]).max() > 5e-8  # the check below is not vacuous
    np.testing.assert_allclose(np.asarray(smooth.delta_r)[far] - d[far], bias[far], rtol=0,
                               atol=0.1 * np.abs(bias[far]).max())
    # Near a jump the smoothed table is continuous where the rigid one jumps.
    jumps = np.abs(np.diff(np.asarray(rigid.delta_r)))
    assert jumps.max() > 1e-4
    assert np.abs(np.diff(np.asarray(smooth.delta_r))).max() < 0.2 * jumps.max()


def test_jit_vmap_no_retrace(real_table):
    traces = []

    @jax.jit
    def field(y):
        traces.append(1)
        return real_table(y).delta_r

    values = [float(field(jnp.asarray(v))) for v in (0.001, -0.002, 0.0031)]
    assert len(traces) == 1
    batched = jax.vmap(lambda y: real_table(y).delta_r)(jnp.array([0.001, -0.002, 0.0031]))
    np.testing.assert_allclose(batched, values, rtol=1e-14)


def test_conical_profile_geometry_interface():
    cone = rc.ConicalProfile(0.2, r0=0.45)
    s = cone(jnp.asarray(0.003))
    assert float(s.delta_r) == pytest.approx(2 * 0.2 * 0.003, rel=1e-14)
    assert float(s.left.r) == pytest.approx(0.45 + 0.2 * 0.003, rel=1e-14)
    assert float(s.left.a) > 0 and float(s.left.b) > 0
    assert set(s._fields) == set(rc.ContactState._fields)
    y = np.linspace(-0.01, 0.01, 201)
    tan_ge = rc.equivalent_conicity(y, np.asarray(cone(jnp.asarray(y)).delta_r), 0.005)
    assert float(tan_ge) == pytest.approx(0.2, rel=1e-10)


def test_plot_contact_geometry_draws_the_fan_of_contacts():
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = rc.contact_geometry(_cone(LAM), _rail_arc(), y=Y_SMALL, smoothing=0.0)
    fig, axes = plt.subplots(1, 2)
    out = rc.plot_contact_geometry(axes, table, num_lines=11)
    assert len(out) == 2
    # Two profiles plus one line per sampled shift; delta_r drawn raw and smoothed.
    assert len(axes[0].get_lines()) == 2 + 11
    assert len(axes[1].get_lines()) == 1
    plt.close(fig)
    with pytest.raises(ValueError, match="side"):
        rc.plot_contact_geometry(axes[0], table, side="middle")
