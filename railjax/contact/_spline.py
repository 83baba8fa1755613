"""C2 cubic splines in pure JAX: the interpolant behind profiles, contact tables, Kalker's table.

Natural cubic splines (zero second derivative at both ends), fitted by one tridiagonal solve, so
fitting and evaluation are both differentiable. Two knot layouts share the same coefficient
format: a uniform grid (evaluation by index arithmetic, O(1), used inside vector fields) and a
general strictly increasing grid (evaluation by `searchsorted`, used for small tables).
"""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.lax.linalg import tridiagonal_solve
from jaxtyping import Array, Float


def _natural_second_derivatives(h: Float[Array, " m"], values: Float[Array, "n ..."]):
    """Second derivatives M of the natural cubic spline through `values` at knots with gaps `h`."""
    n = values.shape[0]
    flat = values.reshape(n, -1)
    slopes = (flat[1:] - flat[:-1]) / h[:, None]
    rhs = 6.0 * (slopes[1:] - slopes[:-1])
    # Interior equations h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i + h_i M_{i+1} = rhs_i;
    # the boundary rows are M_0 = M_{n-1} = 0 (natural end conditions).
    zero = jnp.zeros((1,), dtype=h.dtype)
    one = jnp.ones((1,), dtype=h.dtype)
    dl = jnp.concatenate([zero, h[:-1], zero])
    d = jnp.concatenate([one, 2.0 * (h[:-1] + h[1:]), one])
    du = jnp.concatenate([zero, h[1:], zero])
    b = jnp.concatenate([jnp.zeros_like(flat[:1]), rhs, jnp.zeros_like(flat[:1])], axis=0)
    m = tridiagonal_solve(dl, d, du, b)
    return flat, m


@jax.jit
def _coefficients(h, values):
    """Per-interval power-basis coefficients `c[i, p]` of `(x - x_i)^p`, shape (n-1, 4, *k)."""
    flat, m = _natural_second_derivatives(h, values)
    hh = h[:, None]
    c0 = flat[:-1]
    c1 = (flat[1:] - flat[:-1]) / hh - hh * (2.0 * m[:-1] + m[1:]) / 6.0
    c2 = 0.5 * m[:-1]
    c3 = (m[1:] - m[:-1]) / (6.0 * hh)
    coef = jnp.stack([c0, c1, c2, c3], axis=1)
    return coef.reshape((h.shape[0], 4) + values.shape[1:])


def _horner(coef, t, derivative: int):
    """Evaluate the local cubic (coef shape (4, *k)) or its derivative at offset t."""
    c0, c1, c2, c3 = coef[0], coef[1], coef[2], coef[3]
    t = jnp.reshape(t, t.shape + (1,) * (c0.ndim - t.ndim)) if c0.ndim > t.ndim else t
    if derivative == 0:
        return c0 + t * (c1 + t * (c2 + t * c3))
    if derivative == 1:
        return c1 + t * (2.0 * c2 + 3.0 * t * c3)
    if derivative == 2:
        return 2.0 * c2 + 6.0 * t * c3
    raise ValueError(f"derivative must be 0, 1 or 2, got {derivative}")


class UniformSpline(eqx.Module):
    """Natural cubic spline on the uniform grid `x0 + h * i`, possibly with several channels.

    Evaluation costs one index computation and one gather, independent of the number of knots,
    which is what makes the contact tables cheap inside a vector field. Outside the grid the
    argument is clipped to the end knots (the spline is held constant there).

    **Arguments:**

    - `x0`: first knot.
    - `h`: knot spacing (> 0).
    - `coef`: power-basis coefficients, shape `(n - 1, 4, *channels)`.
    """

    x0: Float[Array, ""]
    h: Float[Array, ""]
    coef: Float[Array, "n_1 4 ..."]

    @classmethod
    def fit(cls, x0, h, values) -> "UniformSpline":
        """Interpolate `values` (shape `(n, *channels)`, n >= 3) at knots `x0 + h * arange(n)`."""
        values = jnp.asarray(values, dtype=float)
        if values.shape[0] < 3:
            raise ValueError(f"a spline needs at least 3 knots, got {values.shape[0]}")
        x0 = jnp.asarray(x0, dtype=float)
        h = jnp.asarray(h, dtype=float)
        gaps = jnp.full((values.shape[0] - 1,), h)
        return cls(x0, h, _coefficients(gaps, values))

    @property
    def num_knots(self) -> int:
        return self.coef.shape[0] + 1

    @property
    def x_min(self):
        return self.x0

    @property
    def x_max(self):
        return self.x0 + self.h * (self.coef.shape[0])

    @eqx.filter_jit
    def __call__(self, x, derivative: int = 0):
        """Value (or `derivative`-th derivative, 0, 1 or 2) at `x` (any shape).

        Jitted (one compile per shape when called eagerly; inlined under an outer `jit`).
        """
        x = jnp.asarray(x, dtype=float)
        n_int = self.coef.shape[0]
        s = jnp.clip((x - self.x0) / self.h, 0.0, float(n_int))
        i = jnp.clip(jnp.floor(s).astype(jnp.int32), 0, n_int - 1)
        t = (s - i) * self.h
        local = jnp.moveaxis(self.coef[i], x.ndim, 0)
        out = _horner(local, t, derivative)
        # Held constant outside the grid: derivatives vanish there.
        if derivative > 0:
            inside = (x >= self.x0) & (x <= self.x_max)
            inside = jnp.reshape(inside, inside.shape + (1,) * (out.ndim - inside.ndim))
            out = jnp.where(inside, out, 0.0)
        return out


