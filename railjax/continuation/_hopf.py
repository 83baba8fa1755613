"""Hopf points of equilibria: the standard extended system and the first Lyapunov coefficient.

For `y' = G(y, p)` a Hopf point has a pair of eigenvalues `+-i omega` of `A = G_y`. With
`q = q_r + i q_i`, the system in `(u, p, omega, q_r, q_i)` (size `3m + 2`) is

    G(u, p) = 0,  A q_r + omega q_i = 0,  A q_i - omega q_r = 0,  Im(c^H q) = 0,  Re(c^H q) = 1,

with a fixed complex reference vector `c`, which is regular at a generic Hopf point where
`c^H q != 0` (Griewank and Reddien 1983; Seydel 2010, sec. 5.6.2). This is the one Hopf
system of railjax: `locate_hopf` (equilibrium branches) and the direct critical-speed solves
(`rj.critical.linear_critical_speed`) both use it.
The first Lyapunov coefficient follows Kuznetsov (2004, eq. 3.20 and sec. 10.2.2):

    l1 = Re[ p^H C(q, q, qbar) - 2 p^H B(q, A^{-1} B(q, qbar))
             + p^H B(qbar, (2 i omega - A)^{-1} B(q, q)) ] / (2 omega),

with `A q = i omega q`, `A^T p = -i omega p`, `p^H q = 1`, `q^H q = 1`, and `B`, `C` the second
and third derivatives of `G`. `l1 < 0`: supercritical (a stable cycle is born); `l1 > 0`:
subcritical (an unstable cycle, the railway case of a nonlinear critical speed below the
linear one). The value depends on the normalisation `q^H q = 1`: for
`w' = (mu + i omega) w + c w |w|^2` written in Cartesian coordinates `w = x1 + i x2`,
`x = z q + conj(z q)` gives `w = sqrt(2) z` and so `l1 = 2 Re(c) / omega`.

??? cite "References"

    ```bibtex
    @book{kuznetsov2004,
      author = {Kuznetsov, Yu. A.}, title = {Elements of Applied Bifurcation Theory},
      publisher = {Springer}, edition = {3}, year = {2004}}
    @article{griewank1983,
      author = {Griewank, A. and Reddien, G.},
      title = {The calculation of {H}opf points by a direct method},
      journal = {IMA J. Numer. Anal.}, volume = {3}, pages = {295--303}, year = {1983}}
    ```
"""

import itertools

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from .._custom_types import Lens, VectorField
from ._locate import Located, _solve
from ._newton import value_and_jacfwd
from ._problem import AbstractContinuationProblem, EquilibriumProblem


def normalise_eigenvector(q):
    """Scale `q` to unit norm with `Re q . Im q = 0` and `|Re q| >= |Im q|`."""
    q = q / jnp.linalg.norm(q)
    # Rotate the phase so that real and imaginary parts are orthogonal (Re(q^T q) >= 0 real).
    s = jnp.sum(q * q)
    q = q * jnp.exp(-0.5j * jnp.angle(s))
    return q


def _split(z):
    n = (z.shape[0] - 2) // 3
    return n, z[:n], z[n], z[n + 1], z[n + 2:2 * n + 2], z[2 * n + 2:]


def hopf_residual(residual, z, c):
    """The Hopf system at `z = (u, p, omega, q_r, q_i)`, shape `(3n + 2,)`.

    `residual(u, p) -> G(u, p)`. The phase and the scale of `q` are fixed by a complex
    reference vector `c` (shape `(n,)`), `c^H q = 1`: the last two rows are
    `Im(c^H q) = c_r.q_i - c_i.q_r` and `Re(c^H q) - 1 = c_r.q_r + c_i.q_i - 1`. A reference
    taken from the guess (the guess's eigenvector, or a unit vector on its largest component)
    is valid under `jit` and `vmap` alike and keeps the system regular wherever
    `c^H q != 0`.
    """
    _, u, p, om, qr, qi = _split(z)
    cr, ci = jnp.real(c), jnp.imag(c)

    def res(x):
        return residual(x, p)

    g, aqr = jax.jvp(res, (u,), (qr,))
    _, aqi = jax.jvp(res, (u,), (qi,))
    return jnp.concatenate([
        g, aqr + om * qi, aqi - om * qr,
        (jnp.dot(cr, qi) - jnp.dot(ci, qr))[None],
        (jnp.dot(cr, qr) + jnp.dot(ci, qi) - 1.0)[None],
    ])


