"""Saved results: bit-identical round trips, format versions, clear errors."""

import dataclasses
import functools
import json
import warnings

import diffrax as dfx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import railjax as rj


def toy_field(t, y, params):
    """A 'vehicle' with speed `v`: subcritical Hopf at v = 10, fold of cycles at v = 9.

    `r' = r (v - 10 + 2 r^2 - r^4)`, `theta' = 1 + 0.1 r^2` (cycles r^2 = 1 +- sqrt(v - 9)).
    """
    x, u = y[0], y[1]
    r2 = x * x + u * u
    g = params["v"] - 10.0 + 2.0 * r2 - r2 * r2
    w = 1.0 + 0.1 * r2
    return jnp.stack([g * x - w * u, g * u + w * x])


def toy_speed(p):
    return p["v"]


TOY_FLOW = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)


@functools.cache
def compute_toy():
    """Critical speeds of the toy (equilibria, cycles) and one cycle: computed once per run
    and shared with test_plotting and test_cli."""
    params = {"v": jnp.asarray(8.5)}
    problem = rj.ODEModel(toy_field, params, toy_speed, jnp.zeros(2))
    cs = rj.critical_speeds(problem, v_range=(8.5, 10.5), flow=TOY_FLOW)
    k = int(np.argmax(np.asarray(cs.cycles.p)))
    cycle = rj.find_cycle(toy_field, cs.cycles.y0[k], {"v": cs.cycles.p[k]},
                          section=cs.cycles.section, period_guess=cs.cycles.period[k],
                          flow=TOY_FLOW)
    return cs, cycle


def assert_bits_equal(a, b):
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape
    assert a.tobytes() == b.tobytes()


def assert_tree_bits_equal(a, b):
    la, ta = jax.tree_util.tree_flatten(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    assert ta == tb
    assert len(la) == len(lb) > 0
    for x, y in zip(la, lb):
        if isinstance(x, (np.ndarray, jax.Array)):
            assert isinstance(y, (np.ndarray, jax.Array))
            assert_bits_equal(x, y)
        else:  # plain Python leaves (a Flow's tolerances)
            assert type(x) is type(y) and x == y


def assert_points_equal(a, b):
    assert len(a) == len(b)
    for s, t in zip(a, b):
        assert type(s) is type(t)
        for name in s.__dataclass_fields__:
            x, y = getattr(s, name), getattr(t, name)
            if isinstance(x, np.ndarray):
                assert_bits_equal(x, y)
            elif isinstance(x, (float, complex)):
                assert np.asarray(x).tobytes() == np.asarray(y).tobytes()
            else:
                assert x == y


def test_equilibrium_branch_round_trip(tmp_path):
    cs, _ = compute_toy()
    eq = cs.equilibria
    path = rj.io.save(eq, tmp_path / "eq.npz")
    back = rj.io.load(path)
    assert isinstance(back, rj.EquilibriumBranch)
    assert isinstance(back.p, jax.Array) and isinstance(back.eigenvalues, jax.Array)
    assert_tree_bits_equal(eq, back)
    assert back.result == eq.result
    assert_points_equal(eq.special_points, back.special_points)
    assert [s.kind for s in back.special_points] == ["hopf"]


def test_cycle_branch_round_trip(tmp_path):
    cs, _ = compute_toy()
    cyc = cs.cycles
    back = rj.io.load(rj.io.save(cyc, tmp_path / "cycles"))  # ".npz" is appended
    assert (tmp_path / "cycles.npz").exists()
    assert isinstance(back, rj.CycleBranch)
    for name in ("p", "period", "y0", "amplitude", "multipliers", "stable", "n_unstable",
                 "newton_iterations", "num_points", "num_steps"):
        assert_bits_equal(getattr(cyc, name), getattr(back, name))
    assert back.result == cyc.result
    assert_points_equal(cyc.special_points, back.special_points)
    assert back.section == cyc.section
    assert type(back.flow.solver) is type(cyc.flow.solver)
    assert (back.flow.rtol, back.flow.atol) == (cyc.flow.rtol, cyc.flow.atol)


def test_flow_controller_round_trip(tmp_path):
    # A PI controller's coefficients come back; a file from before they were saved reads
    # as the integral controller it was made with.
    cs, _ = compute_toy()
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-9, atol=1e-11, pcoeff=0.3, icoeff=0.4)
    cyc = dataclasses.replace(cs.cycles, flow=flow)
    back = rj.io.load(rj.io.save(cyc, tmp_path / "pi"))
    assert (back.flow.pcoeff, back.flow.icoeff) == (0.3, 0.4)
    assert back.flow.controller() == flow.controller()
    from railjax.io import _decode_flow, _encode_flow

    old = {k: v for k, v in _encode_flow(flow).items() if k not in ("pcoeff", "icoeff")}
    assert (_decode_flow(old).pcoeff, _decode_flow(old).icoeff) == (0.0, 1.0)


def test_cycle_branch_with_jacobian_sparsity_round_trip(tmp_path):
    # A large model's branch carries the sparsity pattern of its corrector's Jacobians.
    cs, _ = compute_toy()
    pattern = np.array([[1, 0, 1], [0, 1, 0], [1, 1, 1]], dtype=bool)
    sparse = rj.periodic.JacobianSparsity(pattern)
    cyc = dataclasses.replace(cs.cycles, jacobian_sparsity=sparse)
    back = rj.io.load(rj.io.save(cyc, tmp_path / "sparse.npz"))
    assert isinstance(back.jacobian_sparsity, rj.periodic.JacobianSparsity)
    assert back.jacobian_sparsity == sparse
    assert np.array_equal(back.jacobian_sparsity.pattern, pattern)
    assert np.array_equal(back.jacobian_sparsity.colors, sparse.colors)
    assert sparse.num_colors == 3  # every two columns share row 2


