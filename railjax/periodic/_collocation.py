"""Periodic orbits by orthogonal collocation at Radau IIA points: the small-and-stiff path.

Shooting integrates one period per residual; on a stiff problem every period costs an
implicit solver's hundreds of steps (the exact problem with `z' = -1000 (z - r^2)`: 842
Kvaerno5 steps at rtol 1e-8, about 45 us each here). Collocation, the discretisation of
AUTO-07p (Doedel et al.) and MATCONT, replaces the integration by one algebraic system: the
period `[0, T]` is cut into `N` equal intervals, on each the orbit is a polynomial of degree
`m` that satisfies the ODE at `m` collocation points, and Newton's method solves for all of
them at once. Its cost does not depend on the stiffness.

The collocation points are those of the Radau IIA method (Hairer & Wanner, *Solving ODEs
II*, sec. IV.5): `c_m = 1`, so the interval's last collocation value is the next interval's
start, and the method is L-stable. AUTO-07p collocates at Gauss points, whose
stability function tends to `(-1)^m` for a fast decaying mode: its multiplier
`exp(-1000 T) ~ 0` of the stiff problem comes out as 0.078 (benchmarks/README.md,
`compare/`); Radau's tends to 0, and the fast multipliers come out at round-off. At the
mesh points Radau IIA with `m` stages has order `2 m - 1` (superconvergence).

Unknowns `u = concat(Y.ravel(), [T])`, `Y` of shape `(N, m, n)`: `Y[j, k]` is the orbit at
`tau = (j + c_k) / N` of the normalised time `tau = t / T`. With `y_j = Y[j - 1, m - 1]` the
start of interval `j` (and `y_0 = Y[N - 1, m - 1]`, periodicity), the residual is the Radau
IIA step in stage form

    Y[j, k] - y_j - (T / N) sum_l a_kl f(Y[j, l]) = 0,

plus the phase condition `section(y_0) = 0` that single shooting has: the orbit's point at
`t = 0` lies on the Poincare section, so a branch by collocation has the same `y0` and
period as one by shooting.

The Floquet multipliers are those of the discrete period map: on interval `j` the
linearised step is `K_j dY_j = (1 (x) I) dy_j` with `K_j = I - (T / N) (A (x) I) diag(J_jl)`,
`J_jl = df/dy(Y[j, l])`, its transfer matrix `P_j` the last block row of
`K_j^{-1} (1 (x) I)`, and the monodromy is `P_{N-1} ... P_0`.
"""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array, Float, Lens, Params, VectorField
from ..continuation._newton import FullNewton
from ..continuation._problem import AbstractContinuationProblem, set_param
from ..stability._floquet import floquet_multipliers
from ._section import PoincareSection


def _lagrange(nodes: np.ndarray, col: int) -> np.polynomial.Polynomial:
    """The Lagrange basis polynomial of `nodes` that is 1 at `nodes[col]`."""
    others = np.delete(nodes, col)
    basis = np.polynomial.Polynomial.fromroots(others) if others.size else \
        np.polynomial.Polynomial([1.0])
    return basis / basis(nodes[col])


@functools.cache
def radau_tableau(m: int) -> tuple[np.ndarray, np.ndarray]:
    """`(c, A)` of the `m`-stage Radau IIA method (`c` the nodes on `(0, 1]`, `c_m = 1`).

    The nodes are the zeros of `P_m(2x - 1) - P_{m-1}(2x - 1)` (Legendre polynomials);
    `a_kl = int_0^{c_k} L_l`, `L_l` the Lagrange basis on the nodes.
    """
    if m < 1:
        raise ValueError(f"the collocation degree must be at least 1, got {m}")
    coef = np.zeros(m + 1)
    coef[m], coef[m - 1] = 1.0, -1.0
    c = np.sort(np.polynomial.legendre.Legendre(coef, domain=[0.0, 1.0]).roots().real)
    c[-1] = 1.0
    a = np.empty((m, m))
    for col in range(m):
        prim = _lagrange(c, col).integ()
        a[:, col] = prim(c) - prim(0.0)
    return c, a


@functools.cache
def _interpolation(m: int, num: int) -> tuple[np.ndarray, np.ndarray]:
    """`(L, dL)`: the Lagrange basis on the nodes `(0, c_1, ..., c_m)` and its derivative,
    evaluated at `num + 1` equispaced points of `[0, 1]`: rows points, columns nodes."""
    c, _ = radau_tableau(m)
    nodes = np.concatenate([[0.0], c])
    x = np.linspace(0.0, 1.0, num + 1)
    vals, ders = np.empty((x.size, m + 1)), np.empty((x.size, m + 1))
    for col in range(m + 1):
        basis = _lagrange(nodes, col)
        vals[:, col], ders[:, col] = basis(x), basis.deriv()(x)
    return vals, ders