def hopf_value_and_jacobian(residual, z, c):
    """`hopf_residual(residual, z, c)` and its Jacobian in `z`, from the problem's blocks.

    One forward pass over `(u, p)` (`n + 1` tangents) of `g = (G, A q_r, A q_i)` gives
    `A = G_u`, `G_p` and the Hessian-vector products `d(A q)/d(u, p)`; the `q`- and
    `omega`-columns are `A`, `omega I` and `q` itself. `jax.jacfwd` of the whole system would
    push `3n + 2` tangents instead.
    """
    n, _, _, om, qr, qi = _split(z)
    cr, ci = jnp.real(c).astype(z.dtype), jnp.imag(c).astype(z.dtype)

    def g(x):
        def res(u):
            return residual(u, x[n])

        # One linearisation for both tangents (`vmap` keeps the primal unbatched): half the
        # program of two `jvp`s, which matters for the compile time of a large model.
        r, aq = jax.vmap(lambda t: jax.jvp(res, (x[:n],), (t,)), out_axes=(None, 0))(
            jnp.stack([qr, qi]))
        return jnp.concatenate([r, aq[0], aq[1]])

    y, gj = value_and_jacfwd(g, z[:n + 1])  # (3n,), (3n, n + 1)
    a = gj[:n, :n]
    eye, zero = jnp.eye(n, dtype=z.dtype), jnp.zeros((n, n), dtype=z.dtype)
    col_om = jnp.concatenate([jnp.zeros(n, dtype=z.dtype), qi, -qr])[:, None]
    top = jnp.concatenate([
        gj, col_om,
        jnp.concatenate([zero, a, -om * eye]), jnp.concatenate([zero, om * eye, a]),
    ], axis=1)
    head = jnp.zeros(n + 2, dtype=z.dtype)
    row_phase = jnp.concatenate([head, -ci, cr])
    row_scale = jnp.concatenate([head, cr, ci])
    jac = jnp.concatenate([top, row_phase[None], row_scale[None]])
    r = jnp.concatenate([
        y[:n], y[n:2 * n] + om * qi, y[2 * n:] - om * qr,
        (jnp.dot(cr, qi) - jnp.dot(ci, qr))[None],
        (jnp.dot(cr, qr) + jnp.dot(ci, qi) - 1.0)[None],
    ])
    return r, jac


def hopf_start(u, p, omega, q, c):
    """The start `z = (u, p, |omega|, q_r, q_i)` of the Hopf system, `q` scaled to `c^H q = 1`."""
    q = q / jnp.vdot(c, q)
    return jnp.concatenate([u, jnp.asarray(p)[None], jnp.abs(omega)[None], q.real, q.imag])


def locate_hopf(problem: AbstractContinuationProblem, u0, p0, omega0, q0, *,
                newton=optx.Newton(rtol=1e-12, atol=1e-12), max_steps: int = 40) -> Located:
    """Solve the Hopf system; `Located.extra` is `(omega, q_r, q_i)` packed as a vector.

    The reference vector of the normalisation is the real part of the guess `q0` (rotated
    so that its real and imaginary parts are orthogonal, `normalise_eigenvector`).
    """
    m = u0.shape[0]
    q0 = normalise_eigenvector(q0)
    c = (q0.real / jnp.dot(q0.real, q0.real)).astype(q0.dtype)
    z0 = hopf_start(u0, p0, omega0, q0, c)
    z, ok, res = _solve(lambda zz: hopf_residual(problem.residual, zz, c), z0, newton,
                        max_steps,
                        lambda zz: hopf_value_and_jacobian(problem.residual, zz, c))
    ok = ok & (jnp.abs(z[m + 1]) > 1e-10)  # omega -> 0 is a Bogdanov-Takens point, not Hopf
    return Located(u=z[:m], p=z[m], extra=z[m + 1:], converged=ok, precision=res)


def _multilinear(derivative, *vectors):
    """Evaluate a real multilinear form at complex arguments by expanding real/imag parts."""
    total = 0.0 + 0.0j
    for bits in itertools.product((0, 1), repeat=len(vectors)):
        parts = [v.imag if b else v.real for v, b in zip(vectors, bits)]
        total = total + (1j ** sum(bits)) * derivative(*parts)
    return total


