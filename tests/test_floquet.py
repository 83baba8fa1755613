"""Floquet multipliers: monodromy by jacfwd through the solve, sorting, stability bookkeeping."""

import diffrax as dfx
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from helpers import (
    STIFF_RATE,
    hopf_cartesian,
    linear_field,
    supercritical_cycle,
    supercritical_params,
)

import railjax as rj
from railjax.stability import (
    floquet_multipliers,
    is_stable,
    monodromy,
    nontrivial_multipliers,
    num_unstable,
    trivial_multiplier_index,
)


def test_multipliers_sorted_and_trivial_excluded():
    m = jnp.diag(jnp.array([0.5, 1.0 + 1e-9, -2.0]))
    mu = floquet_multipliers(m)
    assert np.allclose(np.asarray(mu), [-2.0, 1.0 + 1e-9, 0.5])
    assert int(trivial_multiplier_index(mu)) == 1
    assert np.allclose(np.asarray(nontrivial_multipliers(mu)), [-2.0, 0.5])
    assert not bool(is_stable(mu))
    assert int(num_unstable(mu)) == 1
    # The trivial multiplier 1 itself never counts as unstable, even if it is slightly > 1.
    assert bool(is_stable(floquet_multipliers(jnp.diag(jnp.array([1.0 + 1e-7, 0.9])))))


def test_complex_pair_sorted_by_modulus():
    rot = jnp.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]) * jnp.array(
        [0.8, 0.8, 1.0]
    )[:, None]
    mu = np.asarray(floquet_multipliers(rot))
    assert np.iscomplexobj(mu)
    assert np.isclose(abs(mu[0]), 1.0) and np.allclose(abs(mu[1:]), 0.8)
    assert np.allclose(sorted(mu[1:].imag), [-0.8, 0.8])


@pytest.mark.parametrize(
    "solver", [dfx.Tsit5(), rj.periodic.implicit_solver()], ids=["tsit5", "kv5"]
)
def test_monodromy_linear_matches_expm(solver):
    a = jnp.array([[-0.3, 2.0, 0.0], [-2.0, -0.3, 0.5], [0.0, 0.0, -1.0]])
    flow = rj.Flow(solver, rtol=1e-10, atol=1e-12)
    period = 3.0
    m = monodromy(flow, linear_field, jnp.array([1.0, 0.0, 0.5]), {"A": a}, period)
    exact = scipy.linalg.expm(np.asarray(a) * period)
    # jacfwd through the solve is accurate to O(TOL), not O(sqrt(TOL)).
    assert np.max(np.abs(np.asarray(m) - exact)) < 1e-8


def test_stiff_multiplier_is_zero_not_spurious():
    """A fast mode with rate -1000: exact multiplier exp(-1000 T) ~ 0 (collocation: ~0.06)."""
    a = jnp.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -STIFF_RATE]])
    flow = rj.Flow(rtol=1e-8, atol=1e-10)  # default Kvaerno5 + StageChord
    m = monodromy(flow, linear_field, jnp.array([1.0, 0.0, 0.0]), {"A": a}, 2 * np.pi)
    mu = np.asarray(floquet_multipliers(m))
    assert np.allclose(abs(mu[:2]), 1.0, atol=1e-6)
    assert abs(mu[2]) < 1e-8


def test_stuart_landau_monodromy_at_cycle():
    mu_p = 0.5
    exact = supercritical_cycle(mu_p)
    y0 = jnp.array([0.0, -exact["r"]])  # on the cycle, crossing x = 0 upwards
    flow = rj.Flow(rtol=1e-10, atol=1e-12)
    m = monodromy(flow, hopf_cartesian, y0, supercritical_params(mu_p), exact["period"])
    mu = np.asarray(floquet_multipliers(m))
    assert abs(mu[0] - 1.0) < 1e-8
    assert abs(mu[1] - exact["multiplier"]) < 1e-8 * (1 + exact["multiplier"])
    assert bool(is_stable(jnp.asarray(mu)))