class Spline(eqx.Module):
    """Natural cubic spline on strictly increasing knots `x` (evaluated with `searchsorted`).

    Used for small tables (Kalker's coefficients over log(a/b)) and for fitting measured profile
    points before they are resampled on a uniform grid. Outside the knots the end cubic is
    continued (no clipping), so the caller decides what extrapolation means.

    **Arguments:**

    - `x`: knots, strictly increasing, shape `(n,)`.
    - `coef`: coefficients, shape `(n - 1, 4, *channels)`.
    """

    x: Float[Array, " n"]
    coef: Float[Array, "n_1 4 ..."]

    @classmethod
    def fit(cls, x, values) -> "Spline":
        """Interpolate `values` (shape `(n, *channels)`) at the strictly increasing knots `x`."""
        x = jnp.asarray(x, dtype=float)
        values = jnp.asarray(values, dtype=float)
        if x.ndim != 1 or x.shape[0] != values.shape[0] or x.shape[0] < 3:
            raise ValueError("spline knots must be 1-D, at least 3, one per value row")
        return cls(x, _coefficients(jnp.diff(x), values))

    def __call__(self, x, derivative: int = 0):
        x = jnp.asarray(x, dtype=float)
        n_int = self.coef.shape[0]
        i = jnp.clip(jnp.searchsorted(self.x, x, side="right") - 1, 0, n_int - 1)
        t = x - self.x[i]
        local = jnp.moveaxis(self.coef[i], x.ndim, 0)
        return _horner(local, t, derivative)


@functools.partial(jax.jit, static_argnums=(1, 2))
def gaussian_smooth(values: Float[Array, "n ..."], h: float, width: float):
    """Convolve uniformly sampled `values` (along axis 0) with a unit-mass Gaussian of std `width`.

    The ends are padded with the end values ("nearest"), so a constant stays constant. A
    `width` of 0 returns the input unchanged.
    """
    if width == 0.0:
        return values
    half = int(np.ceil(4.0 * width / h))
    offsets = np.arange(-half, half + 1, dtype=float) * h
    kernel = np.exp(-0.5 * (offsets / width) ** 2)
    kernel = jnp.asarray(kernel / np.sum(kernel), dtype=float)
    flat = values.reshape(values.shape[0], -1)
    padded = jnp.concatenate(
        [jnp.repeat(flat[:1], half, axis=0), flat, jnp.repeat(flat[-1:], half, axis=0)], axis=0
    )
    smooth = jax.vmap(lambda col: jnp.convolve(col, kernel, mode="valid"), in_axes=1, out_axes=1)
    return smooth(padded).reshape(values.shape)


def natural_spline_coefficients_np(x, values):
    """NumPy twin of the spline fit (Thomas algorithm), for host-side preprocessing.

    Used where no JAX work is wanted (constant tables at import time) or where resampling on
    the host lets one compiled function serve inputs of any length.
    """
    x = np.asarray(x, dtype=float)
    values = np.asarray(values, dtype=float)
    n = x.shape[0]
    flat = values.reshape(n, -1)
    h = np.diff(x)
    slopes = (flat[1:] - flat[:-1]) / h[:, None]
    # Interior unknowns M_1 .. M_{n-2}; natural ends M_0 = M_{n-1} = 0.
    diag = 2.0 * (h[:-1] + h[1:])
    rhs = 6.0 * (slopes[1:] - slopes[:-1])
    m_in = np.zeros_like(rhs)
    if rhs.shape[0] > 0:
        c = np.zeros(rhs.shape[0])
        d = np.zeros_like(rhs)
        c[0], d[0] = h[1] / diag[0], rhs[0] / diag[0]
        for i in range(1, rhs.shape[0]):
            denom = diag[i] - h[i] * c[i - 1]
            c[i] = h[i + 1] / denom if i + 1 < h.shape[0] else 0.0
            d[i] = (rhs[i] - h[i] * d[i - 1]) / denom
        m_in[-1] = d[-1]
        for i in range(rhs.shape[0] - 2, -1, -1):
            m_in[i] = d[i] - c[i] * m_in[i + 1]
    zero = np.zeros_like(flat[:1])
    m = np.concatenate([zero, m_in, zero])
    hh = h[:, None]
    coef = np.stack([flat[:-1], slopes - hh * (2.0 * m[:-1] + m[1:]) / 6.0, 0.5 * m[:-1],
                     (m[1:] - m[:-1]) / (6.0 * hh)], axis=1)
    return coef.reshape((n - 1, 4) + values.shape[1:])


def eval_spline_np(x, coef, xq):
    """Evaluate a `natural_spline_coefficients_np` spline at `xq` (NumPy, end cubics extended)."""
    x = np.asarray(x, dtype=float)
    xq = np.asarray(xq, dtype=float)
    i = np.clip(np.searchsorted(x, xq, side="right") - 1, 0, x.shape[0] - 2)
    t = (xq - x[i]).reshape(xq.shape + (1,) * (coef.ndim - 2))
    c = coef[i]
    return c[:, 0] + t * (c[:, 1] + t * (c[:, 2] + t * c[:, 3]))