def first_lyapunov(problem: AbstractContinuationProblem, u, p, omega, q):
    """The first Lyapunov coefficient `l1` at a Hopf point `(u, p)` with `A q = i omega q`."""

    def g(x):
        return problem.residual(x, p)

    def d1(x, a):
        return jax.jvp(g, (x,), (a,))[1]

    def b_form(a, b):
        return jax.jvp(lambda x: d1(x, a), (u,), (b,))[1]

    def c_form(a, b, c):
        return jax.jvp(lambda x: jax.jvp(lambda y: d1(y, a), (x,), (b,))[1], (u,), (c,))[1]

    a_mat = jax.jacfwd(g)(u)
    m = u.shape[0]
    q = q / jnp.linalg.norm(q)
    # Adjoint eigenvector: A^T p = -i omega p, the eigenvalue of A^T nearest -i omega.
    ev, vecs = jnp.linalg.eig(a_mat.T)
    k = jnp.argmin(jnp.abs(ev + 1j * omega))
    pv = vecs[:, k]
    pv = pv / jnp.conj(jnp.vdot(pv, q))  # p^H q = 1
    qbar = jnp.conj(q)
    b_qqbar = _multilinear(b_form, q, qbar).real
    h11 = jnp.linalg.solve(a_mat, b_qqbar)
    b_qq = _multilinear(b_form, q, q)
    h20 = jnp.linalg.solve(2j * omega * jnp.eye(m) - a_mat, b_qq)
    term = (
        jnp.vdot(pv, _multilinear(c_form, q, q, qbar))
        - 2.0 * jnp.vdot(pv, _multilinear(b_form, q, h11 + 0j))
        + jnp.vdot(pv, _multilinear(b_form, qbar, h20))
    )
    return term.real / (2.0 * omega)


def hopf_transversality(problem: AbstractContinuationProblem, u, p, omega, q):
    """`d Re(lambda) / dp` of the critical eigenvalue along the equilibrium branch at a Hopf point.

    First-order perturbation: `lambda' = p^H (dA/dp) q / p^H q` with the total derivative of
    `A = G_u(u(p), p)` along the branch, `du/dp = -G_u^{-1} G_p`.
    """
    a_mat = jax.jacfwd(lambda x: problem.residual(x, p))(u)
    g_p = jax.jvp(lambda pp: problem.residual(u, pp), (p,), (jnp.ones_like(p),))[1]
    du = -jnp.linalg.solve(a_mat, g_p)

    def a_times(v, eps):
        return jax.jvp(lambda x: problem.residual(x, p + eps), (u + eps * du,), (v,))[1]

    def d_a(v):
        return jax.jvp(lambda e: a_times(v, e), (jnp.zeros_like(p),), (jnp.ones_like(p),))[1]

    ev, vecs = jnp.linalg.eig(a_mat.T)
    pv = vecs[:, jnp.argmin(jnp.abs(ev + 1j * omega))]
    daq = d_a(q.real) + 1j * d_a(q.imag)
    return (jnp.vdot(pv, daq) / jnp.vdot(pv, q)).real


# -- the Hopf system on an equilibrium problem `f(t, y, params)` with a parameter lens -------


def phase_index(q):
    """The component of the eigenvector guess `q` that fixes the phase: `argmax |q_k|`.

    Computed with `jnp`, so the same index is chosen eagerly, under `jit` and per lane of a
    `vmap`."""
    return jnp.argmax(jnp.abs(q))


class _HopfSystem(eqx.Module):
    # z = (u, p, omega, q_r, q_i); phase and scale fixed by c^H q = 1. The reference vector c
    # is e_k (q_k = 1; `k` an int or an integer array, traced under jit/vmap) unless `c` is
    # given: a curve of Hopf points (`continue_hopf`) uses the start eigenvector, since over
    # a long curve a single component of q can vanish (towards a Bogdanov-Takens point the
    # velocity components of q go to zero with omega) and q_k = 1 then blows q up.
    f: VectorField = eqx.field(static=True)
    where: Lens = eqx.field(static=True)
    k: object
    c: object = None

    def reference(self, n, dtype):
        if self.c is not None:
            return jnp.asarray(self.c)  # complex
        return jnp.zeros(n, dtype=dtype).at[self.k].set(1.0)

    def __call__(self, z, params):
        n = (z.shape[0] - 2) // 3
        problem = EquilibriumProblem(self.f, params, self.where)
        return hopf_residual(problem.residual, z, self.reference(n, z.dtype))


class _HopfJacobian(eqx.Module):
    # The Hopf system's residual and Jacobian from the blocks of the equilibrium problem
    # (`hopf_value_and_jacobian`: n + 1 tangents instead of 3n + 2).
    system: _HopfSystem

    def __call__(self, z, params):
        n = (z.shape[0] - 2) // 3
        problem = EquilibriumProblem(self.system.f, params, self.system.where)
        return hopf_value_and_jacobian(problem.residual, z, self.system.reference(n, z.dtype))