def test_cycle_round_trip_and_orbit(tmp_path):
    _, cycle = compute_toy()
    path = rj.io.save(cycle, tmp_path / "cycle.npz")
    plain = rj.io.load(path)
    # A user's vector field is not imported from a name in a file.
    assert plain.vector_field is None
    assert set(plain.params) == {"v"}
    assert_bits_equal(plain.params["v"], cycle.params["v"])
    back = rj.io.load(path, vector_field=toy_field)
    assert_tree_bits_equal(cycle, back)
    _, ys0 = cycle.orbit(16)
    _, ys1 = back.orbit(16)
    assert_bits_equal(ys0, ys1)


def test_critical_speeds_round_trip(tmp_path):
    cs, _ = compute_toy()
    back = rj.io.load(rj.io.save(cs, tmp_path / "cs.npz"))
    assert isinstance(back, rj.CriticalSpeeds)
    for name in ("v_lin", "v_nlin", "hopf_frequency", "lyapunov", "fold_amplitude",
                 "fold_period"):
        assert np.asarray(getattr(cs, name)).tobytes() == \
            np.asarray(getattr(back, name)).tobytes()
    assert back.hopf_type == cs.hopf_type and back.state == cs.state
    assert_tree_bits_equal(cs.equilibria, back.equilibria)
    assert_tree_bits_equal(cs.hopf_guess, back.hopf_guess)
    assert_bits_equal(cs.cycles.multipliers, back.cycles.multipliers)
    assert back.summary() == cs.summary()
    assert abs(back.v_lin - 10.0) < 1e-9 and abs(back.v_nlin - 9.0) < 1e-7


def test_dict_of_results_and_model_params(tmp_path):
    model = rj.vehicles.load("rjx-w1", speed=42.0)
    cs, _ = compute_toy()
    obj = {"equilibria": cs.equilibria, "params": model.params, "names": model.state_names,
           "note": "text", "count": 3, "gain": 0.1, "nothing": None}
    path = rj.io.save(obj, tmp_path / "bundle.npz")
    back = rj.io.load(path, params=model.params)
    assert_tree_bits_equal(back["params"], model.params)
    assert back["names"] == model.state_names
    assert (back["note"], back["count"], back["gain"], back["nothing"]) == ("text", 3, 0.1, None)
    with pytest.warns(UserWarning, match="params="):
        flat = rj.io.load(path)
    leaves = jax.tree_util.tree_leaves(model.params)
    assert len(flat["params"]) == len(leaves)
    assert all(isinstance(k, str) and k.startswith(".") for k in flat["params"])


def _rewrite_meta(path, edit):
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["__meta__"]))
    edit(meta)
    arrays["__meta__"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)


def test_newer_format_version_is_refused(tmp_path):
    cs, _ = compute_toy()
    path = rj.io.save(cs.equilibria, tmp_path / "eq.npz")
    assert rj.io.read_metadata(path)["version"] == rj.io.FORMAT_VERSION
    _rewrite_meta(path, lambda m: m.update(version=rj.io.FORMAT_VERSION + 1))
    with pytest.raises(ValueError, match="newer than this railjax reads"):
        rj.io.load(path)


def test_unknown_type_is_refused(tmp_path):
    cs, _ = compute_toy()
    path = rj.io.save(cs.equilibria, tmp_path / "eq.npz")
    _rewrite_meta(path, lambda m: m["object"].update({"class": "FutureBranch"}))
    with pytest.raises(ValueError, match="does not know"):
        rj.io.load(path)


def test_not_a_results_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        rj.io.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "plain.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a railjax results file"):
        rj.io.load(tmp_path / "plain.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(ValueError, match="not a railjax results file"):
        rj.io.load(tmp_path / "text.npz")
    np.save(tmp_path / "bare.npy", np.zeros(3))
    with pytest.raises(ValueError, match="not a railjax results file"):
        rj.io.load(tmp_path / "bare.npy")


def test_save_rejects_other_objects(tmp_path):
    with pytest.raises(TypeError, match="cannot save"):
        rj.io.save(object(), tmp_path / "x.npz")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not (tmp_path / "x.npz").exists()


def _small_sweep():
    params = {"k": jnp.asarray(1.0), "c": jnp.asarray(0.5)}
    return rj.sweep(lambda p: {"v": p["k"] * 10.0 + p["c"], "n": jnp.asarray(3)}, params,
                    (lambda p: p["k"], lambda p: p["c"]),
                    (np.linspace(1.0, 2.0, 3), np.array([0.1, 0.2])), names=("k", "c"))


def test_sweep_result_round_trip(tmp_path):
    result = _small_sweep()
    back = rj.io.load(rj.io.save(result, tmp_path / "sweep.npz"))
    assert isinstance(back, rj.SweepResult)
    assert back.names == result.names and back.errors == result.errors
    for a, b in zip(result.axes, back.axes):
        assert_bits_equal(a, b)
    assert_bits_equal(result.ok, back.ok)
    assert set(back.outputs) == {"v", "n"}
    for key in ("v", "n"):
        assert_bits_equal(result.outputs[key], back.outputs[key])
