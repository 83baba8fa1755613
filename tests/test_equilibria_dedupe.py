"""Hopf points of uncoupled Hopf normal forms whose pairs cross the imaginary axis in the same
continuation step, at nearby speeds and as an exact double pair: each distinct Hopf point is
reported once, at its exact parameter and frequency.

Oscillator k: `x' = mu_k x - w_k z - r^2 x`, `z' = w_k x + mu_k z - r^2 z`, `mu_k = p - a_k`,
so its pair `mu_k +- i w_k` crosses at `p = a_k` with `omega = w_k`, and the origin is the
equilibrium for every `p`.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import railjax as rj
from railjax.continuation._equilibria import _hopf_crossings, _unstable_counts


def _field(a, w):
    a, w = jnp.asarray(a, dtype=float), jnp.asarray(w, dtype=float)

    def f(t, y, params):
        x, z = y[0::2], y[1::2]
        mu = params["p"] - a
        r2 = x**2 + z**2
        return jnp.stack([mu * x - w * z - r2 * x, w * x + mu * z - r2 * z], -1).reshape(-1)

    return f


def _branch(a, w, p0=-0.2505, ds=0.1):
    f = _field(a, w)
    return rj.continue_equilibria(
        f, jnp.zeros(2 * len(a)), {"p": jnp.asarray(p0)}, lambda q: q["p"],
        p_span=(-1.0, 1.0), ds=ds, ds_max=ds, max_steps=8, lyapunov=False,
    )


def _step_of(branch, p):
    """The step `[p_i, p_i+1]` of the branch that contains `p`."""
    ps = np.asarray(branch.p)
    (i,) = np.flatnonzero((ps[:-1] < p) & (p < ps[1:]))
    return int(i)


def _eig_residual(a, w, h):
    jac = np.asarray(jax.jacfwd(lambda y: _field(a, w)(0.0, y, {"p": jnp.asarray(h.p)}))(
        jnp.zeros(h.y.shape[0])))
    q = h.eigenvector / np.linalg.norm(h.eigenvector)
    return np.max(np.abs(jac @ q - 1j * h.omega * q))


@pytest.mark.parametrize(
    "a, w, expected",
    [
        # Two modes in one step (Hopf at 0 and 1e-3), frequencies 1 and 2.
        ((0.0, 1e-3), (1.0, 2.0), [(0.0, 1.0), (1e-3, 2.0)]),
        # A third copy identical to the first: three pairs cross in the step, the two
        # identical ones at the same point, which is reported once.
        ((0.0, 1e-3, 0.0), (1.0, 2.0, 1.0), [(0.0, 1.0), (1e-3, 2.0)]),
        # Two modes crossing at exactly the same p with different frequencies: two points.
        ((0.0, 0.0), (1.0, 2.0), [(0.0, 1.0), (0.0, 2.0)]),
    ],
)
def test_pairs_crossing_in_one_step(a, w, expected):
    branch = _branch(a, w)
    i = _step_of(branch, 0.0)
    assert i == _step_of(branch, 1e-3)  # both crossings lie in one step
    n_unst = np.asarray(branch.n_unstable)
    assert n_unst[i] == 0 and n_unst[i + 1] == 2 * len(a)  # every pair crossed there
    # The detection sees one candidate per crossing pair (three for the identical copy) ...
    ev = jnp.asarray(branch.eigenvalues)
    cross, _ = _hopf_crossings(ev, _unstable_counts(ev)[1])
    assert int(np.sum(np.asarray(cross)[i])) == len(a)
    assert int(np.sum(np.asarray(cross))) == len(a)
    # ... and reports each distinct Hopf point once, exactly.
    hopf = sorted(branch.hopf_points(), key=lambda h: (round(h.p, 9), h.omega))
    assert len(hopf) == len(expected), [(h.p, h.omega) for h in hopf]
    for h, (p, om) in zip(hopf, sorted(expected)):
        assert h.converged
        assert h.index == i
        assert abs(h.p - p) < 1e-10
        assert abs(h.omega - om) < 1e-10
        np.testing.assert_allclose(h.y, 0.0, atol=1e-12)
        assert _eig_residual(a, w, h) < 1e-10


def test_close_modes_in_consecutive_steps():
    # Two bogie-like modes with nearly equal frequencies crossing 0.08 apart (one step each,
    # and the second one's step starts where the first is already unstable): two points.
    a, w = (0.0, 0.08), (1.0, 1.01)
    branch = _branch(a, w)
    assert _step_of(branch, 0.0) + 1 == _step_of(branch, 0.08)
    hopf = sorted(branch.hopf_points(), key=lambda h: h.p)
    assert [round(h.p, 10) for h in hopf] == [0.0, 0.08]
    np.testing.assert_allclose([h.omega for h in hopf], w, atol=1e-10)
    assert all(h.converged for h in hopf)