class Collocation(eqx.Module):
    """Orthogonal collocation for `continue_cycles(method=...)`.

    **Arguments:**

    - `intervals`: `N`, equal intervals of the period (the mesh is fixed: no adaptation).
    - `degree`: `m`, the polynomial degree on each interval (Radau IIA points; order
      `2 m - 1` at the mesh points).

    The corrector solves dense linear systems of `N m n + 2` unknowns: meant for small
    systems (a few to about twenty states); a vehicle model is shot (`"shooting"`).
    """

    intervals: int = eqx.field(default=16, static=True)
    degree: int = eqx.field(default=6, static=True)

    def __check_init__(self):
        if not isinstance(self.intervals, int) or self.intervals < 2:
            raise ValueError(f"Collocation.intervals must be an int >= 2, got {self.intervals!r}")
        if not isinstance(self.degree, int) or not 1 <= self.degree <= 12:
            raise ValueError(f"Collocation.degree must be an int in [1, 12], got {self.degree!r}")


def _split(u, shape):
    return u[:-1].reshape(shape), u[-1]


@functools.cache
def _coupling(shape) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of the `-I` blocks of `G_u` that couple interval `j`'s
    stages to its start `y_j = Y[j - 1, m - 1]` (in the flattened `(N, m, n)` order)."""
    n_int, m, n = shape
    j, k, alpha = np.meshgrid(np.arange(n_int), np.arange(m), np.arange(n), indexing="ij")
    rows = (j * m + k) * n + alpha
    cols = (((j - 1) % n_int) * m + (m - 1)) * n + alpha
    return rows.reshape(-1), cols.reshape(-1)


class CollocationProblem(AbstractContinuationProblem):
    """Periodic orbits of `f(t, y, params)` by Radau IIA collocation, in `where(params)`.

    **Arguments:** `vector_field`, `params`, `where`, `section` as for `CycleProblem`;
    `num_states` (`n`) and `scheme` (a `Collocation`). The unknowns are
    `u = concat(Y.ravel(), [T])` (module docstring).

    `observe(u, p, jac_u)` returns `{"multipliers", "period", "amplitude"}`: the multipliers
    of the discrete period map, the amplitude `max_t |y_i(t)|` of the collocation
    polynomials (sampled, then refined by Newton on their derivative).
    """

    vector_field: VectorField = eqx.field(static=True)
    params: Params
    where: Lens = eqx.field(static=True)
    section: PoincareSection
    num_states: int = eqx.field(static=True)
    scheme: Collocation = Collocation()
    amplitude_points: int = eqx.field(default=8, static=True)

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.scheme.intervals, self.scheme.degree, self.num_states)

    @property
    def num_unknowns(self) -> int:
        return int(np.prod(self.shape)) + 1

    def params_at(self, p) -> Params:
        return set_param(self.params, self.where, p)

    def _times(self, period):
        c, _ = radau_tableau(self.scheme.degree)
        grid = (np.arange(self.scheme.intervals)[:, None] + c[None, :]) / self.scheme.intervals
        return period * jnp.asarray(grid)

    def _field(self, ys, period, p):
        """`f` at every collocation point: `ys` `(N, m, n)`."""
        par = self.params_at(p)
        t = self._times(period)
        flat = jax.vmap(lambda ti, yi: self.vector_field(ti, yi, par))(
            t.reshape(-1), ys.reshape(-1, self.num_states))
        return flat.reshape(ys.shape)

    def residual(self, u, p):
        ys, period = _split(u, self.shape)
        _, a = radau_tableau(self.scheme.degree)
        h = period / self.scheme.intervals
        starts = jnp.roll(ys[:, -1], 1, axis=0)  # y_j = Y[j - 1, m - 1], y_0 = Y[N - 1, m - 1]
        fy = self._field(ys, period, p)
        res = ys - starts[:, None, :] - h * jnp.einsum("kl,jln->jkn", jnp.asarray(a), fy)
        return jnp.concatenate([res.reshape(-1), self.section(ys[-1, -1])[None]])

    def _interval_blocks(self, ys, period, p):
        """`K_j = I - (T / N) (A (x) I) diag(J_jl)`, `(N, m n, m n)`: interval `j`'s diagonal
        block of `G_u` (rows `(k, alpha)`, columns `(l, beta)`), whose inverse also gives the
        transfer matrix of the linearised step."""
        n_int, m, n = self.shape
        _, a = radau_tableau(m)
        par = self.params_at(p)
        t = self._times(period).reshape(-1)
        jac = jax.vmap(lambda ti, yi: jax.jacfwd(lambda y: self.vector_field(ti, y, par))(yi))(
            t, ys.reshape(-1, n)).reshape(n_int, m, n, n)
        h = period / n_int
        return jnp.eye(m * n, dtype=ys.dtype)[None] - h * jnp.einsum(
            "kl,jlab->jkalb", jnp.asarray(a), jac).reshape(n_int, m * n, m * n)

    def residual_and_jacobian(self, u, p):
        """`(G, [G_u | G_p])` with `G_u` assembled from its blocks: `df/dy` at the `N m`
        collocation points (`n` tangents each) instead of `N m n + 2` tangents of the whole
        residual; the period and parameter columns by one `jvp` each."""
        ys, period = _split(u, self.shape)
        n_int, m, n = self.shape
        blocks = self._interval_blocks(ys, period, p)
        size = n_int * m * n
        g_y = jax.scipy.linalg.block_diag(*[blocks[j] for j in range(n_int)])
        rows, cols = _coupling(self.shape)
        g_y = g_y.at[rows, cols].add(-1.0)
        res, d_t = jax.jvp(lambda tt: self.residual(jnp.concatenate([u[:-1], tt[None]]), p),
                           (period,), (jnp.ones_like(period),))
        _, d_p = jax.jvp(lambda pp: self.residual(u, pp), (p,), (jnp.ones_like(p),))
        sec = jnp.zeros((size,), u.dtype).at[size - n:].set(jax.grad(self.section)(ys[-1, -1]))
        g_u = jnp.concatenate([
            jnp.concatenate([g_y, d_t[:-1, None]], axis=1),
            jnp.concatenate([sec, d_t[-1:]])[None],
        ])
        return res, jnp.concatenate([g_u, d_p[:, None]], axis=1)

    def corrector_jacobian(self) -> FullNewton:
        """PALC's default Jacobian rule on this problem: Newton's method, a fresh Jacobian
        per iteration (it costs a few residuals; the chord's extra iterations and its
        closing Newton step cost more than they save, and leave the points at the
        tolerance where Newton's quadratic last step polishes them)."""
        return FullNewton()

    def cycle_point(self, u):
        """`(y0, T)`: the orbit's point on the section and its period."""
        ys, period = _split(u, self.shape)
        return ys[-1, -1], period

    def monodromy(self, u, p) -> Float[Array, "n n"]:
        """The monodromy matrix of the discrete period map (module docstring)."""
        ys, period = _split(u, self.shape)
        _, m, n = self.shape
        ones = jnp.tile(jnp.eye(n, dtype=u.dtype), (m, 1))
        # P_j: the last block row of K_j^{-1} (1 (x) I).
        steps = jax.vmap(lambda k_j: jnp.linalg.solve(k_j, ones)[-n:])(
            self._interval_blocks(ys, period, p))

        def mul(acc, pj):
            return pj @ acc, None

        mono, _ = jax.lax.scan(mul, jnp.eye(n, dtype=u.dtype), steps)
        return mono

    def amplitude(self, u) -> Float[Array, " n"]:
        """`max_t |y_i(t)|` over the collocation polynomials."""
        ys, _ = _split(u, self.shape)
        n_int, m, n = self.shape
        starts = jnp.roll(ys[:, -1], 1, axis=0)
        nodes = jnp.concatenate([starts[:, None, :], ys], axis=1)  # (N, m + 1, n)
        vals, _ = _interpolation(m, self.amplitude_points)
        samples = jnp.einsum("qk,jkn->jqn", jnp.asarray(vals), nodes)  # (N, q, n)
        flat = jnp.abs(samples.reshape(-1, n))
        best = jnp.argmax(flat, axis=0)
        j = best // samples.shape[1]
        x0 = (best % samples.shape[1]) / self.amplitude_points
        c, _ = radau_tableau(m)
        knots = np.concatenate([[0.0], c])

        def poly(coef, x):  # the interval's interpolant at x in [0, 1] (Lagrange form)
            out = 0.0
            for col in range(m + 1):
                others = [i for i in range(m + 1) if i != col]
                num = functools.reduce(lambda acc, i: acc * (x - knots[i]), others, 1.0)
                den = float(np.prod([knots[col] - knots[i] for i in others]))
                out = out + coef[col] * num / den
            return out

        def refine(i):
            coef = nodes[j[i], :, i]
            d1 = jax.grad(lambda x: poly(coef, x))

            def newton(_, x):
                g, dg = jax.jvp(d1, (x,), (jnp.ones_like(x),))
                step = jnp.where(dg != 0, g / jnp.where(dg == 0, 1.0, dg), 0.0)
                return jnp.clip(x - step, 0.0, 1.0)

            x = jax.lax.fori_loop(0, 4, newton, x0[i])
            return jnp.maximum(flat[best[i], i], jnp.abs(poly(coef, x)))

        return jax.vmap(refine)(jnp.arange(n))

    def observe(self, u, p, jac_u):
        del jac_u
        _, period = _split(u, self.shape)
        mu = floquet_multipliers(self.monodromy(u, p))
        return {"multipliers": mu, "period": period, "amplitude": self.amplitude(u)}


def collocation_guess(orbit, period, scheme: Collocation) -> np.ndarray:
    """The unknowns `u` from `orbit(tau)`, `tau in [0, 1]` (vectorised: `(k,) -> (k, n)`),
    the orbit in normalised time starting on the section, and its period."""
    c, _ = radau_tableau(scheme.degree)
    tau = ((np.arange(scheme.intervals)[:, None] + c[None, :]) / scheme.intervals).reshape(-1)
    ys = np.asarray(orbit(tau), dtype=float)
    return np.concatenate([ys.reshape(-1), [float(period)]])
