"""Sweeps: vmapped chunks equal the loop; sharding over 4 forced CPU devices changes nothing."""

import os
import subprocess
import sys
import textwrap

import jax.numpy as jnp
import numpy as np
import pytest

import railjax as rj

HERE = os.path.dirname(__file__)


def shifted_fold(t, y, params):
    return params["mu"] + params["c"] + y - y**3 / 3.0


def branch_folds(params):
    br = rj.continue_equilibria_scan(shifted_fold, jnp.array([-2.0]), params,
                                     lambda p: p["mu"], p_span=(-1.5, 1.5), ds=0.05,
                                     ds_max=0.2, max_steps=60)
    sp = br.special
    fold = sp.valid & (sp.kind == 0)
    return jnp.max(jnp.where(fold, sp.p, -jnp.inf))  # the upper fold, 2/3 - c


def test_sweep_equals_loop_and_exact(tmp_path):
    params = {"mu": jnp.array(-1.2), "c": jnp.array(0.0)}
    cs = jnp.linspace(-0.2, 0.2, 7)
    res = rj.sweep(branch_folds, params, lambda p: p["c"], cs, names=["c"], batch_size=4,
                   checkpoint=tmp_path / "ck.npz")
    assert res.ok.all() and res.outputs.shape == (7,)
    loop = np.array([float(branch_folds({**params, "c": c})) for c in cs])
    np.testing.assert_allclose(res.outputs, loop, atol=1e-12)
    np.testing.assert_allclose(res.outputs, 2 / 3 - np.asarray(cs), atol=1e-10)
    # Resuming from the finished checkpoint recomputes nothing and returns the same arrays.
    again = rj.sweep(lambda p: jnp.nan * branch_folds(p), params, lambda p: p["c"], cs,
                     batch_size=4, checkpoint=tmp_path / "ck.npz")
    np.testing.assert_array_equal(again.outputs, res.outputs)


def test_failed_points_are_flagged():
    params = {"mu": jnp.array(0.0), "c": jnp.array(1.0)}
    res = rj.sweep(lambda p: jnp.sqrt(p["c"]), params, lambda p: p["c"],
                   jnp.array([4.0, -1.0, 9.0]), batch_size=2)
    assert res.ok.tolist() == [True, False, True]
    np.testing.assert_allclose(res.outputs[[0, 2]], [2.0, 3.0])


def test_grid_sweep_shape():
    params = {"a": jnp.array(0.0), "b": jnp.array(0.0)}
    res = rj.sweep(lambda p: p["a"] * 10 + p["b"], params, (lambda p: p["a"], lambda p: p["b"]),
                   (jnp.arange(3.0), jnp.arange(4.0)), names=("a", "b"), batch_size=5)
    assert res.outputs.shape == (3, 4)
    np.testing.assert_allclose(res.outputs, np.arange(3.0)[:, None] * 10 + np.arange(4.0))


@pytest.mark.slow  # default-suite time (CI): run by `pytest -m slow`
def test_sharded_sweep_on_four_host_devices_equals_unsharded():
    code = textwrap.dedent(f"""
        import os, sys
        os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=4"
        os.environ["JAX_PLATFORMS"] = "cpu"
        import jax
        jax.config.update("jax_enable_x64", True)
        import jax.numpy as jnp, numpy as np
        sys.path.insert(0, {HERE!r})
        import railjax as rj
        from test_sweep import branch_folds
        assert len(jax.devices()) == 4
        params = {{"mu": jnp.array(-1.2), "c": jnp.array(0.0)}}
        cs = jnp.linspace(-0.2, 0.2, 10)
        a = rj.sweep(branch_folds, params, lambda p: p["c"], cs, batch_size=8, shard=True)
        b = rj.sweep(branch_folds, params, lambda p: p["c"], cs, batch_size=8, shard=False)
        np.testing.assert_allclose(a.outputs, b.outputs, atol=1e-12)
        np.testing.assert_allclose(a.outputs, 2 / 3 - np.asarray(cs), atol=1e-10)
        # carry=True: states passed lane by lane between sharded chunks.
        def cum(p, state):
            total = (0.0 if state is None else state) + p["c"]
            return total, total
        grid = jnp.arange(12.0)
        c1 = rj.sweep(cum, params, lambda p: p["c"], grid, batch_size=4, carry=True)
        c2 = rj.sweep(cum, params, lambda p: p["c"], grid, batch_size=4, carry=True,
                      shard=False)
        expect = np.cumsum(np.asarray(grid).reshape(3, 4), axis=0).ravel()
        np.testing.assert_allclose(c1.outputs, expect)
        np.testing.assert_allclose(c2.outputs, expect)
        print("SHARDED-OK", a.outputs.shape)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=900)
    assert "SHARDED-OK" in out.stdout, out.stderr[-3000:]


def test_carry_passes_states_lane_by_lane(tmp_path):
    # Lane j of chunk c gets the state lane j of chunk c - 1 returned: with batch_size = the
    # last axis, the state walks along the first axis (a cumulative sum here).
    params = {"a": jnp.array(0.0), "b": jnp.array(0.0)}

    def fn(p, state):
        prev = jnp.zeros(()) if state is None else state
        total = prev + p["a"] * 10 + p["b"]
        return {"total": total, "first": jnp.asarray(state is None)}, total

    a, b = jnp.arange(4.0), jnp.arange(3.0)
    res = rj.sweep(fn, params, (lambda p: p["a"], lambda p: p["b"]), (a, b), batch_size=3,
                   carry=True, checkpoint=tmp_path / "carry.npz")
    grid = np.asarray(a)[:, None] * 10 + np.asarray(b)
    np.testing.assert_allclose(res.outputs["total"], np.cumsum(grid, axis=0))
    assert res.outputs["first"][0].all() and not res.outputs["first"][1:].any()
    assert res.ok.all()
    again = rj.sweep(fn, params, (lambda p: p["a"], lambda p: p["b"]), (a, b), batch_size=3,
                     carry=True, checkpoint=tmp_path / "carry.npz")
    np.testing.assert_array_equal(again.outputs["total"], res.outputs["total"])
