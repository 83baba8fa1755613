"""The kernel store (`rj.use_kernel_store`) and the Newton iteration behind the PALC step."""

import os
import subprocess
import sys
import textwrap

import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest
from helpers import hopf_cartesian, subcritical_params

import railjax as rj
from railjax import _compat, _kernels
from railjax.continuation._newton import newton


def _mu(p):
    return p["mu"]


# -- Newton ------------------------------------------------------------------------------------


# The store runs only on the jax/equinox versions it was tested with (`railjax._compat.TESTED`);
# elsewhere it is off by design, and the tests of a working store do not apply.
needs_store = pytest.mark.skipif(_compat.unsupported() is not None,
                                 reason=f"kernel store off here: {_compat.unsupported()}")


def test_newton_root_and_jacobian():
    def fn(z):
        return jnp.stack([z[0] ** 2 - 2.0, z[1] - z[0] ** 3])

    sol = newton(fn, jnp.array([1.0, 0.0]), rtol=1e-12, atol=1e-12, max_steps=20)
    r2 = np.sqrt(2.0)
    assert bool(sol.converged)
    np.testing.assert_allclose(sol.value, [r2, 2 * r2], rtol=1e-14)
    # `jac` is F' at the last linearisation point, one converged step before the root.
    exact = np.array([[2 * r2, 0.0], [-3 * 2.0, 1.0]])
    np.testing.assert_allclose(sol.jac, exact, rtol=1e-10)
    assert 4 <= int(sol.num_steps) <= 7  # quadratic convergence from 1.0


def test_newton_failures_are_flags():
    no_root = newton(lambda z: z**2 + 1.0, jnp.array([0.5]), rtol=1e-10, atol=1e-10,
                     max_steps=15)
    assert not bool(no_root.converged)
    assert int(no_root.num_steps) == 15
    singular = newton(lambda z: jnp.stack([z[0] + z[1], z[0] + z[1] - 1.0]),
                      jnp.array([0.0, 0.0]), rtol=1e-10, atol=1e-10, max_steps=15)
    assert not bool(singular.converged)
    assert np.all(np.isfinite(singular.value))


def test_start_correction_continues_from_its_last_iterate():
    # y' = mu - y^3 - y from a poor guess: more iterations than `max_newton` are needed; the
    # start correction goes on from its last iterate (`start_tries`) rather than failing.
    def f(t, y, p):
        return p["mu"] - y**3 - y

    params = {"mu": jnp.asarray(2.0)}

    def alg(tries):
        return rj.PALC(corrector=optx.Newton(rtol=1e-12, atol=1e-12),
                       stepsize=rj.NewtonCountStepSize(ds=0.1, ds_max=0.2), max_newton=3,
                       start_tries=tries)

    br = rj.continue_equilibria(f, jnp.array([8.0]), params, _mu, p_span=(1.0, 3.0),
                                algorithm=alg(4), max_steps=3)
    assert abs(float(br.y[0, 0]) - 1.0) < 1e-12  # y = 1 at mu = 2
    assert abs(float(br.p[0]) - 2.0) < 1e-15
    with pytest.raises(ValueError):
        rj.continue_equilibria(f, jnp.array([8.0]), params, _mu, p_span=(1.0, 3.0),
                               algorithm=alg(1), max_steps=3)


# -- kernel store ------------------------------------------------------------------------------


@pytest.fixture(autouse=True)
def _private_key(tmp_path_factory, monkeypatch):
    # The store's HMAC key in a directory of the test's own, not the user's ~/.config.
    monkeypatch.setenv("RAILJAX_KERNEL_KEY", str(tmp_path_factory.mktemp("key") / "kernel.key"))


def _key(fn, *args):
    import equinox as eqx
    import jax

    k = _kernels.Kernel(fn, name="probe")
    _kernels._KERNELS.remove(k)
    dyn, static = eqx.partition((args, {}), eqx.is_array)
    leaves, tree = jax.tree_util.tree_flatten(dyn)
    return k._key(static, tree, leaves)


def test_fingerprint_is_by_code_not_by_identity():
    def make(c):
        return lambda t, y, p: -c * y

    x = jnp.ones(3)
    # Two closures of the same code over equal values: one key; another value: another key.
    assert _key(lambda f, y: f(0.0, y, None), make(2.0), x) == _key(
        lambda f, y: f(0.0, y, None), make(2.0), x)
    assert _key(lambda f, y: f(0.0, y, None), make(2.0), x) != _key(
        lambda f, y: f(0.0, y, None), make(3.0), x)
    # Shapes and dtypes are part of the key.
    assert _key(lambda f, y: f(0.0, y, None), make(2.0), x) != _key(
        lambda f, y: f(0.0, y, None), make(2.0), jnp.ones(4))


@needs_store
def test_store_round_trip_matches_plain_run(tmp_path):
    params = subcritical_params(-0.5)

    def branch():
        return rj.continue_equilibria(hopf_cartesian, jnp.zeros(2), params, _mu,
                                      p_span=(-0.5, 0.5), ds=0.07, ds_max=0.1)

    plain = branch()
    try:
        rj.use_kernel_store(tmp_path)
        stored = branch()
        files = sorted(p.name for p in tmp_path.glob("*.kernel"))
        assert any(n.startswith("_step-") for n in files)
        for k in _kernels._KERNELS:  # as in a new process: load from disk
            k.loaded.clear()
        loaded = branch()
        assert sorted(p.name for p in tmp_path.glob("*.kernel")) == files
    finally:
        rj.disable_kernel_store()
    for b in (stored, loaded):
        np.testing.assert_allclose(b.p, plain.p, rtol=0, atol=1e-14)
        np.testing.assert_allclose(b.y, plain.y, rtol=0, atol=1e-14)
        (h,) = b.hopf_points()
        assert abs(h.p) < 1e-10


