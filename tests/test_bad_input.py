"""Bad input gives a clear error that names the problem, never a silent NaN branch."""

import jax.numpy as jnp
import pytest
from helpers import fold_field

import railjax as rj


def lens(p):
    return p["mu"]


def kw():
    return dict(p_span=(-1.0, 1.0), max_steps=5)


def test_nan_y0():
    with pytest.raises(ValueError, match="y0"):
        rj.continue_equilibria(fold_field, jnp.array([jnp.nan]), {"mu": jnp.array(0.0)}, lens,
                               **kw())


def test_nan_param_named():
    with pytest.raises(ValueError, match=r"params\['k'\]"):
        rj.continue_equilibria(fold_field, jnp.array([0.0]),
                               {"mu": jnp.array(0.0), "k": jnp.array(jnp.nan)}, lens, **kw())


def test_wrong_shape():
    with pytest.raises(ValueError, match="shape"):
        rj.continue_equilibria(lambda t, y, p: jnp.concatenate([y, y]), jnp.array([0.0]),
                               {"mu": jnp.array(0.0)}, lens, **kw())


def test_wrong_dtype():
    with pytest.raises(ValueError, match="dtype"):
        rj.continue_equilibria(lambda t, y, p: (y + p["mu"]).astype(jnp.float32),
                               jnp.array([0.0]), {"mu": jnp.array(0.0)}, lens, **kw())


def test_lens_not_scalar():
    with pytest.raises(ValueError, match="scalar"):
        rj.continue_equilibria(fold_field, jnp.array([0.0]), {"mu": jnp.zeros(2)}, lens,
                               **kw())


def test_lens_not_a_leaf():
    with pytest.raises(ValueError, match="leaf"):
        rj.continue_equilibria(fold_field, jnp.array([0.0]), {"mu": jnp.array(0.0)},
                               lambda p: p["mu"] * 2, **kw())


def test_no_equilibrium_near_start():
    with pytest.raises(ValueError, match="no equilibrium"):
        rj.continue_equilibria(lambda t, y, p: y * y + 1.0 + p["mu"], jnp.array([0.3]),
                               {"mu": jnp.array(0.0)}, lens, **kw())


def test_start_outside_span():
    with pytest.raises(ValueError, match="outside p_span"):
        rj.continue_equilibria(fold_field, jnp.array([0.0]), {"mu": jnp.array(2.0)}, lens,
                               **kw())
