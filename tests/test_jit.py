"""One compiled step per run: no retracing per continuation step or per run."""

import jax.numpy as jnp

import railjax as rj


def make_counted_field():
    count = {"n": 0}

    def f(t, y, params):
        count["n"] += 1  # runs only while JAX traces
        return params["mu"] + y - y**3 / 3.0

    return f, count


def run(f, p_max, mu0=-1.0):
    # A fresh inline lambda each call: lenses compare by code, so this must not recompile.
    return rj.continue_equilibria(
        f, jnp.array([-2.0]), {"mu": jnp.array(mu0)}, lambda p: p["mu"], p_span=(-1.0, p_max),
        ds=0.05, ds_max=0.2, max_steps=100,
    )


def test_trace_count_independent_of_branch_length():
    f_short, c_short = make_counted_field()
    f_long, c_long = make_counted_field()
    short = run(f_short, -0.5)
    long = run(f_long, 1.0)
    assert int(long.num_points) > 3 * int(short.num_points)
    assert c_short["n"] == c_long["n"]


def test_second_run_does_not_retrace():
    f, count = make_counted_field()
    run(f, 1.0)
    n_first = count["n"]
    # New parameter values, same shapes and dtypes: everything is cached.
    run(f, 0.5, mu0=-0.9)
    # The only new trace is the `jax.eval_shape` shape/dtype check of the input validation.
    assert count["n"] == n_first + 1
