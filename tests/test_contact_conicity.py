"""Equivalent conicity (EN 15302 Annex B and C) against closed-form results."""

import numpy as np
import pytest
from scipy.special import ellipk

import railjax.contact as rc

Y = np.linspace(-0.008, 0.008, 161)
R0, E = 0.46, 0.75


def test_annex_b_matches_the_duffing_wavelength():
    # delta_r = 2 lam y + c y^3 turns Klingel's equation into Duffing's,
    # y'' + alpha y + beta y^3 = 0 with alpha = lam / (e r0), beta = c / (2 e r0). From y = A,
    # y' = 0 the period is 4 K(m) / sqrt(alpha + beta A^2), m = beta A^2 / (2 (alpha + beta A^2)).
    lam, c = 0.15, 1.0e4
    amps = np.array([0.001, 0.003, 0.006])
    got = rc.equivalent_conicity(Y, 2 * lam * Y + c * Y**3, amps, rc.KinematicIntegration(),
                                 r0=R0, contact_half_distance=E)
    alpha, beta = lam / (E * R0), c / (2 * E * R0)
    w2 = alpha + beta * amps**2
    wavelength = 4 * ellipk(beta * amps**2 / (2 * w2)) / np.sqrt(w2)
    expected = E * R0 * (2 * np.pi / wavelength) ** 2
    np.testing.assert_allclose(got, expected, rtol=1e-7)
    assert expected[-1] > 1.5 * lam  # strongly nonlinear at the largest amplitude


def test_annex_c_matches_the_least_squares_slope():
    # Least squares of y^3 on y over [-A, A] has slope 3 A^2 / 5, and an even term (y^2) none:
    # tan(gamma_e) = lam + 3 c A^2 / 10 for delta_r = 2 lam y + d y^2 + c y^3.
    lam, c, d = 0.15, 1.0e4, 30.0
    amps = np.array([0.001, 0.003, 0.006])
    got = rc.equivalent_conicity(Y, 2 * lam * Y + d * Y**2 + c * Y**3, amps,
                                 rc.LinearRegression())
    np.testing.assert_allclose(got, lam + 0.3 * c * amps**2, rtol=1e-6)


def test_bad_input():
    with pytest.raises(ValueError, match="amplitudes"):
        rc.equivalent_conicity(Y, 0.1 * Y, 0.02)
    with pytest.raises(ValueError, match="increasing"):
        rc.equivalent_conicity(Y[::-1], 0.1 * Y, 0.002)
    with pytest.raises(ValueError, match="finite"):
        rc.equivalent_conicity(Y, np.where(Y > 0, np.nan, Y), 0.002)
