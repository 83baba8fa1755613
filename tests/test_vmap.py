"""`jax.vmap` of the traced driver gives the same branches as a loop of single runs."""

import jax
import jax.numpy as jnp
import numpy as np

import railjax as rj


def shifted_fold(t, y, params):
    return params["mu"] + params["c"] + y - y**3 / 3.0


def test_vmap_16_branches_equals_loop():
    cs = jnp.linspace(-0.2, 0.2, 16)
    kw = dict(p_span=(-1.5, 1.5), ds=0.05, ds_max=0.2, max_steps=80)

    def one(c):
        params = {"mu": jnp.array(-1.2), "c": c}
        return rj.continue_equilibria_scan(
            shifted_fold, jnp.array([-2.0]), params, lambda p: p["mu"], **kw
        )

    batch = jax.jit(jax.vmap(one))(cs)
    assert batch.p.shape == (16, 81)
    for j, c in enumerate(cs):
        single = rj.continue_equilibria(
            shifted_fold, jnp.array([-2.0]), {"mu": jnp.array(-1.2), "c": c}, lambda p: p["mu"],
            **kw,
        )
        k = int(single.num_points)
        assert int(batch.num_points[j]) == k
        np.testing.assert_allclose(batch.p[j, :k], single.p, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.y[j, :k], single.y, rtol=0, atol=1e-12)
        assert np.all(np.isnan(batch.p[j, k:]))
        folds = single.fold_points()
        sp = batch.special
        valid = np.asarray(sp.valid[j]) & (np.asarray(sp.kind[j]) == 0)
        np.testing.assert_allclose(np.sort(np.asarray(sp.p[j])[valid]),
                                   np.sort([f.p for f in folds]), atol=1e-12)
        # And the exact answer: folds at -c -+ 2/3.
        np.testing.assert_allclose(np.sort([f.p for f in folds]),
                                   [-2 / 3 - float(c), 2 / 3 - float(c)], atol=1e-10)
