"""Hertz's coefficients m, n and semi-axes; Kalker's coefficient table and its interpolation."""

import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import ellipe, ellipkm1

import railjax.contact as rc
from railjax.contact._hertz import elliptic_ke

KALKER_CSV = (pathlib.Path(__file__).resolve().parents[2] / "shared" / "data" / "kalker"
              / "kalker_linear_creep_coefficients.csv")


@pytest.mark.parametrize(
    "theta_deg, m, n",
    # The classical Hertz table (e.g. Garg & Dukkipati 1984, Table 5.1), values as issued.
    [(30.0, 2.731, 0.4931), (60.0, 1.486, 0.7171), (90.0, 1.0, 1.0)],
)
def test_hertz_coefficients_match_classical_table(theta_deg, m, n):
    m_, n_ = rc.hertz_coefficients(jnp.deg2rad(theta_deg))
    assert float(m_) == pytest.approx(m, abs=6e-4)
    assert float(n_) == pytest.approx(n, abs=6e-5)


def test_elliptic_integrals_against_scipy():
    g = np.array([1e-3, 0.05, 0.3, 0.7, 0.99, 1.0])
    k, e = elliptic_ke(jnp.asarray(g))
    np.testing.assert_allclose(k, ellipkm1(g**2), rtol=1e-13)  # K(m = 1 - g^2)
    np.testing.assert_allclose(e, ellipe(1 - g**2), rtol=1e-13)


def test_hertz_coefficients_are_differentiable():
    theta = 0.7
    grad = jax.grad(lambda t: rc.hertz_coefficients(t)[0])(theta)
    h = 1e-6
    fd = (rc.hertz_coefficients(theta + h)[0] - rc.hertz_coefficients(theta - h)[0]) / (2 * h)
    assert float(grad) == pytest.approx(float(fd), rel=1e-6)


def test_sphere_contact_semi_axes():
    # Equal curvatures: circular contact, a = (3 N R / (4 E*))^(1/3), 1/E* = 2 (1 - nu^2) / E,
    # 1/R = sum of the curvatures (Johnson eq. 4.22).
    radius, load, young, nu = 0.46, 8e4, 2.1e11, 0.28
    a, b = rc.hertz_semi_axes(2 / radius, 2 / radius, load, young, nu)
    e_star = young / (2 * (1 - nu**2))
    expected = (3 * load * (radius / 2) / (4 * e_star)) ** (1 / 3)
    assert float(a) == pytest.approx(expected, rel=1e-9)
    assert float(b) == pytest.approx(expected, rel=1e-9)


def test_semi_axes_orientation_and_load_scaling():
    # Wheel (r = 0.46) on a rail head of R = 0.3: B > A, so the long axis is along x.
    a1, b1 = rc.hertz_semi_axes(1 / 0.46, 1 / 0.3, 8e4, 2.1e11, 0.28)
    a2, b2 = rc.hertz_semi_axes(1 / 0.46, 1 / 0.3, 8 * 8e4, 2.1e11, 0.28)
    assert float(a1) > float(b1)
    assert float(a2) == pytest.approx(2 * float(a1), rel=1e-12)  # a ~ N^(1/3)
    # Swapping the curvatures swaps the axes.
    a3, b3 = rc.hertz_semi_axes(1 / 0.3, 1 / 0.46, 8e4, 2.1e11, 0.28)
    assert float(a3) == pytest.approx(float(b1), rel=1e-9)
    assert float(b3) == pytest.approx(float(a1), rel=1e-9)


def _csv_rows():
    if not KALKER_CSV.exists():
        pytest.skip("shared Kalker CSV not available")
    rows = []
    for line in KALKER_CSV.read_text().splitlines():
        if line.startswith("#") or line.startswith("case"):
            continue
        case, g, *vals = line.split(",")
        a_over_b = float(g) if case == "a<b" else 1.0 / float(g)
        rows.append((case, float(g), a_over_b, np.array(vals, dtype=float).reshape(3, 3)))
    return rows


def test_kalker_interpolation_reproduces_table_rows():
    for case, g, a_over_b, vals in _csv_rows():
        for k, nu in enumerate((0.0, 0.25, 0.5)):
            c11, c22, c23, _ = rc.kalker_coefficients(a_over_b, nu)
            expected = vals[:, k].copy()
            if case == "a<b" and g == 0.8 and nu == 0.25:
                # The suspect source entry (1.15); the published table reads 1.25 (data README).
                assert expected[2] == pytest.approx(1.15)
                expected[2] = 1.25
            np.testing.assert_allclose([c11, c22, c23], expected, rtol=1e-12,
                                       err_msg=f"{case} g={g} nu={nu}")


def test_kalker_c33_rows_and_properties():
    # Published C33 at a/b = 1 (Kalker 1967): 1.21, 1.19, 1.16 for nu = 0, 0.25, 0.5.
    for nu, c in ((0.0, 1.21), (0.25, 1.19), (0.5, 1.16)):
        assert float(rc.kalker_coefficients(1.0, nu)[3]) == pytest.approx(c, rel=1e-12)
    # At nu = 0 the longitudinal and lateral coefficients coincide (Kalker).
    ab = np.geomspace(0.1, 10.0, 37)
    c11, c22, _, _ = rc.kalker_coefficients(ab, 0.0)
    np.testing.assert_allclose(c11, c22, rtol=1e-12)


def test_kalker_interpolation_between_rows_is_smooth_and_bounded():
    ab = np.linspace(0.1, 10.0, 2001)
    for nu in (0.0, 0.25, 0.28, 0.5):
        c11, c22, c23, _ = rc.kalker_coefficients(ab, nu)
        # C22 and C23 grow monotonically with a/b over the whole table, and so does C11 except
        # at nu = 0.5, whose table column dips (4.85, 4.81, 4.80, 4.82 for a/b = 0.1 .. 0.4).
        for c in (c22, c23) + ((c11,) if nu < 0.5 else ()):
            assert np.all(np.diff(np.asarray(c)) > 0)
    # Parabola in nu through the nodes: at nu = 0.28 between the 0.25 and 0.5 columns.
    c11 = float(rc.kalker_coefficients(1.0, 0.28)[0])
    assert 4.12 < c11 < 5.20
    grad = jax.grad(lambda r: rc.kalker_coefficients(r, 0.28)[1])(0.73)
    fd = (rc.kalker_coefficients(0.73 + 1e-6, 0.28)[1]
          - rc.kalker_coefficients(0.73 - 1e-6, 0.28)[1]) / 2e-6
    assert float(grad) == pytest.approx(float(fd), rel=1e-6)