_CHILD = textwrap.dedent("""
    import sys, time
    import jax
    jax.config.update("jax_enable_x64", True)
    sys.path.insert(0, sys.argv[2])
    import jax.numpy as jnp
    import railjax as rj
    from helpers import hopf_cartesian, subcritical_params
    rj.use_kernel_store(sys.argv[1])
    t0 = time.perf_counter()
    b = rj.continue_equilibria(hopf_cartesian, jnp.zeros(2), subcritical_params(-0.5),
                               lambda p: p["mu"], p_span=(-0.5, 0.5), ds=0.07, ds_max=0.1)
    print(repr(float(b.p[-1])), time.perf_counter() - t0)
""")


@pytest.mark.slow
@needs_store
def test_second_process_loads_the_kernels(tmp_path):
    here = os.path.dirname(__file__)
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}

    def run():
        proc = subprocess.run([sys.executable, "-c", _CHILD, str(tmp_path), here], env=env,
                              capture_output=True, text=True, check=True)
        warned = [ln for ln in proc.stderr.splitlines() if "railjax:" in ln]
        return proc.stdout.split()[0], sorted(p.name for p in tmp_path.glob("*.kernel")), warned

    first, files, _ = run()
    assert any(n.startswith("_step-") for n in files)
    second, files_after, warned = run()
    # The second process found every kernel under the same key (none written anew), read
    # each without complaint (authenticated by the same user's key) and computed the same
    # branch from them.
    assert files_after == files
    assert warned == []
    assert second == first


# -- one compilation per program, whatever placed its arguments --------------------------------


@pytest.mark.parametrize("store", [False, pytest.param(True, marks=needs_store)])
def test_a_state_rebuilt_on_the_host_does_not_recompile(tmp_path, store):
    # A kernel's own outputs are committed to their device, arrays made by `jnp.asarray` from
    # NumPy are not, and `jax.jit` compiles once per placement: the PALC step called with a
    # state rebuilt on the host (locating a special point) compiled the step a second time.
    import logging

    import jax

    @_kernels.kernel(name="placement_probe")
    def placement_probe(a, b):
        return 2.0 * a + b, b - 1.0

    compiled = []

    class Log(logging.Handler):
        def emit(self, record):
            msg = record.getMessage()
            if msg.startswith("Finished XLA compilation of"):
                compiled.append(msg.split()[4])

    handler = Log()
    logger = logging.getLogger("jax")
    logger.addHandler(handler)
    try:
        if store:
            rj.use_kernel_store(tmp_path)
        with jax.log_compiles():
            x, y = placement_probe(jnp.ones(3), jnp.zeros(3))
            x, y = placement_probe(x, y)  # the kernel's own outputs
            x, y = placement_probe(jnp.asarray(np.full(3, 0.5)), y)  # rebuilt on the host
            x, y = placement_probe(np.full(3, 0.25), np.zeros(3))  # NumPy arrays
    finally:
        logger.removeHandler(handler)
        if store:
            rj.disable_kernel_store()
        _kernels._KERNELS.remove(placement_probe)
    np.testing.assert_allclose(np.asarray(x), 0.5)
    np.testing.assert_allclose(np.asarray(y), -1.0)
    # The store runs the exported program as `jit(call)`, the plain path as the function.
    program = "jit(call)" if store else "jit(placement_probe)"
    assert compiled.count(program) == 1, compiled


# -- JAX's CPU threads (`rj.set_cpu_threads`) ------------------------------------------------------

_THREADS_CHILD = textwrap.dedent("""
    import os, sys
    import railjax as rj
    from railjax import _compat
    created_by_import = _compat.backends_initialized()
    before = {int(t) for t in os.listdir("/proc/self/task")}
    done = rj.set_cpu_threads(1)
    import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    total = float(jax.jit(lambda x: jnp.sum(x * x))(jnp.arange(1000.0)))
    new = {int(t) for t in os.listdir("/proc/self/task")} - before
    narrow = sum(len(os.sched_getaffinity(t)) == 1 for t in new)
    print(created_by_import, done, rj.set_cpu_threads(1), len(os.sched_getaffinity(0)),
          len(new), narrow, total)
""")


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity") or len(os.sched_getaffinity(0)) < 2,
                    reason="needs Linux and at least two CPUs")
def test_set_cpu_threads_confines_only_jax_threads():
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-c", _THREADS_CHILD], env=env,
                          capture_output=True, text=True, check=True)
    imported, done, again, main_cpus, new, narrow, total = proc.stdout.split()
    # Importing railjax creates no backend (else the call could not take effect); the call
    # creates them, a second one cannot change anything; the calling thread gets all its
    # CPUs back, while the threads JAX started run on one.
    assert (imported, done, again) == ("False", "True", "False")
    assert int(main_cpus) == len(os.sched_getaffinity(0))
    assert int(new) >= 1 and int(narrow) == int(new)
    assert float(total) == sum(float(k) ** 2 for k in range(1000))


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_set_cpu_threads_rejects_bad_counts(bad):
    with pytest.raises(ValueError, match="threads must be a positive integer"):
        rj.set_cpu_threads(bad)
