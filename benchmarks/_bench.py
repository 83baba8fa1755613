"""Helpers shared by the benchmark scripts (imported as `_bench` from `benchmarks/`)."""

import json
import pathlib
import statistics
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

HERE = pathlib.Path(__file__).parent


def v_lin(name):
    """The linear critical speed (m/s) from `results/diagrams_<name>.json`, or for coach-3d
    and train-2 from `results/coach3d_vlin*.json` (`coach3d_vlin.py`)."""
    diagrams = HERE / "results" / f"diagrams_{name}.json"
    if diagrams.exists():
        with open(diagrams) as fh:
            return float(json.load(fh)["v_lin_m_s"])
    suffix = "" if name == "coach-3d" else f"_{name}"
    with open(HERE / "results" / f"coach3d_vlin{suffix}.json") as fh:
        return float(json.load(fh)["variants"][name]["v_lin_m_s"])


def timed(fn, *args, repeats):
    """`(output, warm median s, compile s)`: the first call minus a warm call's median."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        runs.append(time.perf_counter() - t0)
    warm = statistics.median(runs)
    return out, warm, max(first - warm, 0.0)


def hunting_start(model, speed, amplitude):
    """A hunting-like start at `speed`: the centred equilibrium plus `amplitude` (m at the
    leading wheelset's lateral displacement) of its leading oscillatory eigenvector.

    **Returns:** `(params, y_start, period, eigenvalue)`, `period = 2 pi / |Im eigenvalue|`.
    """
    params = eqx.tree_at(model.speed, model.params, jnp.asarray(speed, dtype=jnp.float64))
    f = model.vector_field
    y0 = np.asarray(model.y0())
    jac = np.asarray(jax.jit(jax.jacfwd(lambda y: f(0.0, y, params)))(jnp.asarray(y0)))
    ev, vec = np.linalg.eig(jac)
    osc = np.abs(ev.imag) > 1.0
    i = np.flatnonzero(osc)[np.argmax(ev.real[osc])]
    mode = vec[:, i]
    k = model.layout.index("y_ws1" if "y_ws1" in model.state_names else "y_ws1_c1")
    mode = mode / mode[k]
    return params, y0 + amplitude * np.real(mode), 2 * np.pi / abs(ev[i].imag), ev[i]
