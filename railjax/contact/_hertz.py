"""Hertz's elliptic contact: complete elliptic integrals, the coefficients m, n and the semi-axes.

??? cite "References"

    H. Hertz, "Über die Berührung fester elastischer Körper", J. reine angew. Math. 92 (1882)
    156-171. K.L. Johnson, *Contact Mechanics*, Cambridge University Press 1985, Sec. 4.2
    (eqs. 4.39-4.41). The classical m, n table: e.g. V.K. Garg, R.V. Dukkipati, *Dynamics of
    Railway Vehicle Systems*, Academic Press 1984, Table 5.1.
"""

import functools

import jax
import jax.numpy as jnp

# Both AGM recursions converge quadratically; 12 steps reach machine precision for b/a >= 1e-6.
_AGM_STEPS = 12
_BISECTION_STEPS = 60


def elliptic_ke(g):
    """Complete elliptic integrals K(e), E(e) of modulus e, given the complementary g = sqrt(1-e^2).

    Computed by the arithmetic-geometric mean (Abramowitz & Stegun 17.6): K = pi / (2 AGM(1, g))
    and E = K (1 - sum_n 2^(n-1) c_n^2). Pure JAX, differentiable, for 0 < g <= 1.
    """
    g = jnp.asarray(g, dtype=float)
    a, b = jnp.ones_like(g), g
    c2 = 1.0 - g * g
    total = 0.5 * c2
    weight = 0.5
    for _ in range(_AGM_STEPS):
        a, b, c = 0.5 * (a + b), jnp.sqrt(a * b), 0.5 * (a - b)
        weight = 2.0 * weight
        total = total + weight * c * c
    k = jnp.pi / (2.0 * a)
    return k, k * (1.0 - total)


def _curvature_ratio(g):
    """B/A of the Hertz problem with semi-axis ratio g = b/a <= 1 (Johnson eq. 4.39)."""
    k, e = elliptic_ke(g)
    return (e / (g * g) - k) / (k - e)


def _ratio_for(g):
    # Near g = 1 both numerator and denominator vanish like e^2; use the series limit there.
    g_safe = jnp.where(g > 1.0 - 1e-6, 0.5, g)
    exact = _curvature_ratio(g_safe)
    return jnp.where(g > 1.0 - 1e-6, 1.0 + 1.5 * (1.0 - g), exact)


def axis_ratio(theta):
    """Semi-axis ratio g = b/a <= 1 of the Hertz ellipse for the auxiliary angle `theta` (rad).

    `cos(theta) = |B - A| / (A + B)`; the value is found by bisection on log(g) and given the
    exact derivative by one implicit-function correction, so it is differentiable in `theta`.
    """
    theta = jnp.asarray(theta, dtype=float)
    target = jnp.log((1.0 + jnp.cos(theta)) / (1.0 - jnp.cos(theta)))

    def f(log_g):
        return jnp.log(_ratio_for(jnp.exp(log_g)))

    lo = jnp.full_like(theta, jnp.log(1e-6))
    hi = jnp.zeros_like(theta)
    t_stop = jax.lax.stop_gradient(target)

    def bisect(_, bounds):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        # f is decreasing in log g: f(mid) > target means the root lies above mid.
        above = f(mid) > t_stop
        return jnp.where(above, mid, lo), jnp.where(above, hi, mid)

    lo, hi = jax.lax.fori_loop(0, _BISECTION_STEPS, bisect, (lo, hi))
    root = jax.lax.stop_gradient(0.5 * (lo + hi))
    slope = jax.grad(lambda x: jnp.sum(f(x)))(root)
    return jnp.exp(root - (f(root) - target) / slope)


@jax.jit
def hertz_coefficients(theta):
    """Hertz's coefficients m, n for the auxiliary angle `theta` (rad, 0 < theta <= pi/2).

    With A, B the relative curvatures (A <= B), `cos(theta) = (B - A) / (A + B)`, the semi-axes
    are `a = m c`, `b = n c` with `c = (3 N (1 - nu^2) / (2 E (A + B)))^(1/3)` for two bodies of
    the same material; `a` lies along the direction of the smaller curvature A. From Johnson
    eq. 4.39 one gets `m = (2 E(e) / (pi g^2))^(1/3)`, `n = g m`, with `g = b / a`.
    Classical values: theta = 30 deg gives m = 2.731, n = 0.4931; 60 deg gives 1.486, 0.7171.

    **Arguments:**

    - `theta`: auxiliary angle (rad), any shape.

    **Returns:**

    `(m, n)`, arrays of the shape of `theta`.
    """
    g = axis_ratio(theta)
    _, e = elliptic_ke(g)
    m = (2.0 * e / (jnp.pi * g * g)) ** (1.0 / 3.0)
    return m, g * m


@functools.partial(jax.jit, static_argnames=("max_ratio",))
def hertz_semi_axes(curvature_x, curvature_y, normal_load, young, poisson_ratio,
                    max_ratio: float = 50.0):
    """Semi-axes (a along x = rolling direction, b along y) of a Hertz contact of like materials.

    `A = curvature_x / 2` and `B = curvature_y / 2` are the relative curvatures: `curvature_x`
    is the sum of both bodies' principal curvatures along the rolling direction (for a wheel on
    straight rail `cos(angle) / r`), `curvature_y` the sum of the lateral profile curvatures
    (each positive where convex). The curvature ratio is limited to `[1/max_ratio, max_ratio]`
    (a smooth clip), which bounds a/b where the lateral curvature sum goes to zero in conformal
    flange-root contact; the Kalker table itself stops at a/b = 0.1 and 10.

    **Arguments:**

    - `curvature_x`, `curvature_y`: curvature sums (1/m); `curvature_x > 0`.
    - `normal_load`: normal force (N, > 0).
    - `young`: Young's modulus (Pa); `poisson_ratio`: Poisson's ratio.
    - `max_ratio`: bound on the curvature ratio.

    **Returns:**

    `(a, b)` in metres.
    """
    a_cur = 0.5 * jnp.asarray(curvature_x, dtype=float)
    b_raw = 0.5 * jnp.asarray(curvature_y, dtype=float)
    # Smooth clip of log(B/A) into [-log(max_ratio), log(max_ratio)] (softplus corners).
    lim = jnp.log(max_ratio)
    # B/A > 0 enforced by a sharp softplus (exact to 1e-20 for B/A > 1); then log(B/A) is
    # clipped with softplus corners of width 1/10 (below 1e-8 for |log(B/A)| < lim - 1.8).
    ratio = jnp.logaddexp(b_raw / a_cur * 50.0, 0.0) / 50.0
    log_r = jnp.log(ratio)
    log_r = (log_r - jax.nn.softplus(10.0 * (log_r - lim)) / 10.0
             + jax.nn.softplus(10.0 * (-log_r - lim)) / 10.0)
    b_cur = a_cur * jnp.exp(log_r)
    total = a_cur + b_cur
    cos_theta = jnp.abs(b_cur - a_cur) / total
    theta = jnp.arccos(jnp.clip(cos_theta, 0.0, 1.0 - 1e-12))
    m, n = hertz_coefficients(jnp.maximum(theta, 1e-6))
    c = (3.0 * normal_load * (1.0 - poisson_ratio**2) / (2.0 * young * total)) ** (1.0 / 3.0)
    long_x = a_cur <= b_cur  # the long axis lies along the smaller curvature
    a = jnp.where(long_x, m, n) * c
    b = jnp.where(long_x, n, m) * c
    return a, b
