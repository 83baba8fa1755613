"""Equivalent conicity tan(gamma_e) from a rolling-radius difference function (EN 15302).

??? cite "References"

    EN 15302:2008+A1:2010, *Railway applications - Method for determining the equivalent
    conicity*, CEN. Annex B: integration of the linearised wheelset equation with the
    nonlinear delta_r function; Annex C: linear regression of the delta_r function.
    UIC 519 (2004), *Method for determining the equivalent conicity*.
    W. Klingel, "Über den Lauf der Eisenbahnwagen auf gerader Bahn", Organ für die
    Fortschritte des Eisenbahnwesens 20 (1883) 113-123 (wavelength 2 pi sqrt(e r0 / lambda)).
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._misc import check_float64
from ._spline import UniformSpline, eval_spline_np, natural_spline_coefficients_np

_RESAMPLE = 4001  # delta_r is resampled on this many points before the jitted methods


class AbstractConicityMethod(eqx.Module):
    """How `equivalent_conicity` turns delta_r(y) into tan(gamma_e) at one amplitude."""

    @abc.abstractmethod
    def __call__(self, delta_r: UniformSpline, amplitude, r0, contact_half_distance, lam_guess):
        raise NotImplementedError


class LinearRegression(AbstractConicityMethod):
    """EN 15302 Annex C: tan(gamma_e) is half the slope of the least-squares line of delta_r.

    The line `delta_r ~ c + 2 tan(gamma_e) y` is fitted over `-amplitude <= y <= amplitude`
    (uniform weight, trapezoidal quadrature on `num_points` points of the interpolated
    delta_r). Exact for a conical profile.

    **Arguments:**

    - `num_points`: quadrature points over [-amplitude, amplitude].
    """

    num_points: int = 2001

    def __call__(self, delta_r, amplitude, r0, contact_half_distance, lam_guess):
        s = jnp.linspace(-1.0, 1.0, self.num_points)
        w = jnp.ones_like(s).at[0].set(0.5).at[-1].set(0.5)
        y = amplitude * s
        d = delta_r(y)
        y_mean = jnp.sum(w * y) / jnp.sum(w)
        d_mean = jnp.sum(w * d) / jnp.sum(w)
        slope = jnp.sum(w * (y - y_mean) * (d - d_mean)) / jnp.sum(w * (y - y_mean) ** 2)
        return 0.5 * slope


class KinematicIntegration(AbstractConicityMethod):
    """EN 15302 Annex B: wavelength of the nonlinear kinematic wheelset motion.

    Integrates Klingel's kinematic equation with the nonlinear rolling-radius difference,
    `y''(x) = -delta_r(y) / (2 e r0)` (x: distance along the track), from `y(0) = amplitude`,
    `y'(0) = 0`, by classical Runge-Kutta (fixed step), and measures the wavelength L between
    the first two downward zero crossings (cubic Hermite interpolation between steps). Then
    `tan(gamma_e) = e r0 (2 pi / L)^2`, which equals lambda for `delta_r = 2 lambda y`.

    **Arguments:**

    - `steps_per_wavelength`: RK4 steps per estimated wavelength (the estimate comes from
      Annex C); the integration runs over `span` estimated wavelengths.
    - `span`: length of the integration in estimated wavelengths (must contain two crossings).
    """

    steps_per_wavelength: int = 2000
    span: float = 3.0

    def __call__(self, delta_r, amplitude, r0, contact_half_distance, lam_guess):
        scale = 1.0 / (2.0 * contact_half_distance * r0)
        lam = jnp.maximum(lam_guess, 1e-4)
        wavelength = 2.0 * jnp.pi * jnp.sqrt(contact_half_distance * r0 / lam)
        num = int(self.steps_per_wavelength * self.span)
        dx = wavelength * self.span / num

        def accel(y):
            return -scale * delta_r(y)

        def rk4(state, _):
            y, v = state
            k1y, k1v = v, accel(y)
            k2y, k2v = v + 0.5 * dx * k1v, accel(y + 0.5 * dx * k1y)
            k3y, k3v = v + 0.5 * dx * k2v, accel(y + 0.5 * dx * k2y)
            k4y, k4v = v + dx * k3v, accel(y + dx * k3y)
            new = (y + dx / 6.0 * (k1y + 2 * k2y + 2 * k3y + k4y),
                   v + dx / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v))
            return new, new

        start = (amplitude, jnp.zeros_like(amplitude))
        _, (ys, vs) = jax.lax.scan(rk4, start, None, length=num)
        ys = jnp.concatenate([amplitude[None], ys])
        vs = jnp.concatenate([jnp.zeros((1,)), vs])
        down = (ys[:-1] > 0) & (ys[1:] <= 0)
        idx = jnp.nonzero(down, size=2, fill_value=num - 1)[0]
        x1, x2 = (_hermite_root(ys, vs, i, dx) for i in idx)
        length = x2 - x1
        length = jnp.where(jnp.sum(down) >= 2, length, jnp.nan)
        return contact_half_distance * r0 * (2.0 * jnp.pi / length) ** 2


def _hermite_root(ys, vs, i, dx):
    """Position of the zero of the cubic Hermite interpolant on step i (Newton from linear)."""
    y0, y1, v0, v1 = ys[i], ys[i + 1], vs[i] * dx, vs[i + 1] * dx

    def p(t):
        h00, h10 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t
        h01, h11 = -2 * t**3 + 3 * t**2, t**3 - t**2
        return h00 * y0 + h10 * v0 + h01 * y1 + h11 * v1

    def dp(t):
        return ((6 * t**2 - 6 * t) * (y0 - y1) + (3 * t**2 - 4 * t + 1) * v0
                + (3 * t**2 - 2 * t) * v1)

    t = jnp.clip(y0 / (y0 - y1), 0.0, 1.0)
    for _ in range(4):
        t = jnp.clip(t - p(t) / dp(t), 0.0, 1.0)
    return (i + t) * dx


def equivalent_conicity(y, delta_r, amplitude, method: AbstractConicityMethod | None = None, *,
                        r0=0.46, contact_half_distance=0.75):
    """Equivalent conicity tan(gamma_e) of a rolling-radius difference function (EN 15302).

    **Arguments:**

    - `y`: lateral shifts (m), strictly increasing, covering `[-max(amplitude), max(amplitude)]`.
    - `delta_r`: rolling-radius difference `r_left - r_right` at `y` (m).
    - `amplitude`: wheelset amplitude(s) y_hat (m, > 0), scalar or 1-D array.
    - `method`: `KinematicIntegration()` (Annex B, default) or `LinearRegression()` (Annex C).
    - `r0`: nominal rolling radius (m); `contact_half_distance`: e (m), half the lateral
      distance between the contact points (used by Annex B only).

    **Returns:**

    tan(gamma_e), same shape as `amplitude`.

    **Raises:**

    `ValueError` if the data are not finite, `y` is not increasing, or an amplitude is not
    positive or exceeds the range of `y`.
    """
    check_float64("equivalent_conicity")
    method = KinematicIntegration() if method is None else method
    y = np.asarray(y, dtype=float)
    delta_r = np.asarray(delta_r, dtype=float)
    amp = np.asarray(amplitude, dtype=float)
    if y.ndim != 1 or y.shape != delta_r.shape or y.size < 4:
        raise ValueError("y and delta_r must be 1-D arrays of equal length (>= 4)")
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(delta_r))):
        raise ValueError("y and delta_r must be finite")
    if not np.all(np.diff(y) > 0):
        raise ValueError("y must be strictly increasing")
    if np.any(amp <= 0) or np.any(amp > min(-y[0], y[-1])):
        raise ValueError(f"amplitudes must lie in (0, {min(-y[0], y[-1])}] m (the y range), "
                         f"got {amp}")
    # Host-side cubic resampling onto a fixed grid: one compiled function for any input length.
    grid = np.linspace(y[0], y[-1], _RESAMPLE)
    values = eval_spline_np(y, natural_spline_coefficients_np(y, delta_r), grid)
    # Amplitudes padded to a multiple of 16 (repeating the last): few distinct compiled shapes.
    flat = amp.reshape(-1)
    padded = np.concatenate([flat, np.full((-flat.size) % 16, flat[-1])])
    out = _conicity(jnp.asarray(grid[0]), jnp.asarray(grid[1] - grid[0]), jnp.asarray(values),
                    jnp.asarray(padded), method, jnp.asarray(r0, dtype=float),
                    jnp.asarray(contact_half_distance, dtype=float))
    return out[: flat.size].reshape(amp.shape)


@eqx.filter_jit
def _conicity(y0, h, values, amp, method, r0, e):
    spline = UniformSpline.fit(y0, h, values)
    flat = amp.reshape(-1)

    def one(a):
        guess = LinearRegression()(spline, a, r0, e, None)
        return method(spline, a, r0, e, guess)

    return jax.vmap(one)(flat).reshape(amp.shape)


def table_conicity(table, amplitude, method: AbstractConicityMethod | None = None):
    """Equivalent conicity of a `ContactTable` (profiles -> tan(gamma_e) in one call).

    Uses the table's raw rigid delta_r (not the smoothed one), its mean nominal radius r0 and
    the half distance e between the two contact points at y = 0.

    **Arguments:**

    - `table`: a `ContactTable` from `contact_geometry`.
    - `amplitude`, `method`: as in `equivalent_conicity`.

    **Returns:**

    tan(gamma_e), same shape as `amplitude`.
    """
    rigid = table.rigid()
    y = np.asarray(table.y)
    i0 = int(np.argmin(np.abs(y)))
    track_l = float(table.left.rail_pos) + float(rigid.left.y_rail[i0])
    track_r = float(table.right.rail_pos) + float(rigid.right.y_rail[i0])
    r0 = 0.5 * (float(table.left.r0) + float(table.right.r0))
    return equivalent_conicity(y, np.asarray(rigid.delta_r), amplitude, method, r0=r0,
                               contact_half_distance=0.5 * (track_l + track_r))
